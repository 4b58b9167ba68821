//! Spectral arc length (SPARC) of a speed profile, after Balasubramanian et al. (2015),
//! "On the analysis of movement smoothness", J. NeuroEng. Rehabil. 12:112.

use rustfft::{num_complex::Complex, FftPlanner};

/// SPARC of `speed` sampled at `sample_rate` Hz: zero-pad to
/// nfft = 2^(ceil(log2 N) + padding_level), take the FFT magnitude normalised by its maximum
/// (the 0 Hz value for a non-negative profile), keep frequencies up to `cutoff_hz`, shrink the
/// band to run from the first to the last frequency whose magnitude reaches
/// `amplitude_threshold` (as the reference code does), and return
/// -sum sqrt((df / (f_last - f_first))^2 + dM^2) over that band. The value is negative; larger
/// magnitudes are less smooth. `None` for a profile with no movement.
pub fn spectral_arc_length(
    speed: &[f64],
    sample_rate: f64,
    cutoff_hz: f64,
    amplitude_threshold: f64,
    padding_level: u32,
) -> Option<f64> {
    if speed.len() < 2 || !sample_rate.is_finite() || sample_rate <= 0.0 {
        return None;
    }
    let bits = (speed.len() as f64).log2().ceil() as u32 + padding_level;
    let nfft = 1usize << bits;
    let mut buffer: Vec<Complex<f64>> = speed
        .iter()
        .map(|&s| Complex::new(s, 0.0))
        .chain(std::iter::repeat(Complex::new(0.0, 0.0)))
        .take(nfft)
        .collect();
    FftPlanner::new()
        .plan_fft_forward(nfft)
        .process(&mut buffer);

    let df = sample_rate / nfft as f64;
    let in_band = ((cutoff_hz / df).floor() as usize + 1).min(nfft);
    let magnitude: Vec<f64> = buffer[..nfft].iter().map(|c| c.norm()).collect();
    let peak = magnitude.iter().cloned().fold(0.0, f64::max);
    if peak <= 0.0 {
        return None;
    }
    let band: Vec<f64> = magnitude[..in_band].iter().map(|m| m / peak).collect();
    let first = band.iter().position(|&m| m >= amplitude_threshold)?;
    let last = band.iter().rposition(|&m| m >= amplitude_threshold)?;
    if last == first {
        return Some(0.0);
    }
    let width = (last - first) as f64 * df;
    let arc: f64 = band[first..=last]
        .windows(2)
        .map(|w| ((df / width).powi(2) + (w[1] - w[0]).powi(2)).sqrt())
        .sum();
    Some(-arc)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minimum-jerk speed for a unit move in 1 s: 30 t^2 (1 - t)^2.
    fn minimum_jerk(n: usize, fs: f64, offset_s: f64) -> Vec<f64> {
        (0..n)
            .map(|k| {
                let t = k as f64 / fs - offset_s;
                if (0.0..=1.0).contains(&t) {
                    30.0 * t * t * (1.0 - t) * (1.0 - t)
                } else {
                    0.0
                }
            })
            .collect()
    }

    // Expected values from the reference implementation of Balasubramanian et al. (numpy),
    // run on the same profiles:
    //   t = arange(0, 101) / 100; sparc(30 t^2 (1 - t)^2, 100)  -> -1.4058293244214652
    //   two such bumps back to back, 201 samples at 100 Hz      -> -2.244545458387627

    #[test]
    fn sparc_of_a_minimum_jerk_profile_matches_the_reference() {
        let v = minimum_jerk(101, 100.0, 0.0);
        let s = spectral_arc_length(&v, 100.0, 10.0, 0.05, 4).unwrap();
        assert!((s - -1.4058293244214652).abs() < 1e-9, "{s}");
    }

    #[test]
    fn sparc_of_two_bumps_is_less_smooth() {
        let v: Vec<f64> = minimum_jerk(201, 100.0, 0.0)
            .iter()
            .zip(minimum_jerk(201, 100.0, 1.0))
            .map(|(a, b)| a + b)
            .collect();
        let s = spectral_arc_length(&v, 100.0, 10.0, 0.05, 4).unwrap();
        assert!((s - -2.244545458387627).abs() < 1e-9, "{s}");
    }

    #[test]
    fn sparc_of_no_movement_is_none() {
        assert_eq!(spectral_arc_length(&[0.0; 50], 25.0, 10.0, 0.05, 4), None);
    }
}
