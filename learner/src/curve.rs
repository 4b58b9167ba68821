//! The learning curve of a run as it trains: `metrics.csv` (the format and its one reader and
//! writer are `armprior_common::curve`) and the same rows as TensorBoard scalars in `tb/`. A
//! resumed run cuts the file back to its checkpoint's step count, so the curve continues
//! without repeated rows.

use std::path::Path;

use armprior_bus::LearnerMetrics;
use armprior_common::curve::{Curve, CurveFile, CurveRow};

use crate::tensorboard::EventWriter;

use crate::{Error, Result};

/// An open `metrics.csv` and its TensorBoard twin.
pub struct CurveWriter {
    file: CurveFile,
    /// The same rows as TensorBoard scalars, in `tb/`.
    events: EventWriter,
    /// The environment steps of the last row written or kept.
    last_step: Option<u64>,
}

impl CurveWriter {
    /// `out/metrics.csv`, fresh, or on `resume` keeping the rows at or before `env_steps`.
    /// A curve written by an older version may lack a statistic this one logs (SAC's
    /// `cost_scale` came later): its rows keep their values under their own names and leave
    /// the new columns empty.
    pub fn open(
        out: &Path,
        stat_names: &[&'static str],
        resume: bool,
        env_steps: u64,
    ) -> Result<Self> {
        let path = out.join("metrics.csv");
        let mut kept = if resume && path.exists() {
            Curve::read(&path).map_err(curve_error)?.rows
        } else {
            Vec::new()
        };
        kept.retain(|row| row.env_steps <= env_steps);
        Ok(Self {
            file: CurveFile::create(&path, stat_names, &kept).map_err(curve_error)?,
            events: EventWriter::create(&out.join("tb"))?,
            last_step: kept.last().map(|row| row.env_steps),
        })
    }

    /// The environment steps of the curve's last row, if it has one.
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    /// Appends the row of `m` (and the latest evaluation's success rate) and flushes it.
    pub fn write(&mut self, m: &LearnerMetrics, eval: Option<f64>) -> Result<()> {
        let row = CurveRow {
            env_steps: m.env_steps,
            updates: m.updates,
            seconds: m.seconds,
            episodes: m.episodes,
            episode_return: m.episode_return,
            success_rate: m.success_rate,
            stats: m.losses.clone(),
            buffer_size: m.buffer_size,
            updates_per_second: m.updates_per_second,
            transitions_per_second: m.transitions_per_second,
            batches_rejected: m.batches_rejected,
            eval_success_rate: eval,
        };
        let cells = self.file.append(&row).map_err(curve_error)?;
        self.last_step = Some(m.env_steps);
        // Every column but the step itself, by its metrics.csv name, as the file holds it
        // (rounded as written); empty cells are absent.
        let header = self.file.header();
        let scalars: Vec<(&str, f64)> = header
            .iter()
            .zip(&cells)
            .skip(1)
            .filter_map(|(name, cell)| Some((name.as_str(), cell.parse().ok()?)))
            .collect();
        self.events.scalars(m.env_steps, &scalars)
    }
}

fn curve_error(e: armprior_common::Error) -> Error {
    Error::Checkpoint(e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATS: [&str; 2] = ["losses/a", "b"];

    fn column(path: &Path, name: &str) -> Vec<(u64, f64)> {
        Curve::read(path).unwrap().column(name).unwrap()
    }

    fn row(steps: u64, eval: Option<f64>) -> (LearnerMetrics, Option<f64>) {
        let mut m = LearnerMetrics {
            env_steps: steps,
            updates: steps / 2,
            ..LearnerMetrics::default()
        };
        m.losses.insert("losses/a".into(), 0.25);
        (m, eval)
    }

    #[test]
    fn resume_cuts_the_curve_back_to_the_checkpoint() {
        let dir = tempfile::tempdir().unwrap();
        let mut curve = CurveWriter::open(dir.path(), &STATS, false, 0).unwrap();
        for steps in [100, 200, 300] {
            let (m, eval) = row(steps, (steps == 200).then_some(0.5));
            curve.write(&m, eval).unwrap();
        }
        drop(curve);
        let path = dir.path().join("metrics.csv");
        assert_eq!(
            column(&path, "env_steps"),
            vec![(100, 100.0), (200, 200.0), (300, 300.0)]
        );
        // `b` was never reported: an empty cell, so no points.
        assert!(column(&path, "b").is_empty());
        assert_eq!(column(&path, "eval/success_rate"), vec![(200, 0.5)]);
        // A checkpoint at 250 steps: the row at 300 goes, the curve continues after 200.
        let mut curve = CurveWriter::open(dir.path(), &STATS, true, 250).unwrap();
        curve.write(&row(400, None).0, None).unwrap();
        drop(curve);
        let steps: Vec<u64> = column(&path, "updates")
            .into_iter()
            .map(|(x, _)| x)
            .collect();
        assert_eq!(steps, vec![100, 200, 400]);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(
            "env_steps,updates,seconds,episodes,train/episode_return,train/success_rate,\
losses/a,b,buffer_size,"
        ));
        assert_eq!(Curve::read(&path).unwrap().column("nope"), None);
    }

    /// A run from before a statistic was added resumes: its old rows keep every value under
    /// its name, the new column is empty in them and filled from the resume on.
    #[test]
    fn resume_of_a_curve_without_a_newer_statistic_keeps_its_rows_and_leaves_the_column_empty() {
        const OLD: [&str; 1] = ["losses/a"];
        let dir = tempfile::tempdir().unwrap();
        let mut curve = CurveWriter::open(dir.path(), &OLD, false, 0).unwrap();
        for steps in [100, 200] {
            curve.write(&row(steps, None).0, None).unwrap();
        }
        drop(curve);
        let mut curve = CurveWriter::open(dir.path(), &STATS, true, 200).unwrap();
        let (mut m, _) = row(300, None);
        m.losses.insert("b".into(), 0.75);
        curve.write(&m, Some(0.5)).unwrap();
        drop(curve);
        let path = dir.path().join("metrics.csv");
        assert_eq!(
            column(&path, "losses/a"),
            vec![(100, 0.25), (200, 0.25), (300, 0.25)]
        );
        assert_eq!(column(&path, "b"), vec![(300, 0.75)]);
        assert_eq!(
            column(&path, "updates"),
            vec![(100, 50.0), (200, 100.0), (300, 150.0)]
        );
    }
}
