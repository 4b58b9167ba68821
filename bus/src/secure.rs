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

use crate::trust::Signer;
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
    /// DNS names and IP addresses in the router's certificate.
    pub hosts: Vec<String>,
    /// Write paths as `mount/<file>` (where a container sees the files) instead of absolute
    /// paths into the output folder.
    pub mount: Option<PathBuf>,
    /// Days the certificates stay valid.
    pub days: u32,
    /// Replace files an earlier `secure init` wrote.
    pub force: bool,
}

impl Default for InitOptions {
    fn default() -> Self {
        Self {
            roles: ROLES.iter().map(|r| r.to_string()).collect(),
            hosts: DEFAULT_HOSTS.iter().map(|h| h.to_string()).collect(),
            mount: None,
            days: 365,
            force: false,
        }
    }
}

/// The access-control list the router enforces: deny by default; every authenticated role
/// may subscribe, query and receive under `armprior/`; each role may put, declare queryables
/// and liveliness tokens only where its job needs it. It holds only where every process is a
/// client of a router that enforces it: two peers that connect to each other directly, or a
/// router without this config, check nothing.
pub fn acl(roles: &[String]) -> Value {
    // `**` does not match Zenoh's verbatim chunks (`@adv`, under which zenoh-ext keeps the
    // weights' late-joiner cache and publisher detection), so those are named too.
    let adv = "armprior/*/weights/*/@adv/**";
    let mut rules = vec![
        json!({
            "id": "subscribe",
            "permission": "allow",
            "flows": ["ingress"],
            "messages": ["declare_subscriber", "declare_liveliness_subscriber",
                         "liveliness_query", "query"],
            "key_exprs": ["armprior/**", adv],
        }),
        json!({
            "id": "receive",
            "permission": "allow",
            "flows": ["egress"],
            "messages": ["put", "delete", "query", "reply", "declare_subscriber",
                         "declare_queryable", "liveliness_token",
                         "declare_liveliness_subscriber", "liveliness_query"],
            "key_exprs": ["armprior/**", adv],
        }),
    ];
    let mut policies = vec![json!({
        "id": "everyone",
        "rules": ["subscribe", "receive"],
        "subjects": roles,
    })];
    let mut grant = |role: &str, id: &str, messages: &[&str], keys: &[&str]| {
        rules.push(json!({
            "id": id,
            "permission": "allow",
            "flows": ["ingress"],
            "messages": messages,
            "key_exprs": keys,
        }));
        policies
            .push(json!({ "id": format!("{id} by {role}"), "rules": [id], "subjects": [role] }));
    };
    for role in roles {
        let r = role.as_str();
        match r {
            // The learner role of either algorithm (`planner` is PlaNet's model trainer): it
            // alone puts weights and acknowledgements and answers for the config.
            "learner" | "planner" => {
                grant(
                    r,
                    &format!("{r} puts"),
                    &["put", "delete"],
                    &[
                        "armprior/*/weights/**",
                        adv,
                        "armprior/*/learner/progress",
                        "armprior/*/metrics/learner/**",
                    ],
                );
                grant(
                    r,
                    &format!("{r} answers"),
                    &["declare_queryable", "reply"],
                    &["armprior/*/config", adv],
                );
                grant(
                    r,
                    &format!("{r} is alive"),
                    &["liveliness_token"],
                    &["armprior/*/alive/learner/**", adv],
                );
            }
            "actor" => {
                grant(
                    r,
                    "actor puts",
                    &["put"],
                    &["armprior/*/transitions/**", "armprior/*/metrics/actor/**"],
                );
                grant(
                    r,
                    "actor is alive",
                    &["liveliness_token"],
                    &["armprior/*/alive/actor/**"],
                );
            }
            "evaluator" => {
                grant(
                    r,
                    "evaluator puts",
                    &["put"],
                    &[
                        "armprior/*/scorecards/**",
                        "armprior/*/metrics/evaluator/**",
                    ],
                );
                grant(
                    r,
                    "evaluator is alive",
                    &["liveliness_token"],
                    &["armprior/*/alive/evaluator/**"],
                );
            }
            "operator" => grant(r, "operator puts", &["put"], &["armprior/*/planner/costs"]),
            // `watch` only reads.
            _ => {}
        }
    }
    let subjects: Vec<Value> = roles
        .iter()
        .map(|r| json!({ "id": r, "cert_common_names": [r], "usernames": [r] }))
        .collect();
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// Writes the CA, certificates, keys, dictionary and configs into `dir` (created if need
/// be); returns the files written.
pub fn init(dir: &Path, options: &InitOptions) -> Result<Vec<PathBuf>> {
    for role in &options.roles {
        if !ROLES.contains(&role.as_str()) {
            return Err(Error::Invalid(format!(
                "role {role:?}: secure init makes credentials for {}",
                ROLES.join(", ")
            )));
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
    std::fs::create_dir_all(dir).map_err(file_error(dir))?;
    let dir = dir.canonicalize().map_err(file_error(dir))?;
    if !options.force && dir.join("router.json5").exists() {
        return Err(Error::Invalid(format!(
            "{} already holds credentials (router.json5): pass --force to replace them all \
             (every role then needs its new files)",
            dir.display()
        )));
    }
    let at = |file: &str| match &options.mount {
        Some(mount) => mount.join(file),
        None => dir.join(file),
    };
    let mut out = Files {
        dir: dir.clone(),
        written: Vec::new(),
    };

    let not_before = time::OffsetDateTime::now_utc() - time::Duration::hours(1);
    let not_after = not_before + time::Duration::days(i64::from(options.days));
    let rcgen_error = |e: rcgen::Error| Error::Invalid(format!("making certificates: {e}"));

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
    // The CA's key is not kept: rerun `secure init --force` to rotate everything.
    let issuer = Issuer::new(ca, ca_key);

    let mut issue = |name: &str, sans: Vec<String>, usage: ExtendedKeyUsagePurpose| {
        let mut params = CertificateParams::new(sans).map_err(rcgen_error)?;
        params.distinguished_name.push(DnType::CommonName, name);
        params.key_usages = vec![
            KeyUsagePurpose::DigitalSignature,
            KeyUsagePurpose::KeyEncipherment,
        ];
        params.extended_key_usages = vec![usage];
        params.use_authority_key_identifier_extension = true;
        params.not_before = not_before;
        params.not_after = not_after;
        let key = KeyPair::generate().map_err(rcgen_error)?;
        let cert = params.signed_by(&key, &issuer).map_err(rcgen_error)?;
        out.write(&format!("{name}.pem"), cert.pem(), false)?;
        out.write(&format!("{name}.key"), key.serialize_pem(), true)
    };
    issue(
        "router",
        options.hosts.clone(),
        ExtendedKeyUsagePurpose::ServerAuth,
    )?;
    for role in &options.roles {
        issue(role, Vec::new(), ExtendedKeyUsagePurpose::ClientAuth)?;
    }

    let passwords: Vec<(String, String)> = options
        .roles
        .iter()
        .map(|r| Ok((r.clone(), random_password()?)))
        .collect::<Result<_>>()?;
    let dictionary: String = passwords
        .iter()
        .map(|(u, p)| format!("{u}:{p}\n"))
        .collect();
    out.write("users.txt", dictionary, true)?;

    let (signer, pkcs8) = Signer::generate()?;
    out.write_bytes("weights.key", &pkcs8, true)?;
    let public = signer.public_key().hex();
    out.write("weights.pub", format!("{public}\n"), false)?;

    let path = |file: &str| at(file).display().to_string();
    let router = json!({
        "mode": "router",
        "metadata": { "armprior": { "role": "router" } },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": path("ca.pem"),
                    "listen_certificate": path("router.pem"),
                    "listen_private_key": path("router.key"),
                    "enable_mtls": true,
                    "close_link_on_expiration": true,
                },
            },
            "auth": { "usrpwd": { "dictionary_file": path("users.txt") } },
        },
        "access_control": acl(&options.roles),
    });
    out.write(
        "router.json5",
        config_text("router", "armprior router --zenoh-config", &router),
        false,
    )?;
    for (role, password) in &passwords {
        let client = |path: &dyn Fn(&str) -> String| {
            let mut armprior = json!({ "role": role });
            match role.as_str() {
                "learner" | "planner" => {
                    armprior["weights_signing_key"] = json!(path("weights.key"))
                }
                "actor" | "evaluator" => armprior["weights_public_key"] = json!(public),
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
                            "root_ca_certificate": path("ca.pem"),
                            "connect_certificate": path(&format!("{role}.pem")),
                            "connect_private_key": path(&format!("{role}.key")),
                            "enable_mtls": true,
                            "verify_name_on_connect": true,
                        },
                    },
                    "auth": { "usrpwd": { "user": role, "password": password } },
                },
            })
        };
        let command = match role.as_str() {
            "operator" => "any Zenoh client (`z_put -c`) putting armprior/RUN/planner/costs",
            _ => "armprior ROLE --zenoh-config",
        };
        out.write(
            &format!("{role}.json5"),
            config_text(role, command, &client(&path)),
            true,
        )?;
        // The roles an operator runs from outside the containers also get a config with
        // the host's paths, for the same credentials.
        if options.mount.is_some() && matches!(role.as_str(), "watch" | "operator") {
            let local = |file: &str| dir.join(file).display().to_string();
            out.write(
                &format!("{role}.local.json5"),
                config_text(role, command, &client(&local)),
                true,
            )?;
        }
    }
    Ok(out.written)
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
    dir: PathBuf,
    written: Vec<PathBuf>,
}

