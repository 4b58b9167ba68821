//! `armprior secure init`: everything a deployment needs to run with mutual TLS, passwords and
//! least-privilege access control, from one command, with Zenoh's own mechanisms:
//!
//! - a CA (`ca.pem`) and one certificate and private key per role (`<role>.pem`,
//!   `<role>.key`, common name = the role; the router's names the `hosts` it is reached by);
//! - a user/password dictionary (`users.txt`, one random password per role);
//! - the Ed25519 key the learner signs weights with (`weights.key`) and its public half
//!   (`weights.pub`, also written into the actors' and evaluators' configs);
//! - `router.json5`: mTLS required, usrpwd against the dictionary, multicast and gossip
//!   scouting off, and an access-control list ([`acl`]) that denies by default;
//! - `<role>.json5`: a client config per role, with its certificate, key and password (with
//!   `mount`, also `watch.local.json5` and `operator.local.json5` with the host's paths, for
//!   the roles run from outside the containers).
//!
//! Private keys, the dictionary and the role configs (they hold passwords) are 0600. Paths in
//! the configs are absolute, or under `mount` (a container's secrets folder) when given.
//! Endpoints are not in the files: they stay command-line choices (`--listen tls/0.0.0.0:7447`,
//! `--connect tls/router:7447`).

use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{json, Value};

use crate::keys::{Keys, Write};
use crate::trust::{Signer, CREDENTIALS_VERSION};
use crate::{Error, Result};

/// Every role `secure init` can make credentials for (the router is always made).
pub const ROLES: [&str; 6] = [
    "learner",
    "planner",
    "actor",
    "evaluator",
    "watch",
    "operator",
];
/// The names a router is reached by, by default: its compose service name and loopback.
pub const DEFAULT_HOSTS: [&str; 3] = ["router", "localhost", "127.0.0.1"];

/// What `secure init` makes.
#[derive(Debug, Clone)]
pub struct InitOptions {
    /// Client roles to make credentials for (a subset of [`ROLES`]).
    pub roles: Vec<String>,
    /// Runs to scope the credentials to: each gets its own folder of role credentials and
    /// its own signing key, good for that run's keys alone. Empty: one unscoped set, good
    /// for every run (docs/distributed.md says what that allows).
    pub runs: Vec<String>,
    /// DNS names and IP addresses in the router's certificate.
    pub hosts: Vec<String>,
    /// Write paths as `mount/<file>` (where a container sees the files) instead of absolute
    /// paths into the output folder.
    pub mount: Option<PathBuf>,
    /// Days the certificates stay valid.
    pub days: u32,
    /// Replace what the folder holds: the new set is written into a temporary folder beside
    /// it and swapped in whole, so a failure leaves the old set as it was.
    pub force: bool,
    /// A fault hook for tests: fail after writing this many files (a part-way failure that
    /// permissions cannot make when the tests run as root).
    #[doc(hidden)]
    pub fail_after: Option<usize>,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            roles: ROLES.iter().map(|r| r.to_string()).collect(),
            runs: Vec::new(),
            hosts: DEFAULT_HOSTS.iter().map(|h| h.to_string()).collect(),
            mount: None,
            days: 365,
            force: false,
            fail_after: None,
        }
    }
}

/// One client identity: a role, for one run or (unscoped) for every run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Subject {
    pub role: String,
    pub run: Option<String>,
}

impl Subject {
    /// Its name in the certificate's common name, the password dictionary and the ACL:
    /// `learner`, or `learner.exp1` for run `exp1` (a role has no dot, so the first one
    /// splits them).
    pub fn name(&self) -> String {
        match &self.run {
            None => self.role.clone(),
            Some(run) => format!("{}.{run}", self.role),
        }
    }

    /// The keys it may touch: its run's, or every run's.
    fn keys(&self) -> Keys {
        match &self.run {
            Some(run) => Keys::new(run).expect("run names are checked before the ACL is built"),
            None => Keys::every_run(),
        }
    }

    /// The folder of its files, relative to the credentials folder.
    fn folder(&self) -> PathBuf {
        self.run.as_deref().map(PathBuf::from).unwrap_or_default()
    }
}

