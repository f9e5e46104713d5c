"""Sub-commands of ``ctrnn-lab``: each module here defines ``register(subparsers)``.

``app.cli`` discovers the modules, so adding a command is adding a module. A command's
``run(args)`` returns the exit code; errors the user can fix raise ``CommandError`` and are
printed as one line (``UsageError``, a wrong use of the options, also points at ``--help``).
"""


class CommandError(Exception):
    """A user error: printed as one line, exit status 2."""


class UsageError(CommandError):
    """Options that do not go together, or an option's value out of its range: printed as a
    CommandError is, with a pointer to the command's ``--help`` (as argparse's own errors)."""
