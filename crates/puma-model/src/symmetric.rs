//! Symmetric 3x3 matrices (inertias about a point) as their six distinct entries.
//!
//! The composite-rigid-body algorithm adds, rotates and shifts inertias; kept as six numbers,
//! each of those steps computes the upper triangle once instead of all nine entries, a third
//! of the arithmetic saved where a [`Matrix3`] would repeat the lower triangle.

use std::ops::{Add, AddAssign};

use nalgebra::{Matrix3, Vector3};

/// A symmetric 3x3 matrix `[[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Symmetric3 {
    pub(crate) xx: f64,
    pub(crate) yy: f64,
    pub(crate) zz: f64,
    pub(crate) xy: f64,
    pub(crate) xz: f64,
    pub(crate) yz: f64,
}

impl Symmetric3 {
    /// The zero matrix.
    pub(crate) const ZERO: Self = Self {
        xx: 0.0,
        yy: 0.0,
        zz: 0.0,
        xy: 0.0,
        xz: 0.0,
        yz: 0.0,
    };

    /// The upper triangle of `m` (which should be symmetric).
    pub(crate) fn from_upper(m: &Matrix3<f64>) -> Self {
        Self {
            xx: m[(0, 0)],
            yy: m[(1, 1)],
            zz: m[(2, 2)],
            xy: m[(0, 1)],
            xz: m[(0, 2)],
            yz: m[(1, 2)],
        }
    }

    /// The full matrix.
    #[inline(always)]
    pub(crate) fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.xx, self.xy, self.xz, self.xy, self.yy, self.yz, self.xz, self.yz, self.zz,
        )
    }

    /// The third column (equal to the third row): the matrix applied to the z axis.
    #[inline(always)]
    pub(crate) fn column_z(&self) -> Vector3<f64> {
        Vector3::new(self.xz, self.yz, self.zz)
    }

    /// `(p . (w + r)) 1 - (p w^T + r p^T)` with `w = r + m p`, which is
    /// `m (|p|^2 1 - p p^T) + 2 (p . r) 1 - p r^T - r p^T`: what a body of mass `m` and first
    /// moment `r` about a point adds to its inertia when taken about the point `-p` from it
    /// (the parallel-axis theorem for a reference point that is not the centre of mass).
    /// Symmetric, so only the upper triangle is computed.
    #[inline(always)]
    pub(crate) fn origin_shift(p: &Vector3<f64>, w: &Vector3<f64>, r: &Vector3<f64>) -> Self {
        let trace = p.dot(&(w + r));
        Self {
            xx: trace - (p.x * w.x + r.x * p.x),
            yy: trace - (p.y * w.y + r.y * p.y),
            zz: trace - (p.z * w.z + r.z * p.z),
            xy: -(p.x * w.y + r.x * p.y),
            xz: -(p.x * w.z + r.x * p.z),
            yz: -(p.y * w.z + r.y * p.z),
        }
    }
}

impl Add for Symmetric3 {
    type Output = Self;

    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Self {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            zz: self.zz + o.zz,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yz: self.yz + o.yz,
        }
    }
}

impl AddAssign for Symmetric3 {
    #[inline(always)]
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_origin_shift_is_the_parallel_axis_theorem() {
        let (p, r, m) = (
            Vector3::new(0.43, -0.02, 0.15),
            Vector3::new(0.3, 0.7, -0.2),
            4.8,
        );
        let w = r + p * m;
        let expected = (Matrix3::identity() * p.dot(&p) - p * p.transpose()) * m
            + Matrix3::identity() * (2.0 * p.dot(&r))
            - p * r.transpose()
            - r * p.transpose();
        let shift = Symmetric3::origin_shift(&p, &w, &r).matrix();
        assert!((shift - expected).amax() < 1e-15, "{shift} {expected}");
        let s = Matrix3::new(2.0, 0.3, -0.4, 0.3, 1.5, 0.2, -0.4, 0.2, 0.9);
        assert_eq!(Symmetric3::from_upper(&s).matrix(), s);
        assert_eq!(
            Symmetric3::from_upper(&s).column_z(),
            s.column(2).into_owned()
        );
        assert_eq!(
            (Symmetric3::from_upper(&s) + Symmetric3::from_upper(&(s * 2.0))).matrix(),
            s * 3.0
        );
    }
}
