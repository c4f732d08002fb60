# The k elements of S(t) − S(t−1) that changed most; the others zero (paper §5.1; docs/agent.md).
_target_: curiotorch.perception.TopKEvent
_partial_: true
name: topk
k: 2                          # elements kept per event, >= 1
