//! The learning curve, `metrics.csv`: one row per `train.log_period` steps, with the
//! algorithm's statistics in the middle of the fixed columns. Written and read with the `csv`
//! crate; a resumed run cuts the file back to its checkpoint's step count, so the curve
//! continues without repeated rows.

use std::fs::File;
use std::path::{Path, PathBuf};

use armprior_bus::LearnerMetrics;

use crate::tensorboard::EventWriter;

use crate::{Error, Result};

/// The columns before the algorithm's statistics.
const LEADING: [&str; 6] = [
    "env_steps",
    "updates",
    "seconds",
    "episodes",
    "train/episode_return",
    "train/success_rate",
];
/// The columns after them.
const TRAILING: [&str; 5] = [
    "buffer_size",
    "updates_per_second",
    "transitions_per_second",
    "batches_rejected",
    "eval/success_rate",
];

/// The columns of `metrics.csv` for an algorithm with these statistics.
pub fn header(stat_names: &[&str]) -> Vec<String> {
    LEADING
        .iter()
        .chain(stat_names)
        .chain(&TRAILING)
        .map(|s| (*s).to_owned())
        .collect()
}

/// An open `metrics.csv`.
pub struct CurveWriter {
    writer: csv::Writer<File>,
    /// The same rows as TensorBoard scalars, in `tb/`.
    events: EventWriter,
    stat_names: Vec<&'static str>,
    path: PathBuf,
    /// The environment steps of the last row written or kept.
    last_step: Option<u64>,
}

impl CurveWriter {
    /// `out/metrics.csv`, fresh, or on `resume` keeping the rows at or before `env_steps`.
    pub fn open(
        out: &Path,
        stat_names: &[&'static str],
        resume: bool,
        env_steps: u64,
    ) -> Result<Self> {
        let path = out.join("metrics.csv");
        let columns = header(stat_names);
        let kept: Vec<Vec<String>> = if resume && path.exists() {
            let (old, rows) = read_rows(&path)?;
            // A curve written by an older version may lack a column this one logs (SAC's
            // `cost_scale` came later): its rows keep their values under their own names and
            // leave the new columns empty, so the file stays rectangular.
            let source: Vec<Option<usize>> = columns
                .iter()
                .map(|c| old.iter().position(|o| o == c))
                .collect();
            rows.into_iter()
                .filter(|row| row.first().and_then(|s| s.parse::<u64>().ok()) <= Some(env_steps))
                .map(|row| {
                    source
                        .iter()
                        .map(|i| i.and_then(|i| row.get(i).cloned()).unwrap_or_default())
                        .collect()
                })
                .collect()
        } else {
            Vec::new()
        };
        let last_step = kept
            .last()
            .and_then(|row| row.first())
            .and_then(|s| s.parse().ok());
        let file = File::create(&path).map_err(|e| csv_error(&path, e))?;
        let mut writer = csv::Writer::from_writer(file);
        let bad = |e| csv_error(&path, e);
        writer.write_record(&columns).map_err(bad)?;
        for row in kept {
            writer.write_record(&row).map_err(bad)?;
        }
        writer.flush().map_err(|e| csv_error(&path, e))?;
        Ok(Self {
            writer,
            events: EventWriter::create(&out.join("tb"))?,
            stat_names: stat_names.to_vec(),
            path,
            last_step,
        })
    }

    /// The environment steps of the curve's last row, if it has one.
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    /// Appends the row of `m` (and the latest evaluation's success rate) and flushes it.
    pub fn write(&mut self, m: &LearnerMetrics, eval: Option<f64>) -> Result<()> {
        let mut row = vec![
            m.env_steps.to_string(),
            m.updates.to_string(),
            format!("{:.2}", m.seconds),
            m.episodes.to_string(),
            format!("{:.4}", m.episode_return),
            format!("{:.4}", m.success_rate),
        ];
        row.extend(self.stat_names.iter().map(|name| {
            m.losses
                .get(*name)
                .map_or(String::new(), |v| format!("{v:.6}"))
        }));
        row.extend([
            m.buffer_size.to_string(),
            format!("{:.1}", m.updates_per_second),
            format!("{:.1}", m.transitions_per_second),
            m.batches_rejected.to_string(),
            eval.map_or(String::new(), |e| format!("{e:.4}")),
        ]);
        let path = &self.path;
        self.writer
            .write_record(&row)
            .map_err(|e| csv_error(path, e))?;
        self.writer.flush().map_err(|e| csv_error(path, e))?;
        self.last_step = Some(m.env_steps);
        // Every column but the step itself, by its metrics.csv name; empty cells are absent.
        let header = header(&self.stat_names);
        let scalars: Vec<(&str, f64)> = header
            .iter()
            .zip(&row)
            .skip(1)
            .filter_map(|(name, cell)| Some((name.as_str(), cell.parse().ok()?)))
            .collect();
        self.events.scalars(m.env_steps, &scalars)
    }
}

/// The header and data rows of a `metrics.csv`, as text fields.
fn read_rows(path: &Path) -> Result<(Vec<String>, Vec<Vec<String>>)> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, e))?;
    let header = reader.headers().map_err(|e| csv_error(path, e))?;
    let header = header.iter().map(str::to_owned).collect();
    let rows = reader
        .records()
        .map(|r| {
            r.map(|record| record.iter().map(str::to_owned).collect())
                .map_err(|e| csv_error(path, e))
        })
        .collect::<Result<_>>()?;
    Ok((header, rows))
}

