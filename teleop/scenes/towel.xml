<mujoco model="towel">
  <!-- Towel grasping scene of paper 001 (Stochastic SARNN): a left arm (8 joints + parallel
       gripper) on a torso with a stereo head, and a towel (flexcomp grid) pinned at its top
       edge to a hanger that slides along a horizontal bar. The head cameras' poses are set in
       towel.py (baseline and toe-out give the paper's 41-column overlap). Lengths in m. -->
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.004" integrator="implicitfast" cone="elliptic" impratio="5"
          solver="Newton" iterations="30" ls_iterations="10"/>
  <size memory="20M"/>
  <visual>
    <quality shadowsize="0"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
  </visual>

  <default>
    <default class="link">
      <geom type="capsule" rgba="0.82 0.84 0.88 1" contype="1" conaffinity="1" friction="1 0.02 0.002"/>
    </default>
    <default class="arm_joint">
      <joint type="hinge" damping="8" armature="0.05" frictionloss="0.05"/>
      <position kp="300" forcerange="-60 60"/>
    </default>
    <default class="finger">
      <joint type="slide" damping="4" armature="0.02" range="0 0.032"/>
      <geom type="box" rgba="0.25 0.27 0.32 1" friction="1.5 0.02 0.002" condim="4"
            solref="0.008 1" solimp="0.95 0.99 0.001"/>
      <position kp="400" forcerange="-12 12" ctrlrange="0 0.032"/>
    </default>
    <default class="decor">
      <geom contype="0" conaffinity="0"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.3 0.6 2.2" dir="0.1 -0.3 -1" diffuse="0.55 0.55 0.55" ambient="0.15 0.15 0.15"/>
    <light name="fill" pos="-0.4 -0.5 1.8" dir="0.5 0.3 -1" diffuse="0.25 0.25 0.25"/>
    <geom name="floor" class="decor" type="box" pos="0 0 -0.01" size="3 3 0.01" rgba="0.55 0.52 0.48 1"/>
    <geom name="backdrop" class="decor" type="box" pos="1.25 0 1.0" size="0.01 3 1.2" rgba="0.62 0.70 0.78 1"/>
    <!-- Hidden until add_obstacle() enables it (alpha 0, no contacts): the model cannot grow geoms at run time. -->
    <geom name="obstacle" type="box" pos="0.25 0.15 0.85" size="0.03 0.03 0.03" rgba="0.2 0.6 0.3 0"
          contype="0" conaffinity="0"/>
    <camera name="overview" fovy="50"/>

    <!-- The robot: a fixed torso with a head and the left arm (paper 001 uses the left arm). -->
    <body name="torso" pos="0 0 0">
      <geom name="pedestal" class="decor" type="cylinder" pos="-0.05 0 0.45" size="0.09 0.45" rgba="0.3 0.32 0.36 1"/>
      <geom name="chest" class="decor" type="box" pos="-0.05 0 1.05" size="0.09 0.16 0.16" rgba="0.9 0.9 0.92 1"/>
      <body name="head" pos="-0.02 0 1.38">
        <geom name="neck" class="decor" type="cylinder" pos="0 0 -0.09" size="0.03 0.05" rgba="0.3 0.32 0.36 1"/>
        <geom name="head_shell" class="decor" type="box" size="0.06 0.1 0.05" rgba="0.2 0.21 0.24 1"/>
        <camera name="left" pos="0.065 0.06 0" fovy="55"/>
        <camera name="right" pos="0.065 -0.06 0" fovy="55"/>
      </body>
      <body name="shoulder" pos="0 0.2 1.1" gravcomp="1">
        <inertial pos="0 0 0" mass="0.6" diaginertia="0.001 0.001 0.001"/>
        <joint name="shoulder_yaw" class="arm_joint" axis="0 0 1" range="-1.2 1.2"/>
        <geom class="decor" type="sphere" size="0.045" rgba="0.3 0.32 0.36 1"/>
        <body name="upper_arm" pos="0 0 0" gravcomp="1">
          <inertial pos="0 0 -0.12" mass="1.0" diaginertia="0.008 0.008 0.001"/>
          <joint name="shoulder_pitch" class="arm_joint" axis="0 1 0" range="-2.6 1.0"/>
          <joint name="shoulder_roll" class="arm_joint" axis="1 0 0" range="-1.4 0.6"/>
          <joint name="upper_arm_yaw" class="arm_joint" axis="0 0 1" range="-2.0 2.0"/>
          <geom name="upper_arm_link" class="link" fromto="0 0 -0.03 0 0 -0.29" size="0.035"/>
          <body name="forearm" pos="0 0 -0.32" gravcomp="1">
            <inertial pos="0 0 -0.11" mass="0.7" diaginertia="0.005 0.005 0.0008"/>
            <joint name="elbow_pitch" class="arm_joint" axis="0 1 0" range="-2.5 0.05"/>
            <joint name="forearm_yaw" class="arm_joint" axis="0 0 1" range="-2.2 2.2"/>
            <geom name="elbow_joint" class="link" type="sphere" size="0.038" pos="0 0 0"/>
            <geom name="forearm_link" class="link" fromto="0 0 -0.03 0 0 -0.27" size="0.03"/>
            <body name="wrist" pos="0 0 -0.30" gravcomp="1">
              <inertial pos="0 0 -0.04" mass="0.3" diaginertia="0.0005 0.0005 0.0005"/>
              <joint name="wrist_pitch" class="arm_joint" axis="0 1 0" range="-2.0 2.0"/>
              <joint name="wrist_roll" class="arm_joint" axis="1 0 0" range="-1.6 1.6"/>
              <geom name="wrist_joint" class="link" type="sphere" size="0.03"/>
              <!-- The hand: palm, then two fingers sliding along the hand's x axis. -->
              <geom name="palm" class="link" type="box" pos="0 0 -0.055" size="0.045 0.025 0.02"
                    rgba="0.35 0.37 0.42 1"/>
              <site name="grasp" pos="0 0 -0.11" size="0.006" rgba="1 0.2 0.2 0.6" group="3"/>
              <body name="finger_a" pos="0 0 -0.075" gravcomp="1">
                <inertial pos="0 0 -0.025" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                <joint name="finger_a" class="finger" axis="-1 0 0"/>
                <geom name="finger_a_pad" class="finger" pos="0.038 0 -0.03" size="0.005 0.012 0.03"/>
              </body>
              <body name="finger_b" pos="0 0 -0.075" gravcomp="1">
                <inertial pos="0 0 -0.025" mass="0.05" diaginertia="2e-5 2e-5 2e-5"/>
                <joint name="finger_b" class="finger" axis="1 0 0"/>
                <geom name="finger_b_pad" class="finger" pos="-0.038 0 -0.03" size="0.005 0.012 0.03"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- The bar the hanger slides along (robot's left = +y). -->
    <geom name="bar" class="decor" type="capsule" fromto="0.4 -0.3 1.2 0.4 0.55 1.2" size="0.012"
          rgba="0.55 0.45 0.35 1"/>
    <geom name="post_left" class="decor" type="cylinder" fromto="0.4 0.55 0 0.4 0.55 1.2" size="0.015"
          rgba="0.55 0.45 0.35 1"/>
    <geom name="post_right" class="decor" type="cylinder" fromto="0.4 -0.3 0 0.4 -0.3 1.2" size="0.015"
          rgba="0.55 0.45 0.35 1"/>

    <!-- The hanger: a trolley on the bar with a clip rail; the towel's top row is pinned to it. -->
    <body name="hanger" pos="0.4 0.12 1.2">
      <inertial pos="0 0 0" mass="1.0" diaginertia="0.002 0.002 0.002"/>
      <joint name="hanger_slide" type="slide" axis="0 -1 0" range="-0.3 0.3" damping="20"/>
      <geom name="hanger_hook" class="decor" type="box" pos="0 0 -0.02" size="0.008 0.01 0.02" rgba="0.2 0.2 0.22 1"/>
      <geom name="hanger_rail" class="decor" type="box" pos="0 0 -0.045" size="0.006 0.1 0.006" rgba="0.2 0.2 0.22 1"/>
      <flexcomp name="towel" type="grid" dim="2" count="7 9 1" spacing="0.015 0.03 0.03" pos="0 0 -0.175"
                xyaxes="0 1 0 0 0 1" mass="0.06" radius="0.003" rgba="0.85 0.3 0.25 1">
        <contact condim="4" friction="1.5 0.02 0.002" selfcollide="none"
                 solref="0.008 1" solimp="0.95 0.99 0.001"/>
        <edge equality="true" damping="0.01"/>
        <pin gridrange="0 8 6 8"/>
      </flexcomp>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder_yaw" class="arm_joint" joint="shoulder_yaw"/>
    <position name="shoulder_pitch" class="arm_joint" joint="shoulder_pitch"/>
    <position name="shoulder_roll" class="arm_joint" joint="shoulder_roll"/>
    <position name="upper_arm_yaw" class="arm_joint" joint="upper_arm_yaw"/>
    <position name="elbow_pitch" class="arm_joint" joint="elbow_pitch"/>
    <position name="forearm_yaw" class="arm_joint" joint="forearm_yaw"/>
    <position name="wrist_pitch" class="arm_joint" joint="wrist_pitch"/>
    <position name="wrist_roll" class="arm_joint" joint="wrist_roll"/>
    <position name="finger_a" class="finger" joint="finger_a"/>
    <position name="finger_b" class="finger" joint="finger_b"/>
    <position name="hanger_drive" joint="hanger_slide" kp="800" ctrlrange="-0.3 0.3" forcerange="-100 100"/>
  </actuator>

  <contact>
    <exclude body1="finger_a" body2="finger_b"/>
    <exclude body1="wrist" body2="finger_a"/>
    <exclude body1="wrist" body2="finger_b"/>
  </contact>
</mujoco>
