<!-- NXT motor 2 of the limitless arm (variants/robot-limitless.xml): it drives the arm's joint "shoulder"
     directly through a 5:1 gear train (8-tooth on 40-tooth, the crank arm's gearing), as a leJOS-style
     regulated motor (an integrated-velocity servo, as modules/motor2.xml).
     forcerange: the NXT motor's stall torque, 0.50 N m at its output hub at 9 V, times the gear ratio 5:
     2.5 N m at the arm's joint (gear-train losses ignored). actrange: the servo's target may run past a
     stop by at most 2.5 / kp = 0.833 rad (47.7 degrees; actrange is in rad, MuJoCo does not convert it:
     0.548 + 0.833 = 1.3814), so a motor held forward against a stop pushes with
     at most its stall torque and, driven back, leaves the stop within about a step (a regulated motor
     does not wind up without bound). docs/arm.md "The limitless arm" gives the sources. -->
<mujoco>
  <actuator>
    <intvelocity name="motor2" joint="shoulder" kp="3" kv="0.3" forcerange="-2.5 2.5"
                 actrange="-1.3814 1.3814"/>
  </actuator>
  <sensor>
    <jointvel name="motor2_vel" joint="shoulder"/>
    <!-- the constraint force of the shoulder's limit, N m (signed by the side; the label takes |.|) -->
    <jointlimitfrc name="shoulder_limit" joint="shoulder"/>
  </sensor>
</mujoco>
