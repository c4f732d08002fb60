# The paper's agent against its own options and schedules: exploration, the output activation, habituating
# the winner's neighbours, and the schedules (`python -m curiotorch.ablate ablate=options`).
description: the paper's agent against its own options and schedules
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, logging.robot_images=0, env.nthread=0]
variants:
  paper: [network=perceptron]
  greedy: [policy.epsilon=0.0]
  epsilon-0.3: [policy.epsilon=0.3]
  sigmoid: [network.activation=sigmoid]
  neighbours: [novelty.habituate_neighbours=true]
  revisit: [schedule=revisit]
  subtractive: [schedule=subtractive]
