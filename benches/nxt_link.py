"""Control rate and round trips per step of the NXT env for the paper's full robot (issue 5, item 8).

The robot: turntable motor (A), arm motor (B), HiTechnic compass (S2), HiTechnic accelerometer (S3) and
touch sensor (S1, declared present), against the emulated brick at a Bluetooth-like reply latency
(default 30 ms). Baseline, measured in the same run over the same link: a naive client that sends every
command with a reply and reads each digital sensor with the textbook LSWRITE / LSGETSTATUS / LSREAD
sequence. Target: >= 4 Hz (the paper's robot ran at about 1.4 Hz).

    PYTHONPATH=. python benches/nxt_link.py [--steps 60] [--latency-ms 30] [--transport pty|tcp]
"""

from __future__ import annotations

import argparse
import copy
import time

import torch

from curiotorch import make_env
from curiotorch.envs.nxt import lcp
from curiotorch.envs.nxt.devices import load_yaml
from curiotorch.envs.nxt.emulator import BrickServer
from curiotorch.envs.nxt.link import Link


def bench_env(url: str, steps: int) -> tuple[float, float, float, int]:
    pm = copy.deepcopy(load_yaml("paper_robot"))
    pm["sensors"]["S1"]["detect"] = "declared"
    with make_env("nxt", port=url, port_map=pm, timeout_s=0.5, control_period=0) as env:  # link capacity
        td = env.reset()
        n_present = int(td["present"].sum())
        g = torch.Generator().manual_seed(0)
        rt0, sent0 = env.link.stats.round_trips, env.link.stats.sent
        t0 = time.perf_counter()
        for _ in range(steps):
            avail = td["action_mask"][0].nonzero().flatten()
            a = avail[torch.randint(len(avail), (1,), generator=g)]
            td = env.step(td.set("action", a))["next"]
        dt = time.perf_counter() - t0
        return (steps / dt, (env.link.stats.round_trips - rt0) / steps, (env.link.stats.sent - sent0) / steps,
                n_present)


def bench_naive(url: str, steps: int) -> tuple[float, float]:
    """Every command with a reply; each I2C read as LSWRITE, LSGETSTATUS until ready, LSREAD."""
    link = Link(url, timeout_s=0.5).open()
    link.request(lcp.set_input_mode(0, lcp.TYPE_SWITCH, lcp.MODE_RAW, reply=True))
    for p in (1, 2):
        link.request(lcp.set_input_mode(p, lcp.TYPE_LOWSPEED_9V, lcp.MODE_RAW, reply=True))
    time.sleep(0.05)
    rt0 = link.stats.round_trips
    t0 = time.perf_counter()
    for k in range(steps):
        link.request(lcp.set_output_state(k % 2, 18 if k % 4 < 2 else -18, reply=True))
        for m in (0, 1):
            link.request(lcp.get_output_state(m))
        link.request(lcp.get_input_values(0))
        for port, reg, n in ((1, 0x44, 2), (2, 0x42, 6)):
            link.request(lcp.ls_write(port, bytes([lcp.I2C_ADDRESS, reg]), n, reply=True))
            while link.request(lcp.ls_get_status(port)).bytes_ready < n:
                pass
            link.request(lcp.ls_read(port))
    dt = time.perf_counter() - t0
    rts = (link.stats.round_trips - rt0) / steps
    link.request(lcp.set_output_state(lcp.OUT_ALL, 0, 0, lcp.REG_IDLE, 0, lcp.RUN_IDLE, 0, reply=True))
    link.close()
    return steps / dt, rts


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--latency-ms", type=float, default=30.0)
    ap.add_argument("--transport", choices=["pty", "tcp"], default="pty")
    a = ap.parse_args()
    torch.set_num_threads(1)
    with BrickServer(transport=a.transport, latency_s=a.latency_ms / 1000) as srv:
        hz, rts, sent, n_present = bench_env(srv.url, a.steps)
        base_hz, base_rts = bench_naive(srv.url, a.steps)
    print(f"emulated brick over {a.transport}, reply latency {a.latency_ms:g} ms, {a.steps} steps, "
          f"{n_present} labels present (2 motors, compass, accelerometer, touch)")
    print(f"  curiotorch NXT env : {hz:6.2f} Hz  {rts:5.2f} round trips/step  {sent:5.2f} no-reply/step")
    print(f"  naive client       : {base_hz:6.2f} Hz  {base_rts:5.2f} round trips/step")
    print(f"  ratio env/naive    : {hz / base_hz:6.2f}x rate, {rts / base_rts:5.2f}x round trips")
    print(f"  vs target 4 Hz     : {hz / 4:6.2f}x   vs paper's 1.4 Hz: {hz / 1.4:5.2f}x")


if __name__ == "__main__":
    main()
