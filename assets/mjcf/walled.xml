<!-- Environment 1 of the paper (section IV-A): a rectangular board with four walls.
     Board frame: origin at the centre of the top surface, x along the long side, y from
     the robot's edge (-y) to the human's edge (+y), z up. The two holding points (pivots)
     sit on the long edges, both shifted 0.12 m along +x from the edges' centres, so the
     ball starts (at the pivots' midpoint) off the board's centre. -->
<mujoco model="walled_board">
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
    <texture name="aruco_0" type="2d" file="../textures/aruco_4x4_50_0.png"/>
    <material name="aruco_0" texture="aruco_0" specular="0"/>
    <texture name="aruco_1" type="2d" file="../textures/aruco_4x4_50_1.png"/>
    <material name="aruco_1" texture="aruco_1" specular="0"/>
    <texture name="aruco_2" type="2d" file="../textures/aruco_4x4_50_2.png"/>
    <material name="aruco_2" texture="aruco_2" specular="0"/>
    <texture name="aruco_3" type="2d" file="../textures/aruco_4x4_50_3.png"/>
    <material name="aruco_3" texture="aruco_3" specular="0"/>
  </asset>
  <worldbody>
    <body name="board" pos="-0.12 0.60 0.225">
      <freejoint name="board"/>
      <geom name="plate" class="board" size="0.30 0.20 0.005" pos="0 0 -0.005" material="board_top"/>
      <geom name="wall_pos_x" class="wall" size="0.005 0.20 0.02" pos="0.295 0 0.02"/>
      <geom name="wall_neg_x" class="wall" size="0.005 0.20 0.02" pos="-0.295 0 0.02"/>
      <geom name="wall_pos_y" class="wall" size="0.29 0.005 0.02" pos="0 0.195 0.02"/>
      <geom name="wall_neg_y" class="wall" size="0.29 0.005 0.02" pos="0 -0.195 0.02"/>
      <geom name="aruco_0" class="marker" pos="-0.255 -0.155 0.00025" material="aruco_0"/>
      <geom name="aruco_1" class="marker" pos="0.255 -0.155 0.00025" material="aruco_1"/>
      <geom name="aruco_2" class="marker" pos="0.255 0.155 0.00025" material="aruco_2"/>
      <geom name="aruco_3" class="marker" pos="-0.255 0.155 0.00025" material="aruco_3"/>
      <site name="robot_grip" pos="0.12 -0.20 -0.005" size="0.008" group="4"/>
      <site name="human_grip" pos="0.12 0.20 -0.005" size="0.008" group="4"/>
      <site name="ball_start" pos="0.12 0 0" size="0.005" group="4"/>
    </body>
  </worldbody>
  <custom>
    <!-- Region the ball's centre can reach, [x_min x_max y_min y_max] in the board frame [m]. -->
    <numeric name="ball_extent" data="-0.27 0.27 -0.17 0.17"/>
    <!-- Extent of the plate itself [m], beyond which a ball has left the board. -->
    <numeric name="plate_extent" data="-0.30 0.30 -0.20 0.20"/>
  </custom>
</mujoco>
