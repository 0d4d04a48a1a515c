"""Shared test set-up: headless rendering by default."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")


def modules_after(imports: str, candidates) -> list[str]:
    """Returns which of the module names ``candidates`` a fresh Python has loaded after
    running ``imports`` (a line of import statements), sorted."""
    import ast
    import subprocess
    import sys

    code = f"import sys\n{imports}\nprint(sorted(set({sorted(candidates)!r}) & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    return ast.literal_eval(out.stdout.strip())


def require(name: str):
    """Returns the module ``name``, skipping the test only where it is not installed: an
    installed module that fails to import fails the test."""
    import importlib
    import importlib.util

    import pytest

    if importlib.util.find_spec(name) is None:
        pytest.skip(f"{name} is not installed (pip install -e '.[dev]')")
    return importlib.import_module(name)


# Files whose tests start local Ray clusters and count the Ray processes left afterwards:
# one xdist worker runs them one after another, so that no test sees another's cluster.
RAY_FILES = {"test_sweep.py", "test_stopping.py"}


def pytest_collection_modifyitems(config, items):
    """Groups the tests for pytest-xdist's ``--dist loadgroup`` (scripts/test.sh): a file's
    tests on one worker (its module fixtures are made once), the Ray files together."""
    import pytest

    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group("ray" if name in RAY_FILES else name))


def default_sigint() -> None:
    """``preexec_fn`` for a command a test interrupts: SIGINT back to its default action,
    so that Python installs its KeyboardInterrupt handler even when the tests themselves
    run with SIGINT ignored (a shell's background job, ``nohup``)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def descendants(pid: int | None) -> set[int]:
    """The process ids below ``pid`` (none for None), from /proc."""
    from pathlib import Path

    out: set[int] = set()
    todo = [] if pid is None else [pid]
    while todo:
        p = todo.pop()
        try:
            tasks = os.listdir(f"/proc/{p}/task")
        except FileNotFoundError:
            continue
        for t in tasks:
            try:
                kids = Path(f"/proc/{p}/task/{t}/children").read_text().split()
            except (FileNotFoundError, ProcessLookupError):
                continue
            for k in map(int, kids):
                if k not in out:
                    out.add(k)
                    todo.append(k)
    return out