/// The access-control list the router enforces: deny by default; each subject may
/// subscribe, query and receive under its run's keys (every run's, unscoped), and may put,
/// declare queryables and liveliness tokens only where its role's job needs it, under its
/// run's keys: what [`Keys::writes`] lists for its role, the one source of who writes what.
/// It holds only where every process is a client of a router that enforces it: two peers
/// that connect to each other directly, or a router without this config, check nothing.
pub fn acl(subjects: &[Subject]) -> Value {
    let mut rules = Vec::new();
    let mut policies = Vec::new();
    for subject in subjects {
        let name = subject.name();
        let keys = subject.keys();
        let mut grant = |id: String, flow: &str, messages: &[&str], key_exprs: Vec<String>| {
            rules.push(json!({
                "id": id,
                "permission": "allow",
                "flows": [flow],
                "messages": messages,
                "key_exprs": key_exprs,
            }));
            policies
                .push(json!({ "id": format!("{id} (policy)"), "rules": [id], "subjects": [name] }));
        };
        // `**` does not match Zenoh's verbatim chunks (`@adv`, under which zenoh-ext keeps
        // the weights' late-joiner cache and publisher detection), so those are named too.
        let read = vec![keys.all(), keys.weights_cache()];
        grant(
            format!("{name} subscribes"),
            "ingress",
            &[
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "liveliness_query",
                "query",
            ],
            read.clone(),
        );
        grant(
            format!("{name} receives"),
            "egress",
            &[
                "put",
                "delete",
                "query",
                "reply",
                "declare_subscriber",
                "declare_queryable",
                "liveliness_token",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            read,
        );
        for (write, key_exprs) in keys.writes(&subject.role) {
            let (what, messages): (&str, &[&str]) = match write {
                Write::Put => ("puts", &["put"][..]),
                Write::PutAndDelete => ("puts", &["put", "delete"][..]),
                Write::Answer => ("answers", &["declare_queryable", "reply"][..]),
                Write::Alive => ("is alive", &["liveliness_token"][..]),
            };
            grant(format!("{name} {what}"), "ingress", messages, key_exprs);
        }
    }
    let subjects: Vec<Value> = subjects
        .iter()
        .map(|s| {
            let name = s.name();
            json!({ "id": name, "cert_common_names": [name], "usernames": [name] })
        })
        .collect();
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Writes the CA, certificates, keys, dictionary and configs into `dir` (created 0700 if
/// need be); returns the files written. `dir` must be new, empty, or (with `force`) a
/// folder of the caller's own, whose contents are then replaced whole.
pub fn init(dir: &Path, options: &InitOptions) -> Result<Vec<PathBuf>> {
    for role in &options.roles {
        if !ROLES.contains(&role.as_str()) {
            return Err(Error::Invalid(format!(
                "role {role:?}: secure init makes credentials for {}",
                ROLES.join(", ")
            )));
        }
    }
    for (i, run) in options.runs.iter().enumerate() {
        crate::keys::chunk("--run", run)?;
        if options.runs[..i].contains(run) {
            return Err(Error::Invalid(format!("--run {run:?} is named twice")));
        }
    }
    if options.hosts.is_empty() {
        return Err(Error::Invalid(
            "--hosts: name at least one host the router is reached by".into(),
        ));
    }
    if options.days == 0 {
        return Err(Error::Invalid("--days: at least 1".into()));
    }
    let target = Target::prepare(dir, options.force)?;
    let mut out = Files {
        dir: target.write_dir().to_owned(),
        final_dir: target.dir.clone(),
        written: Vec::new(),
        fail_after: options.fail_after,
    };
    match write_set(&mut out, options) {
        Ok(()) => {
            target.commit()?;
            Ok(out.written)
        }
        Err(e) => {
            target.abandon();
            Err(e)
        }
    }
}

/// Where a set is written: straight into a new or empty folder, or (with `--force` over a
/// folder that holds files) into a fresh temporary folder beside it that is swapped in once
/// the whole set is there.
struct Target {
    /// The credentials folder, absolute.
    dir: PathBuf,
    /// The temporary folder, when the set replaces one.
    staging: Option<PathBuf>,
}

impl Target {
    fn prepare(dir: &Path, force: bool) -> Result<Self> {
        let meta = match std::fs::symlink_metadata(dir) {
            Ok(meta) => meta,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
                    std::fs::create_dir_all(parent).map_err(file_error(parent))?;
                }
                private_dir(dir)?;
                let dir = dir.canonicalize().map_err(file_error(dir))?;
                return Ok(Self { dir, staging: None });
            }
            Err(e) => return Err(file_error(dir)(e)),
        };
        let refuse = |why: String| Err(Error::Invalid(format!("{}: {why}", dir.display())));
        if meta.file_type().is_symlink() {
            return refuse(
                "is a symbolic link: secure init writes only into a folder it can check; \
                 name the folder itself"
                    .into(),
            );
        }
        if !meta.is_dir() {
            return refuse("is not a folder".into());
        }
        use std::os::unix::fs::MetadataExt as _;
        // SAFETY: geteuid has no preconditions and cannot fail.
        let me = unsafe { libc::geteuid() };
        if meta.uid() != me {
            return refuse(format!(
                "is owned by user {}, not by you ({me}): secure init writes secrets only into a \
                 folder of your own; name a new one",
                meta.uid()
            ));
        }
        let dir = dir.canonicalize().map_err(file_error(dir))?;
        let mut entries: Vec<String> = std::fs::read_dir(&dir)
            .map_err(file_error(&dir))?
            .filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
            .collect();
        entries.sort();
        if entries.is_empty() {
            set_private(&dir)?;
            return Ok(Self { dir, staging: None });
        }
        if !force {
            let why = if entries.iter().any(|e| e == "router.json5") {
                "already holds credentials (router.json5): pass --force to replace them all \
                 (every role then needs its new files)"
                    .to_owned()
            } else {
                let shown: Vec<&str> = entries.iter().take(5).map(String::as_str).collect();
                format!(
                    "holds files secure init did not make ({}{}): name a new or empty folder, \
                     or pass --force to replace everything in it with a new set",
                    shown.join(", "),
                    if entries.len() > 5 { ", ..." } else { "" }
                )
            };
            return refuse(why);
        }
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let parent = dir.parent().unwrap_or(Path::new("/"));
        let staging = parent.join(format!(
            ".{name}.secure-init-{}-{}",
            std::process::id(),
            &random_password()?[..8]
        ));
        private_dir(&staging)?;
        Ok(Self {
            dir,
            staging: Some(staging),
        })
    }

    fn write_dir(&self) -> &Path {
        self.staging.as_deref().unwrap_or(&self.dir)
    }

    /// Swaps the staged set in (one atomic exchange of the two folders where the kernel has
    /// it) and removes the old set.
    fn commit(self) -> Result<()> {
        let Some(staging) = &self.staging else {
            return Ok(());
        };
        swap(staging, &self.dir)?;
        // `staging` now holds the old set.
        if let Err(e) = std::fs::remove_dir_all(staging) {
            tracing::warn!(
                "removing the replaced credentials {}: {e}",
                staging.display()
            );
        }
        Ok(())
    }

    /// Removes what a failed run wrote: the staged set, or everything in the folder (it was
    /// new or empty, and 0700 since, so all of it is this run's).
    fn abandon(self) {
        let removed = match &self.staging {
            Some(staging) => std::fs::remove_dir_all(staging),
            None => std::fs::read_dir(&self.dir).and_then(|entries| {
                entries.flatten().try_for_each(|entry| {
                    let path = entry.path();
                    if entry.file_type()?.is_dir() {
                        std::fs::remove_dir_all(path)
                    } else {
                        std::fs::remove_file(path)
                    }
                })
            }),
        };
        if let Err(e) = removed {
            tracing::warn!(
                "removing the unfinished set in {}: {e}",
                self.write_dir().display()
            );
        }
    }
}

/// Exchanges the folders `a` and `b`: atomically with `renameat2(RENAME_EXCHANGE)`, else
/// (a file system without it) with two renames, undoing the first if the second fails.
fn swap(a: &Path, b: &Path) -> Result<()> {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        use std::os::unix::ffi::OsStrExt as _;
        let c = |p: &Path| {
            std::ffi::CString::new(p.as_os_str().as_bytes())
                .map_err(|_| Error::Invalid(format!("{}: a path with a NUL byte", p.display())))
        };
        let (ca, cb) = (c(a)?, c(b)?);
        // SAFETY: two valid NUL-terminated paths; renameat2 reads them and nothing else.
        let rc = unsafe {
            libc::renameat2(
                libc::AT_FDCWD,
                ca.as_ptr(),
                libc::AT_FDCWD,
                cb.as_ptr(),
                libc::RENAME_EXCHANGE,
            )
        };
        if rc == 0 {
            return Ok(());
        }
        let e = std::io::Error::last_os_error();
        if !matches!(e.raw_os_error(), Some(libc::EINVAL) | Some(libc::ENOSYS)) {
            return Err(file_error(b)(e));
        }
    }
    let aside = a.with_extension("old");
    std::fs::rename(b, &aside).map_err(file_error(b))?;
    if let Err(e) = std::fs::rename(a, b) {
        let _ = std::fs::rename(&aside, b);
        return Err(file_error(b)(e));
    }
    std::fs::rename(&aside, a).map_err(file_error(a))
}

