# Q-table over discretised sensations (table-based motivated RL; docs/agent.md).
_target_: curiotorch.networks.tabular.TabularQ
_partial_: true               # the agent adds batch_size and dtype
name: tabular
alpha: 0.5                    # Q learning rate, (0, 1]
gamma: 0.9                    # discount, [0, 1]
bins: 4                       # bins per normalised label value in [0, 1]
max_states: 4096              # table rows per robot; at the bound the least recently visited row is reused
