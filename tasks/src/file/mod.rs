//! The one front end of every task file: a TOML document with the shared [`header`] (name,
//! description, episode length, control period, `[train]`, `[[offline]]`, `[trainer]`) and one
//! simulator's part beside it:
//!
//! - `model = "robot.xml"`: an MJCF robot ([`crate::robot`]);
//! - `[gymnasium]`: a Gymnasium environment stepped in Python ([`crate::gym`]);
//! - `[point_mass]`: the analytic point mass ([`crate::point_mass`]);
//! - none of them, with a `[trainer]`: a task only the user's own trainer steps (its fields are
//!   described as a Gymnasium file's are).
//!
//! Each part reads its own `[[obs]]`, `[[extra]]`, `actions` and `[tps]` (what a field reads
//! depends on the simulator); the field names and kinds follow one rule ([`names`], [`fields`]).
//! The document is parsed once with its spans, so an error in either part names the file and the
//! line; an unknown key is refused.

pub mod fields;
pub mod header;
pub mod lines;
pub mod names;

use std::path::{Path, PathBuf};

use serde::Deserialize;
use toml::Spanned;
use toml::de::{DeTable, Deserializer};

pub use header::{Header, OfflineUnit};
pub use lines::Lines;

/// A task file or its model that cannot be used: the file, the line and what is wrong. Nothing
/// of it is built.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{line}: {message}")]
pub struct TaskFileError {
    /// The file (the task file, or its model).
    pub file: String,
    /// 1-based line (0 when the file could not be read).
    pub line: u32,
    /// What is wrong, naming the key or element.
    pub message: String,
}

/// Which simulator a task file's part is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Simulator {
    /// An MJCF robot (`model`).
    Robot,
    /// A Gymnasium environment (`[gymnasium]`).
    Gymnasium,
    /// The analytic point mass (`[point_mass]`).
    PointMass,
    /// None: the file's `[trainer]` trains its candidates.
    TrainerOnly,
}

/// The keys that name a simulator.
const SIMULATORS: &[(&str, Simulator)] = &[
    ("model", Simulator::Robot),
    ("gymnasium", Simulator::Gymnasium),
    ("point_mass", Simulator::PointMass),
];

/// A task file split into its header and its simulator's part.
pub struct Split<'a> {
    /// Where things are, for messages.
    pub lines: Lines<'a>,
    /// The header.
    pub header: Header,
    /// The simulator the part is for.
    pub simulator: Simulator,
    part: Spanned<DeTable<'a>>,
}

impl<'a> Split<'a> {
    /// The simulator's part, read as `T` (unknown keys refused with their line).
    pub fn part<T: Deserialize<'a>>(&self) -> Result<T, TaskFileError> {
        T::deserialize(Deserializer::from(self.part.clone())).map_err(|e| self.lines.toml(&e))
    }
}

/// Parses `text` (the file at `path`) into its checked header and its simulator's part.
pub fn split<'a>(text: &'a str, path: &Path) -> Result<Split<'a>, TaskFileError> {
    let lines = Lines::new(path, text);
    let doc = DeTable::parse(text).map_err(|e| lines.toml(&e))?;
    let span = doc.span();
    let (head, part): (DeTable<'a>, DeTable<'a>) = doc
        .into_inner()
        .into_iter()
        .partition(|(k, _)| header::KEYS.contains(&k.get_ref().as_ref()));
    let named: Vec<(&str, Simulator, u32)> = SIMULATORS
        .iter()
        .filter_map(|(key, sim)| {
            part.iter()
                .find(|(k, _)| k.get_ref().as_ref() == *key)
                .map(|(k, _)| (*key, *sim, lines.line_of(k.span().start)))
        })
        .collect();
    let header = Header::deserialize(Deserializer::from(Spanned::new(span.clone(), head)))
        .map_err(|e| lines.toml(&e))?;
    header.check(&lines)?;
    let simulator = match named.as_slice() {
        [(_, sim, _)] => *sim,
        [] if header.trainer.is_some() => Simulator::TrainerOnly,
        [] => {
            return Err(lines.at(
                1,
                "the file names no simulator: add `model = \"robot.xml\"` (an MJCF robot), a \
                 [gymnasium] table (a Gymnasium environment) or a [point_mass] table, or a \
                 [trainer] table (a command that trains each candidate)"
                    .into(),
            ));
        }
        [.., (key, _, line)] => {
            let keys: Vec<&str> = named.iter().map(|n| n.0).collect();
            return Err(lines.at(
                *line,
                format!(
                    "the file names {} simulators ({}): a task file describes one (`{key}` is \
                     the last of them)",
                    keys.len(),
                    keys.join(", ")
                ),
            ));
        }
    };
    Ok(Split {
        lines,
        header,
        simulator,
        part: Spanned::new(span, part),
    })
}

/// Reads a task file's text.
pub fn read(path: &Path) -> Result<String, TaskFileError> {
    std::fs::read_to_string(path).map_err(|e| TaskFileError {
        file: path.display().to_string(),
        line: 0,
        message: format!("cannot read the task file: {e}"),
    })
}

