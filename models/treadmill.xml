<!-- Treadmill: a belt body on a slide joint, driven by a force-limited velocity actuator.
     The belt's top surface is at z = 0. Obstacle boxes are added to the belt body by
     elegant_mj.model, so they ride on it. -->
<mujoco model="treadmill">
  <default>
    <default class="belt">
      <geom contype="0" conaffinity="0" rgba="0.2 0.22 0.25 1"/>
      <default class="obstacle">
        <!-- Collides with the leg (contype 1), never with the belt it is fixed to. -->
        <geom type="box" contype="2" conaffinity="1" condim="3" friction="0.5 0.005 0.0001"
              solref="0.004 1" solimp="0.95 0.99 0.0005" rgba="0.85 0.25 0.2 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="belt" childclass="belt">
      <joint name="belt" type="slide" axis="1 0 0" damping="0.01" armature="0.01"/>
      <geom name="belt" type="box" size="2.5 0.05 0.005" pos="1.0 0 -0.005" mass="0.1"/>
    </body>
  </worldbody>
  <contact>
    <!-- Foot-belt contact is a sensing skin, not a support: the leg is straight at q = 0, so the
         contact has no lever on q and a stiff one would push without limit. The hip's joint limit
         holds the leg in stance; this near-zero-impedance pair only lets the contact sensor see
         stance and swing. -->
    <pair name="foot_belt" geom1="foot" geom2="belt" condim="1"
          solimp="0.0001 0.0001 0.001 0.5 2" solref="0.02 1"/>
  </contact>
  <actuator>
    <velocity name="belt_drive" joint="belt" kv="200" forcerange="-5 5" ctrlrange="-1 1"/>
  </actuator>
  <sensor>
    <jointpos name="belt_x" joint="belt"/>
    <jointvel name="belt_v" joint="belt"/>
  </sensor>
</mujoco>
