<!-- NXT touch sensor on the arm's tip: the normal force of the tip's contacts with the block. -->
<mujoco>
  <worldbody>
    <body name="arm">
      <site name="touch" type="sphere" size="0.013" pos="0.18 0 0"/>
    </body>
  </worldbody>
  <sensor>
    <touch name="touch" site="touch"/>
  </sensor>
</mujoco>
