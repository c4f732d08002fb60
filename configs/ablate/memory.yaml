# Structure memory and structure-aware learning (paper §5.1: "robots that change structure slowly, or
# return often to old structures, may benefit from a form of hierarchical learning"; docs/experiments.md
# "Memory"): the paper's perceptron, its snapshot restore (agent.structure_memory) and the structure-aware
# perceptron (network=structure), on the revisit schedule (one return, at 8000) and on the alternate one
# (the second motor in and out every 1000 steps over 20 000 steps: 18 returns). The memory keeps the network
# (agent.structure_memory=true), the novelty detector (novelty) or both; on the rotate schedule (five
# structures in turn over 20 000 steps) a new structure's nearest known one is not always the one just left,
# so agent.structure_memory_init=nearest is tried there (on revisit and alternate it is the one just left,
# and nearest gives the *-both numbers bit for bit).
# Run: python -m curiotorch.ablate ablate=memory seed=1   (tables: python -m curiotorch.analysis.memory)
description: structure memory and structure-aware learning on schedules that return to old structures
seeds: 32
steps: 10000
overrides: [logging=minimal, logging.trace=true, logging.checkpoint_every=2000, logging.robot_images=0,
            env.nthread=0]
variants:
  revisit: [schedule=revisit]
  revisit-memory: [schedule=revisit, agent.structure_memory=true]
  revisit-structure: [schedule=revisit, network=structure]
  alternate: [schedule=alternate, steps=20000]
  alternate-memory: [schedule=alternate, steps=20000, agent.structure_memory=true]
  alternate-structure: [schedule=alternate, steps=20000, network=structure]
  revisit-novelty: [schedule=revisit, agent.structure_memory=novelty]
  revisit-both: [schedule=revisit, agent.structure_memory=both]
  alternate-novelty: [schedule=alternate, steps=20000, agent.structure_memory=novelty]
  alternate-both: [schedule=alternate, steps=20000, agent.structure_memory=both]
  rotate: [schedule=rotate, steps=20000]
  rotate-memory: [schedule=rotate, steps=20000, agent.structure_memory=true]
  rotate-both: [schedule=rotate, steps=20000, agent.structure_memory=both]
  rotate-nearest: [schedule=rotate, steps=20000, agent.structure_memory=both, agent.structure_memory_init=nearest]
