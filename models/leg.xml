<!-- Two-link hindlimb of Lewis & Simo (1999), in SI units with one paper unit u = 0.05 m.
     Hip height A = 6 u = 0.30 m; thigh and shank are A/2 each. The knee is slaved to the
     hip by an equality constraint (knee = -2 q), so the foot stays under the hip at height
     H = A (1 - cos q): the paper's 1-DOF leg. Masses are those of a cat-sized hindlimb. -->
<mujoco model="elegant_leg">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="leg">
      <joint type="hinge" axis="0 -1 0" damping="0.002" armature="0.0002" solreflimit="0.002 1"/>
      <!-- Leg geoms collide with obstacles (conaffinity 2) only; never with each other. -->
      <geom contype="1" conaffinity="0" condim="3" friction="0.5 0.005 0.0001"
            solref="0.004 1" solimp="0.95 0.99 0.0005" rgba="0.85 0.6 0.4 1"/>
      <default class="thigh_visual">
        <geom contype="0" conaffinity="0" group="1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.30">
      <geom name="pelvis" type="box" size="0.02 0.03 0.015" pos="0 0 0.015" contype="0"
            conaffinity="0" rgba="0.5 0.5 0.55 1" mass="0.5"/>
      <body name="thigh" childclass="leg">
        <joint name="hip" range="0 1.3"/>
        <geom name="thigh" class="thigh_visual" type="capsule" fromto="0 0 0 0 0 -0.15"
              size="0.012" mass="0.15"/>
        <site name="hip" size="0.004"/>
        <body name="shank" pos="0 0 -0.15">
          <joint name="knee" range="-2.6 0"/>
          <site name="knee" size="0.004"/>
          <geom name="shank" type="capsule" fromto="0 0 0 0 0 -0.1482" size="0.002" mass="0.07"/>
          <!-- The sphere dips 0.2 mm into the belt at q = 0, so foot-belt contact is found in stance. -->
          <geom name="foot" type="sphere" pos="0 0 -0.1482" size="0.002" mass="0.03"/>
          <site name="foot" pos="0 0 -0.15" size="0.003"/>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <!-- knee = -2 hip keeps the foot directly under the hip. -->
    <joint name="knee_coupling" joint1="knee" joint2="hip" polycoef="0 -2 0 0 0"
           solref="0.002 1"/>
  </equality>

  <actuator>
    <!-- Eq. 1 of the paper: tau_FLEX dFlex/dt = -Flex + Lift, as MuJoCo's own filter
         activation (ctrl = Lift, act = Flex), driving a stiff position servo on q. -->
    <general name="muscle" joint="hip" dyntype="filter" dynprm="0.05" gaintype="fixed"
             gainprm="20" biastype="affine" biasprm="0 -20 -0.6" ctrlrange="0 20"
             actrange="0 20" forcerange="-8 8"/>
  </actuator>

  <sensor>
    <jointpos name="hip_q" joint="hip"/>
    <jointvel name="hip_qdot" joint="hip"/>
    <framepos name="foot_pos" objtype="site" objname="foot"/>
  </sensor>
</mujoco>
