"""The ``ctrnn-lab`` command line. Sub-commands live in ``app.commands``, one module each."""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import pkgutil
import sys

from app import commands
from app.commands import CommandError, UsageError


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line (plus a pointer to --help), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _version() -> str:
    # the one copy of the version is pyproject.toml's, read from the installed metadata
    try:
        return importlib.metadata.version("ctrnn-lab")
    except importlib.metadata.PackageNotFoundError:  # a source tree that was never installed
        return "(not installed)"


def build_parser() -> argparse.ArgumentParser:
    """The ``ctrnn-lab`` parser with every sub-command of ``app.commands`` registered."""
    parser = _Parser(
        prog="ctrnn-lab",
        description="Evolved CTRNN robot controllers (Paine & Tani 2005): lab, evolution, "
                    "analyses.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"app.commands.{info.name}")
        if hasattr(module, "register"):
            module.register(sub)
    return parser


def _subparser(parser: argparse.ArgumentParser, args) -> argparse.ArgumentParser:
    """The innermost parser ``args`` was parsed with (``ctrnn-lab genome show``'s, say)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            chosen = action.choices.get(getattr(args, action.dest, None) or "")
            if chosen is not None:
                return _subparser(chosen, args)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one ``ctrnn-lab`` command; the exit status (2: a usage error or a CommandError)."""
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:
        # an option the sub-command does not know: say so in the sub-command's name, with a
        # pointer to its own --help (the top-level parser's message pointed at ctrnn-lab --help)
        _subparser(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except CommandError as e:
        prog = _subparser(parser, args).prog  # the innermost command: ctrnn-lab genome import
        hint = f" (see {prog} --help)" if isinstance(e, UsageError) else ""
        print(f"{prog}: error: {e}{hint}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # output piped into a reader that stopped early (``| head``): not an error
        import os
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
