<!-- Environment 2 of the paper (section IV-A): a square board with two adjacent walls
     removed. Board frame as in walled.xml. Walls remain on the -x side and on the robot's
     edge (-y); the +x edge and the human's edge (+y) are open, and a ball rolling over them
     falls off, which ends the episode. The pivots sit at the centres of the two y-edges. -->
<mujoco model="open_board">
  <compiler angle="radian" autolimits="true"/>
  <include file="room.xml"/>
  <include file="ball.xml"/>
  <include file="hand.xml"/>
  <default>
    <default class="board">
      <geom type="box" density="400" friction="0.8 0.005 0.00003" rgba="0.78 0.64 0.45 1"/>
      <default class="wall">
        <geom rgba="0.55 0.42 0.28 1"/>
      </default>
    </default>
    <!-- ArUco markers for the ball camera (twin/camera): printed squares, visual only and
         massless. Geom aruco_<id> carries the texture of marker <id>; twin.camera.markers
         reads the layout from these geoms. -->
    <default class="marker">
      <geom type="box" size="0.03 0.03 0.00025" contype="0" conaffinity="0" group="2" density="0"/>
    </default>
  </default>
  <asset>
    <material name="board_top" rgba="0.78 0.64 0.45 1"/>
    <texture name="aruco_4" type="2d" file="../textures/aruco_4x4_50_4.png"/>
    <material name="aruco_4" texture="aruco_4" specular="0"/>
    <texture name="aruco_5" type="2d" file="../textures/aruco_4x4_50_5.png"/>
    <material name="aruco_5" texture="aruco_5" specular="0"/>
    <texture name="aruco_6" type="2d" file="../textures/aruco_4x4_50_6.png"/>
    <material name="aruco_6" texture="aruco_6" specular="0"/>
    <texture name="aruco_7" type="2d" file="../textures/aruco_4x4_50_7.png"/>
    <material name="aruco_7" texture="aruco_7" specular="0"/>
  </asset>
  <worldbody>
    <body name="board" pos="0 0.65 0.225">
      <freejoint name="board"/>
      <geom name="plate" class="board" size="0.25 0.25 0.005" pos="0 0 -0.005" material="board_top"/>
      <geom name="wall_neg_x" class="wall" size="0.005 0.25 0.02" pos="-0.245 0 0.02"/>
      <geom name="wall_neg_y" class="wall" size="0.24 0.005 0.02" pos="0.005 -0.245 0.02"/>
      <geom name="aruco_4" class="marker" pos="-0.205 -0.205 0.00025" material="aruco_4"/>
      <geom name="aruco_5" class="marker" pos="0.205 -0.205 0.00025" material="aruco_5"/>
      <geom name="aruco_6" class="marker" pos="0.205 0.205 0.00025" material="aruco_6"/>
      <geom name="aruco_7" class="marker" pos="-0.205 0.205 0.00025" material="aruco_7"/>
      <site name="robot_grip" pos="0 -0.25 -0.005" size="0.008" group="4"/>
      <site name="human_grip" pos="0 0.25 -0.005" size="0.008" group="4"/>
      <site name="ball_start" pos="0 0 0" size="0.005" group="4"/>
    </body>
  </worldbody>
  <custom>
    <numeric name="ball_extent" data="-0.22 0.25 -0.22 0.25"/>
    <numeric name="plate_extent" data="-0.25 0.25 -0.25 0.25"/>
  </custom>
</mujoco>
