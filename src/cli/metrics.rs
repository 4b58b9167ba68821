//! `armprior metrics FILE.csv [--target X,Y]`: the metrics of one recorded trajectory as JSON.

use std::path::PathBuf;

use anyhow::Context as _;
use armprior_common::{compute_metrics, Config, Trajectory};

#[derive(clap::Args, Debug)]
pub struct MetricsArgs {
    /// Trajectory CSV: header `t,x,y` (s, m), optionally `vx,vy`, `qd1..qdN`, `a1..aN`.
    pub file: PathBuf,
    /// Target position in metres; defaults to the last position of the trajectory.
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
    pub target: Option<String>,
    /// TOML config whose `[metrics]` section sets the thresholds and SPARC parameters.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

pub fn run(args: MetricsArgs) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(path) => Config::load(path)?.into_inner(),
        None => Config::default(),
    };
    let text = std::fs::read_to_string(&args.file)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let traj = Trajectory::from_csv(&text).with_context(|| args.file.display().to_string())?;
    let target = match &args.target {
        Some(spec) => parse_point(spec)?,
        None => *traj.position.last().expect("from_csv guarantees 3 rows"),
    };
    let metrics = compute_metrics(&traj, target, &config.metrics)?;
    println!("{}", serde_json::to_string_pretty(&metrics)?);
    Ok(())
}

fn parse_point(spec: &str) -> anyhow::Result<[f64; 2]> {
    let bad = || anyhow::anyhow!("--target {spec:?}: expected X,Y in metres, e.g. 0.3,0.5");
    let (x, y) = spec.split_once(',').ok_or_else(bad)?;
    let x: f64 = x.trim().parse().map_err(|_| bad())?;
    let y: f64 = y.trim().parse().map_err(|_| bad())?;
    if !(x.is_finite() && y.is_finite()) {
        return Err(bad());
    }
    Ok([x, y])
}
