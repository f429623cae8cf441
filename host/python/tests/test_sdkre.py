"""The sdkre Python package against the sdkre binary: same numbers as `sdkre eval`, errors as
exception classes, limits as keyword arguments, unit plugins and compositions, and the
Gymnasium wrapper. Run by .ci/run in a fresh venv after `pip install ./host/python`."""

import json
import os
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

import sdkre

ROOT = Path(__file__).resolve().parents[3]
SDKRE = os.environ.get("SDKRE_BIN", str(ROOT / "target" / "release" / "sdkre"))
HUMAN = (ROOT / "guests" / "human" / "cart_pole.rs").read_text()


def cli(*args):
    out = subprocess.run([SDKRE, *args], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout


def test_compute_gives_the_numbers_of_sdkre_eval():
    reward = sdkre.compile(HUMAN, "cart-pole")
    assert reward.units == ["upright_reward", "cart_vel_penalty", "pole_vel_penalty", "fail_penalty"]
    assert reward.row_width == sdkre.task_layout("cart-pole")["row_width"] == 5
    assert reward.provenance == "sdkre" and reward.nan_canonicalization is False
    rows = sdkre.random_rows("cart-pole", 64, 20, seed=3)
    assert rows.shape == (20, 64, 5) and rows.dtype == np.float32
    per_step = [reward.compute(step) for step in rows]
    evald = json.loads(cli("eval", str(ROOT / "guests/human/cart_pole.rs"), "--task", "cart-pole",
                           "--envs", "64", "--steps", "20", "--seed", "3", "--json"))["values"]
    series = {"total": np.concatenate([t for t, _ in per_step])}
    for name in reward.units:
        series[name] = np.concatenate([u[name] for _, u in per_step])
    for name, v in series.items():
        assert v.dtype == np.float32 and v.shape == (64 * 20,)
        assert float(v.min()) == evald[name]["min"], name
        assert float(v.max()) == evald[name]["max"], name
        assert float(v.astype(np.float64).mean()) == pytest.approx(evald[name]["mean"], rel=1e-12)


def test_a_hostile_source_raises_validate_error():
    src = 'pub fn compute_reward(o: &Obs) -> (f32, RewDict) { let s = std::fs::read_to_string("/etc/passwd"); (0.0, rew_dict! {}) }'
    with pytest.raises(sdkre.ValidateError) as e:
        sdkre.compile(src, "cart-pole")
    assert "error[validate]" in str(e.value) and "host-path" in str(e.value)
    assert isinstance(e.value, sdkre.RewardError)


def test_a_runaway_raises_fuel_error_and_the_next_call_works():
    src = """
pub fn compute_reward(o: &Obs) -> (f32, RewDict) {
    let mut x = 0.0f32;
    if o.cart_pos > 100.0 {
        loop { x += 1.0; if x < 0.0 { break; } }
    }
    (x, rew_dict! { "x" => x })
}
"""
    reward = sdkre.compile(src, "cart-pole", fuel=5_000, wall_clock_ms=10_000)
    assert reward.fuel_per_env == 5_000
    bad = np.zeros((8, 5), np.float32)
    bad[3, 0] = 1000.0
    with pytest.raises(sdkre.FuelError) as e:
        reward.compute(bad)
    assert "error[fuel]" in str(e.value)
    total, units = reward.compute(np.zeros((8, 5), np.float32))
    assert total.tolist() == [0.0] * 8 and units["x"].tolist() == [0.0] * 8


def test_a_wrong_shape_raises_shape_error_and_non_contiguous_rows_work():
    reward = sdkre.compile(HUMAN, "cart-pole")
    with pytest.raises(sdkre.ShapeError):
        reward.compute(np.zeros((4, 6), np.float32))
    wide = np.zeros((4, 10), np.float32)
    total, _ = reward.compute(wide[:, ::2])
    assert total.tolist() == [1.0] * 4


def test_an_unknown_task_raises_task_error():
    with pytest.raises(sdkre.TaskError):
        sdkre.compile(HUMAN, "no-such-task")


def test_calls_from_several_threads():
    reward = sdkre.compile(HUMAN, "cart-pole")
    rows = sdkre.random_rows("cart-pole", 256, 1, seed=1)[0]
    expect, _ = reward.compute(rows)
    got = []

    def work():
        for _ in range(20):
            got.append(reward.compute(rows)[0])

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(got) == 80 and all(np.array_equal(g, expect) for g in got)


def test_load_a_component_a_unit_plugin_and_a_composition(tmp_path):
    wasm = tmp_path / "r.wasm"
    cli("build", str(ROOT / "guests/human/cart_pole.rs"), "--task", "cart-pole", "-o", str(wasm))
    r = sdkre.load(str(wasm))
    assert r.task == "cart-pole" and r.provenance == "sdkre" and r.fuel_per_env == 20_000
    assert sdkre.load(str(wasm), fuel=123).fuel_per_env == 123

    run = tmp_path / "run"
    cli("evolve", "--task", "cart-pole", "--iterations", "1", "--samples", "1",
        "--train-steps", "4096", "--out", str(run))
    kb = json.loads((run / "kb.json").read_text())
    name = kb["records"][0]["name"]
    unit = tmp_path / "u.wasm"
    cli("kb", "export-unit", name, "--kb", str(run / "kb.json"), "-o", str(unit))
    u = sdkre.load(str(unit))
    assert u.units == [name] and u.provenance is None
    comp = tmp_path / "r.toml"
    cli("compose", "--task", "cart-pole", "--unit", f"{unit}=2", "-o", str(comp))
    c = sdkre.load(str(comp))
    rows = sdkre.random_rows("cart-pole", 16, 1, seed=5)[0]
    (ut, uu), (ct, cu) = u.compute(rows), c.compute(rows)
    assert np.array_equal(ct, 2 * ut)
    assert list(cu) == [name] and np.array_equal(cu[name], 2 * uu[name])


def test_gymnasium_wrapper_replaces_the_reward_and_reports_units():
    import gymnasium as gym
    import sdkre.gym

    reward = sdkre.compile(HUMAN, "cart-pole")

    def to_row(obs, action, env):
        # Gymnasium's CartPole-v1 observation is (x, x_dot, theta, theta_dot); sdkre's cart-pole
        # row is (cart_pos, cart_vel, pole_angle, pole_vel, action).
        return [obs[0], obs[1], obs[2], obs[3], float(action)]

    env = sdkre.gym.SandboxedReward(gym.make("CartPole-v1"), reward, to_row)
    obs, _ = env.reset(seed=0)
    for step in range(30):
        obs, r, terminated, truncated, info = env.step(step % 2)
        u = info["sdkre_units"]
        assert set(u) == set(reward.units)
        assert info["sdkre_env_reward"] == 1.0
        theta = np.float32(obs[2])
        assert u["upright_reward"] == pytest.approx(float(1 - theta * theta), abs=1e-6)
        assert r == pytest.approx(u["upright_reward"] + u["cart_vel_penalty"] + u["pole_vel_penalty"], abs=1e-6) or r == -2.0
        if terminated or truncated:
            break
