"""Python `Reward.compute` against the same calls made from Rust on the same rows, in one run, at
1, 64 and 4096 envs (cart-pole's human reward, sandboxed): what the Python layer adds (taking
the numpy array, releasing the GIL, making the result arrays and the dictionary).
Usage: python host/python/bench.py"""

import time
from pathlib import Path

import sdkre

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "guests" / "human" / "cart_pole.rs"


def rust_us(reward, rows):
    # Each step's batch, called back to back from Rust, like the Python loop below.
    reward._rust_call_us(rows[0], 50)  # warm up
    return sum(reward._rust_call_us(step, 1) for step in rows) / len(rows)


def python_us(reward, rows):
    for step in rows[:50]:  # warm up
        reward.compute(step)
    t = time.perf_counter()
    for step in rows:
        reward.compute(step)
    return (time.perf_counter() - t) / len(rows) * 1e6


reward = sdkre.compile(SRC.read_text(), "cart-pole")
print(f"{'envs':>6} {'rust us/call':>13} {'python us/call':>15} {'overhead us':>12} {'ratio':>7}")
for n, steps in [(1, 5000), (64, 5000), (4096, 200)]:
    rows = sdkre.random_rows("cart-pole", n, steps, seed=0)
    r = min(rust_us(reward, rows) for _ in range(3))
    p = min(python_us(reward, rows) for _ in range(3))
    print(f"{n:>6} {r:>13.2f} {p:>15.2f} {p - r:>12.2f} {p / r:>6.2f}x")
