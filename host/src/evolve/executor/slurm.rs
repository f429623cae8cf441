//! The Slurm executor: one `sbatch` job per candidate running `sdkre candidate DIR ITER CAND`,
//! at most `max_jobs` in flight, states read with `scontrol show job` (no accounting needed).
//!
//! Files per candidate: `job.sh` (the batch script), `slurm.json` (the job id, written as soon
//! as `sbatch` answers), `slurm.out` / `slurm.err` (the job's output); the run's `jobs.jsonl`
//! lists every submission. A job that ends without writing `result.json` (failed, cancelled,
//! timed out, its node lost) becomes the candidate's `executor` error with the tail of its
//! stderr. On resume, jobs still queued or running are re-attached, not submitted again. On a
//! stop request the jobs in flight are cancelled and forgotten, so a resume submits them anew.

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

use super::Work;
use crate::evolve::candidate::error;
use crate::evolve::dir::{cand_dir, io, read_json, read_result, write_bytes, write_json};
use crate::evolve::{CandidateResult, Event, EvolveError, Run, Stage, StageTimes};

/// `cand_MM/slurm.json`: the candidate's job.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct JobRecord {
    /// Slurm job id.
    pub job_id: String,
    /// Unix time of submission.
    pub submitted: u64,
    /// The iterations a rung job of successive halving trains to (none: the whole budget).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub until: Option<u64>,
}

/// One line of `DIR/jobs.jsonl`.
#[derive(Serialize)]
struct Submission<'a> {
    iteration: u32,
    candidate: u32,
    job_id: &'a str,
    submitted: u64,
    #[serde(skip_serializing_if = "Option::is_none")]
    until: Option<u64>,
}

/// What `scontrol show job` says of a job.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct JobState {
    /// `PENDING`, `RUNNING`, `COMPLETED`, `FAILED`, `CANCELLED`, `TIMEOUT`, `NODE_FAIL`, ...
    pub state: String,
    /// `ExitCode=` (`code:signal`).
    pub exit_code: String,
    /// `Reason=`.
    pub reason: String,
}

impl JobState {
    /// Whether the job will not run any more.
    pub fn finished(&self) -> bool {
        !matches!(
            self.state.as_str(),
            "PENDING"
                | "RUNNING"
                | "CONFIGURING"
                | "COMPLETING"
                | "SUSPENDED"
                | "REQUEUED"
                | "RESIZING"
                | "SIGNALING"
                | "STAGE_OUT"
        )
    }
}

/// Parses `scontrol -o show job` output: one line per job, `Key=Value` fields.
pub fn parse_jobs(text: &str) -> BTreeMap<String, JobState> {
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let mut id = None;
        let mut st = JobState {
            state: String::new(),
            exit_code: String::new(),
            reason: String::new(),
        };
        for field in line.split_whitespace() {
            if let Some((k, v)) = field.split_once('=') {
                match k {
                    "JobId" => id = Some(v.to_string()),
                    "JobState" => st.state = v.to_string(),
                    "ExitCode" => st.exit_code = v.to_string(),
                    "Reason" => st.reason = v.to_string(),
                    _ => {}
                }
            }
        }
        if let Some(id) = id {
            out.insert(id, st);
        }
    }
    out
}

