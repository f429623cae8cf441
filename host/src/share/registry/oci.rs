//! Pushing, pulling and listing units with oci-client, each operation bounded in time.

use std::collections::BTreeMap;
use std::future::Future;

use oci_client::client::{Certificate, CertificateEncoding, ClientConfig, ClientProtocol};
use oci_client::errors::{OciDistributionError, OciErrorCode};
use oci_client::manifest::{OCI_IMAGE_MEDIA_TYPE, OciDescriptor, OciImageManifest};
use oci_client::secrets::RegistryAuth;
use oci_client::{Client, Reference};

use super::sign::{Key, Payload, SIGNATURE_TYPE, Trust};
use super::{
    Remote, SIGNATURE_MEDIA_TYPE, ShareError, UNIT_CONFIG_MEDIA_TYPE, WASM_MEDIA_TYPE, auth,
    is_loopback,
};
use crate::share::Manifest;

const EMPTY_MEDIA_TYPE: &str = "application/vnd.oci.empty.v1+json";
const ANN_SIGNATURE: &str = "dev.sdkre.signature";
const ANN_PUBLIC_KEY: &str = "dev.sdkre.public-key";

/// What a push left in the registry.
#[derive(Clone, Debug)]
pub struct Pushed {
    /// The reference pushed to.
    pub reference: String,
    /// The unit's manifest digest (`sha256:…`): pull by `REPO@DIGEST` to pin it.
    pub digest: String,
    /// The signature's tag, when signed.
    pub signature_tag: Option<String>,
}

/// A unit pulled and checked.
#[derive(Clone, Debug)]
pub struct Pulled {
    /// The sdkre manifest (hashes checked against the component and the snippet).
    pub manifest: Manifest,
    /// The component bytes.
    pub wasm: Vec<u8>,
    /// The reference pulled.
    pub reference: String,
    /// The manifest digest.
    pub digest: String,
    /// The trusted signer's name; `None` when unsigned (only with `allow_unsigned`).
    pub signer: Option<String>,
}

/// One tag of a repository, as `kb list REPO` shows it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TagInfo {
    /// The tag.
    pub tag: String,
    /// The manifest digest.
    pub digest: String,
    /// Unit name, task and mean score from the manifest's annotations.
    pub name: Option<String>,
    /// Task identifier.
    pub task: Option<String>,
    /// Mean score S.
    pub score: Option<f64>,
    /// Whether a signature sits beside it.
    pub signed: bool,
}

struct Conn {
    client: Client,
    auth: RegistryAuth,
    remote: Remote,
    registry: String,
    rt: tokio::runtime::Runtime,
}

