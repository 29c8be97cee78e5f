<?xml version="1.0"?>
<!--
  raibo_like: a 12-joint quadruped with primitive collision shapes, sized after the public facts about
  RAIBO2 (KAIST RaiLab). It is NOT the RAIBO2 model: no official model is public, so every number below
  is either a public order of magnitude or a documented guess (see docs/robot.md for the sources).

  Frames: base x forward, y left, z up; the base origin is the box centre.
  Joint order (depth-first, the order deltaloco uses): FL, FR, RL, RR x (hip, thigh, calf).
  Axes: hip about +x (abduction), thigh and calf about +y; q = 0 is a straight leg pointing down,
  a positive thigh angle swings the foot backwards, knees bend backwards (calf < 0).

  Dimensions [m]: base box 0.60 x 0.24 x 0.14; hip joints at (+-0.27, +-0.075, 0); thigh joint 0.10
  further out; thigh and calf 0.30 long each; foot sphere radius 0.03 at the calf tip.
  Masses [kg]: base 15.0, hip 1.2, thigh 1.8, calf+foot 0.45 per leg: 28.8 in total.
  Inertias [kg m^2] are uniform-solid estimates of the shapes (the base as a solid box), rounded up a
  little for the motors; the leg centres of mass sit near the proximal joints where the motors are.
  Joint armature 0.01 kg m^2 (reflected rotor inertia, guessed) and a 0.1 N m nominal Coulomb friction;
  the simulator overrides both from the robot config. No actuators: torques come from deltaloco.sim.
-->
<mujoco model="raibo_like">
  <compiler angle="radian"/>
  <default>
    <joint type="hinge" armature="0.01" damping="0" frictionloss="0.1" limited="true"/>
    <geom friction="0.8 0.005 0.0001" condim="3"/>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.48">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="15.0" diaginertia="0.0965 0.4745 0.5220"/>
      <geom name="base_geom" type="box" size="0.30 0.12 0.07"/>
      <body name="FL_hip" pos="0.270 0.075 0">
        <joint name="FL_hip_joint" axis="1 0 0" range="-0.70 0.70"/>
        <inertial pos="0 0.050 0" mass="1.2" diaginertia="0.0016 0.0022 0.0022"/>
        <geom name="FL_hip_geom" type="cylinder" size="0.050 0.040" pos="0 0.050 0" quat="0.70711 0 0.70711 0"/>
        <body name="FL_thigh" pos="0 0.100 0">
          <joint name="FL_thigh_joint" axis="0 1 0" range="-1.60 2.60"/>
          <inertial pos="0 0 -0.060" mass="1.8" diaginertia="0.0160 0.0160 0.0020"/>
          <geom name="FL_thigh_geom" type="capsule" size="0.035" fromto="0 0 -0.040 0 0 -0.260"/>
          <body name="FL_calf" pos="0 0 -0.300">
            <joint name="FL_calf_joint" axis="0 1 0" range="-2.70 -0.50"/>
            <inertial pos="0 0 -0.150" mass="0.45" diaginertia="0.0055 0.0055 0.0003"/>
            <geom name="FL_calf_geom" type="capsule" size="0.018" fromto="0 0 -0.030 0 0 -0.240"/>
            <geom name="FL_foot" type="sphere" size="0.030" pos="0 0 -0.300"/>
          </body>
        </body>
      </body>
      <body name="FR_hip" pos="0.270 -0.075 0">
        <joint name="FR_hip_joint" axis="1 0 0" range="-0.70 0.70"/>
        <inertial pos="0 -0.050 0" mass="1.2" diaginertia="0.0016 0.0022 0.0022"/>
        <geom name="FR_hip_geom" type="cylinder" size="0.050 0.040" pos="0 -0.050 0" quat="0.70711 0 0.70711 0"/>
        <body name="FR_thigh" pos="0 -0.100 0">
          <joint name="FR_thigh_joint" axis="0 1 0" range="-1.60 2.60"/>
          <inertial pos="0 0 -0.060" mass="1.8" diaginertia="0.0160 0.0160 0.0020"/>
          <geom name="FR_thigh_geom" type="capsule" size="0.035" fromto="0 0 -0.040 0 0 -0.260"/>
          <body name="FR_calf" pos="0 0 -0.300">
            <joint name="FR_calf_joint" axis="0 1 0" range="-2.70 -0.50"/>
            <inertial pos="0 0 -0.150" mass="0.45" diaginertia="0.0055 0.0055 0.0003"/>
            <geom name="FR_calf_geom" type="capsule" size="0.018" fromto="0 0 -0.030 0 0 -0.240"/>
            <geom name="FR_foot" type="sphere" size="0.030" pos="0 0 -0.300"/>
          </body>
        </body>
      </body>
      <body name="RL_hip" pos="-0.270 0.075 0">
        <joint name="RL_hip_joint" axis="1 0 0" range="-0.70 0.70"/>
        <inertial pos="0 0.050 0" mass="1.2" diaginertia="0.0016 0.0022 0.0022"/>
        <geom name="RL_hip_geom" type="cylinder" size="0.050 0.040" pos="0 0.050 0" quat="0.70711 0 0.70711 0"/>
        <body name="RL_thigh" pos="0 0.100 0">
          <joint name="RL_thigh_joint" axis="0 1 0" range="-1.60 2.60"/>
          <inertial pos="0 0 -0.060" mass="1.8" diaginertia="0.0160 0.0160 0.0020"/>
          <geom name="RL_thigh_geom" type="capsule" size="0.035" fromto="0 0 -0.040 0 0 -0.260"/>
          <body name="RL_calf" pos="0 0 -0.300">
            <joint name="RL_calf_joint" axis="0 1 0" range="-2.70 -0.50"/>
            <inertial pos="0 0 -0.150" mass="0.45" diaginertia="0.0055 0.0055 0.0003"/>
            <geom name="RL_calf_geom" type="capsule" size="0.018" fromto="0 0 -0.030 0 0 -0.240"/>
            <geom name="RL_foot" type="sphere" size="0.030" pos="0 0 -0.300"/>
          </body>
        </body>
      </body>
      <body name="RR_hip" pos="-0.270 -0.075 0">
        <joint name="RR_hip_joint" axis="1 0 0" range="-0.70 0.70"/>
        <inertial pos="0 -0.050 0" mass="1.2" diaginertia="0.0016 0.0022 0.0022"/>
        <geom name="RR_hip_geom" type="cylinder" size="0.050 0.040" pos="0 -0.050 0" quat="0.70711 0 0.70711 0"/>
        <body name="RR_thigh" pos="0 -0.100 0">
          <joint name="RR_thigh_joint" axis="0 1 0" range="-1.60 2.60"/>
          <inertial pos="0 0 -0.060" mass="1.8" diaginertia="0.0160 0.0160 0.0020"/>
          <geom name="RR_thigh_geom" type="capsule" size="0.035" fromto="0 0 -0.040 0 0 -0.260"/>
          <body name="RR_calf" pos="0 0 -0.300">
            <joint name="RR_calf_joint" axis="0 1 0" range="-2.70 -0.50"/>
            <inertial pos="0 0 -0.150" mass="0.45" diaginertia="0.0055 0.0055 0.0003"/>
            <geom name="RR_calf_geom" type="capsule" size="0.018" fromto="0 0 -0.030 0 0 -0.240"/>
            <geom name="RR_foot" type="sphere" size="0.030" pos="0 0 -0.300"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
