//! Where in a task file's text things are, for messages that name the file and the line.

use std::path::Path;

use super::TaskFileError;

/// A task file's text and name.
pub struct Lines<'a> {
    file: String,
    text: &'a str,
}

impl<'a> Lines<'a> {
    /// The text of the file at `path`.
    pub fn new(path: &Path, text: &'a str) -> Lines<'a> {
        Lines {
            file: path.display().to_string(),
            text,
        }
    }

    /// A TOML error at its line.
    pub fn toml(&self, e: &toml::de::Error) -> TaskFileError {
        let line = e.span().map(|s| self.line_of(s.start)).unwrap_or(1);
        self.at(line, e.message().trim().to_string())
    }

    /// The line of byte offset `at`.
    pub fn line_of(&self, at: usize) -> u32 {
        self.text[..at.min(self.text.len())].matches('\n').count() as u32 + 1
    }

    /// An error at `line`.
    pub fn at(&self, line: u32, message: String) -> TaskFileError {
        TaskFileError {
            file: self.file.clone(),
            line,
            message,
        }
    }

    /// The line of the first place a value is written (quoted).
    pub fn of(&self, value: &str) -> u32 {
        let quoted = format!("\"{value}\"");
        self.text
            .find(&quoted)
            .map(|p| self.line_of(p))
            .unwrap_or(1)
    }

    /// The line of the first line starting with `key`.
    pub fn key(&self, key: &str) -> u32 {
        self.text
            .lines()
            .position(|l| l.trim_start().starts_with(key))
            .map(|i| i as u32 + 1)
            .unwrap_or(1)
    }
}
