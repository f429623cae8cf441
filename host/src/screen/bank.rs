//! A task's trajectory bank: episodes of reward rows recorded from the task itself, each with the
//! TPS the task gave it and where it came from (a random policy, zero actions, the human reward's
//! policy part way through its training, or a probe of known-bad behaviour).
//!
//! The file (`.bank`) is one line `sdkre-bank/1`, one line of JSON (the [`Header`]), then the
//! rows of every episode in order as little-endian `f32`s. The header's `hash` is the SHA-256 of
//! the header written with an empty hash followed by the rows: a truncated file, an edited
//! header or edited rows, and a bank of another task (or of another layout of it) are refused
//! with `error[bank]` naming the file.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::ScreenError;

/// The first line of every bank file.
pub const MAGIC: &str = "sdkre-bank/1";

/// What marks an episode as a probe: behaviour a careless reward pays for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ProbeMark {
    /// The probe's name (`standing_still`, `shaking`, ...).
    pub name: String,
    /// What it shows, in words (for feedback to a proposer).
    pub about: String,
    /// Episodes of this TPS or more are the ones the probe must be paid less than.
    pub below: f64,
}

/// One recorded episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// Where it came from: `random`, `zero`, `human@20%`, `probe:shaking`.
    pub source: String,
    /// The task's TPS of the episode.
    pub tps: f64,
    /// Its steps (rows).
    pub steps: u32,
    /// Set for a probe's episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe: Option<ProbeMark>,
}

/// How the bank was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The sdkre version that built it.
    pub sdkre: String,
    /// Env-steps of the training its policies came from (0: they were given, `--from`).
    pub train_steps: u64,
    /// The seed of its episodes and of that training.
    pub seed: u64,
    /// Seconds the build took.
    pub seconds: f64,
}

/// A bank file's header.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    /// The task.
    pub task: String,
    /// The layout hash of its rows.
    pub layout: String,
    /// Values per row.
    pub row_width: usize,
    /// How it was made.
    pub built: Provenance,
    /// The episodes, in the order of their rows.
    pub episodes: Vec<EpisodeInfo>,
    /// SHA-256 of the header (with this field empty) and the rows.
    pub hash: String,
}

/// A bank in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct Bank {
    /// Its header (the hash filled in by [`Bank::write`] and checked by [`Bank::read`]).
    pub header: Header,
    /// Every episode's rows, concatenated in the header's order.
    pub rows: Vec<f32>,
}

impl Bank {
    /// The rows of episode `k`.
    pub fn episode_rows(&self, k: usize) -> &[f32] {
        let w = self.header.row_width;
        let start: usize = self.header.episodes[..k]
            .iter()
            .map(|e| e.steps as usize)
            .sum();
        let n = self.header.episodes[k].steps as usize;
        &self.rows[start * w..(start + n) * w]
    }

