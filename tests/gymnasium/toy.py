"""A small Gymnasium environment for sdkre's tests: a point pushed along a line.

Observation: position, velocity, a constant 0.5, the step count. Action: one force in
[-act_high, act_high]. `info` carries a constant (`secret`), the step count (`score`) and the
action as the environment received it (`applied`), so the tests can check what sdkre sends and
reads. `fail_at` makes `step` raise at that step of the environment's life; `obs_size` changes the observation's size.
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class Toy(gym.Env):
    def __init__(self, obs_size=4, fail_at=None, act_high=2.0):
        self.observation_space = spaces.Box(-np.inf, np.inf, (obs_size,), np.float32)
        act_high = float(act_high)  # "inf" from a task file gives an unbounded space
        self.action_space = spaces.Box(-act_high, act_high, (1,), np.float32)
        self.obs_size = obs_size
        self.fail_at = fail_at
        self.t = 0
        self.steps = 0
        self.x = 0.0
        self.v = 0.0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        self.x = float(self.np_random.uniform(-1.0, 1.0))
        self.v = 0.0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        self.steps += 1
        if self.fail_at is not None and self.steps >= self.fail_at:
            raise RuntimeError(f"boom at step {self.steps}")
        a = float(np.asarray(action).reshape(-1)[0])
        self.v = 0.1 * a
        self.x += self.v
        info = {"secret": 2.5, "score": float(self.t), "applied": a}
        return self._obs(), -abs(self.x), abs(self.x) > 5.0, False, info

    def _obs(self):
        o = np.zeros(self.obs_size, np.float32)
        o[:4] = [self.x, self.v, 0.5, self.t][: min(4, self.obs_size)]
        return o


def make(**kwargs):
    return Toy(**kwargs)
