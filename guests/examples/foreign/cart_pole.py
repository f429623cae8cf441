# Human cart-pole reward (guests/human/cart_pole.rs) as an sdkre `reward` component in Python.
# Build (componentize-py 0.25.1):
#   componentize-py -d wit -w reward componentize -p guests/examples/foreign cart_pole \
#       -o /tmp/foreign/cart_pole_py.wasm --stub-wasi
#
# Python floats are f64. Every intermediate value is rounded to f32 (through array('f')) after
# each operation, exactly where Rust's f32 arithmetic rounds, so the results equal the Rust ones
# bit for bit (an f64 op followed by rounding to f32 is the correctly rounded f32 op for + - *).
from array import array

import wit_world
from wit_world.imports.types import RewardInfo, RewardBatch
from componentize_py_types import Err

TASK = "cart-pole"
LAYOUT_HASH = "d488f2c2739da76f3a235f458aaa92c5cf93a1a507173f873290ad9a00d66627"
ROW_WIDTH = 5
# Field offsets in a row (sdkre task show cart-pole --layout).
CART_POS, CART_VEL, POLE_ANGLE, POLE_VEL = 0, 1, 2, 3
UNITS = ["upright_reward", "cart_vel_penalty", "pole_vel_penalty", "fail_penalty"]


def _f32(x: float) -> float:
    return array("f", (x,))[0]


FAIL_ANGLE = _f32(0.2094)
FAIL_POSITION = _f32(2.4)
CART_VEL_K = _f32(-0.01)
POLE_VEL_K = _f32(-0.005)


class WitWorld(wit_world.WitWorld):
    def info(self) -> RewardInfo:
        return RewardInfo(
            abi_version=1,
            task=TASK,
            layout_hash=LAYOUT_HASH,
            row_width=ROW_WIDTH,
            units=list(UNITS),
        )

    def compute(self, obs, n_envs):
        if len(obs) != n_envs * ROW_WIDTH:
            # result<_, string>: the error arm is raised as Err(string).
            raise Err(f"obs has {len(obs)} values, expected {n_envs} * {ROW_WIDTH}")
        cart_pos = obs[CART_POS::ROW_WIDTH]
        cart_vel = obs[CART_VEL::ROW_WIDTH]
        pole_angle = obs[POLE_ANGLE::ROW_WIDTH]
        pole_vel = obs[POLE_VEL::ROW_WIDTH]

        sq = array("f", [a * a for a in pole_angle])
        upright = array("f", [1.0 - s for s in sq])
        cart_pen = array("f", [CART_VEL_K * abs(v) for v in cart_vel])
        pole_pen = array("f", [POLE_VEL_K * abs(v) for v in pole_vel])
        failed = [abs(a) > FAIL_ANGLE or abs(x) > FAIL_POSITION for a, x in zip(pole_angle, cart_pos)]
        fail_pen = [-2.0 if f else 0.0 for f in failed]
        partial = array("f", [u + c for u, c in zip(upright, cart_pen)])
        shaped = array("f", [s + p for s, p in zip(partial, pole_pen)])
        total = [fp if f else s for f, fp, s in zip(failed, fail_pen, shaped)]

        units = list(upright)
        units.extend(cart_pen)
        units.extend(pole_pen)
        units.extend(fail_pen)
        return RewardBatch(total=total, units=units)
