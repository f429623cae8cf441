//! The structured reward prior knowledge base (paper §3.3): scored reward units kept across
//! iterations, runs and tasks.
//!
//! One versioned JSON document. Writes go through [`update`]: an exclusive lock on a sibling
//! `.lock` file, a fresh read, the change, then an atomic replace (temporary file + rename), so
//! two processes upserting at once lose nothing and a crash mid-write leaves the old file whole.
//! A malformed file, or one written by a newer version, is refused and never overwritten.
//!
//! Records are keyed by the hash of their normalised code (comments and spacing ignored, the
//! unit's own name abstracted), so the same unit found again updates its running mean score and
//! reuse count and keeps where it was first found.
//!
//! Reading, writing and locked updates of the file are in `file.rs`.

mod file;
#[cfg(test)]
mod tests;

pub use file::update;

use std::collections::HashMap;
use std::fmt;
use std::path::PathBuf;
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::core::score::{Tier, UnitScore};
use crate::util::hash::sha256_hex;
use crate::util::scan::normalize_code;

/// The document version this build reads and writes.
pub const KB_VERSION: u32 = 1;

/// Where and when a unit was seen.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Origin {
    /// Run identifier.
    pub run: String,
    /// SD-KRE iteration within the run.
    pub iteration: u32,
    /// Candidate within the iteration.
    #[serde(default)]
    pub candidate: Option<u32>,
    /// Seconds since the Unix epoch.
    pub at: u64,
}

/// Running means of the four dimensions and the total.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Scores {
    /// Performance correlation.
    pub s1: f64,
    /// Stability.
    pub s2: f64,
    /// Numerical range.
    pub s3: f64,
    /// Temporal trend.
    pub s4: f64,
    /// Total S.
    pub score: f64,
}

impl From<&UnitScore> for Scores {
    fn from(s: &UnitScore) -> Scores {
        Scores {
            s1: s.s1,
            s2: s.s2,
            s3: s.s3,
            s4: s.s4,
            score: s.score,
        }
    }
}

/// One reward unit in the knowledge base.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Content hash (hex SHA-256 of the task and the normalised snippet).
    pub hash: String,
    /// Unit name as first found.
    pub name: String,
    /// Task identifier.
    pub task: String,
    /// The standalone snippet (a function computing the unit).
    pub snippet: String,
    /// The unit's expression.
    pub expr: String,
    /// Running means over every time the unit was scored.
    pub mean: Scores,
    /// Scores of the latest finding.
    pub last: Scores,
    /// Times the unit was found again after the first (the paper's historical reuse count).
    pub reuse_count: u32,
    /// Times the unit was shown in a prompt.
    #[serde(default)]
    pub prompt_uses: u32,
    /// Where it was first found.
    pub first_found: Origin,
    /// Where it was last found.
    pub last_found: Origin,
    /// Where a unit pulled from a registry came from (`kb pull`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shared: Option<Shared>,
}

/// The origin of a unit pulled from an OCI registry.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shared {
    /// The reference it was pulled from (`registry/repo:tag`).
    pub reference: String,
    /// Its OCI manifest digest.
    pub digest: String,
    /// The trusted key's name that signed it; `None` when unsigned.
    pub signer: Option<String>,
    /// Taken without a signature (`--allow-unsigned`).
    pub unsigned: bool,
    /// The task it was scored on, when it was transferred to another task.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transferred_from: Option<String>,
    /// Seconds since the Unix epoch.
    pub at: u64,
}

impl Record {
    /// The tier of the mean score.
    pub fn tier(&self) -> Tier {
        Tier::of(self.mean.score)
    }

    /// Times scored: the first finding plus every reuse.
    pub fn times_scored(&self) -> u32 {
        self.reuse_count + 1
    }
}

/// A knowledge base document.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KnowledgeBase {
    /// Document version.
    pub version: u32,
    /// Records, in order of first finding.
    pub records: Vec<Record>,
    #[serde(skip)]
    index: HashMap<String, usize>,
}

impl Default for KnowledgeBase {
    fn default() -> KnowledgeBase {
        KnowledgeBase {
            version: KB_VERSION,
            records: Vec::new(),
            index: HashMap::new(),
        }
    }
}

