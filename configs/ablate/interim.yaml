# What today's agent offers (no network types or motivations besides the paper's yet): exploration,
# the output activation and derivative, habituating the winner's neighbours, and the schedules.
description: the paper's agent against its own options and schedules
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, logging.robot_images=0, env.nthread=0]
variants:
  paper: [network=perceptron]
  greedy: [agent.epsilon=0.0]
  epsilon-0.3: [agent.epsilon=0.3]
  sigmoid: [agent.activation=sigmoid]
  neighbours: [agent.habituate_neighbours=true]
  revisit: [schedule=revisit]
  subtractive: [schedule=subtractive]
