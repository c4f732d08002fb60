# What every composition of the agent shares (paper §2.2; docs/agent.md). The parts have their own groups:
# network/, novelty/, motivation/, policy/, perception/.
dtype: float32                # float32 | float64
backend: auto                 # auto (native for the paper's composition if a C compiler is found) | torch | native | compile
structure_memory: false       # kept per structure, back on a return (paper §5.1): false | true = network | novelty | both
structure_memory_init: current  # where a new structure starts: current (as the parts are) | nearest (known structure's)
max_labels: 4096              # growth bounds: a step that would exceed one stops with a clear error
max_actions: 1024
event: difference             # shorthand for perception=<name> when perception is left at difference
