"""Fault soak: the paper's agent on the emulated brick under every kind of injected fault (paper §2.1).

The paper's full robot (turntable and arm motors, compass, accelerometer, touch sensor declared present;
output port C empty, so it is probed throughout) is served by :class:`~curiotorch.envs.nxt.emulator.
BrickServer` with each fault kind — ``corrupt`` (a byte of the framed reply flipped), ``drop`` (no reply),
``stall`` (the reply delayed by ``stall_s``) and ``disconnect`` (TCP: connection closed; pty: the brick
silent for ``disconnect_s``) — injected at ``rate`` per telegram, and the curious agent steps it. Reported
per transport:

- faults injected, by kind;
- steps lost: steps that returned ``link_up = False`` (no reading, action not delivered);
- spurious reconfigurations: changes of the set of devices (the world never changes, so every change is
  spurious), and labels seen that the robot does not have;
- non-finite weights: parameter and buffer entries of the agent that are NaN or infinite at the end;
- read errors and implausible replies the device manager rejected, and the link's counters;
- whether closing the env got the brick's confirmation that the motors stopped (faults stay on at close).

    python -m curiotorch.nxt_soak [--steps 10000] [--rate 0.05] [--transport pty tcp]
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from dataclasses import asdict, dataclass, field

import torch

from curiotorch.agent import CuriousAgent
from curiotorch.envs.nxt.devices import load_yaml
from curiotorch.envs.nxt.emulator import FAULT_KINDS, BrickServer, EmulatedBrick, Faults
from curiotorch.envs.nxt.env import NXTEnv
from curiotorch.envs.nxt.link import MotorsNotStopped

EXPECTED_DEVICES = "motor1+motor2+compass+accel+touch"
EXPECTED_LABELS = {"speed4", "mov4", "speed5", "mov5", "degs", "xa", "ya", "za", "xt", "yt", "zt", "ad1"}


@dataclass
class SoakResult:
    transport: str
    steps: int
    rate: float
    seconds: float
    injected: dict[str, int]
    steps_lost: int
    spurious_reconfigurations: int
    phantom_labels: list[str]
    non_finite_weights: int
    read_errors: int
    implausible_replies: int
    no_action_steps: int
    link: dict[str, int] = field(default_factory=dict)
    motors_stopped: bool = True
    stop_error: str = ""

    @property
    def lost_share(self) -> float:
        return self.steps_lost / max(1, self.steps)

    def line(self) -> str:
        inj = " ".join(f"{k}={v}" for k, v in self.injected.items())
        return (f"{self.transport:>3}: {self.steps} steps in {self.seconds:6.1f} s, faults injected {inj} "
                f"(total {sum(self.injected.values())}); steps lost {self.steps_lost} "
                f"({100 * self.lost_share:.1f} %); "
                f"spurious reconfigurations {self.spurious_reconfigurations}; "
                f"phantom labels {len(self.phantom_labels)}; non-finite weights {self.non_finite_weights}; "
                f"read errors {self.read_errors} (implausible {self.implausible_replies}); "
                f"reconnects {self.link.get('reconnects', 0)} (within a step {self.link.get('resyncs', 0)}); "
                f"motors confirmed stopped at close: "
                f"{'yes' if self.motors_stopped else 'NO: ' + self.stop_error}")


def _non_finite(agent) -> int:
    sd = agent.state_dict()
    tensors = [v for v in sd.values() if isinstance(v, torch.Tensor)]
    tensors += [v for v in sd.get("network", {}).values() if isinstance(v, torch.Tensor)]
    return sum(int((~torch.isfinite(t)).sum()) for t in tensors if t.is_floating_point())


def soak(steps: int = 10_000, rate: float = 0.05, transport: str = "pty", seed: int = 0,
         timeout_s: float = 0.03, stall_s: float = 0.02, disconnect_s: float = 0.05,
         control_period: float = 0.0) -> SoakResult:
    """Run the soak on one transport and return its figures (see the module docstring)."""

    pm = copy.deepcopy(load_yaml("paper_robot"))
    pm["sensors"]["S1"]["detect"] = "declared"
    faults = Faults(rates=dict.fromkeys(FAULT_KINDS, rate), seed=seed, stall_s=stall_s,
                    disconnect_s=disconnect_s)
    agent = CuriousAgent(batch_size=1, seed=seed)
    lost = reconfigurations = no_action = 0
    seen: set[str] = set()
    with BrickServer(EmulatedBrick(), transport=transport, latency_s=0.0) as srv:
        with NXTEnv(port=srv.url, port_map=pm, timeout_s=timeout_s, backoff_s=0.02, backoff_max_s=0.5,
                    down_step_s=0.1, control_period=control_period, seed=seed) as env:
            td = env.reset()
            srv.faults = faults  # a clean start; faults from the first step on
            devices = env.configuration_name
            t0 = time.perf_counter()
            for _ in range(steps):
                out = agent.step(td["sensation"], td["present"], env.slot_labels, td["action_mask"],
                                 env.action_names)
                if int(out.action) < 0 and bool(td["action_mask"].any()):
                    no_action += 1
                td = env.step(td.set("action", out.action))["next"]
                if not bool(td["link_up"].all()):
                    lost += 1
                    continue
                seen.update(lab for lab, p in zip(env.slot_labels, td["present"][0].tolist(), strict=True)
                            if p and lab)
                if env.configuration_name != devices:
                    reconfigurations += 1
                    devices = env.configuration_name
            seconds = time.perf_counter() - t0
            read_errors, implausible = env.devices.read_errors, env.devices.implausible
            stop_error = ""
            try:  # the faults stay on: the stop must get through them
                env.close()
            except MotorsNotStopped as e:
                stop_error = str(e)
            link = env.link.stats.as_dict()
        injected = dict(srv.injected)
    return SoakResult(transport, steps, rate, seconds, injected, lost, reconfigurations,
                      sorted(seen - EXPECTED_LABELS), _non_finite(agent), read_errors, implausible, no_action,
                      link, not stop_error, stop_error)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--rate", type=float, default=0.05, help="probability per telegram of each fault kind")
    ap.add_argument("--transport", nargs="+", choices=["pty", "tcp"], default=["pty", "tcp"])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timeout-ms", type=float, default=30.0, help="the link's time-out per request")
    ap.add_argument("--stall-ms", type=float, default=20.0, help="delay of a stalled reply")
    ap.add_argument("--disconnect-ms", type=float, default=50.0, help="pty: how long the brick is silent")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON lines")
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    print(f"fault soak: emulated paper robot, {a.steps} steps, {100 * a.rate:g} % of telegrams per fault "
          f"kind ({', '.join(FAULT_KINDS)}), time-out {a.timeout_ms:g} ms, stall {a.stall_ms:g} ms, "
          f"pty silence {a.disconnect_ms:g} ms", flush=True)
    failed = False
    for transport in a.transport:
        r = soak(a.steps, a.rate, transport, a.seed, a.timeout_ms / 1000, a.stall_ms / 1000,
                 a.disconnect_ms / 1000)
        print(json.dumps(asdict(r)) if a.json else r.line(), flush=True)
        failed |= (r.spurious_reconfigurations > 0 or r.phantom_labels != [] or r.non_finite_weights > 0
                   or r.lost_share > 0.10 or not r.motors_stopped)
    print("targets (0 spurious, 0 non-finite, <= 10 % lost, motors confirmed stopped): "
          + ("MISSED" if failed else "met"))
    raise SystemExit(1 if failed else 0)


if __name__ == "__main__":
    main()
