//! rustc's JSON diagnostics condensed into what a language model can act on: the first few
//! errors, each located at the candidate's own line with that line quoted; and the fixes of the
//! errors that have one clear meaning in a reward, where everything is `f32`: an integer literal
//! in float arithmetic is that number as a float (`4` -> `4.0`), and the norm of a scalar is its
//! absolute value (`x.norm()` -> `x.abs()`).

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

/// A splice of the candidate's source that rustc's errors call for.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Fix {
    /// Byte range in the candidate's source.
    pub start: usize,
    /// End of the range (equal to `start` for an insertion).
    pub end: usize,
    /// What goes there.
    pub text: String,
    /// What it does, in words.
    pub note: String,
}

/// The fixes of rustc's errors that have one clear meaning (see the module docs), in source
/// order. Spans outside the candidate's own text are ignored.
pub fn fixes(stderr: &str, source: &str) -> Vec<Fix> {
    let b = source.as_bytes();
    let mut out: Vec<Fix> = Vec::new();
    let line_of = |at: usize| source[..at.min(source.len())].matches('\n').count() + 1;
    let digits_end = |from: usize| {
        let mut j = from;
        while j < b.len() && (b[j].is_ascii_digit() || b[j] == b'_') {
            j += 1;
        }
        j
    };
    // An integer literal ending at `end` (digits, not part of a float, a name or a suffix).
    let int_literal_before = |end: usize| {
        let mut j = end;
        while j > 0 && (b[j - 1].is_ascii_digit() || b[j - 1] == b'_') {
            j -= 1;
        }
        let whole = j < end
            && b[j].is_ascii_digit()
            && (j == 0
                || !(b[j - 1].is_ascii_alphanumeric() || b[j - 1] == b'_' || b[j - 1] == b'.'))
            && (end >= b.len()
                || !(b[end].is_ascii_alphanumeric() || b[end] == b'_' || b[end] == b'.'));
        whole.then_some(end)
    };
    let push = |out: &mut Vec<Fix>, f: Fix| {
        if !out.iter().any(|g| g.start == f.start) {
            out.push(f);
        }
    };
    for line in stderr.lines() {
        let Ok(d) = serde_json::from_str::<serde_json::Value>(line) else {
            continue;
        };
        if d["level"] != "error" {
            continue;
        }
        let message = d["message"].as_str().unwrap_or("");
        let in_candidate = |s: &serde_json::Value| {
            s["file_name"]
                .as_str()
                .is_some_and(|f| f.ends_with("candidate.rs"))
        };
        let primary = d["spans"]
            .as_array()
            .into_iter()
            .flatten()
            .find(|s| s["is_primary"] == true && in_candidate(s));
        // rustc's own `.0` suggestions.
        for child in d["children"].as_array().into_iter().flatten() {
            for sp in child["spans"].as_array().into_iter().flatten() {
                let (Some(start), Some(end)) = (sp["byte_start"].as_u64(), sp["byte_end"].as_u64())
                else {
                    continue;
                };
                let (start, end) = (start as usize, end as usize);
                if in_candidate(sp)
                    && sp["suggested_replacement"] == ".0"
                    && start == end
                    && int_literal_before(start).is_some()
                {
                    push(
                        &mut out,
                        Fix {
                            start,
                            end,
                            text: ".0".into(),
                            note: format!(
                                "wrote the integer literal on line {} as a float",
                                line_of(start)
                            ),
                        },
                    );
                }
            }
        }
        let Some(p) = primary else { continue };
        let (Some(ps), Some(pe)) = (p["byte_start"].as_u64(), p["byte_end"].as_u64()) else {
            continue;
        };
        let (ps, pe) = (ps as usize, pe as usize);
        if pe > source.len() {
            continue;
        }
        // `cannot multiply `{integer}` by `f32``: the primary span is the operator.
        if d["code"]["code"] == "E0277" && message.starts_with("cannot ") {
            let left_int = message.contains("`{integer}` by")
                || message.contains("`{integer}` to")
                || message.contains("`{integer}` from")
                || message.starts_with("cannot add `{integer}`")
                || message.starts_with("cannot subtract `{integer}`");
            let right_int = !left_int && message.ends_with("`{integer}`");
            if left_int {
                let mut j = ps;
                while j > 0 && b[j - 1].is_ascii_whitespace() {
                    j -= 1;
                }
                if let Some(at) = int_literal_before(j) {
                    push(
                        &mut out,
                        Fix {
                            start: at,
                            end: at,
                            text: ".0".into(),
                            note: format!(
                                "wrote the integer literal on line {} as a float",
                                line_of(at)
                            ),
                        },
                    );
                }
            } else if right_int {
                let mut j = pe;
                while j < b.len() && b[j].is_ascii_whitespace() {
                    j += 1;
                }
                let end = digits_end(j);
                if end > j && int_literal_before(end).is_some() {
                    push(
                        &mut out,
                        Fix {
                            start: end,
                            end,
                            text: ".0".into(),
                            note: format!(
                                "wrote the integer literal on line {} as a float",
                                line_of(end)
                            ),
                        },
                    );
                }
            }
        }
        // `no method named `norm` found for type `f32``.
        if d["code"]["code"] == "E0599"
            && message.ends_with("found for type `f32` in the current scope")
        {
            let name = &source[ps..pe];
            if matches!(name, "norm" | "length" | "magnitude") {
                push(
                    &mut out,
                    Fix {
                        start: ps,
                        end: pe,
                        text: "abs".into(),
                        note: format!(
                            "took `{name}()` of a scalar on line {} as its absolute value",
                            line_of(ps)
                        ),
                    },
                );
            }
        }
    }
    out.sort_by_key(|f| f.start);
    out
}

/// `source` with `fixes` applied (they do not overlap).
pub fn apply_fixes(source: &str, fixes: &[Fix]) -> String {
    let mut out = String::with_capacity(source.len() + 16);
    let mut at = 0;
    for f in fixes {
        if f.start < at || f.end > source.len() {
            continue;
        }
        out.push_str(&source[at..f.start]);
        out.push_str(&f.text);
        at = f.end;
    }
    out.push_str(&source[at..]);
    out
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
