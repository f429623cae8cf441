//! A real HTTP/1.1 server on loopback that speaks the chat-completions protocol and serves a
//! script of canned responses, recording every request it receives.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpListener;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// One scripted response.
#[derive(Clone, Debug)]
pub struct Canned {
    /// HTTP status.
    pub status: u16,
    /// Extra headers.
    pub headers: Vec<(String, String)>,
    /// Body.
    pub body: String,
    /// Wait before answering.
    pub delay: Duration,
}

impl Canned {
    /// A 200 with chat-completion choices (`(content, finish_reason)`).
    pub fn choices(choices: &[(&str, &str)]) -> Canned {
        let cs: Vec<serde_json::Value> = choices
            .iter()
            .enumerate()
            .map(|(i, (c, f))| serde_json::json!({"index": i, "message": {"role": "assistant", "content": c}, "finish_reason": f}))
            .collect();
        let body = serde_json::json!({"id": "x", "object": "chat.completion", "choices": cs, "usage": {"prompt_tokens": 321, "completion_tokens": 45, "total_tokens": 366}});
        Canned {
            status: 200,
            headers: Vec::new(),
            body: body.to_string(),
            delay: Duration::ZERO,
        }
    }

    /// An error status with a JSON error body.
    pub fn status(status: u16) -> Canned {
        Canned {
            status,
            headers: Vec::new(),
            body: r#"{"error":{"message":"scripted failure"}}"#.into(),
            delay: Duration::ZERO,
        }
    }

    /// A 200 with a raw body (a model list, a server's properties, an HTML page).
    pub fn body(body: &str) -> Canned {
        Canned {
            status: 200,
            headers: Vec::new(),
            body: body.into(),
            delay: Duration::ZERO,
        }
    }

    /// With the token usage a server reports (a chat-completion body only).
    pub fn usage(self, prompt: u64, completion: u64) -> Canned {
        self.json_field(
            "usage",
            serde_json::json!({"prompt_tokens": prompt, "completion_tokens": completion, "total_tokens": prompt + completion}),
        )
    }

    /// With a top-level field added to the JSON body (llama.cpp's `timings`, say).
    pub fn json_field(mut self, key: &str, value: serde_json::Value) -> Canned {
        let mut v: serde_json::Value = serde_json::from_str(&self.body).expect("a JSON body");
        v[key] = value;
        self.body = v.to_string();
        self
    }

    /// With a header.
    pub fn header(mut self, k: &str, v: &str) -> Canned {
        self.headers.push((k.into(), v.into()));
        self
    }

    /// Answering after a delay.
    pub fn slow(mut self, d: Duration) -> Canned {
        self.delay = d;
        self
    }
}

/// A request as received.
#[derive(Clone, Debug)]
pub struct Received {
    /// Request line, e.g. `POST /v1/chat/completions HTTP/1.1`.
    pub line: String,
    /// Headers, lower-cased names.
    pub headers: Vec<(String, String)>,
    /// The JSON body.
    pub body: serde_json::Value,
    /// When it was read (its answer goes out after the canned response's delay).
    pub at: std::time::SystemTime,
}

/// The running server.
pub struct Server {
    /// `http://127.0.0.1:PORT/v1`.
    pub base_url: String,
    /// Requests received so far.
    pub received: Arc<Mutex<Vec<Received>>>,
}

impl Server {
    /// Starts serving `script` in order; once it is used up, every request gets the last entry.
    pub fn start(script: Vec<Canned>) -> Server {
        Server::with_routes(script, Vec::new())
    }

    /// Like [`Server::start`], but requests whose path (`/v1/models`, `/props`, ...) is one of
    /// `routes` get that route's response, whatever the script is at.
    pub fn with_routes(script: Vec<Canned>, routes: Vec<(&str, Canned)>) -> Server {
        let routes: Vec<(String, Canned)> = routes
            .into_iter()
            .map(|(p, c)| (p.to_string(), c))
            .collect();
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind loopback");
        let port = listener.local_addr().unwrap().port();
        let received = Arc::new(Mutex::new(Vec::new()));
        let rec = received.clone();
        std::thread::spawn(move || {
            let mut next = 0usize;
            for stream in listener.incoming() {
                let Ok(mut stream) = stream else { continue };
                let mut reader = BufReader::new(stream.try_clone().unwrap());
                let mut line = String::new();
                if reader.read_line(&mut line).is_err() || line.is_empty() {
                    continue;
                }
                let mut headers = Vec::new();
                let mut len = 0usize;
                loop {
                    let mut h = String::new();
                    if reader.read_line(&mut h).is_err() || h.trim().is_empty() {
                        break;
                    }
                    if let Some((k, v)) = h.trim().split_once(':') {
                        let (k, v) = (k.trim().to_ascii_lowercase(), v.trim().to_string());
                        if k == "content-length" {
                            len = v.parse().unwrap_or(0);
                        }
                        headers.push((k, v));
                    }
                }
                let mut body = vec![0u8; len];
                let _ = reader.read_exact(&mut body);
                let body = serde_json::from_slice(&body).unwrap_or(serde_json::Value::Null);
                rec.lock().unwrap().push(Received {
                    line: line.trim().to_string(),
                    headers,
                    body,
                    at: std::time::SystemTime::now(),
                });
                let path = line.split_whitespace().nth(1).unwrap_or("").to_string();
                let c = match routes.iter().find(|(p, _)| *p == path) {
                    Some((_, c)) => c.clone(),
                    None => {
                        let c = script[next.min(script.len() - 1)].clone();
                        next += 1;
                        c
                    }
                };
                std::thread::sleep(c.delay);
                let reason = match c.status {
                    200 => "OK",
                    401 => "Unauthorized",
                    404 => "Not Found",
                    429 => "Too Many Requests",
                    500 => "Internal Server Error",
                    _ => "Error",
                };
                let content_type = if c.body.starts_with('<') {
                    "text/html"
                } else {
                    "application/json"
                };
                let mut resp = format!(
                    "HTTP/1.1 {} {reason}\r\ncontent-type: {content_type}\r\ncontent-length: {}\r\nconnection: close\r\n",
                    c.status,
                    c.body.len()
                );
                for (k, v) in &c.headers {
                    resp.push_str(&format!("{k}: {v}\r\n"));
                }
                resp.push_str("\r\n");
                resp.push_str(&c.body);
                let _ = stream.write_all(resp.as_bytes());
                let _ = stream.flush();
            }
        });
        Server {
            base_url: format!("http://127.0.0.1:{port}/v1"),
            received,
        }
    }

    /// The requests received so far.
    pub fn requests(&self) -> Vec<Received> {
        self.received.lock().unwrap().clone()
    }
}
