# A growing multi-layer perceptron trained online by autograd (docs/agent.md).
_target_: curiotorch.networks.mlp.GrowingMLPQ
_partial_: true               # the agent adds batch_size, dtype and seeds
name: mlp
hidden: [16]                  # hidden layer widths (fixed; inputs and outputs grow)
activation: tanh              # hidden activation: tanh | relu | sigmoid
optimizer: sgd                # torch.optim optimiser: sgd | adam
lr: 0.05                      # optimiser learning rate
gamma: 0.9                    # discount, [0, 1]
init_scale: 1.0               # hidden weights and biases start uniform in ±init_scale/sqrt(fan_in)
