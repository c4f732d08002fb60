# Paper §4.1: accelerometer at ≈2000 steps, second motor at ≈4000, touch sensor at ≈6000.
# `name` is a schedule under envs/ or a path to a schedule file (schedule.name=path/to/my.yaml).
name: paper
