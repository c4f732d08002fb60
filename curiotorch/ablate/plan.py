"""The sweep's plan: the command line and the sweep file parsed into variants with their full train
overrides (every variant composed and checked before anything runs), written to ``sweep.yaml``."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from curiotorch.config import ConfigError, _parse, compose, config_dir, group_options

__all__ = ["DEFAULT_SWEEP", "OWN_KEYS", "SWEEP_FILE", "load_sweep_file", "plan"]


OWN_KEYS = ("ablate", "seeds", "steps", "seed", "preset", "resume", "runs_dir", "name")
SWEEP_FILE = "sweep.yaml"
DEFAULT_SWEEP = "default"  # configs/ablate/default.yaml


def _load_yaml(path: Path) -> dict[str, Any]:
    import yaml

    from curiotorch.yamlerror import describe

    try:
        data = yaml.safe_load(path.read_bytes()) or {}
    except yaml.YAMLError as exc:  # file, line and column on one line
        raise ConfigError(describe(exc, path)) from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping")
    return data


def load_sweep_file(name: str) -> dict[str, Any]:
    """``configs/ablate/<name>.yaml`` (or a path to a YAML file), checked: ``variants`` maps names to lists
    of overrides."""
    path = Path(name)
    if not (path.suffix in (".yaml", ".yml") and path.is_file()):
        choices = group_options("ablate")
        if name not in choices:
            raise ConfigError(f"ablate={name!r}: no such sweep file; valid choices: {', '.join(choices)} "
                              f"(or a path to a .yaml file)")
        path = config_dir() / "ablate" / f"{name}.yaml"
    data = _load_yaml(path)
    variants = data.get("variants")
    if not isinstance(variants, dict) or not variants:
        raise ConfigError(f"{path}: 'variants' must map variant names to lists of overrides")
    for v, ov in variants.items():
        if not isinstance(v, str) or not v or "/" in v or v.startswith("."):
            raise ConfigError(f"{path}: variant name {v!r} must be a folder name")
        if ov is None:
            variants[v] = []
        elif not isinstance(ov, list) or not all(isinstance(x, str) for x in ov):
            raise ConfigError(f"{path}: variant {v!r}: expected a list of key=value overrides")
    common = data.get("overrides") or []
    if not isinstance(common, list) or not all(isinstance(x, str) for x in common):
        raise ConfigError(f"{path}: 'overrides' must be a list of key=value overrides")
    unknown = set(data) - {"description", "variants", "overrides", "seeds", "steps"}
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {sorted(unknown)}; valid: description, variants, "
                          f"overrides, seeds, steps")
    return {**data, "path": str(path), "overrides": common}


def _dedupe(overrides: Sequence[str]) -> list[str]:
    """Keep the last override of each key or group (a later one wins, as on the train command line)."""
    last: dict[str, str] = {}
    for o in _parse(overrides):
        key = o.key_or_group
        last.pop(key, None)
        last[key] = o.input_line
    return list(last.values())


def _positive_int(key: str, value: Any) -> int:
    try:
        v = int(value)
    except (TypeError, ValueError):
        v = 0
    if str(value).strip() != str(v) or v < 1:
        raise ConfigError(f"{key}={value}: expected an integer >= 1")
    return v


def plan(args: Sequence[str]) -> dict[str, Any]:
    """Parse the command line into a sweep plan (nothing is written): variants with their full overrides."""
    from curiotorch.launch import split_launcher_overrides

    launcher, rest = split_launcher_overrides(args)
    own: dict[str, str] = {}
    train: list[str] = []
    for o in _parse(rest):
        if o.key_or_group in OWN_KEYS:
            if o.is_sweep_override():
                raise ConfigError(f"{o.input_line!r}: sweeps are variants here (list them in an ablate file)")
            own[o.key_or_group] = str(o.value())
        else:
            train.append(o.input_line)
    if "resume" in own:
        extra = sorted(set(own) - {"resume"}) + train
        if extra:
            raise ConfigError(f"resume={own['resume']!r}: a resumed sweep keeps its plan; only "
                              f"hydra/launcher overrides may be given with it (got {extra[0]!r})")
        return {**_read_plan(Path(own["resume"])), "launcher": launcher, "resumed": True}
    preset: dict[str, Any] = {}
    if "preset" in own:
        choices = group_options("preset")
        if own["preset"] not in choices:
            valid = ", ".join(choices)
            raise ConfigError(f"preset={own['preset']!r}: no such preset; valid choices: {valid}")
        preset = _load_yaml(config_dir() / "preset" / f"{own['preset']}.yaml")
    sweep = load_sweep_file(own.get("ablate", preset.get("ablate", DEFAULT_SWEEP)))
    seeds = _positive_int("seeds", own.get("seeds", preset.get("seeds", sweep.get("seeds", 32))))
    steps = _positive_int("steps", own.get("steps", preset.get("steps", sweep.get("steps", 10_000))))
    seed = int(own.get("seed", 0))
    if seed < 0:
        raise ConfigError(f"seed={seed}: expected an integer >= 0")
    runs_dir = own.get("runs_dir", "runs")
    name = own.get("name") or time.strftime("ablate-%Y%m%d-%H%M%S")
    if "/" in name:
        raise ConfigError(f"name={name!r}: a sweep name is a single folder name (no '/')")
    sweep_dir = Path(runs_dir) / name
    if sweep_dir.exists():
        raise ConfigError(f"{sweep_dir} exists: resume it with resume={sweep_dir}, or pick another name=")
    _refuse_relabelling(sweep["variants"], train)
    variants = {}
    for v, ov in sweep["variants"].items():
        job = _dedupe([*sweep["overrides"], f"steps={steps}", f"batch_size={seeds}", f"seed={seed}", *ov,
                       *train, f"name={v}", f"runs_dir={sweep_dir}", "logging.progress=false"])
        try:
            compose(job)  # every variant is checked before anything runs
        except ConfigError as exc:
            raise ConfigError(f"variant {v!r}: {exc}") from None
        variants[v] = job
    return {"sweep_dir": str(sweep_dir), "ablate": sweep["path"], "seeds": seeds, "steps": steps,
            "seed": seed, "train_overrides": train, "variants": variants, "launcher": launcher,
            "resumed": False}


def _refuse_relabelling(variants: dict[str, list[str]], train: Sequence[str]) -> None:
    """A command-line override that gives a key another value than a variant sets would run that variant
    under a name that no longer says what it is: refused, naming the variants (docs/ablate.md)."""
    given = {o.key_or_group: o for o in _parse(train)}
    clash: dict[str, list[str]] = {}
    for v, ov in variants.items():
        for o in _parse(ov):
            c = given.get(o.key_or_group)
            if c is not None and (c.value() != o.value() or c.is_delete() or o.is_delete()):
                clash.setdefault(o.key_or_group, []).append(f"{v} ({o.input_line})")
    if clash:
        key, names = next(iter(clash.items()))
        raise ConfigError(f"{given[key].input_line!r} changes what variant(s) {', '.join(names)} set, so the "
                          f"sweep would mislabel them; drop it, or write the change into a sweep file "
                          f"(ablate=path/to/file.yaml)")


def _read_plan(sweep_dir: Path) -> dict[str, Any]:
    path = sweep_dir / SWEEP_FILE
    if not path.is_file():
        raise ConfigError(f"resume={str(sweep_dir)!r}: {path} not found (not an ablation sweep folder)")
    data = _load_yaml(path)
    data["sweep_dir"] = str(sweep_dir)
    return data


def _write_plan(p: dict[str, Any]) -> None:
    import yaml

    from curiotorch.runlog import atomic_write_text

    keep = {k: p[k] for k in ("ablate", "seeds", "steps", "seed", "train_overrides", "variants")}
    atomic_write_text(Path(p["sweep_dir"]) / SWEEP_FILE, yaml.safe_dump(keep, sort_keys=False))
