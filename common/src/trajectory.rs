//! A recorded trajectory, from the simulator or a person's motion capture, and its CSV form.
//!
//! CSV: a header, then one row per sample. `t,x,y` are required (s, m); `vx,vy` (m/s),
//! `qd1..qdN` (rad/s) and `a1..aN` (actions) are optional. Row k holds the state at t_k and the
//! action that drove the arm there, so row 0 holds the zero "previous action" of a reset and
//! the control metrics read rows 1 onward.

use crate::env::Observation;
use crate::kinematics::Vec2;
use crate::{Error, Result};

/// Columns of samples; optional columns are `None` when the source did not record them.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    /// Sample times (s), strictly increasing.
    pub time: Vec<f64>,
    /// Hand positions (m).
    pub position: Vec<Vec2>,
    /// Hand velocities (m/s).
    pub velocity: Option<Vec<Vec2>>,
    /// Joint velocities (rad/s), one row per sample.
    pub joint_velocity: Option<Vec<Vec<f64>>>,
    /// Actions, one row per sample (row 0: the zero previous action of a reset).
    pub action: Option<Vec<Vec<f64>>>,
}

impl Trajectory {
    /// An empty trajectory that will record every column the simulator has.
    pub fn for_simulation(capacity: usize) -> Self {
        Self {
            time: Vec::with_capacity(capacity),
            position: Vec::with_capacity(capacity),
            velocity: Some(Vec::with_capacity(capacity)),
            joint_velocity: Some(Vec::with_capacity(capacity)),
            action: Some(Vec::with_capacity(capacity)),
        }
    }

