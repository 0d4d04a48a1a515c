"""The renderer on MuJoCo's public GL API: same pixels as mujoco.Renderer, no private
attributes of it used anywhere."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np

from rover_mj.domain import DomainConfig
from rover_mj.physics import build_scene
from rover_mj.render import make_renderer

PACKAGE = Path(__file__).resolve().parents[1] / "rover_mj"


def test_no_private_attribute_of_mujoco_renderer_is_used():
    hits = [f"{p.relative_to(PACKAGE)}: {m.group()}" for p in PACKAGE.rglob("*.py")
            for m in re.finditer(r"\._(gl|mjr)_context\b", p.read_text())]
    assert hits == []


def test_frames_match_mujoco_renderer_and_the_contexts_are_public():
    model = build_scene(DomainConfig(n_rovers=3, n_pois=5).random_world(
        np.random.default_rng(2)))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with make_renderer(model, 60, 80) as ours:
        ours.update_scene(data, camera="top")
        image = ours.render()
        out = np.zeros_like(image)
        assert ours.render(out=out) is out and np.array_equal(out, image)
        assert isinstance(ours.mjr_context, mujoco.MjrContext)
        ours.gl_context.make_current()
    ours.close()  # twice is harmless
    reference = mujoco.Renderer(model, 60, 80)
    try:
        reference.update_scene(data, camera="top")
        expected = reference.render()
    finally:
        reference.close()
    assert image.shape == (60, 80, 3) and image.std() > 0
    assert np.array_equal(image, expected)
