# The MLP with a replay buffer and a target network (docs/agent.md).
_target_: curiotorch.networks.dqn.DQN
_partial_: true               # the agent adds batch_size, dtype and seeds
name: dqn
hidden: [16]
activation: tanh
optimizer: sgd
lr: 0.05
gamma: 0.9
init_scale: 1.0
capacity: 1000                # transitions kept per robot
minibatch: 8                  # transitions replayed per robot and step
target_every: 50              # steps between copies of the online network into the target network
max_labels: 32                # stored rows are padded to this many labels ...
max_actions: 16               # ... and actions, so that transitions from before a growth stay usable
