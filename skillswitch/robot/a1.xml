<!--
  Unitree A1 for skillswitch, written for this project.

  Masses, inertias, link offsets and joint ranges follow the public A1 URDF
  (shared/reference/a1.urdf); collision geometry is primitive (boxes, cylinders,
  foot spheres of radius 0.02 m).  The URDF's massless helper links (imu,
  shoulders) are folded into the trunk and hips (+1 g each), which gives a total
  mass of 12.458 kg.  Joints and actuators are ordered FR, FL, RR, RL and, per leg,
  hip abduction, hip (thigh), knee (calf): the Unitree SDK order.

  Control: position actuators with kp/kv and forcerange +-33.5 N m compute the
  paper's PD law tau = Kp (qhat - q) - Kd qdot inside every 1 ms physics step.
  Robot geoms collide with the floor only (no self-collision), as in legged_gym.

  This file is the single source of truth for joint names, ranges, gains, the
  torque limit and the nominal pose (keyframe "home"); skillswitch.robot.constants
  reads them from the compiled model.
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="pyramidal"/>

  <visual>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0.1 0.1 0.1"/>
    <rgba haze="0.15 0.25 0.35 1"/>
    <global azimuth="120" elevation="-20" offwidth="1280" offheight="720"/>
    <quality shadowsize="4096"/>
  </visual>

  <asset>
    <!-- 64 px: a gradient needs no more, and every robot of a batch owns a copy of the model -->
    <texture type="skybox" builtin="gradient" rgb1="0.35 0.5 0.7" rgb2="0.05 0.07 0.1" width="64" height="64"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.22 0.25 0.28" rgb2="0.3 0.33 0.36" width="512" height="512" mark="edge" markrgb="0.45 0.48 0.5"/>
    <material name="floor" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
    <material name="body" rgba="0.12 0.12 0.13 1" specular="0.4" shininess="0.6"/>
    <material name="body_trim" rgba="0.75 0.76 0.78 1" specular="0.6" shininess="0.8"/>
    <material name="motor" rgba="0.2 0.2 0.22 1" specular="0.5" shininess="0.7"/>
    <material name="leg" rgba="0.55 0.56 0.6 1" specular="0.6" shininess="0.8"/>
    <material name="rubber" rgba="0.05 0.05 0.05 1" specular="0.1"/>
    <material name="lens" rgba="0.1 0.3 0.6 1" specular="0.9" shininess="1"/>
  </asset>

  <default>
    <default class="a1">
      <geom contype="1" conaffinity="0" condim="3" friction="0.8 0.02 0.01"/>
      <joint damping="0.01" armature="0.005" frictionloss="0.1"/>
      <position forcerange="-33.5 33.5" kp="60" kv="1.5"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.802851455917 0.802851455917"/>
        <position ctrlrange="-0.802851455917 0.802851455917"/>
      </default>
      <default class="hip">
        <joint axis="0 1 0" range="-1.0471975512 4.18879020479"/>
        <position ctrlrange="-1.0471975512 4.18879020479"/>
      </default>
      <default class="knee">
        <joint axis="0 1 0" range="-2.69653369433 -0.916297857297"/>
        <position ctrlrange="-2.69653369433 -0.916297857297"/>
      </default>
      <default class="motor">
        <geom type="cylinder" euler="1.5707963 0 0" material="motor"/>
      </default>
      <default class="thigh">
        <geom type="box" size="0.017 0.01225 0.1" pos="0 0 -0.1" material="leg"/>
      </default>
      <default class="calf">
        <!-- ends 3 cm above the foot centre, so a foot planted at a shallow
             shank angle is a foot contact, not a calf contact -->
        <geom type="box" size="0.008 0.008 0.085" pos="0 0 -0.085" material="leg"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.02" material="rubber" friction="0.8 0.02 0.01"/>
      </default>
      <default class="foot_site">
        <!-- slightly larger than the foot sphere: the touch sensor sums normal
             forces of contacts whose point lies inside this volume -->
        <site type="sphere" size="0.026" rgba="0 0 0 0"/>
      </default>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="1" mass="0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- priority 1: the floor's friction is the contact's friction, so it can be set per robot -->
    <geom name="floor" type="plane" size="0 0 0.05" material="floor" contype="0" conaffinity="1" condim="3" priority="1" friction="1.0 0.02 0.01"/>
    <light name="sun" directional="true" pos="0 0 5" dir="-0.3 0.2 -1" diffuse="0.6 0.6 0.6" specular="0.2 0.2 0.2" castshadow="true"/>

    <body name="trunk" pos="0 0 0.30" childclass="a1">
      <camera name="track" mode="trackcom" pos="0.0 -1.6 0.35" xyaxes="1 0 0 0 0.2 1"/>
      <camera name="side" mode="track" pos="0.0 -1.2 0.1" xyaxes="1 0 0 0 0 1"/>
      <freejoint name="root"/>
      <inertial pos="0.012731 0.002186 0.000515" mass="4.714" fullinertia="0.01683993 0.056579028 0.064713601 8.3902e-05 0.000597679 2.5134e-05"/>
      <geom name="trunk" type="box" size="0.1335 0.097 0.057" material="body"/>
      <geom class="visual" type="box" size="0.1 0.0985 0.012" pos="0 0 0.02" material="body_trim"/>
      <geom class="visual" type="box" size="0.035 0.06 0.04" pos="0.14 0 0.0" material="body"/>
      <geom class="visual" type="cylinder" size="0.012 0.004" pos="0.176 0.03 0.01" euler="0 1.5707963 0" material="lens"/>
      <geom class="visual" type="cylinder" size="0.012 0.004" pos="0.176 -0.03 0.01" euler="0 1.5707963 0" material="lens"/>
      <site name="imu" pos="0 0 0" size="0.01" rgba="0 0 0 0"/>
      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="-0.003311 -0.000635 3.1e-05" mass="0.697" fullinertia="0.000469246 0.00080749 0.000552929 9.409e-06 -3.42e-07 4.66e-07"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom class="motor" size="0.046 0.02" pos="0 0 0"/>
        <geom class="motor" size="0.041 0.016" pos="0 -0.081 0"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 -4.825e-06 0.000343869 -2.2448e-05"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom class="thigh" name="FR_thigh"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom class="calf" name="FR_calf"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.17 0 0 -0.2" size="0.007" material="leg"/>
            <body name="FR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom class="foot" name="FR_foot"/>
              <site name="FR_foot" class="foot_site"/>
            </body>
          </body>
        </body>
      </body>
      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="-0.003311 0.000635 3.1e-05" mass="0.697" fullinertia="0.000469246 0.00080749 0.000552929 -9.409e-06 -3.42e-07 -4.66e-07"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom class="motor" size="0.046 0.02" pos="0 0 0"/>
        <geom class="motor" size="0.041 0.016" pos="0 0.081 0"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 4.825e-06 0.000343869 2.2448e-05"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom class="thigh" name="FL_thigh"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom class="calf" name="FL_calf"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.17 0 0 -0.2" size="0.007" material="leg"/>
            <body name="FL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom class="foot" name="FL_foot"/>
              <site name="FL_foot" class="foot_site"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0.003311 -0.000635 3.1e-05" mass="0.697" fullinertia="0.000469246 0.00080749 0.000552929 -9.409e-06 3.42e-07 4.66e-07"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom class="motor" size="0.046 0.02" pos="0 0 0"/>
        <geom class="motor" size="0.041 0.016" pos="0 -0.081 0"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="-0.003237 0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 -4.825e-06 0.000343869 -2.2448e-05"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom class="thigh" name="RR_thigh"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom class="calf" name="RR_calf"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.17 0 0 -0.2" size="0.007" material="leg"/>
            <body name="RR_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom class="foot" name="RR_foot"/>
              <site name="RR_foot" class="foot_site"/>
            </body>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0.003311 0.000635 3.1e-05" mass="0.697" fullinertia="0.000469246 0.00080749 0.000552929 9.409e-06 3.42e-07 -4.66e-07"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom class="motor" size="0.046 0.02" pos="0 0 0"/>
        <geom class="motor" size="0.041 0.016" pos="0 0.081 0"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="-0.003237 -0.022327 -0.027326" mass="1.013" fullinertia="0.005529065 0.005139339 0.001367788 4.825e-06 0.000343869 2.2448e-05"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom class="thigh" name="RL_thigh"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0.006435 0 -0.107388" mass="0.166" fullinertia="0.002997972 0.003014022 3.2426e-05 0 -0.000141163 0"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom class="calf" name="RL_calf"/>
            <geom class="visual" type="capsule" fromto="0 0 -0.17 0 0 -0.2" size="0.007" material="leg"/>
            <body name="RL_foot" pos="0 0 -0.2">
              <inertial pos="0 0 0" mass="0.06" diaginertia="9.6e-06 9.6e-06 9.6e-06"/>
              <geom class="foot" name="RL_foot"/>
              <site name="RL_foot" class="foot_site"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <sensor>
    <!-- one contiguous sensordata block is the RobotState snapshot; the order
         here is read by name in skillswitch.sim -->
    <framepos name="base_pos" objtype="site" objname="imu"/>
    <framequat name="base_quat" objtype="site" objname="imu"/>
    <framexaxis name="base_xaxis" objtype="site" objname="imu"/>
    <frameyaxis name="base_yaxis" objtype="site" objname="imu"/>
    <framezaxis name="base_zaxis" objtype="site" objname="imu"/>
    <framelinvel name="base_linvel" objtype="site" objname="imu"/>
    <gyro name="base_angvel" site="imu"/>
    <!-- world up in the base frame (minus gravity's direction) and the trunk's world-frame angular
         velocity (its z is the yaw rate): read, not computed, at each policy step -->
    <framezaxis name="up_base" objtype="body" objname="world" reftype="site" refname="imu"/>
    <frameangvel name="ang_vel_world" objtype="site" objname="imu"/>
    <jointpos name="q_FR_hip" joint="FR_hip_joint"/>
    <jointpos name="q_FR_thigh" joint="FR_thigh_joint"/>
    <jointpos name="q_FR_calf" joint="FR_calf_joint"/>
    <jointpos name="q_FL_hip" joint="FL_hip_joint"/>
    <jointpos name="q_FL_thigh" joint="FL_thigh_joint"/>
    <jointpos name="q_FL_calf" joint="FL_calf_joint"/>
    <jointpos name="q_RR_hip" joint="RR_hip_joint"/>
    <jointpos name="q_RR_thigh" joint="RR_thigh_joint"/>
    <jointpos name="q_RR_calf" joint="RR_calf_joint"/>
    <jointpos name="q_RL_hip" joint="RL_hip_joint"/>
    <jointpos name="q_RL_thigh" joint="RL_thigh_joint"/>
    <jointpos name="q_RL_calf" joint="RL_calf_joint"/>
    <jointvel name="qd_FR_hip" joint="FR_hip_joint"/>
    <jointvel name="qd_FR_thigh" joint="FR_thigh_joint"/>
    <jointvel name="qd_FR_calf" joint="FR_calf_joint"/>
    <jointvel name="qd_FL_hip" joint="FL_hip_joint"/>
    <jointvel name="qd_FL_thigh" joint="FL_thigh_joint"/>
    <jointvel name="qd_FL_calf" joint="FL_calf_joint"/>
    <jointvel name="qd_RR_hip" joint="RR_hip_joint"/>
    <jointvel name="qd_RR_thigh" joint="RR_thigh_joint"/>
    <jointvel name="qd_RR_calf" joint="RR_calf_joint"/>
    <jointvel name="qd_RL_hip" joint="RL_hip_joint"/>
    <jointvel name="qd_RL_thigh" joint="RL_thigh_joint"/>
    <jointvel name="qd_RL_calf" joint="RL_calf_joint"/>
    <actuatorfrc name="tau_FR_hip" actuator="FR_hip"/>
    <actuatorfrc name="tau_FR_thigh" actuator="FR_thigh"/>
    <actuatorfrc name="tau_FR_calf" actuator="FR_calf"/>
    <actuatorfrc name="tau_FL_hip" actuator="FL_hip"/>
    <actuatorfrc name="tau_FL_thigh" actuator="FL_thigh"/>
    <actuatorfrc name="tau_FL_calf" actuator="FL_calf"/>
    <actuatorfrc name="tau_RR_hip" actuator="RR_hip"/>
    <actuatorfrc name="tau_RR_thigh" actuator="RR_thigh"/>
    <actuatorfrc name="tau_RR_calf" actuator="RR_calf"/>
    <actuatorfrc name="tau_RL_hip" actuator="RL_hip"/>
    <actuatorfrc name="tau_RL_thigh" actuator="RL_thigh"/>
    <actuatorfrc name="tau_RL_calf" actuator="RL_calf"/>
    <framepos name="FR_foot_pos" objtype="site" objname="FR_foot"/>
    <framepos name="FL_foot_pos" objtype="site" objname="FL_foot"/>
    <framepos name="RR_foot_pos" objtype="site" objname="RR_foot"/>
    <framepos name="RL_foot_pos" objtype="site" objname="RL_foot"/>
    <framelinvel name="FR_foot_vel" objtype="site" objname="FR_foot"/>
    <framelinvel name="FL_foot_vel" objtype="site" objname="FL_foot"/>
    <framelinvel name="RR_foot_vel" objtype="site" objname="RR_foot"/>
    <framelinvel name="RL_foot_vel" objtype="site" objname="RL_foot"/>
    <touch name="FR_foot_touch" site="FR_foot"/>
    <touch name="FL_foot_touch" site="FL_foot"/>
    <touch name="RR_foot_touch" site="RR_foot"/>
    <touch name="RL_foot_touch" site="RL_foot"/>
    <!-- contacts of each non-foot body with the floor (body-ground contact): the trunk, hips and
         thighs first (a fall), then the calves (which may brush the floor) -->
    <contact name="trunk_floor" body1="trunk" geom2="floor" num="1" data="found"/>
    <contact name="FR_hip_floor" body1="FR_hip" geom2="floor" num="1" data="found"/>
    <contact name="FL_hip_floor" body1="FL_hip" geom2="floor" num="1" data="found"/>
    <contact name="RR_hip_floor" body1="RR_hip" geom2="floor" num="1" data="found"/>
    <contact name="RL_hip_floor" body1="RL_hip" geom2="floor" num="1" data="found"/>
    <contact name="FR_thigh_floor" body1="FR_thigh" geom2="floor" num="1" data="found"/>
    <contact name="FL_thigh_floor" body1="FL_thigh" geom2="floor" num="1" data="found"/>
    <contact name="RR_thigh_floor" body1="RR_thigh" geom2="floor" num="1" data="found"/>
    <contact name="RL_thigh_floor" body1="RL_thigh" geom2="floor" num="1" data="found"/>
    <contact name="FR_calf_floor" body1="FR_calf" geom2="floor" num="1" data="found"/>
    <contact name="FL_calf_floor" body1="FL_calf" geom2="floor" num="1" data="found"/>
    <contact name="RR_calf_floor" body1="RR_calf" geom2="floor" num="1" data="found"/>
    <contact name="RL_calf_floor" body1="RL_calf" geom2="floor" num="1" data="found"/>
  </sensor>

  <keyframe>
    <!-- nominal standing pose (0, 0.9, -1.8) per leg -->
    <key name="home" qpos="0 0 0.27 1 0 0 0  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"
         ctrl="0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8  0 0.9 -1.8"/>
  </keyframe>
</mujoco>
