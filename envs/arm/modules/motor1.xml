<!-- NXT motor 1 on the turntable hinge: leJOS-style regulated motor: an integrated-velocity servo (ctrl = speed in rad/s; the activation
     is the target angle, so "stop" holds the position, as leJOS stop() does). -->
<mujoco>
  <!-- what the camera shows (curiotorch/video.py): the motor in the base, its hub towards the turntable's
       gear; massless and without contacts, so the physics is the same with or without it -->
  <worldbody>
    <geom name="motor1_case" type="box" size="0.045 0.018 0.02" pos="0.01 -0.1 0.02" mass="0"
          rgba="0.85 0.85 0.82 1"/>
    <geom name="motor1_hub" type="cylinder" size="0.013 0.004" pos="0.059 -0.1 0.02" zaxis="1 0 0" mass="0"
          rgba="0.95 0.5 0.05 1"/>
  </worldbody>
  <actuator>
    <intvelocity name="motor1" joint="turn" kp="3" kv="0.3" forcerange="-0.4 0.4"/>
  </actuator>
  <sensor>
    <jointvel name="motor1_vel" joint="turn"/>
  </sensor>
</mujoco>
