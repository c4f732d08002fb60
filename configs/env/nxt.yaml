# The real LEGO Mindstorms NXT over Bluetooth serial (e.g. env.port=/dev/rfcomm0 or COM5).
name: nxt
port: /dev/rfcomm0
