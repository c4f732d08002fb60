# Pain at structural limits (paper §5.1; docs/experiments.md "Pain"): the paper's crank arm, which cannot
# strain itself, and the limitless arm (envs/arm/variants/limitless.yaml), whose arm motor drives the arm
# against hard stops and senses the torque it pushes into them (strain5); each with curiosity alone (the
# paper's Wundt motivation) and with curiosity - pain (configs/motivation/curiosity_pain.yaml), pain's
# weight swept. Full traces (the strain metrics read the strain label from them), no TensorBoard.
# Run: python -m curiotorch.ablate ablate=pain
description: curiosity alone against curiosity - pain, on the crank arm and on the limitless arm
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.trace=true, logging.checkpoint_every=1000, env.nthread=0]
variants:
  limitless-curiosity: [env.catalogue=envs/arm/variants/limitless.yaml]     # the arm can strain itself
  limitless-pain-1: [env.catalogue=envs/arm/variants/limitless.yaml, motivation=curiosity_pain]
  limitless-pain-0.25: [env.catalogue=envs/arm/variants/limitless.yaml, motivation=curiosity_pain,
                        motivation.terms.pain.weight=0.25]
  limitless-pain-4: [env.catalogue=envs/arm/variants/limitless.yaml, motivation=curiosity_pain,
                     motivation.terms.pain.weight=4]
  crank-curiosity: []                                                       # the paper's experiment
  crank-pain-1: [motivation=curiosity_pain]                                 # no strain label: pain is 0
