# E(t) = |S(t) − S(t−1)|: how much each label changed, not in which direction (docs/agent.md).
_target_: curiotorch.perception.AbsoluteEvent
_partial_: true
name: absolute
