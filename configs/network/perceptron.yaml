# The paper's growing perceptron Q-network (one weight per label × action).
# Every key besides `name` is passed to CuriousAgent as an agent parameter.
name: perceptron
