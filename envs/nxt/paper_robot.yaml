# Port map of the paper's robot (Merrick & Huntington, §4.1): a turntable with a compass, an arm with an
# accelerometer driven through a crank, and a touch sensor the arm can hit. Labels match the simulated
# arm (envs/arm) so that a policy moves between simulation and brick.
name: paper_robot
slots: 16                 # fixed-capacity label slots C (labels take slots in order of appearance)
# slots reserved for the paper's labels, in the simulated arm's order (envs/arm/catalogue.yaml), so that a
# label has the same slot on the brick as in simulation; other labels take the next free slot
reserve_slots: [degs, speed4, mov4, xa, ya, za, xt, yt, zt, speed5, mov5, ad1]
action_slots: port_order  # port_order: A1-A3 motor A, A4-A6 B, A7-A9 C (as the arm) | appearance
identify_every: 10        # re-read the identity registers of every I2C port every N steps (1 = every step)
probe_every: 20           # pulse an absent motor port every N steps to detect a motor plugged in
motor_defaults:
  speed_dps: 180          # speed setting of forward/backward (the paper: speed4:180), regulated by the firmware
  max_speed_dps: 1000     # firmware speed regulation: power = round(100 * speed_dps / max_speed_dps)
  speed_value: setting    # speedN reports: setting (the paper) | measured (|d tacho / dt|, deg/s)
  detect: probe           # probe: present once a pulse moves the encoder; gone after stall_steps powered
                          # steps without encoder motion | always: present from the start
  probe_power: 30
  probe_degrees: 15       # tacho limit of a probe pulse (the motor moves by up to this much)
  probe_min_degrees: 3
  stall_steps: 6
motors:
  A: {name: motor1, labels: {speed: speed4, moving: mov4}}   # turntable: actions A1 fwd, A2 back, A3 stop
  B: {name: motor2, labels: {speed: speed5, moving: mov5}}   # arm (crank): actions A4 fwd, A5 back, A6 stop
  C: {name: motor3}                                          # free: detected if a motor is plugged in
sensors:
  S1:
    kind: touch
    name: touch
    labels: {raw: ad1}
    # an analog touch sensor reads ~1023 released, like an empty port: it cannot be detected electrically.
    # first_press: present from its first press (raw < press_threshold) | declared: present from the start
    # | operator: present after env.attach("touch") (and gone after env.detach("touch"))
    detect: first_press
    press_threshold: 600
  S2:
    kind: i2c               # any digital sensor is identified here; expect names the planned one
    expect: compass
    name: compass
    labels: {heading: degs}
  S3:
    kind: i2c
    expect: accelerometer
    name: accel
    labels: {xa: xa, ya: ya, za: za, xt: xt, yt: yt, zt: zt}
  S4:
    kind: i2c               # empty on the paper's robot; an ultrasonic plugged in here appears as us4
