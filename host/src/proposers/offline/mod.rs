//! The offline proposer, which needs no network and no key. It is not a language model. It
//! writes candidates in the same source format by recombining units: on the first round a random subset of the task's unit library
//! (`host/offline/<task>.toml`) with mutated constants; on later rounds the knowledge base's top
//! units (core units kept, auxiliary ones mutated, invalid ones mostly dropped) plus one
//! exploration unit from the library; in Eureka mode, the best reward so far with mutated
//! constants plus one exploration unit. It is deterministic for a seed: candidate `j` of
//! iteration `i` draws from its own random stream, whatever order candidates are made in.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::sync::LazyLock;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use regex::Regex;
use serde::Deserialize;

use super::{Proposal, ProposeError, Proposer, Request};
use crate::core::score::Tier;
use crate::util::scan::{mask, matching_close};

/// One unit of the offline proposer's task library.
#[derive(Clone, Debug, PartialEq, Deserialize)]
pub struct LibraryUnit {
    /// Unit name.
    pub name: String,
    /// A Rust expression over `o: &Obs`.
    pub body: String,
}

#[derive(Deserialize)]
struct Library {
    unit: Vec<LibraryUnit>,
}

/// The unit library of a task, when the offline proposer has one: the built-in Rust tasks' from
/// `host/offline/`, a task file's from its `[[offline]]` tables (the ant's and the humanoid's
/// included). `task` is a task name or the path of a task file.
pub fn library(task: &str) -> Option<Vec<LibraryUnit>> {
    let text = match task {
        "cart-pole" => include_str!("../../../offline/cart-pole.toml"),
        "ball-balance" => include_str!("../../../offline/ball-balance.toml"),
        "quadcopter" => include_str!("../../../offline/quadcopter.toml"),
        other => {
            let def = sdkre_tasks::resolve(other).ok()?;
            let units: Vec<LibraryUnit> = def
                .offline
                .into_iter()
                .map(|(name, body)| LibraryUnit { name, body })
                .collect();
            return (!units.is_empty()).then_some(units);
        }
    };
    Some(
        toml::from_str::<Library>(text)
            .expect("built-in unit library parses")
            .unit,
    )
}

/// Refuses a task the offline proposer has no unit library for, saying what to do instead.
pub fn check_task(task: &str) -> Result<(), ProposeError> {
    match library(task) {
        Some(_) => Ok(()),
        None => Err(ProposeError::offline(format!(
            "the offline proposer has no unit library for task `{task}` (every built-in task \
             has one; a task file gives one in `[[offline]]` tables, see tasks/models/ant.toml); \
             use `--proposer llm`"
        ))),
    }
}

/// A unit as the offline proposer assembles it.
#[derive(Clone, Debug, PartialEq)]
struct Gen {
    name: String,
    param: String,
    body: String,
    /// Supporting top-level items (name, text).
    support: Vec<(String, String)>,
}

impl Gen {
    /// A library unit with its constants mutated (each with probability 1/2).
    fn from_library(u: &LibraryUnit, rng: &mut impl Rng) -> Gen {
        Gen {
            name: u.name.clone(),
            param: "o".into(),
            body: mutate(&u.body, 0.5, rng),
            support: Vec::new(),
        }
    }
}

static RE_FLOAT: LazyLock<Regex> =
    LazyLock::new(|| Regex::new(r"\b\d+\.\d+(?:[eE]-?\d+)?\b").expect("re"));

/// A KB snippet as a unit to recombine: the body of its unit function and the items it needs.
fn from_snippet(name: &str, snippet: &str) -> Option<Gen> {
    let p = crate::core::snippet::parts(snippet).ok()?;
    let mut body = p.body.to_string();
    // `{ ... }` as the whole body: unwrap, so reuse does not nest blocks.
    while body.starts_with('{') && matching_close(&mask(&body), 0) == Some(body.len() - 1) {
        body = body[1..body.len() - 1].trim().to_string();
    }
    Some(Gen {
        name: name.to_string(),
        param: p.param,
        body,
        support: p
            .support
            .into_iter()
            .map(|(n, t)| (n, t.to_string()))
            .collect(),
    })
}

