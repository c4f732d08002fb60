# Five structures in turn, one change every 1000 steps over 20 000 steps, so that a new structure's
# nearest known one is not always the one just left (agent.structure_memory_init=nearest; docs/experiments.md).
name: rotate
