<!--
  Handover scene (paper 002): a Baxter-like robot hands a baton to a kinematic human arm.

  World frame: x from the robot towards the human, y to the robot's left, z up, metres.
  The robot arm is modelled on Baxter's left arm (paper 002, Sec. II-C): seven joints
  s0 s1 e0 e1 w0 w1 w2 with Baxter's link offsets and joint ranges (Rethink URDF, lateral
  offsets folded into the link axis), mounted at 45 degrees of yaw on the torso.
  The human (shoulder, elbow, palm) is a set of mocap bodies driven by HandoverScene;
  its geoms do not collide (it is the tracked skeleton of paper 002, an input, not a body
  the robot can push).
  Collision bits: the robot arm is contype 2 / conaffinity 1, the world (floor, robot body,
  obstacle) contype 1 / conaffinity 2, the baton 3 / 3: the arm meets the world and the baton,
  never itself.
-->
<mujoco model="handover">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <global offwidth="640" offheight="480"/>
    <quality shadowsize="0"/>
  </visual>

  <default>
    <default class="world">
      <geom contype="1" conaffinity="2" rgba="0.55 0.55 0.58 1"/>
    </default>
    <default class="arm">
      <geom contype="2" conaffinity="1" rgba="0.72 0.12 0.12 1"/>
      <joint damping="2" armature="0.2"/>
      <position kp="1200" kv="90"/>
    </default>
    <default class="wrist">
      <joint damping="0.5" armature="0.05"/>
      <position kp="300" kv="12"/>
    </default>
    <default class="finger">
      <geom contype="2" conaffinity="1" friction="1.5 0.02 0.002" condim="4" rgba="0.15 0.15 0.15 1"/>
      <joint type="slide" damping="2" armature="0.01" range="0 0.045"/>
      <position kp="600" kv="8" ctrlrange="0 0.045" forcerange="-25 25"/>
    </default>
    <default class="human">
      <geom contype="0" conaffinity="0" rgba="0.87 0.68 0.55 1"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.4 -0.6 3.0" dir="0 0.2 -1" directional="true" diffuse="0.7 0.7 0.7" ambient="0.3 0.3 0.3"/>
    <light name="fill" pos="-1.0 0.5 2.5" dir="1 0 -0.6" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" class="world" type="plane" size="4 4 0.05" rgba="0.62 0.6 0.56 1"/>
    <!-- Backdrop walls behind the human and on the robot's left: the camera "scene" sees only these, floor and actors. -->
    <geom name="backdrop" class="world" type="box" pos="2.3 0 2.5" size="0.02 4 2.5" rgba="0.55 0.66 0.78 1"/>
    <geom name="backdrop_side" class="world" type="box" pos="0.0 2.2 2.5" size="2.3 0.02 2.5" rgba="0.55 0.66 0.78 1"/>
    <!-- Parked under the floor, invisible, until HandoverScene.add_obstacle moves it into the
         workspace. It must compile as colliding: MuJoCo drops geoms compiled with contype and
         conaffinity 0 from collision for good, whatever is set at run time. -->
    <geom name="obstacle" class="world" type="box" pos="0 0 -5" size="0.06 0.06 0.06" rgba="0.2 0.6 0.2 0"/>

    <camera name="scene" pos="0.05 -1.05 1.65" xyaxes="0.857 -0.514 0 0.195 0.325 0.925" fovy="55"/>
    <camera name="overview" pos="0.6 -2.3 1.6" xyaxes="1 0 0 0 0.204 0.979" fovy="50"/>
    <camera name="top" pos="0.55 1.6 2.4" xyaxes="-1 0 0 0 -0.682 0.731" fovy="55"/>

    <!-- Robot body: pedestal, torso, head screen. -->
    <geom name="pedestal" class="world" type="box" pos="0 0 0.4" size="0.22 0.22 0.4" rgba="0.25 0.25 0.27 1"/>
    <body name="torso" pos="0 0 0.8">
      <geom name="torso" class="world" type="box" pos="-0.02 0 0.22" size="0.13 0.16 0.22" rgba="0.7 0.1 0.1 1"/>
      <geom name="head" class="world" type="box" pos="0.05 0 0.62" size="0.02 0.14 0.1" rgba="0.1 0.1 0.1 1"/>
      <geom name="neck" class="world" type="capsule" fromto="-0.02 0 0.44 0.02 0 0.55" size="0.03"/>
      <!-- Baxter left_arm_mount: (0.0246, 0.2196, 0.1186) from the torso, yaw 45 degrees. -->
      <body name="arm_mount" pos="0.025 0.22 0.12" euler="0 0 0.7854">
        <body name="s0" pos="0.056 0 0.011" gravcomp="1">
          <joint name="s0" class="arm" axis="0 0 1" range="-1.7016 1.7016"/>
          <geom name="s0_link" class="arm" type="cylinder" fromto="0 0 0 0 0 0.27" size="0.07"/>
          <body name="s1" pos="0.069 0 0.27" gravcomp="1">
            <joint name="s1" class="arm" axis="0 1 0" range="-2.147 1.047"/>
            <geom name="s1_link" class="arm" type="cylinder" fromto="0 -0.07 0 0 0.07 0" size="0.065" rgba="0.2 0.2 0.2 1"/>
            <body name="e0" pos="0.102 0 0" gravcomp="1">
              <joint name="e0" class="arm" axis="1 0 0" range="-3.0541 3.0541"/>
              <geom name="upper_arm" class="arm" type="capsule" fromto="0 0 0 0.22 0 0" size="0.06"/>
              <body name="e1" pos="0.262 0 0" gravcomp="1">
                <joint name="e1" class="arm" axis="0 1 0" range="-0.05 2.618"/>
                <geom name="e1_link" class="arm" type="cylinder" fromto="0 -0.06 0 0 0.06 0" size="0.055" rgba="0.2 0.2 0.2 1"/>
                <body name="w0" pos="0.104 0 0" gravcomp="1">
                  <joint name="w0" class="wrist" axis="1 0 0" range="-3.059 3.059"/>
                  <geom name="forearm" class="arm" type="capsule" fromto="0 0 0 0.23 0 0" size="0.05"/>
                  <body name="w1" pos="0.271 0 0" gravcomp="1">
                    <joint name="w1" class="wrist" axis="0 1 0" range="-1.5707 2.094"/>
                    <geom name="w1_link" class="arm" type="cylinder" fromto="0 -0.045 0 0 0.045 0" size="0.045" rgba="0.2 0.2 0.2 1"/>
                    <body name="w2" pos="0.116 0 0" gravcomp="1">
                      <joint name="w2" class="wrist" axis="1 0 0" range="-3.059 3.059"/>
                      <geom name="wrist" class="arm" type="cylinder" fromto="-0.03 0 0 0.035 0 0" size="0.04" rgba="0.2 0.2 0.2 1"/>
                      <geom name="gripper_base" class="arm" type="box" pos="0.05 0 0" size="0.015 0.065 0.03" rgba="0.25 0.25 0.25 1"/>
                      <site name="ee" pos="0.11 0 0" size="0.008" rgba="1 1 0 0"/>
                      <!-- Finger joints close from 0 (inner faces 9 cm apart) to 0.045 (touching). -->
                      <body name="finger_left" pos="0.11 0 0" gravcomp="1">
                        <joint name="finger_left" class="finger" axis="0 -1 0"/>
                        <geom name="finger_left" class="finger" type="box" pos="0 0.05 0" size="0.03 0.005 0.028"/>
                        <geom name="finger_left_stem" class="finger" type="box" pos="-0.045 0.05 0" size="0.015 0.005 0.012"/>
                      </body>
                      <body name="finger_right" pos="0.11 0 0" gravcomp="1">
                        <joint name="finger_right" class="finger" axis="0 1 0"/>
                        <geom name="finger_right" class="finger" type="box" pos="0 -0.05 0" size="0.03 0.005 0.028"/>
                        <geom name="finger_right_stem" class="finger" type="box" pos="-0.045 -0.05 0" size="0.015 0.005 0.012"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>

    <!-- The baton the robot hands over; HandoverScene places it in the closed gripper. -->
    <body name="baton" pos="0.5 0.4 1.0">
      <freejoint name="baton"/>
      <geom name="baton" type="cylinder" size="0.02 0.07" mass="0.1" contype="3" conaffinity="3"
            friction="1.5 0.02 0.002" condim="4" rgba="0.95 0.55 0.1 1"/>
    </body>

    <!-- The human: mocap bodies posed by HandoverScene each physics step; sizes set per person. -->
    <body name="human_torso" mocap="true" pos="1.1 0 1.15">
      <geom name="human_torso" class="human" type="capsule" size="0.15 0.2" rgba="0.25 0.35 0.55 1"/>
      <geom name="human_head" class="human" type="sphere" pos="0 0 0.45" size="0.1"/>
      <geom name="human_leg_left" class="human" type="capsule" fromto="0 -0.09 -0.3 0 -0.09 -1.1" size="0.07" rgba="0.2 0.2 0.25 1"/>
      <geom name="human_leg_right" class="human" type="capsule" fromto="0 0.09 -0.3 0 0.09 -1.1" size="0.07" rgba="0.2 0.2 0.25 1"/>
      <geom name="human_arm_left" class="human" type="capsule" fromto="0 -0.2 0.22 0.03 -0.21 -0.35" size="0.045" rgba="0.25 0.35 0.55 1"/>
    </body>
    <body name="human_upper_arm" mocap="true" pos="1.1 0.19 1.4">
      <geom name="human_upper_arm" class="human" type="capsule" pos="0 0 0.15" size="0.045 0.15" rgba="0.25 0.35 0.55 1"/>
    </body>
    <body name="human_forearm" mocap="true" pos="1.1 0.19 1.1">
      <geom name="human_forearm" class="human" type="capsule" pos="0 0 0.13" size="0.037 0.13"/>
    </body>
    <body name="human_palm" mocap="true" pos="1.1 0.19 0.8">
      <geom name="human_palm" class="human" type="ellipsoid" size="0.045 0.022 0.055"/>
    </body>
  </worldbody>

  <contact>
    <exclude body1="torso" body2="s0"/>
    <exclude body1="torso" body2="s1"/>
  </contact>

  <actuator>
    <position name="s0" class="arm" joint="s0" ctrlrange="-1.7016 1.7016"/>
    <position name="s1" class="arm" joint="s1" ctrlrange="-2.147 1.047"/>
    <position name="e0" class="arm" joint="e0" ctrlrange="-3.0541 3.0541" kp="600" kv="40"/>
    <position name="e1" class="arm" joint="e1" ctrlrange="-0.05 2.618" kp="800" kv="50"/>
    <position name="w0" class="wrist" joint="w0" ctrlrange="-3.059 3.059"/>
    <position name="w1" class="wrist" joint="w1" ctrlrange="-1.5707 2.094"/>
    <position name="w2" class="wrist" joint="w2" ctrlrange="-3.059 3.059"/>
    <position name="finger_left" class="finger" joint="finger_left"/>
    <position name="finger_right" class="finger" joint="finger_right"/>
  </actuator>
</mujoco>
