# The default ablation (`python -m curiotorch.ablate`): every network type with the paper's motivation,
# every motivation with the paper's network, and the structure memory on and off on the revisit schedule.
# A variant is a list of train overrides; `overrides` apply to every variant first (docs/ablate.md).
description: network types, motivations and structure memory against the paper's agent
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, logging.robot_images=0, env.nthread=0]
variants:
  paper: [network=perceptron, motivation=wundt]
  mlp: [network=mlp, motivation=wundt]
  dqn: [network=dqn, motivation=wundt]
  tabular: [network=tabular, motivation=wundt]
  random: [network=random, motivation=wundt]
  novelty: [network=perceptron, motivation=novelty]
  no-motivation: [network=perceptron, motivation=none]
  progress: [network=perceptron, motivation=progress]
  revisit: [schedule=revisit, agent.structure_memory=false]
  revisit-memory: [schedule=revisit, agent.structure_memory=true]
