"""spine bench rbd's baseline: MuJoCo's real-time factor on a URDF arm.

Usage: mujoco_rtf.py URDF SIM_S REPS

The URDF's visual and collision elements are removed, contacts disabled, the integrator
set to RK4 with a 0.25 ms step (spine's 1 kHz control with 4 RK4 substeps), no actuators
(zero input: the arm moves under gravity from q = 0.1 rad on every joint, as spine's run).
The rollout runs in C through `mujoco.rollout`, so no Python loop is timed. Prints
{"rtf": best simulated s per wall s over REPS runs, "nv": ..., "steps": ...}.
"""

import json
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
from mujoco import rollout


def main():
    urdf, sim_s, reps = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    tree = ET.parse(urdf)
    root = tree.getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", {"discardvisual": "true", "fusestatic": "false"})
    with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
        tree.write(f, encoding="unicode")
        path = f.name
    model = mujoco.MjModel.from_xml_path(path)
    model.opt.timestep = 0.25e-3
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = mujoco.MjData(model)
    data.qpos[:] = 0.1
    mujoco.mj_forward(model, data)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    steps = int(round(sim_s / model.opt.timestep))
    best = 0.0
    for _ in range(reps):
        t0 = time.perf_counter()
        rollout.rollout(model, data, state[None, :], nstep=steps)
        wall = time.perf_counter() - t0
        best = max(best, sim_s / wall)
    print(json.dumps({"rtf": best, "nv": int(model.nv), "steps": steps}))


if __name__ == "__main__":
    main()
