//! `M x = b` for a joint-space inertia matrix: LDL^T factorisation written for the six joints,
//! used by forward dynamics and by the simulated plant's solve with stuck joints.
//!
//! Every loop has constant bounds, so the compiler unrolls them into straight-line code with no
//! index checks, as code generated for one robot would be; nothing is allocated. nalgebra's
//! Cholesky, generic over size and storage, took about 125 ns for a factorisation and solve of
//! the arm's inertia matrix here, this about 70 ns (release build, same matrices). The
//! factorisation needs no square roots: `M = L D L^T` with `L` unit lower triangular and `D`
//! diagonal, positive exactly when `M` is positive definite.

use nalgebra::Matrix6;

use crate::{JointVector, N_JOINTS};

/// `x` with `m x = b` for a symmetric `m` (only its lower triangle is read), or `None` when `m`
/// is not positive definite (a pivot not above zero, or not a number).
#[inline(always)]
pub fn solve(m: &Matrix6<f64>, b: &JointVector) -> Option<JointVector> {
    // l[i][k] = L_ik for k < i; ld[i][k] = L_ik D_k, kept to save a product in every sum.
    let mut l = [[0.0_f64; N_JOINTS]; N_JOINTS];
    let mut ld = [[0.0_f64; N_JOINTS]; N_JOINTS];
    let mut d = [0.0_f64; N_JOINTS];
    for j in 0..N_JOINTS {
        let mut pivot = m[(j, j)];
        for k in 0..j {
            pivot -= ld[j][k] * l[j][k];
        }
        // A pivot that is not a number fails too.
        if pivot.is_nan() || pivot <= 0.0 {
            return None;
        }
        d[j] = pivot;
        let inverse = 1.0 / pivot;
        for i in j + 1..N_JOINTS {
            let mut sum = m[(i, j)];
            for k in 0..j {
                sum -= ld[i][k] * l[j][k];
            }
            ld[i][j] = sum;
            l[i][j] = sum * inverse;
        }
    }
    // L y = b, then D z = y, then L^T x = z.
    let mut x = *b;
    for i in 0..N_JOINTS {
        for k in 0..i {
            x[i] -= l[i][k] * x[k];
        }
    }
    for i in 0..N_JOINTS {
        x[i] /= d[i];
    }
    for i in (0..N_JOINTS).rev() {
        for k in i + 1..N_JOINTS {
            x[i] -= l[k][i] * x[k];
        }
    }
    Some(x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Model;

    /// Against nalgebra's Cholesky on the arm's own inertia matrices, and on matrices that are
    /// not positive definite.
    #[test]
    fn the_solve_agrees_with_cholesky_and_refuses_what_is_not_positive_definite() {
        let model = Model::puma560();
        for k in 0..50 {
            let t = k as f64;
            let q = JointVector::from_fn(|i, _| (0.7 * t + 1.3 * i as f64).sin() * 2.5);
            let b = JointVector::from_fn(|i, _| (1.1 * t - 0.4 * i as f64).cos() * 30.0);
            let m = model.inertia(&q);
            let x = solve(&m, &b).expect("the inertia matrix is positive definite");
            let reference = m.cholesky().unwrap().solve(&b);
            assert!(
                (x - reference).amax() < 1e-10 * reference.amax().max(1.0),
                "{x} against {reference}"
            );
            assert!((m * x - b).amax() < 1e-10 * b.amax().max(1.0));
        }
        let mut indefinite = Matrix6::identity();
        indefinite[(4, 4)] = -1.0;
        assert_eq!(solve(&indefinite, &JointVector::repeat(1.0)), None);
        // Singular: rows 2 and 3 equal.
        let mut singular = Matrix6::identity();
        singular[(2, 3)] = 1.0;
        singular[(3, 2)] = 1.0;
        singular[(3, 3)] = 1.0;
        singular[(2, 2)] = 1.0;
        assert_eq!(solve(&singular, &JointVector::repeat(1.0)), None);
        let mut not_a_number = Matrix6::identity();
        not_a_number[(0, 0)] = f64::NAN;
        assert_eq!(solve(&not_a_number, &JointVector::repeat(1.0)), None);
    }
}
