# For sweeps and benchmarks: no TensorBoard, no trace, no progress bar; metrics.json and images only.
tensorboard: false
log_every: 500
checkpoint_every: 0
keep_checkpoints: 1
trace: false
trace_extra: [link_up]
window: 200
robot_images: 4
progress: false
video: []               # TensorBoard clips of the robot (docs/train.md "Videos"): [reconfigurations] and/or steps
video_clip: {before: 5, after: 25, frames: 2, fps: 8, size: [320, 240], robot: 0}  # steps around each, frames/step
