# Choices the paper leaves open (docs/fidelity.md "Sensitivity"): the event representation, the
# normalisation ranges, the SOM's size; on the gear-3 arm (envs/arm/variants/gear-3.yaml) with the
# paper's stated agent parameters. Run: python -m curiotorch.ablate ablate=fidelity-choices seed=1
description: open modelling choices on the gear-3 arm under the paper's agent
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.checkpoint_every=1000, env.nthread=0,
            env.catalogue=envs/arm/variants/gear-3.yaml]
variants:
  gear-3: []
  event-absolute: [agent.event=absolute]                                # E = |S(t) - S(t-1)|
  ranges-reach: [env.catalogue=envs/arm/variants/ranges-reach.yaml]     # ranges = what the arm reaches
  ranges-flags: [env.catalogue=envs/arm/variants/ranges-flags.yaml]     # diagnostic: a flag flip = 0.1
  som-2x2: ["novelty.shape=[2,2]"]
  som-3x3: ["novelty.shape=[3,3]"]
  som-10x10: ["novelty.shape=[10,10]"]