/// Makes folder `dir` (its parent exists) 0700, whatever the umask.
fn private_dir(dir: &Path) -> Result<()> {
    use std::os::unix::fs::DirBuilderExt as _;
    std::fs::DirBuilder::new()
        .mode(0o700)
        .create(dir)
        .map_err(file_error(dir))?;
    set_private(dir)
}

fn set_private(dir: &Path) -> Result<()> {
    use std::os::unix::fs::PermissionsExt as _;
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)).map_err(file_error(dir))
}

/// The whole set, into `out`, in this order (the fault hook counts files): the CA, the
/// router's and every subject's certificate and key, the password dictionary, each scope's
/// signing key, the router's config, and every subject's config.
fn write_set(out: &mut Files, options: &InitOptions) -> Result<()> {
    let scopes = scopes(options);
    let subjects = subjects(options, &scopes);
    for run in scopes.iter().flatten() {
        out.folder(run)?;
    }
    let ca = Authority::create(out, options.days)?;
    ca.issue(
        out,
        Path::new("router"),
        "router",
        options.hosts.clone(),
        ExtendedKeyUsagePurpose::ServerAuth,
    )?;
    for subject in &subjects {
        ca.issue(
            out,
            &subject.folder().join(&subject.role),
            &subject.name(),
            Vec::new(),
            ExtendedKeyUsagePurpose::ClientAuth,
        )?;
    }
    let passwords = write_passwords(out, &subjects)?;
    let public_keys = write_signing_keys(out, &scopes)?;
    let paths = Paths {
        final_dir: out.final_dir.clone(),
        mount: options.mount.clone(),
    };
    let router = router_config(&paths, &subjects);
    out.write(
        "router.json5",
        config_text("router", "armprior router --zenoh-config", &router),
        false,
    )?;
    for (subject, password) in subjects.iter().zip(&passwords) {
        let scope = scopes.iter().position(|s| *s == subject.run).unwrap_or(0);
        let client = Client {
            subject,
            password,
            public_key: &public_keys[scope],
        };
        client.write(out, &paths)?;
    }
    Ok(())
}

