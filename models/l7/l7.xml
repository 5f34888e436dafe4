<!--
  RobotEra L7 ("xbot_l7") 29-DoF, primitive geometry only.
  Authored from the numbers in docs/robots.md (L7) (HEFT motion_tracking sim2real l7 model).
  Units SI, angles radian, quaternions w x y z. Written for MuJoCo 2.2.2 (no actuatorfrcrange).
  Total mass 64.5555 kg. Collision geoms: group 3; visual-only primitives: group 1.
  Note: the legs have a built-in bend (hip -30 deg, knee +60 deg, ankle -30 deg), q = 0 is a crouch.
-->
<mujoco model="xbot_l7">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <!-- Newton, not the vendor's PGS x 50 iterations: on the same action sequences (heft bench solver, docs/simulation.md)
       it matches a converged reference (Newton, tolerance 1e-10) to float rounding in 1.4-2.5 iterations a step, where
       PGS uses 43-50 of its 50 without converging (the first solve's foot force off by 0.4-2.1 N, keypoints by 7 um a
       step), at about a third of the cost per step. The *_paper train configs restore PGS-50 through physics.solver
       and physics.iterations. -->
  <option timestep="0.005" solver="Newton" gravity="0 0 -9.81">
    <flag frictionloss="enable"/>
  </option>

  <default>
    <motor ctrllimited="true" gear="1"/>
    <default class="hinge">
      <joint type="hinge" damping="0.001" frictionloss="0" stiffness="0"/>
      <default class="a_hip_roll"><joint armature="0.16473"/></default>
      <default class="a_hip_yaw"><joint armature="0.088"/></default>
      <default class="a_hip_knee"><joint armature="0.0968"/></default>
      <default class="a_ankle"><joint armature="0.045"/></default>
      <default class="a_waist_yaw"><joint armature="0.137"/></default>
      <default class="a_waist_rp"><joint armature="0.274"/></default>
      <default class="a_arm"><joint armature="0.137"/></default>
      <default class="a_wrist"><joint armature="0.01"/></default>
    </default>
    <default class="collision">
      <geom type="capsule" contype="1" conaffinity="1" condim="1" group="3" rgba="0.8 0.3 0.3 0.4"/>
    </default>
    <default class="foot_capsule">
      <geom type="capsule" size="0.01" contype="1" conaffinity="1" condim="3" priority="1" friction="0.6 0.005 0.0001" group="3" rgba="0.8 0.3 0.3 0.4"/>
    </default>
    <default class="visual">
      <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.75 0.75 0.8 1"/>
    </default>
  </default>

  <visual>
    <global azimuth="120" elevation="-20"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" friction="0.75 0.1 0.1"/>

    <body name="pelvis" pos="0 0 0.99165" quat="1 0 0 0">
      <inertial pos="-0.0630046952 3.07060483e-05 -0.0738231943" quat="0.07202866 -0.70340503 0.70343521 -0.07219516" mass="5.75340001" diaginertia="0.02053737 0.06733714 0.07781026"/>
      <freejoint name="floating_base"/>
      <site name="imu_in_pelvis" pos="0 0 0" size="0.01"/>
      <site name="imu" pos="0 0 0" size="0.01"/>
      <geom class="visual" type="box" size="0.08 0.12 0.05" pos="-0.02 0 -0.065"/>

      <!-- ================= left leg ================= -->
      <body name="left_hip_roll_link" pos="0 0.115 -0.079">
        <inertial pos="-0.001143145 -3.0145e-05 0.005328125" quat="-0.5 0.5 0.5 0.5" mass="1.73" diaginertia="3.8528754e-05 0.00251300062 0.00255151937"/>
        <joint name="left_hip_roll_joint" class="a_hip_roll" axis="1 0 0" range="-0.17 1.21"/>
        <geom class="visual" type="sphere" size="0.045"/>
        <body name="left_hip_yaw_link" pos="0 0 0">
          <inertial pos="3e-08 -0.03761295 -0.139711" quat="-0.52284107 -0.47595379 -0.476050514 0.522954217" mass="4.12" diaginertia="0.00916076873 0.0110288501 0.0166654012"/>
          <joint name="left_hip_yaw_joint" class="a_hip_yaw" axis="0 0 1" range="-0.52 1.03"/>
          <geom class="visual" size="0.045" fromto="0 0 -0.02 0 0 -0.144"/>
          <body name="left_hip_pitch_link" pos="0 0 -0.144" quat="0.965926 0 -0.25882 0">
            <inertial pos="0.00124255 0.03682619 -0.04354149" quat="0.554392158 0.474996544 0.444442896 -0.519132094" mass="5.28" diaginertia="0.0113274185 0.0605487887 0.0661852528"/>
            <joint name="left_hip_pitch_joint" class="a_hip_knee" axis="0 1 0" range="-1.48 2.25"/>
            <geom class="visual" size="0.05" fromto="0 0 0 0 -0.01 -0.36"/>
            <geom name="left_thigh_collision" class="collision" size="0.05" fromto="0.006 0.022 0.030 0.024 -0.018 -0.255"/>
            <body name="left_knee_link" pos="0 -0.01 -0.36" quat="0.866025 0 0.500001 0">
              <inertial pos="0.01253496 0.00011441 -0.11698312" quat="-0.440608711 0.588385481 0.415030022 0.53611246" mass="2.41" diaginertia="0.00231204291 0.0209587645 0.0210526826"/>
              <joint name="left_knee_joint" class="a_hip_knee" axis="0 1 0" range="-1 1.05"/>
              <geom class="visual" size="0.04" fromto="0 0 0 0 0 -0.36"/>
              <geom name="left_shank_collision" class="collision" size="0.037" fromto="0.052 0 -0.015 0.017 0 -0.325"/>
              <body name="left_ankle_pitch_link" pos="0 0 -0.36" quat="0.965926 0 -0.25882 0">
                <inertial pos="-0.00156278 0 4.876e-05" quat="-3.90823224e-16 0.708240447 4.33521898e-16 -0.705971295" mass="0.08" diaginertia="4.8111835e-06 5.5064e-06 6.4137165e-06"/>
                <joint name="left_ankle_pitch_joint" class="a_ankle" axis="0 1 0" range="-0.66 1.22"/>
                <geom class="visual" type="sphere" size="0.025"/>
                <body name="left_ankle_roll_link" pos="0 0 0">
                  <inertial pos="0.025775 0 -0.0447431" quat="0.998829801 3.55687593e-15 0.0483634958 -1.92457144e-16" mass="0.6" diaginertia="0.000479586422 0.00246 0.00255941358"/>
                  <joint name="left_ankle_roll_joint" class="a_ankle" axis="1 0 0" range="-0.31 0.31"/>
                  <geom class="visual" type="box" size="0.132 0.042 0.015" pos="0.038 0 -0.056"/>
                  <geom name="left_foot1_collision" class="foot_capsule" fromto="-0.078 0.032 -0.061 0.148 0.032 -0.061"/>
                  <geom name="left_foot2_collision" class="foot_capsule" fromto="-0.078 -0.032 -0.061 0.148 -0.032 -0.061"/>
                  <geom name="left_foot3_collision" class="foot_capsule" fromto="-0.074 0.022 -0.061 0.152 0.022 -0.061"/>
                  <geom name="left_foot4_collision" class="foot_capsule" fromto="-0.074 -0.022 -0.061 0.152 -0.022 -0.061"/>
                  <geom name="left_foot5_collision" class="foot_capsule" fromto="-0.080 0.011 -0.061 0.156 0.011 -0.061"/>
                  <geom name="left_foot6_collision" class="foot_capsule" fromto="-0.080 -0.011 -0.061 0.156 -0.011 -0.061"/>
                  <geom name="left_foot7_collision" class="foot_capsule" fromto="-0.084 0 -0.061 0.160 0 -0.061"/>
                  <body name="left_ankle_roll_toe_link" pos="0.12 0 0"/>
                  <body name="left_toe_link" pos="0.06 0 -0.05"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ================= right leg ================= -->
      <body name="right_hip_roll_link" pos="0 -0.115 -0.079">
        <inertial pos="-0.001143145 3.0145e-05 0.005328125" quat="-0.5 0.5 0.5 0.5" mass="1.73" diaginertia="3.8528754e-05 0.00251300062 0.00255151937"/>
        <joint name="right_hip_roll_joint" class="a_hip_roll" axis="1 0 0" range="-1.21 0.17"/>
        <geom class="visual" type="sphere" size="0.045"/>
        <body name="right_hip_yaw_link" pos="0 0 0">
          <inertial pos="3e-08 0.03761295 -0.139711" quat="0.522954217 -0.476050514 -0.47595379 -0.52284107" mass="4.12" diaginertia="0.00916076873 0.0110288501 0.0166654012"/>
          <joint name="right_hip_yaw_joint" class="a_hip_yaw" axis="0 0 1" range="-1.03 0.52"/>
          <geom class="visual" size="0.045" fromto="0 0 -0.02 0 0 -0.144"/>
          <body name="right_hip_pitch_link" pos="0 0 -0.144" quat="0.965926 0 -0.25882 0">
            <inertial pos="0.00124255 -0.03682619 -0.04354149" quat="-0.519132094 0.444442896 0.474996544 0.554392158" mass="5.28" diaginertia="0.0113274185 0.0605487887 0.0661852528"/>
            <joint name="right_hip_pitch_joint" class="a_hip_knee" axis="0 1 0" range="-1.48 2.25"/>
            <geom class="visual" size="0.05" fromto="0 0 0 0 0.01 -0.36"/>
            <geom name="right_thigh_collision" class="collision" size="0.05" fromto="0.006 -0.022 0.030 0.024 0.018 -0.255"/>
            <body name="right_knee_link" pos="0 0.01 -0.36" quat="0.866025 0 0.500001 0">
              <inertial pos="0.01253496 -0.00011441 -0.11698312" quat="0.588385481 -0.440608711 -0.53611246 -0.415030022" mass="2.41" diaginertia="0.00231204291 0.0209587645 0.0210526826"/>
              <joint name="right_knee_joint" class="a_hip_knee" axis="0 1 0" range="-1 1.05"/>
              <geom class="visual" size="0.04" fromto="0 0 0 0 0 -0.36"/>
              <geom name="right_shank_collision" class="collision" size="0.037" fromto="0.052 0 -0.015 0.017 0 -0.325"/>
              <body name="right_ankle_pitch_link" pos="0 0 -0.36" quat="0.965926 0 -0.25882 0">
                <inertial pos="-0.00156278 0 4.876e-05" quat="-3.90823224e-16 0.708240447 4.33521898e-16 -0.705971295" mass="0.08" diaginertia="4.8111835e-06 5.5064e-06 6.4137165e-06"/>
                <joint name="right_ankle_pitch_joint" class="a_ankle" axis="0 1 0" range="-0.66 1.22"/>
                <geom class="visual" type="sphere" size="0.025"/>
                <body name="right_ankle_roll_link" pos="0 0 0">
                  <inertial pos="0.025775 0 -0.0447431" quat="0.998829801 3.55687593e-15 0.0483634958 -1.92457144e-16" mass="0.6" diaginertia="0.000479586422 0.00246 0.00255941358"/>
                  <joint name="right_ankle_roll_joint" class="a_ankle" axis="1 0 0" range="-0.31 0.31"/>
                  <geom class="visual" type="box" size="0.132 0.042 0.015" pos="0.038 0 -0.056"/>
                  <geom name="right_foot1_collision" class="foot_capsule" fromto="-0.078 0.032 -0.061 0.148 0.032 -0.061"/>
                  <geom name="right_foot2_collision" class="foot_capsule" fromto="-0.078 -0.032 -0.061 0.148 -0.032 -0.061"/>
                  <geom name="right_foot3_collision" class="foot_capsule" fromto="-0.074 0.022 -0.061 0.152 0.022 -0.061"/>
                  <geom name="right_foot4_collision" class="foot_capsule" fromto="-0.074 -0.022 -0.061 0.152 -0.022 -0.061"/>
                  <geom name="right_foot5_collision" class="foot_capsule" fromto="-0.080 0.011 -0.061 0.156 0.011 -0.061"/>
                  <geom name="right_foot6_collision" class="foot_capsule" fromto="-0.080 -0.011 -0.061 0.156 -0.011 -0.061"/>
                  <geom name="right_foot7_collision" class="foot_capsule" fromto="-0.084 0 -0.061 0.160 0 -0.061"/>
                  <body name="right_ankle_roll_toe_link" pos="0.12 0 0"/>
                  <body name="right_toe_link" pos="0.06 0 -0.05"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>

      <!-- ================= waist / torso ================= -->
      <body name="waist_yaw_link" pos="0 0 0">
        <inertial pos="0.0090574 2.5517e-09 -0.018735" quat="9.83176926e-05 0.38268343 5.57419545e-05 0.923879527" mass="0.20427" diaginertia="9.948334e-05 0.0001 0.00010051666"/>
        <joint name="waist_yaw_joint" class="a_waist_yaw" axis="0 0 1" range="-1.57 1.57"/>
        <geom class="visual" type="cylinder" size="0.05 0.015" pos="0 0 -0.02"/>
        <body name="waist_roll_link" pos="0 0 0">
          <inertial pos="-3.1889e-09 -3.1609e-09 -4.8745e-05" quat="9.04671637e-08 1 -6.96615834e-08 1.90348447e-07" mass="0.083945" diaginertia="6.4218e-06 6.968e-06 1.1249e-05"/>
          <joint name="waist_roll_joint" class="a_waist_rp" axis="1 0 0" range="-0.26 0.26"/>
          <geom class="visual" type="sphere" size="0.03"/>
          <body name="torso_link" pos="0 0 0">
            <inertial pos="-0.00201926483 -0.000105404887 0.264459524" quat="0.000896530862 -0.700906736 0.00132462996 0.71325114" mass="17.4227101" diaginertia="0.123301932 0.459504352 0.515645389"/>
            <joint name="waist_pitch_joint" class="a_waist_rp" axis="0 1 0" range="-0.09 1.22"/>
            <geom class="visual" type="box" size="0.08 0.13 0.16" pos="0 0 0.23"/>
            <geom class="visual" size="0.03" fromto="0.01 0 0.39 0.03 0 0.5"/>
            <geom class="visual" type="sphere" size="0.09" pos="0.03 0 0.57"/>
            <geom name="torso_left_collision" class="collision" size="0.07" fromto="0.005 0.065 0.06 0.005 0.065 0.38"/>
            <geom name="torso_right_collision" class="collision" size="0.07" fromto="0.005 -0.065 0.06 0.005 -0.065 0.38"/>
            <geom name="head_collision" class="collision" type="sphere" size="0.10" pos="0.02 0 0.57"/>

            <!-- left arm -->
            <body name="left_shoulder_pitch_link" pos="0 0.112 0.338">
              <inertial pos="0 0.10261 -0.0035426" quat="0.69571263 -0.126428935 -0.126428796 -0.695712168" mass="0.46431" diaginertia="0.000820506611 0.000868 0.00123649339"/>
              <joint name="left_shoulder_pitch_joint" class="a_arm" axis="0 1 0" range="-2.79 2.79"/>
              <geom class="visual" size="0.04" fromto="0 0.02 0 0 0.133 -0.016"/>
              <body name="left_shoulder_roll_link" pos="0 0.133 -0.016">
                <inertial pos="0 4.0571e-06 -0.091652" quat="0.499901081 0.500098899 0.500098899 -0.499901081" mass="2.1944" diaginertia="0.00220999723 0.019872 0.0199030028"/>
                <joint name="left_shoulder_roll_joint" class="a_arm" axis="1 0 0" range="-0.56 2.53"/>
                <geom class="visual" size="0.042" fromto="0 0 0 0 0 -0.16"/>
                <geom name="left_upper_arm_collision" class="collision" size="0.04" fromto="0 0 0.005 0 0 -0.17"/>
                <body name="left_arm_yaw_link" pos="0 0 0">
                  <inertial pos="0.003519 0 -0.26353" quat="-5.29986507e-08 0.822989498 8.53685138e-08 -0.568056587" mass="0.46223" diaginertia="0.000821418918 0.000868 0.00123158108"/>
                  <joint name="left_arm_yaw_joint" class="a_arm" axis="0 0 1" range="-4.36 1.22"/>
                  <geom class="visual" size="0.035" fromto="0 0 -0.17 0.016 0 -0.294"/>
                  <body name="left_elbow_pitch_link" pos="0.016 0 -0.294">
                    <inertial pos="-0.0056997 0 -0.03171" quat="0.767003781 0 -0.641642579 0" mass="1.6034" diaginertia="0.00136711909 0.004463 0.00447388091"/>
                    <joint name="left_elbow_pitch_joint" class="a_arm" axis="0 1 0" range="-2.36 0.7"/>
                    <geom class="visual" size="0.035" fromto="0 0 0 -0.008 0 -0.11"/>
                    <geom name="left_elbow_collision" class="collision" size="0.033" fromto="-0.005 0 0.01 -0.005 0 -0.085"/>
                    <body name="left_elbow_yaw_link" pos="-0.016 0 -0.239">
                      <inertial pos="-0.0006503 0 0.067809" quat="0.724252335 0 -0.689535028 0" mass="0.91938" diaginertia="0.000848525736 0.001214 0.00146047426"/>
                      <joint name="left_elbow_yaw_joint" class="a_wrist" axis="0 0 1" range="-2.79 2.79"/>
                      <geom class="visual" size="0.03" fromto="0 0 0.13 0 0 0.02"/>
                      <body name="left_wrist_pitch_link" pos="0 0 0">
                        <inertial pos="0.0064749 0 0.00023213" quat="-0.171992297 -0.685870724 0.685870724 0.171992297" mass="0.59056" diaginertia="0.000318 0.000328394449 0.000335605551"/>
                        <joint name="left_wrist_pitch_joint" class="a_wrist" axis="0 1 0" range="-0.79 0.79"/>
                        <geom class="visual" type="sphere" size="0.03"/>
                        <body name="left_wrist_roll_link" pos="0 0 0">
                          <inertial pos="0.0157279998 0 -0.0300050003" quat="0.896228604 0 -0.443592481 0" mass="0.091311001" diaginertia="2.83558037e-05 8.90000108e-05 9.26442171e-05"/>
                          <joint name="left_wrist_roll_joint" class="a_wrist" axis="1 0 0" range="-1.57 1.57"/>
                          <geom class="visual" type="box" size="0.015 0.035 0.045" pos="0 0 -0.09"/>
                          <geom name="left_wrist_collision" class="collision" size="0.026" fromto="0.006 0 0.005 0.006 0 -0.037"/>
                          <body name="left_hand_mimic" pos="0 0 -0.11"/>
                          <body name="left_end_effector_link" pos="0 0 -0.051"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <!-- right arm -->
            <body name="right_shoulder_pitch_link" pos="0 -0.112 0.338">
              <inertial pos="0 -0.10261 -0.0035426" quat="-0.695712168 -0.126428796 -0.126428935 0.69571263" mass="0.46431" diaginertia="0.000820506611 0.000868 0.00123649339"/>
              <joint name="right_shoulder_pitch_joint" class="a_arm" axis="0 1 0" range="-2.79 2.79"/>
              <geom class="visual" size="0.04" fromto="0 -0.02 0 0 -0.133 -0.016"/>
              <body name="right_shoulder_roll_link" pos="0 -0.133 -0.016">
                <inertial pos="0 -4.0571e-06 -0.091652" quat="-0.500098899 -0.499901081 -0.499901081 0.500098899" mass="2.1944" diaginertia="0.00220999723 0.019872 0.0199030028"/>
                <joint name="right_shoulder_roll_joint" class="a_arm" axis="1 0 0" range="-2.53 0.56"/>
                <geom class="visual" size="0.042" fromto="0 0 0 0 0 -0.16"/>
                <geom name="right_upper_arm_collision" class="collision" size="0.04" fromto="0 0 0.005 0 0 -0.17"/>
                <body name="right_arm_yaw_link" pos="0 0 0">
                  <inertial pos="0.003519 0 -0.26353" quat="5.29986496e-08 0.822989498 -8.53685119e-08 -0.568056587" mass="0.46223" diaginertia="0.000821418918 0.000868 0.00123158108"/>
                  <joint name="right_arm_yaw_joint" class="a_arm" axis="0 0 1" range="-1.22 4.36"/>
                  <geom class="visual" size="0.035" fromto="0 0 -0.17 0.016 0 -0.294"/>
                  <body name="right_elbow_pitch_link" pos="0.016 0 -0.294">
                    <inertial pos="-0.0056997 0 -0.03171" quat="0.767003781 0 -0.641642579 0" mass="1.6034" diaginertia="0.00136711909 0.004463 0.00447388091"/>
                    <joint name="right_elbow_pitch_joint" class="a_arm" axis="0 1 0" range="-2.36 0.7"/>
                    <geom class="visual" size="0.035" fromto="0 0 0 -0.008 0 -0.11"/>
                    <geom name="right_elbow_collision" class="collision" size="0.033" fromto="-0.005 0 0.01 -0.005 0 -0.085"/>
                    <body name="right_elbow_yaw_link" pos="-0.016 0 -0.239">
                      <inertial pos="-0.0006503 0 0.067809" quat="0.724252335 0 -0.689535028 0" mass="0.91938" diaginertia="0.000848525736 0.001214 0.00146047426"/>
                      <joint name="right_elbow_yaw_joint" class="a_wrist" axis="0 0 1" range="-2.79 2.79"/>
                      <geom class="visual" size="0.03" fromto="0 0 0.13 0 0 0.02"/>
                      <body name="right_wrist_pitch_link" pos="0 0 0">
                        <inertial pos="0.0064749 0 0.00023213" quat="-0.171992297 -0.685870724 0.685870724 0.171992297" mass="0.59056" diaginertia="0.000318 0.000328394449 0.000335605551"/>
                        <joint name="right_wrist_pitch_joint" class="a_wrist" axis="0 1 0" range="-0.79 0.79"/>
                        <geom class="visual" type="sphere" size="0.03"/>
                        <body name="right_wrist_roll_link" pos="0 0 0">
                          <inertial pos="0.0157279998 0 -0.0300050003" quat="0.896228604 0 -0.443592481 0" mass="0.091311001" diaginertia="2.83558037e-05 8.90000108e-05 9.26442171e-05"/>
                          <joint name="right_wrist_roll_joint" class="a_wrist" axis="1 0 0" range="-1.57 1.57"/>
                          <geom class="visual" type="box" size="0.015 0.035 0.045" pos="0 0 -0.09"/>
                          <geom name="right_wrist_collision" class="collision" size="0.026" fromto="0.006 0 0.005 0.006 0 -0.037"/>
                          <body name="right_hand_mimic" pos="0 0 -0.11"/>
                          <body name="right_end_effector_link" pos="0 0 -0.051"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>

            <body name="head_mimic" pos="0.05 0 0.58"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="left_hip_roll_joint" joint="left_hip_roll_joint" ctrlrange="-255 255"/>
    <motor name="left_hip_yaw_joint" joint="left_hip_yaw_joint" ctrlrange="-100 100"/>
    <motor name="left_hip_pitch_joint" joint="left_hip_pitch_joint" ctrlrange="-350 350"/>
    <motor name="left_knee_joint" joint="left_knee_joint" ctrlrange="-350 350"/>
    <motor name="left_ankle_pitch_joint" joint="left_ankle_pitch_joint" ctrlrange="-50 50"/>
    <motor name="left_ankle_roll_joint" joint="left_ankle_roll_joint" ctrlrange="-50 50"/>
    <motor name="right_hip_roll_joint" joint="right_hip_roll_joint" ctrlrange="-255 255"/>
    <motor name="right_hip_yaw_joint" joint="right_hip_yaw_joint" ctrlrange="-100 100"/>
    <motor name="right_hip_pitch_joint" joint="right_hip_pitch_joint" ctrlrange="-350 350"/>
    <motor name="right_knee_joint" joint="right_knee_joint" ctrlrange="-350 350"/>
    <motor name="right_ankle_pitch_joint" joint="right_ankle_pitch_joint" ctrlrange="-50 50"/>
    <motor name="right_ankle_roll_joint" joint="right_ankle_roll_joint" ctrlrange="-50 50"/>
    <motor name="waist_yaw_joint" joint="waist_yaw_joint" ctrlrange="-110 110"/>
    <motor name="waist_roll_joint" joint="waist_roll_joint" ctrlrange="-110 110"/>
    <motor name="waist_pitch_joint" joint="waist_pitch_joint" ctrlrange="-110 110"/>
    <motor name="left_shoulder_pitch_joint" joint="left_shoulder_pitch_joint" ctrlrange="-95 95"/>
    <motor name="left_shoulder_roll_joint" joint="left_shoulder_roll_joint" ctrlrange="-95 95"/>
    <motor name="left_arm_yaw_joint" joint="left_arm_yaw_joint" ctrlrange="-95 95"/>
    <motor name="left_elbow_pitch_joint" joint="left_elbow_pitch_joint" ctrlrange="-95 95"/>
    <motor name="left_elbow_yaw_joint" joint="left_elbow_yaw_joint" ctrlrange="-35 35"/>
    <motor name="left_wrist_pitch_joint" joint="left_wrist_pitch_joint" ctrlrange="-35 35"/>
    <motor name="left_wrist_roll_joint" joint="left_wrist_roll_joint" ctrlrange="-35 35"/>
    <motor name="right_shoulder_pitch_joint" joint="right_shoulder_pitch_joint" ctrlrange="-95 95"/>
    <motor name="right_shoulder_roll_joint" joint="right_shoulder_roll_joint" ctrlrange="-95 95"/>
    <motor name="right_arm_yaw_joint" joint="right_arm_yaw_joint" ctrlrange="-95 95"/>
    <motor name="right_elbow_pitch_joint" joint="right_elbow_pitch_joint" ctrlrange="-95 95"/>
    <motor name="right_elbow_yaw_joint" joint="right_elbow_yaw_joint" ctrlrange="-35 35"/>
    <motor name="right_wrist_pitch_joint" joint="right_wrist_pitch_joint" ctrlrange="-35 35"/>
    <motor name="right_wrist_roll_joint" joint="right_wrist_roll_joint" ctrlrange="-35 35"/>
  </actuator>

  <sensor>
    <gyro name="imu_ang_vel" site="imu_in_pelvis"/>
  </sensor>
</mujoco>
