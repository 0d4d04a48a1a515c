<!--
  The arena of the rover domain: a square floor with the origin at a corner and walls at
  its edges, a top and an oblique camera, lights without shadows.

  This file is the 100 m x 100 m arena of DESIGN.md, viewable on its own with
  `python -m mujoco.viewer --mjcf assets/arena.xml`. rover_mj.physics.build_scene loads it
  and resizes the floor, walls and cameras to the world's size, then adds the rovers and the
  POI markers; element names are part of that contract.

  Collision bits: 1 = ground (the floor touches wheels and casters), 2 = body (walls touch
  the rovers' bumpers). Walls are frictionless (condim 1) so that a rover pushed against one
  slides along it.
-->
<mujoco model="arena">
  <compiler angle="radian" autolimits="true"/>

  <!-- Euler: see rover/rover.xml. Midphase (per-body BVH) only pays for bodies with many
       geoms; ours have a few. -->
  <option integrator="Euler" timestep="0.01">
    <flag midphase="disable"/>
  </option>

  <statistic center="50 50 0" extent="100"/>

  <visual>
    <global offwidth="1280" offheight="960" azimuth="90" elevation="-45"/>
    <quality shadowsize="0"/>
    <headlight diffuse="0.5 0.5 0.5" ambient="0.35 0.35 0.35" specular="0 0 0"/>
    <map znear="0.005" zfar="10"/>
  </visual>

  <default>
    <default class="arena">
      <default class="wall">
        <geom type="box" contype="2" conaffinity="0" condim="1" group="0" material="wall"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.40 0.42 0.40" rgb2="0.36 0.38 0.36" width="512" height="512" mark="edge" markrgb="0.46 0.48 0.46"/>
    <material name="ground" texture="grid" texrepeat="10 10" texuniform="false" reflectance="0"/>
    <material name="wall" rgba="0.55 0.52 0.48 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="50 50 100" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" pos="50 50 0" size="50 50 0.1" material="ground" contype="1" conaffinity="0" condim="3"/>
    <geom name="wall_south" class="wall" pos="50 -0.25 0.25" size="50.5 0.25 0.25"/>
    <geom name="wall_north" class="wall" pos="50 100.25 0.25" size="50.5 0.25 0.25"/>
    <geom name="wall_west" class="wall" pos="-0.25 50 0.25" size="0.25 50.5 0.25"/>
    <geom name="wall_east" class="wall" pos="100.25 50 0.25" size="0.25 50.5 0.25"/>
    <!-- Looking straight down at the centre; fovy 45 deg sees 100 m from 1.05 * 50 / tan(22.5 deg). -->
    <camera name="top" pos="50 50 126.8" quat="1 0 0 0" fovy="45"/>
    <!-- From the south, above, looking at the middle of the arena. -->
    <camera name="oblique" pos="50 -55 90" xyaxes="1 0 0 0 0.6690 0.7433" fovy="45"/>
  </worldbody>
</mujoco>