/// The runs the credentials are scoped to, or one unscoped set (`None`).
fn scopes(options: &InitOptions) -> Vec<Option<String>> {
    if options.runs.is_empty() {
        vec![None]
    } else {
        options.runs.iter().cloned().map(Some).collect()
    }
}

/// Every role of every scope.
fn subjects(options: &InitOptions, scopes: &[Option<String>]) -> Vec<Subject> {
    scopes
        .iter()
        .flat_map(|run| {
            options.roles.iter().map(|role| Subject {
                role: role.clone(),
                run: run.clone(),
            })
        })
        .collect()
}

/// The deployment's certificate authority, for as long as `secure init` runs: its key is not
/// kept (rerun `secure init --force` to rotate everything).
struct Authority {
    issuer: Issuer<'static, KeyPair>,
    not_before: time::OffsetDateTime,
    not_after: time::OffsetDateTime,
}

fn rcgen_error(e: rcgen::Error) -> Error {
    Error::Invalid(format!("making certificates: {e}"))
}

impl Authority {
    /// A new CA valid for `days` (from an hour ago, against clock skew), its certificate
    /// written to `ca.pem`.
    fn create(out: &mut Files, days: u32) -> Result<Self> {
        let not_before = time::OffsetDateTime::now_utc() - time::Duration::hours(1);
        let not_after = not_before + time::Duration::days(i64::from(days));
        let mut ca = CertificateParams::new(Vec::<String>::new()).map_err(rcgen_error)?;
        ca.distinguished_name
            .push(DnType::CommonName, "armprior deployment CA");
        ca.is_ca = IsCa::Ca(BasicConstraints::Constrained(0));
        ca.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        ca.not_before = not_before;
        ca.not_after = not_after;
        let ca_key = KeyPair::generate().map_err(rcgen_error)?;
        out.write(
            "ca.pem",
            ca.self_signed(&ca_key).map_err(rcgen_error)?.pem(),
            false,
        )?;
        Ok(Self {
            issuer: Issuer::new(ca, ca_key),
            not_before,
            not_after,
        })
    }

    /// A certificate for `name` (its common name) and its key, as `<file>.pem` and
    /// `<file>.key`.
    fn issue(
        &self,
        out: &mut Files,
        file: &Path,
        name: &str,
        sans: Vec<String>,
        usage: ExtendedKeyUsagePurpose,
    ) -> Result<()> {
        let mut params = CertificateParams::new(sans).map_err(rcgen_error)?;
        params.distinguished_name.push(DnType::CommonName, name);
        params.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        params.extended_key_usages = vec![usage];
        params.use_authority_key_identifier_extension = true;
        params.not_before = self.not_before;
        params.not_after = self.not_after;
        let key = KeyPair::generate().map_err(rcgen_error)?;
        let cert = params.signed_by(&key, &self.issuer).map_err(rcgen_error)?;
        let stem = file.display().to_string();
        out.write(&format!("{stem}.pem"), cert.pem(), false)?;
        out.write(&format!("{stem}.key"), key.serialize_pem(), true)
    }
}

