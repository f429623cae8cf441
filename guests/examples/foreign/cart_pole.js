// Human cart-pole reward (guests/human/cart_pole.rs) as an sdkre `reward` component in JavaScript.
// Build (componentize-qjs 0.5.0, npm package `componentize-qjs`):
//   componentize-qjs --wit wit --world reward --js guests/examples/foreign/cart_pole.js \
//       --stub-wasi --sync -o /tmp/foreign/cart_pole_js.wasm
//
// JS numbers are f64. Every intermediate value is rounded to f32 with Math.fround after each
// operation, exactly where Rust's f32 arithmetic rounds, so the results equal the Rust ones bit
// for bit (an f64 op followed by rounding to f32 is the correctly rounded f32 op for + - *).

const TASK = "cart-pole";
const LAYOUT_HASH = "d488f2c2739da76f3a235f458aaa92c5cf93a1a507173f873290ad9a00d66627";
const ROW_WIDTH = 5;
// Field offsets in a row (sdkre task show cart-pole --layout).
const CART_POS = 0, CART_VEL = 1, POLE_ANGLE = 2, POLE_VEL = 3;
const UNITS = ["upright_reward", "cart_vel_penalty", "pole_vel_penalty", "fail_penalty"];

const f32 = Math.fround;
const FAIL_ANGLE = f32(0.2094);
const FAIL_POSITION = f32(2.4);
const CART_VEL_K = f32(-0.01);
const POLE_VEL_K = f32(-0.005);

// WIT record fields are camelCase keys.
export function info() {
    return {
        abiVersion: 1,
        task: TASK,
        layoutHash: LAYOUT_HASH,
        rowWidth: ROW_WIDTH,
        units: UNITS.slice(),
    };
}

// result<reward-batch, string>: return the ok value, throw a string for the error arm.
export function compute(obs, nEnvs) {
    if (obs.length !== nEnvs * ROW_WIDTH) {
        throw `obs has ${obs.length} values, expected ${nEnvs} * ${ROW_WIDTH}`;
    }
    const total = new Array(nEnvs);
    const units = new Array(UNITS.length * nEnvs);
    for (let e = 0; e < nEnvs; e++) {
        const r = e * ROW_WIDTH;
        const cartPos = obs[r + CART_POS];
        const cartVel = obs[r + CART_VEL];
        const poleAngle = obs[r + POLE_ANGLE];
        const poleVel = obs[r + POLE_VEL];

        const upright = f32(1.0 - f32(poleAngle * poleAngle));
        const cartPen = f32(CART_VEL_K * Math.abs(cartVel));
        const polePen = f32(POLE_VEL_K * Math.abs(poleVel));
        const failed = Math.abs(poleAngle) > FAIL_ANGLE || Math.abs(cartPos) > FAIL_POSITION;
        const failPen = failed ? -2.0 : 0.0;
        total[e] = failed ? failPen : f32(f32(upright + cartPen) + polePen);

        units[e] = upright;
        units[nEnvs + e] = cartPen;
        units[2 * nEnvs + e] = polePen;
        units[3 * nEnvs + e] = failPen;
    }
    return { total, units };
}
