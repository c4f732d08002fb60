"""Faults that are not detaches: a part breaks while it stays plugged in (paper §5.2 "fault tolerant robots").

A schedule entry ``{step, fault: <module>, kind: <kind>, ...}`` breaks a module of the catalogue for all
robots or for the robots listed in ``robots``; ``{step, repair: <module>}`` mends it (the same robots, or
all). The module's labels and actions stay present; only the physics or the reading changes:

- a **motor** (a module with ``motor:``) is ``weakened`` (its torque limit times ``fraction``, default 0.5),
  ``stalled`` (jammed: it holds where it is whatever it is commanded), ``dead`` (no torque: the joint is
  left to its friction and gravity) or ``reversed`` (forward turns it backward and backward forward);
- a **sensor** (a module without a motor: every label of it) is ``stuck`` (it keeps reading what it read
  when it broke), ``drifting`` (its reading drifts by ``rate`` × the label's declared span per step,
  default 0.0005: a full span in 2000 steps), ``noisy`` (Gaussian noise of ``std`` × the declared span,
  default 0.05) or ``dead`` (it reads a constant: ``level`` of the way up its declared range, default 0).

A sensor fault's reading is rounded as the label is and kept in its clip range (a heading wraps around),
so a broken sensor still reads values the device could give. Faults are part of the env's state
(``state_dict``: the faults, when they started, a stuck sensor's held values, the noise counter) and a
robot's configuration index changes with its faults (its name gets `` [motor2 weakened 0.5]``), so faults
show in the trace, the TensorBoard texts and the bifurcation diagram as reconfigurations do. docs/arm.md
"Faults".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from curiotorch.envs.catalogue import Catalogue, LabelSpec
from curiotorch.envs.noise import NoiseStream

__all__ = ["FAULT_KEYS", "MOTOR_FAULTS", "SENSOR_FAULTS", "Fault", "SensorFaults", "parse_fault"]

MOTOR_FAULTS = ("weakened", "stalled", "dead", "reversed")
SENSOR_FAULTS = ("stuck", "drifting", "noisy", "dead")
#: keys a fault entry may have besides ``step`` and ``fault``
FAULT_KEYS = ("kind", "fraction", "rate", "std", "level", "robots")
_DEFAULTS = {"fraction": 0.5, "rate": 0.0005, "std": 0.05, "level": 0.0}
_PARAM = {"weakened": "fraction", "drifting": "rate", "noisy": "std"}  # the parameter a kind is named with


@dataclass(frozen=True)
class Fault:
    """One broken part: ``module`` broken as ``kind`` (module docstring) for ``robots`` (None: all)."""

    module: str
    kind: str
    fraction: float = 0.5
    rate: float = 0.0005
    std: float = 0.05
    level: float = 0.0
    robots: tuple[int, ...] | None = None

    def hits(self, b: int) -> bool:
        """Whether robot ``b`` has this fault."""
        return self.robots is None or b in self.robots

    def describe(self) -> str:
        """``motor2 weakened 0.5``, ``compass stuck``: the configuration name's suffix."""
        p = _PARAM.get(self.kind)
        return f"{self.module} {self.kind}" + (f" {getattr(self, p):g}" if p else "")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["robots"] = None if self.robots is None else list(self.robots)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Fault:
        robots = d.get("robots")
        return cls(**{**d, "robots": None if robots is None else tuple(int(r) for r in robots)})


def parse_fault(entry: dict[str, Any], catalogue: Catalogue) -> tuple[Fault | None, str | None]:
    """A schedule entry's fault: ``(fault, None)``, or ``(None, why not)``."""
    module = entry["fault"]
    spec = catalogue.modules.get(module)
    if spec is None:
        return None, f"unknown module {module!r}; catalogue {catalogue.path} has {list(catalogue.modules)}"
    is_motor = spec.motor is not None
    kinds = MOTOR_FAULTS if is_motor else SENSOR_FAULTS
    kind = entry.get("kind")
    if kind not in kinds:
        what = "motor" if is_motor else "sensor"
        return None, f"kind={kind!r}: a {what} module's faults are {', '.join(kinds)}"
    values: dict[str, Any] = {}
    for key, (lo, hi) in {"fraction": (0.0, 1.0), "rate": (-1.0, 1.0), "std": (0.0, 1.0),
                          "level": (0.0, 1.0)}.items():
        if key not in entry:
            continue
        v = entry[key]
        if _PARAM.get(kind) != key and not (key == "level" and kind == "dead" and not is_motor):
            return None, f"{key} is not a parameter of a {kind!r} fault"
        if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
            return None, f"{key}={v!r}: expected a number in [{lo:g}, {hi:g}]"
        values[key] = float(v)
    robots, problem = _robots(entry)
    if problem:
        return None, problem
    return Fault(module=module, kind=kind, robots=robots, **{**_DEFAULTS, **values}), None


def _robots(entry: dict[str, Any]) -> tuple[tuple[int, ...] | None, str | None]:
    """An entry's ``robots: [...]`` as sorted unique indices (None: every robot), or the problem with it."""
    robots = entry.get("robots")
    if robots is None:
        return None, None
    if (not isinstance(robots, list) or not robots
            or not all(isinstance(r, int) and not isinstance(r, bool) and r >= 0 for r in robots)):
        return None, f"robots={robots!r}: expected a list of robot indices (0, 1, ...)"
    return tuple(sorted(set(robots))), None


