"""Where MuJoCo lets a body come to rest: the reference of tests/physics.rs's rest heights.

    python tests/physics/mujoco_rest.py box MODEL.xml SECONDS
        a model whose first free joint is the body dropped: prints its height at the end
    python tests/physics/mujoco_rest.py hand MODEL.xml SECONDS X Y Z HALF MASS FRICTION
        the hand of MODEL.xml with a cube of half-size HALF and MASS added at (X, Y, Z), every
        position actuator holding its joint at 0 (clamped into the control range): prints the
        cube's height at the end

Mesh assets whose files are missing are dropped with their geoms (as mujoco_forward.py does).
"""

import sys

import mujoco

from mujoco_forward import load_spec


def main():
    mode, path, seconds = sys.argv[1], sys.argv[2], float(sys.argv[3])
    spec = load_spec(path)
    if mode == "hand":
        x, y, z, half, mass, friction = map(float, sys.argv[4:10])
        cube = spec.worldbody.add_body(name="sdkre_cube", pos=[x, y, z])
        cube.add_freejoint(name="sdkre_cube")
        cube.add_geom(
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[half, half, half],
            mass=mass,
            friction=[friction, 0.005, 0.0001],
        )
    m = spec.compile()
    d = mujoco.MjData(m)
    for a in range(m.nu):
        lo, hi = m.actuator_ctrlrange[a]
        d.ctrl[a] = min(max(0.0, lo), hi) if m.actuator_ctrllimited[a] else 0.0
    for _ in range(int(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
    if mode == "hand":
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "sdkre_cube")
        print(d.qpos[m.jnt_qposadr[j] + 2])
    else:
        j = next(i for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_FREE)
        print(d.qpos[m.jnt_qposadr[j] + 2])


if __name__ == "__main__":
    main()
