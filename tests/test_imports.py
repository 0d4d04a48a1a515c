"""The layers of rover_mj: only the command line imports the command line, and the lower
layers load no heavy dependency."""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import modules_after

PACKAGE = Path(__file__).resolve().parents[1] / "rover_mj"
COMMAND_LINE = ("rover_mj.commands", "rover_mj.cli")


def module_name(path: Path) -> str:
    """Returns the dotted name of the module file ``path`` under rover_mj/."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(source: str, module: str, *, is_package: bool = False) -> set[str]:
    """Returns the absolute names of the modules (and the names from them) that the source
    of ``module`` imports anywhere: at the top, in function bodies, relatively, or through
    ``importlib.import_module`` and ``__import__`` with a literal name."""
    package = module if is_package else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1])
                base = f"{base}.{node.module}" if node.module else base
            else:
                base = node.module
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
        elif isinstance(node, ast.Call) and node.args and isinstance(
                node.args[0], ast.Constant) and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if name in ("import_module", "__import__"):
                names.add(node.args[0].value)
    return names


def reaches(name: str, targets) -> bool:
    return any(name == t or name.startswith(t + ".") for t in targets)


def test_the_walk_sees_imports_in_functions_relative_and_by_name():
    source = ("import os\n"
              "def f():\n    from ..commands import options\n"
              "class C:\n    def g(self):\n        from .. import cli\n"
              "def h():\n    return __import__('rover_mj.commands.train')\n"
              "def k():\n    import importlib\n"
              "    return importlib.import_module('rover_mj.cli')\n")
    names = imported(source, "rover_mj.sweep.run")
    assert {"rover_mj.commands", "rover_mj.commands.options", "rover_mj.cli",
            "rover_mj.commands.train"} <= names
    assert imported("from .options import ints", "rover_mj.commands",
                    is_package=True) == {"rover_mj.commands.options",
                                         "rover_mj.commands.options.ints"}
    assert not any(reaches(n, COMMAND_LINE) for n in imported(
        "from .commandsx import y\nimport rover_mj.client", "rover_mj.sweep.run"))


def test_no_module_outside_the_command_line_imports_it():
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 50
    offenders = []
    for path in files:
        module = module_name(path)
        if reaches(module, COMMAND_LINE):
            continue
        names = imported(path.read_text(), module, is_package=path.name == "__init__.py")
        offenders += [f"{module} imports {n}" for n in sorted(names)
                      if reaches(n, COMMAND_LINE)]
    assert offenders == []


def test_the_domain_loads_neither_gymnasium_nor_torch():
    heavy = ["gymnasium", "torch", "pettingzoo", "mujoco", "rover_mj.envs"]
    assert modules_after("import rover_mj.domain", heavy) == []
    assert modules_after("import rover_mj.mission.spec", ["gymnasium", "torch"]) == []
    assert modules_after("import rover_mj.envs, gymnasium; "
                         "gymnasium.spec('rover_mj/RoverExploration-v0')", ["torch"]) == []