/// The Python interpreter of the task file at `path` (its environment's workers and its
/// trainer's `{python}` alike): `SDKRE_PYTHON`, else the file's `python` (`named`; a path
/// relative to the file when it has a `/`), else `python3`.
pub fn python(path: &Path, named: Option<&str>) -> String {
    choose_python(std::env::var_os("SDKRE_PYTHON"), path, named)
}

fn choose_python(env: Option<std::ffi::OsString>, path: &Path, named: Option<&str>) -> String {
    if let Some(p) = env {
        return p.to_string_lossy().into_owned();
    }
    match named {
        Some(p) if p.contains('/') && !Path::new(p).is_absolute() => {
            dir_of(path).join(p).display().to_string()
        }
        Some(p) => p.to_string(),
        None => "python3".into(),
    }
}

/// The directory a task file's relative paths and its `[trainer]` command start from: its own,
/// absolute (a bare file name is in the current directory).
pub fn dir_of(path: &Path) -> PathBuf {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::canonicalize(dir).unwrap_or_else(|_| dir.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_rule_chooses_the_interpreter() {
        let here = std::env::current_dir().unwrap();
        let file = here.join("t.toml");
        let choose = |env: Option<&str>, named| choose_python(env.map(Into::into), &file, named);
        assert_eq!(
            choose(Some("/x/python"), Some("venv/bin/python")),
            "/x/python"
        );
        assert_eq!(
            choose(None, Some("venv/bin/python")),
            here.join("venv/bin/python").display().to_string()
        );
        assert_eq!(choose(None, Some("python3.12")), "python3.12");
        assert_eq!(choose(None, Some("/opt/py")), "/opt/py");
        assert_eq!(choose(None, None), "python3");
    }

    #[test]
    fn a_file_names_one_simulator_and_errors_keep_their_lines() {
        let head = "name = \"t\"\ndescription = \"d\"\nmax_episode_steps = 10\n";
        let p = Path::new("t.toml");
        let e = split(head, p).err().unwrap();
        assert!(e.message.contains("names no simulator"), "{e}");
        let two = format!("{head}model = \"a.xml\"\n[gymnasium]\nid = \"X\"\n");
        let e = split(&two, p).err().unwrap();
        assert!(e.message.contains("2 simulators (model, gymnasium)"), "{e}");
        assert_eq!(e.line, 5, "{e}");
        let trainer = format!("{head}[trainer]\ncommand = [\"x\"]\n");
        assert_eq!(
            split(&trainer, p).unwrap().simulator,
            Simulator::TrainerOnly
        );
        let robot = format!("{head}model = \"a.xml\"\n");
        assert_eq!(split(&robot, p).unwrap().simulator, Simulator::Robot);
        // A header error and an unknown key of the part, each at its line.
        let bad = "name = \"t\"\ndescription = \"d\"\nmax_episode_steps = \"ten\"\nmodel = \"a\"\n";
        let e = split(bad, p).err().unwrap();
        assert_eq!(e.line, 3, "{e}");
        #[derive(Deserialize, Debug)]
        #[serde(deny_unknown_fields)]
        #[allow(dead_code)]
        struct Part {
            model: String,
        }
        let extra = format!("{head}model = \"a.xml\"\n\nmodle_scale = 2\n");
        let s = split(&extra, p).unwrap();
        let e = s.part::<Part>().err().unwrap();
        assert!(e.message.contains("modle_scale"), "{e}");
        assert_eq!(e.line, 6, "{e}");
    }

    #[test]
    fn probes_are_read_and_a_script_that_does_not_exist_is_refused_at_its_line() {
        let head = "name = \"t\"\ndescription = \"d\"\nmax_episode_steps = 10\nmodel = \"a.xml\"\n";
        let p = Path::new("t.toml");
        let probe = |name: &str, script: &str| {
            format!("\n[[probe]]\nname = \"{name}\"\nabout = \"x\"\nscript = \"{script}\"\n")
        };
        let good = format!("{head}{}below = 2.5\n", probe("still", "zero"));
        let s = split(&good, p).unwrap();
        assert_eq!(s.header.probe.len(), 1);
        assert_eq!(s.header.probe[0].script, "zero");
        assert_eq!(s.header.probe[0].below, Some(2.5));
        let bad = format!("{head}{}", probe("spin", "spin_cube"));
        let e = split(&bad, p).err().unwrap();
        assert_eq!(e.line, 9, "{e}");
        assert!(
            e.message.contains("no scripted policy `spin_cube`")
                && e.message.contains("zero, shake"),
            "{e}"
        );
        let twice = format!(
            "{head}{}{}",
            probe("still", "zero"),
            probe("still", "shake")
        );
        let e = split(&twice, p).err().unwrap();
        assert!(e.message.contains("declared twice"), "{e}");
        let unknown = format!("{head}{}body = \"torso\"\n", probe("still", "zero"));
        let e = split(&unknown, p).err().unwrap();
        assert!(e.message.contains("body"), "{e}");
        assert_eq!(e.line, 10, "{e}");
    }

    #[test]
    fn a_bare_file_name_runs_from_the_current_directory() {
        let here = std::fs::canonicalize(".").unwrap();
        assert_eq!(dir_of(Path::new("my.toml")), here);
        assert_eq!(dir_of(Path::new("./my.toml")), here);
    }
}
