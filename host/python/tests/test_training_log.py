"""sdkre.TrainingLog: the rows a trainer of one's own writes for sdkre, each checked."""

import json
import math

import numpy as np
import pytest

import sdkre


def rows(path):
    with open(path, encoding="utf-8") as f:
        return [json.loads(line) for line in f]


def test_rows_are_written_in_sdkres_log_format(tmp_path):
    with sdkre.TrainingLog(tmp_path, units=["a", "b"]) as log:
        log.write(env_steps=100, tps=1.5, total_reward=0.25, units={"a": 0.1, "b": np.array([1.0, 3.0])})
        log.write(env_steps=200, tps=np.float32(2.5), total_reward=0.5, units={"b": 2, "a": 0.2},
                  losses={"policy": 0.1})
    got = rows(tmp_path / "log.jsonl")
    assert [r["iteration"] for r in got] == [1, 2]
    assert got[0]["units"] == {"a": 0.1, "b": 2.0}
    assert got[1]["tps"] == 2.5 and got[1]["losses"] == {"policy": 0.1}
    assert set(got[0]) == {"iteration", "env_steps", "tps", "total_reward", "units"}


def test_the_units_come_from_the_reward(tmp_path):
    reward = sdkre.compile(open(sdkre_root() + "/guests/human/cart_pole.rs").read(), "cart-pole")
    log = sdkre.TrainingLog(tmp_path, reward)
    assert log.units == reward.units
    with pytest.raises(sdkre.TrainingLogError, match="missing"):
        log.write(env_steps=1, tps=1.0, total_reward=0.0, units={})


def sdkre_root():
    import os

    return os.path.join(os.path.dirname(__file__), "..", "..", "..")


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(env_steps=0, tps=1, total_reward=0, units={"a": 1}), "must increase"),
        (dict(env_steps=1.5, tps=1, total_reward=0, units={"a": 1}), "not an integer"),
        (dict(env_steps=1, tps=math.nan, total_reward=0, units={"a": 1}), "tps is nan"),
        (dict(env_steps=1, tps="high", total_reward=0, units={"a": 1}), "not a number"),
        (dict(env_steps=1, tps=1, total_reward=0, units={"a": 1, "z": 2}), r"not the reward's \['z'\]"),
        (dict(env_steps=1, tps=1, total_reward=0, units={"a": math.inf}), "unit `a` is inf"),
        (dict(env_steps=1, tps=1, total_reward=0, units={"a": 1}, tps_extra=1, iteration=3), "column of its own"),
    ],
)
def test_a_bad_row_is_refused_and_nothing_is_written(tmp_path, kwargs, message):
    log = sdkre.TrainingLog(tmp_path, units=["a"])
    with pytest.raises(sdkre.TrainingLogError, match=message):
        log.write(**kwargs)
    log.close()
    assert rows(tmp_path / "log.jsonl") == []


def test_env_steps_must_increase_between_rows(tmp_path):
    with sdkre.TrainingLog(tmp_path, units=["a"]) as log:
        log.write(env_steps=10, tps=1, total_reward=0, units={"a": 1})
        with pytest.raises(sdkre.TrainingLogError, match="10 after 10"):
            log.write(env_steps=10, tps=1, total_reward=0, units={"a": 1})
    assert len(rows(tmp_path / "log.jsonl")) == 1