/// Multiplies each float literal of `body` (outside comments and strings) by a factor in
/// [1/2, 2] with probability `p`.
fn mutate(body: &str, p: f64, rng: &mut impl Rng) -> String {
    let m = mask(body);
    let mut out = String::new();
    let mut last = 0;
    for f in RE_FLOAT.find_iter(&m) {
        let Ok(v) = body[f.start()..f.end()].parse::<f64>() else {
            continue;
        };
        if v == 0.0 || !rng.random_bool(p) {
            continue;
        }
        let factor = rng
            .random_range(-std::f64::consts::LN_2..std::f64::consts::LN_2)
            .exp();
        out.push_str(&body[last..f.start()]);
        out.push_str(&float_literal(v * factor));
        last = f.end();
    }
    out.push_str(&body[last..]);
    out
}

fn float_literal(v: f64) -> String {
    let s = format!("{v:.4}");
    let t = s.trim_end_matches('0');
    if t.ends_with('.') {
        format!("{t}0")
    } else {
        t.to_string()
    }
}

fn render(units: &[Gen], note: &str) -> String {
    let mut items = String::new();
    let mut seen = BTreeSet::new();
    for u in units {
        for (n, text) in &u.support {
            if seen.insert(n.clone()) {
                items.push_str(text.trim());
                items.push_str("\n\n");
            }
        }
    }
    let mut body = String::new();
    for u in units {
        let m = mask(&u.body);
        let single = !m.contains(';') && u.param == "o";
        if single {
            let _ = writeln!(
                body,
                "    let {} = {};",
                u.name,
                u.body.trim().replace('\n', "\n    ")
            );
        } else {
            let rebind = if u.param == "o" {
                String::new()
            } else {
                format!("let {} = o;\n        ", u.param)
            };
            let _ = writeln!(
                body,
                "    let {} = {{\n        {rebind}{}\n    }};",
                u.name,
                u.body.trim().replace('\n', "\n    ")
            );
        }
    }
    let names: Vec<&str> = units.iter().map(|u| u.name.as_str()).collect();
    let _ = writeln!(body, "    let total = {};", names.join(" + "));
    let dict: Vec<String> = names.iter().map(|n| format!("\"{n}\" => {n}")).collect();
    let _ = writeln!(body, "    (total, rew_dict! {{ {} }})", dict.join(", "));
    format!(
        "This candidate was written by sdkre's offline proposer (deterministic recombination and mutation of known units; not a language model). {note}\n\n```rust\n{items}pub fn compute_reward(o: &Obs) -> (f32, RewDict) {{\n{body}}}\n```\n"
    )
}

/// The offline proposer.
#[derive(Clone, Debug)]
pub struct Offline {
    seed: u64,
}

impl Offline {
    /// An offline proposer with a seed.
    pub fn new(seed: u64) -> Offline {
        Offline { seed }
    }

