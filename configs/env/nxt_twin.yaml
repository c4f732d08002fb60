# The NXT protocol against an emulated brick (digital twin of the arm): no hardware needed.
name: nxt_twin
