"""Reading a scenario file (TOML, with the standard library's ``tomllib``)."""

from __future__ import annotations

import dataclasses
import os
import tomllib
from pathlib import Path

from .limits import MAX_BYTES
from .schema import Scenario, ScenarioError, parse_scenario

__all__ = ["gallery", "load_scenario", "paper_path"]


def _scenarios_dir() -> Path:
    from rover_mj.assets import ASSETS_DIR

    return ASSETS_DIR / "scenarios"


def load_scenario(path: str | os.PathLike) -> Scenario:
    """Returns the validated scenario of the TOML file ``path``; a missing file, bad TOML
    or a bad key raise ScenarioError (one line naming the file and the key's path)."""
    if not isinstance(path, str | os.PathLike) or not str(path).strip():
        raise ScenarioError(f"a scenario is the path of a TOML file, got {path!r}")
    path = Path(path)
    try:
        with path.open("rb") as f:
            text = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the scenario ({exc.strerror or exc})"
                            ) from None
    if len(text) > MAX_BYTES:
        raise ScenarioError(f"{path}: is larger than a scenario may be ({MAX_BYTES >> 20} "
                            "MiB of TOML)")
    try:
        source = text.decode("utf-8")
        data = tomllib.loads(source)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: not a TOML file ({exc})") from None
    return dataclasses.replace(parse_scenario(data, str(path)), text=source)


def gallery() -> list[Path]:
    """Returns the scenario files shipped in ``assets/scenarios`` (sorted by name)."""
    return sorted(_scenarios_dir().glob("*.toml"))


def paper_path() -> Path:
    """Returns the path of ``assets/scenarios/paper.toml``."""
    return _scenarios_dir() / "paper.toml"