    /// Candidate `index` for `request`, as reply text.
    pub fn candidate(&self, request: &Request, index: u32) -> Result<String, ProposeError> {
        check_task(&request.task)?;
        let lib = library(&request.task).expect("checked");
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(((request.iteration as u64) << 32) | index as u64);
        let mut units: Vec<Gen> = Vec::new();
        let push = |units: &mut Vec<Gen>, mut g: Gen| {
            let taken = |n: &str, us: &Vec<Gen>| us.iter().any(|u| u.name == n);
            if taken(&g.name, units) {
                let mut k = 2;
                while taken(&format!("{}_{k}", g.name), units) {
                    k += 1;
                }
                g.name = format!("{}_{k}", g.name);
            }
            // A support item of the same name but different text would not compile beside the other.
            let clash = units
                .iter()
                .flat_map(|u| &u.support)
                .any(|(n, t)| g.support.iter().any(|(n2, t2)| n == n2 && t != t2));
            if !clash {
                units.push(g);
            }
        };
        let note;
        let mut skipped = Vec::new();
        if let Some(best) = &request.best_source {
            note =
                "It mutates the constants of the best reward so far and adds one exploration unit.";
            let d = crate::core::decouple::decouple(best).map_err(|e| {
                ProposeError::offline(format!(
                    "the best reward so far cannot be decoupled ({e}); the offline proposer \
                     recombines units and has none to start from"
                ))
            })?;
            for u in d.units {
                match from_snippet(&u.name, &u.snippet) {
                    Some(g) => {
                        let body = mutate(&g.body, 0.6, &mut rng);
                        push(&mut units, Gen { body, ..g });
                    }
                    None => skipped.push(u.name),
                }
            }
        } else if !request.units.is_empty() {
            note = "It keeps the knowledge base's core units, mutates the auxiliary ones, mostly drops the invalid ones, and adds one exploration unit.";
            for u in &request.units {
                let Some(g) = from_snippet(&u.name, &u.snippet) else {
                    skipped.push(u.name.clone());
                    continue;
                };
                let (keep, p) = match Tier::of(u.score) {
                    Tier::Core => (true, if rng.random_bool(0.75) { 0.0 } else { 0.5 }),
                    Tier::Auxiliary => (true, 0.7),
                    Tier::Invalid => (rng.random_bool(0.3), 0.9),
                };
                if keep {
                    let body = mutate(&g.body, p, &mut rng);
                    push(&mut units, Gen { body, ..g });
                }
            }
        } else {
            note = "It draws a random subset of the task's unit library with mutated constants.";
            let mut pool: Vec<&LibraryUnit> = lib.iter().collect();
            let n = rng.random_range(2..=4usize).min(pool.len());
            for _ in 0..n {
                let u = pool.remove(rng.random_range(0..pool.len()));
                push(&mut units, Gen::from_library(u, &mut rng));
            }
        }
        if request.best_source.is_some() || !request.units.is_empty() || units.is_empty() {
            let fresh: Vec<&LibraryUnit> = lib
                .iter()
                .filter(|l| !units.iter().any(|u| u.name == l.name))
                .collect();
            if !fresh.is_empty() {
                let u = fresh[rng.random_range(0..fresh.len())];
                push(&mut units, Gen::from_library(u, &mut rng));
            }
        }
        if units.is_empty() {
            return Err(ProposeError::offline(format!(
                "no unit to write a candidate from: the library of `{}` and the units shown are all \
                 unusable",
                request.task
            )));
        }
        let note = if skipped.is_empty() {
            note.to_string()
        } else {
            format!(
                "{note} Left out, because their snippets have no `fn NAME(o: &Obs) -> f32`: {}.",
                skipped.join(", ")
            )
        };
        Ok(render(&units, &note))
    }
}

impl Proposer for Offline {
    fn describe(&self) -> String {
        format!(
            "offline proposer (seed {}; deterministic unit recombination, not an LLM)",
            self.seed
        )
    }

