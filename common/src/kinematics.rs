//! Planar kinematics and dynamics of the 3-link arm: forward kinematics, the hand Jacobian and
//! the joint-space mass matrix. Joint i turns about +z; link i's absolute angle is
//! phi_i = q_1 + ... + q_i and the hand is at x = sum_i l_i (cos phi_i, sin phi_i).

use crate::N_JOINTS;

pub type Vec2 = [f64; 2];
pub type Joints = [f64; N_JOINTS];

pub fn sub2(a: Vec2, b: Vec2) -> Vec2 {
    [a[0] - b[0], a[1] - b[1]]
}

pub fn norm2(a: Vec2) -> f64 {
    a[0].hypot(a[1])
}

/// The z component of the cross product of two plane vectors.
pub fn cross2(a: Vec2, b: Vec2) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Absolute link angles phi_i = q_1 + ... + q_i.
fn absolute_angles(q: &Joints) -> Joints {
    let mut phi = [0.0; N_JOINTS];
    let mut acc = 0.0;
    for (p, qi) in phi.iter_mut().zip(q) {
        acc += qi;
        *p = acc;
    }
    phi
}

/// Positions of the joints and the hand: `points[0]` is the base (origin), `points[3]` the hand.
pub fn joint_positions(lengths: &Joints, q: &Joints) -> [Vec2; N_JOINTS + 1] {
    let phi = absolute_angles(q);
    let mut points = [[0.0; 2]; N_JOINTS + 1];
    for i in 0..N_JOINTS {
        points[i + 1] = [
            points[i][0] + lengths[i] * phi[i].cos(),
            points[i][1] + lengths[i] * phi[i].sin(),
        ];
    }
    points
}

/// The hand position.
pub fn hand_position(lengths: &Joints, q: &Joints) -> Vec2 {
    joint_positions(lengths, q)[N_JOINTS]
}

/// The 2x3 hand Jacobian dx/dq, as rows `[dx/dq, dy/dq]`. Column j sums the links from j on:
/// dx/dq_j = -sum_{i>=j} l_i sin phi_i, dy/dq_j = sum_{i>=j} l_i cos phi_i.
pub fn hand_jacobian(lengths: &Joints, q: &Joints) -> [Joints; 2] {
    let phi = absolute_angles(q);
    let mut jac = [[0.0; N_JOINTS]; 2];
    for j in 0..N_JOINTS {
        for i in j..N_JOINTS {
            jac[0][j] -= lengths[i] * phi[i].sin();
            jac[1][j] += lengths[i] * phi[i].cos();
        }
    }
    jac
}

/// Hand velocity v = J(q) qdot (m/s).
pub fn hand_velocity(lengths: &Joints, q: &Joints, qdot: &Joints) -> Vec2 {
    let jac = hand_jacobian(lengths, q);
    [dot(&jac[0], qdot), dot(&jac[1], qdot)]
}

/// The velocity-product term Jdot(q, qdot) qdot of the hand acceleration
/// xddot = J qddot + Jdot qdot: -sum_i l_i omega_i^2 (cos phi_i, sin phi_i), with
/// omega_i = qdot_1 + ... + qdot_i.
pub fn hand_jacobian_dot_qdot(lengths: &Joints, q: &Joints, qdot: &Joints) -> Vec2 {
    let phi = absolute_angles(q);
    let omega = absolute_angles(qdot);
    let mut out = [0.0; 2];
    for i in 0..N_JOINTS {
        let w2 = omega[i] * omega[i];
        out[0] -= lengths[i] * w2 * phi[i].cos();
        out[1] -= lengths[i] * w2 * phi[i].sin();
    }
    out
}

