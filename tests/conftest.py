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
