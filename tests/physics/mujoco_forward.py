"""MuJoCo's smooth dynamics at given states: the reference sdkre's articulated backend is checked
against (tests/physics.rs). Reads a JSON file `{"model": PATH, "states": [{"qpos", "qvel"}]}`,
writes `{"joints": [names], "states": [{"M", "bias", "qacc"}]}`: the full mass matrix, the bias
forces (qfrc_bias) and the joint accelerations of `mj_forward` with every constraint (contacts,
limits, friction loss) and the actuators turned off, so qacc = M^-1 (qfrc_passive - qfrc_bias).

Mesh assets whose files are missing (visual meshes that sdkre never loads) are dropped with the
geoms that use them, before compiling: they carry no mass where a body has an <inertial>.

    python tests/physics/mujoco_forward.py IN.json OUT.json
"""

import json
import os
import sys

import mujoco
import numpy as np


def load_spec(path):
    spec = mujoco.MjSpec.from_file(path)
    base = os.path.dirname(os.path.abspath(path))
    meshdir = spec.meshdir or ""
    missing = set()
    for mesh in list(spec.meshes):
        f = mesh.file
        full = f if os.path.isabs(f) else os.path.join(base, meshdir, f)
        if not os.path.exists(full):
            missing.add(mesh.name)
            spec.delete(mesh)
    for geom in list(spec.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH and geom.meshname in missing:
            spec.delete(geom)
    return spec


def load(path):
    return load_spec(path).compile()


def main():
    src, dst = sys.argv[1], sys.argv[2]
    with open(src) as f:
        job = json.load(f)
    m = load(job["model"])
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
    d = mujoco.MjData(m)
    out = {
        "joints": [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)],
        "nq": m.nq,
        "nv": m.nv,
        "body_mass": m.body_mass.tolist(),
        "states": [],
    }
    full = np.zeros((m.nv, m.nv))
    for s in job["states"]:
        d.qpos[:] = s["qpos"]
        d.qvel[:] = s["qvel"]
        d.qacc[:] = 0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)
        out["states"].append(
            {"M": full.tolist(), "bias": d.qfrc_bias.tolist(), "qacc": d.qacc.tolist()}
        )
    with open(dst, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
