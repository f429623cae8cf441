#!/usr/bin/env python3
"""MuJoCo (via Gymnasium Ant-v5 / Humanoid-v5) stepping speed on one core.

Reference numbers to set beside sdkre's own rapier3d Ant and Humanoid, which
report env-steps per second per core at 1, 64 and 1024 environments.

Standalone: stdlib + gymnasium + numpy (mujoco comes with gymnasium[mujoco]).

    python3 -m venv .venv
    .venv/bin/pip install 'gymnasium[mujoco]'
    .venv/bin/python tasks/benches/mujoco_speed.py            # table
    .venv/bin/python tasks/benches/mujoco_speed.py --json     # JSON
    ... --steps 20000 --envs 1,64 --env-ids Ant-v5 --modes loop,sync,raw,rollout

What is timed: only the step loop (env creation, the seeded first reset and a
short warm-up are excluded). Auto-resets on termination/truncation happen
inside the timed loop, as they would in training. Actions are drawn uniformly
within the action-space bounds from a seeded numpy Generator; drawing them is
inside the timed loop too (one vectorised draw per batch step).

Modes (one row per env id x mode x batch size):
  loop     N gym.make() envs stepped by a plain Python loop (N=1: the plain
           env). The cheapest way Gymnasium can step N envs in one process.
  sync     gymnasium.vector.SyncVectorEnv (single process, autoreset SAME_STEP
           so every counted env-step is a real physics step), N > 1 only
           unless asked. Adds batching of obs/rewards into arrays.
  raw      physics only: N (MjModel, MjData) pairs from the same XML, a Python
           loop of mujoco.mj_step(m, d, nstep=frame_skip) with the action as
           ctrl, reset (gym-like noise) when the torso z leaves the healthy
           range. No observation, no reward. Shows Gymnasium's overhead.
  rollout  physics only, in C: mujoco.rollout (single thread, the calling one)
           over the N-batch, in chunks of --rollout-chunk env-steps; unhealthy
           envs are reset only at chunk boundaries. The floor of MuJoCo's cost
           without any Python per step.

Env-steps/s is total env-steps / wall seconds (cpu_secs, the process CPU time
over the same loop, is kept too: below ~90% of wall time the machine was busy); sim_secs_per_sec is
env-steps/s x dt (dt = frame_skip x timestep = 0.05 s Ant-v5, 0.015 s
Humanoid-v5). Everything runs on one thread: the *_NUM_THREADS variables are
set before numpy/mujoco are imported, and the process is pinned to one CPU
(--cpu, default the last one), so "per second" is also "per core".
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
           "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "BLIS_NUM_THREADS",
           "MUJOCO_NUM_THREADS"):
    os.environ[_v] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

try:
    import numpy as np
    import gymnasium as gym
    import mujoco
except ImportError as exc:  # pragma: no cover - depends on the machine
    sys.stderr.write(
        f"mujoco_speed.py: missing dependency ({exc}).\n"
        "Install with:  pip install 'gymnasium[mujoco]'\n"
        "(for example: python3 -m venv .venv && "
        "  .venv/bin/pip install 'gymnasium[mujoco]')\n")
    sys.exit(2)

SEED = 12345
ALL_MODES = ("loop", "sync", "raw", "rollout")


# --------------------------------------------------------------------------
# machine description
# --------------------------------------------------------------------------
def machine_info():
    cpu = platform.processor() or "unknown"
    flags = ""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name") and cpu in ("unknown", "", platform.machine()):
                    cpu = line.split(":", 1)[1].strip()
                if line.startswith("flags") and not flags:
                    fl = line.split(":", 1)[1].split()
                    flags = " ".join(x for x in ("avx2", "avx512f", "fma") if x in fl)
    except OSError:
        pass
    mhz = None
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("cpu MHz"):
                    mhz = float(line.split(":", 1)[1])
                    break
    except (OSError, ValueError):
        pass
    return {
        "cpu": cpu,
        "cpu_mhz": mhz,
        "cpu_flags": flags,
        "nproc": os.cpu_count(),
        "affinity": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "loadavg": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "gymnasium": gym.__version__,
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
    }


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------
def make_env(env_id):
    # The standard user path: gym.make adds TimeLimit(1000), OrderEnforcing and
    # the passive env checker (which only checks the first step/reset).
    return gym.make(env_id)


def action_bounds(space):
    return (np.asarray(space.low, dtype=np.float64),
            np.asarray(space.high, dtype=np.float64))


def batch_steps_for(total_steps, n_envs):
    return max(1, math.ceil(total_steps / n_envs))


def healthy_range(env_id, unwrapped):
    r = getattr(unwrapped, "_healthy_z_range", None)
    if r is not None:
        return float(r[0]), float(r[1])
    return (0.2, 1.0) if env_id.startswith("Ant") else (1.0, 2.0)


def reset_noise_scale(unwrapped):
    return float(getattr(unwrapped, "_reset_noise_scale", 0.1))


# --------------------------------------------------------------------------
# timed loops; each returns (env_steps, seconds, episodes_finished)
# --------------------------------------------------------------------------
def run_loop(env_id, n_envs, total_steps, min_secs):
    envs = [make_env(env_id) for _ in range(n_envs)]
    for i, e in enumerate(envs):
        e.reset(seed=SEED + i)
        e.action_space.seed(SEED + i)
    low, high = action_bounds(envs[0].action_space)
    rng = np.random.default_rng(SEED)
    dt = float(envs[0].unwrapped.dt)

    def step_batch():
        acts = rng.uniform(low, high, size=(n_envs, low.shape[0])).astype(np.float32)
        done = 0
        for e, a in zip(envs, acts):
            _obs, _r, term, trunc, _info = e.step(a)
            if term or trunc:
                e.reset()
                done += 1
        return done

    for _ in range(2):  # warm-up (first step goes through the env checker)
        step_batch()
    nb = batch_steps_for(total_steps, n_envs)
    steps = 0
    episodes = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        for _ in range(nb):
            episodes += step_batch()
        steps += nb * n_envs
        secs = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if secs >= min_secs:
            break
    for e in envs:
        e.close()
    return steps, secs, cpu, episodes, dt


def run_sync(env_id, n_envs, total_steps, min_secs):
    from gymnasium.vector import AutoresetMode, SyncVectorEnv
    venv = SyncVectorEnv([lambda: make_env(env_id) for _ in range(n_envs)],
                         autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=SEED)
    low, high = action_bounds(venv.single_action_space)
    rng = np.random.default_rng(SEED)
    dt = float(venv.envs[0].unwrapped.dt)

    def step_batch():
        acts = rng.uniform(low, high, size=(n_envs, low.shape[0])).astype(np.float32)
        _obs, _r, term, trunc, _info = venv.step(acts)
        return int(np.count_nonzero(term | trunc))

    for _ in range(2):
        step_batch()
    nb = batch_steps_for(total_steps, n_envs)
    steps = 0
    episodes = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        for _ in range(nb):
            episodes += step_batch()
        steps += nb * n_envs
        secs = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if secs >= min_secs:
            break
    venv.close()
    return steps, secs, cpu, episodes, dt


class _RawBatch:
    """N (MjModel, MjData) built from the env's own XML, no Gymnasium."""

    def __init__(self, env_id, n_envs):
        env = make_env(env_id)
        u = env.unwrapped
        self.frame_skip = int(u.frame_skip)
        self.dt = float(u.dt)
        self.zmin, self.zmax = healthy_range(env_id, u)
        self.noise = reset_noise_scale(u)
        self.humanoid = env_id.startswith("Humanoid")
        self.low, self.high = action_bounds(env.action_space)
        xml = u.fullpath
        env.close()
        self.model = mujoco.MjModel.from_xml_path(xml)
        self.models = [self.model] * n_envs  # same model, like N identical envs
        self.datas = [mujoco.MjData(self.model) for _ in range(n_envs)]
        self.rng = np.random.default_rng(SEED)
        for d in self.datas:
            self.reset(d)

    def reset(self, d):
        m = self.model
        mujoco.mj_resetData(m, d)
        s = self.noise
        d.qpos[:] = m.qpos0 + self.rng.uniform(-s, s, m.nq)
        if self.humanoid:
            d.qvel[:] = self.rng.uniform(-s, s, m.nv)
        else:
            d.qvel[:] = s * self.rng.standard_normal(m.nv)
        mujoco.mj_forward(m, d)

    def healthy(self, z):
        return self.zmin < z < self.zmax if self.humanoid else self.zmin <= z <= self.zmax


