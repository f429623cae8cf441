// expect: panic
// raw crate: calls WASI exit mid-call; the host reports it and makes a fresh instance.
use sdkre_sdk::{RewardBatch, RewardGuest, RewardInfo};

struct Quit;

impl RewardGuest for Quit {
    fn info() -> RewardInfo {
        RewardInfo {
            abi_version: sdkre_sdk::ABI_VERSION,
            task: "cart-pole".into(),
            layout_hash: "LAYOUT".into(),
            row_width: 5,
            units: vec![],
        }
    }

    fn compute(_obs: Vec<f32>, _n_envs: u32) -> Result<RewardBatch, String> {
        std::process::exit(3)
    }
}

sdkre_sdk::reward_bindings::__export_reward_world!(Quit with_types_in sdkre_sdk::reward_bindings);
