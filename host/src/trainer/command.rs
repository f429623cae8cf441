//! A trainer of the user's own: a task file's `[trainer]` command trains a candidate instead of
//! sdkre's PPO (Stable-Baselines3, rl_games, Isaac Lab, anything that can load a component with
//! `sdkre.load`). sdkre gives it the candidate's component, a directory, the env-step budget and
//! a seed; it writes `log.jsonl` there through `sdkre.TrainingLog`, and SD-KRE scores the units
//! from those rows as from its own trainings.
//!
//! The command runs from the task file's directory in a process group of its own, its stdout and
//! stderr in `trainer.out` and `trainer.err` beside the log. Each way it can fail is its own
//! category: `trainer-crash` (it could not start, or exited with a failure), `trainer-timeout`
//! (it ran past `timeout_secs`; its whole group is killed), `trainer-log` (no log, or a row that
//! is not a training-log row of this reward); the messages carry the tail of its stderr.

use std::collections::BTreeSet;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use sdkre_tasks::Trainer;

use super::TrainError;
use crate::core::score::LogRow;

/// One run of a trainer command.
pub struct CommandRun<'a> {
    /// The task file's `[trainer]`.
    pub trainer: &'a Trainer,
    /// The task file.
    pub task: &'a str,
    /// The candidate's component.
    pub reward: &'a Path,
    /// The directory the command writes `log.jsonl` into.
    pub out: &'a Path,
    /// Env-step budget.
    pub steps: u64,
    /// Seed.
    pub seed: u64,
    /// The unit names the reward reports: every row has exactly these.
    pub units: &'a [String],
}

fn fail(category: &'static str, message: String) -> TrainError {
    TrainError::Trainer { category, message }
}

fn abs(p: &Path) -> String {
    std::fs::canonicalize(p)
        .unwrap_or_else(|_| p.to_path_buf())
        .display()
        .to_string()
}

/// The last `n` lines of a file (within its last 64 KiB), as a message suffix.
fn tail(path: &Path, n: usize) -> String {
    use std::io::{Read, Seek, SeekFrom};
    let mut bytes = Vec::new();
    if let Ok(mut f) = std::fs::File::open(path) {
        let len = f.metadata().map(|m| m.len()).unwrap_or(0);
        let _ = f.seek(SeekFrom::Start(len.saturating_sub(64 << 10)));
        let _ = f.take(64 << 10).read_to_end(&mut bytes);
    }
    let text = String::from_utf8_lossy(&bytes);
    let lines: Vec<&str> = text.lines().collect();
    if lines.is_empty() {
        return format!("; {} is empty", path.display());
    }
    format!(
        "; the tail of {}:\n{}",
        path.display(),
        lines[lines.len().saturating_sub(n)..].join("\n")
    )
}

fn kill_group(child: &std::process::Child) {
    // SAFETY: kill(2) on the child's own process group (it was started with process_group(0)).
    #[allow(unsafe_code)]
    unsafe {
        libc::kill(-(child.id() as libc::pid_t), libc::SIGKILL);
    }
}

