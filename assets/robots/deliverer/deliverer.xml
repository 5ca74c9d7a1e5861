<!--
  Deliverer: holonomic mobile base with a part cradle on top (trussim).

  Robot frame: x forward, z up, origin on the ground at the base centre. Joints base_x, base_y
  (world-frame slides) and base_yaw (hinge z), each driven by a velocity actuator.

  carry_site frame (on body "cradle"): the point where a carried part's centre is held
  (link midpoint or hub centre), 0.68 m above the ground, on the base axis;
    x = axis a carried link lies along (the robot's forward axis),
    z = up, y = completes the frame (robot left).
  The tray top is at 0.64 m and the fork posts leave a 5 cm wide slot, so a link of radius
  up to 2.5 cm or a hub of radius up to 4 cm held at carry_site touches nothing.

  Collision bits: same scheme as the assembler (see assembler.xml and trussim.models.robots):
  every deliverer geom is chassis category, contype 1, conaffinity 7 (other robots' chassis,
  ground, parts); decorative geoms (class dlv_visual) have no contact and no mass.
-->
<mujoco model="deliverer">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="deliverer">
      <joint damping="0" armature="0"/>
      <geom contype="1" conaffinity="7" condim="3" friction="1 0.005 0.0001" group="0"
        rgba="0.25 0.27 0.30 1"/>
      <site group="4"/>
      <default class="dlv_visual">
        <geom contype="0" conaffinity="0" group="2" mass="0" density="0"/>
      </default>
      <default class="dlv_cradle">
        <geom rgba="0.20 0.55 0.85 1"/>
      </default>
      <default class="dlv_base_dof">
        <joint limited="false" damping="0" armature="0"/>
        <velocity forcerange="-500 500" ctrlrange="-2 2" kv="600"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="deliverer">
      <joint name="base_x" class="dlv_base_dof" type="slide" axis="1 0 0"/>
      <joint name="base_y" class="dlv_base_dof" type="slide" axis="0 1 0"/>
      <joint name="base_yaw" class="dlv_base_dof" type="hinge" axis="0 0 1"/>
      <!-- 38 kg chassis floating 3 cm above the ground (the base joints carry its weight). -->
      <geom name="chassis" type="cylinder" size="0.3 0.14" pos="0 0 0.17" mass="38"/>
      <geom name="bumper" class="dlv_visual" type="cylinder" size="0.305 0.025" pos="0 0 0.07"
        rgba="0.1 0.1 0.1 1"/>
      <geom name="wheel_fl" class="dlv_visual" type="cylinder" size="0.05 0.02"
        pos="0.18 0.18 0.05" zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="wheel_fr" class="dlv_visual" type="cylinder" size="0.05 0.02"
        pos="0.18 -0.18 0.05" zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="wheel_rl" class="dlv_visual" type="cylinder" size="0.05 0.02"
        pos="-0.18 0.18 0.05" zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="wheel_rr" class="dlv_visual" type="cylinder" size="0.05 0.02"
        pos="-0.18 -0.18 0.05" zaxis="0 1 0" rgba="0.05 0.05 0.05 1"/>
      <geom name="heading_marker" class="dlv_visual" type="box" size="0.04 0.02 0.005"
        pos="0.22 0 0.315" rgba="0.20 0.55 0.85 1"/>
      <site name="base_site" pos="0 0 0"/>

      <!-- Rigid cradle: a column, a tray and two forks that hold a link along x. -->
      <body name="cradle" pos="0 0 0.31">
        <geom name="column" class="dlv_cradle" type="box" size="0.06 0.06 0.145" pos="0 0 0.145"
          mass="2.5"/>
        <geom name="tray" class="dlv_cradle" type="box" size="0.22 0.07 0.01" pos="0 0 0.32"
          mass="1.2"/>
        <geom name="fork_front_left" class="dlv_cradle" type="box" size="0.01 0.01 0.03"
          pos="0.2 0.035 0.36" mass="0.05"/>
        <geom name="fork_front_right" class="dlv_cradle" type="box" size="0.01 0.01 0.03"
          pos="0.2 -0.035 0.36" mass="0.05"/>
        <geom name="fork_rear_left" class="dlv_cradle" type="box" size="0.01 0.01 0.03"
          pos="-0.2 0.035 0.36" mass="0.05"/>
        <geom name="fork_rear_right" class="dlv_cradle" type="box" size="0.01 0.01 0.03"
          pos="-0.2 -0.035 0.36" mass="0.05"/>
        <!-- x: carried link axis, z: up. -->
        <site name="carry_site" pos="0 0 0.37" size="0.01" rgba="0 0.6 1 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="base_x_vel" class="dlv_base_dof" joint="base_x"/>
    <velocity name="base_y_vel" class="dlv_base_dof" joint="base_y"/>
    <velocity name="base_yaw_vel" class="dlv_base_dof" joint="base_yaw" kv="40"
      ctrlrange="-2.5 2.5" forcerange="-100 100"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0" ctrl="0 0 0"/>
  </keyframe>
</mujoco>