/// Why a knowledge base could not be used.
#[derive(Debug, thiserror::Error)]
pub enum KbError {
    /// Reading, locking or writing failed.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What failed.
        message: String,
    },
    /// The file is not a knowledge base document.
    #[error("{path} is not a valid sdkre knowledge base ({message}); it was left untouched")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// The parse error.
        message: String,
    },
    /// The file was written by a newer sdkre.
    #[error(
        "{path} is knowledge base version {found}; this sdkre reads version {KB_VERSION} (upgrade sdkre); it was left untouched"
    )]
    NewerVersion {
        /// The file.
        path: PathBuf,
        /// Its version.
        found: u32,
    },
}

/// A unit found in a scored candidate, ready to upsert.
#[derive(Clone, Debug)]
pub struct Finding<'a> {
    /// Unit name.
    pub name: &'a str,
    /// Task identifier.
    pub task: &'a str,
    /// Standalone snippet.
    pub snippet: &'a str,
    /// Expression.
    pub expr: &'a str,
    /// Its scores.
    pub score: &'a UnitScore,
    /// Where it was found.
    pub origin: Origin,
}

/// Seconds since the Unix epoch.
pub fn now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// The content hash of a unit: task plus normalised snippet, with the unit's name abstracted so a
/// renamed but otherwise identical unit is the same record.
pub fn content_hash(task: &str, name: &str, snippet: &str) -> String {
    let normal = normalize_code(snippet);
    let abstracted = replace_ident(&normal, name, "__unit__");
    sha256_hex(&[task.as_bytes(), abstracted.as_bytes()])
}

/// Replaces whole-identifier occurrences of `from` by `to`.
pub fn replace_ident(code: &str, from: &str, to: &str) -> String {
    if from.is_empty() {
        return code.to_string();
    }
    let is_ident = |c: char| c.is_alphanumeric() || c == '_';
    let mut out = String::with_capacity(code.len());
    let mut rest = code;
    while let Some(p) = rest.find(from) {
        let prev = if p > 0 {
            rest[..p].chars().last()
        } else {
            out.chars().last()
        };
        let before_ok = !prev.is_some_and(is_ident);
        let after_ok = !rest[p + from.len()..].chars().next().is_some_and(is_ident);
        out.push_str(&rest[..p]);
        out.push_str(if before_ok && after_ok { to } else { from });
        rest = &rest[p + from.len()..];
    }
    out.push_str(rest);
    out
}

impl KnowledgeBase {
    fn reindex(&mut self) {
        self.index = self
            .records
            .iter()
            .enumerate()
            .map(|(i, r)| (r.hash.clone(), i))
            .collect();
    }

    /// Number of records.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether there are no records.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    /// The record with this hash, or the only one whose hash starts with `prefix`.
    pub fn get(&self, prefix: &str) -> Option<&Record> {
        if let Some(&i) = self.index.get(prefix) {
            return Some(&self.records[i]);
        }
        let mut matches = self
            .records
            .iter()
            .filter(|r| r.hash.starts_with(prefix) || r.name == prefix);
        let first = matches.next()?;
        matches.next().is_none().then_some(first)
    }

    /// Inserts a finding, or folds it into the record with the same content hash (running mean
    /// of the scores, reuse count + 1, first finding kept). Returns the record's hash.
    pub fn upsert(&mut self, f: &Finding<'_>) -> String {
        let hash = content_hash(f.task, f.name, f.snippet);
        let s = Scores::from(f.score);
        if let Some(&i) = self.index.get(&hash) {
            let r = &mut self.records[i];
            let n = f64::from(r.times_scored());
            let mix = |old: f64, new: f64| old + (new - old) / (n + 1.0);
            r.mean = Scores {
                s1: mix(r.mean.s1, s.s1),
                s2: mix(r.mean.s2, s.s2),
                s3: mix(r.mean.s3, s.s3),
                s4: mix(r.mean.s4, s.s4),
                score: mix(r.mean.score, s.score),
            };
            r.last = s;
            r.reuse_count += 1;
            r.last_found = f.origin.clone();
        } else {
            self.index.insert(hash.clone(), self.records.len());
            self.records.push(Record {
                hash: hash.clone(),
                name: f.name.to_string(),
                task: f.task.to_string(),
                snippet: f.snippet.to_string(),
                expr: f.expr.to_string(),
                mean: s,
                last: s,
                reuse_count: 0,
                prompt_uses: 0,
                first_found: f.origin.clone(),
                last_found: f.origin.clone(),
                shared: None,
            });
        }
        hash
    }

