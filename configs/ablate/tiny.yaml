# A two-variant sweep for tests and smoke checks (seconds, not minutes).
description: two variants, few robots, few steps
seeds: 2
steps: 300
overrides: [logging=minimal, logging.checkpoint_every=100, env.nthread=0]
variants:
  paper: []
  greedy: [policy.epsilon=0.0]
