<!--
  A Unitree Go2-like quadruped written from published parameters, primitives only (no meshes).

  Sources (see ../shared/reference/go2_and_reward_design.md): link masses, COMs, principal inertias, hip
  offsets, link lengths (thigh 0.213 m, calf 0.213 m), joint ranges and torque limits (23.7 Nm hip/thigh,
  45.43 Nm knee) from MuJoCo Menagerie unitree_go2/go2.xml (BSD-3, derived from Unitree's go2_description
  URDF); total mass 15.206 kg. Collision shapes follow Menagerie's primitives, simplified to capsules.
  Principal inertias are placed on the body axes (Menagerie rotates some of them slightly).

  Orders (this file keeps ONE order everywhere, unlike Menagerie, whose qpos order differs from its
  actuator order):
    legs        FR, FL, RR, RL  (front-right, front-left, rear-right, rear-left)
    per leg     hip (abduction, axis x), thigh (axis y), calf / knee (axis y)
    qpos (19)   base xyz, base quat (w x y z), then FR_hip FR_thigh FR_calf FL_... RR_... RL_...
    qvel (18)   base linear velocity (world frame), base angular velocity (body frame), then 12 joints
    ctrl (12)   the same 12 joints in the same order: joint position targets in rad

  Actuation: position servos (PD) on every joint, tau = clip(kp (q_target - q) - kv qdot, +-forcerange),
  kp 20, kv 0.5 (legged_gym / unitree_rl_gym Go2). rlkit.envs.go2 overwrites kp and kv at load time from
  its config. The servo runs inside MuJoCo every physics step (no Python per substep), and the torque
  limit is the actuator's forcerange (which clips the whole PD torque, as legged_gym does). Joints add
  armature 0.01 (Menagerie) and a small passive damping of 0.1 Nm s/rad.

  Physics: timestep 0.005 s (the env steps 4 of these per 50 Hz control step), Euler integrator,
  pyramidal friction cone, impratio 1, PGS solver with 10 iterations (about 1.2-1.3x the steps/s of
  Newton here, with the same standing height and open-loop trot; Newton is one config switch away).
  Menagerie's elliptic cone with impratio 100 costs about 3x the CPU time. No joint frictionloss (it
  adds a constraint row per joint).

  Collisions: only robot-floor pairs (robot geoms contype 0 / conaffinity 1, floor contype 1 /
  conaffinity 0), no self-collision. Feet are spheres (condim 3); trunk, hips, thighs and calves also
  touch the floor so that falls and knee/trunk contacts are physical and can be penalized.
