"""Errors that are the user's to fix: the CLI prints them without a traceback."""


class UserError(Exception):
    """A mistake in the user's input (a file, an argument) described in words."""


class OutputExistsError(UserError, FileExistsError):
    """An output would overwrite something (a non-empty folder, a file where a folder
    goes) that the user did not ask to overwrite."""
