# The paper's reward: the Wundt curve of novelty (Saunders 2001; paper §2.2; docs/agent.md).
_target_: curiotorch.motivation.WundtMotivation
_partial_: true               # the agent adds dtype
name: wundt
f_plus_max: 1
f_minus_max: 1
rho_plus: 10
rho_minus: 10
f_plus_min: 0.5
f_minus_min: 1.5
novelty_scale: 2              # novelty is doubled before the Wundt curve (peak at N = 0.5)