    /// Record the state of `obs` at time `t` (s).
    pub fn push_observation(&mut self, t: f64, obs: &Observation) {
        self.time.push(t);
        self.position.push(obs.x);
        if let Some(v) = &mut self.velocity {
            v.push(obs.v);
        }
        if let Some(qd) = &mut self.joint_velocity {
            qd.push(obs.joint_velocities.to_vec());
        }
        if let Some(a) = &mut self.action {
            a.push(obs.prev_action.to_vec());
        }
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// The CSV form described in the module docs.
    pub fn to_csv(&self) -> String {
        let n_joints = self
            .joint_velocity
            .as_ref()
            .and_then(|q| q.first())
            .map_or(0, Vec::len);
        let n_actions = self
            .action
            .as_ref()
            .and_then(|a| a.first())
            .map_or(0, Vec::len);
        let mut header = vec!["t".to_owned(), "x".to_owned(), "y".to_owned()];
        if self.velocity.is_some() {
            header.extend(["vx".to_owned(), "vy".to_owned()]);
        }
        header.extend((1..=n_joints).map(|j| format!("qd{j}")));
        header.extend((1..=n_actions).map(|j| format!("a{j}")));
        // Into memory: neither the writer nor the Vec can fail.
        let mut out = csv::Writer::from_writer(Vec::new());
        out.write_record(&header).expect("writing to memory");
        for k in 0..self.len() {
            let mut row = vec![self.time[k], self.position[k][0], self.position[k][1]];
            if let Some(v) = &self.velocity {
                row.extend(v[k]);
            }
            if let Some(qd) = &self.joint_velocity {
                row.extend(&qd[k]);
            }
            if let Some(a) = &self.action {
                row.extend(&a[k]);
            }
            // `+ 0.0` turns -0 into 0, which reads better in a CSV.
            out.write_record(row.iter().map(|value| (value + 0.0).to_string()))
                .expect("writing to memory");
        }
        let bytes = out.into_inner().expect("flushing to memory");
        String::from_utf8(bytes).expect("numbers and ASCII column names are UTF-8")
    }

    /// Parse the CSV form. Errors name the line (1 is the header) or the column.
    pub fn from_csv(text: &str) -> Result<Self> {
        // Flexible: a row of the wrong length gets this module's message, with its line.
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .flexible(true)
            .from_reader(text.as_bytes());
        let header = reader
            .headers()
            .map_err(|e| Error::Csv(e.to_string()))?
            .clone();
        let columns = Columns::of(&header)?;
        let mut traj = Self {
            velocity: columns.velocity.map(|_| Vec::new()),
            joint_velocity: (!columns.joint_velocity.is_empty()).then(Vec::new),
            action: (!columns.action.is_empty()).then(Vec::new),
            ..Self::default()
        };
        for record in reader.records() {
            let record = record.map_err(|e| Error::Csv(e.to_string()))?;
            columns.push_row(&record, &mut traj)?;
        }
        if traj.len() < 3 {
            return Err(Error::Csv(format!(
                "{} data rows: the metrics need at least 3",
                traj.len()
            )));
        }
        Ok(traj)
    }
}

/// Where each of a trajectory CSV's columns is, from its header.
struct Columns {
    names: Vec<String>,
    time: usize,
    position: [usize; 2],
    velocity: Option<[usize; 2]>,
    joint_velocity: Vec<usize>,
    action: Vec<usize>,
}

impl Columns {
    /// The columns of `header`: `t,x,y` required, `vx,vy` together, `qd1..` and `a1..`
    /// numbered from 1, nothing else.
    fn of(header: &csv::StringRecord) -> Result<Self> {
        if header.iter().all(str::is_empty) {
            return Err(Error::Csv(
                "empty file: expected a header such as t,x,y".into(),
            ));
        }
        let names: Vec<String> = header.iter().map(str::to_owned).collect();
        let joined = names.join(",");
        let find = |name: &str| names.iter().position(|c| c == name);
        let required = |name: &str| {
            find(name).ok_or_else(|| {
                Error::Csv(format!(
                    "missing required column '{name}' (header: {joined})"
                ))
            })
        };
        let (time, x, y) = (required("t")?, required("x")?, required("y")?);
        let velocity = match (find("vx"), find("vy")) {
            (Some(a), Some(b)) => Some([a, b]),
            (None, None) => None,
            _ => return Err(Error::Csv("columns 'vx' and 'vy' come together".into())),
        };
        let numbered = |prefix: &str| -> Vec<usize> {
            (1..).map_while(|j| find(&format!("{prefix}{j}"))).collect()
        };
        let columns = Self {
            time,
            position: [x, y],
            velocity,
            joint_velocity: numbered("qd"),
            action: numbered("a"),
            names,
        };
        for (i, c) in columns.names.iter().enumerate() {
            let known = [time, x, y].contains(&i)
                || velocity.is_some_and(|v| v.contains(&i))
                || columns.joint_velocity.contains(&i)
                || columns.action.contains(&i);
            if !known {
                return Err(Error::Csv(format!(
                    "unknown column '{c}': expected t,x,y and optionally vx,vy, qd1..qdN, a1..aN"
                )));
            }
        }
        Ok(columns)
    }

