"""Compose a robot's MJCF from its fixed structure and the MJCF fragments of its attached modules.

A fragment is an ordinary ``<mujoco>`` file. Under ``<worldbody>``, a ``<body name="X">`` whose name is a
body of the model so far is *merged* into that body (its children are added there, recursively by the same
rule); any other element is appended. Every other top-level section (``<sensor>``, ``<actuator>``,
``<equality>``, ``<contact>``, ``<tendon>``, ...) has its children appended to the model's section of the
same name. The composed text is compiled with :class:`mujoco.MjSpec` (paper §4.1: the robot is data).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import mujoco

__all__ = ["RobotDescriptionError", "compile_model", "compose_mjcf"]


class RobotDescriptionError(ValueError):
    """A bad robot description: names the file, the entry and why."""

    def __init__(self, file: str | Path, entry: str, why: str) -> None:
        self.file, self.entry, self.why = str(file), entry, why
        super().__init__(f"{file}: {entry}: {why}")


def _parse(path: Path) -> ET.Element:
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as e:
        raise RobotDescriptionError(path, "<mujoco>", f"cannot read MJCF ({e})") from None
    if root.tag != "mujoco":
        raise RobotDescriptionError(path, f"<{root.tag}>", "the root element must be <mujoco>")
    return root


def _merge_body(target: ET.Element, fragment_body: ET.Element, bodies: dict[str, ET.Element]) -> None:
    for child in fragment_body:
        name = child.get("name")
        if child.tag == "body" and name in bodies:
            _merge_body(bodies[name], child, bodies)
        else:
            target.append(child)
            for b in child.iter("body"):
                if b.get("name"):
                    bodies[b.get("name")] = b


def compose_mjcf(base: str | Path, fragments: Sequence[str | Path]) -> str:
    """Merge ``fragments`` (paths) into the base MJCF file and return the XML text."""
    base = Path(base)
    root = _parse(base)
    worldbody = root.find("worldbody")
    if worldbody is None:
        raise RobotDescriptionError(base, "<worldbody>", "the robot's MJCF has no <worldbody>")
    bodies = {b.get("name"): b for b in root.iter("body") if b.get("name")}
    for frag_path in fragments:
        frag_path = Path(frag_path)
        frag = _parse(frag_path)
        for section in frag:
            if not isinstance(section.tag, str):
                continue
            if section.tag == "worldbody":
                _merge_body(worldbody, section, bodies)
                continue
            target = root.find(section.tag)
            if target is None:
                target = ET.SubElement(root, section.tag)
            target.extend(list(section))
    return ET.tostring(root, encoding="unicode")


def compile_model(xml: str, where: str = "<composed MJCF>") -> mujoco.MjModel:
    """Compile composed MJCF text with MjSpec; a compile error names ``where``."""
    try:
        spec = mujoco.MjSpec.from_string(xml)
        return spec.compile()
    except Exception as e:  # mujoco raises ValueError with the compiler's message
        raise RobotDescriptionError(where, "MJCF", f"does not compile: {e}") from None
