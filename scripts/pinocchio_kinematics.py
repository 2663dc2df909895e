#!/usr/bin/env python3
"""Pinocchio's forward kinematics, the reference of crates/urdf/tests/kinematics.rs.

For each URDF given and K random configurations (seeded), prints one JSON document: per model the joint names in
Pinocchio's order and, per configuration, q (angles: continuous joints' (cos, sin) pairs converted), after
pin.framesForwardKinematics: every joint's placement oMi (translation, rotation rows), the world position of every
joint's centre of mass (oMi applied to its inertia's lever), and every BODY frame's placement oMf (named by its link).

Usage: pinocchio_kinematics.py [--states K] [--seed S] MODEL.urdf[@JOINT=VALUE,...]...
`@JOINT=VALUE,...` locks those joints at those values (pin.buildReducedModel), as foftsim locks the Panda's fingers.
"""
import argparse
import json
import os
import sys

import numpy as np
import pinocchio as pin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from pinocchio_reference import angles_to_q  # noqa: E402


def placement(m):
    return {"t": m.translation.tolist(), "r": m.rotation.tolist()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=10)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out = {"pinocchio": pin.__version__, "models": []}
    for arg in args.models:
        path, _, lock = arg.partition("@")
        model = pin.buildModelFromUrdf(path)
        locked = [(name, float(value)) for name, value in (p.split("=") for p in lock.split(","))] if lock else []
        if locked:
            q_ref = pin.neutral(model)
            for name, value in locked:
                jm = model.joints[model.getJointId(name)]
                q_ref[jm.idx_q] = value
            model = pin.buildReducedModel(model, [model.getJointId(n) for n, _ in locked], q_ref)
        data = model.createData()
        names = [model.names[j] for j in range(1, model.njoints)]
        frames = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
        states = []
        for _ in range(args.states):
            theta = rng.uniform(-np.pi, np.pi, model.nv)
            q = angles_to_q(model, theta)
            pin.framesForwardKinematics(model, data, q)
            states.append({
                "q": theta.tolist(),
                "joints": [placement(data.oMi[j]) for j in range(1, model.njoints)],
                "coms": [(data.oMi[j].act(model.inertias[j].lever)).tolist() for j in range(1, model.njoints)],
                "frames": [placement(data.oMf[model.getFrameId(f, pin.FrameType.BODY)]) for f in frames],
            })
        out["models"].append({"path": path, "locked": locked, "joints": names, "frames": frames, "states": states})
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
