# Variant `limitless` of the arm's module catalogue (envs/arm/catalogue.yaml; docs/arm.md "The limitless
# arm"): no crank; the arm motor drives the arm's joint directly (5:1 gear train) against hard stops at
# +-31.4 degrees, and a strain label strain5 reads how hard it pushes into a stop (paper §5.1 "pain when
# parts of the robot are pushed past their structural limits").
# Select it with env.catalogue=envs/arm/variants/limitless.yaml.
robot: robot-limitless.xml
physics:
  timestep: 0.0125        # s; 56 MuJoCo steps per agent step; stable contact of tip and sprung pad
  control_period: 0.7     # s of robot time per agent step (paper: 10 000 steps in about 2 hours)
modules:
  compass:
    description: HiTechnic compass on the turntable mast
    mjcf: ../modules/compass.xml
    noise: {compass_x: 0.004}           # unit-vector components (~0.25 degree)
    labels:
      degs: {kind: heading, sensor: compass_x, range: [0, 359], unit: degrees clockwise from north}
  motor1:
    description: NXT motor driving the turntable (port A in the paper's strings, labels speed4/mov4)
    mjcf: ../modules/motor1.xml
    # leJOS setSpeed(180) deg/s at the motor; an 8-tooth gear drives the 56-tooth turntable (7:1), so
    # the turntable turns 180 / 7 = 25.7 deg/s, 18 degrees per 0.7 s agent step; actions A1 A2 A3
    motor: {actuator: motor1, speed: 180, gear: 7}
    labels:
      speed4: {kind: speed, range: [0, 900], unit: deg/s speed setting}
      mov4: {kind: moving, sensor: motor1_vel, threshold: 2, range: [0, 1], unit: moving flag (joint > 2 deg/s)}
  accelerometer:
    description: HiTechnic accelerometer/tilt sensor on the arm (x along the arm, z up when horizontal)
    mjcf: ../modules/accelerometer.xml
    noise: {accel: 0.03}                # m/s^2 (~0.6 counts)
    labels:
      # acceleration: 200 counts per g (9.81 m/s^2 -> 200), 10-bit signed
      xa: {kind: linear, sensor: accel, index: 0, scale: 20.387, range: [-512, 511], unit: counts (200/g)}
      ya: {kind: linear, sensor: accel, index: 1, scale: 20.387, range: [-512, 511], unit: counts (200/g)}
      za: {kind: linear, sensor: accel, index: 2, scale: 20.387, range: [-512, 511], unit: counts (200/g)}
      # tilt: the 8 most significant bits of the same reading (raw >> 2), as the HiTechnic sensor
      xt: {kind: linear, sensor: accel, index: 0, scale: 5.0968, round: floor, range: [-128, 127], unit: tilt}
      yt: {kind: linear, sensor: accel, index: 1, scale: 5.0968, round: floor, range: [-128, 127], unit: tilt}
      zt: {kind: linear, sensor: accel, index: 2, scale: 5.0968, round: floor, range: [-128, 127], unit: tilt}
  motor2:
    description: NXT motor driving the arm's joint directly (labels speed5/mov5/strain5); actions A4 A5 A6
    mjcf: motor2-limitless.xml
    # 8-tooth on 40-tooth gear (5:1) to the arm's joint: 36 deg/s, 25.2 degrees per agent step, so the arm
    # goes from one stop to the other (62.8 degrees) in 2.5 steps; its stall torque there is 2.5 N m
    motor: {actuator: motor2, speed: 180, gear: 5}
    labels:
      speed5: {kind: speed, range: [0, 900], unit: deg/s speed setting}
      mov5: {kind: moving, sensor: motor2_vel, threshold: 2, range: [0, 1], unit: moving flag (joint > 2 deg/s)}
      # strain: |joint-limit torque| as % of the motor's stall torque at the joint (2.5 N m): 100 / 2.5 = 40
      strain5: {kind: linear, sensor: shoulder_limit, abs: true, scale: 40, range: [0, 100],
                unit: "% of the motor's stall torque pushed into a stop"}
  touch:
    description: NXT touch sensor on the arm's tip (raw A/D, 1023 released; 18 fully pressed at >= 0.3 N)
    mjcf: ../modules/touch.xml
    labels:
      ad1: {kind: linear, sensor: touch, scale: -3350, offset: 1023, clip: [18, 1023], range: [0, 1023],
            unit: raw A/D}
