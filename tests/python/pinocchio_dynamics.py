"""spine dynamics against pinocchio on URDF files: M, g, bias, qdd and link poses.

Usage: pinocchio_dynamics.py SPINE_BINARY STATES URDF [URDF ...]

For each URDF: spine's default joint list (every movable joint); when the file has mimic
joints, spine refuses them, so they and their masters are left out (locked) on both sides.
At STATES random states (q within finite limits, else in [-pi, pi]; v and tau random)
compares `spine dynamics --json` with pinocchio's crba, computeGeneralizedGravity,
nonLinearEffects and aba, and every link's placement. Prints one JSON line per robot with
the largest relative errors (||spine - pin|| / ||pin||, Frobenius / 2-norm) and exits 1 if
any exceeds 1e-9 (poses: 1e-9 m absolute). Continuous joints: pinocchio's (cos, sin)
from spine's plain angle.
"""

import json
import subprocess
import sys

import numpy as np
import pinocchio as pin

TOL = 1e-9


def spine(binary, urdf, joints, lock, q, v, tau):
    args = [binary, "dynamics", "--urdf", urdf, "--json",
            "--q=" + ",".join(repr(float(x)) for x in q),
            "--v=" + ",".join(repr(float(x)) for x in v),
            "--tau=" + ",".join(repr(float(x)) for x in tau)]
    if joints is not None:
        args.append("--joints=" + ",".join(joints))
    if lock:
        args.append("--lock=" + ",".join(f"{n}={repr(float(x))}" for n, x in lock.items()))
    out = subprocess.run(args, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"spine dynamics failed on {urdf}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def mimic_joints(urdf):
    """Names of mimic joints and the joints they follow (ElementTree, no pinocchio)."""
    import xml.etree.ElementTree as ET
    names = set()
    for j in ET.parse(urdf).getroot().iter("joint"):
        m = j.find("mimic")
        if m is not None:
            names.add(j.get("name"))
            names.add(m.get("joint"))
    return names


def rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    nb = np.linalg.norm(b)
    d = np.linalg.norm(a - b)
    return d / nb if nb > 1e-12 else d


def check(binary, urdf, states, rng):
    full = pin.buildModelFromUrdf(urdf)
    skip = mimic_joints(urdf)
    movable = [full.names[i] for i in range(1, full.njoints)]
    joints = None
    lock = {}
    if skip:
        joints = [n for n in movable if n not in skip]
        lock = {n: 0.0 for n in movable if n in skip}
    # spine's joint list (its order) and locked positions, from one call at zero
    n_act = len(joints) if joints is not None else len(movable)
    probe = spine(binary, urdf, joints, lock, [0.0] * n_act, [0.0] * n_act, [0.0] * n_act)
    names = probe["joints"]
    locked = probe["locked"]
    q_ref = pin.neutral(full)
    for n, x in locked.items():
        jid = full.getJointId(n)
        jm = full.joints[jid]
        if jm.nq == 2:
            q_ref[jm.idx_q:jm.idx_q + 2] = [np.cos(x), np.sin(x)]
        else:
            q_ref[jm.idx_q] = x
    lock_ids = [full.getJointId(n) for n in locked]
    model = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full
    data = model.createData()
    jids = [model.getJointId(n) for n in names]
    assert all(j < model.njoints for j in jids), f"{urdf}: joint names differ"
    vidx = [model.joints[j].idx_v for j in jids]
    worst = {"M": 0.0, "g": 0.0, "bias": 0.0, "qdd": 0.0, "fk_m": 0.0}
    for _ in range(states):
        qs, vs, ts = [], [], []
        for j in jids:
            jm = model.joints[j]
            lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if jm.nq == 1 and np.isfinite(lo) and np.isfinite(hi) and hi > lo and hi - lo < 1e6:
                qs.append(rng.uniform(lo, hi))
            else:
                qs.append(rng.uniform(-np.pi, np.pi))
            vs.append(rng.uniform(-2, 2))
            ts.append(rng.uniform(-5, 5))
        q = pin.neutral(model)
        v = np.zeros(model.nv)
        tau = np.zeros(model.nv)
        for j, x, xv, xt in zip(jids, qs, vs, ts):
            jm = model.joints[j]
            if jm.nq == 2:
                q[jm.idx_q:jm.idx_q + 2] = [np.cos(x), np.sin(x)]
            else:
                q[jm.idx_q] = x
            v[jm.idx_v] = xv
            tau[jm.idx_v] = xt
        out = spine(binary, urdf, joints, lock, qs, vs, ts)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        g = pin.computeGeneralizedGravity(model, data, q)
        b = pin.nonLinearEffects(model, data, q, v)
        qdd = pin.aba(model, data, q, v, tau)
        sel = np.ix_(vidx, vidx)
        worst["M"] = max(worst["M"], rel(out["M"], M[sel]))
        worst["g"] = max(worst["g"], rel(out["g"], g[vidx]))
        worst["bias"] = max(worst["bias"], rel(out["bias"], b[vidx]))
        worst["qdd"] = max(worst["qdd"], rel(out["qdd"], qdd[vidx]))
        pin.framesForwardKinematics(model, data, q)
        for f in range(model.nframes):
            fr = model.frames[f]
            if fr.type != pin.FrameType.BODY or fr.name not in out["fk"]:
                continue
            pose = out["fk"][fr.name]
            d = max(np.abs(np.array(pose["xyz"]) - data.oMf[f].translation).max(),
                    np.abs(np.array(pose["R"]) - data.oMf[f].rotation).max())
            worst["fk_m"] = max(worst["fk_m"], d)
    return {"urdf": urdf, "dof": len(names), "locked": len(locked), **worst}


def main():
    binary, states, urdfs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    rng = np.random.default_rng(20261217)
    bad = 0
    for urdf in urdfs:
        r = check(binary, urdf, states, rng)
        ok = max(r["M"], r["g"], r["bias"], r["qdd"], r["fk_m"]) < TOL
        r["ok"] = bool(ok)
        bad += not ok
        print(json.dumps(r), flush=True)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
