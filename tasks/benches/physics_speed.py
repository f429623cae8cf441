#!/usr/bin/env python3
"""sdkre's robot physics beside MuJoCo's `rollout` (C, one thread) in one run, per simulated
second, on one core: the ant, the humanoid and the Shadow hand with its cube.

Rounds alternate the engines (sdkre articulated, sdkre rapier, MuJoCo), so a busy machine slows
all three alike; the medians over the rounds are printed, with the articulated engine's ratio to
MuJoCo's. MuJoCo steps Gymnasium's Ant-v5 and Humanoid-v5 and gymnasium-robotics'
manipulate_block.xml (the hand and a block) from `mujoco.rollout` with random controls, resets
at chunk boundaries; sdkre steps its own ant, humanoid and shadow-hand with the `step_speed`
example (random actions, resets included).

    pip install mujoco 'gymnasium[mujoco]' gymnasium-robotics
    cargo build --release -p sdkre-tasks --example step_speed
    python tasks/benches/physics_speed.py [--envs 64] [--rounds 3] [--threads 1] [--json]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "MUJOCO_NUM_THREADS"):
    os.environ[_v] = "1"

import numpy as np  # noqa: E402
import mujoco  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)
import mujoco_speed  # noqa: E402

STEP_SPEED = os.path.join(ROOT, "target", "release", "examples", "step_speed")


def sdkre(task, engine, envs, threads, steps):
    env = dict(os.environ, SDKRE_PHYSICS=engine)
    out = subprocess.run(
        [STEP_SPEED, task, str(envs), str(threads), str(steps)],
        env=env, check=True, capture_output=True, text=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])["sim_secs_per_sec"]


def mujoco_env(env_id, envs, seconds):
    steps, secs, _, _, dt = mujoco_speed.run_rollout(env_id, envs, 2000, seconds, 5)
    return steps / secs * dt


def mujoco_hand(envs, seconds, chunk=5):
    from mujoco import rollout as mj_rollout
    import gymnasium_robotics

    xml = os.path.join(os.path.dirname(gymnasium_robotics.__file__),
                       "envs", "assets", "hand", "manipulate_block.xml")
    m = mujoco.MjModel.from_xml_path(xml)
    control_dt = 1.0 / 60.0
    fs = max(1, round(control_dt / m.opt.timestep))
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m, spec)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    state = np.empty((envs, nstate))
    for i in range(envs):
        mujoco.mj_getState(m, d, state[i], spec)
    lo, hi = m.actuator_ctrlrange[:, 0], m.actuator_ctrlrange[:, 1]
    rng = np.random.default_rng(1)
    out = np.empty((envs, chunk * fs, nstate))
    runner = mj_rollout.Rollout(nthread=0)
    steps = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        acts = rng.uniform(lo, hi, size=(envs, chunk, m.nu))
        ctrl = np.repeat(acts, fs, axis=1)
        runner.rollout(m, d, state, ctrl, nstep=chunk * fs, state=out, skip_checks=False)
        state = out[:, -1, :].copy()
        steps += envs * chunk
    secs = time.perf_counter() - start
    runner.close()
    return steps / secs * fs * m.opt.timestep


ROBOTS = [
    ("ant", lambda e, s: mujoco_env("Ant-v5", e, s), 400),
    ("humanoid", lambda e, s: mujoco_env("Humanoid-v5", e, s), 150),
    ("shadow-hand", mujoco_hand, 100),
]


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=64)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--seconds", type=float, default=5.0, help="MuJoCo's timed loop per round")
    p.add_argument("--robots", default="ant,humanoid,shadow-hand")
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    chosen = [r for r in ROBOTS if r[0] in a.robots.split(",")]
    results = {}
    for name, mj, steps in chosen:
        runs = {"articulated": [], "rapier": [], "mujoco": []}
        for _ in range(a.rounds):
            runs["articulated"].append(sdkre(name, "articulated", a.envs, a.threads, steps * 4))
            runs["rapier"].append(sdkre(name, "rapier", a.envs, a.threads, steps))
            runs["mujoco"].append(mj(a.envs, a.seconds))
        med = {k: statistics.median(v) for k, v in runs.items()}
        results[name] = {"runs": runs, "median": med,
                         "articulated_over_mujoco": med["articulated"] / med["mujoco"],
                         "rapier_over_mujoco": med["rapier"] / med["mujoco"]}
    if a.json:
        print(json.dumps({"envs": a.envs, "threads": a.threads, "results": results}, indent=1))
        return
    print(f"{'robot':<12} {'articulated':>12} {'rapier':>9} {'MuJoCo':>9} {'art/MuJoCo':>11} {'rapier/MuJoCo':>14}"
          f"   (simulated s per s, {a.envs} envs, {a.threads} thread(s), median of {a.rounds})")
    for name, r in results.items():
        m = r["median"]
        print(f"{name:<12} {m['articulated']:>12.1f} {m['rapier']:>9.1f} {m['mujoco']:>9.1f}"
              f" {r['articulated_over_mujoco']:>11.2f} {r['rapier_over_mujoco']:>14.2f}")


if __name__ == "__main__":
    main()
