//! The `reward` world of `wit/reward.wit`, exported from a wasm component (wasm32 only).
//!
//! Bindings are generated here once, when the SDK is built, so a candidate's compile needs no
//! proc macro: the generated glue around a candidate calls [`export_reward!`](crate::export_reward),
//! which implements the world's `Guest` trait with [`compute_batch`](crate::compute_batch).

#[allow(missing_docs, unsafe_code, clippy::all)]
pub mod reward_bindings {
    wit_bindgen::generate!({
        world: "reward",
        path: "../../wit",
        pub_export_macro: true,
        export_macro_name: "__export_reward_world",
        default_bindings_module: "sdkre_sdk::reward_bindings",
    });
}

/// Bindings of the `unit` world.
#[allow(missing_docs, unsafe_code, clippy::all)]
pub mod unit_bindings {
    wit_bindgen::generate!({
        world: "unit",
        path: "../../wit",
        pub_export_macro: true,
        export_macro_name: "__export_unit_world",
        default_bindings_module: "sdkre_sdk::unit_bindings",
    });
}

pub use unit_bindings::Guest as UnitGuest;
pub use unit_bindings::sdkre::reward::types::UnitInfo;

pub use reward_bindings::Guest as RewardGuest;
pub use reward_bindings::sdkre::reward::types::{RewardBatch, RewardInfo};

/// Exports a per-environment reward as the `reward` world.
///
/// ```ignore
/// sdkre_sdk::export_reward! {
///     obs: Obs,
///     reward: candidate::compute_reward,
///     task: "cart-pole",
///     layout_hash: "0f3c...",
///     units: ["upright_reward", "velocity_penalty"],
/// }
/// ```
#[macro_export]
macro_rules! export_reward {
    (obs: $obs:ty, reward: $f:path, task: $task:expr, layout_hash: $hash:expr, units: [$($unit:expr),* $(,)?] $(,)?) => {
        struct __SdkreReward;
        const __SDKRE_UNITS: &[&str] = &[$($unit),*];
        impl $crate::RewardGuest for __SdkreReward {
            fn info() -> $crate::RewardInfo {
                $crate::RewardInfo {
                    abi_version: $crate::ABI_VERSION,
                    task: ::std::string::String::from($task),
                    layout_hash: ::std::string::String::from($hash),
                    row_width: <$obs as $crate::RewardObs>::WIDTH as u32,
                    units: __SDKRE_UNITS.iter().map(|u| ::std::string::String::from(*u)).collect(),
                }
            }
            fn compute(
                obs: ::std::vec::Vec<f32>,
                n_envs: u32,
            ) -> ::std::result::Result<$crate::RewardBatch, ::std::string::String> {
                let mut total = ::std::vec::Vec::new();
                let mut units = ::std::vec::Vec::new();
                $crate::compute_batch::<$obs, _>($f, __SDKRE_UNITS, &obs, n_envs as usize, &mut total, &mut units)?;
                ::std::result::Result::Ok($crate::RewardBatch { total, units })
            }
        }
        $crate::reward_bindings::__export_reward_world!(__SdkreReward with_types_in $crate::reward_bindings);
    };
}

/// Exports one unit (the total of a per-environment `compute_reward`) as the `unit` world.
#[macro_export]
macro_rules! export_unit {
    (obs: $obs:ty, reward: $f:path, name: $name:expr, task: $task:expr, layout_hash: $hash:expr $(,)?) => {
        struct __SdkreUnit;
        impl $crate::UnitGuest for __SdkreUnit {
            fn info() -> $crate::UnitInfo {
                $crate::UnitInfo {
                    abi_version: $crate::ABI_VERSION,
                    name: ::std::string::String::from($name),
                    task: ::std::string::String::from($task),
                    layout_hash: ::std::string::String::from($hash),
                    row_width: <$obs as $crate::RewardObs>::WIDTH as u32,
                }
            }
            fn compute(obs: ::std::vec::Vec<f32>, n_envs: u32) -> ::std::result::Result<::std::vec::Vec<f32>, ::std::string::String> {
                let mut total = ::std::vec::Vec::new();
                let mut units = ::std::vec::Vec::new();
                $crate::compute_batch::<$obs, _>($f, &[$name], &obs, n_envs as usize, &mut total, &mut units)?;
                ::std::result::Result::Ok(total)
            }
        }
        $crate::unit_bindings::__export_unit_world!(__SdkreUnit with_types_in $crate::unit_bindings);
    };
}
