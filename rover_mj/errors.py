"""Errors that are the user's to fix, told apart from bugs: the CLI prints the first as one
line without a traceback, and lets a bug keep its traceback.

The user's errors (:func:`is_user_error`) are a :class:`UserError`, an OSError (the file
system's refusals, which no check made beforehand can rule out) and a ValueError raised by
one of rover_mj's own checks: a ``raise`` statement in the package's code. A ValueError
that numpy, the standard library or a builtin raised inside the package's code (a shape
that does not fit, an ``int()`` of a string no check looked at) is a bug.

Every exception type of rover_mj can be pickled (a test pickles each one): an error raised
in a worker process (a process pool's, a Ray task's) reaches the user as the same one line
as in the command's own process; :func:`marked_checks` marks a check's ValueError as a
:class:`CheckError` in the worker, where its traceback still tells it from a bug.
"""

from __future__ import annotations

import contextlib
import dis
from pathlib import Path

__all__ = ["USER_ERRORS", "CheckError", "Interrupted", "OutputExistsError", "UserError",
           "is_user_error", "marked_checks"]

_PACKAGE = Path(__file__).resolve().parent
_RAISE = dis.opmap["RAISE_VARARGS"]


class UserError(Exception):
    """A mistake in the user's input (a file, an argument) described in words."""


class CheckError(UserError, ValueError):
    """A ValueError of one of rover_mj's checks, marked as the user's to fix where it
    leaves the process that raised it (:func:`marked_checks`)."""


class OutputExistsError(UserError, FileExistsError):
    """An output would overwrite something (a non-empty folder, a file where a folder
    goes) that the user did not ask to overwrite."""


class Interrupted(KeyboardInterrupt):
    """A Ctrl-C that stopped a run part-way, saying what was kept (its message)."""


# The exceptions that may be the user's; is_user_error says which are.
USER_ERRORS = (UserError, ValueError, OSError)


def is_user_error(exc: BaseException) -> bool:
    """Returns whether ``exc`` is the user's to fix (the module docstring): a UserError,
    an OSError, or a ValueError raised by a ``raise`` statement of rover_mj's code."""
    if isinstance(exc, UserError | OSError):
        return True
    return isinstance(exc, ValueError) and _raised_by_the_package(exc)


def _raised_by_the_package(exc: BaseException) -> bool:
    tb = exc.__traceback__
    if tb is None:
        return False
    while tb.tb_next is not None:
        tb = tb.tb_next
    code = tb.tb_frame.f_code
    try:
        inside = Path(code.co_filename).resolve().is_relative_to(_PACKAGE)
    except (OSError, ValueError):
        return False
    # The instruction that raised: a raise statement's, not a call's (a builtin or a C
    # function raising inside the package's frame).
    return inside and code.co_code[tb.tb_lasti] == _RAISE


@contextlib.contextmanager
def marked_checks():
    """Runs the body, raising a ValueError of rover_mj's own checks as a CheckError with
    the same message, so that it stays the user's after pickling (a worker's entry
    point); a bug's ValueError passes as it is."""
    try:
        yield
    except ValueError as exc:
        if isinstance(exc, UserError) or not _raised_by_the_package(exc):
            raise
        raise CheckError(str(exc)) from exc
