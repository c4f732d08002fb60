# Paper §4.1: accelerometer at ≈2000 steps, second motor at ≈4000, touch sensor at ≈6000.
# `name` is a schedule of the env's schedules folder (envs/arm/schedules/) or a path to a schedule file.
# schedule=<name> selects any of them (schedule=full, schedule=path/to/my.yaml): the same as schedule.name=.
name: paper
