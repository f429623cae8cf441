//! `RewDict`, the dictionary of Reward Structural Units a reward returns, and `rew_dict!`.
//!
//! A dictionary is built once per environment per step, so it never allocates: the names are a
//! `'static` slice of string literals (promoted by the compiler, so building one costs a pointer)
//! and the values sit in a fixed inline array.

/// The most units one reward may return.
pub const MAX_UNITS: usize = 16;

/// Named unit values of one environment's reward: what `compute_reward` returns beside the total.
///
/// Build it with [`rew_dict!`](crate::rew_dict); the names are string literals.
#[derive(Clone, Copy, Debug)]
pub struct RewDict {
    names: &'static [&'static str],
    values: [f32; MAX_UNITS],
}

impl RewDict {
    /// Used by [`rew_dict!`](crate::rew_dict); not meant to be called directly.
    #[doc(hidden)]
    #[inline(always)]
    pub fn __from_parts<const N: usize>(
        names: &'static [&'static str; N],
        vals: [f32; N],
    ) -> RewDict {
        const { assert!(N <= MAX_UNITS, "rew_dict! holds at most 16 units") };
        let mut values = [0.0; MAX_UNITS];
        values[..N].copy_from_slice(&vals);
        RewDict { names, values }
    }

    /// A dictionary with no units.
    #[inline]
    pub fn empty() -> RewDict {
        RewDict {
            names: &[],
            values: [0.0; MAX_UNITS],
        }
    }

    /// The unit names, in the order they were written.
    #[inline]
    pub fn names(&self) -> &'static [&'static str] {
        self.names
    }

    /// The unit values, in the order of [`RewDict::names`].
    #[inline]
    pub fn values(&self) -> &[f32] {
        &self.values[..self.names.len()]
    }

    /// The sum of the unit values: the total of a reward that returns only its dictionary.
    #[inline]
    pub fn total(&self) -> f32 {
        self.values().iter().sum()
    }

    /// All value slots, in the order of [`RewDict::names`]; those past [`RewDict::len`] are 0.
    /// Used by the batch loop, which reads them without a length check.
    #[doc(hidden)]
    #[inline(always)]
    pub fn slots(&self) -> &[f32; MAX_UNITS] {
        &self.values
    }

    /// Number of units.
    #[inline]
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether the dictionary has no units.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// The value of the unit called `name`.
    pub fn get(&self, name: &str) -> Option<f32> {
        self.names
            .iter()
            .position(|n| *n == name)
            .map(|i| self.values[i])
    }

    /// `(name, value)` pairs in order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, f32)> + '_ {
        self.names
            .iter()
            .copied()
            .zip(self.values().iter().copied())
    }
}

/// Builds a [`RewDict`]: `rew_dict! { "distance_reward" => d, "velocity_penalty" => -0.1 * v }`.
///
/// Keys are string literals, values `f32` expressions. A trailing comma is allowed.
#[macro_export]
macro_rules! rew_dict {
    ($($name:literal => $value:expr),* $(,)?) => {
        $crate::RewDict::__from_parts(&[$($name),*], [$($value),*])
    };
}

#[cfg(test)]
mod tests {

    #[test]
    fn keeps_names_and_values_in_order() {
        let d = rew_dict! { "a" => 1.0, "b" => -2.5, };
        assert_eq!(d.names(), &["a", "b"]);
        assert_eq!(d.values(), &[1.0, -2.5]);
        assert_eq!(d.get("b"), Some(-2.5));
        assert_eq!(d.get("c"), None);
        assert_eq!(d.iter().count(), 2);
        assert_eq!(d.total(), -1.5);
        assert_eq!(crate::RewDict::empty().total(), 0.0);
    }

    #[test]
    fn empty_dictionary() {
        let d = rew_dict! {};
        assert!(d.is_empty());
        assert_eq!(d.values(), &[] as &[f32]);
    }
}
