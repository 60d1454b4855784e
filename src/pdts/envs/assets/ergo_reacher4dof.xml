<!--
  4-DoF ErgoReacher-style arm for pdts/ErgoReacherDR-v0 (written for pdts; gym-ergojr's PyBullet
  Poppy Ergo Jr cannot be installed here). The "simple" 4-DoF ErgoReacher moves motors 1, 2, 4, 5
  of the Ergo Jr, all pitch joints, so the arm works in the vertical y-z plane: four links on hinge
  joints about x, pointing straight up at q = 0, under gravity.

  Each joint is driven by a velocity servo (MuJoCo velocity actuator, force = kv (ctrl - qdot),
  clipped to actuator_forcerange). The env closes the position loop in Python at every physics
  substep, ctrl = clip(kp (target - q), -v_max, v_max), which mimics PyBullet POSITION_CONTROL
  with a `force` limit (written into model.actuator_forcerange) and a `maxVelocity` (v_max).
  Contacts are disabled (no self-collision, no floor), which keeps a step cheap.
-->
<mujoco model="pdts_ergo_reacher4dof">
  <compiler angle="radian" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.005" gravity="0 0 -9.81" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <joint type="hinge" axis="1 0 0" armature="0.002" damping="0.01" range="-1.85 1.85"/>
    <geom type="capsule" size="0.012" contype="0" conaffinity="0" rgba="0.95 0.95 0.95 1"/>
    <velocity kv="0.5" ctrlrange="-25 25" forcerange="-1 1"/>
  </default>

  <worldbody>
    <light pos="0.5 0 1" dir="-1 0 -1" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" size="0.4 0.4 0.01" rgba="0.8 0.8 0.8 1"/>
    <geom name="base" type="cylinder" size="0.03 0.025" pos="0 0 0.025" rgba="0.3 0.3 0.3 1"/>

    <body name="link1" pos="0 0 0.05">
      <joint name="joint1"/>
      <geom name="link1_geom" fromto="0 0 0 0 0 0.06" mass="0.04"/>
      <body name="link2" pos="0 0 0.06">
        <joint name="joint2"/>
        <geom name="link2_geom" fromto="0 0 0 0 0 0.055" mass="0.04"/>
        <body name="link3" pos="0 0 0.055">
          <joint name="joint3"/>
          <geom name="link3_geom" fromto="0 0 0 0 0 0.055" mass="0.03"/>
          <body name="link4" pos="0 0 0.055">
            <joint name="joint4"/>
            <geom name="link4_geom" fromto="0 0 0 0 0 0.05" mass="0.02" rgba="0.9 0.5 0.1 1"/>
            <site name="tip" pos="0 0 0.05" size="0.006" rgba="0.9 0.1 0.1 1"/>
          </body>
        </body>
      </body>
    </body>

    <body name="goal" mocap="true" pos="0 0.1 0.2">
      <geom name="goal_geom" type="sphere" size="0.008" rgba="0.1 0.8 0.1 0.7"/>
    </body>
  </worldbody>

  <actuator>
    <velocity name="servo1" joint="joint1"/>
    <velocity name="servo2" joint="joint2"/>
    <velocity name="servo3" joint="joint3"/>
    <velocity name="servo4" joint="joint4"/>
  </actuator>
</mujoco>