impl Files {
    fn write(&mut self, name: &str, text: String, secret: bool) -> Result<()> {
        self.write_bytes(name, text.as_bytes(), secret)
    }

    /// Writes `name`; a secret one is created 0600, so it is never readable by others, not
    /// even for a moment.
    fn write_bytes(&mut self, name: &str, bytes: &[u8], secret: bool) -> Result<()> {
        use std::io::Write as _;
        use std::os::unix::fs::OpenOptionsExt as _;
        use std::os::unix::fs::PermissionsExt as _;
        let path = self.dir.join(name);
        let mode = if secret { 0o600 } else { 0o644 };
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(true)
            .mode(mode)
            .open(&path)
            .map_err(file_error(&path))?;
        // An existing file keeps its mode on open: set it again.
        file.set_permissions(std::fs::Permissions::from_mode(mode))
            .and_then(|()| file.write_all(bytes))
            .map_err(file_error(&path))?;
        self.written.push(path);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt as _;

    #[test]
    fn init_writes_every_role_with_secret_files_0600_and_refuses_to_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let written = init(dir.path(), &InitOptions::default()).unwrap();
        // ca, router cert+key, 6 x (cert+key), users, weights key+pub, router + 6 configs.
        assert_eq!(written.len(), 1 + 2 + 12 + 1 + 2 + 7);
        for path in &written {
            let name = path.file_name().unwrap().to_str().unwrap();
            let mode = std::fs::metadata(path).unwrap().permissions().mode() & 0o777;
            let secret = name.ends_with(".key")
                || name == "users.txt"
                || (name.ends_with(".json5") && name != "router.json5");
            assert_eq!(mode, if secret { 0o600 } else { 0o644 }, "{name}");
        }
        let users = std::fs::read_to_string(dir.path().join("users.txt")).unwrap();
        assert_eq!(users.lines().count(), 6);
        assert!(users
            .lines()
            .all(|l| l.split(':').nth(1).unwrap().len() == 36));
        // The configs parse as Zenoh configs and carry absolute paths.
        for role in ["router", "learner", "actor", "watch"] {
            let path = dir.path().join(format!("{role}.json5"));
            let config = zenoh::Config::from_file(&path).unwrap();
            let ca = config
                .get_json("transport/link/tls/root_ca_certificate")
                .unwrap();
            assert!(ca.contains(&dir.path().canonicalize().unwrap().display().to_string()));
        }
        let err = init(dir.path(), &InitOptions::default()).unwrap_err();
        assert!(err.to_string().contains("--force"), "{err}");
        let again = InitOptions {
            force: true,
            mount: Some("/run/secrets".into()),
            roles: vec!["actor".into()],
            ..InitOptions::default()
        };
        init(dir.path(), &again).unwrap();
        let actor = std::fs::read_to_string(dir.path().join("actor.json5")).unwrap();
        assert!(actor.contains("\"/run/secrets/actor.key\""), "{actor}");
        // No host copy for a role that runs inside the containers.
        assert!(!dir.path().join("actor.local.json5").exists());
        assert!(init(
            dir.path(),
            &InitOptions {
                roles: vec!["admin".into()],
                force: true,
                ..InitOptions::default()
            }
        )
        .is_err());
    }

    #[test]
    fn only_the_learner_roles_may_put_weights() {
        let roles: Vec<String> = ROLES.iter().map(|r| r.to_string()).collect();
        let acl = acl(&roles);
        let rules = acl["rules"].as_array().unwrap();
        let policies = acl["policies"].as_array().unwrap();
        // Which roles hold an ingress `put` rule naming the weights key.
        let mut putters: Vec<&str> = policies
            .iter()
            .filter(|p| {
                p["rules"].as_array().unwrap().iter().any(|id| {
                    rules.iter().any(|r| {
                        r["id"] == *id
                            && r["messages"].as_array().unwrap().contains(&json!("put"))
                            && r["flows"] == json!(["ingress"])
                            && r["key_exprs"]
                                .as_array()
                                .unwrap()
                                .contains(&json!("armprior/*/weights/**"))
                    })
                })
            })
            .flat_map(|p| p["subjects"].as_array().unwrap().iter())
            .map(|s| s.as_str().unwrap())
            .collect();
        putters.sort();
        assert_eq!(putters, ["learner", "planner"]);
        assert_eq!(acl["default_permission"], "deny");
    }
}
