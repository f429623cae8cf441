//! One Python process stepping a share of a Gymnasium task's environments: `worker.py` beside
//! this file, run with `python -c`, spoken to over its stdin and stdout (the protocol is
//! described in that file). Its stderr is kept (the last lines) for the messages of its failures.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};

use serde::Deserialize;

/// The Python side, compiled into the binary so any interpreter with gymnasium can run it.
pub const SCRIPT: &str = include_str!("worker.py");

/// Lines of stderr kept for error messages.
const TAIL: usize = 25;

/// What the environment says of itself when it starts.
#[derive(Clone, Debug, Deserialize)]
pub struct Hello {
    /// The observation space's shape.
    pub obs_shape: Vec<usize>,
    /// The action space's shape.
    pub act_shape: Vec<usize>,
    /// The action space's bounds, flattened (`None`: an infinite bound).
    pub act_low: Vec<Option<f64>>,
    /// Upper bounds.
    pub act_high: Vec<Option<f64>>,
    /// `env.unwrapped.dt`, when it has one.
    pub dt: Option<f64>,
    /// `env.spec.max_episode_steps`, when it has one.
    pub max_episode_steps: Option<u32>,
    /// gymnasium's version.
    pub gymnasium: String,
}

#[derive(Deserialize)]
struct Answer {
    ok: bool,
    error: Option<String>,
    #[serde(flatten)]
    hello: Option<Hello>,
}

/// One step's answer of a worker, `envs` rows each.
#[derive(Clone, Debug, Default)]
pub struct Stepped {
    /// The observations after the step (before any reset).
    pub last: Vec<f32>,
    /// The `info` values of the reward-only fields.
    pub info: Vec<f32>,
    /// The environment's rewards.
    pub reward: Vec<f32>,
    /// The TPS values.
    pub tps: Vec<f32>,
    /// Whether each episode terminated.
    pub terminated: Vec<u8>,
    /// Whether each was truncated.
    pub truncated: Vec<u8>,
    /// The observations the policy sees next (after any reset).
    pub next: Vec<f32>,
}

/// A running worker.
pub struct Worker {
    child: Child,
    input: BufWriter<ChildStdin>,
    output: BufReader<ChildStdout>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    /// Environments it steps.
    pub envs: usize,
    /// Values per observation.
    pub obs: usize,
    /// Values per action.
    pub act: usize,
    /// Values of the `info` fields per environment.
    pub info: usize,
    /// What the environment said of itself.
    pub hello: Hello,
}

