"""Shared test set-up: headless rendering by default."""

import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

# A tag in the environment of this test run and of every process it starts (the xdist
# workers inherit the controller's): the Ray tests count only the processes that carry it,
# so that another run of the suite, or a user's Ray, on the same machine is not theirs.
RUN_TAG_VARIABLE = "ROVER_MJ_TEST_RUN"
os.environ.setdefault(RUN_TAG_VARIABLE, f"{os.getpid()}-{os.urandom(4).hex()}")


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


@pytest.fixture
def first_start(tmp_path):
    """The environment variables that make a command's run a first run on a new machine:
    HOME an empty folder (no ~/.ray/auth_token, no caches), Ray's temporary folder a new
    one (short: Ray's socket paths must stay under 108 bytes), removed afterwards, and
    TMPDIR ``tmp_path/tmp``."""
    import shutil
    import tempfile

    home, tmp = tmp_path / "home", tmp_path / "tmp"
    home.mkdir()
    tmp.mkdir()
    ray_tmp = tempfile.mkdtemp(prefix="rmj-ray-")
    try:
        yield {"HOME": str(home), "RAY_TMPDIR": ray_tmp, "TMPDIR": str(tmp)}
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)


# Files whose tests start local Ray clusters and count the Ray processes left afterwards:
# one xdist worker runs them one after another, so that no test sees another's cluster.
RAY_FILES = {"test_sweep.py", "test_stopping.py"}


# The groups that take longest on one worker, about longest first: they start first and
# the many short files fill in behind them, so that the two workers of scripts/test.sh end
# together (docs/speed.md has the figures). The first two (a worker each) compile different
# numba kernels from an empty cache, the training's episode kernel (tests/test_stopping.py)
# and the POMDP solver's, so that neither is compiled twice at once; test_realign.py, which
# trains the default preset on both cores, comes after the POMDP solver's tests and
# overlaps the Ray tests' waiting. The rest keep the order of collection.
SLOW_GROUPS = ["ray", "test_pomdp_solver.py", "test_realign.py", "test_envs_checkers.py",
               "test_interruption.py", "test_leftovers.py", "test_physics_backend.py",
               "test_pomdp_expertise.py", "test_pomdp_benchmarks.py", "test_reliability.py",
               "test_envs_copies.py", "test_learning_cli.py", "test_wheel.py",
               "test_envs_physics.py", "test_render.py", "test_envs_libraries.py",
               "test_envs_vector.py", "test_scenario_physics.py", "test_kernels.py"]


def pytest_configure(config):
    """Keeps the order of the groups that :func:`pytest_collection_modifyitems` sets:
    pytest-xdist would otherwise hand them out by their number of tests."""
    if hasattr(config.option, "loadscopereorder"):
        config.option.loadscopereorder = False


def group_of(item) -> str:
    name = item.path.name
    return "ray" if name in RAY_FILES else name


def pytest_collection_modifyitems(config, items):
    """Groups the tests for pytest-xdist's ``--dist loadgroup`` (scripts/test.sh): a file's
    tests on one worker (its module fixtures are made once), the Ray files together; the
    slow groups first (SLOW_GROUPS), each file's tests in their order."""
    import pytest

    rank = {g: i for i, g in enumerate(SLOW_GROUPS)}
    items.sort(key=lambda item: rank.get(group_of(item), len(rank)))
    for item in items:
        item.add_marker(pytest.mark.xdist_group(group_of(item)))


def default_sigint() -> None:
    """``preexec_fn`` for a command a test interrupts: SIGINT back to its default action,
    so that Python installs its KeyboardInterrupt handler even when the tests themselves
    run with SIGINT ignored (a shell's background job, ``nohup``)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


def spawn_cli(args: list[str]):
    """Starts ``rover-mj ARGS`` in a session of its own (so that a test can signal it, or
    its group), stderr piped, SIGINT at its default action (:func:`default_sigint`)."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.Popen([sys.executable, "-m", "rover_mj.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True, preexec_fn=default_sigint)


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (not gone, not a zombie)."""
    from pathlib import Path

    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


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
