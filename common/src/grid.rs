//! The grid of test targets: a polar grid over the target annulus (the default), or an
//! explicit list.

use crate::config::{EnvConfig, EvalConfig};
use crate::kinematics::{hand_position, norm2, sub2, Vec2};

use crate::{Error, Result};

/// A `--grid` argument: `RINGSxSECTORS` (e.g. `4x8`) or `X,Y;X,Y;...` in metres.
#[derive(Debug, Clone, PartialEq)]
pub enum GridSpec {
    Polar { rings: u32, sectors: u32 },
    Targets(Vec<Vec2>),
}

impl GridSpec {
    pub fn parse(spec: &str) -> Result<Self> {
        let bad = |why: &str| Error::Grid {
            spec: spec.to_owned(),
            why: why.to_owned(),
        };
        let spec_t = spec.trim();
        if let Some((r, s)) = spec_t.split_once('x') {
            let rings: u32 = r
                .trim()
                .parse()
                .map_err(|_| bad("RINGS is not a whole number"))?;
            let sectors: u32 = s
                .trim()
                .parse()
                .map_err(|_| bad("SECTORS is not a whole number"))?;
            if rings == 0 || sectors == 0 {
                return Err(bad("need at least one ring and one sector"));
            }
            return Ok(Self::Polar { rings, sectors });
        }
        let targets = spec_t
            .split(';')
            .map(|pair| {
                let (x, y) = pair
                    .split_once(',')
                    .ok_or_else(|| bad("expected RINGSxSECTORS or X,Y;X,Y;..."))?;
                let parse = |v: &str| -> Result<f64> {
                    v.trim()
                        .parse::<f64>()
                        .ok()
                        .filter(|v| v.is_finite())
                        .ok_or_else(|| bad(&format!("{:?} is not a finite number", v.trim())))
                };
                Ok([parse(x)?, parse(y)?])
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self::Targets(targets))
    }

    /// Write this grid into the config's eval section.
    pub fn apply(self, eval: &mut EvalConfig) {
        match self {
            Self::Polar { rings, sectors } => {
                eval.rings = rings;
                eval.sectors = sectors;
                eval.targets.clear();
            }
            Self::Targets(targets) => eval.targets = targets,
        }
    }
}

/// The test targets of `eval`, and how many grid points were skipped for lying within
/// 2 d_target of the home hand position (too close to be a reach).
pub fn grid_targets(env: &EnvConfig, eval: &EvalConfig) -> (Vec<Vec2>, usize) {
    let candidates: Vec<Vec2> = if eval.targets.is_empty() {
        let [r_in, r_out] = env.target_radii();
        let [a0, a1] = env.target_angle_deg.map(f64::to_radians);
        let (rings, sectors) = (eval.rings as usize, eval.sectors as usize);
        let mut out = Vec::with_capacity(rings * sectors);
        for i in 0..rings {
            let r = r_in + (r_out - r_in) * (i as f64 + 0.5) / rings as f64;
            for j in 0..sectors {
                let a = a0 + (a1 - a0) * (j as f64 + 0.5) / sectors as f64;
                out.push([r * a.cos(), r * a.sin()]);
            }
        }
        out
    } else {
        eval.targets.clone()
    };
    let home = hand_position(&env.link_lengths, &env.home_pose);
    let total = candidates.len();
    let kept: Vec<Vec2> = candidates
        .into_iter()
        .filter(|&t| norm2(sub2(t, home)) >= 2.0 * env.target_tolerance)
        .collect();
    let skipped = total - kept.len();
    (kept, skipped)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_grid_is_four_rings_of_eight() {
        let (targets, skipped) = grid_targets(&EnvConfig::default(), &EvalConfig::default());
        assert_eq!((targets.len(), skipped), (32, 0));
        // First ring at the centre of the first of 4 bands of [0.25, 0.9] m:
        // 0.25 + 0.65 / 8 = 0.33125 m, first sector centre at 180 / 16 = 11.25 degrees.
        let t = targets[0];
        assert!((norm2(t) - 0.33125).abs() < 1e-12);
        assert!((t[1].atan2(t[0]).to_degrees() - 11.25).abs() < 1e-9);
    }

    #[test]
    fn grid_specs_parse_and_bad_ones_say_why() {
        assert_eq!(
            GridSpec::parse("3x5").unwrap(),
            GridSpec::Polar {
                rings: 3,
                sectors: 5
            }
        );
        assert_eq!(
            GridSpec::parse("0.3,0.4; -0.5,0.2").unwrap(),
            GridSpec::Targets(vec![[0.3, 0.4], [-0.5, 0.2]])
        );
        let err = GridSpec::parse("0x5").unwrap_err().to_string();
        assert!(err.contains("at least one ring"), "{err}");
        let err = GridSpec::parse("0.3;0.4").unwrap_err().to_string();
        assert!(err.contains("X,Y"), "{err}");
        let err = GridSpec::parse("0.3,nan").unwrap_err().to_string();
        assert!(err.contains("finite"), "{err}");
    }

    #[test]
    fn targets_at_the_home_position_are_skipped() {
        let env = EnvConfig::default();
        let home = hand_position(&env.link_lengths, &env.home_pose);
        let eval = EvalConfig {
            targets: vec![home, [0.5, 0.3]],
            ..EvalConfig::default()
        };
        assert_eq!(grid_targets(&env, &eval), (vec![[0.5, 0.3]], 1));
    }
}
