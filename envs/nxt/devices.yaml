# Catalogue of NXT devices the device manager can identify and read (paper §2.1 "device manager").
# A port map (e.g. paper_robot.yaml) says which ports exist and what labels to use; this file says how each
# kind of device is identified, read and decoded, and its fields' declared ranges (raw device units).
# Default labels may use {n}: the port number (S1..S4 -> 1..4, A..C -> 1..3).
i2c:
  compass:                       # HiTechnic compass NMC1034
    vendor: HiTechnc
    type: Compass
    sensor_type: 0x0B            # lowspeed 9 V
    read: {register: 0x44, length: 2}    # heading as u16 LE: one 2-byte read per step
    decode: u16le
    fields:
      heading: {label: "degs{n}", range: [0, 359]}
  accelerometer:                 # HiTechnic acceleration/tilt NAC1040
    vendor: HiTechnc
    type: Accel.
    sensor_type: 0x0B
    read: {register: 0x42, length: 6}    # X Y Z upper 8 bits, then X Y Z lower 2 bits: one 6-byte read
    decode: hitechnic_accel
    fields:                      # xa ya za = upper*4 + lower (~200 counts per g); xt yt zt = upper 8 bits
      xa: {label: "xa{n}", range: [-512, 511]}
      ya: {label: "ya{n}", range: [-512, 511]}
      za: {label: "za{n}", range: [-512, 511]}
      xt: {label: "xt{n}", range: [-128, 127]}
      yt: {label: "yt{n}", range: [-128, 127]}
      zt: {label: "zt{n}", range: [-128, 127]}
  ultrasonic:                    # LEGO ultrasonic (distance in cm, 255 = nothing in range)
    vendor: LEGO
    type: Sonar
    sensor_type: 0x0B
    read: {register: 0x42, length: 1}
    decode: u8
    fields:
      distance: {label: "us{n}", range: [0, 255]}
analog:
  touch:
    sensor_type: 0x01            # switch
    sensor_mode: 0x00            # raw: A/D 0..1023, ~1023 released, low pressed
    fields:
      raw: {label: "ad{n}", range: [0, 1023]}
motor:
  fields:
    speed: {label: "speed{n}", range: [0, 900]}    # speed setting (deg/s) or measured |speed|, see port map
    moving: {label: "mov{n}", range: [0, 1]}       # 1 when the encoder moved since the last step
  # with `strain: true` in the port map (docs/nxt.md "Strain"): 100 while the motor is stalled (powered, its
  # encoder still for the step: the firmware's speed regulation then drives it at full power, i.e. with its
  # stall torque), else 0; % of the motor's stall torque, as the simulated arm's strainN
  strain: {label: "strain{n}", range: [0, 100]}
