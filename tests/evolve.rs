//! `sdkre evolve`: the whole SD-KRE loop on tiny budgets, offline and against a loopback LLM.

use std::path::Path;
use std::time::{Duration, Instant};

use crate::llm_server::{Canned, Server};
use crate::util::{ok, run, sdkre, tmp};

const TINY: &[&str] = &[
    "--task",
    "cart-pole",
    "--iterations",
    "2",
    "--samples",
    "3",
    "--train-steps",
    "8192",
    "--envs",
    "64",
    "--seed",
    "5",
];

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn fitness(dir: &Path) -> Vec<Option<f64>> {
    let mut out = Vec::new();
    for i in 1..=2 {
        for j in 0..3 {
            out.push(
                json(&dir.join(format!("iter_{i:02}/cand_{j:02}/result.json")))["fitness"].as_f64(),
            );
        }
    }
    out
}

#[test]
fn offline_evolve_runs_to_the_end_and_a_killed_run_resumes_identically() {
    let d = tmp();
    let whole = d.path().join("whole");
    let o = ok(&[&["evolve"][..], TINY, &["--out", whole.to_str().unwrap()]].concat());
    assert!(o.stderr.contains("not an LLM"), "{}", o.stderr);
    assert!(o.stdout.contains("best TPS"), "{}", o.stdout);
    let s = json(&whole.join("summary.json"));
    assert_eq!(s["finished"], true);
    assert_eq!(s["per_iteration"].as_array().unwrap().len(), 2);
    // The best is the fittest candidate of the run, and best_reward.rs is its source.
    let all = fitness(&whole);
    let fittest = all
        .iter()
        .flatten()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(s["best_tps"].as_f64().unwrap(), fittest, "{all:?}");
    let (bi, bj) = (
        s["best_at"][0].as_u64().unwrap(),
        s["best_at"][1].as_u64().unwrap(),
    );
    assert_eq!(
        json(&whole.join(format!("iter_{bi:02}/cand_{bj:02}/result.json")))["fitness"].as_f64(),
        Some(fittest)
    );
    assert_eq!(
        std::fs::read(whole.join("best_reward.rs")).unwrap(),
        std::fs::read(whole.join(format!("iter_{bi:02}/cand_{bj:02}/reward.rs"))).unwrap()
    );
    assert!(
        !json(&whole.join("kb.json"))["records"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    let prompt2 = std::fs::read_to_string(whole.join("iter_02/prompt.md")).unwrap();
    assert!(
        prompt2.contains("/10 (") && prompt2.contains("```rust"),
        "{prompt2}"
    );
    for stage in ["propose", "decouple", "compile", "train", "score", "kb"] {
        assert!(
            s["per_iteration"][0]["times"].get(stage).is_some(),
            "no {stage} time"
        );
    }
    let whole_fitness = fitness(&whole);
    assert!(
        whole_fitness.iter().all(Option::is_some),
        "{whole_fitness:?}"
    );

    // The same run, killed with SIGKILL once its first candidate has finished, then resumed.
    let cut = d.path().join("cut");
    let mut child = sdkre()
        .args([&["evolve"][..], TINY, &["--out", cut.to_str().unwrap()]].concat())
        .stderr(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !cut.join("iter_01/cand_00/result.json").exists()
        && !cut.join("iter_01/cand_01/result.json").exists()
    {
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no candidate finished"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !cut.join("iter_02/record.json").exists(),
        "the run was killed too late to test resuming"
    );
    let kept: Vec<(std::path::PathBuf, Vec<u8>)> = (0..3)
        .map(|j| cut.join(format!("iter_01/cand_{j:02}/result.json")))
        .filter(|p| p.exists())
        .map(|p| (p.clone(), std::fs::read(&p).unwrap()))
        .collect();
    let o = ok(&["evolve", "--resume", cut.to_str().unwrap()]);
    assert!(o.stdout.contains("best TPS"), "{}", o.stdout);
    for (p, bytes) in kept {
        assert_eq!(
            std::fs::read(&p).unwrap(),
            bytes,
            "{} was redone",
            p.display()
        );
    }
    assert_eq!(
        fitness(&cut),
        whole_fitness,
        "the resumed run must equal the uninterrupted one"
    );
    assert_eq!(json(&cut.join("summary.json"))["finished"], true);
    // Resuming takes the run's own settings only.
    let o = run(&[
        "evolve",
        "--resume",
        cut.to_str().unwrap(),
        "--iterations",
        "9",
    ]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr
            .starts_with("error[usage]: --resume takes no other flags"),
        "{}",
        o.stderr
    );
    // A second `evolve` into a run directory is refused, not mixed in.
    let o = run(&[&["evolve"][..], TINY, &["--out", cut.to_str().unwrap()]].concat());
    assert_eq!(o.code, 1);
    assert!(o.stderr.contains("already holds a run"), "{}", o.stderr);

    // A damaged run file is an error naming it, never silently redone. Iteration 2 is made
    // unfinished again (no record), so resuming reads its candidates' files.
    std::fs::remove_file(cut.join("iter_02/record.json")).unwrap();
    let result = cut.join("iter_02/cand_01/result.json");
    let good = std::fs::read(&result).unwrap();
    std::fs::write(&result, "{ not json").unwrap();
    let o = run(&["evolve", "--resume", cut.to_str().unwrap()]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains("error[io]:")
            && o.stderr.contains("cand_01/result.json")
            && o.stderr.contains("delete it to redo"),
        "{}",
        o.stderr
    );
    std::fs::write(&result, good).unwrap();
    std::fs::remove_file(cut.join("iter_02/cand_02/result.json")).unwrap();
    std::fs::write(cut.join("iter_02/cand_02/reply.md"), [0xff, 0xfe, b'x']).unwrap();
    let o = run(&["evolve", "--resume", cut.to_str().unwrap()]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr.contains("error[io]:") && o.stderr.contains("cand_02/reply.md"),
        "{}",
        o.stderr
    );
}

const GOOD: &str = "Here is a reward.\n\n```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let upright_reward = 1.0 - o.pole_angle * o.pole_angle;\n    let cart_penalty = -0.05 * o.cart_pos.abs();\n    let total = upright_reward + cart_penalty;\n    (total, rew_dict! { \"upright_reward\" => upright_reward, \"cart_penalty\" => cart_penalty })\n}\n```\n";
const NO_CODE: &str = "I am sorry, I cannot write code today.";
/// Trains, but names no unit in any form the decoupler knows.
const NO_UNITS: &str = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let upright = 1.0 - o.pole_angle.abs();\n    (upright, RewDict::empty())\n}\n```\n";
const BAD_RUST: &str = "```rust\npub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x: f32 = o.no_such_field;\n    (x, rew_dict! { \"x\" => x })\n}\n```";

fn llm_config(dir: &Path, server: &Server, extra: &str) -> String {
    llm_config_with(dir, server, "repair_rounds = 0\n", extra)
}

/// A run config for the loopback server: `top` holds run settings, `extra` `[llm]` settings.
fn llm_config_with(dir: &Path, server: &Server, top: &str, extra: &str) -> String {
    let p = dir.join("llm.toml");
    std::fs::write(&p, format!("{top}[llm]\nbase_url = \"{}\"\nmodel = \"test-model\"\ntimeout_secs = 2\nmax_retries = 3\nbackoff_secs = 0.05\n{extra}", server.base_url)).unwrap();
    p.display().to_string()
}

/// The request lines and message counts received, for failure messages short enough to read.
fn summary(reqs: &[crate::llm_server::Received]) -> Vec<String> {
    reqs.iter()
        .map(|r| {
            format!(
                "{} n={} messages={}",
                r.line,
                r.body["n"],
                r.body["messages"].as_array().map_or(0, |m| m.len())
            )
        })
        .collect()
}

#[test]
fn the_llm_proposer_drives_the_loop_through_retries_and_bad_replies() {
    let d = tmp();
    let server = Server::start(vec![
        Canned::status(429).header("retry-after", "1"),
        Canned::status(500),
        Canned::choices(&[
            (GOOD, "stop"),
            (NO_CODE, "stop"),
            (&GOOD[..GOOD.len() / 2], "length"),
            (BAD_RUST, "stop"),
        ]),
        Canned::choices(&[(GOOD, "stop")]).slow(Duration::from_secs(4)),
        Canned::choices(&[
            (GOOD, "stop"),
            (NO_UNITS, "stop"),
            (GOOD, "stop"),
            (GOOD, "stop"),
        ]),
    ]);
    let cfg = llm_config(d.path(), &server, "");
    let out = d.path().join("run");
    let started = Instant::now();
    let args = [
        "evolve",
        "--task",
        "cart-pole",
        "--proposer",
        "llm",
        "--config",
        &cfg,
        "--iterations",
        "2",
        "--samples",
        "4",
        "--train-steps",
        "4096",
        "--out",
        out.to_str().unwrap(),
    ];
    let done = sdkre()
        .env("SDKRE_LLM_API_KEY", "sk-test-123")
        .args(args)
        .output()
        .unwrap();
    let o = crate::util::Out {
        code: done.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&done.stdout).into(),
        stderr: String::from_utf8_lossy(&done.stderr).into(),
    };
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(
        started.elapsed() >= Duration::from_millis(900),
        "Retry-After: 1 was not honoured"
    );
    assert!(o.stderr.contains("LLM `test-model`"), "{}", o.stderr);
    let reqs = server.requests();
    // 429, 500, then the first round; a slow reply (timed out, retried), then the second round.
    assert_eq!(reqs.len(), 5, "{:?}", summary(&reqs));
    assert!(
        reqs[0].line.starts_with("POST /v1/chat/completions"),
        "{}",
        reqs[0].line
    );
    assert_eq!(reqs[0].body["model"], "test-model");
    assert!(
        reqs[0]
            .headers
            .iter()
            .any(|(k, v)| k == "authorization" && v == "Bearer sk-test-123"),
        "{:?}",
        reqs[0].headers
    );
    assert!(
        !std::fs::read_to_string(out.join("config.json"))
            .unwrap()
            .contains("sk-test"),
        "the key must not be saved"
    );
    assert_eq!(reqs[0].body["n"], 4);
    assert_eq!(reqs[0].body["messages"][0]["role"], "system");
    let first_prompt = reqs[0].body["messages"][1]["content"].as_str().unwrap();
    assert!(
        first_prompt.contains("pub pole_angle: f32"),
        "the prompt must carry the Obs view"
    );
    let r = |j: u32| json(&out.join(format!("iter_01/cand_{j:02}/result.json")));
    assert!(r(0)["fitness"].as_f64().is_some(), "{}", r(0));
    assert_eq!(r(1)["error"]["category"], "extract", "{}", r(1));
    assert_eq!(r(2)["error"]["category"], "llm", "{}", r(2));
    assert!(
        r(2)["error"]["message"]
            .as_str()
            .unwrap()
            .contains("truncated")
    );
    assert_eq!(r(3)["error"]["category"], "compile", "{}", r(3));
    assert!(
        r(3)["error"]["message"]
            .as_str()
            .unwrap()
            .contains("no_such_field")
    );
    // The second prompt carries the scored units and the first round's errors.
    let second = reqs[4].body["messages"][1]["content"].as_str().unwrap();
    assert!(
        second.contains("Unit `upright_reward`: score") && second.contains("/10"),
        "{second}"
    );
    assert!(
        second.contains("error[compile]") && second.contains("no_such_field"),
        "{second}"
    );
    // A reward that trains but cannot be decoupled keeps its fitness and says why it has no
    // scored units.
    let nd = json(&out.join("iter_02/cand_01/result.json"));
    assert!(nd["fitness"].as_f64().is_some(), "{nd}");
    assert!(nd["error"].is_null(), "{nd}");
    assert_eq!(nd["units"].as_array().unwrap().len(), 0, "{nd}");
    assert_eq!(nd["warnings"][0]["stage"], "decouple", "{nd}");
    assert_eq!(nd["warnings"][0]["category"], "decouple", "{nd}");
    let usage = json(&out.join("iter_01/cand_00/usage.json"));
    assert_eq!(usage["prompt_tokens"], 321);
    assert_eq!(json(&out.join("summary.json"))["finished"], true);
    assert!(
        std::fs::read_to_string(out.join("iter_01/cand_01/reply.md"))
            .unwrap()
            .contains("cannot write code")
    );
}

#[test]
fn an_unreachable_or_broken_endpoint_is_a_clear_llm_error() {
    let d = tmp();
    let server = Server::start(vec![Canned {
        status: 200,
        headers: Vec::new(),
        body: "<html>oops".into(),
        delay: Duration::ZERO,
    }]);
    let cfg = llm_config(d.path(), &server, "");
    let out = d.path().join("run");
    let o = run(&[
        "evolve",
        "--task",
        "cart-pole",
        "--proposer",
        "llm",
        "--config",
        &cfg,
        "--iterations",
        "1",
        "--samples",
        "2",
        "--train-steps",
        "4096",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1, "{}", o.stderr);
    assert!(
        o.stderr
            .contains("error[llm]: every proposal of iteration 1 failed")
            && o.stderr.contains("not JSON"),
        "{}",
        o.stderr
    );
    assert!(o.stderr.contains("--resume"), "{}", o.stderr);
    let s400 = Server::start(vec![Canned::status(401)]);
    let cfg = llm_config(d.path(), &s400, "");
    let o = run(&[
        "evolve",
        "--task",
        "cart-pole",
        "--proposer",
        "llm",
        "--config",
        &cfg,
        "--iterations",
        "1",
        "--samples",
        "1",
        "--train-steps",
        "4096",
        "--out",
        d.path().join("r2").to_str().unwrap(),
    ]);
    assert_eq!(o.code, 1);
    assert!(
        o.stderr.contains("401") && o.stderr.contains("scripted failure"),
        "{}",
        o.stderr
    );
    assert_eq!(s400.requests().len(), 1, "a 401 is not retried");
    // The default endpoint without a key fails at once, before any run directory is written.
    let out = d.path().join("nokey");
    let o = sdkre()
        .env_remove("SDKRE_LLM_API_KEY")
        .env_remove("OPENAI_API_KEY")
        .env_remove("SDKRE_LLM_BASE_URL")
        .env_remove("OPENAI_BASE_URL")
        .args([
            "evolve",
            "--task",
            "cart-pole",
            "--proposer",
            "llm",
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.starts_with("error[llm]: no API key"), "{stderr}");
    assert!(
        !out.exists(),
        "no run directory for a run that cannot start"
    );
}

fn tiny(d: &Path, name: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = d.join(name);
    let base = [
        "evolve",
        "--task",
        "cart-pole",
        "--samples",
        "2",
        "--train-steps",
        "4096",
        "--envs",
        "32",
        "--out",
        out.to_str().unwrap(),
    ];
    ok(&[&base[..], extra].concat());
    out
}

#[test]
fn modes_and_ablations_change_what_the_loop_does() {
    let d = tmp();
    // Eureka: the second prompt carries the best reward and a reward reflection.
    let eureka = tiny(
        d.path(),
        "eureka",
        &["--mode", "eureka", "--iterations", "2"],
    );
    let p2 = std::fs::read_to_string(eureka.join("iter_02/prompt.md")).unwrap();
    assert!(
        p2.contains("Reward reflection") && p2.contains("Max:") && p2.contains("task_score (TPS)"),
        "{p2}"
    );
    assert!(p2.contains("pub fn compute_reward"), "{p2}");
    assert!(!p2.contains("/10 ("), "Eureka prompts show no KB scores");
    // Text2Reward: one zero-shot round, whatever --iterations says.
    let t2r = tiny(
        d.path(),
        "t2r",
        &["--mode", "text2reward", "--iterations", "3"],
    );
    assert_eq!(json(&t2r.join("summary.json"))["iterations_done"], 1);
    assert!(
        std::fs::read_to_string(t2r.join("iter_01/prompt.md"))
            .unwrap()
            .contains("in one attempt")
    );
    // Human: the human reward, trained with different seeds.
    let human = tiny(d.path(), "human", &["--mode", "human"]);
    let src = std::fs::read_to_string(human.join("iter_01/cand_01/reward.rs")).unwrap();
    assert!(src.contains("FAIL_ANGLE"), "{src}");
    let s = json(&human.join("summary.json"));
    assert!(s["proposer"].as_str().unwrap().contains("human"));
    // Runs seeded 2 and 3 share no training seed (with `seed + j` they shared one of two).
    let seeds = |dir: &Path| -> Vec<u64> {
        (0..2)
            .map(|j| {
                json(&dir.join(format!("iter_01/cand_{j:02}/config.json")))["seed"]
                    .as_u64()
                    .unwrap()
            })
            .collect()
    };
    let two = tiny(d.path(), "human2", &["--mode", "human", "--seed", "2"]);
    let three = tiny(d.path(), "human3", &["--mode", "human", "--seed", "3"]);
    let (a, b) = (seeds(&two), seeds(&three));
    assert!(a[0] != a[1] && b[0] != b[1], "{a:?} {b:?}");
    assert!(a.iter().all(|s| !b.contains(s)), "{a:?} {b:?}");
    assert!(
        !two.join("iter_01/cand_01/state.json").exists(),
        "candidates keep no optimiser state (a stopped one is trained again)"
    );
    // No decoupling: the KB holds whole rewards.
    let whole = tiny(d.path(), "whole", &["--no-decouple", "--iterations", "1"]);
    let kb = json(&whole.join("kb.json"));
    assert!(
        kb["records"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["name"] == "reward"
                && r["snippet"].as_str().unwrap().contains("compute_reward")),
        "{kb}"
    );
    // No KB: only the last iteration's units are kept.
    let nokb = tiny(d.path(), "nokb", &["--no-kb", "--iterations", "2"]);
    let kb = json(&nokb.join("kb.json"));
    assert!(
        kb["records"]
            .as_array()
            .unwrap()
            .iter()
            .all(|r| r["last_found"]["iteration"] == 2),
        "{kb}"
    );
    // Dropping S1 renormalises the rest: scores differ from the full weighting on the same logs.
    let full = tiny(d.path(), "full", &["--iterations", "1"]);
    let dropped = tiny(
        d.path(),
        "drop",
        &["--iterations", "1", "--drop-score", "s1"],
    );
    let u =
        |dir: &Path| json(&dir.join("iter_01/cand_00/result.json"))["units"][0]["score"].clone();
    assert_eq!(u(&full)["s1"], u(&dropped)["s1"]);
    assert_ne!(u(&full)["score"], u(&dropped)["score"]);
    assert_eq!(json(&dropped.join("config.json"))["score"]["drop"][0], "s1");
}

#[test]
fn concurrent_requests_serve_samples_when_n_is_off() {
    let d = tmp();
    let server = Server::start(vec![Canned::choices(&[(GOOD, "stop")])]);
    let cfg = llm_config(d.path(), &server, "use_n = false\nconcurrency = 3\n");
    let out = d.path().join("run");
    ok(&[
        "evolve",
        "--task",
        "cart-pole",
        "--proposer",
        "llm",
        "--config",
        &cfg,
        "--iterations",
        "1",
        "--samples",
        "3",
        "--train-steps",
        "4096",
        "--out",
        out.to_str().unwrap(),
    ]);
    let reqs = server.requests();
    assert_eq!(reqs.len(), 3);
    assert!(reqs.iter().all(|r| r.body["n"] == 1));
    for j in 0..3 {
        assert!(
            json(&out.join(format!("iter_01/cand_{j:02}/result.json")))["fitness"]
                .as_f64()
                .is_some()
        );
    }
}

/// A proposer that fails every candidate the way the offline proposer does.
struct Refusing;

impl sdkre::proposers::Proposer for Refusing {
    fn describe(&self) -> String {
        "refusing".into()
    }
    fn propose(
        &mut self,
        _: &sdkre::proposers::Request,
        indices: &[u32],
    ) -> Vec<Result<sdkre::proposers::Proposal, sdkre::proposers::ProposeError>> {
        indices
            .iter()
            .map(|_| {
                Err(sdkre::proposers::ProposeError::offline(
                    "no units for this task",
                ))
            })
            .collect()
    }
}

#[test]
fn a_run_whose_proposals_all_fail_reports_the_proposers_own_category() {
    let d = tmp();
    let cfg = sdkre::evolve::EvolveConfig {
        iterations: 1,
        samples: 2,
        ..Default::default()
    };
    let run = sdkre::evolve::Run::create(d.path(), cfg).unwrap();
    let e = run
        .run_with(
            &mut Refusing,
            &|_| {},
            crate::util::compiler(),
            crate::util::sandbox(),
        )
        .unwrap_err();
    assert_eq!(e.category(), "propose", "{e}");
    assert!(e.to_string().contains("no units for this task"), "{e}");
    let r = json(&d.path().join("iter_01/cand_01/result.json"));
    assert_eq!(r["error"]["category"], "propose", "{r}");
    assert_eq!(r["error"]["stage"], "propose", "{r}");
}
