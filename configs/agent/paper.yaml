# Agent parameters of the paper (§2.2, DESIGN §2); passed to CuriousAgent(**params).
epsilon: 0.1                  # ε-greedy exploration
alpha: 0.5                    # Q learning rate
gamma: 0.9                    # discount
activation: linear            # g(in) of the Q output neurons: linear | sigmoid | tanh
derivative: stepwise          # g'(in): stepwise (paper) | analytic
tolerance: 1.0e-6             # |in_t - in_t-1| below this: analytic derivative instead of stepwise
som_shape: [6, 6]             # HSOM grid
som_lr: 0.25                  # SOM learning rate
som_sigma: 1.0                # SOM neighbourhood width
tau: 14.3                     # habituation time constant
beta: 1.05                    # habituation recovery rate
n0: 1.0                       # initial synaptic efficacy
habituate_neighbours: false   # habituate the winner's grid neighbours too
f_plus_max: 1                 # Wundt curve (Saunders 2001)
f_minus_max: 1
rho_plus: 10
rho_minus: 10
f_plus_min: 0.5
f_minus_min: 1.5
novelty_scale: 2              # novelty is doubled before the Wundt curve (peak at N = 0.5)
dtype: float32                # float32 | float64
backend: auto                 # auto (native if a C compiler is found, else torch) | torch | native
event: difference             # E = S(t) − S(t−1) (paper §2.2) | absolute: |S(t) − S(t−1)| (torch backend)