/// One column of a learning curve by name: (env_steps, value) for every row where it has a
/// value. For plots and for reading a finished run.
pub fn read_column(path: &Path, column: &str) -> Result<Vec<(f64, f64)>> {
    let mut reader = csv::Reader::from_path(path).map_err(|e| csv_error(path, e))?;
    let headers = reader.headers().map_err(|e| csv_error(path, e))?.clone();
    let Some(index) = headers.iter().position(|h| h == column) else {
        return Err(Error::Checkpoint(format!(
            "{}: no column {column:?}",
            path.display()
        )));
    };
    let mut points = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| csv_error(path, e))?;
        let x = record.get(0).and_then(|s| s.parse::<f64>().ok());
        let y = record.get(index).and_then(|s| s.parse::<f64>().ok());
        if let (Some(x), Some(y)) = (x, y) {
            points.push((x, y));
        }
    }
    Ok(points)
}

fn csv_error(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Checkpoint(format!("{}: {e}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATS: [&str; 2] = ["losses/a", "b"];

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
            read_column(&path, "env_steps").unwrap(),
            vec![(100.0, 100.0), (200.0, 200.0), (300.0, 300.0)]
        );
        // `b` was never reported: an empty cell, so no points.
        assert!(read_column(&path, "b").unwrap().is_empty());
        assert_eq!(
            read_column(&path, "eval/success_rate").unwrap(),
            vec![(200.0, 0.5)]
        );
        // A checkpoint at 250 steps: the row at 300 goes, the curve continues after 200.
        let mut curve = CurveWriter::open(dir.path(), &STATS, true, 250).unwrap();
        curve.write(&row(400, None).0, None).unwrap();
        drop(curve);
        let steps: Vec<f64> = read_column(&path, "updates")
            .unwrap()
            .into_iter()
            .map(|(x, _)| x)
            .collect();
        assert_eq!(steps, vec![100.0, 200.0, 400.0]);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(
            "env_steps,updates,seconds,episodes,train/episode_return,train/success_rate,\
losses/a,b,buffer_size,"
        ));
        assert!(read_column(&path, "nope").is_err());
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
            read_column(&path, "losses/a").unwrap(),
            vec![(100.0, 0.25), (200.0, 0.25), (300.0, 0.25)]
        );
        assert_eq!(read_column(&path, "b").unwrap(), vec![(300.0, 0.75)]);
        assert_eq!(
            read_column(&path, "updates").unwrap(),
            vec![(100.0, 50.0), (200.0, 100.0), (300.0, 150.0)]
        );
    }
}
