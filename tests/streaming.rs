//! Streaming: with one request per sample (`use_n = false`), each candidate's repair and
//! training start as soon as its reply is in. Recorded replies of a real small model, served one
//! at a time with a delay by the loopback server, give the same results streamed as batched.

use std::path::Path;
use std::time::Duration;

use crate::llm_server::{Canned, Server};
use crate::util::{fixture, sdkre, tmp};

const GOOD: &str = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let upright_reward = 1.0 - o.pole_angle * o.pole_angle;\n    (upright_reward, rew_dict! { \"upright_reward\" => upright_reward })\n}\n```\n";
const BAD: &str = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x: f32 = o.no_such_field;\n    (x, rew_dict! { \"x\" => x })\n}\n```";

const DELAY: Duration = Duration::from_millis(1500);

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

/// What a result says apart from how long its stages took.
fn outcome(path: &Path) -> serde_json::Value {
    let mut v = json(path);
    v.as_object_mut().unwrap().remove("times");
    v
}

/// Four candidates: three recorded replies and one that needs a repair round, each answered
/// after `DELAY` by a server that answers one request at a time.
fn run(dir: &Path, stream: bool) -> (Server, std::process::Output) {
    let reply = |n: &str| fixture(&format!("tests/llm-replies/cart-pole-{n}.md"));
    let (r0, r1, r3) = (reply("00"), reply("01"), reply("03"));
    let script = [r0.as_str(), r1.as_str(), BAD, r3.as_str(), GOOD]
        .iter()
        .map(|t| Canned::choices(&[(t, "stop")]).slow(DELAY))
        .collect();
    let server = Server::start(script);
    std::fs::create_dir_all(dir).unwrap();
    let cfg = dir.join("run.toml");
    std::fs::write(
        &cfg,
        format!(
            "[search]\nstream = {stream}\n[llm]\nbase_url = \"{}\"\nmodel = \"m\"\nuse_n = false\nconcurrency = 1\ntimeout_secs = 10\nmax_retries = 0\n",
            server.base_url
        ),
    )
    .unwrap();
    let o = sdkre()
        .env("SDKRE_LLM_API_KEY", "sk-test")
        .args([
            "evolve",
            "--task",
            "cart-pole",
            "--proposer",
            "llm",
            "--config",
            cfg.to_str().unwrap(),
            "--iterations",
            "1",
            "--samples",
            "4",
            "--train-steps",
            "8192",
            "--jobs",
            "2",
            "--out",
            dir.join("run").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    (server, o)
}

#[test]
fn streamed_candidates_are_the_batched_ones_and_train_before_the_last_reply() {
    let d = tmp();
    let (batch_server, _) = run(&d.path().join("batch"), false);
    let (server, o) = run(&d.path().join("stream"), true);
    // The same requests, in the same order: four proposals, then candidate 2's repair.
    let bodies = |s: &Server| -> Vec<serde_json::Value> {
        s.requests()
            .iter()
            .map(|r| r.body["messages"].clone())
            .collect()
    };
    assert_eq!(bodies(&server).len(), 5);
    assert_eq!(bodies(&server), bodies(&batch_server));
    for j in 0..4 {
        let c = |m: &str| d.path().join(m).join(format!("run/iter_01/cand_{j:02}"));
        assert_eq!(
            outcome(&c("stream").join("result.json")),
            outcome(&c("batch").join("result.json")),
            "candidate {j}"
        );
        for f in ["reply.md", "work.json", "log.jsonl"] {
            if f == "log.jsonl" {
                let rows = |m: &str| -> Vec<serde_json::Value> {
                    std::fs::read_to_string(c(m).join(f))
                        .unwrap()
                        .lines()
                        .map(|l| {
                            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                            let o = v.as_object_mut().unwrap();
                            o.remove("time");
                            o.remove("fps");
                            v
                        })
                        .collect()
                };
                assert_eq!(rows("stream"), rows("batch"), "candidate {j}'s log");
            } else {
                assert_eq!(
                    std::fs::read(c("stream").join(f)).unwrap(),
                    std::fs::read(c("batch").join(f)).unwrap(),
                    "candidate {j}'s {f}"
                );
            }
        }
    }
    let rec = |m: &str| {
        let mut v = json(&d.path().join(m).join("run/iter_01/record.json"));
        for k in ["times", "wall"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    assert_eq!(rec("stream"), rec("batch"));
    assert_eq!(rec("stream")["repaired"], 1);
    assert_eq!(
        std::fs::read(d.path().join("stream/run/kb.json"))
            .ok()
            .map(|b| b.len()),
        std::fs::read(d.path().join("batch/run/kb.json"))
            .ok()
            .map(|b| b.len())
    );
    // Candidate 0 went to training (its work.json is written just before) before the server
    // sent the fourth proposal.
    let reqs = server.requests();
    let last_reply = reqs[3].at + DELAY;
    let started = std::fs::metadata(d.path().join("stream/run/iter_01/cand_00/work.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert!(
        started < last_reply,
        "candidate 0 started {:?} after the last reply",
        started.duration_since(last_reply).unwrap_or_default()
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("streaming: the first training started"),
        "{stderr}"
    );
    // The batch path waits for every reply: its candidate 0 starts after the last one.
    let breqs = batch_server.requests();
    let batch_started = std::fs::metadata(d.path().join("batch/run/iter_01/cand_00/work.json"))
        .unwrap()
        .modified()
        .unwrap();
    assert!(
        batch_started > breqs[4].at,
        "the batch path trains after its repair round"
    );
}
