# Every module of the catalogue from the start (the paper's final structure, Figure 5d); for benchmarks.
name: full
steps: 10000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 0, attach: accelerometer}
  - {step: 0, attach: motor2}
  - {step: 0, attach: touch}
