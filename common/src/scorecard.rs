//! Scorecards in the layout of the paper's Table 1: one row per agent, each metric as
//! `[min, max] ~ mean` over the grid of test targets, with the human reference row.
//!
//! JSON: `{"rows": [{"agent": "...", "episodes": N, "success_rate": F,
//! "metrics": {"<name>": {"min": F, "max": F, "mean": F} | null, ...}}, ...]}` with the
//! metric names of [`METRIC_NAMES`] in the paper's order.

use std::fmt::Write as _;

use crate::metrics::{Metrics, METRIC_NAMES};
use serde::de::Error as _;
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Range and mean of one metric over a row's episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    pub min: f64,
    pub max: f64,
    pub mean: f64,
}

impl Stat {
    /// The statistic of the present values; `None` when there are none.
    pub fn of(values: impl Iterator<Item = f64>) -> Option<Self> {
        let (mut min, mut max, mut sum, mut n) = (f64::INFINITY, f64::NEG_INFINITY, 0.0, 0usize);
        for v in values {
            min = min.min(v);
            max = max.max(v);
            sum += v;
            n += 1;
        }
        (n > 0).then(|| Self {
            min,
            max,
            mean: sum / n as f64,
        })
    }

    /// A single reference value.
    pub fn exact(v: f64) -> Self {
        Self {
            min: v,
            max: v,
            mean: v,
        }
    }
}

/// One statistic per metric, in [`METRIC_NAMES`] order; serialised as a JSON object.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MetricTable(pub [Option<Stat>; 10]);

impl MetricTable {
    /// Summarise many episodes' metrics.
    pub fn summarise<'a>(metrics: impl Iterator<Item = &'a Metrics> + Clone) -> Self {
        Self(std::array::from_fn(|i| {
            Stat::of(metrics.clone().filter_map(|m| m.as_array()[i]))
        }))
    }

    pub fn get(&self, name: &str) -> Option<Stat> {
        METRIC_NAMES
            .iter()
            .position(|n| *n == name)
            .and_then(|i| self.0[i])
    }
}

impl Serialize for MetricTable {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(METRIC_NAMES.len()))?;
        for (name, stat) in METRIC_NAMES.iter().zip(&self.0) {
            map.serialize_entry(name, stat)?;
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for MetricTable {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let map = std::collections::BTreeMap::<String, Option<Stat>>::deserialize(d)?;
        if let Some(unknown) = map.keys().find(|k| !METRIC_NAMES.contains(&k.as_str())) {
            return Err(D::Error::custom(format!("unknown metric {unknown:?}")));
        }
        Ok(Self(std::array::from_fn(|i| {
            map.get(METRIC_NAMES[i]).copied().flatten()
        })))
    }
}

/// One agent's row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub agent: String,
    pub episodes: usize,
    /// Fraction of episodes that reached the target; `None` for the human reference.
    pub success_rate: Option<f64>,
    pub metrics: MetricTable,
}

impl Row {
    /// The human reference row: the legible values of the paper's Table 1 (SPEC.md), single
    /// values rather than ranges; the rest are unknown.
    pub fn human() -> Self {
        let mut table = MetricTable::default();
        for (name, value) in [
            ("normalised_duration", 0.36),
            ("distance_to_direct_path", 0.12),
            ("normalised_path_length", 1.2),
            ("velocity_peaks", 1.25),
        ] {
            let i = METRIC_NAMES
                .iter()
                .position(|n| *n == name)
                .expect("known name");
            table.0[i] = Some(Stat::exact(value));
        }
        Self {
            agent: "human".to_owned(),
            episodes: 0,
            success_rate: None,
            metrics: table,
        }
    }
}

/// The agents of the reference rows: the human row, and the random policy an evaluation
/// scores beside its agent. Every other row is a scored agent's.
pub const REFERENCE_AGENTS: [&str; 2] = ["human", "random"];

/// A scorecard: the human row first, then the evaluated rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scorecard {
    pub rows: Vec<Row>,
}

/// Column headings of the Markdown table, the paper's names for each metric.
pub const METRIC_HEADINGS: [&str; 10] = [
    "norm. duration (s/m)",
    "dist. to direct path (m)",
    "norm. path length",
    "velocity variation (m/s)",
    "velocity peaks",
    "jerk variation",
    "spectral arc length",
    "joint variation (rad/s)",
    "control mean",
    "control variation",
];

