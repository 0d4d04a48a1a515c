"""Errors that are the user's to fix: the CLI prints them without a traceback.

Every exception type of rover_mj can be pickled (a test pickles each one): an error raised
in a worker process (a process pool's, a Ray task's) reaches the user as the same one line
as in the command's own process.
"""


class UserError(Exception):
    """A mistake in the user's input (a file, an argument) described in words."""


class OutputExistsError(UserError, FileExistsError):
    """An output would overwrite something (a non-empty folder, a file where a folder
    goes) that the user did not ask to overwrite."""


class Interrupted(KeyboardInterrupt):
    """A Ctrl-C that stopped a run part-way, saying what was kept (its message)."""


# What the CLI prints as one line, exit 2. OSError covers the file system's refusals
# (permissions, a full disk, a path of the wrong kind) that no check made beforehand can
# rule out.
USER_ERRORS = (UserError, ValueError, OSError)
