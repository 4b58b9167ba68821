//! The learning curve, `metrics.csv`: one row per `train.log_period` steps, the algorithm's
//! statistics (by name) between fixed columns. The one reader and the one writer of the
//! format: the learner writes it (and cuts it back on a resume), `armprior train` plots it,
//! a sweep follows a trial's progress and its time to 95% in it.
//!
//! A file is read while it is written (a sweep's progress line): a last line without its
//! newline is a write cut short and is left out. Any other row that does not parse is an
//! error that names its line and column.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// The columns before the algorithm's statistics.
pub const LEADING: [&str; 6] = [
    "env_steps",
    "updates",
    "seconds",
    "episodes",
    "train/episode_return",
    "train/success_rate",
];
/// The columns after them.
pub const TRAILING: [&str; 5] = [
    "buffer_size",
    "updates_per_second",
    "transitions_per_second",
    "batches_rejected",
    "eval/success_rate",
];

/// The columns of `metrics.csv` for an algorithm with these statistics.
pub fn header<S: AsRef<str>>(stat_names: &[S]) -> Vec<String> {
    LEADING
        .iter()
        .copied()
        .chain(stat_names.iter().map(AsRef::as_ref))
        .chain(TRAILING)
        .map(str::to_owned)
        .collect()
}

/// One row of the curve.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CurveRow {
    pub env_steps: u64,
    pub updates: u64,
    /// Wall seconds of training so far (over every resumed part).
    pub seconds: f64,
    /// Episodes the actors finished in the row's window.
    pub episodes: u64,
    /// Their mean return and success rate (`train/...`).
    pub episode_return: f64,
    pub success_rate: f64,
    /// The algorithm's statistics over the row's updates, by column name; an empty cell (a
    /// statistic not reported in the window) is absent.
    pub stats: BTreeMap<String, f64>,
    pub buffer_size: u64,
    pub updates_per_second: f64,
    pub transitions_per_second: f64,
    pub batches_rejected: u64,
    /// The success rate of an evaluation that finished in the row's window, if one did.
    pub eval_success_rate: Option<f64>,
}

impl CurveRow {
    /// The row's cells in the order of `header(stat_names)`, as `metrics.csv` holds them.
    pub fn cells<S: AsRef<str>>(&self, stat_names: &[S]) -> Vec<String> {
        let mut cells = vec![
            self.env_steps.to_string(),
            self.updates.to_string(),
            format!("{:.2}", self.seconds),
            self.episodes.to_string(),
            format!("{:.4}", self.episode_return),
            format!("{:.4}", self.success_rate),
        ];
        cells.extend(stat_names.iter().map(|name| {
            self.stats
                .get(name.as_ref())
                .map_or(String::new(), |v| format!("{v:.6}"))
        }));
        cells.extend([
            self.buffer_size.to_string(),
            format!("{:.1}", self.updates_per_second),
            format!("{:.1}", self.transitions_per_second),
            self.batches_rejected.to_string(),
            self.eval_success_rate
                .map_or(String::new(), |e| format!("{e:.4}")),
        ]);
        cells
    }

    /// The value of the column named `column` (a fixed one or a statistic); `None` where
    /// the cell is empty or there is no such column.
    pub fn value(&self, column: &str) -> Option<f64> {
        Some(match column {
            "env_steps" => self.env_steps as f64,
            "updates" => self.updates as f64,
            "seconds" => self.seconds,
            "episodes" => self.episodes as f64,
            "train/episode_return" => self.episode_return,
            "train/success_rate" => self.success_rate,
            "buffer_size" => self.buffer_size as f64,
            "updates_per_second" => self.updates_per_second,
            "transitions_per_second" => self.transitions_per_second,
            "batches_rejected" => self.batches_rejected as f64,
            "eval/success_rate" => self.eval_success_rate?,
            stat => *self.stats.get(stat)?,
        })
    }
}

/// A learning curve read from its file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Curve {
    /// The statistics' columns, in the file's order.
    pub stat_names: Vec<String>,
    pub rows: Vec<CurveRow>,
}