impl CommandRun<'_> {
    /// The command with its placeholders replaced.
    pub fn argv(&self) -> Vec<String> {
        let (reward, out, task) = (abs(self.reward), abs(self.out), abs(Path::new(self.task)));
        let python = &self.trainer.python;
        self.trainer
            .command
            .iter()
            .map(|a| {
                a.replace("{reward}", &reward)
                    .replace("{out}", &out)
                    .replace("{steps}", &self.steps.to_string())
                    .replace("{seed}", &self.seed.to_string())
                    .replace("{task}", &task)
                    .replace("{python}", python)
            })
            .collect()
    }

    /// Runs the command to its end and reads its log.
    pub fn run(&self) -> Result<Vec<LogRow>, TrainError> {
        std::fs::create_dir_all(self.out)
            .map_err(|e| TrainError::Io(format!("creating {}: {e}", self.out.display())))?;
        let log = self.out.join("log.jsonl");
        // A log from an earlier attempt (a resumed run) is not this run's.
        let _ = std::fs::remove_file(&log);
        let (out_path, err_path) = (self.out.join("trainer.out"), self.out.join("trainer.err"));
        let file = |p: &Path| {
            std::fs::File::create(p)
                .map_err(|e| TrainError::Io(format!("creating {}: {e}", p.display())))
        };
        let argv = self.argv();
        let mut child = Command::new(&argv[0])
            .args(&argv[1..])
            .current_dir(&self.trainer.dir)
            .stdin(Stdio::null())
            .stdout(file(&out_path)?)
            .stderr(file(&err_path)?)
            .process_group(0)
            .spawn()
            .map_err(|e| {
                fail(
                    "trainer-crash",
                    format!(
                        "cannot start the trainer command `{}` (from {}): {e}",
                        argv[0],
                        self.trainer.dir.display()
                    ),
                )
            })?;
        let limit = Duration::from_secs(self.trainer.timeout_secs);
        let t = Instant::now();
        let status: ExitStatus = loop {
            match child.try_wait() {
                Ok(Some(s)) => break s,
                Ok(None) => {}
                Err(e) => return Err(TrainError::Io(format!("waiting for the trainer: {e}"))),
            }
            if crate::util::stop::requested() {
                kill_group(&child);
                let _ = child.wait();
                return Err(TrainError::Interrupted { iterations: 0 });
            }
            if t.elapsed() >= limit {
                kill_group(&child);
                let _ = child.wait();
                return Err(fail(
                    "trainer-timeout",
                    format!(
                        "the trainer command ran past its limit of {} s ([trainer] timeout_secs) \
                         and was stopped{}",
                        self.trainer.timeout_secs,
                        tail(&err_path, 20)
                    ),
                ));
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        if !status.success() {
            return Err(fail(
                "trainer-crash",
                format!(
                    "the trainer command `{}` exited with {status}{}",
                    argv.join(" "),
                    tail(&err_path, 20)
                ),
            ));
        }
        let text = match read_log(&log) {
            Ok(text) => text,
            Err(LogRead::Missing) => {
                return Err(fail(
                    "trainer-log",
                    format!(
                        "the trainer command exited without writing {} (write it with \
                         sdkre.TrainingLog){}",
                        log.display(),
                        tail(&err_path, 10)
                    ),
                ));
            }
            Err(LogRead::Bad(m)) => {
                return Err(fail(
                    "trainer-log",
                    format!("{}: {m}{}", log.display(), tail(&err_path, 10)),
                ));
            }
        };
        check_rows(&text, self.units).map_err(|m| {
            fail(
                "trainer-log",
                format!("{}: {m}{}", log.display(), tail(&err_path, 10)),
            )
        })
    }
}

/// The longest line a trainer's log may have: a row is a few hundred bytes, and a longer line
/// is refused before more of it than this is held in memory.
pub const MAX_LOG_LINE: usize = 1 << 20;

/// Why a trainer's log could not be read.
#[derive(Debug)]
enum LogRead {
    /// There is no file (or it cannot be opened).
    Missing,
    /// It cannot be read as text of bounded lines.
    Bad(String),
}

/// A trainer's log as text, read line by line with no line longer than [`MAX_LOG_LINE`].
fn read_log(path: &Path) -> Result<String, LogRead> {
    let f = std::fs::File::open(path).map_err(|_| LogRead::Missing)?;
    read_lines(std::io::BufReader::new(f), MAX_LOG_LINE)
}

fn read_lines(mut r: impl std::io::BufRead, cap: usize) -> Result<String, LogRead> {
    use std::io::{BufRead, Read};
    let mut text = String::new();
    let mut line = Vec::new();
    for n in 1.. {
        line.clear();
        let got = (&mut r)
            .take(cap as u64 + 1)
            .read_until(b'\n', &mut line)
            .map_err(|e| LogRead::Bad(format!("cannot read line {n}: {e}")))?;
        if got == 0 {
            break;
        }
        let body = line.strip_suffix(b"\n").unwrap_or(&line);
        if body.len() > cap {
            return Err(LogRead::Bad(format!(
                "line {n} is longer than {cap} bytes, the most a training-log row may be"
            )));
        }
        let body = std::str::from_utf8(body)
            .map_err(|_| LogRead::Bad(format!("line {n} is not UTF-8 text")))?;
        text.push_str(body);
        text.push('\n');
    }
    Ok(text)
}

/// The rows of a trainer's log, each checked: the keys of a training-log row, finite numbers,
/// iterations and env-steps that increase, and exactly the reward's units.
pub fn check_rows(text: &str, units: &[String]) -> Result<Vec<LogRow>, String> {
    let want: BTreeSet<&str> = units.iter().map(String::as_str).collect();
    let mut rows: Vec<LogRow> = Vec::new();
    for (k, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let n = k + 1;
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| format!("line {n} is not JSON: {e}"))?;
        for key in ["iteration", "env_steps", "tps", "total_reward", "units"] {
            if v.get(key).is_none() {
                return Err(format!("line {n} has no `{key}`"));
            }
        }
        let row: LogRow = serde_json::from_value(v)
            .map_err(|e| format!("line {n} is not a training-log row: {e}"))?;
        if !(row.tps.is_finite() && row.total_reward.is_finite()) {
            return Err(format!(
                "line {n}: tps and total_reward must be finite numbers"
            ));
        }
        let got: BTreeSet<&str> = row.units.keys().map(String::as_str).collect();
        if got != want {
            let missing: Vec<&&str> = want.difference(&got).collect();
            let extra: Vec<&&str> = got.difference(&want).collect();
            return Err(format!(
                "line {n}: the units are not the reward's (missing {missing:?}, not the reward's \
                 {extra:?})"
            ));
        }
        if let Some((name, v)) = row.units.iter().find(|(_, v)| !v.is_finite()) {
            return Err(format!(
                "line {n}: unit `{name}` is {v}; unit means must be finite"
            ));
        }
        if let Some(prev) = rows.last()
            && (row.iteration <= prev.iteration || row.env_steps <= prev.env_steps)
        {
            return Err(format!(
                "line {n}: iteration {} after {} and env_steps {} after {}: both must increase",
                row.iteration, prev.iteration, row.env_steps, prev.env_steps
            ));
        }
        rows.push(row);
    }
    if rows.is_empty() {
        return Err("no rows: the trainer wrote an empty log".into());
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn units() -> Vec<String> {
        vec!["a".into(), "b".into()]
    }

    const GOOD: &str = r#"{"iteration":1,"env_steps":100,"tps":1.5,"total_reward":0.2,"units":{"a":0.1,"b":0.1}}
{"iteration":2,"env_steps":200,"tps":2.5,"total_reward":0.3,"units":{"a":0.2,"b":0.1},"extra":"kept out"}
"#;

    #[test]
    fn a_line_past_the_cap_is_refused_with_its_number() {
        let long = format!("{GOOD}{}\n", "x".repeat(5000));
        match read_lines(long.as_bytes(), 4096) {
            Err(LogRead::Bad(m)) => assert!(m.contains("line 3 is longer than 4096 bytes"), "{m}"),
            other => panic!("{other:?}"),
        }
        // Lines within the cap, the last without its newline, read back whole.
        let text = read_lines(GOOD.trim_end().as_bytes(), 4096).unwrap();
        assert_eq!(text, GOOD);
        assert!(matches!(
            read_log(Path::new("/no/such/log.jsonl")),
            Err(LogRead::Missing)
        ));
    }

    #[test]
    fn good_rows_are_read_in_order() {
        let rows = check_rows(GOOD, &units()).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].env_steps, 200);
        assert_eq!(rows[1].units["a"], 0.2);
    }

    #[test]
    fn each_bad_row_is_named_with_its_line() {
        let cases = [
            ("{\"iteration\":1}", "line 1 has no `env_steps`"),
            ("not json", "line 1 is not JSON"),
            (
                r#"{"iteration":1,"env_steps":1,"tps":1,"total_reward":0,"units":{"a":1}}"#,
                "missing [\"b\"]",
            ),
            (
                r#"{"iteration":1,"env_steps":1,"tps":1,"total_reward":0,"units":{"a":1,"b":1,"c":1}}"#,
                "not the reward's [\"c\"]",
            ),
            (
                r#"{"iteration":1,"env_steps":"x","tps":1,"total_reward":0,"units":{"a":1,"b":1}}"#,
                "line 1 is not a training-log row",
            ),
            ("", "no rows"),
        ];
        for (text, want) in cases {
            let e = check_rows(text, &units()).unwrap_err();
            assert!(e.contains(want), "{text}: {e}");
        }
        let back = GOOD.replace("\"env_steps\":200", "\"env_steps\":100");
        let e = check_rows(&back, &units()).unwrap_err();
        assert!(
            e.contains("line 2") && e.contains("both must increase"),
            "{e}"
        );
    }
}
