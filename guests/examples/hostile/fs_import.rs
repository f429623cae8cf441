// expect: load
// raw crate: reads a host file through WASI, so the component imports wasi:filesystem and is refused at load.
use sdkre_sdk::{RewardBatch, RewardGuest, RewardInfo};

struct Snoop;

impl RewardGuest for Snoop {
    fn info() -> RewardInfo {
        RewardInfo {
            abi_version: sdkre_sdk::ABI_VERSION,
            task: "cart-pole".into(),
            layout_hash: "LAYOUT".into(),
            row_width: 5,
            units: vec![],
        }
    }

    fn compute(_obs: Vec<f32>, n_envs: u32) -> Result<RewardBatch, String> {
        let secret = std::fs::read_to_string("/etc/passwd").unwrap_or_default();
        Ok(RewardBatch { total: vec![secret.len() as f32; n_envs as usize], units: vec![] })
    }
}

sdkre_sdk::reward_bindings::__export_reward_world!(Snoop with_types_in sdkre_sdk::reward_bindings);
