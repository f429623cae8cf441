"""A trainer of the tests' own for a task file's `[trainer]` command: it loads the candidate's
component with `sdkre.load(reward, task_file)`, "trains" on random rows of the task's layout
(the reward is called on every batch; the TPS rises with the iterations), and writes its log
with `sdkre.TrainingLog`.

`--mode` makes it fail the ways a real trainer can: `crash` (raises after one row), `hang`
(sleeps past any limit), `nolog` (exits 0 without a log), `badrow` (writes a row without the
reward's units, around TrainingLog).
"""

import argparse
import json
import os
import sys
import time

import numpy as np

import sdkre

p = argparse.ArgumentParser()
p.add_argument("--reward", required=True)
p.add_argument("--task", required=True)
p.add_argument("--out", required=True)
p.add_argument("--steps", type=int, required=True)
p.add_argument("--seed", type=int, required=True)
p.add_argument("--mode", default="ok")
a = p.parse_args()

reward = sdkre.load(a.reward, a.task)
print(f"trainer: {reward.task}, units {reward.units}, {a.steps} steps, seed {a.seed}")
if a.mode == "hang":
    time.sleep(600)
if a.mode == "nolog":
    sys.exit(0)
if a.mode == "badrow":
    os.makedirs(a.out, exist_ok=True)
    with open(os.path.join(a.out, "log.jsonl"), "w") as f:
        f.write(json.dumps({"iteration": 1, "env_steps": 64, "tps": 1.0, "total_reward": 0.0, "units": {}}) + "\n")
    sys.exit(0)

rng = np.random.default_rng(a.seed)
batch = 64
with sdkre.TrainingLog(a.out, reward) as log:
    for it in range(max(1, a.steps // batch)):
        rows = rng.uniform(-1.0, 1.0, (batch, reward.row_width)).astype(np.float32)
        total, units = reward.compute(rows)
        log.write(
            env_steps=(it + 1) * batch,
            tps=float(it + 1),
            total_reward=float(total.mean()),
            units={k: float(v.mean()) for k, v in units.items()},
        )
        if a.mode == "crash":
            print("about to fail", file=sys.stderr)
            raise RuntimeError("the trainer crashed on purpose")
