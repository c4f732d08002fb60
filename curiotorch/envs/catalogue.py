"""A robot's module catalogue: the fixed structure, and the modules that can be attached (paper §4.1).

The catalogue is a YAML file (``envs/arm/catalogue.yaml``). Each module names its MJCF fragment, its
sensation labels (with their declared ranges and units, docs/arm.md) and, for a motor, its actuator, speed
setting and actions. How a label's value is read from MuJoCo's sensors is one of a few *kinds*:

- ``heading``: compass heading clockwise from north (+y) of a ``framexaxis`` sensor, in counts of
  360 / n degrees for a declared range [0, n − 1]: [0, 359] is the HiTechnic compass's 1° heading, [0, 179]
  its heading/2 register (2° counts);
- ``linear``: ``scale * sensor[index] + offset`` (``abs: true``: ``scale * |sensor[index]| + offset``), then
  rounded (``round: nearest | floor | none``) and clipped to ``clip`` (default: the declared range) —
  accelerometer counts, tilt, touch A/D, and strain (a ``jointlimitfrc`` sensor's magnitude, docs/arm.md);
- ``moving``: 1 when the motor's measured speed (a ``jointvel`` sensor, rad/s) exceeds ``threshold`` deg/s;
- ``speed``: the motor's speed setting (leJOS ``setSpeed``, deg/s of the motor shaft).

A motor (``motor: {actuator, speed, gear}``) drives its joint at ``speed / gear`` deg/s forward or backward
(``gear``: the ratio of the gear train between the motor shaft and the joint).

Sensor noise is declared per MuJoCo sensor (``noise: {sensor: std}`` in sensor units) so that every label
read from one sensor sees the same noisy value. Bad entries raise :class:`RobotDescriptionError` naming the
file, the entry and why.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from curiotorch.envs.mjcf import RobotDescriptionError
from curiotorch.yamlerror import problem, where

__all__ = ["Catalogue", "LabelSpec", "ModuleSpec", "MotorSpec", "load_catalogue"]

LABEL_KINDS = ("heading", "linear", "moving", "speed")
ROUNDINGS = ("nearest", "floor", "none")


@dataclass(frozen=True)
class LabelSpec:
    """One sensation label of a module, and how to read it from MuJoCo's sensordata."""

    name: str
    kind: str
    range: tuple[float, float]
    unit: str = ""
    sensor: str | None = None
    index: int = 0
    scale: float = 1.0
    offset: float = 0.0
    round: str = "nearest"
    clip: tuple[float, float] | None = None
    threshold: float = 0.0
    abs: bool = False  # linear: the magnitude of the sensor value (a limit force's sign is its side)


@dataclass(frozen=True)
class MotorSpec:
    """A motor: the MuJoCo actuator it drives (a velocity servo, ctrl in rad/s) and its speed setting."""

    actuator: str
    speed: float  # deg/s of the motor shaft, leJOS setSpeed
    gear: float = 1.0  # gear ratio motor shaft : driven joint (the joint turns at speed / gear)
    actions: tuple[str, ...] = ("forward", "backward", "stop")


@dataclass(frozen=True)
class ModuleSpec:
    name: str
    mjcf: Path
    labels: tuple[LabelSpec, ...]
    motor: MotorSpec | None = None
    noise: dict[str, float] = field(default_factory=dict)
    description: str = ""


@dataclass(frozen=True)
class Catalogue:
    """The robot: base MJCF, physics settings, and the modules in catalogue order."""

    path: Path
    robot: Path
    modules: dict[str, ModuleSpec]
    timestep: float
    control_period: float

    @property
    def labels(self) -> list[LabelSpec]:
        return [lab for mod in self.modules.values() for lab in mod.labels]

    def label_ranges(self) -> dict[str, tuple[float, float]]:
        """Declared range of every label of the catalogue (raw units)."""
        return {lab.name: lab.range for lab in self.labels}

    def module(self, name: str, where: str = "module") -> ModuleSpec:
        try:
            return self.modules[name]
        except KeyError:
            raise ValueError(
                f"{where}: unknown module {name!r}; catalogue {self.path} has {list(self.modules)}"
            ) from None


