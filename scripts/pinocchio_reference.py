#!/usr/bin/env python3
"""Pinocchio's reference values for foftsim's rigid-body dynamics (crates/urdf/tests/pinocchio.rs) and its own
timing (the dynamics benchmark).

For each URDF given (the same files as the Rust side, from models/) and K random states (seeded), prints one JSON
document: per model the joint names in Pinocchio's order and, per state, q (angles: Pinocchio's (cos, sin) pairs of
continuous joints converted), dq, ddq, tau and Pinocchio's rnea(q, dq, ddq), crba(q) (full, symmetric), nle(q, dq),
computeGeneralizedGravity(q) and aba(q, dq, tau).

Usage: pinocchio_reference.py [--states K] [--seed S] [--timeit] MODEL.urdf...
With --timeit, per model the µs per call of rnea, crba, nle, aba and crba + Cholesky solve (timeit, best of 5
repeats), and of a trivial binding call (the Python overhead included in each figure).
"""
import argparse
import json
import sys
import timeit

import numpy as np
import pinocchio as pin


def angles_to_q(model, theta):
    """Pinocchio's configuration for joint angles/positions theta (one per velocity coordinate)."""
    q = np.zeros(model.nq)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == 2 and jm.nv == 1:  # continuous: (cos, sin)
            q[jm.idx_q], q[jm.idx_q + 1] = np.cos(theta[jm.idx_v]), np.sin(theta[jm.idx_v])
        elif jm.nq == 1 and jm.nv == 1:
            q[jm.idx_q] = theta[jm.idx_v]
        else:
            sys.exit(f"joint {model.names[j]}: unsupported shortname {jm.shortname()}")
    return q


def crba_full(model, data, q):
    m = pin.crba(model, data, q).copy()
    return np.triu(m) + np.triu(m, 1).T


def lim(model, k, lo_default, hi_default):
    lo, hi = model.lowerPositionLimit[k], model.upperPositionLimit[k]
    if not (np.isfinite(lo) and np.isfinite(hi)) or hi - lo < 1e-9 or hi - lo > 2 * np.pi + 1:
        return lo_default, hi_default
    return lo, hi


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--timeit", action="store_true")
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out = {"pinocchio": pin.__version__, "seed": args.seed, "models": []}
    for path in args.models:
        model = pin.buildModelFromUrdf(path)
        data = model.createData()
        nv = model.nv
        names = [model.names[j] for j in range(1, model.njoints)]
        # Per velocity coordinate: the range to draw positions from (inside the limits where they are finite and
        # narrower than a turn; the prismatic fingers' 0..0.04 m included), joints' own q index for the limits.
        ranges = []
        for j in range(1, model.njoints):
            jm = model.joints[j]
            if jm.nq == 1:
                ranges.append(lim(model, jm.idx_q, -np.pi, np.pi))
            else:
                ranges.append((-np.pi, np.pi))
        states = []
        for _ in range(args.states):
            theta = np.array([rng.uniform(lo, hi) for lo, hi in ranges])
            dq = rng.uniform(-2.0, 2.0, nv)
            ddq = rng.uniform(-5.0, 5.0, nv)
            tau = rng.uniform(-10.0, 10.0, nv)
            q = angles_to_q(model, theta)
            states.append({
                "q": theta.tolist(),
                "dq": dq.tolist(),
                "ddq": ddq.tolist(),
                "tau": tau.tolist(),
                "rnea": pin.rnea(model, data, q, dq, ddq).tolist(),
                "crba": crba_full(model, data, q).tolist(),
                "nle": pin.nonLinearEffects(model, data, q, dq).tolist(),
                "gravity": pin.computeGeneralizedGravity(model, data, q).tolist(),
                "aba": pin.aba(model, data, q, dq, tau).tolist(),
            })
        entry = {"path": path, "name": model.name, "joints": names, "nv": nv, "states": states}
        if args.timeit:
            s = states[0]
            q = angles_to_q(model, np.array(s["q"]))
            dq, ddq, tau = (np.array(s[k]) for k in ("dq", "ddq", "tau"))

            def chol():
                m = pin.crba(model, data, q)
                pin.cholesky.decompose(model, data)
                return pin.cholesky.solve(model, data, tau - pin.nonLinearEffects(model, data, q, dq))

            calls = {
                "rnea": lambda: pin.rnea(model, data, q, dq, ddq),
                "crba": lambda: pin.crba(model, data, q),
                "nle": lambda: pin.nonLinearEffects(model, data, q, dq),
                "aba": lambda: pin.aba(model, data, q, dq, tau),
                "cholesky_fd": chol,
                "python_overhead": lambda: model.nv,
            }
            timing = {}
            for key, fn in calls.items():
                n = 20000
                best = min(timeit.repeat(fn, number=n, repeat=5)) / n
                timing[key] = best * 1e6
            entry["timing_us"] = timing
        out["models"].append(entry)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
