//! Units shared through a real OCI registry (Debian's `docker-registry`, the CNCF distribution
//! registry, started here on a free loopback port with its storage in a temporary directory):
//! push, list, search and pull, signatures and the trust file, every refusal, and
//! `evolve --kb-from`. Ignored by the plain test command; `.ci/run` installs the registry.

use std::io::Read as _;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use sdkre::sandbox::SandboxLimits;

use crate::units::kb_with_two_units;
use crate::util::{Out, rollout_rows, sandbox, sdkre, tmp};

/// A registry process on loopback, killed when dropped.
pub struct Registry {
    child: Child,
    /// `127.0.0.1:PORT`.
    pub addr: String,
    /// Its storage root.
    pub storage: PathBuf,
    _dir: tempfile::TempDir,
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn registry_binary() -> PathBuf {
    if let Some(p) = std::env::var_os("SDKRE_TEST_REGISTRY") {
        return PathBuf::from(p);
    }
    let p = PathBuf::from("/usr/bin/docker-registry");
    assert!(
        p.exists(),
        "these tests need Debian's docker-registry (`apt-get install docker-registry`; .ci/run installs it) or SDKRE_TEST_REGISTRY"
    );
    p
}

impl Registry {
    /// Starts a registry on plain HTTP; `htpasswd` turns on basic authentication with that
    /// file's content.
    pub fn start(htpasswd: Option<&str>) -> Registry {
        Registry::start_with(htpasswd, None)
    }

    /// Starts a registry; with `tls` (a certificate and key file), on HTTPS.
    pub fn start_with(htpasswd: Option<&str>, tls: Option<(&Path, &Path)>) -> Registry {
        let dir = tmp();
        let storage = dir.path().join("storage");
        let port = free_port();
        let addr = format!("127.0.0.1:{port}");
        let auth = match htpasswd {
            Some(h) => {
                let p = dir.path().join("htpasswd");
                std::fs::write(&p, h).unwrap();
                format!(
                    "auth:\n  htpasswd:\n    realm: sdkre-test\n    path: {}\n",
                    p.display()
                )
            }
            None => String::new(),
        };
        let tls = match tls {
            Some((cert, key)) => format!(
                "  tls:\n    certificate: {}\n    key: {}\n",
                cert.display(),
                key.display()
            ),
            None => String::new(),
        };
        let config = format!(
            "version: 0.1\nlog:\n  level: error\n  accesslog:\n    disabled: true\nstorage:\n  filesystem:\n    rootdirectory: {}\n  cache:\n    blobdescriptor: \"\"\n{auth}http:\n  addr: {addr}\n  secret: sdkre-test-secret\n{tls}",
            storage.display()
        );
        let cfg = dir.path().join("config.yml");
        std::fs::write(&cfg, config).unwrap();
        let log = std::fs::File::create(dir.path().join("registry.log")).unwrap();
        let child = Command::new(registry_binary())
            .arg("serve")
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .expect("start docker-registry");
        let r = Registry {
            child,
            addr,
            storage,
            _dir: dir,
        };
        r.wait_up();
        r
    }

