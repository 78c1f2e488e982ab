<!-- The rolling ball: a solid sphere on a free joint. Radius and mass of a golf-ball-sized
     plastic ball; rolling friction [m] gives a small, realistic rolling resistance. -->
<mujoco model="ball">
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="ball">
      <geom type="sphere" size="0.02" mass="0.04" condim="6" friction="0.8 0.005 0.00003"
            priority="1" solref="0.004 1" solimp="0.95 0.99 0.001" rgba="0.85 0.1 0.1 1"/>
    </default>
  </default>
  <worldbody>
    <body name="ball">
      <freejoint name="ball"/>
      <geom name="ball" class="ball"/>
    </body>
  </worldbody>
</mujoco>
