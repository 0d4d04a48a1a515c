"""The paper's figures as PNG: Fig. 1 (running average, requests) and Fig. 2 (paths)."""

from __future__ import annotations

import os

import numpy as np

from rover_mj.physics import ROVER_COLORS, rover_rgb

__all__ = ["ROVER_RGB", "plot_running_average", "plot_paths", "save_figure"]

# One colour per rover, shared by plots and videos: the physics rovers' own (RGB in [0, 1],
# repeating past its end).
ROVER_RGB = rover_rgb(len(ROVER_COLORS))


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | os.PathLike) -> None:
    """Writes a matplotlib figure to a PNG atomically and closes it."""
    from rover_mj.io import atomic_open

    with atomic_open(path, "wb") as f:
        fig.savefig(f, format="png", dpi=110, bbox_inches="tight")
    _pyplot().close(fig)


def plot_running_average(with_intro, without_intro, *, title: str | None = None):
    """Returns Fig. 1: the team's running average of the broadcast signal over time, with and
    without introspection; dashed red lines at each request, a grey line at the change."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    t = np.arange(with_intro.running_average.shape[0])
    ax.plot(t, without_intro.running_average.mean(axis=1), color="0.45",
            label="without introspection")
    ax.plot(t, with_intro.running_average.mean(axis=1), color="tab:blue",
            label="with introspection")
    for i, r in enumerate(with_intro.requests):
        ax.axvline(r, color="red", ls="--", lw=1.2, label="request for assistance" if i == 0
                   else None)
    if with_intro.change_time is not None:
        ax.axvline(with_intro.change_time, color="black", lw=0.8, ls=":",
                   label="target first observed")
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("running average of team signal")
    ax.set_yscale("symlog", linthresh=0.01)
    ax.set_ylim(bottom=0.0)
    ax.axhspan(0.0, 0.01, color="0.92", zorder=0, label="LowReward (< 0.01)")
    ax.set_xlim(0, t[-1])
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or "Team performance with and without introspection")
    return fig


def _draw_paths(ax, record, label: str) -> None:
    from matplotlib.collections import LineCollection

    world = record.world
    xy = record.positions
    steps = xy.shape[0]
    ax.scatter(world.poi_xy[:, 0], world.poi_xy[:, 1], s=6 * world.poi_value, c="0.6",
               zorder=1)
    for i, rgb in enumerate(rover_rgb(xy.shape[1])):
        seg = np.stack([xy[:-1, i], xy[1:, i]], axis=1)
        alpha = np.linspace(0.12, 1.0, steps - 1)  # intensity rises with time
        colors = np.concatenate([np.tile(rgb, (steps - 1, 1)), alpha[:, None]], axis=1)
        ax.add_collection(LineCollection(seg, colors=colors, linewidths=1.3, zorder=2))
        ax.scatter(*xy[0, i], marker="x", color=rgb, s=40, zorder=3)
    tx, ty = world.target_xy
    ax.add_patch(_pyplot().Circle((tx, ty), record.obs_radius, fill=False, color="black",
                                  lw=1.8, zorder=4))
    ax.set_xlim(0, world.size)
    ax.set_ylim(0, world.size)
    ax.set_aspect("equal")
    ax.set_title(label, fontsize=10)


def plot_paths(with_intro, without_intro):
    """Returns Fig. 2: rover paths without (a) and with (b) introspection; starts marked x,
    colour intensity rising with time, the target circled in black."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 5))
    _draw_paths(axes[0], without_intro, "(a) introspection and querying disabled")
    req = with_intro.requests
    _draw_paths(axes[1], with_intro, "(b) introspection enabled"
                + (f": asked at t = {', '.join(map(str, req))} s" if req else ""))
    return fig