fn run_tool(cmd: &mut Command) -> Result<String, String> {
    let name = cmd.get_program().to_string_lossy().into_owned();
    let out = cmd.output().map_err(|e| {
        format!(
            "cannot run `{name}` ({e}); the Slurm executor needs Slurm's client commands on PATH"
        )
    })?;
    if !out.status.success() {
        return Err(format!(
            "`{name}` failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The states of every job the controller knows.
fn poll() -> Result<BTreeMap<String, JobState>, String> {
    // Without job ids: one call for all, and a job that has been purged is simply absent.
    run_tool(Command::new("scontrol").args(["-o", "show", "job"])).map(|t| parse_jobs(&t))
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

impl Run {
    /// One job per candidate of `js`, each training to `until` iterations (a rung of successive
    /// halving; none: the whole budget), until every job has ended: each candidate's result, or
    /// none for one that reached its rung and goes on.
    pub(super) fn slurm_wave(
        &self,
        i: u32,
        js: &[u32],
        until: Option<u64>,
        events: &(dyn Fn(Event<'_>) + Sync),
    ) -> Result<Vec<(u32, Option<CandidateResult>)>, EvolveError> {
        let ex = &self.config.executor;
        let mut results = Vec::new();
        let mut queue: VecDeque<u32> = VecDeque::new();
        let mut flight: BTreeMap<u32, JobRecord> = BTreeMap::new();
        let known = poll().map_err(EvolveError::Setup)?;
        for j in js {
            let cdir = cand_dir(&self.dir, i, *j);
            // Finished while nobody watched (the evolve process was killed).
            if let Some(r) = read_result(&self.dir, i, *j)? {
                events(Event::Candidate(&r));
                results.push((*j, Some(r)));
                continue;
            }
            if let Some(to) = until
                && super::slurm_rungs::reached(&self.dir, i, *j, to)?.is_some()
            {
                results.push((*j, None));
                continue;
            }
            match read_json::<JobRecord>(&cdir.join("slurm.json"))? {
                // A job of an earlier rung: this rung's is still to be submitted.
                Some(rec) if rec.until != until => queue.push_back(*j),
                Some(rec) if known.get(&rec.job_id).is_some_and(|s| !s.finished()) => {
                    events(Event::Note(format!(
                        "candidate {j}: re-attached to Slurm job {} ({})",
                        rec.job_id, known[&rec.job_id].state
                    )));
                    flight.insert(*j, rec);
                }
                Some(rec) => {
                    let r = self.finish(i, *j, &rec, known.get(&rec.job_id))?;
                    if let Some(r) = &r {
                        events(Event::Candidate(r));
                    }
                    results.push((*j, r));
                }
                None => queue.push_back(*j),
            }
        }
        let max = if ex.max_jobs == 0 {
            usize::MAX
        } else {
            ex.max_jobs
        };
        let mut last_poll = Instant::now();
        while !queue.is_empty() || !flight.is_empty() {
            if crate::util::stop::requested() {
                self.cancel_all(i, &flight, events);
                return Err(EvolveError::Interrupted);
            }
            while flight.len() < max
                && let Some(j) = queue.pop_front()
            {
                match self.submit(i, j, until) {
                    Ok(rec) => {
                        events(Event::Note(format!(
                            "candidate {j}: submitted as Slurm job {}{}",
                            rec.job_id,
                            until.map_or(String::new(), |u| format!(" (to iteration {u})"))
                        )));
                        flight.insert(j, rec);
                    }
                    Err(msg) => {
                        let r = self.executor_error(i, j, msg)?;
                        events(Event::Candidate(&r));
                        results.push((j, Some(r)));
                    }
                }
            }
            let wait = Duration::from_secs_f64(ex.poll_secs);
            while last_poll.elapsed() < wait && !crate::util::stop::requested() {
                std::thread::sleep(Duration::from_millis(100));
            }
            last_poll = Instant::now();
            if crate::util::stop::requested() {
                continue;
            }
            let states = poll().map_err(EvolveError::Setup)?;
            let ended: Vec<u32> = flight
                .iter()
                .filter(|(_, rec)| states.get(&rec.job_id).is_none_or(|s| s.finished()))
                .map(|(j, _)| *j)
                .collect();
            for j in ended {
                let rec = flight.remove(&j).expect("in flight");
                let r = self.finish(i, j, &rec, states.get(&rec.job_id))?;
                if let Some(r) = &r {
                    events(Event::Candidate(r));
                }
                results.push((j, r));
            }
        }
        results.sort_by_key(|(j, _)| *j);
        Ok(results)
    }

    /// Writes the candidate's batch script and submits it.
    fn submit(&self, i: u32, j: u32, until: Option<u64>) -> Result<JobRecord, String> {
        let ex = &self.config.executor;
        let cdir = cand_dir(&self.dir, i, j);
        // The job runs under `--chdir`: no path it is given may be relative.
        let abs = |p: &Path| {
            std::fs::canonicalize(p)
                .map_err(|e| format!("cannot make {} absolute: {e}", p.display()))
        };
        let dir = abs(&self.dir)?;
        let exe = match &ex.sdkre {
            Some(p) => abs(p)?,
            None => std::env::current_exe().map_err(|e| format!("cannot find this binary: {e}"))?,
        };
        let script = format!(
            "#!/bin/sh\n# sdkre: iteration {i}, candidate {j} of {}\nexec {} candidate {} {i} {j} \
             --threads \"${{SLURM_CPUS_PER_TASK:-1}}\"{}\n",
            dir.display(),
            shell_quote(&exe.to_string_lossy()),
            shell_quote(&dir.to_string_lossy()),
            until.map_or(String::new(), |u| format!(" --until {u}")),
        );
        let job_sh = cdir.join("job.sh");
        write_bytes(&job_sh, script.as_bytes()).map_err(|e| e.to_string())?;
        let cdir = abs(&cdir)?;
        let name = match until {
            Some(u) => format!("sdkre-i{i:02}c{j:02}-to{u}"),
            None => format!("sdkre-i{i:02}c{j:02}"),
        };
        let mut cmd = Command::new("sbatch");
        cmd.arg("--parsable")
            .arg(format!("--job-name={name}"))
            .arg(format!("--chdir={}", cdir.display()))
            .arg(format!("--output={}", cdir.join("slurm.out").display()))
            .arg(format!("--error={}", cdir.join("slurm.err").display()))
            .arg(format!("--cpus-per-task={}", ex.cpus_per_task));
        for (flag, v) in [
            ("--partition", &ex.partition),
            ("--account", &ex.account),
            ("--time", &ex.time_limit),
            ("--mem", &ex.mem),
        ] {
            if let Some(v) = v {
                cmd.arg(format!("{flag}={v}"));
            }
        }
        cmd.args(&ex.sbatch_args).arg(cdir.join("job.sh"));
        let out = run_tool(&mut cmd)?;
        // `--parsable` prints `id` or `id;cluster`.
        let job_id = out.trim().split(';').next().unwrap_or("").to_string();
        if job_id.is_empty() || !job_id.chars().all(|c| c.is_ascii_digit()) {
            return Err(format!("sbatch printed no job id: {out:?}"));
        }
        let rec = JobRecord {
            job_id,
            submitted: crate::core::kb::now(),
            until,
        };
        write_json(&cdir.join("slurm.json"), &rec).map_err(|e| e.to_string())?;
        self.log_submission(i, j, &rec).map_err(|e| e.to_string())?;
        Ok(rec)
    }

    fn log_submission(&self, i: u32, j: u32, rec: &JobRecord) -> Result<(), EvolveError> {
        use std::io::Write;
        let path = self.dir.join("jobs.jsonl");
        let line = serde_json::to_string(&Submission {
            iteration: i,
            candidate: j,
            job_id: &rec.job_id,
            submitted: rec.submitted,
            until: rec.until,
        })
        .expect("serialises");
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .and_then(|mut f| writeln!(f, "{line}"))
            .map_err(|e| io(e, &path))
    }

    /// A job that will not run any more: its result, none when it reached its rung, or the
    /// executor error that replaces them.
    fn finish(
        &self,
        i: u32,
        j: u32,
        rec: &JobRecord,
        state: Option<&JobState>,
    ) -> Result<Option<CandidateResult>, EvolveError> {
        // A shared filesystem may show the result a moment after the job ended.
        for _ in 0..10 {
            if let Some(r) = read_result(&self.dir, i, j)? {
                return Ok(Some(r));
            }
            if let Some(to) = rec.until
                && super::slurm_rungs::reached(&self.dir, i, j, to)?.is_some()
            {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        let how = match state {
            Some(s) => format!(
                "ended {} (exit code {}, reason {})",
                s.state, s.exit_code, s.reason
            ),
            None => "is no longer known to Slurm".into(),
        };
        let err = cand_dir(&self.dir, i, j).join("slurm.err");
        let t = tail(&err, 20);
        let msg = format!(
            "Slurm job {} {how} without writing a result{}",
            rec.job_id,
            if t.is_empty() {
                String::new()
            } else {
                format!("; the tail of {}:\n{t}", err.display())
            }
        );
        self.executor_error(i, j, msg).map(Some)
    }

    /// Records `msg` as candidate `j`'s `executor` error.
    pub(super) fn executor_error(
        &self,
        i: u32,
        j: u32,
        msg: String,
    ) -> Result<CandidateResult, EvolveError> {
        let repairs = read_json::<Work>(&cand_dir(&self.dir, i, j).join("work.json"))?
            .map(|w| w.repairs)
            .unwrap_or_default();
        let res = CandidateResult {
            index: j,
            fitness: None,
            best_tps: None,
            error: Some(error(Stage::Executor, "executor", msg)),
            units: Vec::new(),
            decouple_stage: 0,
            env_steps: 0,
            times: StageTimes::default(),
            warnings: Vec::new(),
            edits: Vec::new(),
            repairs,
            stopped_at_rung: None,
            screen: None,
        };
        write_json(&cand_dir(&self.dir, i, j).join("result.json"), &res)?;
        Ok(res)
    }

    /// Cancels the jobs in flight and forgets them, so a resume submits them again.
    pub(super) fn cancel_all(
        &self,
        i: u32,
        flight: &BTreeMap<u32, JobRecord>,
        events: &(dyn Fn(Event<'_>) + Sync),
    ) {
        if flight.is_empty() {
            return;
        }
        let ids: Vec<&str> = flight.values().map(|r| r.job_id.as_str()).collect();
        match run_tool(Command::new("scancel").args(&ids)) {
            Ok(_) => events(Event::Note(format!(
                "cancelled Slurm job(s) {}",
                ids.join(", ")
            ))),
            Err(e) => events(Event::Note(format!(
                "could not cancel Slurm job(s) {}: {e}",
                ids.join(", ")
            ))),
        }
        for j in flight.keys() {
            let p: PathBuf = cand_dir(&self.dir, i, *j).join("slurm.json");
            let _ = std::fs::remove_file(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scontrol_lines_give_each_jobs_state() {
        let text = "JobId=41 JobName=sdkre-i01c00 UserId=root(0) JobState=RUNNING Reason=None \
                    Dependency=(null) ExitCode=0:0\n\
                    JobId=42 JobName=sdkre-i01c01 JobState=CANCELLED Reason=None ExitCode=0:15\n\
                    JobId=43 JobState=PENDING Reason=Resources ExitCode=0:0\n";
        let jobs = parse_jobs(text);
        assert_eq!(jobs.len(), 3);
        assert_eq!(jobs["41"].state, "RUNNING");
        assert!(!jobs["41"].finished());
        assert!(jobs["42"].finished());
        assert_eq!(jobs["42"].exit_code, "0:15");
        assert_eq!(jobs["43"].reason, "Resources");
        assert!(!jobs["43"].finished());
        assert!(parse_jobs("No jobs in the system\n").is_empty());
    }

    #[test]
    fn quoting_survives_quotes_and_spaces() {
        assert_eq!(shell_quote("/a b/it's"), r"'/a b/it'\''s'");
    }
}
