# Only the element of S(t) − S(t−1) that changed most; the others zero (paper §5.1; docs/agent.md).
_target_: curiotorch.perception.LargestEvent
_partial_: true
name: largest
