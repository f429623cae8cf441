#!/usr/bin/env python3
"""A position-driven hinge's response to a step in its target: sdkre (rapier3d) beside MuJoCo on
the same MJCF, in one run.

Two hinges, both about z so gravity does not load them, each driven by a <position> actuator:
  wrist   kp 5, joint damping 0.5, armature 0.005 (the Shadow hand's wrist), a 0.3 kg link
  finger  kp 1, joint damping 0.1, armature 0.001 (a Shadow hand finger), a 0.012 kg link
Control at 60 Hz with two physics steps of 1/120 s each (the Shadow hand task's timing). The
target steps from 0 to 1 rad at t = 0; both simulators record the angle every control step.

sdkre's side is `cargo run --release -p sdkre-tasks --example constant_action` on a task file
written here; MuJoCo's is mujoco from PyPI (`mj_step`, default Euler integrator, timestep 1/120).

    python3 -m venv .venv && .venv/bin/pip install mujoco
    .venv/bin/python tasks/benches/hinge_step.py          # a table
    .venv/bin/python tasks/benches/hinge_step.py --json   # the curves too
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import mujoco

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

MODEL = """<mujoco>
  <compiler angle="radian"/>
  <option timestep="{dt}"/>
  <worldbody>
    <body name="base" pos="0 0 0.5">
      <geom type="box" size="0.02 0.02 0.02" contype="0" conaffinity="0"/>
      <body name="link" pos="0 0 0">
        <joint name="j" type="hinge" axis="0 0 1" range="-2 2" damping="{damping}" armature="{armature}"/>
        <geom type="capsule" fromto="0 0 0 {length} 0 0" size="0.01" mass="{mass}" contype="0" conaffinity="0"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="j" joint="j" kp="{kp}" forcerange="-{force} {force}"/>
  </actuator>
</mujoco>
"""

TASK = """name = "hinge"
description = "One position-driven hinge."
model = "hinge.xml"
control_dt = {control_dt}
substeps = {substeps}
max_episode_steps = 100000
[tps]
kind = "steps"
doc = "steps"
[[obs]]
name = "q"
source = "joint_pos"
joints = ["j"]
doc = "the hinge's angle"
"""

CASES = {
    "wrist": dict(kp=5.0, damping=0.5, armature=0.005, mass=0.3, length=0.08, force=4.785),
    "finger": dict(kp=1.0, damping=0.1, armature=0.001, mass=0.012, length=0.025, force=0.7245),
}


def sdkre_curve(case, control_dt, substeps, steps, target):
    with tempfile.TemporaryDirectory() as d:
        with open(os.path.join(d, "hinge.xml"), "w") as f:
            f.write(MODEL.format(dt=control_dt / substeps, **case))
        with open(os.path.join(d, "hinge.toml"), "w") as f:
            f.write(TASK.format(control_dt=control_dt, substeps=substeps))
        # The action in [-1, 1] over the joint's range [-2, 2].
        a = (target + 2.0) / 4.0 * 2.0 - 1.0
        out = subprocess.run(
            ["cargo", "run", "--quiet", "--release", "-p", "sdkre-tasks", "--example",
             "constant_action", "--", os.path.join(d, "hinge.toml"), str(steps), repr(a)],
            cwd=ROOT, check=True, capture_output=True, text=True).stdout
    return [json.loads(line)[0] for line in out.splitlines()]


def mujoco_curve(case, control_dt, substeps, steps, target):
    m = mujoco.MjModel.from_xml_string(MODEL.format(dt=control_dt / substeps, **case))
    d = mujoco.MjData(m)
    d.ctrl[0] = target
    qs = [float(d.qpos[0])]
    for _ in range(steps):
        mujoco.mj_step(m, d, nstep=substeps)
        qs.append(float(d.qpos[0]))
    return qs


def figures(q, dt, target):
    def first(frac):
        for k, v in enumerate(q):
            if v >= frac * target:
                return k * dt
        return float("nan")
    return {
        "t50": first(0.5),
        "t90": first(0.9),
        "overshoot": max(q) / target - 1.0,
        "at_0.5s": q[min(len(q) - 1, round(0.5 / dt))],
        "final": q[-1],
    }


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--json", action="store_true")
    p.add_argument("--seconds", type=float, default=1.5)
    a = p.parse_args()
    control_dt, substeps, target = 1.0 / 60.0, 2, 1.0
    steps = round(a.seconds / control_dt)
    results = {}
    for name, case in CASES.items():
        ours = sdkre_curve(case, control_dt, substeps, steps, target)
        theirs = mujoco_curve(case, control_dt, substeps, steps, target)
        rms = (sum((x - y) ** 2 for x, y in zip(ours, theirs)) / len(ours)) ** 0.5
        results[name] = {
            "sdkre": figures(ours, control_dt, target),
            "mujoco": figures(theirs, control_dt, target),
            "rms_difference_rad": rms,
            "max_difference_rad": max(abs(x - y) for x, y in zip(ours, theirs)),
        }
        if a.json:
            results[name]["curves"] = {"sdkre": ours, "mujoco": theirs}
    if a.json:
        json.dump({"mujoco": mujoco.__version__, "cases": results}, sys.stdout, indent=1)
        return
    print(f"mujoco {mujoco.__version__}; step 0 -> {target} rad, control {1/control_dt:.0f} Hz, "
          f"{substeps} physics steps each")
    print(f"{'case':<8} {'sim':<7} {'t50 s':>7} {'t90 s':>7} {'overshoot':>9} {'q(0.5s)':>8} "
          f"{'q(end)':>7}")
    for name, r in results.items():
        for sim in ("sdkre", "mujoco"):
            f = r[sim]
            print(f"{name:<8} {sim:<7} {f['t50']:>7.3f} {f['t90']:>7.3f} {f['overshoot']:>9.3f} "
                  f"{f['at_0.5s']:>8.4f} {f['final']:>7.4f}")
        print(f"{'':<8} rms difference {r['rms_difference_rad']:.4f} rad, "
              f"max {r['max_difference_rad']:.4f} rad")


if __name__ == "__main__":
    main()
