<!--
  Co-Ex self-balancing, underactuated bipedal exoskeleton, without its wearer.

  Nominal exo adjusted for a 1.80 m wearer: lengths of PROTOCOL.md (195 cm wearer)
  times s = 1800/1950, rounded to 0.1 mm. Foot hardware is not scaled.
  Every number below is listed, with its source or the reasoning behind it, in docs/model.md.

  Frames: world z up, x forward, y left. Every joint axis is +x or +y of its parent at
  q = 0; positive = right-hand rotation about that axis:
    hip A/A  (+x): abduction of the left leg, adduction of the right leg
    hip F/E  (+y): extension (foot moves back)
    knee     (+y): flexion
    ankle    (+y): plantarflexion (toes down)
  With all joints at 0 the legs hang vertically and the soles lie on z = 0.

  Collision bits (floor in scene.xml: contype 1, conaffinity 3):
    feet        contype 1, conaffinity 0   -> touch the floor only
    other geoms contype 2, conaffinity 0   -> touch the floor only (fall detection)
    visual      contype 0, conaffinity 0, group 1
-->
<mujoco model="coex">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <default>
    <default class="coex">
      <joint type="hinge" armature="0.05" damping="0" frictionloss="0"/>
      <motor gear="1" ctrllimited="true"/>
      <site group="4" size="0.01" rgba="1 0.2 0.2 1"/>
      <geom contype="2" conaffinity="0" group="2" rgba="0.7 0.7 0.75 1"/>
      <default class="foot">
        <geom type="box" size="0.125 0.07 0.011" contype="1" conaffinity="0" priority="1"
          condim="3" friction="1.0 0.005 0.0001" solref="0.004 1" group="2"
          rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="sea">
        <geom type="cylinder" size="0.046 0.0513" rgba="0.85 0.45 0.1 1"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="pelvis" pos="0 0 0.9831" childclass="coex">
      <freejoint name="root"/>
      <!-- the two hip housings (2 x 1.566 kg), boxes 0.12 x 0.08 x 0.12 at y = +-0.1274 -->
      <inertial pos="0 0 0" mass="3.132" diaginertia="0.05626 0.007517 0.05626"/>
      <geom name="l_hip_housing" type="box" size="0.06 0.04 0.06" pos="0 0.1274 0"/>
      <geom name="r_hip_housing" type="box" size="0.06 0.04 0.06" pos="0 -0.1274 0"/>
      <geom name="pelvis_bar" class="visual" type="capsule" size="0.02"
        fromto="0 0.1274 0 0 -0.1274 0"/>
      <site name="torso" pos="0 0 0"/>

      <!-- backpack: battery, computer, trunk support (assumption: closes the budget to 40 kg) -->
      <body name="trunk_brace" pos="-0.1062 0 0.2492">
        <inertial pos="0 0 0" mass="5.82" diaginertia="0.0873 0.05456 0.05456"/>
        <geom name="trunk_brace" type="box" size="0.075 0.15 0.15"/>
      </body>

      <!-- pelvis SEAs driving hip A/A, motor axis along x -->
      <body name="l_sea_hip_aa" pos="0 0.1274 0">
        <inertial pos="0 0 0" mass="2.85" diaginertia="0.003 0.004 0.004"/>
        <geom name="l_sea_hip_aa" class="sea" zaxis="1 0 0"/>
      </body>
      <body name="r_sea_hip_aa" pos="0 -0.1274 0">
        <inertial pos="0 0 0" mass="2.85" diaginertia="0.003 0.004 0.004"/>
        <geom name="r_sea_hip_aa" class="sea" zaxis="1 0 0"/>
      </body>

      <!-- left leg -->
      <body name="l_hip_aa" pos="0 0.088 0">
        <joint name="l_hip_aa" axis="1 0 0" range="-0.35 0.35"/>
        <inertial pos="-0.0549 0.0549 0" mass="0.957" diaginertia="0.001436 0.001436 0.002297"/>
        <geom name="l_hip_aa_link" type="box" size="0.06 0.06 0.03" pos="-0.0549 0.0549 0"/>
        <!-- hip SEAs: hip lateral offset outboard, hip frontal offset behind; axis along y -->
        <body name="l_sea_hip_fe" pos="-0.1098 0.1098 0">
          <inertial pos="0 0 0" mass="2.85" diaginertia="0.004 0.003 0.004"/>
          <geom name="l_sea_hip_fe" class="sea" zaxis="0 1 0"/>
        </body>
        <body name="l_sea_knee" pos="-0.1098 0.1098 0">
          <inertial pos="0 0 0" mass="2.85" diaginertia="0.004 0.003 0.004"/>
          <geom name="l_sea_knee" class="sea" zaxis="0 1 0"/>
        </body>
        <body name="l_sea_ankle" pos="-0.1098 0.1098 0">
          <inertial pos="0 0 0" mass="2.85" diaginertia="0.004 0.003 0.004"/>
          <geom name="l_sea_ankle" class="sea" zaxis="0 1 0"/>
        </body>
        <body name="l_thigh" pos="0 0 0">
          <joint name="l_hip_fe" axis="0 1 0" range="-1.75 0.52"/>
          <inertial pos="0 0 -0.2631" mass="1.582" diaginertia="0.03793 0.03793 0.002848"/>
          <geom name="l_thigh" type="capsule" size="0.06" fromto="0 0 0 0 0 -0.5262"/>
          <body name="l_shank" pos="0 0 -0.5262">
            <joint name="l_knee" axis="0 1 0" range="-0.05 2.0"/>
            <inertial pos="0 0 -0.19845" mass="1.096" diaginertia="0.01507 0.01507 0.00137"/>
            <geom name="l_shank" type="capsule" size="0.05" fromto="0 0 0 0 0 -0.3969"/>
            <body name="l_foot" pos="0 0 -0.3969">
              <joint name="l_ankle" axis="0 1 0" range="-0.45 0.60"/>
              <inertial pos="0 0 -0.049" mass="0.489" diaginertia="0.0008184 0.002567 0.003346"/>
              <geom name="l_foot" class="foot" pos="0 0 -0.049"/>
              <site name="l_sole" pos="0 0 -0.06"/>
            </body>
          </body>
        </body>
      </body>

      <!-- right leg (mirror of the left in y; same axes, so the same angles mirror A/A) -->
      <body name="r_hip_aa" pos="0 -0.088 0">
        <joint name="r_hip_aa" axis="1 0 0" range="-0.35 0.35"/>
        <inertial pos="-0.0549 -0.0549 0" mass="0.957" diaginertia="0.001436 0.001436 0.002297"/>
        <geom name="r_hip_aa_link" type="box" size="0.06 0.06 0.03" pos="-0.0549 -0.0549 0"/>
        <body name="r_sea_hip_fe" pos="-0.1098 -0.1098 0">
          <inertial pos="0 0 0" mass="2.85" diaginertia="0.004 0.003 0.004"/>
          <geom name="r_sea_hip_fe" class="sea" zaxis="0 1 0"/>
        </body>
        <body name="r_sea_knee" pos="-0.1098 -0.1098 0">
          <inertial pos="0 0 0" mass="2.85" diaginertia="0.004 0.003 0.004"/>
          <geom name="r_sea_knee" class="sea" zaxis="0 1 0"/>
        </body>
        <body name="r_sea_ankle" pos="-0.1098 -0.1098 0">
          <inertial pos="0 0 0" mass="2.85" diaginertia="0.004 0.003 0.004"/>
          <geom name="r_sea_ankle" class="sea" zaxis="0 1 0"/>
        </body>
        <body name="r_thigh" pos="0 0 0">
          <joint name="r_hip_fe" axis="0 1 0" range="-1.75 0.52"/>
          <inertial pos="0 0 -0.2631" mass="1.582" diaginertia="0.03793 0.03793 0.002848"/>
          <geom name="r_thigh" type="capsule" size="0.06" fromto="0 0 0 0 0 -0.5262"/>
          <body name="r_shank" pos="0 0 -0.5262">
            <joint name="r_knee" axis="0 1 0" range="-0.05 2.0"/>
            <inertial pos="0 0 -0.19845" mass="1.096" diaginertia="0.01507 0.01507 0.00137"/>
            <geom name="r_shank" type="capsule" size="0.05" fromto="0 0 0 0 0 -0.3969"/>
            <body name="r_foot" pos="0 0 -0.3969">
              <joint name="r_ankle" axis="0 1 0" range="-0.45 0.60"/>
              <inertial pos="0 0 -0.049" mass="0.489" diaginertia="0.0008184 0.002567 0.003346"/>
              <geom name="r_foot" class="foot" pos="0 0 -0.049"/>
              <site name="r_sole" pos="0 0 -0.06"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="coex" name="l_hip_aa" joint="l_hip_aa" ctrlrange="-200 200"/>
    <motor class="coex" name="l_hip_fe" joint="l_hip_fe" ctrlrange="-300 300"/>
    <motor class="coex" name="l_knee" joint="l_knee" ctrlrange="-250 250"/>
    <motor class="coex" name="l_ankle" joint="l_ankle" ctrlrange="-200 200"/>
    <motor class="coex" name="r_hip_aa" joint="r_hip_aa" ctrlrange="-200 200"/>
    <motor class="coex" name="r_hip_fe" joint="r_hip_fe" ctrlrange="-300 300"/>
    <motor class="coex" name="r_knee" joint="r_knee" ctrlrange="-250 250"/>
    <motor class="coex" name="r_ankle" joint="r_ankle" ctrlrange="-200 200"/>
  </actuator>
</mujoco>
