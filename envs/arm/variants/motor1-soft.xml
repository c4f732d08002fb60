<!-- NXT motor 1 on the turntable hinge: leJOS-style regulated motor: an integrated-velocity servo (ctrl = speed in rad/s; the activation
     is the target angle, so "stop" holds the position, as leJOS stop() does). -->
<!-- variant: soft regulation (kp 0.6, kv 0.06: a fifth of the default gains) -->
<mujoco>
  <actuator>
    <intvelocity name="motor1" joint="turn" kp="0.6" kv="0.06" forcerange="-0.4 0.4"/>
  </actuator>
  <sensor>
    <jointvel name="motor1_vel" joint="turn"/>
  </sensor>
</mujoco>
