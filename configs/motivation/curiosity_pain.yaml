# Curiosity - pain: the paper's Wundt reward plus pain at structural limits (paper §2.2, §5.1; docs/agent.md
# "Pain" and "Sums of motivations"). Each term is a motivation part with its own keys:
#   python -m curiotorch.train motivation=curiosity_pain motivation.terms.pain.weight=0.25 \
#       env.catalogue=envs/arm/variants/limitless.yaml
_target_: curiotorch.motivation.SumMotivation
_partial_: true               # the agent adds batch_size and dtype, and passes them to every term
name: curiosity_pain
terms:
  curiosity:
    name: wundt               # every key of configs/motivation/wundt.yaml may be set here
  pain:
    name: pain
    weight: 1.0
    shape: linear
