"""rover-mj: the command line.

Every command that reports figures accepts ``--json`` and then prints one JSON object as
its last line. User mistakes (bad arguments, bad files: rover_mj.errors.is_user_error) go
to stderr as one line and exit with status 2, without a traceback; a bug keeps its
traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys

from .errors import USER_ERRORS, UserError, is_user_error
from .processes import STOPS

# Each module has ``register(subparsers, common)``, adding parsers whose ``func(args)``
# returns a dict of figures (or None). Modules import their heavy dependencies lazily.
COMMAND_MODULES = [
    "rover_mj.commands.train",
    "rover_mj.commands.pomdp",
    "rover_mj.commands.mission",
    "rover_mj.commands.experiment",
    "rover_mj.commands.view",
    "rover_mj.commands.sweep",
    "rover_mj.commands.bench",
    "rover_mj.commands.scenario",
]


class DefaultOnceFormatter(argparse.HelpFormatter):
    """Ends an option's help with "(default: X)" where the option has a default X that its
    help does not state already (in words with "default", or as "(X)" / "(X; ..." / "(X:
    ...") and that says something: not for a flag (on or off), nor for no value (None, an
    empty list), which the help describes in words where it matters."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if (action.nargs == 0 or default is None or default is argparse.SUPPRESS
                or default in ([], ()) or "default" in text):
            return text
        shown = default_text(default)
        if re.search(rf"\({re.escape(shown)}[;:)]", text):
            return text
        return f"{text} (default: {shown.replace('%', '%%')})"


def default_text(value) -> str:
    """A default as a user would type it: 300 for 300.0, "1 256" for [1, 256]."""
    if isinstance(value, (list, tuple)):
        return " ".join(map(default_text, value))
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr (no usage block), status 2, and
    whose help states each default once (:class:`DefaultOnceFormatter`); the parsers of
    the commands are of this class too."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", DefaultOnceFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())}\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of every command; with ``command`` the name of a module of
    COMMAND_MODULES ("pomdp"), only that module's commands (their imports alone: a small
    command starts in less time and memory)."""
    common = OneLineParser(add_help=False)
    common.add_argument("--json", action="store_true",
                        help="print one JSON object with the figures as the last line")
    parser = OneLineParser(prog="rover-mj", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    chosen = [m for m in COMMAND_MODULES if m.rsplit(".", 1)[1] == command]
    for name in chosen or COMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:
                raise
            continue  # a command not written yet
        module.register(sub, common)
    return parser


def _take_ctrl_c(signum, frame):
    STOPS.append(signum)  # the Ctrl-Cs and SIGTERMs this command took (see main)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Runs the command line ``argv`` (default: sys.argv[1:]); returns the exit status.
    SIGTERM (kill, timeout, a scheduler) stops the command as a Ctrl-C does: one line,
    nothing half-written, the workers stopped (exit status 143)."""
    import threading

    term = signal.getsignal(signal.SIGTERM)
    take = term == signal.SIG_DFL and threading.current_thread() is threading.main_thread()
    if take:
        signal.signal(signal.SIGTERM, _take_ctrl_c)
    try:
        return _main(argv)
    finally:
        if take:
            signal.signal(signal.SIGTERM, term)


def _main(argv: list[str] | None) -> int:
    from .processes import quiet_resource_tracker

    STOPS.clear()  # a command run before in this process (a library's caller) is done

    command = "rover-mj"
    quiet_resource_tracker()  # a worker pool's: before any semaphore of the spawn context
    # Python's Ctrl-C handler, which also notes the Ctrl-C: a KeyboardInterrupt raised
    # inside a C extension's import comes out as another error (numpy's ImportError, its
    # cause lost), which is then said as the interruption it was.
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _take_ctrl_c)
    try:
        words = sys.argv[1:] if argv is None else argv
        parser = build_parser(words[0] if words else None)
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # --help (0) or a refused argument (2, one line printed)
            return exc.code if isinstance(exc.code, int) else 2
        command = " ".join(["rover-mj"] + [getattr(args, k) for k in (
            "command", "pomdp_command", "target") if getattr(args, k, None)])
        from .io import set_command_line, to_json

        set_command_line(list(words))
        try:
            result = args.func(args)
        except USER_ERRORS as exc:
            if not is_user_error(exc):
                raise  # a bug: its traceback
            print(f"{command}: error: {_one_line(exc)}", file=sys.stderr)
            return 2
        except MemoryError:
            print(f"{command}: error: out of memory; ask for a smaller run", file=sys.stderr)
            return 2
        if getattr(args, "json", False):
            print(to_json(result if result is not None else {}, other=_plain))
        if getattr(args, "exit_at_once", False) and argv is None:  # the program itself
            # mujoco.viewer's window and GL teardown can crash the interpreter's own
            # shutdown after a viewer has run (a segmentation fault in about a third of
            # the runs under Xvfb): everything is printed, so end the process here.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        return 0
    except KeyboardInterrupt as exc:  # an Interrupted says what was kept
        print(f"{command}: interrupted{f': {exc}' if str(exc) else ''}", file=sys.stderr)
        return _interrupted_status()
    except Exception:
        if not STOPS:
            raise
        print(f"{command}: interrupted", file=sys.stderr)
        return _interrupted_status()


def _interrupted_status() -> int:
    """128 + the signal that stopped the command: 130 for a Ctrl-C, 143 for SIGTERM."""
    # CPython notes a KeyboardInterrupt that leaves code run by exec() or eval() of a
    # string (a dataclass's or namedtuple's generated methods, made while modules import)
    # as unhandled, and the next such call clears the note. Under ``python -m`` a note
    # left when the interpreter ends makes it kill itself by SIGINT, whatever status the
    # command returned (a training stopped in its first moments ended so in 3 of 13 runs).
    # This one is handled: clear the note.
    eval("None")
    return 128 + (STOPS[-1] if STOPS else signal.SIGINT)


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.strerror and not isinstance(exc, UserError):
        text = exc.strerror + (f": {exc.filename}" if exc.filename else "")
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _plain(x):
    item = getattr(x, "item", None)
    if callable(item):
        return item()
    tolist = getattr(x, "tolist", None)
    if callable(tolist):
        return tolist()
    return str(x)


if __name__ == "__main__":
    sys.exit(main())
