# Raw novelty as reward: R = scale * N.
_target_: curiotorch.motivation.NoveltyMotivation
_partial_: true
name: novelty
scale: 1.0
