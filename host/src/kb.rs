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

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};

use crate::hash::sha256_hex;
use crate::scan::normalize_code;
use crate::score::{Tier, UnitScore};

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

    /// Parses a document; `path` is only for messages.
    pub fn parse(text: &str, path: &Path) -> Result<KnowledgeBase, KbError> {
        // The version is read first, skipping the records, so a newer document is refused
        // before its records are interpreted by this version's rules.
        #[derive(Deserialize)]
        struct Head {
            version: Option<u64>,
            #[serde(rename = "records")]
            _records: Option<serde::de::IgnoredAny>,
        }
        let head: Head = serde_json::from_str(text).map_err(|e| KbError::Malformed {
            path: path.into(),
            message: e.to_string(),
        })?;
        let version = head.version.ok_or_else(|| KbError::Malformed {
            path: path.into(),
            message: "no \"version\" field".into(),
        })?;
        if version > u64::from(KB_VERSION) {
            return Err(KbError::NewerVersion {
                path: path.into(),
                found: version as u32,
            });
        }
        let mut kb: KnowledgeBase = serde_json::from_str(text).map_err(|e| KbError::Malformed {
            path: path.into(),
            message: e.to_string(),
        })?;
        kb.version = KB_VERSION;
        kb.reindex();
        if kb.index.len() != kb.records.len() {
            return Err(KbError::Malformed {
                path: path.into(),
                message: "duplicate record hashes".into(),
            });
        }
        Ok(kb)
    }

    /// Loads a knowledge base; a missing file is an empty one.
    pub fn load(path: &Path) -> Result<KnowledgeBase, KbError> {
        match std::fs::read_to_string(path) {
            Ok(text) => KnowledgeBase::parse(&text, path),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(KnowledgeBase::default()),
            Err(e) => Err(KbError::Io {
                path: path.into(),
                message: e.to_string(),
            }),
        }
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

    /// The document as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a knowledge base serialises")
    }

    /// Writes the document atomically (no lock: use [`update`] when others may write).
    pub fn save(&self, path: &Path) -> Result<(), KbError> {
        crate::atomic::write(path, self.to_json().as_bytes()).map_err(|e| KbError::Io {
            path: path.into(),
            message: e.to_string(),
        })
    }
}