def run_raw(env_id, n_envs, total_steps, min_secs):
    b = _RawBatch(env_id, n_envs)
    m, datas, fs = b.model, b.datas, b.frame_skip
    rng = np.random.default_rng(SEED)
    nu = b.low.shape[0]
    ep_len = [0] * n_envs

    def step_batch():
        acts = rng.uniform(b.low, b.high, size=(n_envs, nu))
        done = 0
        for i, d in enumerate(datas):
            d.ctrl[:] = acts[i]
            mujoco.mj_step(m, d, fs)
            ep_len[i] += 1
            if not b.healthy(d.qpos[2]) or ep_len[i] >= 1000:
                b.reset(d)
                ep_len[i] = 0
                done += 1
        return done

    for _ in range(2):
        step_batch()
    nb = batch_steps_for(total_steps, n_envs)
    steps = episodes = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        for _ in range(nb):
            episodes += step_batch()
        steps += nb * n_envs
        secs = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if secs >= min_secs:
            break
    return steps, secs, cpu, episodes, b.dt


def run_rollout(env_id, n_envs, total_steps, min_secs, chunk):
    from mujoco import rollout as mj_rollout
    b = _RawBatch(env_id, n_envs)
    m, fs = b.model, b.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(m, spec)
    # Index of qpos[2] in the full-physics state vector: [time, qpos, qvel, ...].
    zidx = 1 + 2
    state0 = np.empty((n_envs, nstate))
    for i, d in enumerate(b.datas):
        mujoco.mj_getState(m, d, state0[i], spec)
    data = mujoco.MjData(m)  # one MjData -> runs on the calling thread
    nu = b.low.shape[0]
    rng = np.random.default_rng(SEED)
    out_state = np.empty((n_envs, chunk * fs, nstate))
    ep_len = np.zeros(n_envs, dtype=np.int64)
    runner = mj_rollout.Rollout(nthread=0)

    def step_chunk(state):
        acts = rng.uniform(b.low, b.high, size=(n_envs, chunk, nu))
        ctrl = np.repeat(acts, fs, axis=1)  # hold each action for frame_skip substeps
        runner.rollout(m, data, state, ctrl, nstep=chunk * fs, state=out_state,
                       skip_checks=False)
        state = out_state[:, -1, :].copy()
        ep_len[:] += chunk
        z = state[:, zidx]
        if b.humanoid:
            bad = ~((z > b.zmin) & (z < b.zmax))
        else:
            bad = ~((z >= b.zmin) & (z <= b.zmax))
        bad |= ep_len >= 1000
        idx = np.flatnonzero(bad)
        for i in idx:  # reset like the env would (noise), at chunk boundaries only
            d = b.datas[i]
            b.reset(d)
            mujoco.mj_getState(m, d, state[i], spec)
            ep_len[i] = 0
        return state, len(idx)

    state, _ = step_chunk(state0)  # warm-up
    nb = max(1, math.ceil(total_steps / (n_envs * chunk)))
    steps = episodes = 0
    t0 = time.perf_counter()
    c0 = time.process_time()
    while True:
        for _ in range(nb):
            state, done = step_chunk(state)
            episodes += done
        steps += nb * n_envs * chunk
        secs = time.perf_counter() - t0
        cpu = time.process_time() - c0
        if secs >= min_secs:
            break
    runner.close()
    return steps, secs, cpu, episodes, b.dt