impl Scorecard {
    /// A scorecard with the human row and `rows` after it.
    pub fn with_human(rows: impl IntoIterator<Item = Row>) -> Self {
        Self {
            rows: std::iter::once(Row::human()).chain(rows).collect(),
        }
    }

    pub fn row(&self, agent: &str) -> Option<&Row> {
        self.rows.iter().find(|r| r.agent == agent)
    }

    /// The first row of an agent that is not a reference (the trained or planning agent's).
    pub fn scored_row(&self) -> Option<&Row> {
        self.rows
            .iter()
            .find(|r| !REFERENCE_AGENTS.contains(&r.agent.as_str()))
    }

    /// The Markdown table: one row per agent, `[min, max] ~ mean` per metric.
    pub fn to_markdown(&self) -> String {
        let mut out = String::from("| agent | episodes | success |");
        for h in METRIC_HEADINGS {
            write!(out, " {h} |").expect("String write");
        }
        out.push_str("\n|---|---:|---:|");
        out.push_str(&"---|".repeat(METRIC_HEADINGS.len()));
        out.push('\n');
        for row in &self.rows {
            let success = row
                .success_rate
                .map_or("-".to_owned(), |s| format!("{:.1}%", 100.0 * s));
            let episodes = if row.episodes == 0 {
                "-".to_owned()
            } else {
                row.episodes.to_string()
            };
            write!(out, "| {} | {episodes} | {success} |", row.agent).expect("String write");
            for stat in &row.metrics.0 {
                let cell = match stat {
                    None => String::new(),
                    Some(s) if s.min == s.max => sig(s.mean),
                    Some(s) => format!("[{}, {}] ~ {}", sig(s.min), sig(s.max), sig(s.mean)),
                };
                write!(out, " {cell} |").expect("String write");
            }
            out.push('\n');
        }
        out
    }
}

/// Three significant digits, without exponent notation for table-sized values.
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (2 - v.abs().log10().floor() as i32).clamp(0, 6) as usize;
    format!("{v:.digits$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scored_row_is_the_first_that_is_not_a_reference() {
        let row = |agent: &str| Row {
            agent: agent.into(),
            episodes: 32,
            success_rate: Some(1.0),
            metrics: MetricTable::default(),
        };
        let card = Scorecard::with_human([row("random"), row("sac-crossq"), row("scripted")]);
        assert_eq!(
            card.scored_row().map(|r| r.agent.as_str()),
            Some("sac-crossq")
        );
        let references = Scorecard::with_human([row("random")]);
        assert!(references.scored_row().is_none());
    }

    #[test]
    fn stat_is_range_and_mean() {
        let s = Stat::of([2.0, 4.0, 9.0].into_iter()).unwrap();
        assert_eq!((s.min, s.max, s.mean), (2.0, 9.0, 5.0));
        assert_eq!(Stat::of(std::iter::empty()), None);
    }

    #[test]
    fn json_has_the_documented_shape() {
        let card = Scorecard::with_human([]);
        let json: serde_json::Value = serde_json::to_value(&card).unwrap();
        let human = &json["rows"][0];
        assert_eq!(human["agent"], "human");
        assert_eq!(human["metrics"]["normalised_path_length"]["mean"], 1.2);
        assert!(human["metrics"]["jerk_variation"].is_null());
        let names: Vec<&String> = human["metrics"].as_object().unwrap().keys().collect();
        assert_eq!(names.len(), 10);
        let back: Scorecard = serde_json::from_value(json).unwrap();
        assert_eq!(back, card);
    }

    #[test]
    fn markdown_cells_read_min_max_mean() {
        let mut table = MetricTable::default();
        table.0[2] = Some(Stat {
            min: 1.01,
            max: 1.5,
            mean: 1.234,
        });
        let card = Scorecard::with_human([Row {
            agent: "scripted".into(),
            episodes: 32,
            success_rate: Some(1.0),
            metrics: table,
        }]);
        let md = card.to_markdown();
        assert!(md.contains("| scripted | 32 | 100.0% |"), "{md}");
        assert!(md.contains("[1.01, 1.50] ~ 1.23"), "{md}");
        assert!(
            md.contains("| human | - | - | 0.360 | 0.120 | 1.20 |"),
            "{md}"
        );
    }

    #[test]
    fn significant_digits() {
        assert_eq!(sig(123.456), "123");
        assert_eq!(sig(0.012345), "0.0123");
        assert_eq!(sig(4.0), "4.00");
    }
}
