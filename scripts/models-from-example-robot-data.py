#!/usr/bin/env python3
"""Writes models/{ur5,panda,double_pendulum}.urdf from the PyPI package example-robot-data, keeping only what the
dynamics read: links with their <inertial>, joints with origin, parent, child, axis, limit (visuals, collisions,
meshes, materials, Gazebo and transmission tags, comments and the rest are dropped).

Usage: python scripts/models-from-example-robot-data.py  (in a venv with example-robot-data installed; see
scripts/pinocchio-venv.sh). The numbers are copied as text, unchanged.
"""
import pathlib
import sys
import xml.etree.ElementTree as ET
from importlib import metadata

SOURCES = {
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "panda": "panda_description/urdf/panda.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
}
KEEP_LINK = {"inertial"}
KEEP_JOINT = {"origin", "parent", "child", "axis", "limit"}


def share_dir() -> pathlib.Path:
    for p in map(pathlib.Path, sys.path):
        d = p / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if d.is_dir():
            return d
    sys.exit("example-robot-data's share/example-robot-data/robots not found on sys.path")


def strip(src: pathlib.Path) -> ET.Element:
    robot = ET.parse(src).getroot()
    out = ET.Element("robot", {"name": robot.get("name", "")})
    for el in robot:
        if el.tag == "link":
            link = ET.SubElement(out, "link", {"name": el.get("name")})
            for c in el:
                if c.tag in KEEP_LINK:
                    link.append(c)
        elif el.tag == "joint":
            joint = ET.SubElement(out, "joint", {"name": el.get("name"), "type": el.get("type")})
            for c in el:
                if c.tag in KEEP_JOINT:
                    joint.append(c)
    for e in out.iter():
        e.tail = None
        if len(e):
            e.text = None
    ET.indent(out, space="  ")
    return out


def main() -> None:
    root = pathlib.Path(__file__).resolve().parent.parent / "models"
    share = share_dir()
    version = metadata.version("example-robot-data")
    for name, rel in SOURCES.items():
        out = strip(share / rel)
        text = ET.tostring(out, encoding="unicode")
        header = f'<?xml version="1.0"?>\n<!-- From example-robot-data {version}, robots/{rel}: inertials, joints and limits only. -->\n'
        (root / f"{name}.urdf").write_text(header + text + "\n")
        print(f"models/{name}.urdf from robots/{rel}")


if __name__ == "__main__":
    main()
