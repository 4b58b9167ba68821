//! `armprior secure init DIR`: the credentials and Zenoh configs of a secure deployment (mutual
//! TLS, a password per role, least-privilege access control, the weights' signing key), made
//! by [`armprior_bus::secure`].

use std::path::PathBuf;

use armprior_bus::secure::{self, InitOptions};

#[derive(clap::Args, Debug)]
pub struct SecureArgs {
    #[command(subcommand)]
    pub command: SecureCommand,
}

#[derive(clap::Subcommand, Debug)]
pub enum SecureCommand {
    /// Write a CA, a certificate, key and password per role, the weights' signing key,
    /// router.json5 (mTLS, passwords, access control, scouting off) and ROLE.json5 per role.
    Init(InitArgs),
}

#[derive(clap::Args, Debug)]
pub struct InitArgs {
    /// The folder to write into: new or empty (it is made 0700), or with --force one of
    /// yours whose contents are replaced.
    pub dir: PathBuf,
    /// Client roles to make credentials for.
    #[arg(long, value_delimiter = ',', default_values_t = secure::ROLES.map(String::from))]
    pub roles: Vec<String>,
    /// Scope the credentials to these runs: each run gets a folder DIR/RUN of its own role
    /// credentials and signing key, good for that run's keys alone [default: one set in DIR,
    /// good for every run: any learner credentials can then sign any run's weights and
    /// config, and any evaluator credentials score any run].
    #[arg(long = "run", value_name = "RUN", value_delimiter = ',')]
    pub runs: Vec<String>,
    /// Names (DNS or IP) the router is reached by: its certificate is made for them, and
    /// clients connect with tls/NAME:PORT.
    #[arg(long, value_delimiter = ',', default_values_t = secure::DEFAULT_HOSTS.map(String::from))]
    pub hosts: Vec<String>,
    /// Write the paths inside the configs as MOUNT/FILE: where a container sees the files
    /// (compose's secrets are under /run/secrets) [default: absolute paths into DIR].
    #[arg(long, value_name = "MOUNT")]
    pub mount: Option<PathBuf>,
    /// Days the certificates stay valid.
    #[arg(long, default_value_t = 365)]
    pub days: u32,
    /// Replace everything in DIR with a new set (written beside it and swapped in whole, so
    /// a failure leaves the old set as it was).
    #[arg(long)]
    pub force: bool,
}

pub fn run(args: SecureArgs) -> anyhow::Result<()> {
    let SecureCommand::Init(args) = args.command;
    let options = InitOptions {
        roles: args.roles,
        runs: args.runs,
        hosts: args.hosts,
        mount: args.mount,
        days: args.days,
        force: args.force,
        fail_after: None,
    };
    let written = secure::init(&args.dir, &options)?;
    let dir = written.first().and_then(|p| p.parent()).map_or_else(
        || args.dir.display().to_string(),
        |d| d.display().to_string(),
    );
    eprintln!(
        "wrote {} files into {dir} (a 0700 folder; private keys, users.txt and the role \
         configs 0600)",
        written.len()
    );
    let (run, role_dir) = match options.runs.first() {
        Some(run) => (run.clone(), format!("{dir}/{run}")),
        None => ("RUN".to_owned(), dir.clone()),
    };
    eprintln!(
        "next:\n  armprior router --listen tls/0.0.0.0:7447 --zenoh-config {dir}/router.json5\n  \
         armprior learner --connect tls/localhost:7447 --zenoh-config {role_dir}/learner.json5 --run {run}\n  \
         armprior actor   --connect tls/localhost:7447 --zenoh-config {role_dir}/actor.json5 --run {run}"
    );
    Ok(())
}
