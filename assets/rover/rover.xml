<!--
  A differential-drive rover of 0.5 m diameter, in the style of a TurtleBot 2 / Kobuki base.

  Frame: x forward, y left, z up; the chassis frame sits on the wheel axle, 0.08 m above the
  floor, so a free joint at z = 0.08 puts the wheels on the ground.

  - Two driven wheels on hinge joints (track width W = 0.4 m, radius r = 0.08 m). Their
    collision geoms are spheres: one contact point each, rolling exactly like a disc of the
    same radius, and the cheapest contact MuJoCo has.
  - Two frictionless casters (condim 1, priority 2 so that the floor's and the terrain
    patches' friction is ignored):
    the rear one carries a little of the weight (the centre of mass is 2 cm behind the
    axle), the front one hangs 5 mm above the floor and only catches the nose under braking.
  - A spherical bumper (radius 0.26 m, centred at chassis height) is the only geom that
    touches walls and other rovers: frictionless, so rovers slide along walls and off each
    other instead of climbing or spinning.
  - Actuation as (v, omega) through two fixed tendons, as MuJoCo Menagerie's Stretch does:
    `forward` has length r/2 (qL + qR), whose rate is the forward speed v in m/s; `turn` has
    length r/W (qR - qL), whose rate is the yaw rate omega in rad/s. A velocity actuator on
    each makes ctrl = (v, omega) in SI units, ctrlrange is the hardware's speed limit and
    forcerange its traction budget: |F| <= 45 N (6 m/s^2 for the 7.5 kg rover with its
    wheels' inertia) and |M| <= 10 N m (25 N a wheel, about 50 rad/s^2), each under the
    friction limit of about mu m g / 2 = 34 N a wheel; both at once may make a wheel slip.
    kv gives the speed loops a time constant of about 0.05 s.
  - Integrator Euler: the same dynamics on every MuJoCo. The tendons span both wheels, two
    branches of the tree, and implicitfast integrates such velocity forces explicitly from
    MuJoCo 4.2 on (before it, partly implicitly: a spurious inertia), so declaring the
    explicit update gives every version 4.2's. It is stable at these gains: for each
    actuator h kv J M^-1 J^T is about 0.7 (forward) and 0.6 (turn) at h = 0.01 s, under
    the bound of 2 (tests/test_physics_scene.py computes it).

  Collision bits: 1 = ground (floor against wheels and casters), 2 = body (bumpers against
  bumpers and walls). Visual geoms are in group 2, collision geoms in group 3.
-->
<mujoco model="rover">
  <compiler angle="radian" autolimits="true"/>

  <option integrator="Euler" timestep="0.01"/>

  <default>
    <default class="rover">
      <joint armature="0.005"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <geom group="3" density="0"/>
        <default class="wheel">
          <geom type="sphere" size="0.08" contype="0" conaffinity="1" condim="3" friction="1.0 0.005 0.0001"/>
        </default>
        <default class="caster">
          <geom type="sphere" size="0.02" contype="0" conaffinity="1" condim="1" priority="2"/>
        </default>
        <default class="bumper">
          <geom type="sphere" size="0.26" contype="2" conaffinity="2" condim="1" priority="1"/>
        </default>
      </default>
      <default class="drive">
        <velocity ctrllimited="true" forcelimited="true"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="body" rgba="0.2 0.45 0.85 1"/>
    <material name="deck" rgba="0.15 0.15 0.17 1"/>
    <material name="tyre" rgba="0.08 0.08 0.08 1"/>
    <material name="nose" rgba="0.95 0.95 0.95 1"/>
  </asset>

  <worldbody>
    <body name="chassis" pos="0 0 0.08" childclass="rover">
      <freejoint name="root"/>
      <!-- Mass low and central: batteries between the wheels. -->
      <inertial pos="-0.02 0 0.02" mass="6" diaginertia="0.09 0.09 0.15"/>
      <geom name="chassis" class="visual" type="cylinder" size="0.25 0.045" pos="0 0 0.025" material="body"/>
      <geom name="deck" class="visual" type="cylinder" size="0.2 0.01" pos="0 0 0.08" material="deck"/>
      <geom name="nose" class="visual" type="box" size="0.04 0.03 0.012" pos="0.19 0 0.075" material="nose"/>
      <geom name="bumper" class="bumper" pos="0 0 0.025"/>
      <geom name="rear_caster" class="caster" pos="-0.2 0 -0.06"/>
      <geom name="front_caster" class="caster" pos="0.2 0 -0.055"/>
      <site name="centre" pos="0 0 0" size="0.01" group="4"/>
      <!-- A 1 m disc for views of the whole arena (hidden: site group 5). -->
      <site name="beacon" type="cylinder" size="1.0 0.004" pos="0 0 0.1" group="5" rgba="0.2 0.45 0.85 0.6"/>
      <body name="left_wheel" pos="0 0.2 0">
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.0016 0.001"/>
        <joint name="left_wheel" type="hinge" axis="0 1 0"/>
        <geom name="left_wheel" class="wheel"/>
        <geom name="left_tyre" class="visual" type="cylinder" size="0.08 0.02" zaxis="0 1 0" material="tyre"/>
      </body>
      <body name="right_wheel" pos="0 -0.2 0">
        <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.0016 0.001"/>
        <joint name="right_wheel" type="hinge" axis="0 1 0"/>
        <geom name="right_wheel" class="wheel"/>
        <geom name="right_tyre" class="visual" type="cylinder" size="0.08 0.02" zaxis="0 1 0" material="tyre"/>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude name="chassis_left_wheel" body1="chassis" body2="left_wheel"/>
    <exclude name="chassis_right_wheel" body1="chassis" body2="right_wheel"/>
  </contact>

  <tendon>
    <!-- Rates: forward = v (m/s), turn = omega (rad/s), for r = 0.08 and W = 0.4. -->
    <fixed name="forward">
      <joint joint="left_wheel" coef="0.04"/>
      <joint joint="right_wheel" coef="0.04"/>
    </fixed>
    <fixed name="turn">
      <joint joint="left_wheel" coef="-0.2"/>
      <joint joint="right_wheel" coef="0.2"/>
    </fixed>
  </tendon>

  <actuator>
    <velocity name="forward" class="drive" tendon="forward" kv="150" ctrlrange="-2 2" forcerange="-45 45"/>
    <velocity name="turn" class="drive" tendon="turn" kv="5" ctrlrange="-9 9" forcerange="-10 10"/>
  </actuator>
</mujoco>