def _enum_name(enum, value, prefix):
    for k in dir(enum):
        if k.startswith(prefix) and int(getattr(enum, k)) == int(value):
            return k[len(prefix):]
    return str(int(value))


# --------------------------------------------------------------------------
# episode statistics (context, not timed)
# --------------------------------------------------------------------------
def episode_stats(env_id, episodes, max_steps=1000):
    env = make_env(env_id)
    low, high = action_bounds(env.action_space)
    rng = np.random.default_rng(SEED)
    lengths = []
    truncated = 0
    env.reset(seed=SEED)
    for _ in range(episodes):
        n = 0
        while True:
            a = rng.uniform(low, high).astype(np.float32)
            _o, _r, term, trunc, _i = env.step(a)
            n += 1
            if term or trunc or n >= max_steps:
                break
        lengths.append(n)
        if not term:
            truncated += 1
        env.reset()
    u = env.unwrapped
    info = {
        "env": env_id,
        "episodes": episodes,
        "mean_len": float(np.mean(lengths)),
        "median_len": float(np.median(lengths)),
        "min_len": int(np.min(lengths)),
        "max_len": int(np.max(lengths)),
        "frac_reached_1000": truncated / episodes,
        "obs_dim": int(env.observation_space.shape[0]),
        "act_dim": int(env.action_space.shape[0]),
        "action_low": float(np.min(low)),
        "action_high": float(np.max(high)),
        "frame_skip": int(u.frame_skip),
        "timestep": float(u.model.opt.timestep),
        "dt": float(u.dt),
        "max_episode_steps": env.spec.max_episode_steps,
        "healthy_z_range": list(healthy_range(env_id, u)),
        "nq": int(u.model.nq),
        "nv": int(u.model.nv),
        "nu": int(u.model.nu),
        "nbody": int(u.model.nbody),
        "integrator": _enum_name(mujoco.mjtIntegrator, u.model.opt.integrator, "mjINT_"),
        "solver": _enum_name(mujoco.mjtSolver, u.model.opt.solver, "mjSOL_"),
        "iterations": int(u.model.opt.iterations),
        "cone": _enum_name(mujoco.mjtCone, u.model.opt.cone, "mjCONE_"),
    }
    env.close()
    return info