impl Worker {
    /// Starts `python` with `config` (the first line of the protocol); the error is a message.
    pub fn start(
        python: &str,
        config: &serde_json::Value,
        envs: usize,
        info: usize,
    ) -> Result<Worker, String> {
        let mut child = Command::new(python)
            .arg("-c")
            .arg(SCRIPT)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                format!(
                    "cannot start the Python interpreter `{python}` ({e}): name one with \
                     `python` in the task file's [gymnasium] table or with SDKRE_PYTHON"
                )
            })?;
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        let err = child.stderr.take().expect("piped");
        let keep = stderr.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                let mut q = keep.lock().expect("lock");
                if q.len() == TAIL {
                    q.pop_front();
                }
                q.push_back(line);
            }
        });
        let mut input = BufWriter::new(child.stdin.take().expect("piped"));
        let mut output = BufReader::new(child.stdout.take().expect("piped"));
        let w = |input: &mut BufWriter<ChildStdin>| {
            writeln!(input, "{config}")?;
            input.flush()
        };
        let sent = w(&mut input);
        let mut line = String::new();
        let read = output.read_line(&mut line);
        let mut worker = Worker {
            child,
            input,
            output,
            stderr,
            envs,
            obs: 0,
            act: 0,
            info,
            hello: Hello {
                obs_shape: Vec::new(),
                act_shape: Vec::new(),
                act_low: Vec::new(),
                act_high: Vec::new(),
                dt: None,
                max_episode_steps: None,
                gymnasium: String::new(),
            },
        };
        if sent.is_err() || read.is_err() || line.is_empty() {
            return Err(worker.died("starting"));
        }
        let answer: Answer = serde_json::from_str(&line)
            .map_err(|e| format!("the Python side answered {line:?}, not its greeting: {e}"))?;
        match (answer.ok, answer.hello) {
            (true, Some(h)) => {
                worker.obs = h.obs_shape.iter().product();
                worker.act = h.act_shape.iter().product();
                worker.hello = h;
                Ok(worker)
            }
            _ => Err(format!(
                "the environment could not be made: {}{}",
                answer.error.unwrap_or_default(),
                worker.tail_text()
            )),
        }
    }

    fn tail_text(&self) -> String {
        // Give the stderr reader a moment to see the last lines of a process that just ended.
        std::thread::sleep(std::time::Duration::from_millis(50));
        let q = self.stderr.lock().expect("lock");
        if q.is_empty() {
            String::new()
        } else {
            format!(
                "\nits stderr ends:\n{}",
                q.iter().cloned().collect::<Vec<_>>().join("\n")
            )
        }
    }

    /// The message of a worker that stopped answering.
    fn died(&mut self, doing: &str) -> String {
        let _ = self.child.kill();
        let status = self
            .child
            .wait()
            .map(|s| s.to_string())
            .unwrap_or_else(|e| e.to_string());
        format!(
            "the Python side of the task ended while {doing} ({status}){}",
            self.tail_text()
        )
    }

    /// Sends a reset with one seed per environment.
    pub fn send_reset(&mut self, seeds: &[u64]) -> Result<(), String> {
        let mut buf = Vec::with_capacity(1 + 8 * seeds.len());
        buf.push(b'R');
        for s in seeds {
            buf.extend_from_slice(&s.to_le_bytes());
        }
        self.send(&buf, "resetting")
    }

    /// Sends a reset of some environments, each with its seed.
    pub fn send_reset_some(&mut self, envs: &[(usize, u64)]) -> Result<(), String> {
        let mut buf = Vec::with_capacity(5 + 12 * envs.len());
        buf.push(b'E');
        buf.extend_from_slice(&(envs.len() as u32).to_le_bytes());
        for (e, s) in envs {
            buf.extend_from_slice(&(*e as u32).to_le_bytes());
            buf.extend_from_slice(&s.to_le_bytes());
        }
        self.send(&buf, "resetting")
    }

    /// The first observations of the `count` environments a partial reset named, in its order.
    pub fn take_reset_some(&mut self, count: usize, obs: &mut Vec<f32>) -> Result<(), String> {
        self.status("resetting")?;
        self.floats(count * self.obs, obs, "resetting")
    }

    /// Sends one step's actions (already scaled to the bounds).
    pub fn send_step(&mut self, actions: &[f32]) -> Result<(), String> {
        let mut buf = Vec::with_capacity(1 + 4 * actions.len());
        buf.push(b'S');
        for a in actions {
            buf.extend_from_slice(&a.to_le_bytes());
        }
        self.send(&buf, "stepping")
    }

    fn send(&mut self, buf: &[u8], doing: &str) -> Result<(), String> {
        if self
            .input
            .write_all(buf)
            .and_then(|()| self.input.flush())
            .is_err()
        {
            return Err(self.died(doing));
        }
        Ok(())
    }

    /// The status byte, or the worker's error message.
    fn status(&mut self, doing: &str) -> Result<(), String> {
        let mut b = [0u8; 1];
        if self.output.read_exact(&mut b).is_err() {
            return Err(self.died(doing));
        }
        if b[0] == 0 {
            return Ok(());
        }
        let mut len = [0u8; 4];
        let mut msg = vec![];
        if self.output.read_exact(&mut len).is_ok() {
            msg = vec![0u8; u32::from_le_bytes(len) as usize];
            let _ = self.output.read_exact(&mut msg);
        }
        Err(format!(
            "the environment failed while {doing}: {}",
            String::from_utf8_lossy(&msg)
        ))
    }

    fn floats(&mut self, n: usize, out: &mut Vec<f32>, doing: &str) -> Result<(), String> {
        let mut raw = vec![0u8; 4 * n];
        if self.output.read_exact(&mut raw).is_err() {
            return Err(self.died(doing));
        }
        out.clear();
        out.extend(
            raw.chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])),
        );
        Ok(())
    }

    fn bytes(&mut self, n: usize, out: &mut Vec<u8>, doing: &str) -> Result<(), String> {
        out.resize(n, 0);
        if self.output.read_exact(out).is_err() {
            return Err(self.died(doing));
        }
        Ok(())
    }

    /// The first observations after a reset.
    pub fn take_reset(&mut self, obs: &mut Vec<f32>) -> Result<(), String> {
        self.status("resetting")?;
        self.floats(self.envs * self.obs, obs, "resetting")
    }

    /// One step's answer.
    pub fn take_step(&mut self, s: &mut Stepped) -> Result<(), String> {
        let d = "stepping";
        self.status(d)?;
        let (n, o) = (self.envs, self.obs);
        self.floats(n * o, &mut s.last, d)?;
        self.floats(n * self.info, &mut s.info, d)?;
        self.floats(n, &mut s.reward, d)?;
        self.floats(n, &mut s.tps, d)?;
        self.bytes(n, &mut s.terminated, d)?;
        self.bytes(n, &mut s.truncated, d)?;
        self.floats(n * o, &mut s.next, d)
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.input.write_all(b"Q").and_then(|()| self.input.flush());
        // A worker stuck in its environment does not hold sdkre up.
        for _ in 0..20 {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