/// One random password per subject, in `users.txt` (the router's dictionary).
fn write_passwords(out: &mut Files, subjects: &[Subject]) -> Result<Vec<String>> {
    let passwords: Vec<String> = subjects
        .iter()
        .map(|_| random_password())
        .collect::<Result<_>>()?;
    let dictionary: String = subjects
        .iter()
        .zip(&passwords)
        .map(|(s, p)| format!("{}:{p}\n", s.name()))
        .collect();
    out.write("users.txt", dictionary, true)?;
    Ok(passwords)
}

/// One signing key per scope: a run's learner signs its weights and config with its own,
/// which no other run's credentials hold. Returns each scope's public key (hex).
fn write_signing_keys(out: &mut Files, scopes: &[Option<String>]) -> Result<Vec<String>> {
    let mut public_keys = Vec::new();
    for run in scopes {
        let folder = run.as_deref().map(PathBuf::from).unwrap_or_default();
        let (signer, pkcs8) = Signer::generate()?;
        out.write_bytes(
            &folder.join("weights.key").display().to_string(),
            &pkcs8,
            true,
        )?;
        let public = signer.public_key().hex();
        out.write(
            &folder.join("weights.pub").display().to_string(),
            format!("{public}\n"),
            false,
        )?;
        public_keys.push(public);
    }
    Ok(public_keys)
}

/// Where a config finds its files: under the mount (a container sees its secrets flat
/// there), or at their absolute paths in the credentials folder.
struct Paths {
    final_dir: PathBuf,
    mount: Option<PathBuf>,
}

impl Paths {
    /// File `file` of folder `folder`, as a role's config names it.
    fn of(&self, folder: &Path, file: &str) -> String {
        match &self.mount {
            Some(mount) => mount.join(file),
            None => self.final_dir.join(folder).join(file),
        }
        .display()
        .to_string()
    }

    /// The same file at its path on this host, mount or not.
    fn local(&self, folder: &Path, file: &str) -> String {
        self.final_dir.join(folder).join(file).display().to_string()
    }
}

/// The router's config: mTLS, the password dictionary, no scouting, and the ACL.
fn router_config(paths: &Paths, subjects: &[Subject]) -> Value {
    let root = Path::new("");
    json!({
        "mode": "router",
        "metadata": { "armprior": { "role": "router", "credentials": CREDENTIALS_VERSION } },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": paths.of(root, "ca.pem"),
                    "listen_certificate": paths.of(root, "router.pem"),
                    "listen_private_key": paths.of(root, "router.key"),
                    "enable_mtls": true,
                    "close_link_on_expiration": true,
                },
            },
            "auth": { "usrpwd": { "dictionary_file": paths.of(root, "users.txt") } },
        },
        "access_control": acl(subjects),
    })
}

/// One subject's client config and what goes in it.
struct Client<'a> {
    subject: &'a Subject,
    password: &'a str,
    /// The public key of the subject's scope, which its actors and evaluators verify with.
    public_key: &'a str,
}

impl Client<'_> {
    /// `<role>.json5` in the subject's folder; with a mount, the roles an operator runs
    /// from outside the containers (`watch`, `operator`) also get `<role>.local.json5` with
    /// the host's paths, for the same credentials.
    fn write(&self, out: &mut Files, paths: &Paths) -> Result<()> {
        let role = self.subject.role.as_str();
        let folder = self.subject.folder();
        let command = match role {
            "operator" => "any Zenoh client (`z_put -c`) putting armprior/RUN/planner/costs",
            _ => "armprior ROLE --zenoh-config",
        };
        let name = |suffix: &str| folder.join(format!("{role}{suffix}")).display().to_string();
        let config = self.config(&|folder, file| paths.of(folder, file));
        out.write(&name(".json5"), config_text(role, command, &config), true)?;
        if paths.mount.is_some() && matches!(role, "watch" | "operator") {
            let config = self.config(&|folder, file| paths.local(folder, file));
            out.write(
                &name(".local.json5"),
                config_text(role, command, &config),
                true,
            )?;
        }
        Ok(())
    }

    /// The config, its files named by `path`.
    fn config(&self, path: &dyn Fn(&Path, &str) -> String) -> Value {
        let subject = self.subject;
        let role = subject.role.as_str();
        let folder = subject.folder();
        let root = Path::new("");
        let mut armprior = json!({ "role": role, "credentials": CREDENTIALS_VERSION });
        if let Some(run) = &subject.run {
            armprior["run"] = json!(run);
        }
        match role {
            "learner" | "planner" => {
                armprior["weights_signing_key"] = json!(path(&folder, "weights.key"))
            }
            "actor" | "evaluator" => armprior["weights_public_key"] = json!(self.public_key),
            _ => {}
        }
        json!({
            "mode": "client",
            "metadata": { "armprior": armprior },
            "scouting": { "multicast": { "enabled": false } },
            "transport": {
                "link": {
                    "protocols": ["tls"],
                    "tls": {
                        "root_ca_certificate": path(root, "ca.pem"),
                        "connect_certificate": path(&folder, &format!("{role}.pem")),
                        "connect_private_key": path(&folder, &format!("{role}.key")),
                        "enable_mtls": true,
                        "verify_name_on_connect": true,
                    },
                },
                "auth": { "usrpwd": { "user": subject.name(), "password": self.password } },
            },
        })
    }
}