def _pair(file: Path, entry: str, value: Any, what: str) -> tuple[float, float]:
    if (
        not isinstance(value, (list, tuple))
        or len(value) != 2
        or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        raise RobotDescriptionError(file, entry, f"{what} must be two numbers [low, high], got {value!r}")
    lo, hi = float(value[0]), float(value[1])
    if not lo < hi:
        raise RobotDescriptionError(file, entry, f"{what} must have low < high, got {value!r}")
    return lo, hi


def _number(file: Path, entry: str, value: Any, what: str) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise RobotDescriptionError(file, entry, f"{what} must be a number, got {value!r}")
    return float(value)


_LABEL_KEYS = {
    "kind", "range", "unit", "sensor", "index", "scale", "offset", "round", "clip", "threshold", "abs"
}


def _label(file: Path, entry: str, name: str, raw: Any, has_motor: bool) -> LabelSpec:
    if not isinstance(raw, dict):
        raise RobotDescriptionError(file, entry, f"a label must be a mapping, got {raw!r}")
    unknown = set(raw) - _LABEL_KEYS
    if unknown:
        raise RobotDescriptionError(
            file, entry, f"unknown keys {sorted(unknown)}; valid: {sorted(_LABEL_KEYS)}"
        )
    kind = raw.get("kind")
    if kind not in LABEL_KINDS:
        raise RobotDescriptionError(file, entry, f"kind must be one of {list(LABEL_KINDS)}, got {kind!r}")
    if "range" not in raw:
        raise RobotDescriptionError(file, entry, "the label has no range (declare range: [low, high])")
    rng = _pair(file, entry, raw["range"], "range")
    sensor = raw.get("sensor")
    if kind in ("heading", "linear", "moving") and not isinstance(sensor, str):
        raise RobotDescriptionError(file, entry, f"a {kind!r} label needs sensor: <MuJoCo sensor name>")
    if kind in ("moving", "speed") and not has_motor:
        raise RobotDescriptionError(file, entry, f"a {kind!r} label belongs to a module with a motor:")
    if kind == "heading" and not (rng[0] == 0 and float(rng[1]).is_integer() and rng[1] >= 1):
        raise RobotDescriptionError(file, entry, "a 'heading' label's range is [0, n - 1] (n counts per "
                                                 f"turn, e.g. [0, 359] for 1 degree), got {list(rng)}")
    rnd = raw.get("round", "nearest")
    if rnd not in ROUNDINGS:
        raise RobotDescriptionError(file, entry, f"round must be one of {list(ROUNDINGS)}, got {rnd!r}")
    absolute = raw.get("abs", False)
    if not isinstance(absolute, bool) or (absolute and kind != "linear"):
        raise RobotDescriptionError(
            file, entry, f"abs must be true or false, on a 'linear' label; got {absolute!r}"
        )
    index = raw.get("index", 0)
    if not isinstance(index, int) or isinstance(index, bool) or index < 0:
        raise RobotDescriptionError(file, entry, f"index must be a non-negative integer, got {index!r}")
    return LabelSpec(
        name=name,
        kind=kind,
        range=rng,
        unit=str(raw.get("unit", "")),
        sensor=sensor,
        index=index,
        scale=_number(file, entry, raw.get("scale", 1.0), "scale"),
        offset=_number(file, entry, raw.get("offset", 0.0), "offset"),
        round=rnd,
        clip=_pair(file, entry, raw["clip"], "clip") if "clip" in raw else None,
        threshold=_number(file, entry, raw.get("threshold", 0.0), "threshold"),
        abs=absolute,
    )


def read_yaml_mapping(path: Path, what: str) -> dict:
    """A robot-description YAML file that must hold a mapping (``what`` names it in errors)."""
    try:
        doc = yaml.safe_load(path.read_bytes())  # bytes: a file that is not text is a YAML error too
    except OSError as e:
        raise RobotDescriptionError(path, "<file>", f"cannot read the {what} ({e})") from None
    except yaml.YAMLError as e:  # file, line and column on one line (curiotorch/yamlerror.py)
        raise RobotDescriptionError(path, where(e) or "<file>", f"the {what} is {problem(e)}") from None
    if not isinstance(doc, dict):
        raise RobotDescriptionError(path, "<file>", f"the {what} must be a YAML mapping")
    return doc


def load_catalogue(path: str | Path) -> Catalogue:
    """Load and validate a module catalogue YAML file."""
    path = Path(path)
    doc = read_yaml_mapping(path, "catalogue")
    if "robot" not in doc:
        raise RobotDescriptionError(path, "robot", "missing: the base MJCF file of the robot")
    robot = path.parent / str(doc["robot"])
    if not robot.is_file():
        raise RobotDescriptionError(path, "robot", f"no such MJCF file {robot}")
    physics = doc.get("physics") or {}
    if not isinstance(physics, dict):
        raise RobotDescriptionError(path, "physics", "must be a mapping")
    timestep = _number(path, "physics.timestep", physics.get("timestep", 0.0125), "timestep")
    period = _number(path, "physics.control_period", physics.get("control_period", 0.7), "control_period")
    mods = doc.get("modules")
    if not isinstance(mods, dict) or not mods:
        raise RobotDescriptionError(path, "modules", "must be a non-empty mapping of module name -> module")
    modules: dict[str, ModuleSpec] = {}
    seen_labels: dict[str, str] = {}
    for mname, m in mods.items():
        entry = f"modules.{mname}"
        if not isinstance(m, dict):
            raise RobotDescriptionError(path, entry, f"a module must be a mapping, got {m!r}")
        if "mjcf" not in m:
            raise RobotDescriptionError(path, f"{entry}.mjcf", "missing: the module's MJCF fragment")
        mjcf = path.parent / str(m["mjcf"])
        if not mjcf.is_file():
            raise RobotDescriptionError(path, f"{entry}.mjcf", f"no such MJCF fragment {mjcf}")
        motor = None
        if "motor" in m:
            mm = m["motor"]
            if not isinstance(mm, dict) or not isinstance(mm.get("actuator"), str):
                raise RobotDescriptionError(path, f"{entry}.motor", "needs actuator: <MuJoCo actuator name>")
            speed = _number(path, f"{entry}.motor.speed", mm.get("speed", 180), "speed")
            actions = tuple(mm.get("actions", ("forward", "backward", "stop")))
            if sorted(actions) != ["backward", "forward", "stop"]:
                raise RobotDescriptionError(
                    path,
                    f"{entry}.motor.actions",
                    f"must be forward, backward, stop in some order, got {actions}",
                )
            gear = _number(path, f"{entry}.motor.gear", mm.get("gear", 1.0), "gear")
            if gear <= 0:
                raise RobotDescriptionError(path, f"{entry}.motor.gear", f"must be > 0, got {gear}")
            motor = MotorSpec(actuator=mm["actuator"], speed=speed, gear=gear, actions=actions)
        labels_raw = m.get("labels") or {}
        if not isinstance(labels_raw, dict):
            raise RobotDescriptionError(path, f"{entry}.labels", "must be a mapping of label -> spec")
        labels = []
        for lname, lraw in labels_raw.items():
            lentry = f"{entry}.labels.{lname}"
            if lname in seen_labels:
                raise RobotDescriptionError(
                    path, lentry, f"label already declared by module {seen_labels[lname]}"
                )
            seen_labels[lname] = mname
            labels.append(_label(path, lentry, str(lname), lraw, motor is not None))
        noise = m.get("noise") or {}
        if not isinstance(noise, dict):
            raise RobotDescriptionError(path, f"{entry}.noise", "must be a mapping sensor -> std")
        noise = {str(k): _number(path, f"{entry}.noise.{k}", v, "noise std") for k, v in noise.items()}
        modules[str(mname)] = ModuleSpec(
            name=str(mname),
            mjcf=mjcf,
            labels=tuple(labels),
            motor=motor,
            noise=noise,
            description=str(m.get("description", "")),
        )
    return Catalogue(path=path, robot=robot, modules=modules, timestep=timestep, control_period=period)