    /// Appends the sample of `record` to `traj`: every cell a finite number, time increasing.
    fn push_row(&self, record: &csv::StringRecord, traj: &mut Trajectory) -> Result<()> {
        let line = record.position().map_or(0, |p| p.line());
        if record.len() != self.names.len() {
            return Err(Error::Csv(format!(
                "line {line}: {} cells, but the header has {} columns",
                record.len(),
                self.names.len()
            )));
        }
        let cell = |c: usize| -> Result<f64> {
            let text = &record[c];
            let value: f64 = text.parse().map_err(|_| {
                Error::Csv(format!(
                    "line {line}, column '{}': {text:?} is not a number",
                    self.names[c]
                ))
            })?;
            if value.is_finite() {
                Ok(value)
            } else {
                Err(Error::Csv(format!(
                    "line {line}, column '{}': {value} is not finite",
                    self.names[c]
                )))
            }
        };
        let t = cell(self.time)?;
        if let Some(&prev) = traj.time.last() {
            if t <= prev {
                return Err(Error::Csv(format!(
                    "line {line}, column 't': time {t} does not increase (previous {prev})"
                )));
            }
        }
        traj.time.push(t);
        traj.position
            .push([cell(self.position[0])?, cell(self.position[1])?]);
        if let (Some(v), Some([a, b])) = (&mut traj.velocity, self.velocity) {
            v.push([cell(a)?, cell(b)?]);
        }
        if let Some(qd) = &mut traj.joint_velocity {
            qd.push(
                self.joint_velocity
                    .iter()
                    .map(|&c| cell(c))
                    .collect::<Result<_>>()?,
            );
        }
        if let Some(act) = &mut traj.action {
            act.push(
                self.action
                    .iter()
                    .map(|&c| cell(c))
                    .collect::<Result<_>>()?,
            );
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_round_trips_every_column() {
        let traj = Trajectory {
            time: vec![0.0, 0.04, 0.08],
            position: vec![[0.0, 0.5], [0.01, 0.5], [0.03, 0.49]],
            velocity: Some(vec![[0.0, 0.0], [0.25, 0.0], [0.5, -0.25]]),
            joint_velocity: Some(vec![vec![0.0; 3], vec![0.1, 0.2, 0.3], vec![0.2, 0.1, 0.0]]),
            action: Some(vec![
                vec![0.0; 3],
                vec![1.0, -1.0, 0.5],
                vec![0.5, 0.5, 0.5],
            ]),
        };
        let csv = traj.to_csv();
        assert!(
            csv.starts_with("t,x,y,vx,vy,qd1,qd2,qd3,a1,a2,a3\n"),
            "{csv}"
        );
        assert_eq!(Trajectory::from_csv(&csv).unwrap(), traj);
    }

    #[test]
    fn minimal_csv_has_no_optional_columns() {
        let traj = Trajectory::from_csv("t,x,y\n0,0,0\n0.1,0.1,0\n0.2,0.2,0\n").unwrap();
        assert_eq!(traj.len(), 3);
        assert!(traj.velocity.is_none() && traj.joint_velocity.is_none() && traj.action.is_none());
    }

    /// As the hand-split reader before the `csv` crate took: cells trimmed, CRLF line ends
    /// and blank lines allowed.
    #[test]
    fn padded_cells_crlf_and_blank_lines_read_as_before() {
        let traj = Trajectory::from_csv(" t , x , y \r\n0,0,0\r\n\r\n0.1, 0.1 ,0\r\n0.2,0.2,0\r\n")
            .unwrap();
        assert_eq!(traj.time, [0.0, 0.1, 0.2]);
        assert_eq!(traj.position[1], [0.1, 0.0]);
    }

    fn error(csv: &str) -> String {
        Trajectory::from_csv(csv).unwrap_err().to_string()
    }

    #[test]
    fn malformed_csv_errors_name_the_line_or_column() {
        assert_eq!(
            error("t,x\n0,0\n"),
            "missing required column 'y' (header: t,x)"
        );
        assert_eq!(
            error("t,x,y\n0,0,0\n0.1,abc,0\n0.2,0,0\n"),
            "line 3, column 'x': \"abc\" is not a number"
        );
        assert_eq!(
            error("t,x,y\n0,0,0\n0.1,0,0\n0.1,0,0\n"),
            "line 4, column 't': time 0.1 does not increase (previous 0.1)"
        );
        assert_eq!(
            error("t,x,y\n0,0,0\n0.1,0,0\n"),
            "2 data rows: the metrics need at least 3"
        );
        assert_eq!(
            error("t,x,y\n0,0,0\n0.1,0\n"),
            "line 3: 2 cells, but the header has 3 columns"
        );
        assert!(error("t,x,y,z\n").contains("unknown column 'z'"));
        assert!(error("t,x,y\n0,0,NaN\n").contains("not finite"));
    }
}
