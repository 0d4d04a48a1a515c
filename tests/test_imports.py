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


# The house, from the ground up: a module may import its own floor and those below, never
# one above (no arrow runs back up, so no import cycle between packages). The top-level
# modules (checks, errors, io, processes, progress, tables, ...) are the ground floor.
FLOORS = (
    ("domain",),
    ("physics", "pomdp", "learning", "render"),
    ("mission",),
    ("scenario",),
    ("envs", "sweep"),
    ("bench",),
    ("commands", "cli", "__main__"),
)


def floor(module: str) -> int:
    """Returns the floor of the dotted ``module`` of rover_mj (0: the top-level modules
    below every package)."""
    part = module.split(".")[1] if "." in module else ""
    for i, names in enumerate(FLOORS, start=1):
        if part in names:
            return i
    return 0  # a top-level module, or a name of rover_mj itself (__version__)


# The one known arrow back up, each import of it inside a function: the training world of a
# scenario (rover_mj.learning.world) reads the scenario's TOML that TrainConfig keeps and
# applies its changes' objectives. To be removed by passing the resolved TrainingWorld down
# from the scenario's floor; listed here so that no other arrow joins it unseen.
KNOWN_ARROWS_UP = {("rover_mj.learning.world", "rover_mj.scenario"),
                   ("rover_mj.learning.world", "rover_mj.mission.changes")}


def arrow(module: str, name: str) -> tuple[str, str]:
    """Returns (module, the package or module of ``name`` that KNOWN_ARROWS_UP names)."""
    for known, target in KNOWN_ARROWS_UP:
        if module == known and (name == target or name.startswith(target + ".")):
            return known, target
    return module, name


def test_no_import_runs_back_up_the_house():
    floors = {module_name(p) for p in PACKAGE.rglob("*.py")}
    packages = {m.split(".")[1] for m in floors if m.count(".") >= 1}
    named = {n for names in FLOORS for n in names}
    # Every package has its floor (a new one must be given its place).
    assert {p for p in packages if (PACKAGE / p).is_dir()} <= named
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = module_name(path)
        for name in imported(path.read_text(), module, is_package=path.name == "__init__.py"):
            if name.startswith("rover_mj.") and floor(name) > floor(module) \
                    and arrow(module, name) not in KNOWN_ARROWS_UP:
                offenders.append(f"{module} (floor {floor(module)}) imports {name} "
                                 f"(floor {floor(name)})")
    assert sorted(set(offenders)) == []


def test_the_walk_finds_an_arrow_back_up():
    """The rule bites: the import the mission's specification had of the scenario."""
    names = imported("def f():\n    from rover_mj.scenario import load_scenario\n",
                     "rover_mj.mission.spec")
    assert any(floor(n) > floor("rover_mj.mission.spec") for n in names)
    assert floor("rover_mj.scenario.merge") > floor("rover_mj.mission.params")
    assert floor("rover_mj.errors") == 0 < floor("rover_mj.domain.angles")


def test_no_private_name_is_imported_across_packages():
    """A name ``_x`` (a module or an attribute) is its package's own: another package
    imports only public ones."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = module_name(path)
        home = module.split(".")[:2]
        for name in imported(path.read_text(), module, is_package=path.name == "__init__.py"):
            parts = name.split(".")
            if parts[0] != "rover_mj" or parts[:2] == home:
                continue
            if any(p.startswith("_") and not p.startswith("__") for p in parts):
                offenders.append(f"{module} imports {name}")
    assert offenders == []


def test_the_command_line_builds_its_flags_without_the_heavy_packages():
    """The flags come from the one table of the mission's parameters, whose dataclasses
    load without numba, the POMDP toolkit, torch or Ray."""
    assert modules_after("from rover_mj import cli; cli.build_parser()",
                         ["numba", "rover_mj.pomdp", "torch", "ray", "mujoco"]) == []
