tensorboard: true       # write TensorBoard events into the run folder
log_every: 100          # steps per collector batch: scalars are aggregated over it
checkpoint_every: 1000  # steps between checkpoints (0: only the final one)
keep_checkpoints: 2     # how many periodic checkpoints to keep
trace: true             # write trace.csv.gz (one row per step and robot)
trace_extra: [link_up]  # further observation keys as trace columns where the env has them (e.g. raw)
window: 200             # bifurcation diagram window in steps (paper §3.1)
robot_images: 16        # per-robot bifurcation images for the first N robots when B > 1
progress: true          # progress bar
video: []               # TensorBoard clips of the robot (docs/train.md "Videos"): [reconfigurations] and/or steps
video_clip: {before: 5, after: 25, frames: 2, fps: 8, size: [320, 240], robot: 0}  # steps around each, frames/step