-->
<mujoco model="go2_rlkit">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" cone="pyramidal" impratio="1" solver="PGS" iterations="10"/>
  <size memory="512K"/>  <!-- per robot; a step uses about 26K, most of it the constraint arena -->

  <default>
    <default class="go2">
      <geom contype="0" conaffinity="1" condim="3" friction="0.6 0.02 0.01" rgba="0.25 0.27 0.3 1"/>
      <joint type="hinge" axis="0 1 0" armature="0.01" damping="0.1"/>
      <position kp="20" kv="0.5" inheritrange="1"/>
      <site group="4" rgba="1 0.3 0.3 0.5"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-1.0472 1.0472"/>
        <position forcerange="-23.7 23.7"/>
      </default>
      <default class="front_thigh">
        <joint range="-1.5708 3.4907"/>
        <position forcerange="-23.7 23.7"/>
      </default>
      <default class="rear_thigh">
        <joint range="-0.5236 4.5379"/>
        <position forcerange="-23.7 23.7"/>
      </default>
      <default class="knee">
        <joint range="-2.7227 -0.83776"/>
        <position forcerange="-45.43 45.43"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.022" pos="-0.002 0 -0.213" friction="0.8 0.02 0.01" priority="1"
              rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.3 0.4 0.5" width="512"
             height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.8 1" rgb2="0.1 0.15 0.2" width="256"
             height="256"/>
  </asset>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global offwidth="640" offheight="480"/>
  </visual>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="0" condim="3"
          friction="0.8 0.02 0.01"/>

    <body name="base" pos="0 0 0.34" childclass="go2">
      <freejoint name="root"/>
      <inertial pos="0.021112 0 -0.005366" mass="6.921" diaginertia="0.0244531 0.0980771 0.107027"/>
      <camera name="track" mode="trackcom" pos="0 -1.2 0.35" xyaxes="1 0 0 0 0.3 1"/>
      <geom name="trunk" type="box" size="0.1881 0.04675 0.057" rgba="0.75 0.75 0.78 1"/>
      <geom name="head" type="sphere" size="0.047" pos="0.293 0 -0.06" rgba="0.75 0.75 0.78 1"/>
      <site name="imu" pos="-0.02557 0 0.04232"/>

      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial pos="-0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom name="FR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" zaxis="0 1 0"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FR_thigh_joint" class="front_thigh"/>
          <geom name="FR_thigh" type="capsule" size="0.017" fromto="0 0 -0.03 0 0 -0.18"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.00062 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom name="FR_calf" type="capsule" size="0.013" fromto="0 0 -0.02 -0.002 0 -0.17"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" pos="-0.002 0 -0.213" size="0.025"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial pos="-0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom name="FL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" zaxis="0 1 0"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FL_thigh_joint" class="front_thigh"/>
          <geom name="FL_thigh" type="capsule" size="0.017" fromto="0 0 -0.03 0 0 -0.18"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.00062 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom name="FL_calf" type="capsule" size="0.013" fromto="0 0 -0.02 -0.002 0 -0.17"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" pos="-0.002 0 -0.213" size="0.025"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial pos="0.0054 -0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom name="RR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" zaxis="0 1 0"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RR_thigh_joint" class="rear_thigh"/>
          <geom name="RR_thigh" type="capsule" size="0.017" fromto="0 0 -0.03 0 0 -0.18"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.00062 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom name="RR_calf" type="capsule" size="0.013" fromto="0 0 -0.02 -0.002 0 -0.17"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot" pos="-0.002 0 -0.213" size="0.025"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial pos="0.0054 0.00194 -0.000105" mass="0.678" diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom name="RL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" zaxis="0 1 0"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" mass="1.152" diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RL_thigh_joint" class="rear_thigh"/>
          <geom name="RL_thigh" type="capsule" size="0.017" fromto="0 0 -0.03 0 0 -0.18"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.00062 -0.141417" mass="0.241352" diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom name="RL_calf" type="capsule" size="0.013" fromto="0 0 -0.02 -0.002 0 -0.17"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot" pos="-0.002 0 -0.213" size="0.025"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="front_thigh"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="front_thigh"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="rear_thigh"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="rear_thigh"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <sensor>
    <!-- feet: contact with the floor (number of contact points; net force in the world frame), position and
         velocity (world frame) -->
    <contact name="FR_foot_contact" geom1="FR_foot" geom2="floor" data="found"/>
    <contact name="FL_foot_contact" geom1="FL_foot" geom2="floor" data="found"/>
    <contact name="RR_foot_contact" geom1="RR_foot" geom2="floor" data="found"/>
    <contact name="RL_foot_contact" geom1="RL_foot" geom2="floor" data="found"/>
    <contact name="FR_foot_force" geom1="FR_foot" geom2="floor" data="force" reduce="netforce"/>
    <contact name="FL_foot_force" geom1="FL_foot" geom2="floor" data="force" reduce="netforce"/>
    <contact name="RR_foot_force" geom1="RR_foot" geom2="floor" data="force" reduce="netforce"/>
    <contact name="RL_foot_force" geom1="RL_foot" geom2="floor" data="force" reduce="netforce"/>
    <framepos name="FR_foot_pos" objtype="site" objname="FR_foot"/>
    <framepos name="FL_foot_pos" objtype="site" objname="FL_foot"/>
    <framepos name="RR_foot_pos" objtype="site" objname="RR_foot"/>
    <framepos name="RL_foot_pos" objtype="site" objname="RL_foot"/>
    <framelinvel name="FR_foot_vel" objtype="site" objname="FR_foot"/>
    <framelinvel name="FL_foot_vel" objtype="site" objname="FL_foot"/>
    <framelinvel name="RR_foot_vel" objtype="site" objname="RR_foot"/>
    <framelinvel name="RL_foot_vel" objtype="site" objname="RL_foot"/>
    <!-- unwanted contacts with the floor (number of contact points): thighs, calves (shins), trunk -->
    <contact name="FR_thigh_contact" body1="FR_thigh" geom2="floor"/>
    <contact name="FL_thigh_contact" body1="FL_thigh" geom2="floor"/>
    <contact name="RR_thigh_contact" body1="RR_thigh" geom2="floor"/>
    <contact name="RL_thigh_contact" body1="RL_thigh" geom2="floor"/>
    <contact name="FR_calf_contact" geom1="FR_calf" geom2="floor"/>
    <contact name="FL_calf_contact" geom1="FL_calf" geom2="floor"/>
    <contact name="RR_calf_contact" geom1="RR_calf" geom2="floor"/>
    <contact name="RL_calf_contact" geom1="RL_calf" geom2="floor"/>
    <contact name="base_contact" body1="base" geom2="floor"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0.34 1 0 0 0  -0.1 0.8 -1.5  0.1 0.8 -1.5  -0.1 1.0 -1.5  0.1 1.0 -1.5"
         ctrl="-0.1 0.8 -1.5  0.1 0.8 -1.5  -0.1 1.0 -1.5  0.1 1.0 -1.5"/>
  </keyframe>
</mujoco>
