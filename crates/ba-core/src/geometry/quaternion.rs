//! Unit quaternions in files (`[w, x, y, z]`), rotation matrices and angle-axis vectors.
//!
//! The in-memory type is nalgebra's [`UnitQuaternion`] (Hamilton; nalgebra *stores*
//! `[x, y, z, w]`, so never index `coords`). Files and JSON write `[w, x, y, z]`, scalar first
//! (see [`crate::conventions`]). The angle-axis vector is the rotation vector of
//! [`super::so3`]: `q = Exp(ω)`, `ω = Log(q)`.
//!
//! ```text
//! q = (w, x, y, z) = (cos(θ/2), sin(θ/2)·n)            rotation by θ about the unit axis n
//!
//!       ⎡ 1 − 2(y² + z²)   2(xy − wz)       2(xz + wy)     ⎤
//! R  =  ⎢ 2(xy + wz)       1 − 2(x² + z²)   2(yz − wx)     ⎥
//!       ⎣ 2(xz − wy)       2(yz + wx)       1 − 2(x² + y²) ⎦
//! ```
//!
//! `R → q` uses the branch on the largest of `tr R` and the diagonal (Shepperd), which is
//! accurate for every rotation including half turns, then renormalises.

use super::so3;
use crate::{Error, Result};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// Largest `| |q| − 1 |` accepted by [`quat_from_wxyz`] before renormalising: it admits
/// quaternions written with four or more decimals and rejects anything that is not meant as
/// a unit quaternion (angle-axis vectors, Euler angles, zero).
pub const QUAT_NORM_TOL: f64 = 1e-4;

/// Largest `max |RᵀR − I|` (and `|det R − 1|`) accepted by [`quat_from_matrix`].
pub const ROTATION_MATRIX_TOL: f64 = 1e-6;

/// Reads a quaternion written `[w, x, y, z]` (scalar first), renormalised.
///
/// Rejects a slice that is not 4 long, a non-finite entry, or a norm further than
/// [`QUAT_NORM_TOL`] from 1, with [`Error::Invalid`].
pub fn quat_from_wxyz(wxyz: &[f64]) -> Result<UnitQuaternion<f64>> {
    let &[w, x, y, z] = wxyz else {
        return Err(Error::Invalid(format!(
            "a quaternion [w, x, y, z] needs 4 numbers, got {}",
            wxyz.len()
        )));
    };
    if !wxyz.iter().all(|v| v.is_finite()) {
        return Err(Error::Invalid(format!(
            "quaternion [w, x, y, z] = {wxyz:?} has a non-finite entry"
        )));
    }
    let q = nalgebra::Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if (norm - 1.0).abs() > QUAT_NORM_TOL {
        return Err(Error::Invalid(format!(
            "quaternion [w, x, y, z] = {wxyz:?} has norm {norm}, but a rotation needs a unit \
             quaternion (|norm − 1| ≤ {QUAT_NORM_TOL}); is it an angle-axis vector or in another order?"
        )));
    }
    Ok(UnitQuaternion::new_unchecked(q / norm))
}

/// The rotation of an engine block `[qw, qx, qy, qz, …]` (a rotation or pose block), for
/// residuals on the hot path: no validation (the manifold keeps `|q| = 1`; renormalised
/// against rounding). Use [`quat_from_wxyz`] for input.
#[inline]
pub fn quat_from_block(v: &[f64]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(v[0], v[1], v[2], v[3]))
}

/// The quaternion as written in files: `[w, x, y, z]`.
#[inline]
pub fn quat_to_wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// The rotation matrix of `q` (the formula above).
#[inline]
pub fn quat_to_matrix(q: &UnitQuaternion<f64>) -> Matrix3<f64> {
    q.to_rotation_matrix().into_inner()
}

/// The quaternion of a rotation matrix, with `w ≥ 0`.
///
/// Rejects a non-finite matrix, or one that is not a rotation to within
/// [`ROTATION_MATRIX_TOL`] (`max |RᵀR − I|` and `|det R − 1|`), with [`Error::Invalid`].
pub fn quat_from_matrix(m: &Matrix3<f64>) -> Result<UnitQuaternion<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(Error::Invalid(format!(
            "rotation matrix has a non-finite entry: {m}"
        )));
    }
    let orthogonality = (m.transpose() * m - Matrix3::identity()).amax();
    let det = m.determinant();
    if orthogonality > ROTATION_MATRIX_TOL || (det - 1.0).abs() > ROTATION_MATRIX_TOL {
        return Err(Error::Invalid(format!(
            "matrix is not a rotation: max |RᵀR − I| = {orthogonality:e}, det = {det} \
             (need ≤ {ROTATION_MATRIX_TOL:e} and 1): {m}"
        )));
    }
    Ok(quat_from_rotation_matrix(m))
}

