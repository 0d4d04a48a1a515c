"""Ends a local Ray's processes when the sweep that started them is gone.

Run as ``python reaper.py NAME=TOKEN`` (by :func:`rover_mj.sweep.engine.ray_session`, as a
script: it imports nothing of rover_mj), in a session of its own, with a pipe on stdin
whose other end only the sweep holds. Every process of a Ray that the sweep starts has
NAME=TOKEN in its environment (the variable is set while Ray starts, and its workers
inherit it). When the pipe ends (the sweep closed it after shutting Ray down, or died,
however it was killed) this process kills every process of this user whose environment
(as it was at its start, /proc/PID/environ) holds NAME=TOKEN, until none is left.
"""

import os
import signal
import sys
import time


def marked(entry: bytes) -> list[int]:
    """Returns the ids of the processes whose environment holds ``entry`` (NAME=TOKEN)."""
    found = []
    for name in os.listdir("/proc"):
        if not name.isdigit() or int(name) == os.getpid():
            continue
        try:
            with open(f"/proc/{name}/environ", "rb") as f:
                if entry in f.read().split(b"\0"):
                    found.append(int(name))
        except OSError:  # gone, or another user's
            continue
    return found


def main() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    entry = sys.argv[1].encode()
    sys.stdin.buffer.read()  # until the sweep closes the pipe or is gone
    deadline = time.monotonic() + 30
    while (pids := marked(entry)) and time.monotonic() < deadline:
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        time.sleep(0.1)


if __name__ == "__main__":
    main()
