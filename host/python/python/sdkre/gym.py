"""A Gymnasium wrapper that replaces an environment's reward with a sandboxed sdkre reward.

    env = sdkre.gym.SandboxedReward(gym.make("CartPole-v1"), reward, to_row)

`to_row(obs, action, env)` returns the reward row (a sequence of `reward.row_width` floats, laid
out as `sdkre.task_layout(reward.task)` says) for the observation after the step and the action
taken. The step's reward becomes the sandboxed total; `info["sdkre_units"]` holds every unit's
value and `info["sdkre_env_reward"]` the environment's own reward.
"""

import numpy as np

try:
    import gymnasium
except ImportError as e:  # pragma: no cover - depends on the installation
    raise ImportError(
        "sdkre.gym needs gymnasium: pip install 'sdkre[gym]' (or pip install gymnasium)"
    ) from e


class SandboxedReward(gymnasium.Wrapper):
    """Replaces `env`'s reward with `reward` computed on `to_row(obs, action, env)`."""

    def __init__(self, env, reward, to_row):
        super().__init__(env)
        self.reward = reward
        self.to_row = to_row
        self._row = np.zeros((1, reward.row_width), dtype=np.float32)

    def step(self, action):
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        row = np.asarray(self.to_row(obs, action, self.env), dtype=np.float32)
        if row.shape != (self.reward.row_width,):
            raise ValueError(
                f"to_row returned shape {row.shape}; the reward reads rows of "
                f"{self.reward.row_width} values"
            )
        self._row[0] = row
        total, units = self.reward.compute(self._row)
        info = dict(info)
        info["sdkre_units"] = {name: float(v[0]) for name, v in units.items()}
        info["sdkre_env_reward"] = env_reward
        return obs, float(total[0]), terminated, truncated, info
