<!--
  Kinova MICO 6-DOF arm with the 2-finger hand (m1n6s200): primitive collision shapes and
  Kinova's own visual meshes.

  Numbers come from FACTS.md next to this file (README.md says which section holds which number):
  kinematic chain = kinova-ros m1n6s200 URDF (body quaternions computed from its rpy),
  inertials = kinova-ros inertial description, limits and efforts = Kinova.
  Gains, armature, damping, colours and the collision shapes' lengths along the joint axes
  are tuned, not from the facts.

  Visual meshes (meshes/, BSD-3-Clause, Copyright Kinova Robotics: meshes/LICENSE) are
  kinova-ros kinova_description meshes decimated by scripts/decimate_meshes.py; each sits
  at its link frame as in kinova_common.xacro. As in MuJoCo Menagerie, visual geoms are
  group 2 with contype/conaffinity 0 and density 0, and every body has an explicit
  inertial: the meshes change neither contacts nor masses.
-->
<mujoco model="mico">
  <compiler angle="radian" autolimits="true" meshdir="meshes"/>

  <default>
    <default class="mico">
      <joint type="hinge" axis="0 0 1"/>
      <site group="4" size="0.005" rgba="1 0.5 0 0.5"/>
      <default class="large">
        <joint armature="0.1" damping="1"/>
        <position kp="2000" kv="40"/>
      </default>
      <default class="small">
        <joint armature="0.03" damping="0.3"/>
        <position kp="500" kv="8"/>
      </default>
      <default class="visual">
        <geom type="mesh" contype="0" conaffinity="0" group="2" density="0" material="mico_carbon"/>
        <default class="ring">
          <geom material="mico_ring"/>
        </default>
        <default class="finger">
          <geom material="mico_finger"/>
        </default>
      </default>
      <default class="collision">
        <geom group="3"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="mico_carbon" rgba="0.12 0.12 0.13 1" specular="0.3" shininess="0.4"/>
    <material name="mico_housing" rgba="0.22 0.22 0.24 1" specular="0.3" shininess="0.3"/>
    <material name="mico_ring" rgba="0.62 0.64 0.68 1" specular="0.6" shininess="0.6"/>
    <material name="mico_finger" rgba="0.05 0.05 0.05 1" specular="0.2" shininess="0.2"/>
    <mesh name="base" file="base.stl"/>
    <mesh name="shoulder" file="shoulder.stl"/>
    <mesh name="arm" file="arm_mico.stl"/>
    <mesh name="forearm" file="forearm_mico.stl"/>
    <mesh name="wrist" file="wrist.stl"/>
    <mesh name="hand" file="hand_2finger.stl"/>
    <mesh name="finger_proximal" file="finger_proximal.stl"/>
    <mesh name="finger_distal" file="finger_distal.stl"/>
    <mesh name="ring_big" file="ring_big.stl"/>
    <mesh name="ring_small" file="ring_small.stl"/>
  </asset>

  <worldbody>
    <!-- The mounting face is the base frame's z = 0 plane. -->
    <body name="base" childclass="mico">
      <inertial pos="0 0 0.1255" mass="0.46784" diaginertia="9.51e-4 9.51e-4 3.74e-4"/>
      <geom name="base_visual" class="visual" mesh="base" material="mico_housing"/>
      <geom name="base_collision" class="collision" type="cylinder" size="0.0413 0.078375"
        pos="0 0 0.078375"/>

      <!-- joint_1: xyz 0 0 0.15675, rpy 0 pi 0 -->
      <body name="link_1" pos="0 0 0.15675" quat="0 0 1 0">
        <inertial pos="0 -0.002 -0.0605" mass="0.7477" diaginertia="1.52e-3 1.52e-3 5.98e-4"/>
        <joint name="joint_1" class="large" limited="false"/>
        <geom name="link_1_visual" class="visual" mesh="shoulder"/>
        <geom name="link_1_ring" class="ring" mesh="ring_big"/>
        <geom name="link_1_collision" class="collision" type="cylinder" size="0.0413 0.059375"
          pos="0 0 -0.059375"/>

        <!-- joint_2: xyz 0 0.0016 -0.11875, rpy -pi/2 0 pi -->
        <body name="link_2" pos="0 0.0016 -0.11875"
          quat="0 0 -0.7071067811865476 0.7071067811865476">
          <inertial pos="0 -0.145 -0.0076" mass="0.85968" diaginertia="4.67e-3 3.87e-4 4.67e-3"/>
          <joint name="joint_2" class="large" range="0.8726646259971648 5.410520681182422"/>
          <geom name="link_2_visual" class="visual" mesh="arm"/>
          <geom name="link_2_ring" class="ring" mesh="ring_big"/>
          <geom name="actuator_2_collision" class="collision" type="cylinder" size="0.0413 0.035"/>
          <geom name="link_2_collision" class="collision" type="box" size="0.035 0.185 0.017"
            pos="0 -0.145 -0.0076"/>

          <!-- joint_3: xyz 0 -0.290 0, rpy 0 pi 0 -->
          <body name="link_3" pos="0 -0.29 0" quat="0 0 1 0">
            <inertial pos="0 0.0463 -0.0065" mass="0.606" diaginertia="3.84e-4 1.21e-4 3.84e-4"/>
            <joint name="joint_3" class="large" range="0.6108652381980153 5.672320068981571"/>
            <geom name="link_3_visual" class="visual" mesh="forearm"/>
            <geom name="link_3_ring" class="ring" mesh="ring_big"/>
            <geom name="actuator_3_collision" class="collision" type="cylinder"
              size="0.0413 0.035"/>
            <geom name="link_3_collision" class="collision" type="cylinder" size="0.0315"
              fromto="0 0 -0.0086 0 0.1231 -0.0086"/>

            <!-- joint_4: xyz 0 0.1231 -0.0086, rpy -pi/2 0 pi -->
            <body name="link_4" pos="0 0.1231 -0.0086"
              quat="0 0 -0.7071067811865476 0.7071067811865476">
              <inertial pos="0 -0.037 -0.0642" mass="0.426367" diaginertia="7.7e-5 7.7e-5 1.43e-4"/>
              <joint name="joint_4" class="small" limited="false"/>
              <geom name="link_4_visual" class="visual" mesh="wrist"/>
              <geom name="link_4_ring" class="ring" mesh="ring_small"/>
              <geom name="link_4_collision" class="collision" type="capsule" size="0.0315"
                fromto="0 0 0 0 -0.03703 -0.06414"/>

              <!-- joint_5: xyz 0 -0.03703 -0.06414, rpy pi/3 0 pi -->
              <body name="link_5" pos="0 -0.03703 -0.06414"
                quat="0 0 0.5 0.8660254037844386">
                <inertial pos="0 -0.037 -0.0642" mass="0.426367"
                  diaginertia="7.7e-5 7.7e-5 1.43e-4"/>
                <joint name="joint_5" class="small" limited="false"/>
                <geom name="link_5_visual" class="visual" mesh="wrist"/>
                <geom name="link_5_ring" class="ring" mesh="ring_small"/>
                <geom name="link_5_collision" class="collision" type="capsule" size="0.0315"
                  fromto="0 0 0 0 -0.03703 -0.06414"/>

                <!-- joint_6: xyz 0 -0.03703 -0.06414, rpy pi/3 0 pi. link_6 is the rigid
                     2-finger hand (kinova-ros "hand_2finger"); the fingers are drawn, not
                     simulated. -->
                <body name="link_6" pos="0 -0.03703 -0.06414" quat="0 0 0.5 0.8660254037844386">
                  <inertial pos="0 0 -0.06" mass="0.78" diaginertia="3.71e-4 3.71e-4 6.24e-4"/>
                  <joint name="joint_6" class="small" limited="false"/>
                  <geom name="hand_visual" class="visual" mesh="hand"/>
                  <geom name="link_6_ring" class="ring" mesh="ring_small"/>
                  <!-- Fingers (kinova_finger_set.xacro): proximal at xyz -0.0025 +-0.03095
                       -0.11482, rpy -pi/2 0.6493 +-pi/2, turned about its z by its finger
                       joint (0..1.51); distal at xyz 0.044 -0.003 0 in the proximal frame,
                       its own joint at 0. Drawn, not simulated: the board hangs on the
                       robot_grip weld at the plate's mid-height, and the board's edge under
                       the grip is the plate with its wall on top (50 mm), off that centre
                       by 20 mm. Kinova's fingers move one by one, so each is drawn closed on
                       its side of that edge: finger 1 (up) at 0.58 rad on the wall's top,
                       finger 2 (down) at 1.30 rad under the plate; no vertex of either
                       enters the board by more than 0.5 mm (tests/test_grip_visuals.py). -->
                  <geom name="finger_1_visual" class="finger" mesh="finger_proximal"
                    pos="-0.0025 0.03095 -0.11482" quat="0.120151 -0.696824 -0.120151 0.696824"/>
                  <geom name="finger_1_tip_visual" class="finger" mesh="finger_distal"
                    pos="-0.0025 0.04851 -0.15527" quat="0.120151 -0.696824 -0.120151 0.696824"/>
                  <geom name="finger_2_visual" class="finger" mesh="finger_proximal"
                    pos="-0.0025 -0.03095 -0.11482" quat="0.694482 0.133024 0.694482 0.133024"/>
                  <geom name="finger_2_tip_visual" class="finger" mesh="finger_distal"
                    pos="-0.0025 -0.01748 -0.15681" quat="0.694482 0.133024 0.694482 0.133024"/>
                  <geom name="hand_collision" class="collision" type="box"
                    size="0.0315 0.054 0.06" pos="0 0 -0.06"/>
                  <!-- Kinova end-effector frame: link_6 -> EE xyz 0 0 -0.1600, rpy pi 0 pi/2.
                       +z is the approach direction, +x the finger-opening axis. -->
                  <site name="attachment_site" pos="0 0 -0.16"
                    quat="0 0.7071067811865476 0.7071067811865476 0"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="actuator_1" joint="joint_1" class="large" forcerange="-40 40"
      ctrlrange="-12.566370614359172 12.566370614359172"/>
    <position name="actuator_2" joint="joint_2" class="large" forcerange="-80 80"
      ctrlrange="0.8726646259971648 5.410520681182422"/>
    <position name="actuator_3" joint="joint_3" class="large" forcerange="-40 40"
      ctrlrange="0.6108652381980153 5.672320068981571"/>
    <position name="actuator_4" joint="joint_4" class="small" forcerange="-20 20"
      ctrlrange="-12.566370614359172 12.566370614359172"/>
    <position name="actuator_5" joint="joint_5" class="small" forcerange="-20 20"
      ctrlrange="-12.566370614359172 12.566370614359172"/>
    <position name="actuator_6" joint="joint_6" class="small" forcerange="-20 20"
      ctrlrange="-12.566370614359172 12.566370614359172"/>
  </actuator>

  <keyframe>
    <!-- Kinova home: 275.29 167.58 57.41 240.83 82.84 75.82 deg. -->
    <key name="home"
      qpos="4.8047168978 2.9248227605 1.0019935236 4.2032764376 1.4458307524 1.3233086389"
      ctrl="4.8047168978 2.9248227605 1.0019935236 4.2032764376 1.4458307524 1.3233086389"/>
  </keyframe>
</mujoco>