    fn propose(
        &mut self,
        request: &Request,
        indices: &[u32],
    ) -> Vec<Result<Proposal, ProposeError>> {
        indices
            .iter()
            .map(|&i| {
                self.candidate(request, i).map(|reply| Proposal {
                    reply,
                    usage: None,
                    truncated: false,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::proposers::UnitRef;

    fn decouple_reply(reply: &str) -> crate::core::decouple::Decoupled {
        crate::core::decouple::decouple(&crate::compiler::unwrap::extract_code(reply).unwrap())
            .unwrap()
    }

    fn request(iteration: u32, units: Vec<UnitRef>) -> Request {
        Request {
            task: "cart-pole".into(),
            iteration,
            messages: Vec::new(),
            units,
            best_source: None,
        }
    }

    #[test]
    fn libraries_parse_and_every_task_has_one() {
        for t in sdkre_tasks::names() {
            assert!(library(t).unwrap().len() >= 5, "{t}");
        }
    }

    #[test]
    fn a_task_without_a_library_is_refused_not_filled_with_a_constant() {
        let p = Offline::new(0);
        let mut r = request(1, Vec::new());
        r.task = "my-robot".into();
        let e = p.candidate(&r, 0).unwrap_err();
        assert_eq!(e.category, "propose");
        assert!(
            e.message.contains("no unit library for task `my-robot`"),
            "{}",
            e.message
        );
        assert!(check_task("my-robot").is_err() && check_task("cart-pole").is_ok());
    }

    #[test]
    fn a_best_reward_without_units_is_refused_and_unusable_units_are_named() {
        let p = Offline::new(0);
        let mut r = request(2, Vec::new());
        r.best_source = Some(
            "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    (1.0, RewDict::empty())\n}"
                .into(),
        );
        let e = p.candidate(&r, 0).unwrap_err();
        assert_eq!(e.category, "propose");
        assert!(e.message.contains("cannot be decoupled"), "{}", e.message);
        let broken = UnitRef {
            name: "broken".into(),
            snippet: "const X: f32 = 1.0;".into(),
            score: 0.9,
        };
        let reply = p.candidate(&request(2, vec![broken]), 0).unwrap();
        assert!(
            reply.contains("Left out") && reply.contains("broken"),
            "{reply}"
        );
    }

    #[test]
    fn the_quadcopter_thrust_penalty_reads_the_rotor_thrusts() {
        // actions[0..8] are arm and rotor servo targets; actions[8..12] the four rotor thrusts.
        let lib = library("quadcopter").unwrap();
        let u = lib.iter().find(|u| u.name == "thrust_penalty").unwrap();
        let re = Regex::new(r"o\.actions\[(\d+)\]").unwrap();
        let read: BTreeSet<usize> = re
            .captures_iter(&u.body)
            .map(|c| c[1].parse().unwrap())
            .collect();
        assert_eq!(read, (8..12).collect(), "{}", u.body);
    }

    #[test]
    fn deterministic_per_candidate_and_varied_across_candidates() {
        let p = Offline::new(3);
        let r = request(1, Vec::new());
        assert_eq!(p.candidate(&r, 2).unwrap(), p.candidate(&r, 2).unwrap());
        let all: BTreeSet<String> = (0..6).map(|i| p.candidate(&r, i).unwrap()).collect();
        assert!(all.len() >= 5, "candidates should differ");
        assert_ne!(
            Offline::new(4).candidate(&r, 2).unwrap(),
            p.candidate(&r, 2).unwrap()
        );
    }

    #[test]
    fn candidates_validate_and_decouple_into_their_units() {
        let p = Offline::new(0);
        for i in 0..8 {
            let reply = p.candidate(&request(1, Vec::new()), i).unwrap();
            assert!(reply.contains("not a language model"));
            let code = crate::compiler::unwrap::extract_code(&reply).unwrap();
            crate::compiler::validate::validate(&code).unwrap_or_else(|e| panic!("{e}\n{code}"));
            let d = crate::core::decouple::decouple(&code).unwrap();
            assert_eq!(d.stage, 1);
        }
    }

    #[test]
    fn kb_units_round_trip_through_snippets_without_growing() {
        let p = Offline::new(1);
        let first = p.candidate(&request(1, Vec::new()), 0).unwrap();
        let d = decouple_reply(&first);
        let units: Vec<UnitRef> = d
            .units
            .iter()
            .map(|u| UnitRef {
                name: u.name.clone(),
                snippet: u.snippet.clone(),
                score: 0.9,
            })
            .collect();
        let mut second = String::new();
        for i in 0..4 {
            second = p.candidate(&request(2, units.clone()), i).unwrap();
            crate::compiler::validate::validate(
                &crate::compiler::unwrap::extract_code(&second).unwrap(),
            )
            .unwrap();
        }
        let d2 = decouple_reply(&second);
        for u in &d.units {
            let again = d2
                .units
                .iter()
                .find(|x| x.name == u.name)
                .expect("core unit kept");
            assert!(
                again.snippet.matches('{').count() <= u.snippet.matches('{').count(),
                "{}\n{}",
                u.snippet,
                again.snippet
            );
        }
        assert!(
            d2.units.len() > d.units.len(),
            "an exploration unit is added"
        );
    }

    #[test]
    fn mutation_changes_only_float_literals_outside_comments() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let body = "-0.5 * o.x /* 2.0 */ + 3.0";
        let m = mutate(body, 1.0, &mut rng);
        assert!(m.contains("/* 2.0 */"), "{m}");
        assert!(!m.starts_with("-0.5 "), "{m}");
        assert_eq!(float_literal(2.0), "2.0");
        assert_eq!(float_literal(0.123456), "0.1235");
    }
}
