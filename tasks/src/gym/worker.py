"""The Python side of a Gymnasium task: a batch of Gymnasium environments stepped for sdkre's
trainer, over this process's stdin and stdout.

sdkre starts it (`python -c <this file>` with the interpreter named by the task file or
`SDKRE_PYTHON`); nothing here is meant to be called by hand. It needs gymnasium and numpy only,
not the rest of this package, so any interpreter with the user's environment installed can run
it. The environments are stepped one after another in this process, as gymnasium's
`SyncVectorEnv` steps them, but each is reset here as soon as its episode ends (the reward row
sdkre builds needs the last observation of the episode, and the policy the first of the next).

Protocol (little-endian):
- sdkre writes one JSON line: `id` and `kwargs` (or `make`, `module:callable`), `envs`,
  `max_episode_steps`, `info` (`[key, width]` pairs the reward reads), `tps_info` (a key, or null
  for the environment's reward) and `path` (directories to import from).
- This side answers one JSON line: `{"ok": true, "obs_shape", "act_shape", "act_low",
  "act_high", "dt", "max_episode_steps", "gymnasium"}` or `{"ok": false, "error": "..."}`; an
  infinite bound is `null` (JSON has no infinities).
- Then requests, each answered by a status byte (0, then the payload; 1, then a u32 length and
  a UTF-8 message):
  - `R` + envs u64 seeds: reset; answers envs x obs f32.
  - `E` + a u32 count + count x (u32 env, u64 seed): reset those envs; answers count x obs f32.
  - `S` + envs x act f32 (already in the action space's bounds): step; answers the post-step
    observations (envs x obs f32), the `info` values (envs x sum of widths f32), the
    environment's rewards (envs f32), the TPS values (envs f32), terminated (envs u8),
    truncated (envs u8), and the next observations (envs x obs f32, after any reset).
  - `Q`: quit.
"""

import json
import struct
import sys
import traceback


def _fail(out, message):
    data = message.encode("utf-8", "replace")
    out.write(b"\x01" + struct.pack("<I", len(data)) + data)
    out.flush()


def _read_exact(inp, n):
    buf = inp.read(n)
    if buf is None or len(buf) != n:
        sys.exit(0)  # sdkre went away
    return buf


def _make(cfg):
    import gymnasium as gym

    for p in cfg.get("path") or []:
        if p not in sys.path:
            sys.path.insert(0, p)
    kwargs = dict(cfg.get("kwargs") or {})
    if cfg.get("make"):
        import importlib

        mod, _, fn = cfg["make"].partition(":")
        if not fn:
            raise ValueError(f"make = {cfg['make']!r}: write `module:callable`")
        factory = getattr(importlib.import_module(mod), fn)
        return [factory(**kwargs) for _ in range(cfg["envs"])], gym
    return [
        gym.make(cfg["id"], max_episode_steps=cfg["max_episode_steps"], **kwargs)
        for _ in range(cfg["envs"])
    ], gym


def _hello(envs, gym, cfg):
    from gymnasium import spaces

    env = envs[0]
    if not isinstance(env.action_space, spaces.Box):
        raise ValueError(
            f"the action space is {env.action_space}; sdkre's PPO needs a Box of continuous actions"
        )
    if not isinstance(env.observation_space, spaces.Box):
        raise ValueError(
            f"the observation space is {env.observation_space}; sdkre needs a Box "
            "(wrap the environment in gymnasium.wrappers.FlattenObservation)"
        )
    spec = getattr(env, "spec", None)
    dt = getattr(env.unwrapped, "dt", None)
    return {
        "ok": True,
        "obs_shape": list(env.observation_space.shape),
        "act_shape": list(env.action_space.shape),
        "act_low": [_finite(x) for x in env.action_space.low.reshape(-1)],
        "act_high": [_finite(x) for x in env.action_space.high.reshape(-1)],
        "dt": float(dt) if dt is not None else None,
        "max_episode_steps": getattr(spec, "max_episode_steps", None),
        "gymnasium": gym.__version__,
    }


def _finite(x):
    import math

    x = float(x)
    return x if math.isfinite(x) else None


