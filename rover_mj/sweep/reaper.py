"""Ends a local Ray's processes when the sweep that started them is gone.

Run as ``python reaper.py NAME=TOKEN`` by :func:`rover_mj.sweep.engine.ray_session` (as a
script: it imports nothing of rover_mj), in a session of its own, with a pipe on stdin
whose other end only the sweep holds. The processes of the Ray that the sweep starts have
NAME=TOKEN in their environment (the variable is set while Ray starts); theirs are the
processes below them. While the pipe is open this process notes, once a second, every
process that is the Ray's: marked when first seen (a process's environment as it was at
its start, /proc/PID/environ; a Ray agent's was seen to read empty later on), or below
one that is. When the pipe ends (the sweep closed it after shutting Ray down, or died,
however it was killed) it kills every one still alive, and any new, until none is left.
"""

import os
import select
import signal
import sys
import time

Process = tuple[int, int]  # (pid, start time): a pid alone may be another's later


def processes() -> dict[Process, int]:
    """Returns {(pid, start time): parent pid} of the live processes."""
    table = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:  # gone
            continue
        if fields[0] != "Z":
            table[(int(name), int(fields[19]))] = int(fields[1])
    return table


def has(pid: int, entry: bytes) -> bool:
    try:
        with open(f"/proc/{pid}/environ", "rb") as f:
            return entry in f.read().split(b"\0")
    except OSError:  # gone, or another user's
        return False


def note(ours: set[Process], seen: set[Process], entry: bytes, sweep: int) -> None:
    """Adds to ``ours`` the live processes that are the Ray's. ``seen``: those looked at
    before, whose environment is read again only if the sweep is their parent (one may
    have been seen between its fork and its exec)."""
    table = processes()
    pids = {pid for pid, _ in ours}
    for p in sorted(table):
        if p in ours or p[0] == os.getpid():
            continue
        if table[p] in pids or ((p not in seen or table[p] == sweep) and has(p[0], entry)):
            ours.add(p)
            pids.add(p[0])
        seen.add(p)


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    entry, sweep = sys.argv[1].encode(), os.getppid()
    ours: set[Process] = set()
    seen: set[Process] = set()
    while not select.select([0], [], [], 1.0)[0] or os.read(0, 1 << 16):
        note(ours, seen, entry, sweep)
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        note(ours, seen, entry, sweep)
        alive = ours & set(processes())
        if not alive:
            return
        for pid, _ in alive:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        time.sleep(0.1)


if __name__ == "__main__":
    main()
