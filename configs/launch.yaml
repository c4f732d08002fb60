# Hydra's launcher for curiotorch jobs (`train -m`, `curiotorch.ablate`; curiotorch/launch.py).
# Pick another with hydra/launcher=<name>: joblib (default, local processes), basic (in this process),
# submitit_local, submitit_slurm, ray (with the `ray` extra); set its keys with hydra.launcher.<key>=<value>.
defaults:
  - override hydra/launcher: joblib
  - override hydra/job_logging: none
  - override hydra/hydra_logging: none
  - _self_

job: 0        # the job's index (the task function maps it back to its curiotorch overrides)
name: job     # the job's label (a run or variant name), for the launcher's logs

hydra:
  output_subdir: null   # no .hydra/ folders
  job:
    name: curiotorch
    chdir: false
  sweep:
    dir: runs           # set by curiotorch: the runs folder, or runs/ablate-<time>
    subdir: .           # the job writes its own run folder inside