def repair_of(entry: dict[str, Any]) -> tuple[Fault | None, str | None]:
    """A repair entry ``{step, repair: module, robots: [...]}`` as a pseudo-fault of kind ``repair``."""
    robots, problem = _robots(entry)
    if problem:
        return None, problem
    return Fault(module=entry["repair"], kind="repair", robots=robots), None


def is_motor_fault(fault: Fault, catalogue: Catalogue) -> bool:
    return catalogue.modules[fault.module].motor is not None


def motor_arrays(
    faults: list[Fault], catalogue: Catalogue, motors: tuple[str, ...], batch: int
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per robot and motor ``[B, motors]``: the command gain (−1 reversed, 0 stalled, else 1) and the torque
    scale (``fraction`` weakened, 0 dead, else 1); None where every entry is 1 (no such fault)."""
    gain, force = np.ones((batch, len(motors))), np.ones((batch, len(motors)))
    for f in faults:
        if not is_motor_fault(f, catalogue):
            continue
        k = motors.index(f.module)
        rows = slice(None) if f.robots is None else [r for r in f.robots if r < batch]
        if f.kind == "reversed":
            gain[rows, k] *= -1.0
        elif f.kind == "stalled":
            gain[rows, k] = 0.0
        elif f.kind == "weakened":
            force[rows, k] *= f.fraction
        else:  # dead
            force[rows, k] = 0.0
    return (None if (gain == 1).all() else gain), (None if (force == 1).all() else force)


class SensorFaults:
    """Applies the active sensor faults to B robots' raw read-out ``[B, C]`` (module docstring).

    Args:
        catalogue: the robot's catalogue (labels' declared ranges, clip ranges and rounding).
        slot_labels: the label of every slot (catalogue order).
        seeds: robot b's seed; a noisy sensor's normals are a stream of their own (seed ``seed + b`` offset
            by ``NOISE_OFFSET``), so a fault changes no other sensor's noise.
    """

    NOISE_OFFSET = 0x5E45F417

    def __init__(self, catalogue: Catalogue, slot_labels: tuple[str, ...], seeds: list[int]) -> None:
        self.labels = {lab.name: (mod, lab) for mod, m in catalogue.modules.items() for lab in m.labels}
        self.slot_labels = slot_labels
        self.C = len(slot_labels)
        self.noise = NoiseStream([s + self.NOISE_OFFSET for s in seeds])
        self._slots: dict[str, np.ndarray] = {}
        spec = [self.labels[n][1] for n in slot_labels]
        self.lo = np.array([s.range[0] for s in spec])
        self.span = np.array([s.range[1] - s.range[0] for s in spec])
        self.clip_lo = np.array([(s.clip or s.range)[0] for s in spec])
        self.clip_hi = np.array([(s.clip or s.range)[1] for s in spec])
        self.rounded = np.array([_rounds(s) for s in spec])
        self.heading = np.array([s.kind == "heading" for s in spec])

    def slots(self, module: str) -> np.ndarray:
        """Slots of ``module``'s labels."""
        s = self._slots.get(module)
        if s is None:
            mods = [self.labels[n][0] for n in self.slot_labels]
            s = self._slots[module] = np.array([i for i, m in enumerate(mods) if m == module], dtype=np.int64)
        return s

    def apply(self, active: list[list], raw: np.ndarray, step: int) -> np.ndarray:
        """The faulted ``raw`` (float64 ``[B, C]``) and, in place, each stuck fault's held values.

        ``active`` holds ``[fault, since, held]`` per sensor fault in order of onset; returns the bool mask
        ``[B, C]`` of the values a fault set."""
        B = raw.shape[0]
        hit = np.zeros((B, self.C), dtype=bool)
        z = self.noise.normal(self.C) if any(a[0].kind == "noisy" for a in active) else None
        for item in active:
            f, since = item[0], item[1]
            cols = self.slots(f.module)
            rows = np.arange(B) if f.robots is None else np.array([r for r in f.robots if r < B], np.int64)
            if rows.size == 0 or cols.size == 0:
                continue
            ix = np.ix_(rows, cols)
            v = raw[ix]
            if f.kind == "stuck":
                if item[2] is None:  # it breaks holding what it reads now
                    item[2] = raw.copy()
                v = item[2][ix]
            elif f.kind == "dead":
                v = np.broadcast_to(self.lo[cols] + f.level * self.span[cols], v.shape)
            elif f.kind == "drifting":
                v = v + f.rate * self.span[cols] * (step - since)
            else:  # noisy
                v = v + f.std * self.span[cols] * z[ix]
            raw[ix] = self._legal(v, cols)
            hit[ix] = True
        return hit

    def _legal(self, v: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Rounded as the label is, wrapped (heading) or clipped to its clip range."""
        v = np.where(self.rounded[cols], np.floor(v + 0.5), v)
        n = self.span[cols] + 1.0
        wrapped = np.remainder(v, n)
        clipped = np.clip(v, self.clip_lo[cols], self.clip_hi[cols])
        return np.where(self.heading[cols], wrapped, clipped)


def _rounds(lab: LabelSpec) -> bool:
    return lab.kind == "heading" or (lab.kind == "linear" and lab.round != "none") or lab.kind == "moving"
