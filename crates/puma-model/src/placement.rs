//! The rotations of the chain's steps as its structure allows them to be applied.
//!
//! Joint frame i sits in joint frame i-1 at `K_i Rz(q_i)`: a constant placement `K_i` (from the
//! DH parameters: the twist about x, a length along x, an offset along z) after the joint's turn
//! about its own z axis. A step's rotation applied to a vector is then a 2-D rotation in the xy
//! plane (four multiplications) followed by the placement's constant rotation, a twist about x in
//! both DH conventions. For twists that are multiples of 90 degrees, as every arm of the PUMA's
//! kind has, that rotation only exchanges components and flips signs: [`QuarterTwist`] applies
//! it with no arithmetic, where a rotation matrix would spend nine multiplications on zeros and
//! ones. This is what code
//! generated for one robot gains from its constant zeros; here the model finds the structure in
//! the parameter set and falls back to [`Matrix3`] for any other twist.

use nalgebra::{Matrix3, Vector3};

use crate::symmetric::Symmetric3;

/// A constant rotation of the chain, applied to vectors and to symmetric matrices (inertias).
pub(crate) trait AxisRotation: Copy {
    /// `K v`.
    fn rotate(&self, v: &Vector3<f64>) -> Vector3<f64>;
    /// `K^T v`.
    fn rotate_back(&self, v: &Vector3<f64>) -> Vector3<f64>;
    /// `K M K^T`: a matrix (an inertia, a block of one) of the rotated frame in the other's
    /// axes.
    fn rotate_matrix(&self, m: &Matrix3<f64>) -> Matrix3<f64>;
    /// `K S K^T` of a symmetric `S` (an inertia).
    fn rotate_inertia(&self, s: &Symmetric3) -> Symmetric3;
}

impl AxisRotation for Matrix3<f64> {
    #[inline(always)]
    fn rotate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self * v
    }

    #[inline(always)]
    fn rotate_back(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.tr_mul(v)
    }

    #[inline(always)]
    fn rotate_matrix(&self, m: &Matrix3<f64>) -> Matrix3<f64> {
        self * m * self.transpose()
    }

    #[inline(always)]
    fn rotate_inertia(&self, s: &Symmetric3) -> Symmetric3 {
        Symmetric3::from_upper(&self.rotate_matrix(&s.matrix()))
    }
}

/// A twist about x by a multiple of 90 degrees, the DH placements' rotation for arms of the
/// PUMA's kind: applying it only exchanges and negates components, each case written out so
/// that the compiler sees constants where a matrix would hold zeros and ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QuarterTwist {
    /// No twist.
    None,
    /// +90 degrees: `(x, y, z) -> (x, -z, y)`.
    Plus,
    /// -90 degrees: `(x, y, z) -> (x, z, -y)`.
    Minus,
    /// 180 degrees: `(x, y, z) -> (x, -y, -z)`.
    Half,
}

impl QuarterTwist {
    /// The rotation `m` as a quarter twist about x, if it is exactly one (the placements are
    /// snapped to exact values when built).
    pub(crate) fn of(m: &Matrix3<f64>) -> Option<Self> {
        [Self::None, Self::Plus, Self::Minus, Self::Half]
            .into_iter()
            .find(|t| t.matrix() == *m)
    }

    /// The rotation matrix.
    pub(crate) fn matrix(self) -> Matrix3<f64> {
        let (s, c) = match self {
            Self::None => (0.0, 1.0),
            Self::Plus => (1.0, 0.0),
            Self::Minus => (-1.0, 0.0),
            Self::Half => (0.0, -1.0),
        };
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }
}

