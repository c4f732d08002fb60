"""Analysis of runs: the modified bifurcation diagram and attention per configuration phase (paper §3.1)."""
