<!--
  KUKA LBR iiwa 14 R820, written for RL-SCT with primitive shapes only (no meshes).

  Kinematics, link inertias and joint ranges: the published numbers (MuJoCo Menagerie
  kuka_iiwa_14/iiwa14.xml, itself from Drake's iiwa_description).  Torque limits (actuatorfrcrange)
  and joint damping: Drake iiwa_description / KUKA brochure.  Joint velocity limits have no MJCF
  field; they live in sct_sim/robot.py (VELOCITY_LIMITS).

  The same file builds the pinocchio model (pin.buildModelFromMJCF): it is self-contained (no
  include), the arm is the first and only worldbody body, and everything pinocchio does not read
  (gravcomp, actuators, contact bits) is ignored there.

  Groups: visual geoms group 2 (no contacts), collision geoms group 3 (capsules/cylinders).
  Collision bits: contype 2 / conaffinity 1, so the arm never collides with itself or its tool but
  does with the environment (contype 1) and the balls.
  Position servos (force = kp (ctrl - q) - kv dq): kp 2000 / 2000 / 1500 / 1500 / 300 / 300 / 100
  N m/rad, kv close to critical damping for the joint inertia with the thermos held (about 3, 3, 1,
  1, 0.05, 0.06, 0.003 kg m^2).  Menagerie uses kp 2000, kv 200 on every joint; on the light wrist
  joints that is 15-20 times overdamped and, with the controller's velocity feed-forward, drives
  the 40 N m wrist motors into their torque limit.  ctrlrange is the joint range widened by
  0.25 rad because the controller adds a velocity lead (kv/kp * dq_ref) to the position target.
  Gravity compensation: gravcomp="1" on every link and actuatorgravcomp on every joint, so the
  compensation is part of the actuator force and obeys the torque limits.
-->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="iiwa">
      <joint axis="0 0 1" damping="0.5" actuatorgravcomp="true"/>
      <general gaintype="fixed" biastype="affine"/>
      <default class="iiwa_visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" material="iiwa_grey"/>
        <default class="iiwa_visual_joint">
          <geom type="cylinder" material="iiwa_orange"/>
        </default>
      </default>
      <default class="iiwa_collision">
        <geom type="capsule" group="3" contype="2" conaffinity="1" rgba="0.8 0.3 0.3 0.4"/>
      </default>
      <site size="0.005" group="4" rgba="1 0 0 1"/>
      <!-- joint classes: ranges and torque limits -->
      <default class="j1">
        <joint range="-2.96706 2.96706" actuatorfrcrange="-320 320"/>
        <general gainprm="2000" biasprm="0 -2000 -160" ctrlrange="-3.21706 3.21706" forcerange="-320 320"/>
      </default>
      <default class="j2">
        <joint range="-2.0944 2.0944" actuatorfrcrange="-320 320"/>
        <general gainprm="2000" biasprm="0 -2000 -160" ctrlrange="-2.3444 2.3444" forcerange="-320 320"/>
      </default>
      <default class="j3">
        <joint range="-2.96706 2.96706" actuatorfrcrange="-176 176"/>
        <general gainprm="1500" biasprm="0 -1500 -80" ctrlrange="-3.21706 3.21706" forcerange="-176 176"/>
      </default>
      <default class="j4">
        <joint range="-2.0944 2.0944" actuatorfrcrange="-176 176"/>
        <general gainprm="1500" biasprm="0 -1500 -80" ctrlrange="-2.3444 2.3444" forcerange="-176 176"/>
      </default>
      <default class="j5">
        <joint range="-2.96706 2.96706" actuatorfrcrange="-110 110"/>
        <general gainprm="300" biasprm="0 -300 -8" ctrlrange="-3.21706 3.21706" forcerange="-110 110"/>
      </default>
      <default class="j6">
        <joint range="-2.0944 2.0944" actuatorfrcrange="-40 40"/>
        <general gainprm="300" biasprm="0 -300 -8" ctrlrange="-2.3444 2.3444" forcerange="-40 40"/>
      </default>
      <default class="j7">
        <joint range="-3.05433 3.05433" actuatorfrcrange="-40 40"/>
        <general gainprm="100" biasprm="0 -100 -1.2" ctrlrange="-3.30433 3.30433" forcerange="-40 40"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="iiwa_grey" rgba="0.82 0.82 0.84 1"/>
    <material name="iiwa_orange" rgba="0.95 0.45 0.05 1"/>
    <material name="iiwa_dark" rgba="0.15 0.15 0.17 1"/>
  </asset>

  <worldbody>
    <body name="base" childclass="iiwa" gravcomp="1">
      <inertial pos="-0.1 0 0.07" mass="5" diaginertia="0.05 0.06 0.03"/>
      <geom class="iiwa_visual" type="cylinder" size="0.11 0.05" pos="0 0 0.05" material="iiwa_dark"/>
      <geom class="iiwa_visual" type="cylinder" size="0.085 0.055" pos="0 0 0.1" />
      <geom class="iiwa_collision" type="cylinder" size="0.11 0.0785" pos="0 0 0.0785"/>
      <body name="link1" pos="0 0 0.1575" gravcomp="1">
        <inertial pos="0 -0.03 0.12" mass="5.76" diaginertia="0.0333 0.033 0.0123"/>
        <joint name="joint1" class="j1"/>
        <geom class="iiwa_visual" size="0.075" fromto="0 0 0.02 0 0 0.13"/>
        <geom class="iiwa_visual_joint" size="0.076 0.07" pos="0 0 0.2025" quat="1 1 0 0"/>
        <geom class="iiwa_collision" size="0.075" fromto="0 0 0.03 0 0 0.2025"/>
        <body name="link2" pos="0 0 0.2025" quat="0 0 1 1" gravcomp="1">
          <inertial pos="0.0003 0.059 0.042" quat="0 0 1 1" mass="6.35" diaginertia="0.0305 0.0304 0.011"/>
          <joint name="joint2" class="j2"/>
          <geom class="iiwa_visual" size="0.07" fromto="0 0.07 0 0 0.2045 0"/>
          <geom class="iiwa_collision" size="0.075" fromto="0 0 0 0 0.2045 0"/>
          <body name="link3" pos="0 0.2045 0" quat="0 0 1 1" gravcomp="1">
            <inertial pos="0 0.03 0.13" mass="3.5" diaginertia="0.025 0.0238 0.0076"/>
            <joint name="joint3" class="j3"/>
            <geom class="iiwa_visual" size="0.068" fromto="0 0 0 0 0 0.14"/>
            <geom class="iiwa_visual_joint" size="0.07 0.065" pos="0 0 0.2155" quat="1 1 0 0"/>
            <geom class="iiwa_collision" size="0.07" fromto="0 0 0 0 0 0.2155"/>
            <body name="link4" pos="0 0 0.2155" quat="1 1 0 0" gravcomp="1">
              <inertial pos="0 0.067 0.034" quat="1 1 0 0" mass="3.5" diaginertia="0.017 0.0164 0.006"/>
              <joint name="joint4" class="j4"/>
              <geom class="iiwa_visual" size="0.065" fromto="0 0.065 0 0 0.1845 0"/>
              <geom class="iiwa_collision" size="0.068" fromto="0 0 0 0 0.1845 0"/>
              <body name="link5" pos="0 0.1845 0" quat="0 0 1 1" gravcomp="1">
                <inertial pos="0.0001 0.021 0.076" mass="3.5" diaginertia="0.01 0.0087 0.00449"/>
                <joint name="joint5" class="j5"/>
                <geom class="iiwa_visual" size="0.062" fromto="0 0 0 0 0 0.15"/>
                <geom class="iiwa_visual_joint" size="0.062 0.06" pos="0 0 0.2155" quat="1 1 0 0"/>
                <geom class="iiwa_collision" size="0.063" fromto="0 0 0 0 0 0.2155"/>
                <body name="link6" pos="0 0 0.2155" quat="1 1 0 0" gravcomp="1">
                  <inertial pos="0 0.0006 0.0004" quat="1 1 0 0" mass="1.8" diaginertia="0.0049 0.0047 0.0036"/>
                  <joint name="joint6" class="j6"/>
                  <geom class="iiwa_visual" size="0.058" fromto="0 0.03 0 0 0.075 0"/>
                  <geom class="iiwa_collision" size="0.062" fromto="0 0 0 0 0.07 0"/>
                  <body name="link7" pos="0 0.081 0" quat="0 0 1 1" gravcomp="1">
                    <inertial pos="0 0 0.02" mass="1.2" diaginertia="0.001 0.001 0.001"/>
                    <joint name="joint7" class="j7"/>
                    <geom class="iiwa_visual" type="cylinder" size="0.05 0.0225" pos="0 0 0.0225" material="iiwa_dark"/>
                    <geom class="iiwa_collision" type="cylinder" size="0.05 0.0225" pos="0 0 0.0225"/>
                    <site name="attachment_site" pos="0 0 0.045"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="actuator1" class="j1" joint="joint1"/>
    <general name="actuator2" class="j2" joint="joint2"/>
    <general name="actuator3" class="j3" joint="joint3"/>
    <general name="actuator4" class="j4" joint="joint4"/>
    <general name="actuator5" class="j5" joint="joint5"/>
    <general name="actuator6" class="j6" joint="joint6"/>
    <general name="actuator7" class="j7" joint="joint7"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0.785398 0 -1.5708 0 0 0" ctrl="0 0.785398 0 -1.5708 0 0 0"/>
  </keyframe>
</mujoco>
