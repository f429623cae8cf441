"""The training log SD-KRE scores units from, written by a trainer of your own.

A task file's `[trainer]` command trains each candidate with your code (Stable-Baselines3,
rl_games, Isaac Lab, ...). sdkre runs it with the candidate's component and a directory; the
command loads the component with `sdkre.load`, trains, and writes one row per iteration through
`TrainingLog`, which checks every row as it is written:

    reward = sdkre.load(args.reward, args.task)   # the task file: `{task}` in the command
    with sdkre.TrainingLog(args.out, reward) as log:
        for it in range(iterations):
            ...  # train; call reward.compute on each step's (n_envs, row_width) batch
            log.write(env_steps=steps_so_far, tps=task_score, total_reward=mean_total,
                      units={name: mean for name, mean in unit_means.items()})

`tps` is the task's ground-truth performance score (never the candidate's own reward); `units`
has every unit the reward reports (`reward.units`), each the mean over the iteration's
env-steps. A numpy array is taken as its mean.
"""

import json
import math
import numbers
import os


class TrainingLogError(ValueError):
    """A row that is not a training-log row of this reward."""


def _number(what, v):
    try:
        import numpy as np

        if isinstance(v, np.ndarray):
            if v.size == 0:
                raise TrainingLogError(f"{what} is an empty array")
            v = float(v.mean())
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise TrainingLogError(f"{what} is {v!r}, not a number")
    v = float(v)
    if not math.isfinite(v):
        raise TrainingLogError(f"{what} is {v}; it must be finite")
    return v


class TrainingLog:
    """Writes `OUT/log.jsonl` for sdkre, one checked row per `write`."""

    def __init__(self, out, reward=None, units=None):
        if units is None:
            if reward is None:
                raise TrainingLogError("give the reward (sdkre.load(...)) or its unit names")
            units = reward.units
        self.units = list(units)
        os.makedirs(out, exist_ok=True)
        self.path = os.path.join(out, "log.jsonl")
        self._file = open(self.path, "w", encoding="utf-8")
        self.iteration = 0
        self._env_steps = 0

    def write(self, env_steps, tps, total_reward, units, **extra):
        """Appends the row of the next iteration. `env_steps` counts every env-step so far and
        increases; `extra` keys (losses, say) are kept in the row as they are."""
        if isinstance(env_steps, bool) or not isinstance(env_steps, numbers.Integral):
            raise TrainingLogError(f"env_steps is {env_steps!r}, not an integer")
        env_steps = int(env_steps)
        if env_steps <= self._env_steps:
            raise TrainingLogError(
                f"env_steps {env_steps} after {self._env_steps}: it counts every env-step so far "
                "and must increase"
            )
        row = {
            "iteration": self.iteration + 1,
            "env_steps": env_steps,
            "tps": _number("tps", tps),
            "total_reward": _number("total_reward", total_reward),
        }
        names = set(units)
        missing = [u for u in self.units if u not in names]
        other = sorted(n for n in names if n not in self.units)
        if missing or other:
            raise TrainingLogError(
                f"units must be exactly the reward's {self.units}: missing {missing}, "
                f"not the reward's {other}"
            )
        row["units"] = {u: _number(f"unit `{u}`", units[u]) for u in self.units}
        for k, v in extra.items():
            if k in row:
                raise TrainingLogError(f"`{k}` is a column of its own; pass it by name")
            row[k] = v
        line = json.dumps(row, allow_nan=False)
        self._file.write(line + "\n")
        self._file.flush()
        self.iteration += 1
        self._env_steps = env_steps

    def close(self):
        if not self._file.closed:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
