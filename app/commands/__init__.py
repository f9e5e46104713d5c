"""Sub-commands of ``ctrnn-lab``: each module here defines ``register(subparsers)``.

``app.cli`` discovers the modules, so adding a command is adding a module. A command's
``run(args)`` returns the exit code; errors the user can fix raise ``CommandError`` and are
printed as one line.
"""


class CommandError(Exception):
    """A user error: printed as one line, exit status 2."""
