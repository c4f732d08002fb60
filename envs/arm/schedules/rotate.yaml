# Structure-memory ablation where a new structure is nearer to an older one than to the one just left
# (agent.structure_memory_init=nearest, docs/experiments.md "Memory"): five structures in turn, one change
# every 1000 steps over 20 000 steps (four rounds: five first arrivals, 15 returns).
#   A compass, motor 1, accelerometer    B = A + motor 2    C = A + touch (nearest known: A, not B)
#   D = A + motor 2 + touch (nearest: B, not C)    E = compass, motor 1, motor 2 (nearest: B, not D)
name: rotate
steps: 20000
schedule:
  - {step: 0, attach: compass}
  - {step: 0, attach: motor1}
  - {step: 0, attach: accelerometer}
  - {step: 1000, attach: motor2}
  - {step: 2000, detach: motor2}
  - {step: 2000, attach: touch}
  - {step: 3000, attach: motor2}
  - {step: 4000, detach: accelerometer}
  - {step: 4000, detach: touch}
  - {step: 5000, attach: accelerometer}
  - {step: 5000, detach: motor2}
  - {step: 6000, attach: motor2}
  - {step: 7000, detach: motor2}
  - {step: 7000, attach: touch}
  - {step: 8000, attach: motor2}
  - {step: 9000, detach: accelerometer}
  - {step: 9000, detach: touch}
  - {step: 10000, attach: accelerometer}
  - {step: 10000, detach: motor2}
  - {step: 11000, attach: motor2}
  - {step: 12000, detach: motor2}
  - {step: 12000, attach: touch}
  - {step: 13000, attach: motor2}
  - {step: 14000, detach: accelerometer}
  - {step: 14000, detach: touch}
  - {step: 15000, attach: accelerometer}
  - {step: 15000, detach: motor2}
  - {step: 16000, attach: motor2}
  - {step: 17000, detach: motor2}
  - {step: 17000, attach: touch}
  - {step: 18000, attach: motor2}
  - {step: 19000, detach: accelerometer}
  - {step: 19000, detach: touch}
