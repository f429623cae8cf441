//! rustc's JSON diagnostics condensed into what a language model can act on: the first few
//! errors, each located at the candidate's own line with that line quoted.

/// The most rustc errors reported.
const MAX_ERRORS: usize = 5;

/// rustc's JSON diagnostics condensed to the first few errors, located in the candidate's lines.
pub fn condense(stderr: &str, source: &str) -> String {
    let lines: Vec<&str> = source.lines().collect();
    let mut out = Vec::new();
    for line in stderr.lines() {
        let Ok(d) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if d["level"] != "error" {
            continue;
        }
        let message = d["message"].as_str().unwrap_or("").to_string();
        if message.starts_with("aborting due to") {
            continue;
        }
        let code = d["code"]["code"]
            .as_str()
            .map(|c| format!("[{c}]"))
            .unwrap_or_default();
        let span = candidate_span(&d);
        let mut entry = match &span {
            Some((l, c, label)) => {
                let label = if label.is_empty() {
                    String::new()
                } else {
                    format!(" ({label})")
                };
                let text = lines
                    .get(l.saturating_sub(1))
                    .map(|t| t.trim())
                    .unwrap_or("");
                format!("error{code} at line {l}:{c}: {message}{label}\n    {l} | {text}")
            }
            None => format!(
                "error{code} in the generated glue: {message} (check the `compute_reward` signature and that every rew_dict! value is an f32)"
            ),
        };
        for child in d["children"].as_array().into_iter().flatten() {
            let (level, msg) = (
                child["level"].as_str().unwrap_or(""),
                child["message"].as_str().unwrap_or(""),
            );
            if (level == "help" || level == "note")
                && !msg.is_empty()
                && msg.len() < 200
                && !msg.contains('/')
            {
                entry.push_str(&format!("\n    {level}: {msg}"));
                break;
            }
        }
        out.push(entry);
        if out.len() == MAX_ERRORS {
            break;
        }
    }
    out.join("\n")
}

/// The primary span of a diagnostic in `candidate.rs` (following macro expansions back to the
/// call site): (line, column, label).
fn candidate_span(d: &serde_json::Value) -> Option<(usize, usize, String)> {
    let spans = d["spans"].as_array()?;
    let in_candidate = |s: &serde_json::Value| {
        s["file_name"]
            .as_str()
            .is_some_and(|f| f.ends_with("candidate.rs"))
    };
    let mut ordered: Vec<&serde_json::Value> =
        spans.iter().filter(|s| s["is_primary"] == true).collect();
    ordered.extend(spans.iter().filter(|s| s["is_primary"] != true));
    for s in ordered {
        let mut cur = s;
        for _ in 0..16 {
            if in_candidate(cur) {
                let label = cur["label"].as_str().unwrap_or("").to_string();
                return Some((
                    cur["line_start"].as_u64()? as usize,
                    cur["column_start"].as_u64()? as usize,
                    label,
                ));
            }
            match cur.get("expansion").and_then(|e| e.get("span")) {
                Some(next) if !next.is_null() => cur = next,
                _ => break,
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagnostics_point_at_candidate_lines() {
        let stderr = r#"{"$message_type":"diagnostic","message":"mismatched types","code":{"code":"E0308","explanation":"x"},"level":"error","spans":[{"file_name":"candidate.rs","line_start":2,"column_start":18,"is_primary":true,"label":"expected `f32`, found `f64`","expansion":null}],"children":[{"level":"help","message":"change the type of the numeric literal from `f64` to `f32`","spans":[],"children":[]}],"rendered":""}
{"$message_type":"diagnostic","message":"cannot find value `y` in this scope","code":{"code":"E0425"},"level":"error","spans":[{"file_name":"glue.rs","line_start":40,"column_start":1,"is_primary":true,"label":"","expansion":{"span":{"file_name":"candidate.rs","line_start":3,"column_start":5,"is_primary":false,"label":"","expansion":null}}}],"children":[]}
{"$message_type":"diagnostic","message":"aborting due to 2 previous errors","code":null,"level":"error","spans":[],"children":[]}
{"$message_type":"diagnostic","message":"unused variable","code":null,"level":"warning","spans":[],"children":[]}"#;
        let src = "pub fn compute_reward(o: &Obs) -> (f32, RewDict) {\n    let x: f32 = 1.0f64;\n    y\n}";
        let c = condense(stderr, src);
        assert_eq!(
            c,
            "error[E0308] at line 2:18: mismatched types (expected `f32`, found `f64`)\n    2 | let x: f32 = 1.0f64;\n    help: change the type of the numeric literal from `f64` to `f32`\n\
             error[E0425] at line 3:5: cannot find value `y` in this scope\n    3 | y"
        );
    }
}