fn config_text(role: &str, used_by: &str, value: &Value) -> String {
    format!(
        "// Zenoh config of the armprior {role}, written by `armprior secure init`; for \
         {used_by}.\n// Endpoints are given on the command line (tls/HOST:PORT).\n{}\n",
        serde_json::to_string_pretty(value).expect("JSON values serialise")
    )
}

fn random_password() -> Result<String> {
    use ring::rand::SecureRandom as _;
    let mut bytes = [0u8; 18];
    ring::rand::SystemRandom::new()
        .fill(&mut bytes)
        .map_err(|_| Error::Invalid("the system random source failed".into()))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

fn file_error(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::File {
        path: path.to_owned(),
        message: e.to_string(),
    }
}

struct Files {
    /// Where the files are written (the final folder, or the staging one).
    dir: PathBuf,
    /// Where they will be read from: what `written` names.
    final_dir: PathBuf,
    written: Vec<PathBuf>,
    fail_after: Option<usize>,
}

impl Files {
    /// A run's subfolder, 0700.
    fn folder(&mut self, name: &str) -> Result<()> {
        private_dir(&self.dir.join(name))
    }

    fn write(&mut self, name: &str, text: String, secret: bool) -> Result<()> {
        self.write_bytes(name, text.as_bytes(), secret)
    }

    /// Writes `name`, a file that must not exist yet (`O_EXCL`, and `O_NOFOLLOW`: no link is
    /// followed, not even a dangling one); a secret one is created 0600, so it is never
    /// readable by others, not even for a moment.
    fn write_bytes(&mut self, name: &str, bytes: &[u8], secret: bool) -> Result<()> {
        use std::io::Write as _;
        use std::os::unix::fs::OpenOptionsExt as _;
        use std::os::unix::fs::PermissionsExt as _;
        if self.fail_after == Some(self.written.len()) {
            return Err(Error::Invalid(format!(
                "fault injected after {} files (InitOptions::fail_after)",
                self.written.len()
            )));
        }
        let path = self.dir.join(name);
        let mode = if secret { 0o600 } else { 0o644 };
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&path)
            .map_err(file_error(&path))?;
        // The umask may have taken bits off the mode: set it exactly.
        file.set_permissions(std::fs::Permissions::from_mode(mode))
            .and_then(|()| file.write_all(bytes))
            .map_err(file_error(&path))?;
        self.written.push(self.final_dir.join(name));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::MetadataExt as _;
    use std::os::unix::fs::PermissionsExt as _;

    fn mode(path: &Path) -> u32 {
        std::fs::metadata(path).unwrap().permissions().mode() & 0o777
    }

    /// Every file of a folder with its bytes, to tell a set kept whole from one touched.
    fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
        let mut files = Vec::new();
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                files.extend(snapshot(&path));
            } else {
                files.push((path.clone(), std::fs::read(&path).unwrap()));
            }
        }
        files.sort();
        files
    }

    fn is_root() -> bool {
        // SAFETY: geteuid has no preconditions.
        unsafe { libc::geteuid() == 0 }
    }

    #[test]
    fn init_writes_every_role_with_secret_files_0600_and_refuses_to_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let creds = dir.path().join("creds");
        let written = init(&creds, &InitOptions::default()).unwrap();
        // ca, router cert+key, 6 x (cert+key), users, weights key+pub, router + 6 configs.
        assert_eq!(written.len(), 1 + 2 + 12 + 1 + 2 + 7);
        assert_eq!(mode(&creds), 0o700);
        for path in &written {
            let name = path.file_name().unwrap().to_str().unwrap();
            let secret = name.ends_with(".key")
                || name == "users.txt"
                || (name.ends_with(".json5") && name != "router.json5");
            assert_eq!(mode(path), if secret { 0o600 } else { 0o644 }, "{name}");
        }
        let users = std::fs::read_to_string(creds.join("users.txt")).unwrap();
        assert_eq!(users.lines().count(), 6);
        assert!(users
            .lines()
            .all(|l| l.split(':').nth(1).unwrap().len() == 36));
        // The configs parse as Zenoh configs and carry absolute paths.
        for role in ["router", "learner", "actor", "watch"] {
            let path = creds.join(format!("{role}.json5"));
            let config = zenoh::Config::from_file(&path).unwrap();
            let ca = config
                .get_json("transport/link/tls/root_ca_certificate")
                .unwrap();
            assert!(ca.contains(&creds.canonicalize().unwrap().display().to_string()));
        }
        let err = init(&creds, &InitOptions::default()).unwrap_err();
        assert!(err.to_string().contains("--force"), "{err}");
        let again = InitOptions {
            force: true,
            mount: Some("/run/secrets".into()),
            roles: vec!["actor".into()],
            ..InitOptions::default()
        };
        init(&creds, &again).unwrap();
        let actor = std::fs::read_to_string(creds.join("actor.json5")).unwrap();
        assert!(actor.contains("\"/run/secrets/actor.key\""), "{actor}");
        // The swap replaced the whole set: the learner's files of the first set are gone,
        // and nothing is left beside the folder.
        assert!(!creds.join("learner.json5").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        // No host copy for a role that runs inside the containers.
        assert!(!creds.join("actor.local.json5").exists());
        assert!(init(
            &creds,
            &InitOptions {
                roles: vec!["admin".into()],
                force: true,
                ..InitOptions::default()
            }
        )
        .is_err());
    }

    /// The key expressions of every rule the named subject's policies hold, by permission
    /// message.
    fn grants_of(acl: &Value, subject: &str) -> Vec<(String, Vec<String>)> {
        let rules = acl["rules"].as_array().unwrap();
        acl["policies"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| p["subjects"].as_array().unwrap().contains(&json!(subject)))
            .flat_map(|p| p["rules"].as_array().unwrap().clone())
            .flat_map(|id| {
                rules.iter().filter(move |r| r["id"] == id).flat_map(|r| {
                    let keys: Vec<String> = r["key_exprs"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|k| k.as_str().unwrap().to_owned())
                        .collect();
                    r["messages"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(move |m| (m.as_str().unwrap().to_owned(), keys.clone()))
                        .collect::<Vec<_>>()
                })
            })
            .collect()
    }

    #[test]
    fn only_the_learner_roles_may_put_weights() {
        let subjects: Vec<Subject> = ROLES
            .iter()
            .map(|r| Subject {
                role: r.to_string(),
                run: None,
            })
            .collect();
        let acl = acl(&subjects);
        let mut putters: Vec<String> = subjects
            .iter()
            .map(Subject::name)
            .filter(|name| {
                grants_of(&acl, name).iter().any(|(message, keys)| {
                    message == "put"
                        && keys.contains(&"armprior/*/weights/*".to_owned())
                        && !keys.contains(&"armprior/*/**".to_owned())
                })
            })
            .collect();
        putters.sort();
        assert_eq!(putters, ["learner", "planner"]);
        assert_eq!(acl["default_permission"], "deny");
    }

    #[test]
    fn credentials_scoped_to_a_run_grant_only_that_runs_keys() {
        let dir = tempfile::tempdir().unwrap();
        let creds = dir.path().join("creds");
        let options = InitOptions {
            runs: vec!["exp1".into(), "exp2".into()],
            ..InitOptions::default()
        };
        init(&creds, &options).unwrap();
        let text = std::fs::read_to_string(creds.join("router.json5")).unwrap();
        let json: String = text.lines().filter(|l| !l.starts_with("//")).collect();
        let router: Value = serde_json::from_str(&json).unwrap();
        let acl = &router["access_control"];
        // The probe's two attacks: a planner answering another run's config queries, an
        // evaluator putting another run's scorecards. Every grant of a run's subjects names
        // that run's keys, and nothing else.
        for role in ROLES {
            for run in ["exp1", "exp2"] {
                let grants = grants_of(acl, &format!("{role}.{run}"));
                assert!(!grants.is_empty(), "{role}.{run}");
                for (message, keys) in grants {
                    for key in keys {
                        assert!(
                            key.starts_with(&format!("armprior/{run}/")),
                            "{role}.{run} may {message} on {key}"
                        );
                    }
                }
            }
        }
        // Each run has its own signing key, and its actors hold its public half.
        let public = |run: &str| {
            std::fs::read_to_string(creds.join(run).join("weights.pub"))
                .unwrap()
                .trim()
                .to_owned()
        };
        assert_ne!(public("exp1"), public("exp2"));
        let actor = std::fs::read_to_string(creds.join("exp1/actor.json5")).unwrap();
        assert!(actor.contains(&public("exp1")) && actor.contains("\"run\": \"exp1\""));
        assert!(actor.contains("\"user\": \"actor.exp1\""), "{actor}");
        assert_eq!(mode(&creds.join("exp1")), 0o700);
        // A run name that is a path is refused before anything is written.
        let err = init(
            &dir.path().join("other"),
            &InitOptions {
                runs: vec!["..".into()],
                ..InitOptions::default()
            },
        )
        .unwrap_err();
        assert!(err.to_string().contains("--run"), "{err}");
        assert!(!dir.path().join("other").exists());
    }

    #[test]
    fn a_symlinked_users_txt_is_never_written_through() {
        let dir = tempfile::tempdir().unwrap();
        let creds = dir.path().join("creds");
        std::fs::create_dir(&creds).unwrap();
        let outside = dir.path().join("outside.txt");
        std::fs::write(&outside, "").unwrap();
        std::os::unix::fs::symlink(&outside, creds.join("users.txt")).unwrap();
        // Refused without --force: the folder holds a file secure init did not make.
        let err = init(&creds, &InitOptions::default()).unwrap_err();
        assert!(err.to_string().contains("did not make"), "{err}");
        // With --force the set goes into a fresh folder swapped in: the link's target stays
        // empty, and users.txt is a file of the new set.
        let force = InitOptions {
            force: true,
            ..InitOptions::default()
        };
        init(&creds, &force).unwrap();
        assert_eq!(std::fs::read_to_string(&outside).unwrap(), "");
        let users = std::fs::symlink_metadata(creds.join("users.txt")).unwrap();
        assert!(users.file_type().is_file());
        assert_eq!(users.permissions().mode() & 0o777, 0o600);
        // The folder itself as a link is refused.
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&creds, &link).unwrap();
        let err = init(&link, &force).unwrap_err();
        assert!(err.to_string().contains("symbolic link"), "{err}");
    }

    #[test]
    fn files_another_user_made_first_are_replaced_never_reused() {
        if !is_root() {
            eprintln!("skipped: needs root to make files of another user");
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let creds = dir.path().join("creds");
        std::fs::create_dir(&creds).unwrap();
        // Another user (nobody, 65534) made users.txt and weights.key first, readable by it.
        for name in ["users.txt", "weights.key"] {
            let path = creds.join(name);
            std::fs::write(&path, "theirs").unwrap();
            std::os::unix::fs::chown(&path, Some(65534), Some(65534)).unwrap();
        }
        assert!(init(&creds, &InitOptions::default()).is_err());
        let force = InitOptions {
            force: true,
            ..InitOptions::default()
        };
        init(&creds, &force).unwrap();
        for name in ["users.txt", "weights.key"] {
            let meta = std::fs::metadata(creds.join(name)).unwrap();
            assert_eq!((meta.uid(), meta.mode() & 0o777), (0, 0o600), "{name}");
            assert_ne!(std::fs::read(creds.join(name)).unwrap(), b"theirs");
        }
        // A folder another user owns is refused, --force or not.
        let theirs = dir.path().join("theirs");
        std::fs::create_dir(&theirs).unwrap();
        std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).unwrap();
        let err = init(&theirs, &force).unwrap_err();
        assert!(err.to_string().contains("owned by user 65534"), "{err}");
    }

    #[test]
    fn a_force_that_fails_part_way_leaves_the_old_set_whole() {
        let dir = tempfile::tempdir().unwrap();
        let creds = dir.path().join("creds");
        init(&creds, &InitOptions::default()).unwrap();
        let before = snapshot(&creds);
        for fail_after in [0, 5, 24] {
            let failing = InitOptions {
                force: true,
                fail_after: Some(fail_after),
                ..InitOptions::default()
            };
            let err = init(&creds, &failing).unwrap_err();
            assert!(err.to_string().contains("fault injected"), "{err}");
            assert_eq!(
                snapshot(&creds),
                before,
                "after failing at file {fail_after}"
            );
            // Nothing of the unfinished set is left beside the folder.
            assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        }
    }
}