impl Conn {
    fn new(r: &Reference, remote: &Remote) -> Result<Conn, ShareError> {
        let registry = r.resolve_registry().to_string();
        let protocol = if remote.plain_http || (is_loopback(&registry) && !remote.tls) {
            ClientProtocol::Http
        } else {
            ClientProtocol::Https
        };
        let mut extra_root_certificates = Vec::new();
        if let Some(ca) = &remote.ca_file {
            let data = std::fs::read(ca).map_err(|e| {
                ShareError::Input(format!("SDKRE_REGISTRY_CA {}: {e}", ca.display()))
            })?;
            extra_root_certificates.push(Certificate {
                encoding: CertificateEncoding::Pem,
                data,
            });
        }
        let client = Client::new(ClientConfig {
            protocol,
            extra_root_certificates,
            connect_timeout: Some(remote.timeout),
            read_timeout: Some(remote.timeout),
            user_agent: concat!("sdkre/", env!("CARGO_PKG_VERSION")),
            ..Default::default()
        });
        let (auth, _) = auth::for_registry(&registry)?;
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| ShareError::Io(format!("cannot start the network runtime: {e}")))?;
        Ok(Conn {
            client,
            auth,
            remote: remote.clone(),
            registry,
            rt,
        })
    }

    /// Runs one registry operation under the overall bound: the registry's own answer, or a
    /// refusal when the bound passed.
    fn attempt<T>(
        &self,
        what: &str,
        f: impl Future<Output = Result<T, OciDistributionError>>,
    ) -> Result<Result<T, OciDistributionError>, ShareError> {
        let bound = self.remote.timeout * 8;
        let out = self.rt.block_on(async {
            self.client
                .store_auth_if_needed(&self.registry, &self.auth)
                .await;
            tokio::time::timeout(bound, f).await
        });
        out.map_err(|_| {
            ShareError::Registry(format!(
                "{what}: {} did not finish within {:.0} s",
                self.registry,
                bound.as_secs_f64()
            ))
        })
    }

    /// [`Conn::attempt`] with the registry's refusals categorised.
    fn run<T>(
        &self,
        what: &str,
        f: impl Future<Output = Result<T, OciDistributionError>>,
    ) -> Result<T, ShareError> {
        self.attempt(what, f)?.map_err(|e| self.error(what, e))
    }

    fn error(&self, what: &str, e: OciDistributionError) -> ShareError {
        let reg = &self.registry;
        match &e {
            OciDistributionError::DigestError(d) => ShareError::Trust(format!(
                "{what}: the registry's bytes do not match their digest ({d}): the unit was changed in {reg}'s storage or on the way"
            )),
            e if not_found(e) => ShareError::Registry(format!("{what}: not found in {reg}")),
            OciDistributionError::UnauthorizedError { .. }
            | OciDistributionError::ServerError {
                code: 401 | 403, ..
            }
            | OciDistributionError::AuthenticationFailure(_) => ShareError::Registry(format!(
                "{what}: {reg} refused the credentials ({}); set SDKRE_REGISTRY_TOKEN, or SDKRE_REGISTRY_USER and SDKRE_REGISTRY_PASSWORD, or log in in a Docker config file",
                short(&e)
            )),
            OciDistributionError::RequestError(r) => {
                let why = if r.is_timeout() {
                    format!(
                        "no answer within {:.0} s",
                        self.remote.timeout.as_secs_f64()
                    )
                } else if r.is_connect() {
                    format!("cannot connect ({})", chain(r))
                } else {
                    chain(r)
                };
                ShareError::Registry(format!("{what}: registry {reg}: {why}"))
            }
            _ => ShareError::Registry(format!("{what}: registry {reg}: {e}")),
        }
    }

    /// Pushes blobs and a manifest; the manifest's digest.
    fn push_manifest(
        &self,
        r: &Reference,
        manifest: &OciImageManifest,
        blobs: &[&[u8]],
    ) -> Result<String, ShareError> {
        let what = format!("pushing {}", r.whole());
        for b in blobs {
            let digest = sha256(b);
            self.run(&what, self.client.push_blob(r, b, &digest))?;
        }
        let body = serde_json::to_vec(manifest).expect("json");
        let digest = sha256(&body);
        let ct = reqwest::header::HeaderValue::from_static(OCI_IMAGE_MEDIA_TYPE);
        self.run(&what, self.client.push_manifest_raw(r, body, ct))?;
        Ok(digest)
    }

    /// A manifest's bytes, checked against their digest; `None` when the tag does not exist.
    fn manifest(&self, r: &Reference) -> Result<Option<(OciImageManifest, String)>, ShareError> {
        let what = format!("pulling {}", r.whole());
        let got = self.attempt(
            &what,
            self.client
                .pull_manifest_raw(r, &self.auth, &[OCI_IMAGE_MEDIA_TYPE]),
        )?;
        let (body, _) = match got {
            Ok(x) => x,
            Err(e) if not_found(&e) => return Ok(None),
            Err(e) => return Err(self.error(&what, e)),
        };
        let digest = sha256(&body);
        if let Some(want) = r.digest()
            && want != digest
        {
            return Err(ShareError::Trust(format!(
                "{what}: the registry sent a manifest of digest {digest}, not the {want} asked for"
            )));
        }
        let m: OciImageManifest = serde_json::from_slice(&body)
            .map_err(|e| ShareError::Registry(format!("{what}: not an OCI image manifest: {e}")))?;
        Ok(Some((m, digest)))
    }

    fn blob(&self, r: &Reference, d: &OciDescriptor) -> Result<Vec<u8>, ShareError> {
        let mut out = Vec::new();
        let what = format!("pulling {} blob {}", r.whole(), d.digest);
        self.run(&what, self.client.pull_blob(r, d, &mut out))?;
        Ok(out)
    }
}

/// An error's first line, without the registry's JSON envelope.
fn short(e: &OciDistributionError) -> String {
    match e {
        OciDistributionError::ServerError { code, .. } => format!("HTTP {code}"),
        other => other.to_string().lines().next().unwrap_or("").to_string(),
    }
}

/// Whether the registry said it has no such manifest or repository.
fn not_found(e: &OciDistributionError) -> bool {
    match e {
        OciDistributionError::RegistryError { envelope, .. } => envelope.errors.iter().any(|x| {
            matches!(
                x.code,
                OciErrorCode::ManifestUnknown | OciErrorCode::NameUnknown
            )
        }),
        OciDistributionError::ServerError { code: 404, .. }
        | OciDistributionError::ImageManifestNotFoundError(_) => true,
        _ => false,
    }
}

fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.contains(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// An OCI digest: plain SHA-256 of the bytes.
fn sha256(b: &[u8]) -> String {
    use sha2::Digest as _;
    format!("sha256:{}", hex::encode(sha2::Sha256::digest(b)))
}

fn descriptor(
    media_type: &str,
    data: &[u8],
    ann: Option<BTreeMap<String, String>>,
) -> OciDescriptor {
    OciDescriptor {
        media_type: media_type.into(),
        digest: sha256(data),
        size: data.len() as i64,
        annotations: ann,
        ..Default::default()
    }
}

fn signature_ref(r: &Reference, digest: &str) -> Reference {
    Reference::with_tag(
        r.registry().into(),
        r.repository().into(),
        format!("{}.sig", digest.replace(':', "-")),
    )
}

/// Pushes a unit (its manifest and component) to `reference`, signed by `key` when given.
pub fn push(
    reference: &str,
    m: &Manifest,
    wasm: &[u8],
    key: Option<&Key>,
    remote: &Remote,
) -> Result<Pushed, ShareError> {
    let r = super::parse_reference(reference)?;
    if r.tag().is_none() || r.digest().is_some() {
        return Err(ShareError::Input(format!(
            "push to a tag (REGISTRY/REPO:TAG), not `{reference}`"
        )));
    }
    let conn = Conn::new(&r, remote)?;
    let config = serde_json::to_vec_pretty(m).expect("json");
    let mut layer_ann = BTreeMap::new();
    layer_ann.insert(
        "org.opencontainers.image.title".to_string(),
        format!("{}.wasm", m.name),
    );
    let mut ann = BTreeMap::new();
    for (k, v) in [
        ("org.opencontainers.image.title", m.name.clone()),
        (
            "org.opencontainers.image.version",
            m.content_hash[..12].to_string(),
        ),
        (
            "org.opencontainers.image.description",
            format!("sdkre reward unit `{}` for {}", m.name, m.task),
        ),
        ("dev.sdkre.unit.name", m.name.clone()),
        ("dev.sdkre.unit.task", m.task.clone()),
        ("dev.sdkre.unit.layout", m.layout_hash.clone()),
        ("dev.sdkre.unit.world", super::UNIT_WORLD.to_string()),
        ("dev.sdkre.unit.score", format!("{:.4}", m.scores.score)),
        ("dev.sdkre.version", m.sdkre_version.clone()),
    ] {
        ann.insert(k.to_string(), v);
    }
    let manifest = OciImageManifest {
        media_type: Some(OCI_IMAGE_MEDIA_TYPE.into()),
        config: descriptor(UNIT_CONFIG_MEDIA_TYPE, &config, None),
        layers: vec![descriptor(WASM_MEDIA_TYPE, wasm, Some(layer_ann))],
        annotations: Some(ann),
        ..Default::default()
    };
    let digest = conn.push_manifest(&r, &manifest, &[wasm, &config])?;
    let signature_tag = match key {
        None => None,
        Some(k) => {
            let payload = Payload::new(&digest, &k.name).bytes();
            let mut sig_ann = BTreeMap::new();
            sig_ann.insert(ANN_SIGNATURE.to_string(), k.sign(&payload));
            sig_ann.insert(ANN_PUBLIC_KEY.to_string(), k.public().public);
            let empty = b"{}";
            let sm = OciImageManifest {
                media_type: Some(OCI_IMAGE_MEDIA_TYPE.into()),
                config: descriptor(EMPTY_MEDIA_TYPE, empty, None),
                layers: vec![descriptor(SIGNATURE_MEDIA_TYPE, &payload, Some(sig_ann))],
                ..Default::default()
            };
            let sr = signature_ref(&r, &digest);
            conn.push_manifest(&sr, &sm, &[&payload, empty])?;
            sr.tag().map(str::to_string)
        }
    };
    Ok(Pushed {
        reference: r.whole(),
        digest,
        signature_tag,
    })
}

/// The signer of a manifest digest: `Ok(None)` when there is no signature.
fn signer(
    conn: &Conn,
    r: &Reference,
    digest: &str,
    trust: &Trust,
) -> Result<Option<String>, ShareError> {
    let sr = signature_ref(r, digest);
    let Some((sm, _)) = conn.manifest(&sr)? else {
        return Ok(None);
    };
    let bad = |why: &str| ShareError::Trust(format!("{}: the signature {why}", sr.whole()));
    let [layer] = sm.layers.as_slice() else {
        return Err(bad("is not one layer"));
    };
    if layer.media_type != SIGNATURE_MEDIA_TYPE {
        return Err(bad(&format!("layer is `{}`", layer.media_type)));
    }
    let ann = layer.annotations.clone().unwrap_or_default();
    let (Some(sig), Some(public)) = (ann.get(ANN_SIGNATURE), ann.get(ANN_PUBLIC_KEY)) else {
        return Err(bad("carries no signature or key"));
    };
    let payload = conn.blob(&sr, layer)?;
    let name = trust.verify(&payload, public, sig)?.to_string();
    let p: Payload = serde_json::from_slice(&payload).map_err(|_| bad("payload is not sdkre's"))?;
    if p.kind != SIGNATURE_TYPE || p.digest != digest {
        return Err(bad(&format!(
            "is for {}, not for this unit's manifest {digest}",
            p.digest
        )));
    }
    Ok(Some(name))
}

/// Pulls a unit, checking digests, the signature against `trust`, and the manifest's hashes.
pub fn pull(
    reference: &str,
    trust: &Trust,
    allow_unsigned: bool,
    remote: &Remote,
) -> Result<Pulled, ShareError> {
    let r = super::parse_reference(reference)?;
    let conn = Conn::new(&r, remote)?;
    let Some((m, digest)) = conn.manifest(&r)? else {
        let what = r
            .tag()
            .map_or(format!("digest {}", r.digest().unwrap_or("?")), |t| {
                format!("tag `{t}`")
            });
        return Err(ShareError::Registry(format!(
            "no {what} in {}/{} (`sdkre kb list {}/{}` shows what is there)",
            r.registry(),
            r.repository(),
            r.registry(),
            r.repository()
        )));
    };
    if m.config.media_type != UNIT_CONFIG_MEDIA_TYPE {
        return Err(ShareError::Unit(crate::share::refuse(
            std::path::Path::new(reference),
            format!("not an sdkre unit (config `{}`)", m.config.media_type),
        )));
    }
    super::check_world(m.annotations.as_ref(), reference)?;
    let [layer] = m.layers.as_slice() else {
        return Err(ShareError::Unit(crate::share::refuse(
            std::path::Path::new(reference),
            format!("a unit has one layer, this has {}", m.layers.len()),
        )));
    };
    let signer = signer(&conn, &r, &digest, trust)?;
    if signer.is_none() && !allow_unsigned {
        return Err(ShareError::Trust(format!(
            "{reference} is not signed (no {} beside it); pull it with --allow-unsigned to take it anyway, marked unsigned",
            signature_ref(&r, &digest).tag().unwrap_or_default()
        )));
    }
    let config = conn.blob(&r, &m.config)?;
    let wasm = conn.blob(&r, layer)?;
    let manifest: Manifest = serde_json::from_slice(&config).map_err(|e| {
        ShareError::Unit(crate::share::refuse(
            std::path::Path::new(reference),
            format!("its config is not a unit manifest: {e}"),
        ))
    })?;
    crate::share::check_manifest(&manifest, &wasm, std::path::Path::new(reference))?;
    Ok(Pulled {
        manifest,
        wasm,
        reference: r.whole(),
        digest,
        signer,
    })
}

/// The unit tags of a repository (signature tags left out), with what their manifests say.
pub fn tags(repository: &str, remote: &Remote) -> Result<Vec<TagInfo>, ShareError> {
    let r = super::parse_repository(repository)?;
    let conn = Conn::new(&r, remote)?;
    let what = format!("listing {}/{}", r.registry(), r.repository());
    let list = conn.run(&what, conn.client.list_tags(&r, &conn.auth, None, None))?;
    let all: std::collections::BTreeSet<String> = list.tags.into_iter().collect();
    let mut out = Vec::new();
    for t in all.iter().filter(|t| !t.ends_with(".sig")) {
        let tr = Reference::with_tag(r.registry().into(), r.repository().into(), t.clone());
        let Some((m, digest)) = conn.manifest(&tr)? else {
            continue;
        };
        let ann = m.annotations.unwrap_or_default();
        let signed = all.contains(signature_ref(&tr, &digest).tag().unwrap_or_default());
        out.push(TagInfo {
            tag: t.clone(),
            name: ann.get("dev.sdkre.unit.name").cloned(),
            task: ann.get("dev.sdkre.unit.task").cloned(),
            score: ann.get("dev.sdkre.unit.score").and_then(|s| s.parse().ok()),
            digest,
            signed,
        });
    }
    Ok(out)
}
