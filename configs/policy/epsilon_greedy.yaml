# ε-greedy among the available actions (paper §2.2 "Activation").
_target_: curiotorch.policy.EpsilonGreedy
_partial_: true
name: epsilon_greedy
epsilon: 0.1                  # exploration probability, [0, 1]