    /// The `k` records with the highest mean score, for one task or (with `None`) across tasks.
    /// Ties go to the earlier finding.
    pub fn top_k(&self, task: Option<&str>, k: usize) -> Vec<&Record> {
        let mut idx: Vec<usize> = (0..self.records.len())
            .filter(|&i| task.is_none_or(|t| self.records[i].task == t))
            .collect();
        let cmp = |a: &usize, b: &usize| {
            let (ra, rb) = (&self.records[*a], &self.records[*b]);
            rb.mean.score.total_cmp(&ra.mean.score).then(a.cmp(b))
        };
        if k < idx.len() {
            idx.select_nth_unstable_by(k, cmp);
            idx.truncate(k);
        }
        idx.sort_by(cmp);
        idx.into_iter().map(|i| &self.records[i]).collect()
    }

    /// Like [`KnowledgeBase::top_k`], but at most one record per unit name (a trailing `_2`,
    /// `_3`... counts as the same name), so a prompt shows `k` different ideas rather than
    /// variants of one.
    pub fn top_k_distinct(&self, task: Option<&str>, k: usize) -> Vec<&Record> {
        let base = |n: &str| -> String {
            match n.rsplit_once('_') {
                Some((b, d))
                    if !b.is_empty() && !d.is_empty() && d.bytes().all(|c| c.is_ascii_digit()) =>
                {
                    b.to_string()
                }
                _ => n.to_string(),
            }
        };
        let mut seen = std::collections::HashSet::new();
        self.top_k(task, usize::MAX)
            .into_iter()
            .filter(|r| seen.insert(base(&r.name)))
            .take(k)
            .collect()
    }

    /// Records that a prompt showed these units.
    pub fn mark_used(&mut self, hashes: &[String]) {
        for h in hashes {
            if let Some(&i) = self.index.get(h) {
                self.records[i].prompt_uses += 1;
            }
        }
    }

    /// Removes records whose mean score is below `threshold` (of one task, or all); returns how
    /// many were removed.
    pub fn prune(&mut self, threshold: f64, task: Option<&str>) -> usize {
        let before = self.records.len();
        self.records
            .retain(|r| !(r.mean.score < threshold && task.is_none_or(|t| r.task == t)));
        self.reindex();
        before - self.records.len()
    }

    /// Merges the records of another knowledge base: new hashes are added, known ones combine
    /// their running means (weighted by times scored), reuse and prompt counts, keeping the
    /// earlier first finding. Returns (added, merged).
    pub fn merge(&mut self, other: &KnowledgeBase) -> (usize, usize) {
        let (mut added, mut merged) = (0, 0);
        for o in &other.records {
            if let Some(&i) = self.index.get(&o.hash) {
                let r = &mut self.records[i];
                let (na, nb) = (f64::from(r.times_scored()), f64::from(o.times_scored()));
                let w = |a: f64, b: f64| (a * na + b * nb) / (na + nb);
                r.mean = Scores {
                    s1: w(r.mean.s1, o.mean.s1),
                    s2: w(r.mean.s2, o.mean.s2),
                    s3: w(r.mean.s3, o.mean.s3),
                    s4: w(r.mean.s4, o.mean.s4),
                    score: w(r.mean.score, o.mean.score),
                };
                r.reuse_count += o.reuse_count + 1;
                r.prompt_uses += o.prompt_uses;
                if o.first_found.at < r.first_found.at {
                    r.first_found = o.first_found.clone();
                }
                if r.shared.is_none() {
                    r.shared = o.shared.clone();
                }
                if o.last_found.at > r.last_found.at {
                    r.last_found = o.last_found.clone();
                    r.last = o.last;
                }
                merged += 1;
            } else {
                self.index.insert(o.hash.clone(), self.records.len());
                self.records.push(o.clone());
                added += 1;
            }
        }
        (added, merged)
    }

    /// A knowledge base of these records (the last of equal hashes wins).
    pub fn from_records(records: Vec<Record>) -> KnowledgeBase {
        let mut kb = KnowledgeBase {
            records,
            ..KnowledgeBase::default()
        };
        kb.reindex();
        kb
    }

    /// A copy holding only one task's records (or all of them).
    pub fn subset(&self, task: Option<&str>) -> KnowledgeBase {
        let mut kb = KnowledgeBase {
            records: self
                .records
                .iter()
                .filter(|r| task.is_none_or(|t| r.task == t))
                .cloned()
                .collect(),
            ..KnowledgeBase::default()
        };
        kb.reindex();
        kb
    }
}

impl fmt::Display for Record {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} ({}, S {:.3}, {})",
            &self.hash[..12],
            self.name,
            self.task,
            self.mean.score,
            self.tier()
        )
    }
}