impl AxisRotation for QuarterTwist {
    #[inline(always)]
    fn rotate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Self::None => *v,
            Self::Plus => Vector3::new(v.x, -v.z, v.y),
            Self::Minus => Vector3::new(v.x, v.z, -v.y),
            Self::Half => Vector3::new(v.x, -v.y, -v.z),
        }
    }

    #[inline(always)]
    fn rotate_back(&self, v: &Vector3<f64>) -> Vector3<f64> {
        match self {
            Self::None => *v,
            Self::Plus => Vector3::new(v.x, v.z, -v.y),
            Self::Minus => Vector3::new(v.x, -v.z, v.y),
            Self::Half => Vector3::new(v.x, -v.y, -v.z),
        }
    }

    #[inline(always)]
    #[rustfmt::skip]
    fn rotate_matrix(&self, m: &Matrix3<f64>) -> Matrix3<f64> {
        // (K M K^T)_ij = k_i k_j M_(f_i f_j) for K mapping component f_i to i with sign k_i.
        let e = |i: usize, j: usize| m[(i, j)];
        match self {
            Self::None => *m,
            // f = (0, 2, 1), k = (+, -, +).
            Self::Plus => Matrix3::new(
                e(0, 0), -e(0, 2), e(0, 1),
                -e(2, 0), e(2, 2), -e(2, 1),
                e(1, 0), -e(1, 2), e(1, 1),
            ),
            // f = (0, 2, 1), k = (+, +, -).
            Self::Minus => Matrix3::new(
                e(0, 0), e(0, 2), -e(0, 1),
                e(2, 0), e(2, 2), -e(2, 1),
                -e(1, 0), -e(1, 2), e(1, 1),
            ),
            // f = (0, 1, 2), k = (+, -, -).
            Self::Half => Matrix3::new(
                e(0, 0), -e(0, 1), -e(0, 2),
                -e(1, 0), e(1, 1), e(1, 2),
                -e(2, 0), e(2, 1), e(2, 2),
            ),
        }
    }

    #[inline(always)]
    fn rotate_inertia(&self, s: &Symmetric3) -> Symmetric3 {
        // The upper triangles of `rotate_matrix`'s cases.
        let (xx, yy, zz, xy, xz, yz) = (s.xx, s.yy, s.zz, s.xy, s.xz, s.yz);
        match self {
            Self::None => *s,
            Self::Plus => Symmetric3 {
                xx,
                yy: zz,
                zz: yy,
                xy: -xz,
                xz: xy,
                yz: -yz,
            },
            Self::Minus => Symmetric3 {
                xx,
                yy: zz,
                zz: yy,
                xy: xz,
                xz: -xy,
                yz: -yz,
            },
            Self::Half => Symmetric3 {
                xx,
                yy,
                zz,
                xy: -xy,
                xz: -xz,
                yz,
            },
        }
    }
}

/// The rotation of one step of the chain, `K Rz(theta)`, from the sine and cosine of theta.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepRotation<K> {
    placement: K,
    sin: f64,
    cos: f64,
}

impl<K: AxisRotation> StepRotation<K> {
    /// `placement Rz(theta)` for `sin theta`, `cos theta`.
    #[inline(always)]
    pub(crate) fn new(placement: K, sin: f64, cos: f64) -> Self {
        Self {
            placement,
            sin,
            cos,
        }
    }

    /// `K Rz v`: a vector of the joint's frame in its parent's.
    #[inline(always)]
    pub(crate) fn rotate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = (self.sin, self.cos);
        self.placement
            .rotate(&Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z))
    }

    /// `Rz^T K^T v`: a vector of the parent's frame in the joint's.
    #[inline(always)]
    pub(crate) fn rotate_back(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let (s, c) = (self.sin, self.cos);
        let u = self.placement.rotate_back(v);
        Vector3::new(c * u.x + s * u.y, c * u.y - s * u.x, u.z)
    }

    /// `(K Rz) S (K Rz)^T` of a symmetric `S`: an inertia of the joint's frame in its
    /// parent's axes.
    #[inline(always)]
    pub(crate) fn rotate_inertia(&self, m: &Symmetric3) -> Symmetric3 {
        let (s, c) = (self.sin, self.cos);
        let Symmetric3 {
            xx,
            yy,
            zz,
            xy,
            xz,
            yz,
        } = *m;
        // Rz S Rz^T: the xy block turned by theta, the z column by the same 2-D rotation.
        let (cc, ss, cs) = (c * c, s * s, c * s);
        let cs_xy2 = 2.0 * cs * xy;
        let turned = Symmetric3 {
            xx: cc * xx - cs_xy2 + ss * yy,
            yy: ss * xx + cs_xy2 + cc * yy,
            zz,
            xy: cs * (xx - yy) + (cc - ss) * xy,
            xz: c * xz - s * yz,
            yz: s * xz + c * yz,
        };
        self.placement.rotate_inertia(&turned)
    }

    /// [`StepRotation::rotate_inertia`] of a symmetric matrix held in full (its upper
    /// triangle is read).
    #[inline(always)]
    pub(crate) fn rotate_symmetric(&self, m: &Matrix3<f64>) -> Matrix3<f64> {
        self.rotate_inertia(&Symmetric3::from_upper(m)).matrix()
    }

    /// `(K Rz) M (K Rz)^T` of any `M`.
    #[inline(always)]
    pub(crate) fn rotate_matrix(&self, m: &Matrix3<f64>) -> Matrix3<f64> {
        let (s, c) = (self.sin, self.cos);
        // Rz M: rows 0 and 1 turned; then (Rz M) Rz^T: columns 0 and 1 turned.
        let (r0, r1) = (m.row(0), m.row(1));
        let t = Matrix3::from_rows(&[r0 * c - r1 * s, r0 * s + r1 * c, m.row(2).into_owned()]);
        let (c0, c1) = (t.column(0), t.column(1));
        let turned =
            Matrix3::from_columns(&[c0 * c - c1 * s, c0 * s + c1 * c, t.column(2).into_owned()]);
        self.placement.rotate_matrix(&turned)
    }
}

