<!-- NXT motor 2 on the crank of the arm's four-bar (integrated-velocity servo as motor 1). -->
<!-- variant: soft regulation (kp 0.6, kv 0.06: a fifth of the default gains) -->
<mujoco>
  <!-- what the camera shows (curiotorch/video.py): the motor on the turntable behind the crank, its hub on
       the crank's axis; massless and without contacts, so the physics is the same with or without it -->
  <worldbody>
    <body name="turntable">
      <geom name="motor2_case" type="box" size="0.04 0.012 0.018" pos="-0.03 0.032 0.07" mass="0"
            rgba="0.85 0.85 0.82 1"/>
      <geom name="motor2_hub" type="cylinder" size="0.011 0.004" pos="0 0.016 0.07" zaxis="0 1 0" mass="0"
            rgba="0.95 0.5 0.05 1"/>
    </body>
  </worldbody>
  <actuator>
    <intvelocity name="motor2" joint="crank" kp="0.6" kv="0.06" forcerange="-0.5 0.5"/>
  </actuator>
  <sensor>
    <jointvel name="motor2_vel" joint="crank"/>
  </sensor>
</mujoco>
