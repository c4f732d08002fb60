<!-- HiTechnic accelerometer/tilt sensor on the arm: x along the arm, z up when the arm is horizontal. -->
<mujoco>
  <worldbody>
    <body name="arm">
      <body name="accelerometer" pos="0.10 0 0.012">
        <geom name="accelerometer" type="box" size="0.012 0.012 0.006" mass="0.015" rgba="0.2 0.2 0.2 1"/>
        <site name="accelerometer" size="0.005"/>
      </body>
    </body>
  </worldbody>
  <sensor>
    <accelerometer name="accel" site="accelerometer"/>
  </sensor>
</mujoco>