/// Loads the knowledge base at `path` under an exclusive lock, applies `change`, and writes it back
/// atomically; returns what `change` returned. Nothing is written when loading fails.
pub fn update<T>(path: &Path, change: impl FnOnce(&mut KnowledgeBase) -> T) -> Result<T, KbError> {
    let io = |message: String| KbError::Io {
        path: path.into(),
        message,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| io(e.to_string()))?;
    }
    let mut lock_path = path.as_os_str().to_owned();
    lock_path.push(".lock");
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(|e| io(format!("cannot open the lock file: {e}")))?;
    lock.lock().map_err(|e| io(format!("cannot lock: {e}")))?;
    let mut kb = KnowledgeBase::load(path)?;
    let out = change(&mut kb);
    kb.save(path)?;
    drop(lock);
    Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn score(s: f64) -> UnitScore {
        UnitScore {
            s1: s,
            s2: s,
            s3: s,
            s4: s,
            score: s,
            tier: Tier::of(s),
        }
    }

    fn origin(it: u32) -> Origin {
        Origin {
            run: "r".into(),
            iteration: it,
            candidate: None,
            at: 100 + u64::from(it),
        }
    }

    fn finding<'a>(name: &'a str, snippet: &'a str, s: &'a UnitScore, it: u32) -> Finding<'a> {
        Finding {
            name,
            task: "cart-pole",
            snippet,
            expr: "e",
            score: s,
            origin: origin(it),
        }
    }

    #[test]
    fn same_code_found_again_updates_the_running_mean() {
        let mut kb = KnowledgeBase::default();
        let (a, b) = (score(0.6), score(0.9));
        let h1 = kb.upsert(&finding(
            "upright",
            "fn upright(o: &Obs) -> f32 {\n    o.x // tall\n}",
            &a,
            1,
        ));
        let h2 = kb.upsert(&finding(
            "stand_tall",
            "fn stand_tall(o:&Obs)->f32{ o.x }",
            &b,
            2,
        ));
        assert_eq!(
            h1, h2,
            "whitespace, comments and the unit's name do not matter"
        );
        assert_eq!(kb.len(), 1);
        let r = &kb.records[0];
        assert!((r.mean.score - 0.75).abs() < 1e-12);
        assert_eq!(r.reuse_count, 1);
        assert_eq!(r.name, "upright");
        assert_eq!(r.first_found.iteration, 1);
        assert_eq!(r.last_found.iteration, 2);
        assert_eq!(r.last.score, 0.9);
    }

    #[test]
    fn different_code_or_task_is_a_new_record() {
        let mut kb = KnowledgeBase::default();
        let s = score(0.5);
        kb.upsert(&finding("a", "fn a(o: &Obs) -> f32 { o.x }", &s, 1));
        kb.upsert(&finding("a", "fn a(o: &Obs) -> f32 { o.y }", &s, 1));
        let mut other = finding("a", "fn a(o: &Obs) -> f32 { o.x }", &s, 1);
        other.task = "ball-balance";
        kb.upsert(&other);
        assert_eq!(kb.len(), 3);
    }

    #[test]
    fn top_k_by_task_and_across_tasks() {
        let mut kb = KnowledgeBase::default();
        let scores: Vec<UnitScore> = [0.2, 0.9, 0.5, 0.9, 0.7]
            .iter()
            .map(|&s| score(s))
            .collect();
        let snippets: Vec<String> = (0..5)
            .map(|i| format!("fn u(o: &Obs) -> f32 {{ {i}.0 }}"))
            .collect();
        for (i, s) in scores.iter().enumerate() {
            let mut f = finding("u", &snippets[i], s, i as u32);
            if i == 4 {
                f.task = "quadcopter";
            }
            kb.upsert(&f);
        }
        let top: Vec<f64> = kb
            .top_k(Some("cart-pole"), 3)
            .iter()
            .map(|r| r.mean.score)
            .collect();
        assert_eq!(top, vec![0.9, 0.9, 0.5]);
        assert_eq!(
            kb.top_k(Some("cart-pole"), 3)[0].first_found.iteration,
            1,
            "ties go to the earlier finding"
        );
        let all: Vec<f64> = kb.top_k(None, 3).iter().map(|r| r.mean.score).collect();
        assert_eq!(all, vec![0.9, 0.9, 0.7]);
        assert_eq!(kb.top_k(Some("cart-pole"), 10).len(), 4);
        let hashes: Vec<String> = kb.top_k(None, 2).iter().map(|r| r.hash.clone()).collect();
        kb.mark_used(&hashes);
        assert_eq!(kb.records.iter().map(|r| r.prompt_uses).sum::<u32>(), 2);
        assert_eq!(kb.prune(0.6, Some("cart-pole")), 2);
        assert_eq!(kb.len(), 3);
    }

    #[test]
    fn top_k_distinct_shows_one_record_per_name() {
        let mut kb = KnowledgeBase::default();
        for (name, snip, sc) in [
            ("a", "1.0", 0.9),
            ("a", "2.0", 0.85),
            ("a_2", "3.0", 0.8),
            ("b", "4.0", 0.5),
        ] {
            let s = score(sc);
            kb.upsert(&finding(name, snip, &s, 1));
        }
        let names: Vec<&str> = kb
            .top_k_distinct(Some("cart-pole"), 3)
            .iter()
            .map(|r| r.name.as_str())
            .collect();
        assert_eq!(names, vec!["a", "b"]);
        assert_eq!(kb.top_k(Some("cart-pole"), 3).len(), 3);
    }

    #[test]
    fn malformed_and_newer_files_are_refused_and_left_alone() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("kb.json");
        std::fs::write(&p, "{ not json").unwrap();
        assert!(matches!(update(&p, |_| ()), Err(KbError::Malformed { .. })));
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "{ not json");
        std::fs::write(&p, r#"{"version": 7, "records": []}"#).unwrap();
        let e = update(&p, |_| ()).unwrap_err();
        assert!(matches!(e, KbError::NewerVersion { found: 7, .. }), "{e}");
        assert!(e.to_string().contains("upgrade"), "{e}");
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            r#"{"version": 7, "records": []}"#
        );
    }

    #[test]
    fn concurrent_locked_updates_lose_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("kb.json");
        std::thread::scope(|sc| {
            for t in 0..4 {
                let p = &p;
                sc.spawn(move || {
                    for i in 0..25 {
                        let s = score(0.5);
                        let snippet = format!("fn u(o: &Obs) -> f32 {{ {t}.{i} }}");
                        update(p, |kb| kb.upsert(&finding("u", &snippet, &s, 0))).unwrap();
                    }
                });
            }
        });
        assert_eq!(
            KnowledgeBase::load(&p).unwrap().len(),
            100,
            "every update must survive"
        );
        assert!(
            !dir.path().read_dir().unwrap().any(|e| e
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".tmp")),
            "no temp files left"
        );
    }

    #[test]
    fn round_trips_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/kb.json");
        let s = score(0.8);
        update(&p, |kb| {
            kb.upsert(&finding("a", "fn a(o: &Obs) -> f32 { 1.0 }", &s, 0))
        })
        .unwrap();
        let kb = KnowledgeBase::load(&p).unwrap();
        assert_eq!(kb.len(), 1);
        assert_eq!(kb.records[0].tier(), Tier::Core);
        assert!(kb.get(&kb.records[0].hash[..8]).is_some());
        assert!(kb.get("a").is_some());
    }

    #[test]
    fn merge_combines_counts_and_means() {
        let (a, b) = (score(0.4), score(0.8));
        let mut x = KnowledgeBase::default();
        x.upsert(&finding("u", "fn u(o: &Obs) -> f32 { 1.0 }", &a, 5));
        let mut y = KnowledgeBase::default();
        y.upsert(&finding("u", "fn u(o: &Obs) -> f32 { 1.0 }", &b, 2));
        y.upsert(&finding("v", "fn v(o: &Obs) -> f32 { 2.0 }", &b, 2));
        assert_eq!(x.merge(&y), (1, 1));
        let r = x.get(&x.records[0].hash.clone()).unwrap();
        assert!((r.mean.score - 0.6).abs() < 1e-12);
        assert_eq!(r.reuse_count, 1);
        assert_eq!(r.first_found.iteration, 2, "the earlier finding is kept");
    }

    #[test]
    fn replace_ident_respects_boundaries() {
        assert_eq!(replace_ident("a_b a b_a a", "a", "X"), "a_b X b_a X");
        assert_eq!(
            replace_ident("fn up(o)->f32{up_x+up}", "up", "U"),
            "fn U(o)->f32{up_x+U}"
        );
        assert_eq!(replace_ident("a_bb b", "b", "X"), "a_bb X");
    }
}
