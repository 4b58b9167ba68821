//! The scaling loss L(x, a, b) that maps every cost to [0, 1] (SPEC.md, "The loss function").

/// L(x, a, b) = ((x - a) / (b - a))^2 if x <= b, else 1.
///
/// Every cost uses a = 0 and x >= 0, where this equals the paper's printed form; a NaN `x`
/// counts as out of range and costs 1, so a corrupt value can never lower the penalty.
pub fn loss(x: f64, a: f64, b: f64) -> f64 {
    if x <= b {
        let u = (x - a) / (b - a);
        (u * u).min(1.0)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::loss;

    #[test]
    fn loss_is_zero_at_a_and_one_at_b() {
        assert_eq!(loss(0.0, 0.0, 2.0), 0.0);
        assert_eq!(loss(2.0, 0.0, 2.0), 1.0);
    }

    #[test]
    fn loss_is_quadratic_inside_and_saturates_outside() {
        // (0.5 / 2)^2 = 0.0625
        assert_eq!(loss(0.5, 0.0, 2.0), 0.0625);
        // x beyond b: 1, however far.
        assert_eq!(loss(7.0, 0.0, 2.0), 1.0);
        // a != 0: ((1.5 - 1) / (3 - 1))^2 = 0.0625
        assert_eq!(loss(1.5, 1.0, 3.0), 0.0625);
    }

    #[test]
    fn loss_of_nan_is_the_maximum() {
        assert_eq!(loss(f64::NAN, 0.0, 1.0), 1.0);
    }
}
