<!-- Laelaps II on level ground: the scene a plain MuJoCo user loads, and the one copy of the simulation options.

    python -m mujoco.viewer   (then open assets/scene.xml)
    mujoco.MjModel.from_xml_path("assets/scene.xml")

The composer tasks (laelaps_dmc.tasks.Trot) and the friction test stand (laelaps_dmc.identify_friction) read the
<option> block and the `home` keyframe from this file (laelaps_dmc.scene), so a viewer, MJX or any MuJoCo user gets
the same physics as the suite. The measurements behind the options are in BUILD_NOTES.md, "Solver settings":
  * timestep 0.2 ms: the paper's 5 kHz physics;
  * implicitfast: implicit in joint damping and armature, robust at the stiff PV gains (2000 N m/rad);
  * pyramidal cone: 25 % cheaper than elliptic, and exact enough for point toes at 0.2 ms;
  * noslip_iterations 0: composer's default of 5 costs 20-45 % and no toe needs it;
  * Newton solver, 100 iterations, tolerance 1e-8 (MuJoCo's defaults, written out so they are pinned here).

The `home` keyframe is the stance every episode starts from: the planner's t = 0 toe targets of the per-leg action
(x0, y0, a) = (-0.04, -0.52, 0.06) m (controller.HOME_LEG_ACTION) through the inverse kinematics, the closed knee
loop consistent (knee = arm - hip, rod pin = hip - arm), ankles on their stops, toes 2 mm above the ground (trunk at
0.522 m). Per leg the joints come in model order: knee_motor, rod_pin, hip, knee, ankle. The numbers are written at
full double precision: tests/test_scene.py recomputes them. -->
<mujoco model="laelaps scene">
  <include file="laelaps.xml"/>

  <option timestep="0.0002" integrator="implicitfast" cone="pyramidal" solver="Newton" iterations="100"
          tolerance="1e-8" noslip_iterations="0"/>

  <statistic center="0 0 0.4" extent="1.2"/>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1"/>
    <map znear="0.01" zfar="50"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.4 0.6 0.8" rgb2="0 0 0" width="200"
             height="200"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="200"
             height="200" mark="edge" markrgb="0.8 0.8 0.8"/>
    <material name="grid" texture="grid" texrepeat="2 2" texuniform="true" reflectance="0.2"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true" diffuse="0.5 0.5 0.5"/>
    <!-- Ground friction (sliding, torsional, rolling): sliding 1.0 is ASSUMED (docs/sources.md, "Contact and
         ground"); laelaps_dmc.arenas builds its floors with these numbers. -->
    <geom name="floor" type="plane" size="20 20 0.25" material="grid" friction="1.0 0.005 0.0001" contype="0"
          conaffinity="1"/>
  </worldbody>

  <keyframe>
    <key name="home"
         qpos="0.0 0.0 0.522 1.0 0.0 0.0 0.0
              0.5969241811956265 -0.994236817362026 -0.39731263616639945 0.994236817362026 0.0
              0.39358229634991415 -1.058378785330645 -0.6647964889807308 1.058378785330645 0.0
              0.39358229634991415 -1.058378785330645 -0.6647964889807308 1.058378785330645 0.0
              0.5969241811956265 -0.994236817362026 -0.39731263616639945 0.994236817362026 0.0"/>
  </keyframe>
</mujoco>
