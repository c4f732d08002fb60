# Port map of the limitless arm (envs/arm/variants/limitless.yaml; docs/nxt.md "Strain"): the paper's robot
# whose arm motor (B) drives the arm directly against its stops, with a strain label on B. Labels and slots
# match the simulated limitless arm, so a policy moves between simulation, twin and brick.
#   python -m curiotorch.train env=nxt_twin_limitless      (configs/env/nxt_twin_limitless.yaml)
name: limitless_robot
slots: 16
reserve_slots: [degs, speed4, mov4, xa, ya, za, xt, yt, zt, speed5, mov5, strain5, ad1]
action_slots: port_order
identify_every: 10
probe_every: 20
motor_defaults:
  speed_dps: 180
  max_speed_dps: 1000
  speed_value: setting
  detect: probe
  probe_power: 30
  probe_degrees: 15
  probe_min_degrees: 3
  stall_steps: 6
motors:
  A: {name: motor1, labels: {speed: speed4, moving: mov4}}
  # B pushes into the arm's stops: with strain: true a stall is strain, not an unplugged motor (detected by
  # the probe when plugged in, B is then never taken as unplugged by a stall; docs/nxt.md "Strain")
  B: {name: motor2, strain: true, labels: {speed: speed5, moving: mov5, strain: strain5}}
  C: {name: motor3}
sensors:
  S1: {kind: touch, name: touch, labels: {raw: ad1}, detect: first_press, press_threshold: 600}
  S2: {kind: i2c, expect: compass, name: compass, labels: {heading: degs}}
  S3: {kind: i2c, expect: accelerometer, name: accel, labels: {xa: xa, ya: ya, za: za, xt: xt, yt: yt, zt: zt}}
  S4: {kind: i2c}
