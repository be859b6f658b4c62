<mujoco model="elegant_scene">
  <include file="leg.xml"/>
  <include file="treadmill.xml"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <worldbody>
    <light pos="0.2 -1 1.5" dir="0 1 -1"/>
    <camera name="side" pos="0.05 -0.9 0.18" xyaxes="1 0 0 0 0.2 1"/>
    <!-- Vision: a rangefinder just ahead of the foot, 0.1 u over the belt, looking forward. -->
    <site name="eye" pos="0.0025 0 0.005" zaxis="1 0 0" size="0.002"/>
  </worldbody>
  <sensor>
    <rangefinder name="range" site="eye"/>
  </sensor>
</mujoco>