def _value(info, key, width, what):
    import numpy as np

    if key not in info:
        have = ", ".join(sorted(map(str, info))) or "none"
        raise KeyError(f"{what}: the step's info has no key `{key}` (its keys: {have})")
    v = np.asarray(info[key], dtype=np.float32).reshape(-1)
    if v.size != width:
        raise ValueError(f"{what}: info[`{key}`] has {v.size} values, the task file says {width}")
    return v


def main():
    import numpy as np

    inp, out = sys.stdin.buffer, sys.stdout.buffer
    # Anything the environments print goes to stderr, never into the protocol.
    sys.stdout = sys.stderr
    cfg = json.loads(inp.readline())
    try:
        envs, gym = _make(cfg)
        hello = _hello(envs, gym, cfg)
    except Exception as e:  # noqa: BLE001 - every failure is reported to sdkre
        msg = f"{type(e).__name__}: {e}"
        out.write((json.dumps({"ok": False, "error": msg}) + "\n").encode())
        out.flush()
        return
    out.write((json.dumps(hello) + "\n").encode())
    out.flush()
    n = len(envs)
    obs_dim = int(np.prod(hello["obs_shape"]))
    act_dim = int(np.prod(hello["act_shape"]))
    act_shape = tuple(hello["act_shape"])
    info = [(k, int(w)) for k, w in cfg.get("info") or []]
    info_w = sum(w for _, w in info)
    tps_key = cfg.get("tps_info")
    limit = cfg.get("max_episode_steps") or 0
    steps = [0] * n
    while True:
        op = _read_exact(inp, 1)
        try:
            if op == b"R":
                seeds = struct.unpack(f"<{n}Q", _read_exact(inp, 8 * n))
                first = np.zeros((n, obs_dim), np.float32)
                for i, env in enumerate(envs):
                    o, _ = env.reset(seed=int(seeds[i]) % (2**63))
                    first[i] = np.asarray(o, np.float32).reshape(-1)
                    steps[i] = 0
                out.write(b"\x00" + first.tobytes())
            elif op == b"E":
                (count,) = struct.unpack("<I", _read_exact(inp, 4))
                first = np.zeros((count, obs_dim), np.float32)
                for k in range(count):
                    i, seed = struct.unpack("<IQ", _read_exact(inp, 12))
                    o, _ = envs[i].reset(seed=int(seed) % (2**63))
                    first[k] = np.asarray(o, np.float32).reshape(-1)
                    steps[i] = 0
                out.write(b"\x00" + first.tobytes())
            elif op == b"S":
                acts = np.frombuffer(_read_exact(inp, 4 * n * act_dim), "<f4").reshape(n, act_dim)
                last = np.zeros((n, obs_dim), np.float32)
                extra = np.zeros((n, info_w), np.float32)
                rew = np.zeros(n, np.float32)
                tps = np.zeros(n, np.float32)
                term = np.zeros(n, np.uint8)
                trunc = np.zeros(n, np.uint8)
                nxt = np.zeros((n, obs_dim), np.float32)
                for i, env in enumerate(envs):
                    o, r, te, tr, inf = env.step(acts[i].reshape(act_shape).astype(env.action_space.dtype))
                    steps[i] += 1
                    tr = tr or (limit > 0 and steps[i] >= limit)
                    last[i] = np.asarray(o, np.float32).reshape(-1)
                    at = 0
                    for k, w in info:
                        extra[i, at : at + w] = _value(inf, k, w, "an [[extra]] field")
                        at += w
                    rew[i] = float(r)
                    tps[i] = float(r) if tps_key is None else _value(inf, tps_key, 1, "[tps]")[0]
                    term[i], trunc[i] = bool(te), bool(tr)
                    if te or tr:
                        o, _ = env.reset()
                        steps[i] = 0
                    nxt[i] = np.asarray(o, np.float32).reshape(-1)
                out.write(
                    b"\x00"
                    + last.tobytes()
                    + extra.tobytes()
                    + rew.tobytes()
                    + tps.tobytes()
                    + term.tobytes()
                    + trunc.tobytes()
                    + nxt.tobytes()
                )
            elif op == b"Q":
                return
            else:
                _fail(out, f"unknown request {op!r}")
                return
            out.flush()
        except Exception as e:  # noqa: BLE001 - every failure is reported to sdkre
            tb = traceback.format_exc().strip().splitlines()[-6:]
            _fail(out, f"{type(e).__name__}: {e}\n" + "\n".join(tb))


if __name__ == "__main__":
    main()
