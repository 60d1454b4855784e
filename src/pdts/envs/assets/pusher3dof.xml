<!--
  Planar 3-DoF pusher for pdts/PusherDR-v0, written for pdts after the Pusher3DOF env of
  active-domainrand that the paper uses (same puck/goal coordinates, joint damping 1, armature
  0.04, +-1 N m torques, timestep 0.01 x frame_skip 5), not a copy of its file.

  Zero gravity; everything moves in the horizontal plane z = 0. The arm (links of 0.5, 0.5 and
  0.55 m, longer than the original 0.4 m so the pushed puck can reach every goal; density 100
  instead of 300 so a strike sends the puck sliding) has hinge joints about z, its base at the
  origin, and ends in a U-shaped paddle. The puck (0.04 kg cylinder) moves on two slide joints
  (obj_slidex / obj_slidey, qpos = world x / y) and does not touch the table (visual only), so the
  slide joints' frictionloss and damping - the task, written into model.dof_frictionloss /
  model.dof_damping at every reset - are the only forces that slow it down. Contacts are
  frictionless (condim 1) as in the original, so the arm can only push. The goal is a mocap
  marker with no dofs and no collisions.
-->
<mujoco model="pdts_pusher3dof">
  <compiler angle="degree" inertiafromgeom="true" autolimits="true"/>
  <option timestep="0.01" gravity="0 0 0" integrator="Euler" iterations="20"/>

  <default>
    <joint armature="0.04" damping="1.0" limited="true"/>
    <geom condim="1" contype="1" conaffinity="1" margin="0.002" density="100" rgba="0.3 0.7 0.3 1"/>
  </default>

  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" diffuse="0.6 0.6 0.6"/>
    <geom name="table" type="plane" pos="0.6 -0.5 -0.15" size="2 2 0.1" contype="0" conaffinity="0"
          rgba="0.85 0.85 0.85 1"/>

    <body name="base" pos="0 0 0">
      <geom name="base_geom" type="cylinder" size="0.12 0.1" contype="0" conaffinity="0"/>
      <body name="link1" pos="0 0 0" euler="0 0 45">
        <joint name="shoulder" type="hinge" axis="0 0 1" range="-143 143"/>
        <geom name="link1_geom" type="capsule" fromto="0 0 0 0.5 0 0" size="0.06"/>
        <body name="link2" pos="0.5 0 0" euler="0 0 -45">
          <joint name="elbow" type="hinge" axis="0 0 1" range="-133 132"/>
          <geom name="link2_geom" type="capsule" fromto="0 0 0 0.5 0 0" size="0.06"/>
          <body name="link3" pos="0.5 0 0" euler="0 0 -90">
            <joint name="wrist" type="hinge" axis="0 0 1" range="-133 132"/>
            <geom name="link3_geom" type="capsule" fromto="0 0 0 0.55 0 0" size="0.06"/>
            <body name="paddle" pos="0.55 0 0">
              <geom name="paddle_bar" type="capsule" fromto="0 -0.18 0 0 0.18 0" size="0.04"/>
              <geom name="paddle_left" type="capsule" fromto="0 -0.18 0 0.12 -0.18 0" size="0.035"/>
              <geom name="paddle_right" type="capsule" fromto="0 0.18 0 0.12 0.18 0" size="0.035"/>
              <site name="fingertip" pos="0.06 0 0" size="0.02" rgba="0.1 0.4 0.1 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>

    <body name="puck" pos="0 0 0">
      <joint name="obj_slidex" type="slide" axis="1 0 0" range="-10 10" armature="0" damping="0.025"
             frictionloss="0.01"/>
      <joint name="obj_slidey" type="slide" axis="0 1 0" range="-10 10" armature="0" damping="0.025"
             frictionloss="0.01"/>
      <geom name="puck_geom" type="cylinder" size="0.1 0.08" mass="0.04" rgba="0.95 0.95 0.95 1"/>
    </body>

    <body name="goal" mocap="true" pos="1.0 -1.0 -0.14">
      <geom name="goal_geom" type="cylinder" size="0.15 0.005" contype="0" conaffinity="0"
            rgba="0.9 0.2 0.2 0.6"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="shoulder_motor" joint="shoulder" ctrlrange="-1 1" gear="1"/>
    <motor name="elbow_motor" joint="elbow" ctrlrange="-1 1" gear="1"/>
    <motor name="wrist_motor" joint="wrist" ctrlrange="-1 1" gear="1"/>
  </actuator>
</mujoco>
