<!-- Variant limitless of envs/arm/robot.xml (docs/arm.md "The limitless arm"): no crank and no four-bar.
     The arm motor (modules: variants/motor2-limitless.xml) drives the arm's joint "shoulder" directly
     through a 5:1 gear train, and the joint has hard stops at +-31.4 degrees, the crank arm's swing, so
     the arm's workspace (and the tip's contact with the sprung block) is the paper's arm's. A motor run
     long enough pushes the arm into a stop: the joint-limit force is the strain the label strain5 reads.
     Stops: MuJoCo's joint limit with solreflimit 0.025 s, damping ratio 1 (the stiffest this 12.5 ms
     timestep integrates stably: MuJoCo asks for a time constant of at least two timesteps). -->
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
      <!-- the arm, pivoting on the mast top against hard stops at +-31.4 degrees (the crank arm's swing);
           the arm motor's gear train is on this joint: its armature and its friction, which holds the
           unpowered arm where it is (the crank arm's crank friction does the same) -->
      <body name="arm" pos="0 0 0.19">
        <joint name="shoulder" type="hinge" axis="0 -1 0" damping="0.002" armature="0.005" frictionloss="0.15"
               range="-31.4 31.4" solreflimit="0.025 1"/>
        <geom name="arm" type="capsule" fromto="-0.02 0 0 0.17 0 0" size="0.008" mass="0.08"/>
        <geom name="tip" type="sphere" size="0.01" pos="0.18 0 0" mass="0.01" contype="2" conaffinity="0"
              rgba="0.2 0.2 0.9 1"/>
      </body>
      <!-- the block under the tip's lowest point: a pad on a spring so the rigid four-bar never jams -->
      <body name="block" pos="0.153 0 0.0777">
        <joint name="pad" type="slide" axis="0 0 1" range="-0.02 0.002" stiffness="300" damping="3"/>
        <geom name="block" type="box" size="0.03 0.025 0.01" mass="0.02" contype="0" conaffinity="2"
              rgba="0.1 0.7 0.1 1"/>
      </body>
    </body>
    </body>
  </worldbody>
</mujoco>
