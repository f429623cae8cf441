//! The `nan-bits` rule. Components sdkre compiles run without NaN canonicalisation (it costs
//! time on every float operation), so the bits of a NaN, which differ between platforms and
//! compilers, must not be observable by a reward: every operation that reads or writes a
//! float's bits, its sign, or orders NaNs is refused, called as a method (`x.to_bits()`) or by
//! path (`f32::to_bits(x)`, `.map(f32::to_bits)`). What remains (arithmetic, comparisons,
//! `is_nan`, `abs`, `max`, `signum`, formatting, `as` casts) behaves the same for every NaN, and
//! the host refuses non-finite outputs.

use proc_macro2::Ident;

use super::Checker;

/// Functions that observe a float's bits or sign.
pub const NAN_BITS: &[&str] = &[
    "to_bits",
    "from_bits",
    "to_ne_bytes",
    "to_le_bytes",
    "to_be_bytes",
    "from_ne_bytes",
    "from_le_bytes",
    "from_be_bytes",
    "is_sign_positive",
    "is_sign_negative",
    "copysign",
    "total_cmp",
    "maximum",
    "minimum",
    "next_up",
    "next_down",
];

impl Checker {
    pub(super) fn check_nan_bits(&mut self, name: &Ident) {
        let n = name.to_string();
        if NAN_BITS.contains(&n.as_str()) {
            self.report(
                "nan-bits",
                name.span(),
                format!(
                    "`{n}` reads or sets a float's bits or sign, which rewards may not observe"
                ),
                "compare values instead: `x.is_nan()`, `x < 0.0`, `x.abs()`, `x.max(y)`",
            );
        }
    }
}
