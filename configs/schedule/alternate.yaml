# Two structures in turn: the second motor added and removed every 1000 steps over 20 000 steps.
name: alternate
