<!--
  The food-seeking organism of the thesis (ch. 4.2) as a physical body:
  a 1 kg point mass sliding on a plane in a viscous medium. In x and y a
  force actuator pushes with kv * ctrl and the joint's damping drags with
  kv * qvel, so the net force is kv (ctrl - qvel): ctrl is the speed the body
  settles at (its terminal velocity), reached with time constant m / kv.

  Units: one control step of the thesis lasts control_period = 1 s, so the
  thesis's v_max = 0.2 (distance per step) is 0.2 m/s here.

  Default ("stiff") actuation: kv = 100 N s/m on a 1 kg mass, a time constant
  m / kv = 0.01 s, and 1 physics step of 1 s per control step with the Euler
  integrator, which integrates joint damping implicitly: the drag is stable at
  any kv * timestep. A step that long does not resolve the 0.01 s transient,
  and need not: what a control step moves differs from the continuous
  solution by under 1e-4 m per 0.1 m/s of change in command (docs/mjx_organism.md).
  MJXPointMassBody (mbptt_mjx/bodies/point_mass_mjx.py) may override kv, mass and the substeps.

  Nothing collides (every geom has contype = conaffinity = 0), so MJX builds
  no contacts and no constraint solver enters the gradient path. The food pile
  and the trail are static world geoms, visual only (a renderer moves them by
  editing geom_pos of its own MjModel copy).
-->
<mujoco model="organism">
  <compiler angle="radian" autolimits="true"/>

  <!-- timestep = control_period / substeps; gravity is irrelevant (planar
       motion, the joints are horizontal) but kept off to say so.
       jacobian="sparse": MJX factorises the (constant) mass matrix with its own
       elementwise LDL instead of Cholesky custom calls that XLA cannot fuse: on a
       GPU 1.9x the forward steps per second (docs/mjx_organism.md). -->
  <option timestep="1" integrator="Euler" gravity="0 0 0" jacobian="sparse"/>

  <custom>
    <numeric name="control_period" data="1.0"/>
    <numeric name="substeps" data="1"/>
    <numeric name="max_speed" data="0.2"/>
  </custom>

  <default>
    <geom contype="0" conaffinity="0"/>
    <default class="visual">
      <geom group="1" contype="0" conaffinity="0" density="0"/>
    </default>
    <default class="drive">
      <!-- ctrl is the target velocity in m/s, the force kv * ctrl (N); the
           thesis's |v| <= 0.2 makes each component lie in [-0.2, 0.2], the
           range only guards it. The drag kv * qvel is the joints' damping. -->
      <general gainprm="100" ctrlrange="-0.2 0.2"/>
      <joint type="slide" damping="100"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.8" rgb2="0.75 0.75 0.7"
             width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="10 10"/>
    <material name="organism" rgba="0.9 0.4 0.1 1"/>
    <material name="food" rgba="0.2 0.7 0.2 0.5"/>
    <material name="trail" rgba="0.2 0.3 0.9 0.6"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 10" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.1" material="grid" class="visual"/>
    <!-- the food pile: a flat disc of radius sqrt(8) at the 1/e density contour,
         placed by moving geom_pos before rendering -->
    <geom name="food" type="cylinder" size="2.828 0.005" material="food" class="visual"/>
    <body name="organism" pos="0 0 0.1">
      <joint name="x" class="drive" axis="1 0 0"/>
      <joint name="y" class="drive" axis="0 1 0"/>
      <geom name="organism" type="sphere" size="0.1" mass="1" material="organism"/>
      <site name="organism" size="0.02"/>
    </body>
    <!-- the trail: a few static markers (world geoms), moved through geom_pos before
         rendering; being static they cost the physics nothing -->
    <geom name="trail0" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail1" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail2" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail3" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail4" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail5" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail6" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
    <geom name="trail7" type="sphere" size="0.03" pos="0 0 -1" material="trail" class="visual"/>
  </worldbody>

  <actuator>
    <general name="vx" joint="x" class="drive"/>
    <general name="vy" joint="y" class="drive"/>
  </actuator>

</mujoco>
