//! Signing keys, the trust file, and the signature a pushed unit carries.
//!
//! A key is an ed25519 pair in a TOML file readable by its owner only (`sdkre key new`); its
//! public half is a `[[key]]` table (`NAME.pub.toml`) that others add to their trust file
//! (`~/.config/sdkre/trust.toml`, or `--trust F`). What is signed is a small JSON payload naming
//! the digest of the unit's OCI manifest: the manifest lists the digests of the component and of
//! the sdkre manifest, so one signature covers every byte of the unit.

use std::path::{Path, PathBuf};

use base64::Engine as _;
use base64::engine::general_purpose::STANDARD as B64;
use ed25519_dalek::{Signature, Signer as _, SigningKey, Verifier as _, VerifyingKey};
use serde::{Deserialize, Serialize};

use super::ShareError;

/// The key file format tag.
pub const KEY_FORMAT: &str = "sdkre-ed25519-v1";
/// The signature payload's type tag.
pub const SIGNATURE_TYPE: &str = "sdkre-unit-signature-v1";

/// sdkre's configuration directory: `$SDKRE_CONFIG_DIR`, else `$XDG_CONFIG_HOME/sdkre`, else
/// `~/.config/sdkre`.
pub fn config_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("SDKRE_CONFIG_DIR") {
        return PathBuf::from(d);
    }
    if let Some(d) = std::env::var_os("XDG_CONFIG_HOME") {
        return PathBuf::from(d).join("sdkre");
    }
    if let Some(h) = std::env::var_os("HOME") {
        return PathBuf::from(h).join(".config/sdkre");
    }
    PathBuf::from(".sdkre")
}

/// The default signing key file (`key.toml` in [`config_dir`]).
pub fn default_key_path() -> PathBuf {
    config_dir().join("key.toml")
}

/// The default trust file (`trust.toml` in [`config_dir`]).
pub fn default_trust_path() -> PathBuf {
    config_dir().join("trust.toml")
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyFile {
    format: String,
    name: String,
    secret: String,
    public: String,
}

/// A signing key with the name its signatures carry.
pub struct Key {
    /// Who signs (a label: trust is by the public key, never by the name).
    pub name: String,
    signing: SigningKey,
}

impl Key {
    /// A new key from the operating system's random source.
    pub fn generate(name: &str) -> Key {
        use rand::TryRngCore as _;
        let mut seed = [0u8; 32];
        rand::rngs::OsRng
            .try_fill_bytes(&mut seed)
            .expect("the operating system's random source");
        Key {
            name: name.into(),
            signing: SigningKey::from_bytes(&seed),
        }
    }

    /// The public half.
    pub fn public(&self) -> TrustedKey {
        TrustedKey {
            name: self.name.clone(),
            public: B64.encode(self.signing.verifying_key().as_bytes()),
        }
    }

    /// Signs `payload`; the signature as base64.
    pub fn sign(&self, payload: &[u8]) -> String {
        B64.encode(self.signing.sign(payload).to_bytes())
    }

    /// Writes the key (owner-only) and its public half beside it (`NAME.pub.toml`); refuses to
    /// overwrite an existing key file.
    pub fn save(&self, path: &Path) -> Result<PathBuf, ShareError> {
        if path.exists() {
            return Err(ShareError::Input(format!(
                "{} exists: a key is never overwritten (move it away first)",
                path.display()
            )));
        }
        let file = KeyFile {
            format: KEY_FORMAT.into(),
            name: self.name.clone(),
            secret: B64.encode(self.signing.to_bytes()),
            public: self.public().public,
        };
        let text = format!(
            "# sdkre signing key `{}`: keep this file private; share {}\n{}",
            self.name,
            public_path(path).display(),
            toml::to_string(&file).expect("toml")
        );
        let io = |e: std::io::Error| ShareError::Io(format!("{}: {e}", path.display()));
        crate::util::atomic::write_private(path, text.as_bytes()).map_err(io)?;
        let pubp = public_path(path);
        let trust = TrustFile {
            key: vec![self.public()],
        };
        let text = format!(
            "# the public key of `{}`: add it to a trust file with `sdkre key trust {}`\n{}",
            self.name,
            pubp.display(),
            toml::to_string(&trust).expect("toml")
        );
        crate::util::atomic::write(&pubp, text.as_bytes()).map_err(io)?;
        Ok(pubp)
    }

    /// Reads a key file.
    pub fn load(path: &Path) -> Result<Key, ShareError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            ShareError::Trust(format!(
                "cannot read signing key {}: {e} (make one with `sdkre key new`, or push with --unsigned)",
                path.display()
            ))
        })?;
        let bad = |why: String| ShareError::Trust(format!("{}: {why}", path.display()));
        let f: KeyFile =
            toml::from_str(&text).map_err(|e| bad(format!("not an sdkre key file: {e}")))?;
        if f.format != KEY_FORMAT {
            return Err(bad(format!(
                "format `{}`, expected `{KEY_FORMAT}`",
                f.format
            )));
        }
        let seed: [u8; 32] = B64
            .decode(f.secret.trim())
            .ok()
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| bad("the secret is not 32 bytes of base64".into()))?;
        let key = Key {
            name: f.name,
            signing: SigningKey::from_bytes(&seed),
        };
        if key.public().public != f.public.trim() {
            return Err(bad(
                "the public key does not belong to the secret one".into()
            ));
        }
        Ok(key)
    }
}

