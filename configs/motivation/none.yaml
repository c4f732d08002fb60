# No intrinsic reward: R = 0.
_target_: curiotorch.motivation.NoMotivation
_partial_: true
name: none
