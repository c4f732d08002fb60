"""Q-networks besides the paper's perceptron (curiotorch/learning.py), each a :class:`~curiotorch.learning.
QNetwork` selected by config (``network=mlp|dqn|tabular|random|structure``; docs/agent.md).

* :class:`~curiotorch.networks.mlp.GrowingMLPQ` — a growing multi-layer perceptron trained by autograd;
* :class:`~curiotorch.networks.dqn.DQN` — the MLP with a replay buffer and a target network;
* :class:`~curiotorch.networks.tabular.TabularQ` — a Q-table over discretised sensations;
* :class:`~curiotorch.networks.uniform.RandomQ` — no learning: uniform among the available actions;
* :class:`~curiotorch.networks.structure.StructureQ` — the perceptron with shared and per-structure weights.
"""
