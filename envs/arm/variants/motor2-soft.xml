<!-- NXT motor 2 on the crank of the arm's four-bar (integrated-velocity servo as motor 1). -->
<!-- variant: soft regulation (kp 0.6, kv 0.06: a fifth of the default gains) -->
<mujoco>
  <actuator>
    <intvelocity name="motor2" joint="crank" kp="0.6" kv="0.06" forcerange="-0.5 0.5"/>
  </actuator>
  <sensor>
    <jointvel name="motor2_vel" joint="crank"/>
  </sensor>
</mujoco>