    fn wait_up(&self) {
        let t = Instant::now();
        while t.elapsed() < Duration::from_secs(20) {
            if let Ok(mut s) = std::net::TcpStream::connect(&self.addr) {
                use std::io::Write as _;
                let _ = s.write_all(b"GET /v2/ HTTP/1.0\r\n\r\n");
                let mut buf = Vec::new();
                let _ = s.read_to_end(&mut buf);
                // Plain HTTP answers; a TLS listener answers a plain request with an alert or
                // an HTTP 400 of its own: either way it is up.
                if !buf.is_empty() {
                    return;
                }
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let log =
            std::fs::read_to_string(self._dir.path().join("registry.log")).unwrap_or_default();
        panic!(
            "docker-registry did not answer on {} within 20 s:\n{log}",
            self.addr
        );
    }

    /// The data file of a blob in the registry's storage.
    pub fn blob_file(&self, digest: &str) -> PathBuf {
        let hex = digest.strip_prefix("sha256:").unwrap();
        self.storage
            .join("docker/registry/v2/blobs/sha256")
            .join(&hex[..2])
            .join(hex)
            .join("data")
    }
}

impl Drop for Registry {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `sdkre` with its own configuration directory (keys, trust) and a short registry timeout.
fn sd(cfg: &Path, args: &[&str], env: &[(&str, &str)]) -> Out {
    let mut c = sdkre();
    c.env("SDKRE_CONFIG_DIR", cfg)
        .env("DOCKER_CONFIG", cfg.join("docker"))
        .env("SDKRE_REGISTRY_TIMEOUT", "3")
        .env_remove("SDKRE_REGISTRY_TOKEN")
        .env_remove("SDKRE_REGISTRY_USER")
        .env_remove("SDKRE_REGISTRY_PASSWORD")
        .args(args);
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run sdkre").into()
}

fn sd_ok(cfg: &Path, args: &[&str]) -> Out {
    let o = sd(cfg, args, &[]);
    assert_eq!(
        o.code, 0,
        "sdkre {args:?} failed\nstdout:\n{}\nstderr:\n{}",
        o.stdout, o.stderr
    );
    o
}

/// A refusal: exit 1 and `error[CATEGORY]` first, with `needle` in the message.
fn refused(o: &Out, category: &str, needle: &str) {
    assert_eq!(o.code, 1, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    assert!(
        o.stderr.starts_with(&format!("error[{category}]:")) && o.stderr.contains(needle),
        "want error[{category}] with `{needle}`:\n{}",
        o.stderr
    );
}

/// A test's directory with a configuration directory `cfg` whose default key `lab` is trusted,
/// and a knowledge base `kb.json` of two cart-pole units.
fn lab() -> (tempfile::TempDir, PathBuf, PathBuf) {
    let d = tmp();
    let cfg = d.path().join("cfg");
    lab_key(&cfg);
    let kb = d.path().join("kb.json");
    kb_with_two_units(&kb);
    (d, cfg, kb)
}

/// A signing key `lab` in `cfg` (the default key) and trusted in `cfg`'s default trust file.
fn lab_key(cfg: &Path) {
    sd_ok(cfg, &["key", "new", "--name", "lab"]);
    let public = cfg.join("key.pub.toml");
    let o = sd_ok(cfg, &["key", "trust", s(&public)]);
    assert!(o.stdout.contains("trusted `lab`"), "{}", o.stdout);
}

fn unit_values(wasm: &Path, rows: &[f32], n: usize) -> Vec<f32> {
    let (plugin, _) =
        sdkre::share::open_unit(wasm, "cart-pole", sandbox(), SandboxLimits::default()).unwrap();
    let mut v = Vec::new();
    plugin.instance().compute(rows, n, &mut v).unwrap();
    v
}

#[test]
#[ignore = "needs docker-registry (.ci/run installs it)"]
fn units_travel_through_a_real_registry_signed_and_compute_the_same() {
    let reg = Registry::start(None);
    let (d, cfg, kb) = lab();
    let repo = format!("{}/lab/units", reg.addr);
    let up = format!("{repo}:upright-v1");

    // A record of a knowledge base, and a component exported beforehand.
    let o = sd_ok(
        &cfg,
        &[
            "kb",
            "push",
            &up,
            "--kb",
            s(&kb),
            "--unit",
            "upright",
            "--json",
        ],
    );
    let pushed: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(pushed["signer"], "lab");
    let digest = pushed["digest"].as_str().unwrap().to_string();
    assert!(digest.starts_with("sha256:"), "{digest}");
    let vel = d.path().join("vel.wasm");
    sd_ok(
        &cfg,
        &[
            "kb",
            "export-unit",
            "cart_vel_penalty",
            "--kb",
            s(&kb),
            "-o",
            s(&vel),
        ],
    );
    let o = sd_ok(&cfg, &["kb", "push", s(&vel), &format!("{repo}:vel-v1")]);
    assert!(o.stdout.contains("signed by `lab`"), "{}", o.stdout);

    // Listed (signature tags left out) and searched.
    let o = sd_ok(&cfg, &["kb", "list", &repo, "--json"]);
    let tags: Vec<serde_json::Value> = serde_json::from_str(&o.stdout).unwrap();
    let names: Vec<&str> = tags.iter().map(|t| t["tag"].as_str().unwrap()).collect();
    assert_eq!(names, ["upright-v1", "vel-v1"], "{}", o.stdout);
    assert!(
        tags.iter()
            .all(|t| t["signed"] == true && t["task"] == "cart-pole")
    );
    let o = sd_ok(
        &cfg,
        &[
            "kb",
            "search",
            &repo,
            "--name",
            "upright",
            "--task",
            "cart-pole",
        ],
    );
    assert!(
        o.stdout.contains("1 unit(s)") && o.stdout.contains("upright-v1"),
        "{}",
        o.stdout
    );

    // Pulled into a new knowledge base with its origin; bit-exact with the original.
    let kb2 = d.path().join("other/kb.json");
    let o = sd_ok(&cfg, &["kb", "pull", &up, "--kb", s(&kb2), "--json"]);
    let pulled: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(pulled["outcome"], "added");
    assert_eq!(pulled["signer"], "lab");
    assert_eq!(pulled["digest"], digest.as_str());
    let base = sdkre::core::kb::KnowledgeBase::load(&kb2).unwrap();
    let r = base.get("upright").unwrap();
    let shared = r.shared.as_ref().expect("the origin of a pulled unit");
    assert_eq!(
        (
            shared.signer.as_deref(),
            shared.unsigned,
            shared.digest.as_str()
        ),
        (Some("lab"), false, digest.as_str())
    );
    assert_eq!(
        r.first_found.run, "r1",
        "the scores' run travels with the unit"
    );
    let original = d.path().join("upright.wasm");
    sd_ok(
        &cfg,
        &[
            "kb",
            "export-unit",
            "upright",
            "--kb",
            s(&kb),
            "-o",
            s(&original),
        ],
    );
    let rows = &rollout_rows("cart-pole", 32, 4, 11)[3];
    let got = unit_values(Path::new(pulled["component"].as_str().unwrap()), rows, 32);
    let want = unit_values(&original, rows, 32);
    assert_eq!(
        got.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        want.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    // Again, and by digest: nothing counted twice.
    let o = sd_ok(
        &cfg,
        &["kb", "pull", &format!("{repo}@{digest}"), "--kb", s(&kb2)],
    );
    assert!(o.stdout.contains("already present"), "{}", o.stdout);
    let again = sdkre::core::kb::KnowledgeBase::load(&kb2).unwrap();
    assert_eq!(again.get("upright").unwrap().reuse_count, r.reuse_count);

    // A run's best units at once.
    let o = sd_ok(
        &cfg,
        &[
            "kb",
            "push-all",
            "--kb",
            s(&kb),
            "--repo",
            &format!("{}/lab/best", reg.addr),
        ],
    );
    assert!(o.stdout.contains("2 unit(s) pushed"), "{}", o.stdout);
    let o = sd_ok(&cfg, &["kb", "list", &format!("{}/lab/best", reg.addr)]);
    assert!(o.stdout.contains("cart-pole.upright."), "{}", o.stdout);
}

#[test]
#[ignore = "needs docker-registry (.ci/run installs it)"]
fn tampered_untrusted_unsigned_and_misfit_units_are_refused() {
    let reg = Registry::start(None);
    let (d, cfg, kb) = lab();
    let repo = format!("{}/lab/units", reg.addr);
    let kb2 = d.path().join("kb2.json");

    // Unsigned: refused, then taken with --allow-unsigned and marked.
    let plain = format!("{repo}:unsigned");
    let o = sd_ok(
        &cfg,
        &[
            "kb",
            "push",
            &plain,
            "--kb",
            s(&kb),
            "--unit",
            "upright",
            "--unsigned",
        ],
    );
    assert!(o.stdout.contains("UNSIGNED"), "{}", o.stdout);
    refused(
        &sd(&cfg, &["kb", "pull", &plain, "--kb", s(&kb2)], &[]),
        "trust",
        "is not signed",
    );
    assert!(!kb2.exists(), "a refused unit leaves nothing behind");
    let o = sd_ok(
        &cfg,
        &["kb", "pull", &plain, "--kb", s(&kb2), "--allow-unsigned"],
    );
    assert!(o.stdout.contains("UNSIGNED"), "{}", o.stdout);
    let base = sdkre::core::kb::KnowledgeBase::load(&kb2).unwrap();
    assert!(
        base.get("upright")
            .unwrap()
            .shared
            .as_ref()
            .unwrap()
            .unsigned
    );

    // Signed by a key nobody trusts.
    let stranger = d.path().join("stranger.toml");
    sd_ok(
        &cfg,
        &["key", "new", "--name", "stranger", "-o", s(&stranger)],
    );
    let theirs = format!("{repo}:stranger");
    sd_ok(
        &cfg,
        &[
            "kb",
            "push",
            &theirs,
            "--kb",
            s(&kb),
            "--unit",
            "upright",
            "--key",
            s(&stranger),
        ],
    );
    refused(
        &sd(&cfg, &["kb", "pull", &theirs, "--kb", s(&kb2)], &[]),
        "trust",
        "not trusted",
    );

    // A blob edited in the registry's storage.
    let good = format!("{repo}:good");
    let o = sd_ok(
        &cfg,
        &[
            "kb",
            "push",
            &good,
            "--kb",
            s(&kb),
            "--unit",
            "cart_vel_penalty",
            "--json",
        ],
    );
    let digest = serde_json::from_str::<serde_json::Value>(&o.stdout).unwrap()["digest"]
        .as_str()
        .unwrap()
        .to_string();
    let manifest = std::fs::read(reg.blob_file(&digest)).unwrap();
    let m: serde_json::Value = serde_json::from_slice(&manifest).unwrap();
    let layer = reg.blob_file(m["layers"][0]["digest"].as_str().unwrap());
    let mut bytes = std::fs::read(&layer).unwrap();
    let k = bytes.len() / 2;
    bytes[k] ^= 0x20;
    std::fs::write(&layer, &bytes).unwrap();
    refused(
        &sd(&cfg, &["kb", "pull", &good, "--kb", s(&kb2)], &[]),
        "trust",
        "do not match their digest",
    );
    bytes[k] ^= 0x20;
    std::fs::write(&layer, &bytes).unwrap();
    sd_ok(&cfg, &["kb", "pull", &good, "--kb", s(&kb2)]);

    // For another task: refused, and with --transfer refused because its fields are not there.
    let o = sd(
        &cfg,
        &[
            "kb",
            "pull",
            &good,
            "--kb",
            s(&kb2),
            "--task",
            "ball-balance",
        ],
        &[],
    );
    refused(&o, "layout", "is for task cart-pole, not ball-balance");
    let o = sd(
        &cfg,
        &[
            "kb",
            "pull",
            &good,
            "--kb",
            s(&kb2),
            "--task",
            "ball-balance",
            "--transfer",
        ],
        &[],
    );
    refused(&o, "layout", "does not compile for ball-balance");

    // A tag that does not exist, a registry that is down, one that never answers.
    refused(
        &sd(
            &cfg,
            &["kb", "pull", &format!("{repo}:nope"), "--kb", s(&kb2)],
            &[],
        ),
        "registry",
        "no tag `nope`",
    );
    let down = format!("127.0.0.1:{}/lab/units:good", free_port());
    refused(
        &sd(&cfg, &["kb", "pull", &down, "--kb", s(&kb2)], &[]),
        "registry",
        "cannot connect",
    );
    let silent = TcpListener::bind("127.0.0.1:0").unwrap();
    let silent_ref = format!("{}/lab/units:good", silent.local_addr().unwrap());
    let held = std::thread::spawn(move || {
        let conns: Vec<_> = silent.incoming().take(1).collect();
        std::thread::sleep(Duration::from_secs(6));
        drop(conns);
    });
    let t = Instant::now();
    let o = sd(
        &cfg,
        &["kb", "pull", &silent_ref, "--kb", s(&kb2)],
        &[("SDKRE_REGISTRY_TIMEOUT", "1")],
    );
    refused(&o, "registry", "no answer within 1 s");
    assert!(
        t.elapsed() < Duration::from_secs(30),
        "bounded: {:?}",
        t.elapsed()
    );
    held.join().unwrap();

    // A component that fails the sandbox's load checks (a `reward` component under a unit's
    // manifest, hashes right, signed by the trusted key) is refused before the knowledge base.
    let reward = crate::util::compiler()
        .compile(
            &crate::util::fixture("guests/human/cart_pole.rs"),
            &crate::util::target("cart-pole"),
        )
        .unwrap()
        .wasm;
    let vel_m: sdkre::share::Manifest = serde_json::from_slice(
        &std::fs::read(reg.blob_file(m["config"]["digest"].as_str().unwrap())).unwrap(),
    )
    .unwrap();
    let forged = sdkre::share::Manifest {
        // sdkre's content hashes are SHA-256 over length-prefixed parts.
        wasm_sha256: {
            use sha2::Digest as _;
            let mut h = sha2::Sha256::new();
            h.update((reward.len() as u64).to_le_bytes());
            h.update(&reward);
            hex::encode(h.finalize())
        },
        ..vel_m
    };
    let key = sdkre::share::registry::sign::Key::load(&cfg.join("key.toml")).unwrap();
    let bad = format!("{repo}:reward-as-unit");
    sdkre::share::registry::push(&bad, &forged, &reward, Some(&key), &Default::default()).unwrap();
    let kb3 = d.path().join("kb3.json");
    refused(
        &sd(&cfg, &["kb", "pull", &bad, "--kb", s(&kb3)], &[]),
        "load",
        "does not export the `unit` world",
    );
    assert!(!kb3.exists());
}

#[test]
#[ignore = "needs docker-registry (.ci/run installs it)"]
fn credentials_come_from_the_environment_or_a_docker_config() {
    let hash = Command::new("python3")
        .args([
            "-c",
            "import crypt; print(crypt.crypt('s3cret', crypt.mksalt(crypt.METHOD_BLOWFISH)))",
        ])
        .output()
        .unwrap();
    let hash = String::from_utf8(hash.stdout).unwrap();
    assert!(
        hash.starts_with("$2"),
        "bcrypt from python3's crypt: {hash}"
    );
    let reg = Registry::start(Some(&format!("lab:{}", hash.trim())));
    let (d, cfg, kb) = lab();
    let r = format!("{}/lab/units:upright", reg.addr);
    let push = [
        "kb",
        "push",
        r.as_str(),
        "--kb",
        s(&kb),
        "--unit",
        "upright",
    ];
    refused(&sd(&cfg, &push, &[]), "registry", "refused the credentials");
    let env = [
        ("SDKRE_REGISTRY_USER", "lab"),
        ("SDKRE_REGISTRY_PASSWORD", "s3cret"),
    ];
    let o = sd(&cfg, &push, &env);
    assert_eq!(o.code, 0, "{}", o.stderr);
    // A Docker-style config file's entry for the registry.
    use base64::Engine as _;
    let auth = base64::engine::general_purpose::STANDARD.encode("lab:s3cret");
    std::fs::create_dir_all(cfg.join("docker")).unwrap();
    std::fs::write(
        cfg.join("docker/config.json"),
        format!(
            "{{\"auths\": {{\"{}\": {{\"auth\": \"{auth}\"}}}}}}",
            reg.addr
        ),
    )
    .unwrap();
    let kb2 = d.path().join("kb2.json");
    sd_ok(&cfg, &["kb", "pull", &r, "--kb", s(&kb2)]);
}

#[test]
#[ignore = "needs docker-registry (.ci/run installs it)"]
fn evolve_seeds_its_knowledge_base_from_a_registry() {
    let reg = Registry::start(None);
    let (d, cfg, kb) = lab();
    let r = format!("{}/lab/units:upright", reg.addr);
    sd_ok(
        &cfg,
        &["kb", "push", &r, "--kb", s(&kb), "--unit", "upright"],
    );
    let out = d.path().join("run");
    let o = sd_ok(
        &cfg,
        &[
            "evolve",
            "--task",
            "cart-pole",
            "--iterations",
            "2",
            "--samples",
            "2",
            "--train-steps",
            "4096",
            "--k-unit",
            "8",
            "--kb-from",
            &r,
            "--out",
            s(&out),
        ],
    );
    assert!(o.stdout.contains("pulled unit `upright`"), "{}", o.stdout);
    let seed = sdkre::core::kb::KnowledgeBase::load(&out.join("kb_seed.json")).unwrap();
    let hash = seed.get("upright").unwrap().hash.clone();
    assert!(seed.get("upright").unwrap().shared.is_some());
    // The seed feeds the first prompt already.
    let prompt = std::fs::read_to_string(out.join("iter_01/prompt.json")).unwrap();
    let p: serde_json::Value = serde_json::from_str(&prompt).unwrap();
    assert!(
        p["used"]
            .as_array()
            .unwrap()
            .iter()
            .any(|h| h == hash.as_str()),
        "iteration 1's prompt uses the pulled unit:\n{prompt}"
    );
}

#[test]
#[ignore = "needs docker-registry (.ci/run installs it)"]
fn a_unit_moves_to_another_task_that_has_its_fields() {
    use sdkre::core::kb::{Finding, KnowledgeBase, Origin};
    use sdkre::core::score::{Tier, UnitScore};
    let reg = Registry::start(None);
    let d = tmp();
    let cfg = d.path().join("cfg");
    lab_key(&cfg);
    let kb = d.path().join("humanoid.json");
    let mut base = KnowledgeBase::default();
    let score = UnitScore {
        s1: 0.9,
        s2: 0.9,
        s3: 0.8,
        s4: 0.7,
        score: 0.85,
        tier: Tier::Core,
    };
    base.upsert(&Finding {
        name: "forward_speed",
        task: "humanoid",
        snippet: "fn forward_speed(o: &Obs) -> f32 {\n    o.lin_vel.x * o.heading_proj\n}\n",
        expr: "o.lin_vel.x * o.heading_proj",
        score: &score,
        origin: Origin {
            run: "humanoid-run".into(),
            iteration: 3,
            candidate: Some(1),
            at: 0,
        },
    });
    base.save(&kb).unwrap();
    let r = format!("{}/lab/humanoid:forward_speed", reg.addr);
    sd_ok(
        &cfg,
        &["kb", "push", &r, "--kb", s(&kb), "--unit", "forward_speed"],
    );
    let ant = d.path().join("ant.json");
    let o = sd_ok(
        &cfg,
        &[
            "kb",
            "pull",
            &r,
            "--kb",
            s(&ant),
            "--task",
            "ant",
            "--transfer",
            "--json",
        ],
    );
    let v: serde_json::Value = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(
        (v["task"].as_str(), v["transferred_from"].as_str()),
        (Some("ant"), Some("humanoid"))
    );
    let got = KnowledgeBase::load(&ant).unwrap();
    let rec = got.get("forward_speed").unwrap();
    assert_eq!(rec.task, "ant");
    assert_eq!(
        rec.shared.as_ref().unwrap().transferred_from.as_deref(),
        Some("humanoid")
    );
    assert_eq!(rec.mean.score, 0.85, "its scores come with it");
    // The recompiled component reads the ant's rows.
    let wasm = Path::new(v["component"].as_str().unwrap());
    let (plugin, _) =
        sdkre::share::open_unit(wasm, "ant", sandbox(), SandboxLimits::default()).unwrap();
    let rows = &rollout_rows("ant", 4, 3, 5)[2];
    let mut out = Vec::new();
    plugin.instance().compute(rows, 4, &mut out).unwrap();
    assert!(
        out.iter().all(|x| x.is_finite()) && out.iter().any(|x| *x != 0.0),
        "{out:?}"
    );
}

/// A certificate authority and a server certificate it signed for 127.0.0.1, by openssl.
fn lab_ca(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let sh = |args: &[&str]| {
        let o = Command::new("openssl")
            .args(args)
            .current_dir(dir)
            .output()
            .expect("openssl");
        assert!(
            o.status.success(),
            "openssl {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    sh(&[
        "req",
        "-x509",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "ca.key",
        "-out",
        "ca.crt",
        "-days",
        "2",
        "-subj",
        "/CN=sdkre test lab CA",
    ]);
    sh(&[
        "req",
        "-newkey",
        "rsa:2048",
        "-nodes",
        "-keyout",
        "server.key",
        "-out",
        "server.csr",
        "-subj",
        "/CN=127.0.0.1",
    ]);
    std::fs::write(
        dir.join("san.ext"),
        "subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\n",
    )
    .unwrap();
    sh(&[
        "x509",
        "-req",
        "-in",
        "server.csr",
        "-CA",
        "ca.crt",
        "-CAkey",
        "ca.key",
        "-CAcreateserial",
        "-out",
        "server.crt",
        "-days",
        "2",
        "-extfile",
        "san.ext",
    ]);
    (
        dir.join("ca.crt"),
        dir.join("server.crt"),
        dir.join("server.key"),
    )
}

#[test]
#[ignore = "needs docker-registry (.ci/run installs it)"]
fn a_registry_on_https_is_trusted_through_a_lab_certificate_authority() {
    let (d, cfg, kb) = lab();
    let (ca, cert, key) = lab_ca(d.path());
    let reg = Registry::start_with(None, Some((&cert, &key)));
    let r = format!("{}/lab/units:upright", reg.addr);
    let push = [
        "kb",
        "push",
        r.as_str(),
        "--kb",
        s(&kb),
        "--unit",
        "upright",
        "--tls",
    ];
    // The built-in roots do not know the lab's authority.
    refused(&sd(&cfg, &push, &[]), "registry", "certificate");
    let ca_env = [("SDKRE_REGISTRY_CA", ca.to_str().unwrap())];
    let o = sd(&cfg, &push, &ca_env);
    assert_eq!(o.code, 0, "{}", o.stderr);
    let kb2 = d.path().join("kb2.json");
    let pull = ["kb", "pull", r.as_str(), "--kb", s(&kb2), "--tls"];
    let o = sd(&cfg, &pull, &ca_env);
    assert_eq!(o.code, 0, "{}", o.stderr);
    // Plain HTTP to it fails, clearly.
    let o = sd(&cfg, &["kb", "pull", &r, "--kb", s(&kb2)], &[]);
    assert_eq!(o.code, 1);
    assert!(o.stderr.starts_with("error[registry]:"), "{}", o.stderr);
}