impl Curve {
    /// Reads `path` (see the module's note on a last line cut short).
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text).map_err(|why| Error::Csv(format!("{}: {why}", path.display())))
    }

    /// Parses the text of a `metrics.csv`; errors name the line (1 is the header).
    pub fn parse(text: &str) -> std::result::Result<Self, String> {
        // Only whole lines: what follows the last newline is a row still being written.
        let complete = text.rfind('\n').map_or("", |end| &text[..=end]);
        let mut reader = csv::Reader::from_reader(complete.as_bytes());
        let header = reader
            .headers()
            .map_err(|e| e.to_string())?
            .iter()
            .map(str::to_owned)
            .collect::<Vec<_>>();
        let column = |name: &str| {
            header
                .iter()
                .position(|c| c == name)
                .ok_or_else(|| format!("no column {name:?} (header: {})", header.join(",")))
        };
        let fixed: Vec<usize> = LEADING
            .iter()
            .chain(&TRAILING)
            .map(|name| column(name))
            .collect::<std::result::Result<_, _>>()?;
        let stats: Vec<(usize, String)> = header
            .iter()
            .enumerate()
            .filter(|(i, _)| !fixed.contains(i))
            .map(|(i, name)| (i, name.clone()))
            .collect();
        let mut rows = Vec::new();
        for record in reader.records() {
            let record = record.map_err(|e| e.to_string())?;
            let line = record.position().map_or(0, |p| p.line());
            let at = |i: usize| (line, header[i].as_str(), record.get(i).unwrap_or(""));
            let [steps, updates, seconds, episodes, ret, success, buffer, ups, tps, rejected, eval] =
                <[usize; 11]>::try_from(fixed.as_slice()).expect("11 fixed columns");
            rows.push(CurveRow {
                env_steps: number(at(steps))?,
                updates: number(at(updates))?,
                seconds: number(at(seconds))?,
                episodes: number(at(episodes))?,
                episode_return: number(at(ret))?,
                success_rate: number(at(success))?,
                stats: stats
                    .iter()
                    .filter_map(|(i, name)| {
                        let value = optional(at(*i)).transpose()?;
                        Some(value.map(|v| (name.clone(), v)))
                    })
                    .collect::<std::result::Result<_, _>>()?,
                buffer_size: number(at(buffer))?,
                updates_per_second: number(at(ups))?,
                transitions_per_second: number(at(tps))?,
                batches_rejected: number(at(rejected))?,
                eval_success_rate: optional(at(eval))?,
            });
        }
        Ok(Self {
            stat_names: stats.into_iter().map(|(_, name)| name).collect(),
            rows,
        })
    }

    /// One column by name: (env_steps, value) for every row where it has a value; `None`
    /// when the curve has no such column.
    pub fn column(&self, name: &str) -> Option<Vec<(u64, f64)>> {
        let known = LEADING.contains(&name)
            || TRAILING.contains(&name)
            || self.stat_names.iter().any(|s| s == name);
        known.then(|| {
            self.rows
                .iter()
                .filter_map(|row| Some((row.env_steps, row.value(name)?)))
                .collect()
        })
    }

    /// The success rate of the latest evaluation on the curve.
    pub fn latest_eval(&self) -> Option<f64> {
        self.rows.iter().rev().find_map(|row| row.eval_success_rate)
    }
}

/// A cell that must hold a number of type `T`.
fn number<T: std::str::FromStr>(
    (line, column, cell): (u64, &str, &str),
) -> std::result::Result<T, String> {
    cell.parse()
        .map_err(|_| format!("line {line}, column {column:?}: {cell:?} is not a number"))
}

/// A cell that holds a number or is empty.
fn optional(cell: (u64, &str, &str)) -> std::result::Result<Option<f64>, String> {
    if cell.2.is_empty() {
        Ok(None)
    } else {
        number(cell).map(Some)
    }
}

/// An open `metrics.csv`, written a row at a time and flushed after each.
pub struct CurveFile {
    writer: csv::Writer<File>,
    stat_names: Vec<String>,
    /// `header(stat_names)`, made once.
    header: Vec<String>,
    path: PathBuf,
}

