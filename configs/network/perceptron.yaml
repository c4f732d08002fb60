# The paper's growing perceptron Q-network (paper §2.2 "Learning"; docs/agent.md).
# Every key besides _target_, _partial_ and name is a parameter of the class.
_target_: curiotorch.learning.GrowingPerceptronQ
_partial_: true               # the agent adds batch_size and dtype
name: perceptron
alpha: 0.5                    # Q learning rate, (0, 1]
gamma: 0.9                    # discount, [0, 1]
activation: linear            # g(in) of the Q output neurons: linear | sigmoid | tanh
derivative: stepwise          # g'(in): stepwise (paper) | analytic
tolerance: 1.0e-6             # |in_t - in_t-1| below this: analytic derivative instead of stepwise
