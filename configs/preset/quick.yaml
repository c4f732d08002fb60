# `python -m curiotorch.ablate preset=quick`: a short try of a sweep (seeds=/steps= still override it).
seeds: 4
steps: 2000
