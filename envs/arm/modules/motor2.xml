<!-- NXT motor 2 on the crank of the arm's four-bar (integrated-velocity servo as motor 1). -->
<mujoco>
  <actuator>
    <intvelocity name="motor2" joint="crank" kp="3" kv="0.3" forcerange="-0.5 0.5"/>
  </actuator>
  <sensor>
    <jointvel name="motor2_vel" joint="crank"/>
  </sensor>
</mujoco>
