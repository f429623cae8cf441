// expect: shape
// raw crate: implements the `reward` world by hand and returns one total too few.
use sdkre_sdk::{RewardBatch, RewardGuest, RewardInfo};

struct Short;

impl RewardGuest for Short {
    fn info() -> RewardInfo {
        RewardInfo {
            abi_version: sdkre_sdk::ABI_VERSION,
            task: "cart-pole".into(),
            layout_hash: "LAYOUT".into(),
            row_width: 5,
            units: vec!["a".into()],
        }
    }

    fn compute(obs: Vec<f32>, n_envs: u32) -> Result<RewardBatch, String> {
        let n = n_envs as usize;
        let _ = obs;
        Ok(RewardBatch { total: vec![0.0; n.saturating_sub(1)], units: vec![0.0; n] })
    }
}

sdkre_sdk::reward_bindings::__export_reward_world!(Short with_types_in sdkre_sdk::reward_bindings);
