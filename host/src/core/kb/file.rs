//! The knowledge base as a file: parsing (the version first, so a newer document is refused
//! before its records are read), loading, atomic saving, and locked read-modify-write updates.

use std::path::Path;

use serde::Deserialize;

use super::{KB_VERSION, KbError, KnowledgeBase};

impl KnowledgeBase {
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

    /// The document as pretty JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a knowledge base serialises")
    }

    /// Writes the document atomically (no lock: use [`update`] when others may write).
    pub fn save(&self, path: &Path) -> Result<(), KbError> {
        crate::util::atomic::write(path, self.to_json().as_bytes()).map_err(|e| KbError::Io {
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
