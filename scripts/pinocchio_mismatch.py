#!/usr/bin/env python3
"""Pinocchio's dynamics of a URDF model with a model mismatch applied, the reference for foftsim's
`TreeDesc::changed` (crates/urdf/tests/pinocchio.rs, `mismatch_agrees_with_pinocchio`).

Changes, applied to Pinocchio's model after pin.buildModelFromUrdf:
  --payload LINK:MASS:CX,CY,CZ:IXX,IYY,IZZ,IXY,IXZ,IYZ
      a rigid body of that mass, centre of mass (link frame) and rotational inertia about it (link axes), fixed to
      LINK: model.appendBodyToJoint(frame.parentJoint, Inertia, frame.placement), so a link merged into its parent
      joint's body by fixed joints (the UR5's tool0) is carried into that body's frame by Pinocchio itself.
  --scale LINK:mass|inertia:F
      the inertia of LINK's joint body scaled: `mass` scales mass and rotational inertia together, `inertia` the
      rotational inertia about the centre of mass only. Pinocchio keeps one inertia per joint, so this is the link's
      own scale only when no other link with mass is fixed to that body; the caller picks such links.

Prints one JSON document like pinocchio_reference.py's (joint names in Pinocchio's order; per state q, dq, ddq, tau,
rnea, crba, nle, gravity, aba), for K seeded random states.

Usage: pinocchio_mismatch.py MODEL.urdf [--states K] [--seed S] [--payload ...] [--scale ...]...
"""
import argparse
import json
import os
import sys

import numpy as np
import pinocchio as pin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pinocchio_reference import random_states  # noqa: E402


def floats(text, n):
    values = [float(x) for x in text.split(",")]
    if len(values) != n:
        sys.exit(f"expected {n} comma-separated numbers, got {text!r}")
    return values


def link_frame(model, link):
    if not model.existFrame(link):
        sys.exit(f"no frame {link!r} in the model")
    return model.frames[model.getFrameId(link)]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("--states", type=int, default=10)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--payload", action="append", default=[])
    ap.add_argument("--scale", action="append", default=[])
    args = ap.parse_args()
    model = pin.buildModelFromUrdf(args.model)
    for s in args.scale:
        link, kind, factor = s.split(":")
        j = link_frame(model, link).parentJoint
        y, f = model.inertias[j], float(factor)
        if kind == "mass":
            model.inertias[j] = pin.Inertia(y.mass * f, y.lever, y.inertia * f)
        elif kind == "inertia":
            model.inertias[j] = pin.Inertia(y.mass, y.lever, y.inertia * f)
        else:
            sys.exit(f"--scale {s}: the kind is mass or inertia")
    for p in args.payload:
        link, mass, com, inertia = p.split(":")
        ixx, iyy, izz, ixy, ixz, iyz = floats(inertia, 6)
        i_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        frame = link_frame(model, link)
        model.appendBodyToJoint(frame.parentJoint, pin.Inertia(float(mass), np.array(floats(com, 3)), i_com),
                                frame.placement)
    data = model.createData()
    rng = np.random.default_rng(args.seed)
    states = random_states(model, data, rng, args.states)
    names = [model.names[j] for j in range(1, model.njoints)]
    json.dump({"pinocchio": pin.__version__, "joints": names, "states": states}, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
