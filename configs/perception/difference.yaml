# The paper's event: E(t) = S(t) − S(t−1) over the labels present in both (paper §2.2; docs/agent.md).
_target_: curiotorch.perception.Perception
_partial_: true               # the agent adds batch_size and dtype
name: difference
