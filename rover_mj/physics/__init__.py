"""MuJoCo physics for the rover domain: scenes, the low-level controller, the backend.

``PhysicsRovers`` has the interface of the kinematic twin (``reset(worlds)``,
``step(displacements)``, ``positions``, ``headings``), so missions, envs and tests run on
either. Its parts:

- ``build_scene(world, **options)`` / ``build_spec``: the MJCF scene of one World, composed
  at run time with MjSpec from ``assets/arena.xml`` (floor and walls resized to the world,
  cameras ``top`` and ``oblique``, shadows off) and one ``assets/rover/rover.xml`` per
  rover, with POIs as non-colliding disc sites sized by value and the target red and
  ringed. ``ROVER_COLORS``, ``POI_COLOR`` and ``TARGET_COLOR`` are the colours, for
  renderers to reuse.
- ``WaypointController`` / ``ControllerConfig``: each 1 s displacement command becomes a
  waypoint, the pose at the start of the step plus R(theta) a, clamped inside the arena,
  tracked at 20 Hz with bounded speeds (the control law is in ``control``'s docstring).
- ``PhysicsRovers``: one MjModel and MjData per team; 100 substeps of 0.01 s a policy step.
- ``BatchedPhysicsRovers`` (in ``batch``): the same, bit for bit, with every team's state a
  row of a ``mujoco.batch.Batch``, one batch a core: each core's thread steps its teams
  through the policy step, a control tick one native call for them after the controller
  has computed all their rovers' ctrl at once.
- ``compare_backends`` (in ``twin``): the step-by-step gap to the kinematic twin.

Design decisions, and why:

- The rover is 0.5 m across (a TurtleBot 2 sized base), 7 kg, so that a 1 m step at up to
  2 m/s is well within its traction (6 m/s^2 at 45 N).
- (v, omega) actuation through two fixed tendons (MuJoCo Menagerie's Stretch does the
  same) rather than one velocity actuator a wheel: ctrl is in SI units of the quantities
  the controller computes, ctrlrange is the speed limit in those units, and the random
  ctrl of the Menagerie-style test exercises meaningful motion.
- The Euler integrator, not ``implicitfast``: the tendons span both wheels (two branches
  of the tree), whose velocity forces ``implicitfast`` integrates explicitly from MuJoCo
  4.2 on and partly implicitly before it (a spurious inertia, which held a straight drive
  from rest to under 1 degree of turn where the converged dynamics turn it by 1-3.4).
  Declaring Euler gives every MuJoCo version 4.2's dynamics. It is stable at the rover's
  gains: h kv J M^-1 J^T is 0.73 (forward) and 0.61 (turn) at h = 0.01 s, under 2.
- Contacts only where they matter, by contype/conaffinity bits: wheels and casters
  against the floor, spherical frictionless bumpers against walls and each other. Wheels
  are spheres (one contact each), casters frictionless (condim 1), so a 5-rover step
  has about 15 contacts. Default soft-contact parameters suffice: rovers driven into
  walls and into each other at full force dent them by millimetres at 0.01 s (the tests
  drive them so). Overlapping start poses, which random worlds produce, are moved apart
  before the first step (``separate_starts``) instead of being left to a violent push.
- Speed: about 25 microseconds of ``mj_step`` per 0.01 s for five rovers on a CPU, so a
  1000 s mission takes about 3 s; ``timestep=0.02, control_rate=10`` halves that at a
  slightly larger tracking error. ``rover-mj bench physics`` measures both.

May import rover_mj.domain; knows nothing of torch, learning, missions or rendering.
"""

from rover_mj.gl import default_mujoco_gl

default_mujoco_gl()  # before mujoco is first imported: rendering its scenes is headless

from .backend import PhysicsRovers  # noqa: E402
from .batch import HAVE_BATCH, BatchedPhysicsRovers, default_threads  # noqa: E402
from .control import ControllerConfig, WaypointController  # noqa: E402
from .scene import (  # noqa: E402
    ASSETS_DIR,
    POI_COLOR,
    ROVER_COLORS,
    ROVER_RADIUS,
    TARGET_COLOR,
    build_scene,
    build_spec,
    look_at_quat,
    rover_color,
    rover_limits,
    rover_rgb,
    separate_starts,
)
from .twin import compare_backends  # noqa: E402

__all__ = [
    "ASSETS_DIR",
    "HAVE_BATCH",
    "POI_COLOR",
    "ROVER_COLORS",
    "BatchedPhysicsRovers",
    "ROVER_RADIUS",
    "TARGET_COLOR",
    "ControllerConfig",
    "PhysicsRovers",
    "WaypointController",
    "build_scene",
    "build_spec",
    "compare_backends",
    "default_threads",
    "look_at_quat",
    "rover_color",
    "rover_rgb",
    "rover_limits",
    "separate_starts",
]
