# The real LEGO Mindstorms NXT over Bluetooth serial (e.g. env.port=/dev/rfcomm0 or COM5).
_target_: curiotorch.envs.nxt.env.NXTEnv
name: nxt
port: /dev/rfcomm0
schedule: null    # a real robot is reconfigured by hand: no schedule is passed
# Steps are paced to env.control_period (default: the simulated arm's 0.7 s; 0 = as fast as the link
# allows); every key of make_env("nxt", ...) is an env.<key> override (docs/nxt.md).
