<!--
  Radial-lift skid-steer loader, 840 kg rated-operating-capacity class (Bobcat S185-like).
  Frame parked on four tyres (planar: surge, heave and pitch joints; each tyre a one-sided
  spring-damper, a fixed tendon with a force-clamped actuator), boom on one pivot, bucket on the boom tip with its tilt
  held by a stiff position servo, payload welded in the bucket (its mass is set at load time
  through mujoco.MjSpec; see skidsteer/machine/multibody.py). The two lift cylinders are spatial tendons
  from frame pins to boom pins, each driven by a `general` actuator with force = ctrl; the tendon
  range is the cylinder's pin-to-pin length from fully retracted to fully extended (end stops).
  Geometry, masses and inertias are derived in models/README.md.
  x forward, y left, z up; SI units; radians.
-->
<mujoco model="skidsteer">
  <compiler angle="radian" autolimits="true"/>

  <!-- No geom collides (contype 0 everywhere; the tyres are tendon springs, not contacts):
       skip collision detection altogether. -->
  <option timestep="0.001" integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="skidsteer">
      <geom contype="0" conaffinity="0"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0"/>
      </default>
      <default class="collision">
        <geom group="3"/>
      </default>
      <!-- Lift cylinder pin-to-pin: retracted 0.9025 m, stroke 0.630 m (models/README.md). -->
      <default class="lift_cylinder">
        <tendon range="0.9025 1.5325" width="0.045" rgba="0.75 0.75 0.78 1"
                solreflimit="0.004 1"/>
        <general gainprm="1" biasprm="0 0 0"/>
      </default>
      <!-- Tyre: force = max(0, -k L - c dL/dt) on a tendon L = the tyre's vertical lift off
           its undeflected contact (negative = deflected); k 600 kN/m, c 4.04 kN s/m, one tyre
           (models/README.md). forcerange keeps it from pulling: the wheel lifts off. -->
      <default class="tyre">
        <general gainprm="0" biastype="affine" biasprm="0 -6.0e5 -4.04e3" forcelimited="true"
                 forcerange="0 1e7"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="paint" rgba="0.85 0.45 0.08 1"/>
    <material name="dark" rgba="0.15 0.15 0.15 1"/>
    <material name="steel" rgba="0.55 0.55 0.58 1"/>
    <material name="soil" rgba="0.45 0.32 0.2 1"/>
  </asset>

  <worldbody>
    <!-- Frame: parked on its tyres. Planar joints: surge along x, heave along z, pitch
         about -y (nose up > 0) at axle height midway between the wheels' y planes, so a tyre's
         contact below its axle moves x per radian of pitch to second order. The machine is symmetric in y and so are its loads, so sway, roll and yaw are
         not excited. Surge: the four parked tyres' longitudinal stiffness in parallel. -->
    <body name="frame" childclass="skidsteer">
      <joint name="frame_surge" type="slide" axis="1 0 0" stiffness="2.4e6" damping="1.62e4"/>
      <joint name="frame_heave" type="slide" axis="0 0 1"/>
      <joint name="frame_pitch" type="hinge" axis="0 -1 0" pos="0 0 0.39"/>
      <inertial pos="-0.5 0 0.6" mass="2260" diaginertia="442 983 1120"/>
      <geom name="chassis" class="visual" type="box" size="1.05 0.62 0.32" pos="-0.15 0 0.62"
            material="paint"/>
      <geom name="cab" class="visual" type="box" size="0.55 0.45 0.55" pos="-0.2 0 1.49"
            material="dark" rgba="0.2 0.2 0.2 0.5"/>
      <geom name="tower_left" class="visual" type="box" size="0.28 0.06 0.38" pos="-0.85 0.58 1.0"
            material="paint"/>
      <geom name="tower_right" class="visual" type="box" size="0.28 0.06 0.38" pos="-0.85 -0.58 1.0"
            material="paint"/>
      <geom name="wheel_fl" class="visual" type="cylinder" size="0.39 0.12" pos="0.5 0.78 0.39"
            euler="1.5708 0 0" material="dark"/>
      <geom name="wheel_fr" class="visual" type="cylinder" size="0.39 0.12" pos="0.5 -0.78 0.39"
            euler="1.5708 0 0" material="dark"/>
      <geom name="wheel_rl" class="visual" type="cylinder" size="0.39 0.12" pos="-0.65 0.78 0.39"
            euler="1.5708 0 0" material="dark"/>
      <geom name="wheel_rr" class="visual" type="cylinder" size="0.39 0.12" pos="-0.65 -0.78 0.39"
            euler="1.5708 0 0" material="dark"/>
      <!-- Cylinder base pins: pivot + (0.90, -0.90) in the x-z plane. -->
      <site name="lift_left_base" pos="0.05 0.72 0.40" size="0.03"/>
      <site name="lift_right_base" pos="0.05 -0.72 0.40" size="0.03"/>
      <site name="boom_pivot_site" pos="-0.85 0 1.30" size="0.03"/>
      <!-- Tyre contact points, undeflected (on the ground below each wheel centre). -->
      <site name="tyre_fl" pos="0.5 0.78 0" size="0.03"/>
      <site name="tyre_fr" pos="0.5 -0.78 0" size="0.03"/>
      <site name="tyre_rl" pos="-0.65 0.78 0" size="0.03"/>
      <site name="tyre_rr" pos="-0.65 -0.78 0" size="0.03"/>

      <!-- Boom: two lift arms and a cross tube; the pivot is at the top of the rear towers.
           phi (the hinge angle) is the pivot-to-bucket-pin line above horizontal. -->
      <body name="boom" pos="-0.85 0 1.30">
        <joint name="boom_pivot" type="hinge" axis="0 -1 0" range="-0.55 0.90" damping="0"/>
        <inertial pos="1.05 0 0.05" mass="280" diaginertia="118 113 231"/>
        <geom name="arm_left" class="visual" type="capsule" fromto="0 0.72 0 2.2 0.72 0"
              size="0.06" material="paint"/>
        <geom name="arm_right" class="visual" type="capsule" fromto="0 -0.72 0 2.2 -0.72 0"
              size="0.06" material="paint"/>
        <geom name="cross_tube" class="visual" type="cylinder" fromto="1.2 -0.72 0.05 1.2 0.72 0.05"
              size="0.05" material="paint"/>
        <!-- Cylinder rod pins on the arms: (0.47, 0.14) in the boom frame. -->
        <site name="lift_left_rod" pos="0.47 0.72 0.14" size="0.03"/>
        <site name="lift_right_rod" pos="0.47 -0.72 0.14" size="0.03"/>
        <site name="bucket_pin_site" pos="2.2 0 0" size="0.03"/>

        <!-- Bucket: 72 in (1.83 m) construction bucket on the attachment plate, tilt held rigid
             by the tilt servo below; at tilt 0 (home keyframe) its floor is level with the
             boom lowered. -->
        <body name="bucket" pos="2.2 0 0">
          <joint name="bucket_tilt" type="hinge" axis="0 -1 0" range="-0.5 1.2" damping="200"/>
          <inertial pos="0.32 0 -0.02" mass="180" diaginertia="55 18 60"/>
          <!-- The plates are drawn in a frame levelled for the lowered boom (phi = -0.4975). -->
          <frame euler="0 -0.4975 0">
            <geom name="bucket_floor" class="visual" type="box" size="0.32 0.915 0.012"
                  pos="0.3 0 -0.22" material="steel"/>
            <geom name="bucket_back" class="visual" type="box" size="0.012 0.915 0.28"
                  pos="0.0 0 0.0" material="steel"/>
            <geom name="bucket_side_left" class="visual" type="box" size="0.3 0.012 0.25"
                  pos="0.32 0.9 -0.02" material="steel"/>
            <geom name="bucket_side_right" class="visual" type="box" size="0.3 0.012 0.25"
                  pos="0.32 -0.9 -0.02" material="steel"/>
            <site name="bucket_tip" pos="0.62 0 -0.22" size="0.03"/>
          </frame>
          <!-- Payload: heaped material welded in the bucket; mass and inertia are set by
               skidsteer.machine.multibody.load_model(payload_kg=...). -->
          <body name="payload" pos="0.32 0 -0.06">
            <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
            <geom name="payload_heap" class="visual" type="box" size="0.25 0.85 0.12"
                  euler="0 -0.4975 0" material="soil"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <tendon>
    <spatial name="lift_left" class="lift_cylinder">
      <site site="lift_left_base"/>
      <site site="lift_left_rod"/>
    </spatial>
    <spatial name="lift_right" class="lift_cylinder">
      <site site="lift_right_base"/>
      <site site="lift_right_rod"/>
    </spatial>
    <!-- Each tyre's axle height change, linear in the frame's heave and pitch (the pitch
         hinge is at axle height, so the axle at x rises x sin(pitch), here x pitch: a
         relative error below 1e-4 at the 0.025 rad of the heaviest payload). -->
    <fixed name="tyre_fl"><joint joint="frame_heave" coef="1"/><joint joint="frame_pitch" coef="0.5"/></fixed>
    <fixed name="tyre_fr"><joint joint="frame_heave" coef="1"/><joint joint="frame_pitch" coef="0.5"/></fixed>
    <fixed name="tyre_rl"><joint joint="frame_heave" coef="1"/><joint joint="frame_pitch" coef="-0.65"/></fixed>
    <fixed name="tyre_rr"><joint joint="frame_heave" coef="1"/><joint joint="frame_pitch" coef="-0.65"/></fixed>
  </tendon>

  <actuator>
    <general name="lift_left" class="lift_cylinder" tendon="lift_left"/>
    <general name="lift_right" class="lift_cylinder" tendon="lift_right"/>
    <!-- Tilt servo: holds the bucket rigid on the boom (15.7 Hz with 1680 kg, boom held;
         models/README.md). -->
    <position name="bucket_tilt" joint="bucket_tilt" kp="2.5e6" kv="2.0e4"/>
    <general name="tyre_fl" class="tyre" tendon="tyre_fl"/>
    <general name="tyre_fr" class="tyre" tendon="tyre_fr"/>
    <general name="tyre_rl" class="tyre" tendon="tyre_rl"/>
    <general name="tyre_rr" class="tyre" tendon="tyre_rr"/>
  </actuator>

  <keyframe>
    <!-- qpos: surge, heave, pitch (the undeflected tyres), boom, tilt; the runs start from the
         settled frame (skidsteer.machine.multibody.rest_pose). -->
    <key name="home" qpos="0 0 0 -0.4975 0"/>
  </keyframe>
</mujoco>