/// The joint-space mass matrix M(q) of the arm with each link a uniform rod of mass m_i and
/// inertia m_i l_i^2 / 12 about its centre: M = sum_i m_i Jc_i^T Jc_i + I_i Jw_i^T Jw_i, with
/// Jc_i the Jacobian of link i's centre and Jw_i = (1, .., 1, 0, ..) (ones up to i).
pub fn mass_matrix(lengths: &Joints, masses: &Joints, q: &Joints) -> [Joints; N_JOINTS] {
    let phi = absolute_angles(q);
    let mut m = [[0.0; N_JOINTS]; N_JOINTS];
    for i in 0..N_JOINTS {
        // Jacobian of the centre of link i: links before i count whole, link i counts half.
        let mut jc = [[0.0; N_JOINTS]; 2];
        for j in 0..=i {
            for k in j..=i {
                let l = if k == i { lengths[k] / 2.0 } else { lengths[k] };
                jc[0][j] -= l * phi[k].sin();
                jc[1][j] += l * phi[k].cos();
            }
        }
        let inertia = masses[i] * lengths[i] * lengths[i] / 12.0;
        for a in 0..=i {
            for b in 0..=i {
                m[a][b] += masses[i] * (jc[0][a] * jc[0][b] + jc[1][a] * jc[1][b]) + inertia;
            }
        }
    }
    m
}

pub fn dot(a: &Joints, b: &Joints) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    const L: Joints = [0.4, 0.35, 0.25];

    fn close(a: Vec2, b: Vec2) -> bool {
        (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12
    }

    #[test]
    fn forward_kinematics_at_known_poses() {
        // Straight along +x: the hand at the full reach, 1.0 m.
        assert!(close(hand_position(&L, &[0.0; 3]), [1.0, 0.0]));
        // Shoulder at 90 degrees: straight along +y.
        assert!(close(hand_position(&L, &[FRAC_PI_2, 0.0, 0.0]), [0.0, 1.0]));
        // Elbow at 90 degrees: 0.4 along x, then 0.35 + 0.25 = 0.6 along y.
        assert!(close(hand_position(&L, &[0.0, FRAC_PI_2, 0.0]), [0.4, 0.6]));
        // Elbow and wrist at 90 degrees each: (0.4, 0.35), then 0.25 back along -x.
        assert!(close(
            hand_position(&L, &[0.0, FRAC_PI_2, FRAC_PI_2]),
            [0.15, 0.35]
        ));
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let q = [0.35, 1.7, 0.6];
        let jac = hand_jacobian(&L, &q);
        let h = 1e-6;
        for j in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[j] += h;
            qm[j] -= h;
            let (p, m) = (hand_position(&L, &qp), hand_position(&L, &qm));
            for r in 0..2 {
                let fd = (p[r] - m[r]) / (2.0 * h);
                assert!((jac[r][j] - fd).abs() < 1e-8, "J[{r}][{j}]");
            }
        }
    }

    #[test]
    fn jacobian_dot_matches_finite_differences() {
        // d/dt (J(q) qdot) at fixed qdot equals Jdot qdot.
        let (q, qdot) = ([0.3, 1.2, -0.4], [0.7, -1.1, 2.0]);
        let h = 1e-6;
        let step = |s: f64| {
            let qs = [q[0] + s * qdot[0], q[1] + s * qdot[1], q[2] + s * qdot[2]];
            hand_velocity(&L, &qs, &qdot)
        };
        let (p, m) = (step(h), step(-h));
        let analytic = hand_jacobian_dot_qdot(&L, &q, &qdot);
        for r in 0..2 {
            assert!((analytic[r] - (p[r] - m[r]) / (2.0 * h)).abs() < 1e-7);
        }
    }

    #[test]
    fn mass_matrix_of_a_straight_arm() {
        // Straight arm, one link: M = m l^2 / 4 + m l^2 / 12 = m l^2 / 3.
        let m = mass_matrix(&[1.0, 1e-9, 1e-9], &[3.0, 1e-9, 1e-9], &[0.0; 3]);
        assert!((m[0][0] - 1.0).abs() < 1e-6, "{m:?}");
        // Two unit rods of 1 kg, straight: M11 = 1/3 + (1.5^2 + 1/12) = 2.6667;
        // M12 = 1 * 1.5 * 0.5 + 1/12 = 0.8333; M22 = 1/3.
        let m = mass_matrix(&[1.0, 1.0, 1e-9], &[1.0, 1.0, 1e-9], &[0.0; 3]);
        assert!((m[0][0] - 8.0 / 3.0).abs() < 1e-6, "{m:?}");
        assert!((m[0][1] - 5.0 / 6.0).abs() < 1e-6, "{m:?}");
        assert!((m[1][1] - 1.0 / 3.0).abs() < 1e-6, "{m:?}");
    }
}
