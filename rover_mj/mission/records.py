"""Mission records on disk: every field of a list of :class:`MissionRecord`, in one ``.npz``.

``rover-mj experiment --save-records`` writes both arms of every team, so that videos and
figures of any team are made from the missions that produced the tables, without running
them again (``scripts/render_missions.py --records``).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import numpy as np

from rover_mj.domain import World

from .mission import MissionRecord

__all__ = ["load_records", "save_records"]

_ARRAYS = [f.name for f in dataclasses.fields(MissionRecord)
           if f.name not in ("world", "introspection", "change_time", "update_time",
                             "obs_radius", "coupling")]
_WORLD = [f.name for f in dataclasses.fields(World)]
_NONE = -1  # change_time or update_time that never came
# Fields that records written before them lack, and the tuples among them.
_OPTIONAL = ("on_objective", "moved_out", "replan_seconds", "adjust_times", "adjust_seconds")
_TUPLES = ("replan_seconds", "adjust_times", "adjust_seconds")


def save_records(path: str | os.PathLike, records: list[MissionRecord]) -> None:
    """Writes ``records`` to ``path`` (.npz, compressed), atomically."""
    from rover_mj.io import atomic_open

    arrays: dict[str, np.ndarray] = {"count": np.array(len(records))}
    for k, rec in enumerate(records):
        for name in _ARRAYS:
            if getattr(rec, name) is not None:
                arrays[f"{k}/{name}"] = getattr(rec, name)
        for name in _WORLD:
            arrays[f"{k}/world.{name}"] = np.asarray(getattr(rec.world, name))
        arrays[f"{k}/scalars"] = np.array([
            rec.introspection, _NONE if rec.change_time is None else rec.change_time,
            _NONE if rec.update_time is None else rec.update_time], dtype=np.int64)
        arrays[f"{k}/obs_radius"] = np.array(rec.obs_radius)
        arrays[f"{k}/coupling"] = np.array(rec.coupling)
    with atomic_open(path, "wb") as f:
        np.savez_compressed(f, **arrays)


def load_records(path: str | os.PathLike) -> list[MissionRecord]:
    """Returns the records that :func:`save_records` wrote to ``path``; a missing or
    damaged file raises ValueError naming it."""
    path = Path(path)
    try:
        with np.load(path) as z:
            n = int(z["count"])
            out = []
            for k in range(n):
                parts = {name: z[f"{k}/world.{name}"] for name in _WORLD}
                world = World(**{name: a[()] if a.ndim == 0 else a for name, a in parts.items()})
                intro, change, update = (int(v) for v in z[f"{k}/scalars"])
                out.append(MissionRecord(
                    world=world, introspection=bool(intro),
                    **{name: tuple(z[f"{k}/{name}"].tolist()) if name in _TUPLES
                       else z[f"{k}/{name}"] for name in _ARRAYS
                       if f"{k}/{name}" in z or name not in _OPTIONAL},
                    change_time=None if change == _NONE else change,
                    update_time=None if update == _NONE else update,
                    obs_radius=float(z[f"{k}/obs_radius"]),
                    coupling=int(z[f"{k}/coupling"]) if f"{k}/coupling" in z else 1))
    except (OSError, KeyError, ValueError, EOFError) as exc:
        raise ValueError(f"{path}: not a file of mission records ({exc})") from None
    return out
