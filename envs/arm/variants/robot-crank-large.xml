<!-- Variant crank-large of envs/arm/robot.xml (docs/fidelity.md): crank radius r = 0.03 m instead of 0.02,
     coupler c = sqrt(b^2 + g^2 - r^2) = 0.12288 m, so the arm swings +-50.2 degrees
     (default +-31.4); reference pose: arm horizontal, crank 4.72 degrees below horizontal;
     the block sits under the tip's new lowest point. -->
<!-- The paper's arm (Merrick & Huntington, §4.1, Figure 5) as MJCF: the fixed structure.

     A turntable on a free-turning vertical hinge ("turn", driven by motor 1 once that module is attached)
     carries a mast, an arm (the rocker of a crank-rocker four-bar) and a sprung block under the arm's tip.
     The crank ("crank", driven by motor 2) turns endlessly; the four-bar turns that into a bounded,
     symmetric oscillation of the arm of about +-31 degrees, so no motor command can damage the robot.
     Four-bar (metres): crank r = 0.02, ground g = 0.12, rocker b = 0.04, coupler c = sqrt(b^2 + g^2 - r^2)
     (this choice makes the two rocker extremes symmetric about the horizontal). In the reference pose the
     arm is horizontal and the crank points 9.33 degrees below horizontal.

     Sensors and motors are *modules*: MJCF fragments under modules/ merged into this file at runtime
     (catalogue.yaml lists them). Units: metres, kilograms, seconds; angles in degrees in this file.
     Heading convention for the compass: world +y is north, +x is east. -->
<mujoco model="curious_arm">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.01" integrator="implicitfast" gravity="0 0 -9.81">
    <flag energy="disable"/>
  </option>
  <default>
    <geom contype="0" conaffinity="0" rgba="0.8 0.8 0.8 1"/>
  </default>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="0.6 0.6 0.01" rgba="0.3 0.3 0.3 1"/>
    <!-- base: the box the turntable sits on -->
    <geom name="base" type="box" size="0.07 0.07 0.025" pos="0 0 0.025" mass="0.3" rgba="0.9 0.6 0.1 1"/>
    <!-- the robot stands slightly off level (as on a real table): turning the turntable then changes
         the gravity components the accelerometer reads, as well as the compass heading -->
    <body name="stand" euler="5 0 0">
    <body name="turntable" pos="0 0 0.055">
      <joint name="turn" type="hinge" axis="0 0 1" damping="0.002" armature="0.005" frictionloss="0.005"/>
      <geom name="table" type="cylinder" size="0.09 0.005" mass="0.15"/>
      <geom name="mast" type="box" size="0.01 0.015 0.1" pos="-0.02 0 0.1" mass="0.05"/>
      <!-- crank, driven by motor 2: endless rotation; the gear train's friction holds it unpowered -->
      <body name="crank" pos="0 0 0.07">
        <joint name="crank" type="hinge" axis="0 -1 0" damping="0.002" armature="0.005" frictionloss="0.08"/>
        <geom name="crank" type="capsule" fromto="0 0 0 0.029898 0 -0.002466" size="0.004" mass="0.01"/>
        <body name="coupler" pos="0.029898 0 -0.002466">
          <joint name="coupler" type="hinge" axis="0 -1 0" damping="0.0005"/>
          <geom name="coupler" type="capsule" fromto="0 0 0 0.010102 0 0.122466" size="0.003" mass="0.01"/>
        </body>
      </body>
      <!-- the arm (rocker), pivoting on the mast top; its tip is what hits the block -->
      <body name="arm" pos="0 0 0.19">
        <joint name="shoulder" type="hinge" axis="0 -1 0" damping="0.002"/>
        <geom name="arm" type="capsule" fromto="-0.02 0 0 0.17 0 0" size="0.008" mass="0.08"/>
        <geom name="tip" type="sphere" size="0.01" pos="0.18 0 0" mass="0.01" contype="2" conaffinity="0"
              rgba="0.2 0.2 0.9 1"/>
      </body>
      <!-- the block under the tip's lowest point: a pad on a spring so the rigid four-bar never jams -->
      <body name="block" pos="0.1153 0 0.0332">
        <joint name="pad" type="slide" axis="0 0 1" range="-0.02 0.002" stiffness="300" damping="3"/>
        <geom name="block" type="box" size="0.03 0.025 0.01" mass="0.02" contype="0" conaffinity="2"
              rgba="0.1 0.7 0.1 1"/>
      </body>
    </body>
    </body>
  </worldbody>
  <equality>
    <!-- closes the four-bar loop: the coupler's end is pinned to the arm 4 cm from the shoulder -->
    <connect name="loop" body1="coupler" body2="arm" anchor="0.010102 0 0.122466"/>
  </equality>
</mujoco>
