# The real LEGO Mindstorms NXT over Bluetooth serial (e.g. env.port=/dev/rfcomm0 or COM5).
name: nxt
port: /dev/rfcomm0
schedule: null    # a real robot is reconfigured by hand: no schedule is passed
