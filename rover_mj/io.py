"""Outputs that are never half-written: atomic file writes, output checks made before any
computation, a lock per output folder, staged results with a completion marker, digests
and provenance."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

from rover_mj.errors import OutputExistsError, UserError

__all__ = [
    "Staging",
    "atomic_open",
    "check_digest",
    "check_input_file",
    "check_out_dir",
    "check_output_file",
    "file_digest",
    "locked_out_dir",
    "prepare_out_dir",
    "provenance",
    "set_command_line",
    "sibling_staging",
    "to_json",
    "write_json",
    "write_npz",
    "write_text",
]


_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w") -> Iterator[IO[Any]]:
    """Yields a temporary file beside ``path`` that replaces ``path`` only on success.

    On any exception (Ctrl-C included) the temporary file is removed and ``path`` is
    untouched.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0600 is for secrets, not results
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` atomically."""
    with atomic_open(path, "w") as f:
        f.write(text)


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Writes ``obj`` as indented, strict JSON to ``path`` atomically (see :func:`to_json`)."""
    write_text(path, to_json(obj, indent=2) + "\n")


def to_json(obj: Any, *, other=None, **kwargs) -> str:
    """Returns strict JSON text for ``obj``: numpy values as Python ones, paths as
    strings, and NaN or infinite numbers (which JSON lacks) as null. Any other object is
    ``other(x)`` (default: a TypeError)."""
    return json.dumps(_strict(obj, other), sort_keys=True, allow_nan=False, **kwargs)


def _strict(x: Any, other) -> Any:
    if isinstance(x, dict):
        return {k: _strict(v, other) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_strict(v, other) for v in x]
    if isinstance(x, np.ndarray):
        return _strict(x.tolist(), other)
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, Path):
        return str(x)
    if x is None or isinstance(x, bool | int | float | str):
        return x
    if other is not None:
        return _strict(other(x), None)
    raise TypeError(f"not JSON serializable: {type(x).__name__}")


def write_npz(path: str | os.PathLike, **arrays: np.ndarray) -> None:
    """Writes arrays to an ``.npz`` at ``path`` atomically (loadable with allow_pickle=False).
    A Ctrl-C during the write is taken once the archive is whole (and then nothing is
    written): one taken inside zipfile's constructor left a half-made ZipFile whose
    finaliser printed a traceback at exit."""
    from rover_mj.processes import sigint_deferred

    with atomic_open(path, "wb") as f, sigint_deferred():
        np.savez(f, **arrays)


# ---------------------------------------------------------------------------- paths
# Leftovers of an interrupted run that a folder may hold and still count as empty: the
# temporary files of atomic_open and the staging folder of OutputFolder.
STAGING = ".incomplete"


def _is_leftover(p: Path) -> bool:
    return p.name == STAGING or (p.name.startswith(".") and p.name.endswith(".tmp"))


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _probe_writable(folder: Path, what: str) -> None:
    # os.access says yes to root even on a read-only mount: try a real file instead.
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise UserError(f"{what}: cannot write in {folder} ({exc.strerror or exc})") from None


def _check_output_location(path: Path, what: str) -> None:
    base = _nearest_existing(path)
    if not base.is_dir():
        raise UserError(f"{what}: {base} is a file, so {path} cannot be created under it")
    _probe_writable(base, what)


def check_output_file(path: str | os.PathLike, what: str) -> Path:
    """Returns ``path`` after checking, without creating anything, that a file can be
    written there: not a folder, its folder writable or creatable. Raises UserError."""
    path = _nonempty(path, what, "a file")
    if path.is_dir():
        raise UserError(f"{what}: {path} is a folder, not a file")
    _check_output_location(path.parent if path.exists() else path, what)
    return path


def _nonempty(path: str | os.PathLike, what: str, kind: str) -> Path:
    if os.fspath(path) == "":  # Path("") would be the current folder
        raise UserError(f"{what} is empty; name {kind}")
    return Path(path)


def check_input_file(path: str | os.PathLike, what: str) -> Path:
    """Returns ``path`` after checking that it is an existing, readable file."""
    path = _nonempty(path, what, "a file")
    if path.is_dir():
        raise UserError(f"{what}: {path} is a folder, not a file")
    if not path.is_file():
        raise FileNotFoundError(f"{what}: {path}: no such file")
    if not os.access(path, os.R_OK):
        raise UserError(f"{what}: {path} cannot be read")
    return path


def check_out_dir(path: str | os.PathLike, *, overwrite: bool, what: str = "--out") -> Path:
    """Returns ``path`` after checking, without creating anything, that it can become the
    output folder: a writable folder (or one that can be created) that is empty of
    anything but an interrupted run's leftovers, unless ``overwrite``. Raises UserError."""
    path = _nonempty(path, what, "a folder")
    if path.exists() and not path.is_dir():
        raise OutputExistsError(f"{what}: {path} exists and is not a folder")
    if path.is_dir():
        if not overwrite and any(not _is_leftover(p) for p in path.iterdir()):
            raise OutputExistsError(f"{what}: {path} is not empty; pass --overwrite to write "
                                    "into it")
        _probe_writable(path, what)
    else:
        _check_output_location(path, what)
    return path


def prepare_out_dir(path: str | os.PathLike, *, overwrite: bool) -> Path:
    """Returns ``path`` as a Path, created; refuses a non-empty folder unless ``overwrite``
    (see :func:`check_out_dir`)."""
    path = check_out_dir(path, overwrite=overwrite)
    path.mkdir(parents=True, exist_ok=True)
    return path


# ---------------------------------------------------------------------------- digests
def file_digest(path: str | os.PathLike) -> str:
    """Returns ``"sha256:<hex>"`` of the file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return f"sha256:{h.hexdigest()}"


def read_marker(path: Path, folder_kind: str) -> Any:
    """Returns the parsed JSON of a folder's completion marker ``path``, or raises
    FileNotFoundError (missing: not ``folder_kind``, or an interrupted run) or ValueError
    (not valid JSON) naming it."""
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (not {folder_kind}, or an interrupted run)")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON (truncated?): {exc}") from None


def check_digest(path: Path, record: dict, record_path: Path) -> None:
    """Raises ValueError unless ``path``'s digest is the one ``record["files"]`` holds."""
    files = record.get("files")
    want = files.get(path.name) if isinstance(files, dict) else None
    if not isinstance(want, str):
        raise ValueError(f"{record_path}: records no digest of {path.name}")
    if file_digest(path) != want:
        raise ValueError(f"{path}: its digest is not the one {record_path.name} records "
                         f"(from another run, or changed since)")


# ---------------------------------------------------------------------------- provenance
_COMMAND_LINE: list[str] | None = None


def set_command_line(argv: list[str] | None) -> None:
    """Records the command line that provenance() reports (the CLI calls this)."""
    global _COMMAND_LINE
    _COMMAND_LINE = None if argv is None else ["rover-mj", *argv]


def provenance() -> dict:
    """Returns what made an output: the command line and the versions that ran it."""
    import sys

    import mujoco

    from rover_mj import __version__

    return {
        "command_line": list(_COMMAND_LINE) if _COMMAND_LINE is not None else list(sys.argv),
        "rover_mj_version": __version__,
        "mujoco_version": mujoco.__version__,
        "numpy_version": np.__version__,
        "python_version": sys.version.split()[0],
    }


# ---------------------------------------------------------------------------- output folders
_HELD: dict[Path, int] = {}


def sibling_staging(path: str | os.PathLike) -> Path:
    """Returns the hidden folder beside a new output folder ``path`` where its files are
    staged, and that locks it, until the folder is made: ``.NAME.incomplete``."""
    path = Path(path)
    return path.parent / f".{path.name}{STAGING}"


def _lock(folder: Path, out: Path) -> int:
    """Returns a descriptor of ``folder`` holding its exclusive lock, or raises UserError
    naming the output folder ``out`` when another process holds it."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise UserError(f"{out}: another rover-mj process is writing into this folder") \
            from None
    return fd


@contextlib.contextmanager
def locked_out_dir(path: str | os.PathLike, *, overwrite: bool) -> Iterator[Path]:
    """Checks ``path`` (:func:`check_out_dir`) and holds an exclusive lock on it: a second
    writer into the same folder is refused at once (UserError). Re-entrant within a
    process.

    A folder that does not exist yet is not made here: its lock is the hidden folder
    :func:`sibling_staging` beside it, where :class:`Staging` stages its files, and the
    folder appears when the files are committed (or written). A run killed before then
    leaves no empty output folder, only that hidden one, which the next run into ``path``
    takes over and removes; it is removed when the block ends. A folder that the block
    made is removed again if it is still empty when the block fails."""
    path = check_out_dir(path, overwrite=overwrite)
    key = path.resolve()
    if key in _HELD:
        _HELD[key] += 1
        try:
            yield path
        finally:
            _HELD[key] -= 1
        return
    created = not path.exists()
    side = sibling_staging(path)
    fds: list[int] = []
    try:
        if created:
            path.parent.mkdir(parents=True, exist_ok=True)
            side.mkdir(exist_ok=True)
        else:
            fds.append(_lock(path, path))
        if side.is_dir():  # a new folder's lock, or a killed run's leftover
            fds.append(_lock(side, path))
    except BaseException:
        for fd in fds:
            os.close(fd)
        # Stopped (a Ctrl-C, SIGTERM) between making the hidden folder and locking it: the
        # folder is removed where no other process holds it.
        if created and side.is_dir():
            _remove_unheld(side)
        raise
    _HELD[key] = 1
    ok = False
    try:
        yield path
        ok = True
    finally:
        del _HELD[key]
        try:
            shutil.rmtree(side, ignore_errors=True)
            if not ok and created and path.is_dir() and not any(path.iterdir()):
                path.rmdir()
        finally:
            for fd in fds:
                os.close(fd)


def _remove_unheld(folder: Path) -> None:
    """Removes ``folder`` if no process holds its lock (:func:`_lock`)."""
    try:
        fd = _lock(folder, folder)
    except (UserError, OSError):
        return  # another process holds it, or it is gone
    try:
        shutil.rmtree(folder, ignore_errors=True)
    finally:
        os.close(fd)


class Staging:
    """The files of one result, written into a hidden staging folder and moved into the
    output folder together by :meth:`commit`, which writes the completion marker (a JSON
    record with each file's digest) last. An interrupted run thus leaves either the old
    complete result (killed before the commit) or a folder without a marker (killed
    during it), never a marker beside files it does not describe. Use inside
    :func:`locked_out_dir`, as a context manager that empties the staging folder when
    the block fails. An output folder that does not exist yet is staged beside it
    (:func:`sibling_staging`) and made by the commit."""

    def __init__(self, out: Path, marker: str):
        self.out, self.marker = Path(out), marker
        self.dir = self.out / STAGING if self.out.is_dir() else sibling_staging(self.out)
        self.dir.mkdir(parents=True, exist_ok=True)
        _empty(self.dir)  # a killed run's files
        self.names: list[str] = []

    def __enter__(self) -> Staging:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is not None:  # a failed or interrupted run: the old result stays as it was
            self._discard()

    def _discard(self) -> None:
        """Empties the staging folder, and removes it where it is the run's own (inside
        the output folder: a sibling's is kept for the next run to take over)."""
        _empty(self.dir)
        if self.dir.parent == self.out:
            shutil.rmtree(self.dir, ignore_errors=True)

    def path(self, name: str) -> Path:
        """Returns where to write the file ``name`` (then write it atomically)."""
        if name == self.marker or "/" in name:
            raise ValueError(f"cannot stage {name!r}")
        self.names.append(name)
        return self.dir / name

    def commit(self, record: dict) -> dict:
        """Moves the staged files into place and writes ``record`` plus ``files`` (name:
        digest) as the marker; removes the leftovers of interrupted runs. Returns the
        record written."""
        record = dict(record)
        record["files"] = {n: file_digest(self.dir / n) for n in sorted(set(self.names))}
        self.out.mkdir(exist_ok=True)
        (self.out / self.marker).unlink(missing_ok=True)
        for name in record["files"]:
            os.replace(self.dir / name, self.out / name)
        for p in self.out.iterdir():
            if p.name != STAGING and _is_leftover(p):
                p.unlink(missing_ok=True)
        write_json(self.out / self.marker, record)
        self._discard()
        return record


def _empty(folder: Path) -> None:
    """Removes what ``folder`` holds (not the folder: it may be a held lock)."""
    for p in folder.iterdir():
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