/// The placements' rotations `K_1 .. K_5` (joint 2 in joint 1's frame, ..., joint 6 in joint
/// 5's; entry 0 is the identity: the base's rotation enters the dynamics through gravity
/// only), as quarter twists when every one is one.
// One per model, read on every call: boxing the larger variant would only add a pointer chase.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub(crate) enum Twists {
    /// Every twist a multiple of 90 degrees about x.
    Axes([QuarterTwist; 6]),
    /// Some twist is not.
    General([Matrix3<f64>; 6]),
}

impl Twists {
    /// The twists of `placements` (`K_i`, i = 0..5; `K_0`'s rotation is left out).
    pub(crate) fn of(placements: &[crate::Pose; 6]) -> Self {
        let mut swaps = [QuarterTwist::None; 6];
        let mut general = [Matrix3::identity(); 6];
        let mut all_swaps = true;
        for i in 1..6 {
            let m = *placements[i].rotation.matrix();
            general[i] = m;
            match QuarterTwist::of(&m) {
                Some(s) => swaps[i] = s,
                None => all_swaps = false,
            }
        }
        if all_swaps {
            Twists::Axes(swaps)
        } else {
            Twists::General(general)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TWISTS: [QuarterTwist; 4] = [
        QuarterTwist::None,
        QuarterTwist::Plus,
        QuarterTwist::Minus,
        QuarterTwist::Half,
    ];

    #[test]
    fn a_quarter_twist_rotates_as_its_matrix_does() {
        let v = Vector3::new(0.3, -1.7, 2.9);
        let m = Matrix3::new(0.1, -2.0, 0.7, 1.3, 0.4, -0.6, 0.2, 0.9, -1.1);
        for (t, degrees) in TWISTS.into_iter().zip([0.0f64, 90.0, -90.0, 180.0]) {
            let r = *nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), degrees.to_radians())
                .matrix();
            assert!((t.matrix() - r).amax() < 1e-15, "{t:?}");
            let k = t.matrix();
            assert_eq!(t.rotate(&v), k * v);
            assert_eq!(t.rotate_back(&v), k.transpose() * v);
            assert_eq!(t.rotate_matrix(&m), k * m * k.transpose());
            let s = Symmetric3::from_upper(&(m + m.transpose()));
            assert_eq!(
                t.rotate_inertia(&s).matrix(),
                k * s.matrix() * k.transpose()
            );
            assert_eq!(QuarterTwist::of(&k), Some(t));
        }
        // Anything else is not one.
        let tilted = *nalgebra::Rotation3::from_axis_angle(&Vector3::x_axis(), 0.3).matrix();
        assert_eq!(QuarterTwist::of(&tilted), None);
        let about_y =
            *nalgebra::Rotation3::from_axis_angle(&Vector3::y_axis(), 0.5 * std::f64::consts::PI)
                .matrix();
        assert_eq!(QuarterTwist::of(&about_y.map(|v| v.round())), None);
    }

    #[test]
    fn a_step_rotation_is_its_placement_after_the_joint_s_turn() {
        let v = Vector3::new(0.3, -1.7, 2.9);
        let s = Matrix3::new(2.0, 0.3, -0.4, 0.3, 1.5, 0.2, -0.4, 0.2, 0.9);
        let general = Matrix3::new(0.1, -2.0, 0.7, 1.3, 0.4, -0.6, 0.2, 0.9, -1.1);
        let theta: f64 = 0.77;
        let rz = *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), theta).matrix();
        for t in TWISTS {
            let full = t.matrix() * rz;
            let quarter = StepRotation::new(t, theta.sin(), theta.cos());
            let matrix = StepRotation::new(t.matrix(), theta.sin(), theta.cos());
            for step in [
                (
                    quarter.rotate(&v),
                    quarter.rotate_back(&v),
                    quarter.rotate_symmetric(&s),
                ),
                (
                    matrix.rotate(&v),
                    matrix.rotate_back(&v),
                    matrix.rotate_symmetric(&s),
                ),
            ] {
                assert!((step.0 - full * v).amax() < 1e-14);
                assert!((step.1 - full.transpose() * v).amax() < 1e-14);
                assert!((step.2 - full * s * full.transpose()).amax() < 1e-14);
            }
            for turned in [
                quarter.rotate_matrix(&general),
                matrix.rotate_matrix(&general),
            ] {
                assert!((turned - full * general * full.transpose()).amax() < 1e-14);
            }
        }
    }
}
