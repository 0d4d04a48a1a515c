"""Writes the largest scenario file the limits allow (rover_mj/scenario/limits.py): every
list at its cap, a valid world, padded to the size cap; ``rover-mj scenario check`` of it
is the limits' measure (docs/scenarios.md, "Limits").

    python scripts/largest_scenario.py OUT.toml
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from rover_mj.scenario.limits import (
    MAX_BYTES,
    MAX_CHANGES,
    MAX_OBSTACLES,
    MAX_POIS,
    MAX_TERRAIN,
)
from rover_mj.scenario.schema import MAX_ROVERS


def text() -> str:
    rng = np.random.default_rng(0)
    size = 1000.0
    n_blocked = 16
    # Obstacles on a grid in the east half, the POIs and the rovers in the west half.
    cells = [(500.0 + 30.0 * (i % 16) + 10.0, 20.0 + 60.0 * (i // 16)) for i in range(256)]
    obstacles = cells[:MAX_OBSTACLES - n_blocked]
    blocked = cells[MAX_OBSTACLES - n_blocked:MAX_OBSTACLES]
    lines = ['name = "largest"', "[arena]", f"size = {size}", "obstacles = ["]
    lines += [f"  {{ centre = [{x}, {y}], size = [4.0, 2.0], yaw = {rng.uniform(-90, 90):.3f} }},"
              for x, y in obstacles]
    lines += ["]", "terrain = ["]
    lines += [f"  {{ shape = 'disc', centre = [{x:.3f}, {y:.3f}], radius = 3.0, friction = 0.5 }},"
              for x, y in rng.uniform([20, 20], [480, 980], (MAX_TERRAIN, 2))]
    lines += ["]", "[pois]", "target = 0", "points = ["]
    lines += [f"  {{ xy = [{x:.3f}, {y:.3f}], value = {v:.3f} }},"
              for (x, y), v in zip(rng.uniform([10, 10], [490, 990], (MAX_POIS, 2)),
                                   rng.uniform(1, 10, MAX_POIS), strict=True)]
    lines += ["]", "[team]", f"count = {MAX_ROVERS}", "poses = ["]
    lines += [f"  {{ xy = [{100.0 + 5 * (i % 8)}, {100.0 + 5 * (i // 8)}], heading = 0.0 }},"
              for i in range(MAX_ROVERS)]
    lines += ["]", "rovers = [" + ", ".join(["{ speed = 1.0, obs_radius = 4.0 }"] * MAX_ROVERS)
              + "]", "[mission]", "duration = 1000"]
    for k in range(MAX_CHANGES):
        lines.append("[[mission.changes]]")
        if k < n_blocked:
            x, y = blocked[k]
            lines += ["kind = 'blocked'", f"trigger = {k}",
                      f"obstacle = {{ centre = [{x}, {y}], size = [4.0, 2.0] }}"]
        else:
            lines += ["kind = 'values'", f"trigger = {k}", f"pois = [{k % MAX_POIS}]",
                      "values = [2.0]"]
    body = "\n".join(lines) + "\n"
    pad = MAX_BYTES - len(body.encode()) - len('description = ""\n')
    return f'description = "{"x" * pad}"\n' + body


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", metavar="OUT.toml", help="the file to write")
    args = ap.parse_args(argv)
    out = text()
    assert len(out.encode()) == MAX_BYTES
    with open(args.out, "w") as f:
        f.write(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