/// `KEY.toml` → `KEY.pub.toml`.
pub fn public_path(key: &Path) -> PathBuf {
    let stem = key
        .file_stem()
        .map_or("key".into(), |s| s.to_string_lossy());
    key.with_file_name(format!("{stem}.pub.toml"))
}

/// A public key someone trusts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrustedKey {
    /// The signer's name as its key file gives it.
    pub name: String,
    /// The ed25519 public key, base64.
    pub public: String,
}

#[derive(Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrustFile {
    #[serde(default)]
    key: Vec<TrustedKey>,
}

impl TrustFile {
    /// The file at `path`; `None` when there is none.
    fn read(path: &Path) -> Result<Option<TrustFile>, ShareError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(ShareError::Trust(format!("{}: {e}", path.display()))),
        };
        toml::from_str(&text)
            .map(Some)
            .map_err(|e| ShareError::Trust(format!("{}: not a trust file: {e}", path.display())))
    }
}

/// The public keys whose signatures are accepted.
#[derive(Clone, Debug, Default)]
pub struct Trust {
    keys: Vec<(TrustedKey, VerifyingKey)>,
    /// The file they came from (for messages).
    pub source: Option<PathBuf>,
}

impl Trust {
    /// Reads a trust file; a missing file is an empty trust (nothing signed is accepted).
    pub fn load(path: &Path) -> Result<Trust, ShareError> {
        let f = TrustFile::read(path)?.unwrap_or_default();
        let mut keys = Vec::new();
        for k in f.key {
            let v = verifying_key(&k.public).ok_or_else(|| {
                ShareError::Trust(format!(
                    "{}: key `{}` is not an ed25519 public key",
                    path.display(),
                    k.name
                ))
            })?;
            keys.push((k, v));
        }
        Ok(Trust {
            keys,
            source: Some(path.into()),
        })
    }

    /// The trusted keys.
    pub fn keys(&self) -> impl Iterator<Item = &TrustedKey> {
        self.keys.iter().map(|(k, _)| k)
    }

    /// Adds a key to a trust file (kept once per public key); returns whether it was new.
    pub fn add_to_file(path: &Path, key: &TrustedKey) -> Result<bool, ShareError> {
        verifying_key(&key.public).ok_or_else(|| {
            ShareError::Trust(format!("key `{}` is not an ed25519 public key", key.name))
        })?;
        let mut f = TrustFile::read(path)?.unwrap_or_default();
        if f.key.iter().any(|k| k.public == key.public) {
            return Ok(false);
        }
        f.key.push(key.clone());
        let text = format!(
            "# public keys whose signed units `sdkre kb pull` accepts\n{}",
            toml::to_string(&f).expect("toml")
        );
        crate::util::atomic::write(path, text.as_bytes())
            .map_err(|e| ShareError::Io(format!("{}: {e}", path.display())))?;
        Ok(true)
    }

    /// Reads the public keys of a `NAME.pub.toml` (or any trust file).
    pub fn read_public(path: &Path) -> Result<Vec<TrustedKey>, ShareError> {
        let f = TrustFile::read(path)?
            .ok_or_else(|| ShareError::Input(format!("no such file: {}", path.display())))?;
        if f.key.is_empty() {
            return Err(ShareError::Trust(format!(
                "{}: holds no [[key]]",
                path.display()
            )));
        }
        Ok(f.key)
    }

