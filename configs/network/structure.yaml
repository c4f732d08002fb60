# The paper's perceptron with shared weights and one residual per structure (paper §5.1's "hierarchical
# learning"; docs/agent.md, docs/experiments.md "Memory").
_target_: curiotorch.networks.structure.StructureQ
_partial_: true               # the agent adds batch_size and dtype
name: structure
share: 0.5                    # share of each update that goes to the shared weights, [0, 1] (1: the perceptron)
max_structures: 64            # structures kept per run (a step that would add one more stops with an error)
alpha: 0.5                    # Q learning rate, (0, 1]
gamma: 0.9                    # discount, [0, 1]
activation: linear            # g(in) of the Q output neurons: linear | sigmoid | tanh
derivative: stepwise          # g'(in): stepwise (paper) | analytic
tolerance: 1.0e-6             # |in_t - in_t-1| below this: analytic derivative instead of stepwise
