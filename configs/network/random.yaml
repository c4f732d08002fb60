# Uniform choice among the available actions; learns nothing (the floor of every comparison).
_target_: curiotorch.networks.uniform.RandomQ
_partial_: true
name: random
