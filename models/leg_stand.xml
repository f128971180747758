<!--
  aspring one-leg test stand: digital twin of the stand in Belov et al.
  (see models/README.md for every parameter and where it comes from).

  Units: SI (m, kg, s, N, N*m), angles in radians.
  Joint conventions:
    slider     vertical slide, qpos = h (m), positive up; hip-to-foot-centre distance = 0.105 + h
    hip_roll   hinge about +x, held at 0 by its actuator
    hip_pitch  hinge about +y, 0 = thigh straight down
    knee       hinge about +y, qpos = alpha in the authors' convention: alpha = 0 is the CAD pose
               (knee bent 2.73 rad from straight), negative alpha extends the leg.
               ref = -2.73 makes the straight leg, as drawn below, alpha = -2.73.
  The knee's parallel torsion spring is the joint's stiffness / springref
  (model.jnt_stiffness, model.qpos_spring); both are 0 here = no spring.
-->
<mujoco model="leg_stand">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <geom contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.65 1"/>
    <joint damping="0" armature="0" frictionloss="0"/>
    <position kp="300" kv="1" ctrllimited="false" forcelimited="false"/>
  </default>

  <worldbody>
    <light pos="0 -1 1.5" dir="0 1 -1"/>
    <!-- near-frictionless ground: condim=1 is MuJoCo's frictionless contact -->
    <geom name="ground" type="plane" size="1 1 0.1" contype="1" conaffinity="1"
          condim="1" solref="0.004 1" rgba="0.3 0.35 0.4 1" group="0"/>
    <!-- vertical rail of the stand, visual only -->
    <geom name="rail" type="box" pos="-0.12 0 0.35" size="0.01 0.01 0.35" rgba="0.4 0.4 0.4 1"/>

    <!-- upper body on the slider; hip joint centre at body origin, 0.105 m + foot radius above ground at h = 0 -->
    <body name="base" pos="0 0 0.125">
      <joint name="slider" type="slide" axis="0 0 1"/>
      <inertial pos="0 0 0.03" mass="4.1" diaginertia="0.012 0.012 0.012"/>
      <geom name="base_box" type="box" pos="0 0 0.05" size="0.08 0.06 0.04" rgba="0.2 0.4 0.7 1"/>

      <body name="hip">
        <joint name="hip_roll" type="hinge" axis="1 0 0"/>
        <inertial pos="0 0 0" mass="0.6" diaginertia="0.0008 0.0008 0.0008"/>
        <geom name="hip_motor" type="cylinder" size="0.045 0.03" euler="1.5708 0 0" rgba="0.15 0.15 0.15 1"/>

        <body name="thigh">
          <joint name="hip_pitch" type="hinge" axis="0 1 0"/>
          <inertial pos="0 0 -0.1" mass="0.45" diaginertia="0.0035 0.0035 0.0003"/>
          <geom name="thigh" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.018"/>

          <body name="shin" pos="0 0 -0.28">
            <joint name="knee" type="hinge" axis="0 1 0" ref="-2.73" stiffness="0" springref="0"/>
            <inertial pos="0 0 -0.14" mass="0.2" diaginertia="0.0014 0.0014 0.00005"/>
            <geom name="shin" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.012" rgba="0.7 0.7 0.7 1"/>
            <body name="foot" pos="0 0 -0.28">
              <inertial pos="0 0 0" mass="0.05" diaginertia="0.000008 0.000008 0.000008"/>
              <geom name="foot" type="sphere" size="0.02" contype="1" conaffinity="1" condim="1"
                    solref="0.004 1" rgba="0.1 0.1 0.1 1"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="hip_roll" joint="hip_roll"/>
    <position name="hip_pitch" joint="hip_pitch"/>
    <position name="knee" joint="knee"/>
  </actuator>

  <sensor>
    <jointpos name="h" joint="slider"/>
    <jointpos name="hip_roll" joint="hip_roll"/>
    <jointpos name="hip_pitch" joint="hip_pitch"/>
    <jointpos name="alpha" joint="knee"/>
    <jointvel name="alpha_dot" joint="knee"/>
    <actuatorfrc name="tau_knee" actuator="knee"/>
  </sensor>
</mujoco>
