# Pain alone: R = -weight * f(strain), the strain labels' largest normalised value (paper §5.1;
# docs/agent.md "Pain"). Only the limitless arm (env.catalogue=envs/arm/variants/limitless.yaml) has one.
_target_: curiotorch.motivation.PainMotivation
_partial_: true               # the agent adds dtype
name: pain
weight: 1.0                   # w: a motor stalled with its full torque in a stop costs the Wundt curve's peak
shape: linear                 # f: linear | square | hinge (max(0, x - threshold) / (1 - threshold))
threshold: 0.1                # theta of the hinge shape
labels: [strain]              # label name prefixes that are strains (strainN: motor N)
