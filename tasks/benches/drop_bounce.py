"""MuJoCo's reference for tasks/examples/drop_bounce.rs: a model's first free body dropped from a
height with no control, its height every step; prints the first impact's low point, the highest
point after it, and the end.

    python tasks/benches/drop_bounce.py MODEL.xml HEIGHT SECONDS [DT [mid]]

`mid` starts every limited hinge at the middle of its range.
"""

import sys

import mujoco


def main():
    path, height, seconds = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
    m = mujoco.MjModel.from_xml_path(path)
    if len(sys.argv) > 4:
        m.opt.timestep = float(sys.argv[4])
    d = mujoco.MjData(m)
    j = next(i for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_FREE)
    a = m.jnt_qposadr[j]
    d.qpos[a + 2] = height
    if len(sys.argv) > 5 and sys.argv[5] == "mid":
        for i in range(m.njnt):
            if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE and m.jnt_limited[i]:
                d.qpos[m.jnt_qposadr[i]] = sum(m.jnt_range[i]) / 2
    z = []
    for _ in range(round(seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        z.append(float(d.qpos[a + 2]))
    k = next((k for k in range(1, len(z) - 1) if z[k] <= z[k - 1] and z[k] < z[k + 1]), len(z) - 1)
    print(
        f"{path} (MuJoCo, dt {m.opt.timestep} s): dropped from {height:.3f} m, first impact's low "
        f"{z[k]:.4f} m at {k * m.opt.timestep:.3f} s, highest after it {max(z[k:]):.4f} m, end {z[-1]:.4f} m"
    )
    print("joint positions at the end (rad): " + " ".join(f"{q:.3f}" for q in d.qpos[a + 7 :]))


if __name__ == "__main__":
    main()
