# The habituated SOM novelty detector (paper §2.2 "Curiosity"; docs/agent.md).
_target_: curiotorch.curiosity.HabituatedSOM
_partial_: true               # the agent adds batch_size and dtype
name: hsom
shape: [6, 6]                 # SOM grid
lr: 0.25                      # SOM learning rate, (0, 1]
sigma: 1.0                    # neighbourhood width in grid cells (0: the winner alone)
tau: 14.3                     # habituation time constant
beta: 1.05                    # habituation recovery rate
n0: 1.0                       # initial synaptic efficacy
habituate_neighbours: false   # habituate the winner's grid neighbours too
