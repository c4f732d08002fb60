# Learning progress: the decrease of the SOM's recent quantisation error (docs/agent.md).
_target_: curiotorch.motivation.ProgressMotivation
_partial_: true               # the agent adds batch_size and dtype
name: progress
fast: 0.2                     # rate of the recent average of the error, (0, 1]
slow: 0.02                    # rate of the longer-run average, below fast
scale: 10.0                   # R = scale * (slow average - recent average)
