<!-- The room every board scene includes: a table whose top is the robot's mounting plane
     (z = 0), light, the cameras and the physics options. twin/scene.py attaches the MICO
     to a board scene and adds the two grips. -->
<mujoco model="board_scene">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-25" offwidth="640" offheight="480"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
    <material name="table" rgba="0.35 0.35 0.38 1"/>
  </asset>
  <worldbody>
    <light pos="0 0.6 2.0" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" pos="0 0 -0.75" material="groundplane"/>
    <geom name="table" type="box" size="0.6 0.7 0.02" pos="0 0.45 -0.02" material="table"/>
    <camera name="overhead" pos="-0.08 0.735 1.13" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="perspective" pos="1.1 -0.3 0.9" xyaxes="0.45 0.89 0 -0.45 0.23 0.86" fovy="45"/>
  </worldbody>
</mujoco>
