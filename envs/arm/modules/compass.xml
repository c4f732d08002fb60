<!-- HiTechnic compass on top of the turntable mast: heading of the turntable's +x axis. -->
<mujoco>
  <worldbody>
    <body name="turntable">
      <body name="compass" pos="-0.02 0 0.205">
        <geom name="compass" type="box" size="0.012 0.012 0.005" mass="0.01" rgba="0.2 0.2 0.2 1"/>
        <site name="compass" size="0.005"/>
      </body>
    </body>
  </worldbody>
  <sensor>
    <framexaxis name="compass_x" objtype="site" objname="compass"/>
  </sensor>
</mujoco>
