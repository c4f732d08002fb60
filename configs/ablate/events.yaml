# How the event is represented (paper §5.1: "limit the number of event elements in a single event"), on the
# paper's arm and schedule with the paper's agent otherwise (docs/experiments.md "Events").
# Run: python -m curiotorch.ablate ablate=events seed=1   (tables: python -m curiotorch.analysis.control)
description: event representations (the perception part) on the paper's arm and schedule
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.trace=true, logging.checkpoint_every=2000, logging.robot_images=0,
            env.nthread=0]
variants:
  difference: [perception=difference]                        # E = S(t) - S(t-1) (the paper's)
  absolute: [perception=absolute]                            # |S(t) - S(t-1)|
  largest: [perception=largest]                              # only the largest change
  top2: [perception=topk, perception.k=2]                    # the two largest changes
  per-label: [perception=per_label]                          # one event per changed label, mean reward