    /// Checks a signature over `payload` by the key `public` (base64); the trusted key's name.
    pub fn verify(
        &self,
        payload: &[u8],
        public: &str,
        signature: &str,
    ) -> Result<&str, ShareError> {
        let from = self
            .source
            .as_ref()
            .map_or(String::new(), |p| format!(" in {}", p.display()));
        let Some((k, v)) = self.keys.iter().find(|(k, _)| k.public == public.trim()) else {
            return Err(ShareError::Trust(format!(
                "signed by a key that is not trusted{from} (public key {public}); add it with `sdkre key trust`, if you trust its owner"
            )));
        };
        let sig: [u8; 64] = B64
            .decode(signature.trim())
            .ok()
            .and_then(|b| b.try_into().ok())
            .ok_or_else(|| ShareError::Trust("the signature is not 64 bytes of base64".into()))?;
        v.verify(payload, &Signature::from_bytes(&sig)).map_err(|_| {
            ShareError::Trust(format!(
                "the signature does not verify with `{}`'s key: the unit or its signature was changed",
                k.name
            ))
        })?;
        Ok(&k.name)
    }
}

fn verifying_key(public: &str) -> Option<VerifyingKey> {
    let b: [u8; 32] = B64.decode(public.trim()).ok()?.try_into().ok()?;
    VerifyingKey::from_bytes(&b).ok()
}

/// What a signature vouches for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    /// [`SIGNATURE_TYPE`].
    #[serde(rename = "type")]
    pub kind: String,
    /// The OCI manifest digest (`sha256:…`) of the unit.
    pub digest: String,
    /// The signer's name.
    pub signer: String,
}

impl Payload {
    /// The payload for a manifest digest.
    pub fn new(digest: &str, signer: &str) -> Payload {
        Payload {
            kind: SIGNATURE_TYPE.into(),
            digest: digest.into(),
            signer: signer.into(),
        }
    }

    /// The bytes that are signed.
    pub fn bytes(&self) -> Vec<u8> {
        serde_json::to_vec(self).expect("json")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_key_signs_what_its_trust_entry_verifies() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("lab.toml");
        let k = Key::generate("lab");
        let pubp = k.save(&p).unwrap();
        assert_eq!(pubp, d.path().join("lab.pub.toml"));
        use std::os::unix::fs::PermissionsExt;
        let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600, "{mode:o}");
        assert!(
            matches!(k.save(&p), Err(ShareError::Input(_))),
            "never overwritten"
        );
        let k2 = Key::load(&p).unwrap();
        let trust_file = d.path().join("trust.toml");
        for key in Trust::read_public(&pubp).unwrap() {
            assert!(Trust::add_to_file(&trust_file, &key).unwrap());
            assert!(
                !Trust::add_to_file(&trust_file, &key).unwrap(),
                "added once"
            );
        }
        let trust = Trust::load(&trust_file).unwrap();
        let payload = Payload::new("sha256:abc", "lab").bytes();
        let sig = k2.sign(&payload);
        assert_eq!(
            trust.verify(&payload, &k.public().public, &sig).unwrap(),
            "lab"
        );
        // Another payload under the same signature fails.
        let other = Payload::new("sha256:abd", "lab").bytes();
        let e = trust.verify(&other, &k.public().public, &sig).unwrap_err();
        assert!(e.to_string().contains("does not verify"), "{e}");
        // A key that is not in the trust file.
        let stranger = Key::generate("lab");
        let s = stranger.sign(&payload);
        let e = trust
            .verify(&payload, &stranger.public().public, &s)
            .unwrap_err();
        assert!(e.to_string().contains("not trusted"), "{e}");
        assert_eq!(e.category(), "trust");
    }

    #[test]
    fn a_damaged_key_file_is_refused() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("k.toml");
        Key::generate("a").save(&p).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        let other = Key::generate("b").public().public;
        let start = text.find("public = ").unwrap();
        let end = start + text[start..].find('\n').unwrap();
        let edited = format!("{}public = \"{other}\"{}", &text[..start], &text[end..]);
        std::fs::write(&p, edited).unwrap();
        let e = Key::load(&p).err().unwrap();
        assert!(e.to_string().contains("does not belong"), "{e}");
        assert!(
            Trust::load(&d.path().join("missing.toml"))
                .unwrap()
                .keys()
                .next()
                .is_none()
        );
    }
}
