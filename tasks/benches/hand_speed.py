#!/usr/bin/env python3
"""sdkre's shadow-hand beside MuJoCo stepping the same hand and block, on one core, in one run.

MuJoCo: gymnasium-robotics' manipulate_block.xml (the Shadow hand and a 5 cm block, timestep
0.002 s as the package ships it), raw `mujoco.mj_step` in a Python loop over N (MjModel, MjData)
pairs, uniform random controls within the actuators' ranges held for each 1/60 s control step
(8 mj_steps of 0.002 s ~ 1/60 s). No observations, no reward, no resets: physics only.
sdkre: the `step_speed` example on the built-in shadow-hand (1 collision pass and 2 solver
substeps per 1/60 s control step), random actions, resets included, 1 thread.

Both report env-steps per second at the 60 Hz control rate and simulated seconds per second.

    python3 -m venv .venv && .venv/bin/pip install mujoco gymnasium-robotics
    .venv/bin/python tasks/benches/hand_speed.py [--envs 1,64] [--seconds 10]
"""

import argparse
import json
import os
import subprocess
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONTROL_DT = 1.0 / 60.0


def block_xml():
    import gymnasium_robotics
    base = os.path.dirname(gymnasium_robotics.__file__)
    return os.path.join(base, "envs", "assets", "hand", "manipulate_block.xml")


def mujoco_speed(envs, seconds):
    m = mujoco.MjModel.from_xml_path(block_xml())
    datas = [mujoco.MjData(m) for _ in range(envs)]
    nstep = max(1, round(CONTROL_DT / m.opt.timestep))
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    rng = np.random.default_rng(1)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        ctrl = rng.uniform(lo, hi, size=(envs, m.nu))
        for d, c in zip(datas, ctrl):
            d.ctrl[:] = c
            mujoco.mj_step(m, d, nstep=nstep)
        steps += envs
    wall = time.perf_counter() - start
    return {
        "env_steps_per_sec": steps / wall,
        "sim_secs_per_sec": steps * nstep * m.opt.timestep / wall,
        "mj_steps_per_env_step": nstep,
        "timestep": m.opt.timestep,
    }


def sdkre_speed(envs, steps):
    out = subprocess.run(
        ["cargo", "run", "--quiet", "--release", "-p", "sdkre-tasks", "--example", "step_speed",
         "--", "shadow-hand", str(envs), "1", str(steps)],
        cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--envs", default="1,64")
    p.add_argument("--seconds", type=float, default=10.0)
    a = p.parse_args()
    print(f"mujoco {mujoco.__version__}; one core; 60 Hz control")
    print(f"{'envs':>5} {'simulator':<10} {'env-steps/s':>12} {'sim-s/s':>8}")
    for n in [int(x) for x in a.envs.split(",")]:
        mj = mujoco_speed(n, a.seconds)
        # About as many env-steps as MuJoCo managed in the same time.
        ours = sdkre_speed(n, max(10, int(mj["env_steps_per_sec"] * a.seconds / n)))
        for name, r in (("sdkre", ours), ("mujoco", mj)):
            print(f"{n:>5} {name:<10} {r['env_steps_per_sec']:>12.0f} {r['sim_secs_per_sec']:>8.1f}")
        print(f"{'':>5} ratio sdkre / mujoco: {ours['env_steps_per_sec'] / mj['env_steps_per_sec']:.2f}")


if __name__ == "__main__":
    main()
