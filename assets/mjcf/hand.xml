<!-- The human's hand: a mocap body moved by the human side. The grip site is welded to the
     board's human_grip site; the weld's softness stands in for the compliance of a person's
     arm. Visual only: the hand never collides. -->
<mujoco model="human_hand">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="hand">
      <geom contype="0" conaffinity="0" group="2" rgba="0.93 0.75 0.62 1"/>
    </default>
  </default>
  <worldbody>
    <body name="human_hand" mocap="true">
      <site name="hand_grip" size="0.008" rgba="0.9 0.6 0.1 1" group="4"/>
      <geom name="palm" class="hand" type="box" size="0.045 0.02 0.012" pos="0 0.02 0"/>
      <geom name="forearm" class="hand" type="capsule" size="0.03" fromto="0 0.05 0 0 0.30 -0.05"/>
    </body>
  </worldbody>
</mujoco>
