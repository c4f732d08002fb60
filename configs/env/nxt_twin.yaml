# The NXT protocol against an emulated brick (digital twin of the arm): no hardware needed.
_target_: curiotorch.envs.nxt.twin.TwinEnv
name: nxt_twin
