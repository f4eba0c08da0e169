<!-- Sport Stacking 3-cup pyramid (paper 000): a planar arm whose hand moves in the
     Y-Z plane (x = 0), a two-finger gripper closing along X, a head camera.
     The cups are added in code (teleop/scenes/cup.py) and the geometry numbers
     here are mirrored by constants in teleop/scenes/stack.py. -->
<mujoco model="stack">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" impratio="30"/>
  <visual>
    <headlight ambient="0.08 0.08 0.08" diffuse="0.15 0.15 0.15" specular="0 0 0"/>
    <global offwidth="650" offheight="400"/>
    <quality shadowsize="0"/>
  </visual>

  <default>
    <geom solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <default class="link">
      <!-- Arm links touch the cups and the obstacle only (bit 2), never the table or each other. -->
      <geom type="capsule" contype="2" conaffinity="0" rgba="0.55 0.57 0.6 1" density="800"/>
    </default>
    <default class="hand">
      <geom contype="1" conaffinity="1" rgba="0.2 0.22 0.25 1" density="600"/>
    </default>
    <default class="pad">
      <geom type="box" contype="1" conaffinity="1" friction="1.5 0.02 0.001" condim="4"
            rgba="0.1 0.1 0.1 1" density="600"/>
    </default>
    <default class="visual">
      <geom contype="0" conaffinity="0"/>
    </default>
  </default>

  <worldbody>
    <light name="key" pos="0.5 -0.1 1.3" dir="-0.35 0 -1" diffuse="0.65 0.65 0.62" ambient="0.25 0.25 0.25"
           specular="0.1 0.1 0.1"/>
    <light name="fill" pos="-0.2 -0.6 1.0" dir="0.2 0.5 -1" diffuse="0.3 0.3 0.32" ambient="0.05 0.05 0.05"
           specular="0 0 0"/>

    <geom name="floor" type="plane" pos="0 0 -0.75" size="3 3 0.1" rgba="0.3 0.3 0.32 1" class="visual"/>
    <geom name="table" type="box" pos="0 -0.1 -0.02" size="0.32 0.65 0.02" rgba="0.78 0.72 0.6 1"
          friction="0.8 0.005 0.0001" contype="1" conaffinity="3"/>
    <geom name="backdrop" type="box" pos="-0.34 -0.1 0.3" size="0.01 1.2 0.8" rgba="0.55 0.68 0.8 1"
          class="visual"/>
    <!-- Hidden until add_obstacle(): a box can not be added without recompiling. Its own
         mocap body, so that moving and resizing it reaches the collision midphase. -->
    <body name="obstacle" mocap="true" pos="0.1 0.1 0.05">
      <geom name="obstacle" type="box" size="0.02 0.02 0.05" rgba="0.15 0.35 0.85 0" contype="0" conaffinity="0"/>
    </body>

    <!-- The robot's shoulder housing and the beam that holds it (visual only). -->
    <geom name="shoulder_housing" type="box" pos="0 -0.09 0.56" size="0.045 0.045 0.045"
          rgba="0.35 0.37 0.4 1" class="visual"/>
    <geom name="beam" type="box" pos="-0.17 -0.09 0.56" size="0.13 0.025 0.025" rgba="0.35 0.37 0.4 1"
          class="visual"/>

    <camera name="head" mode="fixed" pos="0.6 -0.1 0.5" xyaxes="0 1 0 -0.55 0 0.835" fovy="40"/>
    <camera name="overview" mode="fixed" pos="0.9 0.55 0.75" xyaxes="-0.6 0.8 0 -0.4 -0.3 0.866" fovy="50"/>

    <body name="upper_arm" pos="0 -0.09 0.56" gravcomp="1">
      <joint name="shoulder" axis="1 0 0" range="-2.2 2.2" armature="0.02"/>
      <geom name="upper_arm" class="link" fromto="0 0 0 0 0 -0.28" size="0.025"/>
      <body name="forearm" pos="0 0 -0.28" gravcomp="1">
        <joint name="elbow" axis="1 0 0" range="0.05 2.95" armature="0.02"/>
        <geom name="forearm" class="link" fromto="0 0 0 0 0 -0.28" size="0.02"/>
        <body name="hand" pos="0 0 -0.28" gravcomp="1">
          <joint name="wrist" axis="1 0 0" range="-3.0 3.0" armature="0.01"/>
          <geom name="wrist" class="link" fromto="0 0 0 0 0 -0.11" size="0.016"/>
          <geom name="palm" class="hand" type="box" pos="0 0 -0.125" size="0.062 0.014 0.008"/>
          <site name="grip" pos="0 0 -0.16" size="0.004" rgba="1 1 0 0"/>
          <body name="finger_left" pos="-0.049 0 0" gravcomp="1">
            <joint name="finger_left" type="slide" axis="1 0 0" range="0 0.04" damping="15" armature="0.005"/>
            <geom name="finger_left/stem" class="hand" type="box" pos="-0.004 0 -0.1445" size="0.004 0.008 0.0115"/>
            <geom name="finger_left/pad" class="pad" pos="0 0 -0.16" size="0.004 0.008 0.004"/>
          </body>
          <body name="finger_right" pos="0.049 0 0" gravcomp="1">
            <joint name="finger_right" type="slide" axis="-1 0 0" range="0 0.04" damping="15" armature="0.005"/>
            <geom name="finger_right/stem" class="hand" type="box" pos="0.004 0 -0.1445" size="0.004 0.008 0.0115"/>
            <geom name="finger_right/pad" class="pad" pos="0 0 -0.16" size="0.004 0.008 0.004"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder" joint="shoulder" kp="400" dampratio="1" forcerange="-60 60"/>
    <position name="elbow" joint="elbow" kp="300" dampratio="1" forcerange="-40 40"/>
    <position name="wrist" joint="wrist" kp="80" dampratio="1" forcerange="-15 15"/>
    <position name="finger_left" joint="finger_left" kp="400" forcerange="-2.5 2.5"/>
    <position name="finger_right" joint="finger_right" kp="400" forcerange="-2.5 2.5"/>
  </actuator>
</mujoco>
