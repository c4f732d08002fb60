"""Reconfiguration schedules: which modules are attached or detached at which agent step (paper §4.1).

A schedule is a YAML file::

    name: paper
    steps: 10000              # the run length (agent steps) unless the run's steps= overrides it
    schedule:
      - {step: 0, attach: compass}
      - {step: 2000, attach: accelerometer}
      - {step: 5000, detach: accelerometer}

Entries must be in order of ``step`` and before the end of the run, name modules of the catalogue, attach
only what is detached and detach only what is attached. An entry at step ``t`` takes effect before the
observation of step ``t`` is produced (step 0: the observation returned by ``reset``). A part can also
break while it stays attached, ``{step: 6000, fault: motor2, kind: weakened, fraction: 0.3, robots: [0]}``,
and be mended, ``{step: 8000, repair: motor2}`` (:mod:`curiotorch.envs.faults`).

A schedule is chosen by name, the stem of a file in the robot's schedules folder (:func:`schedules_dir`:
``envs/arm/schedules/`` for the arm; ``schedule=full`` on the command line), or by a path to a file.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from curiotorch.envs.catalogue import Catalogue, read_yaml_mapping
from curiotorch.envs.faults import FAULT_KEYS, Fault, parse_fault, repair_of
from curiotorch.envs.mjcf import RobotDescriptionError

__all__ = [
    "Schedule", "ScheduleEntry", "load_schedule", "resolve_schedule_path", "schedule_names", "schedules_dir",
]


@dataclass(frozen=True)
class ScheduleEntry:
    step: int
    op: str  # "attach" | "detach" | "fault" | "repair"
    module: str
    fault: Fault | None = None  # op "fault": the fault; op "repair": the robots mended (None: all)


@dataclass(frozen=True)
class Schedule:
    path: Path
    name: str
    steps: int
    entries: tuple[ScheduleEntry, ...]

    def at(self, step: int) -> list[ScheduleEntry]:
        return [e for e in self.entries if e.step == step]

    @property
    def faults(self) -> list[ScheduleEntry]:
        """The fault and repair entries."""
        return [e for e in self.entries if e.op in ("fault", "repair")]

    @property
    def change_steps(self) -> list[int]:
        """Steps > 0 at which the configuration changes."""
        return sorted({e.step for e in self.entries if e.step > 0})


def schedules_dir(catalogue: str | Path | None = None) -> Path:
    """The folder of a robot's named schedules: ``schedules/`` beside its catalogue file if there is one,
    else the arm's (``envs/arm/schedules/``: a variant of the arm in ``envs/arm/variants/`` uses those)."""
    from curiotorch.resources import data_dir

    if catalogue is not None:
        own = Path(catalogue).parent / "schedules"
        if own.is_dir():
            return own
    return data_dir("envs") / "arm" / "schedules"


def schedule_names(folder: Path) -> list[str]:
    """The names of the schedules in ``folder`` (its ``<name>.yaml`` files), sorted."""
    return sorted(f.stem for f in Path(folder).glob("*.yaml"))


def resolve_schedule_path(schedule: str | Path, schedules_dir: Path) -> Path:
    """A schedule name under ``schedules_dir`` (``paper`` -> ``paper.yaml``) or a path to a YAML file."""
    p = Path(schedule)
    if p.suffix in (".yaml", ".yml") or p.is_file():
        return p
    cand = schedules_dir / f"{schedule}.yaml"
    if not cand.is_file():
        names = schedule_names(schedules_dir)
        raise ValueError(f"unknown schedule {schedule!r}: no file {cand}; named schedules: {names}")
    return cand


def load_schedule(path: str | Path, catalogue: Catalogue, total_steps: int | None = None) -> Schedule:
    """Load and validate a schedule against ``catalogue``; ``total_steps`` overrides the run length."""
    path = Path(path)
    doc = read_yaml_mapping(path, "schedule")
    steps = doc.get("steps")
    if not isinstance(steps, int) or isinstance(steps, bool) or steps <= 0:
        raise RobotDescriptionError(
            path, "steps", f"the run length must be a positive integer, got {steps!r}"
        )
    if total_steps is not None:
        if not isinstance(total_steps, int) or total_steps <= 0:
            raise ValueError(f"total_steps must be a positive integer, got {total_steps!r}")
        steps = total_steps
    raw = doc.get("schedule")
    if not isinstance(raw, list) or not raw:
        raise RobotDescriptionError(path, "schedule", "must be a non-empty list of {step, attach|detach}")
    entries: list[ScheduleEntry] = []
    attached: set[str] = set()
    last = 0
    for i, e in enumerate(raw):
        entry = f"schedule[{i}]"
        if not isinstance(e, dict):
            raise RobotDescriptionError(path, entry, f"must be a mapping {{step, attach|detach}}, got {e!r}")
        step = e.get("step")
        if not isinstance(step, int) or isinstance(step, bool) or step < 0:
            raise RobotDescriptionError(path, entry, f"step must be a non-negative integer, got {step!r}")
        ops = [k for k in ("attach", "detach", "fault", "repair") if k in e]
        allowed = {"step", "attach", "detach"}
        if ops == ["fault"]:
            allowed = {"step", "fault", *FAULT_KEYS}
        elif ops == ["repair"]:
            allowed = {"step", "repair", "robots"}
        extra = set(e) - allowed
        if len(ops) != 1 or extra:
            raise RobotDescriptionError(
                path, entry, f"needs exactly one of attach/detach/fault/repair (and step; a fault's "
                f"{', '.join(FAULT_KEYS)}), got {e!r}"
            )
        op = ops[0]
        module = e[op]
        if module not in catalogue.modules:
            raise RobotDescriptionError(
                path,
                entry,
                f"unknown module {module!r}; catalogue {catalogue.path} has {list(catalogue.modules)}",
            )
        if step < last:
            raise RobotDescriptionError(path, entry, f"step {step} is out of order (after step {last})")
        if step >= steps:
            raise RobotDescriptionError(path, entry, f"step {step} is beyond the run of {steps} steps")
        if op in ("fault", "repair"):  # a part breaks (or is mended) while it stays plugged in
            fault, why = parse_fault(e, catalogue) if op == "fault" else repair_of(e)
            if why is not None:
                raise RobotDescriptionError(path, entry, why)
            entries.append(ScheduleEntry(step=step, op=op, module=module, fault=fault))
            last = step
            continue
        if op == "attach" and module in attached:
            raise RobotDescriptionError(path, entry, f"attach of {module!r}, which is already attached")
        if op == "detach" and module not in attached:
            raise RobotDescriptionError(path, entry, f"detach of {module!r}, which is not attached")
        (attached.add if op == "attach" else attached.discard)(module)
        entries.append(ScheduleEntry(step=step, op=op, module=module))
        last = step
    return Schedule(path=path, name=str(doc.get("name", path.stem)), steps=steps, entries=tuple(entries))