/// The quaternion of a matrix known to be a rotation, with `w ≥ 0`; no checks.
#[inline]
pub(crate) fn quat_from_rotation_matrix(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(*m));
    let q = if q.w < 0.0 {
        -q.into_inner()
    } else {
        q.into_inner()
    };
    UnitQuaternion::new_normalize(q)
}

/// The quaternion of an angle-axis (rotation) vector, `Exp(ω)`.
#[inline]
pub fn quat_from_angle_axis(angle_axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    so3::exp(angle_axis)
}

/// The angle-axis vector of `q`, `Log(q)`, with angle in `[0, π]`.
#[inline]
pub fn quat_to_angle_axis(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    so3::log(q)
}

/// Reads an angle-axis vector `[rx, ry, rz]` (radians) as written in files.
///
/// Rejects a slice that is not 3 long or a non-finite entry with [`Error::Invalid`].
pub fn quat_from_angle_axis_slice(angle_axis: &[f64]) -> Result<UnitQuaternion<f64>> {
    let &[x, y, z] = angle_axis else {
        return Err(Error::Invalid(format!(
            "an angle-axis vector [rx, ry, rz] needs 3 numbers, got {}",
            angle_axis.len()
        )));
    };
    if !angle_axis.iter().all(|v| v.is_finite()) {
        return Err(Error::Invalid(format!(
            "angle-axis vector {angle_axis:?} has a non-finite entry"
        )));
    }
    Ok(so3::exp(&Vector3::new(x, y, z)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::test_support;
    use crate::testing::rng;
    use std::f64::consts::{FRAC_1_SQRT_2, PI};

    /// The same rotation up to the sign of the quaternion.
    fn same_rotation(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, tol: f64) -> bool {
        let (a, b) = (a.into_inner(), b.into_inner());
        (a - b).norm().min((a + b).norm()) <= tol
    }

    /// Rotations at the edges of every conversion: identity, tiny, half turns about each
    /// axis (every Shepperd branch), π − 1e-6, and a near-half-turn about an oblique axis.
    fn edge_rotations() -> Vec<(&'static str, UnitQuaternion<f64>)> {
        let oblique = Vector3::new(1.0, -2.0, 3.0).normalize();
        vec![
            ("identity", UnitQuaternion::identity()),
            ("1e-12", so3::exp(&(oblique * 1e-12))),
            ("1e-8", so3::exp(&(oblique * 1e-8))),
            ("half turn x", so3::exp(&(Vector3::x() * PI))),
            ("half turn y", so3::exp(&(Vector3::y() * PI))),
            ("half turn z", so3::exp(&(Vector3::z() * PI))),
            ("pi - 1e-6", so3::exp(&(oblique * (PI - 1e-6)))),
            ("pi - 1e-6 about x", so3::exp(&(Vector3::x() * (PI - 1e-6)))),
            ("half turn oblique", so3::exp(&(oblique * PI))),
        ]
    }

    fn random_and_edge_rotations(seed: u64) -> Vec<(String, UnitQuaternion<f64>)> {
        let mut rng = rng(seed);
        let mut out: Vec<_> = (0..1000)
            .map(|i| (format!("random #{i}"), test_support::rotation(&mut rng)))
            .collect();
        out.extend(
            edge_rotations()
                .into_iter()
                .map(|(n, q)| (n.to_string(), q)),
        );
        out
    }

    #[test]
    fn wxyz_is_scalar_first() {
        // 90° about z maps x to y.
        let q = quat_from_wxyz(&[FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2]).unwrap();
        assert!((q * Vector3::x() - Vector3::y()).norm() <= 1e-15);
        assert_eq!(quat_to_wxyz(&q), [q.w, q.i, q.j, q.k]);
        assert!((q.w - FRAC_1_SQRT_2).abs() <= 1e-16 && q.i == 0.0 && q.j == 0.0);
    }

    #[test]
    fn wxyz_round_trips_and_renormalises() {
        for (name, q) in random_and_edge_rotations(30) {
            let back = quat_from_wxyz(&quat_to_wxyz(&q)).unwrap();
            assert!(
                (back.into_inner() - q.into_inner()).norm() <= 1e-15,
                "{name}"
            );
        }
        // Four decimals (norm 1.00006): accepted and made unit.
        let q = quat_from_wxyz(&[0.8, 0.6001, 0.0, 0.0]).unwrap();
        assert!((q.norm() - 1.0).abs() <= f64::EPSILON);
    }

    #[test]
    fn wxyz_rejects_bad_input() {
        let bad: [&[f64]; 7] = [
            &[1.0, 0.0, 0.0],
            &[1.0, 0.0, 0.0, 0.0, 0.0],
            &[f64::NAN, 0.0, 0.0, 0.0],
            &[1.0, f64::INFINITY, 0.0, 0.0],
            &[0.0, 0.0, 0.0, 0.0],
            &[1.0, 0.1, 0.0, 0.0],
            &[0.1, 0.2, 0.3, 0.0],
        ];
        for s in bad {
            match quat_from_wxyz(s) {
                Err(Error::Invalid(msg)) => assert!(msg.contains("[w, x, y, z]"), "{msg}"),
                other => panic!("{s:?} gave {other:?}"),
            }
        }
    }

    #[test]
    fn matrix_round_trips() {
        for (name, q) in random_and_edge_rotations(31) {
            let m = quat_to_matrix(&q);
            let back = quat_from_matrix(&m).unwrap();
            assert!(same_rotation(&q, &back, 1e-12), "{name}: {q:?} -> {back:?}");
            assert!(back.w >= 0.0);
            assert!((quat_to_matrix(&back) - m).amax() <= 1e-12, "{name}");
            assert!((back.norm() - 1.0).abs() <= 1e-15, "{name}");
        }
    }

    #[test]
    fn matrix_formula_is_hamilton() {
        let mut rng = rng(32);
        for _ in 0..1000 {
            let q = test_support::rotation(&mut rng);
            let (w, x, y, z) = (q.w, q.i, q.j, q.k);
            #[rustfmt::skip]
            let expected = Matrix3::new(
                1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y),
                2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x),
                2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y),
            );
            assert!((quat_to_matrix(&q) - expected).amax() <= 1e-15);
        }
    }

    #[test]
    fn matrix_rejects_non_rotations() {
        let reflection = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        let scaled = Matrix3::identity() * 1.01;
        let mut nan = Matrix3::identity();
        nan[(1, 2)] = f64::NAN;
        for m in [reflection, scaled, nan, Matrix3::zeros()] {
            assert!(
                matches!(quat_from_matrix(&m), Err(Error::Invalid(_))),
                "{m}"
            );
        }
    }

    #[test]
    fn angle_axis_round_trips() {
        for (name, q) in random_and_edge_rotations(33) {
            let aa = quat_to_angle_axis(&q);
            assert!(aa.norm() <= PI, "{name}");
            let back = quat_from_angle_axis(&aa);
            assert!(same_rotation(&q, &back, 1e-12), "{name}");
            // Matrix ↔ angle-axis, through the quaternion.
            let m = quat_to_matrix(&q);
            let aa_m = quat_to_angle_axis(&quat_from_matrix(&m).unwrap());
            assert!(
                (quat_to_matrix(&quat_from_angle_axis(&aa_m)) - m).amax() <= 1e-12,
                "{name}"
            );
            let slice = quat_from_angle_axis_slice(aa.as_slice()).unwrap();
            assert_eq!(slice, back);
        }
        // Angle-axis → quaternion → angle-axis for angles below π.
        let mut rng = rng(34);
        for _ in 0..1000 {
            let aa = test_support::rotation_vector(&mut rng, PI);
            assert!((quat_to_angle_axis(&quat_from_angle_axis(&aa)) - aa).norm() <= 1e-12);
        }
    }

    #[test]
    fn angle_axis_slice_rejects_bad_input() {
        for s in [&[0.1, 0.2][..], &[0.1, f64::NAN, 0.0], &[0.0; 4]] {
            assert!(matches!(
                quat_from_angle_axis_slice(s),
                Err(Error::Invalid(_))
            ));
        }
    }
}