    /// Writes the bank to `path` atomically, its hash filled in.
    pub fn write(&mut self, path: &Path) -> Result<(), ScreenError> {
        self.header.hash = String::new();
        let blank = serde_json::to_vec(&self.header).expect("a header serialises");
        let rows = rows_bytes(&self.rows);
        self.header.hash = crate::util::hash::sha256_hex(&[&blank, &rows]);
        let mut out = format!("{MAGIC}\n").into_bytes();
        out.extend(serde_json::to_vec(&self.header).expect("a header serialises"));
        out.push(b'\n');
        out.extend(rows);
        crate::util::atomic::write(path, &out).map_err(|e| ScreenError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// Reads the bank at `path` and checks it whole: its hash, its length, and that its rows are
    /// `task`'s of layout `layout`.
    pub fn read(path: &Path, task: &str, layout: &str) -> Result<Bank, ScreenError> {
        let bad = |why: String| ScreenError::Bank {
            path: path.to_path_buf(),
            message: why,
        };
        let bytes = std::fs::read(path).map_err(|e| bad(format!("cannot read it: {e}")))?;
        let magic = format!("{MAGIC}\n");
        let rest = bytes.strip_prefix(magic.as_bytes()).ok_or_else(|| {
            bad(format!(
                "not a trajectory bank (it does not begin `{MAGIC}`)"
            ))
        })?;
        let nl = rest
            .iter()
            .position(|&b| b == b'\n')
            .ok_or_else(|| bad("its header line is cut short (a truncated file)".into()))?;
        let header: Header = serde_json::from_slice(&rest[..nl])
            .map_err(|e| bad(format!("its header is not a bank header: {e}")))?;
        let payload = &rest[nl + 1..];
        let steps: usize = header.episodes.iter().map(|e| e.steps as usize).sum();
        let want = steps * header.row_width * 4;
        if payload.len() != want {
            return Err(bad(format!(
                "its rows are {} bytes where its header says {want} (a truncated or edited file)",
                payload.len()
            )));
        }
        // The hash is of the header line as written with its hash left empty (the last field),
        // and of the rows' bytes.
        let line = &rest[..nl];
        let key = b"\"hash\":\"";
        let at = line
            .windows(key.len())
            .rposition(|w| w == key)
            .map(|k| k + key.len())
            .ok_or_else(|| bad("its header has no hash".into()))?;
        let mut blank = line[..at].to_vec();
        blank.extend_from_slice(&line[at + header.hash.len()..]);
        let hash = crate::util::hash::sha256_hex(&[&blank, payload]);
        let rows = payload
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let bank = Bank { header, rows };
        if hash != bank.header.hash {
            return Err(bad(format!(
                "its content hash is {hash}, not the {} it was written with (the file was edited)",
                bank.header.hash
            )));
        }
        if bank.header.task != task || bank.header.layout != layout {
            return Err(bad(format!(
                "it holds rows of task `{}` (layout {}), not of `{task}` (layout {layout})",
                bank.header.task,
                short(&bank.header.layout)
            )));
        }
        Ok(bank)
    }
}

fn rows_bytes(rows: &[f32]) -> Vec<u8> {
    rows.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn short(hash: &str) -> &str {
    &hash[..hash.len().min(12)]
}

/// Where a task's bank is cached: `$SDKRE_BANK_CACHE/TASK-LAYOUT.bank`, by default
/// `$SDKRE_CACHE/banks/` (a task file's name is its file stem).
pub fn cache_path(task: &str, layout: &str) -> PathBuf {
    let stem = Path::new(task)
        .file_stem()
        .map_or_else(|| task.to_string(), |s| s.to_string_lossy().into_owned());
    let dir = std::env::var_os("SDKRE_BANK_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| crate::compiler::sdk::default_cache_dir().join("banks"));
    dir.join(format!("{stem}-{}.bank", short(layout)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bank() -> Bank {
        Bank {
            header: Header {
                task: "cart-pole".into(),
                layout: "ab".repeat(32),
                row_width: 2,
                built: Provenance {
                    sdkre: "0".into(),
                    train_steps: 10,
                    seed: 1,
                    seconds: 0.5,
                },
                episodes: vec![
                    EpisodeInfo {
                        source: "random".into(),
                        tps: 2.0,
                        steps: 2,
                        probe: None,
                    },
                    EpisodeInfo {
                        source: "probe:shaking".into(),
                        tps: 1.0,
                        steps: 1,
                        probe: Some(ProbeMark {
                            name: "shaking".into(),
                            about: "shakes".into(),
                            below: 2.0,
                        }),
                    },
                ],
                hash: String::new(),
            },
            rows: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        }
    }

    #[test]
    fn a_bank_reads_back_and_every_damage_is_refused_naming_the_file() {
        let d = tempfile::tempdir().unwrap();
        let path = d.path().join("b.bank");
        let mut b = bank();
        b.write(&path).unwrap();
        let layout = b.header.layout.clone();
        let back = Bank::read(&path, "cart-pole", &layout).unwrap();
        assert_eq!(back, b);
        assert_eq!(back.episode_rows(1), &[5.0, 6.0]);
        let refused = |p: &Path, task: &str, want: &str| {
            let e = Bank::read(p, task, &layout).unwrap_err();
            assert_eq!(e.category(), "bank");
            let m = e.to_string();
            assert!(
                m.contains(&p.display().to_string()) && m.contains(want),
                "{m}"
            );
        };
        refused(&path, "ant", "not of `ant`");
        let bytes = std::fs::read(&path).unwrap();
        let cut = d.path().join("cut.bank");
        std::fs::write(&cut, &bytes[..bytes.len() - 3]).unwrap();
        refused(&cut, "cart-pole", "truncated");
        let mut edited = bytes.clone();
        let last = edited.len() - 1;
        edited[last] ^= 0x40;
        let ed = d.path().join("edited.bank");
        std::fs::write(&ed, &edited).unwrap();
        refused(&ed, "cart-pole", "edited");
        // The header's label edited, the rows left alone.
        let at = bytes.windows(9).position(|w| w == b"\"tps\":2.0").unwrap();
        let mut relabelled = bytes.clone();
        relabelled[at + 6] = b'9';
        std::fs::write(&ed, &relabelled).unwrap();
        refused(&ed, "cart-pole", "the file was edited");
        std::fs::write(&ed, b"hello").unwrap();
        refused(&ed, "cart-pole", "not a trajectory bank");
        refused(&d.path().join("none.bank"), "cart-pole", "cannot read");
    }
}