impl CurveFile {
    /// Creates (or replaces) `path` with the header for `stat_names` and the rows `kept`.
    pub fn create<S: AsRef<str>>(path: &Path, stat_names: &[S], kept: &[CurveRow]) -> Result<Self> {
        let file = File::create(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        let mut curve = Self {
            writer: csv::Writer::from_writer(file),
            stat_names: stat_names.iter().map(|s| s.as_ref().to_owned()).collect(),
            header: header(stat_names),
            path: path.to_owned(),
        };
        let columns = curve.header.clone();
        curve.record(&columns)?;
        for row in kept {
            curve.append(row)?;
        }
        Ok(curve)
    }

    /// The columns this file was created with.
    pub fn header(&self) -> &[String] {
        &self.header
    }

    /// Appends `row` and flushes it; returns the cells written.
    pub fn append(&mut self, row: &CurveRow) -> Result<Vec<String>> {
        let cells = row.cells(&self.stat_names);
        self.record(&cells)?;
        Ok(cells)
    }

    fn record(&mut self, cells: &[String]) -> Result<()> {
        let bad = |e: &dyn std::fmt::Display| Error::Csv(format!("{}: {e}", self.path.display()));
        self.writer.write_record(cells).map_err(|e| bad(&e))?;
        self.writer.flush().map_err(|e| bad(&e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first rows of a committed SAC curve
    /// (docs/results/reproduction/paper/model-free/runs/sac-torque-continuity0.01-seed1), as
    /// written.
    const SAC: &str = "\
env_steps,updates,seconds,episodes,train/episode_return,train/success_rate,losses/critic,losses/actor,losses/alpha,alpha,entropy,cost_scale,buffer_size,updates_per_second,transitions_per_second,batches_rejected,eval/success_rate
1025,0,0.06,14,-1.0148,0.0714,,,,,,,1025,0.0,17571.1,0,
2011,11,0.23,14,-1.3396,0.0000,2.699996,0.344943,2.821234,0.998187,-0.174095,1.000000,2011,67.0,6007.4,0,
3003,1003,5.09,15,-0.4901,0.2667,0.855091,-6.046357,4.325498,0.862450,2.016797,1.000000,3003,204.1,204.1,0,0.0312
";

    #[test]
    fn a_committed_curve_reads_into_its_fields_and_writes_back_byte_for_byte() {
        let curve = Curve::parse(SAC).unwrap();
        assert_eq!(
            curve.stat_names,
            [
                "losses/critic",
                "losses/actor",
                "losses/alpha",
                "alpha",
                "entropy",
                "cost_scale"
            ]
        );
        let [first, _, third] = curve.rows.as_slice() else {
            panic!("{curve:?}")
        };
        assert_eq!(
            (first.env_steps, first.updates, first.episodes),
            (1025, 0, 14)
        );
        assert_eq!(first.seconds, 0.06);
        assert_eq!(first.success_rate, 0.0714);
        assert!(first.stats.is_empty() && first.eval_success_rate.is_none());
        assert_eq!(third.stats["losses/actor"], -6.046357);
        assert_eq!(third.transitions_per_second, 204.1);
        assert_eq!(third.eval_success_rate, Some(0.0312));
        assert_eq!(
            curve.column("alpha"),
            Some(vec![(2011, 0.998187), (3003, 0.86245)])
        );
        assert_eq!(
            curve.column("updates"),
            Some(vec![(1025, 0.0), (2011, 11.0), (3003, 1003.0)])
        );
        assert_eq!(
            curve.column("eval/success_rate"),
            Some(vec![(3003, 0.0312)])
        );
        assert_eq!(curve.column("losses/value"), None);
        assert_eq!(curve.latest_eval(), Some(0.0312));

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.csv");
        drop(CurveFile::create(&path, &curve.stat_names, &curve.rows).unwrap());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), SAC);
        assert_eq!(Curve::read(&path).unwrap(), curve);
    }

    #[test]
    fn a_last_line_cut_short_is_left_out_and_a_bad_row_before_it_is_an_error() {
        let torn = format!("{SAC}4012,2012,9.");
        assert_eq!(Curve::parse(&torn).unwrap().rows.len(), 3);
        let bad = SAC.replacen("0.23", "soon", 1);
        let why = Curve::parse(&bad).unwrap_err();
        assert_eq!(why, "line 3, column \"seconds\": \"soon\" is not a number");
        let short = SAC.replacen(",0,0.0312", ",0", 1);
        assert!(Curve::parse(&short).is_err());
        let no_eval = SAC.replacen(",eval/success_rate", "", 1);
        let why = Curve::parse(&no_eval).unwrap_err();
        assert!(why.starts_with("no column \"eval/success_rate\""), "{why}");
        // A file with no whole line yet has no header.
        assert!(Curve::parse("env_steps,upd").is_err());
    }
}
