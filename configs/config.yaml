# curiotorch experiment config (Hydra). `python -m curiotorch.train key=value ...`
# Groups: env, schedule, agent, network, novelty, motivation, policy, perception, logging (one file per choice
# in configs/<group>/; the agent is composed of the network, novelty, motivation, policy and perception parts).
defaults:
  - env: arm
  - schedule: paper
  - agent: paper
  - network: perceptron
  - novelty: hsom
  - motivation: wundt
  - policy: epsilon_greedy
  - perception: difference
  - logging: default
  - _self_

steps: null         # agent steps per robot; null: the schedule's own `steps` (the paper's: 10 000)
seed: 0             # robot b gets seed + b (agent and env)
batch_size: 1       # B independent robots stepped together
name: null          # run folder name under runs_dir; null = <time>-<env>-<network>-s<seed>
runs_dir: runs      # where run folders go
resume: null        # path of a run folder to continue from its last checkpoint
restart: false      # with resume=: may go back to step 0 when no newer checkpoint can be used (docs/train.md)

# Hydra writes nothing of its own: only runs/<name>/ is written.
hydra:
  output_subdir: null
  job:
    chdir: false
  run:
    dir: .