# --------------------------------------------------------------------------
def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=20000,
                   help="env-steps per measurement (rounded up to whole batch steps; "
                        "default 20000)")
    p.add_argument("--min-secs", type=float, default=0.0,
                   help="repeat the --steps budget until at least this many seconds "
                        "have passed (default 0)")
    p.add_argument("--envs", default="1,64,1024",
                   help="comma-separated batch sizes (default 1,64,1024)")
    p.add_argument("--env-ids", default="Ant-v5,Humanoid-v5")
    p.add_argument("--modes", default="loop,sync",
                   help="comma-separated of: " + ",".join(ALL_MODES) + " (default loop,sync)")
    p.add_argument("--sync-at-1", action="store_true",
                   help="also run the sync mode at N=1")
    p.add_argument("--rollout-chunk", type=int, default=5,
                   help="env-steps per mujoco.rollout call (rollout mode; default 5: "
                        "Humanoid falls in ~20-25 steps, so longer chunks leave fallen "
                        "bodies on the floor longer than the env would)")
    p.add_argument("--cpu", type=int, default=None,
                   help="CPU to pin to (default: the last one allowed); -1 = don't pin")
    p.add_argument("--episode-stats", type=int, default=0, metavar="EPISODES",
                   help="also report episode lengths under random actions over this "
                        "many episodes per env (default 0 = skip)")
    p.add_argument("--json", action="store_true", help="print a JSON document instead of a table")
    p.add_argument("--json-out", metavar="FILE", default=None,
                   help="also write the JSON document to FILE (the table still prints)")
    args = p.parse_args(argv)

    if hasattr(os, "sched_setaffinity"):
        allowed = sorted(os.sched_getaffinity(0))
        cpu = allowed[-1] if args.cpu is None else args.cpu
        if cpu >= 0:
            os.sched_setaffinity(0, {cpu})

    env_ids = [s.strip() for s in args.env_ids.split(",") if s.strip()]
    sizes = [int(s) for s in args.envs.split(",") if s.strip()]
    modes = [s.strip() for s in args.modes.split(",") if s.strip()]
    for mo in modes:
        if mo not in ALL_MODES:
            p.error(f"unknown mode {mo!r}; choose from {', '.join(ALL_MODES)}")

    machine = machine_info()
    log = sys.stderr if args.json else sys.stdout
    if not args.json:
        print(f"# machine: {machine['cpu']} @ {machine['cpu_mhz']} MHz [{machine['cpu_flags']}], "
              f"nproc={machine['nproc']}, pinned to cpu {machine['affinity']}, "
              f"loadavg {machine['loadavg']}")
        print(f"# python {machine['python']}, gymnasium {machine['gymnasium']}, "
              f"mujoco {machine['mujoco']}, numpy {machine['numpy']}; one thread")
        hdr = (f"{'env':<12} {'mode':<8} {'n_envs':>6} {'steps':>9} {'secs':>7} "
               f"{'env_steps/s':>12} {'us/env-step':>11} {'dt':>6} {'sim_s/s':>10} {'episodes':>8} "
               f"{'cpu%':>6}")
        print(hdr)
        print("-" * len(hdr))

    results = []
    for env_id in env_ids:
        for mode in modes:
            for n in sizes:
                if mode == "sync" and n == 1 and not args.sync_at_1:
                    continue
                t_make = time.perf_counter()
                if mode == "loop":
                    steps, secs, cpu, eps, dt = run_loop(env_id, n, args.steps, args.min_secs)
                elif mode == "sync":
                    steps, secs, cpu, eps, dt = run_sync(env_id, n, args.steps, args.min_secs)
                elif mode == "raw":
                    steps, secs, cpu, eps, dt = run_raw(env_id, n, args.steps, args.min_secs)
                else:
                    steps, secs, cpu, eps, dt = run_rollout(env_id, n, args.steps, args.min_secs,
                                                       args.rollout_chunk)
                total = time.perf_counter() - t_make
                sps = steps / secs
                rec = {
                    "env": env_id,
                    "mode": mode,
                    "n_envs": n,
                    "steps": steps,
                    "secs": round(secs, 4),
                    "env_steps_per_sec": round(sps, 1),
                    "dt": dt,
                    "sim_secs_per_sec": round(sps * dt, 1),
                    "cpu_secs": round(cpu, 4),
                    "env_steps_per_cpu_sec": round(steps / cpu, 1) if cpu > 0 else None,
                    "episodes_finished": eps,
                    "setup_secs": round(total - secs, 3),
                    "loadavg_1m": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
                }
                results.append(rec)
                if args.json:
                    print(f"{env_id} {mode} n={n}: {sps:,.0f} env-steps/s", file=log, flush=True)
                else:
                    print(f"{env_id:<12} {mode:<8} {n:>6} {steps:>9} {secs:>7.2f} "
                          f"{sps:>12,.0f} {1e6 / sps:>11.1f} {dt:>6.3f} {sps * dt:>10,.1f} "
                          f"{eps:>8} {100 * cpu / secs:>5.0f}%", flush=True)

    stats = []
    if args.episode_stats > 0:
        for env_id in env_ids:
            s = episode_stats(env_id, args.episode_stats)
            stats.append(s)
            if not args.json:
                print(f"# {env_id}: obs {s['obs_dim']}, act {s['act_dim']} in "
                      f"[{s['action_low']}, {s['action_high']}], frame_skip {s['frame_skip']}, "
                      f"timestep {s['timestep']}, dt {s['dt']}, max_episode_steps "
                      f"{s['max_episode_steps']}, healthy_z {s['healthy_z_range']}, "
                      f"{s['integrator']}/{s['solver']}({s['iterations']} it)/{s['cone']}; random "
                      f"actions over {s['episodes']} episodes: mean length {s['mean_len']:.1f} "
                      f"(median {s['median_len']:.0f}, min {s['min_len']}, max {s['max_len']}), "
                      f"{100 * s['frac_reached_1000']:.0f}% reached 1000 steps")

    contended = [r for r in results if r["cpu_secs"] < 0.9 * r["secs"]]
    if contended:
        print(f"# WARNING: {len(contended)} measurement(s) got < 90% of a CPU (cpu% column / "
              "cpu_secs): the machine was busy, wall-time rates are pessimistic; "
              "env_steps_per_cpu_sec is the less disturbed figure.", file=log)
    doc = {"machine": machine, "args": vars(args), "results": results, "episode_stats": stats}
    if args.json:
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
