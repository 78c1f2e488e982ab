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
  </default>
  <asset>
    <material name="board_top" rgba="0.78 0.64 0.45 1"/>
  </asset>
  <worldbody>
    <body name="board" pos="-0.12 0.60 0.225">
      <freejoint name="board"/>
      <geom name="plate" class="board" size="0.30 0.20 0.005" pos="0 0 -0.005" material="board_top"/>
      <geom name="wall_pos_x" class="wall" size="0.005 0.20 0.02" pos="0.295 0 0.02"/>
      <geom name="wall_neg_x" class="wall" size="0.005 0.20 0.02" pos="-0.295 0 0.02"/>
      <geom name="wall_pos_y" class="wall" size="0.29 0.005 0.02" pos="0 0.195 0.02"/>
      <geom name="wall_neg_y" class="wall" size="0.29 0.005 0.02" pos="0 -0.195 0.02"/>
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
