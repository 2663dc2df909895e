#!/usr/bin/env python3
"""Pinocchio's reference values for foftsim's rigid-body dynamics (crates/urdf/tests/pinocchio.rs) and its own
timing (the dynamics benchmark).

For each URDF given (the same files as the Rust side, from models/) and K random states (seeded), prints one JSON
document: per model the joint names in Pinocchio's order and, per state, q (angles: Pinocchio's (cos, sin) pairs of
continuous joints converted), dq, ddq, tau and Pinocchio's rnea(q, dq, ddq), crba(q) (full, symmetric), nle(q, dq),
computeGeneralizedGravity(q) and aba(q, dq, tau).

Usage: pinocchio_reference.py [--states K] [--seed S] [--timeit] MODEL.urdf[@JOINT,JOINT...]...
`@JOINT,...` locks those joints at 0 (pin.buildReducedModel). With --timeit, per model the µs per call of rnea,
crba, nle, aba and crba + Cholesky solve (timeit, best of 40 windows of 1000 calls), and in "overhead_us" the same calls on a
one-joint model built here: the cost of a call from Python (argument conversion, binding), which the benchmark
subtracts to estimate Pinocchio's C++ time per call (biased low by Pinocchio's own fixed cost per call and one joint's cost);
and in "per_copy_us" the slope of the time per call over a chain of the model's joints repeated once and twice
(t₂ − t₁: the Python cost and Pinocchio's fixed cost per call cancel, so it estimates the C++ cost of the model's
joints, low by the fixed cost; for CRBA and the Cholesky solve high by the part that grows with n², the second copy's
entries of M coupling it to the first).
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


def time_calls(calls):
    # Short windows, many of them, the best kept: on a loaded machine some window runs undisturbed.
    n = 1000
    return {key: min(timeit.repeat(fn, number=n, repeat=40)) / n * 1e6 for key, fn in calls.items()}


def one_joint_calls():
    """The same calls on a one-joint pendulum: what a call from Python costs besides the algorithm."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "j")
    model.appendBodyToJoint(j, pin.Inertia.FromSphere(1.0, 0.1), pin.SE3(np.eye(3), np.array([0.0, 0.0, -0.5])))
    data = model.createData()
    q, v, a, t = np.array([0.3]), np.array([0.1]), np.array([0.2]), np.array([0.5])

    def chol():
        pin.crba(model, data, q)
        pin.cholesky.decompose(model, data)
        return pin.cholesky.solve(model, data, t - pin.nonLinearEffects(model, data, q, v))

    return {
        "rnea": lambda: pin.rnea(model, data, q, v, a),
        "crba": lambda: pin.crba(model, data, q),
        "nle": lambda: pin.nonLinearEffects(model, data, q, v),
        "aba": lambda: pin.aba(model, data, q, v, t),
        "cholesky_fd": chol,
    }


def repeated(model, k):
    """The model's joints k times in series (each copy's root joints on the previous copy's last joint), bodies and
    placements as they are, gravity the same."""
    r = pin.Model()
    r.gravity = model.gravity
    last = 0
    for c in range(k):
        ids = {0: last}
        for j in range(1, model.njoints):
            jid = r.addJoint(ids[model.parents[j]], model.joints[j], model.jointPlacements[j], f"{model.names[j]}_{c}")
            r.appendBodyToJoint(jid, model.inertias[j], pin.SE3.Identity())
            ids[j] = jid
        last = jid
    return r


def model_calls(model, data, q, dq, ddq, tau):
    def chol():
        pin.crba(model, data, q)
        pin.cholesky.decompose(model, data)
        return pin.cholesky.solve(model, data, tau - pin.nonLinearEffects(model, data, q, dq))

    return {
        "rnea": lambda: pin.rnea(model, data, q, dq, ddq),
        "crba": lambda: pin.crba(model, data, q),
        "nle": lambda: pin.nonLinearEffects(model, data, q, dq),
        "aba": lambda: pin.aba(model, data, q, dq, tau),
        "cholesky_fd": chol,
    }


def per_copy(model, q, dq, ddq, tau):
    """t₂ − t₁ per call, t_k the time per call on the model repeated k times."""
    times = []
    for k in (1, 2):
        r = repeated(model, k)
        times.append(time_calls(model_calls(r, r.createData(), *(np.tile(x, k) for x in (q, dq, ddq, tau)))))
    return {key: times[1][key] - times[0][key] for key in times[0]}


def random_states(model, data, rng, count):
    """`count` random states (q as one angle per joint, q̇, q̈, τ) and Pinocchio's RNEA, CRBA, nonlinear effects,
    gravity and ABA at each, drawn from `rng` in a fixed order (the Rust tests replay them by seed)."""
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
    for _ in range(count):
        theta = np.array([rng.uniform(lo, hi) for lo, hi in ranges])
        dq = rng.uniform(-2.0, 2.0, model.nv)
        ddq = rng.uniform(-5.0, 5.0, model.nv)
        tau = rng.uniform(-10.0, 10.0, model.nv)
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
    return states


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--timeit", action="store_true")
    ap.add_argument("models", nargs="+")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    out = {"pinocchio": pin.__version__, "seed": args.seed, "models": []}
    for arg in args.models:
        path, _, lock = arg.partition("@")
        model = pin.buildModelFromUrdf(path)
        if lock:
            ids = [model.getJointId(name) for name in lock.split(",")]
            model = pin.buildReducedModel(model, ids, pin.neutral(model))
        data = model.createData()
        nv = model.nv
        names = [model.names[j] for j in range(1, model.njoints)]
        states = random_states(model, data, rng, args.states)
        entry = {"path": path, "locked": lock.split(",") if lock else [], "name": model.name, "joints": names, "nv": nv, "states": states}
        if args.timeit:
            s = states[0]
            q = angles_to_q(model, np.array(s["q"]))
            dq, ddq, tau = (np.array(s[k]) for k in ("dq", "ddq", "tau"))

            calls = model_calls(model, data, q, dq, ddq, tau)
            entry["timing_us"] = time_calls(calls)
            entry["overhead_us"] = time_calls(one_joint_calls())
            entry["per_copy_us"] = per_copy(model, q, dq, ddq, tau)
        out["models"].append(entry)
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
