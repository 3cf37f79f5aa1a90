//! A calibrated rig from a `bacal.calibration/1` document: camera models, `cam_from_rig`
//! poses and, when the file carries one, the calibration covariance in the parameter layout
//! triangulation uses.
//!
//! # The covariance layout
//! `θ` holds, per rig camera `k` in file order, its intrinsics (in the model's `PARAM_NAMES`
//! order) followed by the 6-vector tangent `δ = [ω, v]` of `cam_from_rig` (the left update of
//! [`crate::conventions`]), as [`crate::triangulation::covariance`] expects. The file's
//! `covariance` names parameters `camera.name`:
//! - intrinsics: `left.fx`, `left.k1`, …;
//! - extrinsics: `right.rig_from_camera.wx … .wz, .vx … .vz` ([`POSE_TANGENT_NAMES`], the names
//!   `bacal calibrate` writes): the left update `[ω, v]` of `rig_from_camera` (the solver's
//!   pose tangent); or, equivalently, `right.cam_from_rig.wx …` for the left update of
//!   `cam_from_rig`.
//!
//! A `rig_from_camera = (R, t)` tangent maps to the `cam_from_rig` tangent linearly (first
//! order in `δ`, from `(Exp(ω)R, Exp(ω)t + v)⁻¹ = (Exp(ω_c) Rᵀ, Exp(ω_c)(−Rᵀt) + v_c)`):
//! ```text
//! ω_c = −Rᵀ ω,     v_c = −Rᵀ v + Rᵀ [t]× ω        (J = [[−Rᵀ, 0], [Rᵀ[t]×, −Rᵀ]])
//! Σ_θ = M Σ_file Mᵀ       (M: identity rows for intrinsics and cam_from_rig entries, J blocks)
//! ```
//! Parameters the file does not list are held exact (zero rows); [`RigCovariance::unlisted`]
//! names them (those in a camera's `fixed` list are expected and not named).

use nalgebra::{DMatrix, Matrix3, Matrix6};

use crate::camera::Camera;
use crate::geometry::Pose;
use crate::geometry::skew::skew;
use crate::io::calibration::{CalibratedCamera, Calibration};
use crate::triangulation::ParameterBlocks;
use crate::{Error, Result};

/// Names of the 6 tangent coordinates `[ω, v]` of a pose in a calibration's covariance.
pub const POSE_TANGENT_NAMES: [&str; 6] = ["wx", "wy", "wz", "vx", "vy", "vz"];

/// One calibrated camera of a rig.
#[derive(Clone, Debug, PartialEq)]
pub struct RigCamera {
    /// Its name in the calibration.
    pub name: String,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// The model with its calibrated intrinsics.
    pub camera: Camera,
    /// The camera in the rig frame.
    pub rig_from_camera: Pose,
    /// `rig_from_camera⁻¹`: what triangulation uses.
    pub cam_from_rig: Pose,
}

/// The cameras of a calibration, in file order (the first one defines the rig frame unless
/// the calibration says otherwise through its poses).
#[derive(Clone, Debug, PartialEq)]
pub struct Rig {
    /// Length units of the calibration's translations.
    pub units: Option<String>,
    /// The cameras.
    pub cameras: Vec<RigCamera>,
}

/// The parameter names of the model called `model`, in parameter-block order.
pub fn model_param_names(model: &str) -> Option<&'static [&'static str]> {
    crate::camera::registry::find(model).map(|e| e.param_names)
}

/// The camera model of a calibrated camera, with its intrinsics checked against the model's
/// parameter names (every one present, no other) and `pixel_size` taken from `constants`.
pub fn camera_from_calibration(c: &CalibratedCamera) -> Result<Camera> {
    let names = model_param_names(&c.model).ok_or_else(|| {
        Error::invalid_argument(
            format!("camera `{}`", c.name),
            format!(
                "unknown model `{}` (expected one of {})",
                c.model,
                crate::camera::registry::names().join(", ")
            ),
        )
    })?;
    let missing: Vec<&str> = names
        .iter()
        .copied()
        .filter(|n| !c.intrinsics.contains_key(*n))
        .collect();
    let unknown: Vec<&str> = c
        .intrinsics
        .keys()
        .map(String::as_str)
        .filter(|k| !names.contains(k))
        .collect();
    if !missing.is_empty() || !unknown.is_empty() {
        return Err(Error::invalid_argument(
            format!("camera `{}` ({})", c.name, c.model),
            format!(
                "intrinsics must be exactly {}; missing [{}], unknown [{}]",
                names.join(", "),
                missing.join(", "),
                unknown.join(", ")
            ),
        ));
    }
    let params: Vec<f64> = names.iter().map(|n| c.intrinsics[*n]).collect();
    Camera::from_name_and_params(
        &c.model,
        &params,
        c.width,
        c.height,
        c.constants.get("pixel_size").copied(),
    )
    .map_err(|e| e.during(format!("camera `{}`", c.name)))
}

impl Rig {
    /// The rig of a calibration document.
    pub fn from_calibration(cal: &Calibration) -> Result<Rig> {
        let cameras = cal
            .cameras
            .iter()
            .map(|c| {
                Ok(RigCamera {
                    name: c.name.clone(),
                    width: c.width,
                    height: c.height,
                    camera: camera_from_calibration(c)?,
                    rig_from_camera: c.rig_from_camera,
                    cam_from_rig: c.rig_from_camera.inverse(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Rig {
            units: cal.units.clone(),
            cameras,
        })
    }

    /// The index of the camera called `name`.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.cameras.iter().position(|c| c.name == name)
    }

    /// The camera names, for messages.
    pub fn names(&self) -> Vec<&str> {
        self.cameras.iter().map(|c| c.name.as_str()).collect()
    }
}

/// The calibration covariance of a rig in the layout of the [module documentation](self).
#[derive(Clone, Debug, PartialEq)]
pub struct RigCovariance {
    /// `Σ_θ` (dim θ × dim θ).
    pub covariance: DMatrix<f64>,
    /// Per rig camera, where its blocks start in `θ`.
    pub blocks: Vec<ParameterBlocks>,
    /// Rig parameters that are neither in the file's covariance nor in their camera's
    /// `fixed` list (held exact, which may understate the uncertainty), `camera.name` (a
    /// whole pose as `camera.rig_from_camera`).
    pub unlisted: Vec<String>,
}

/// `d(cam_from_rig tangent)/d(rig_from_camera tangent)` at `rig_from_camera`; see the
/// [module documentation](self).
pub fn dcam_from_rig_drig_from_camera(rig_from_camera: &Pose) -> Matrix6<f64> {
    let rt: Matrix3<f64> = rig_from_camera
        .rotation
        .to_rotation_matrix()
        .into_inner()
        .transpose();
    let mut j = Matrix6::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rt));
    j.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(rt * skew(&rig_from_camera.translation)));
    j.fixed_view_mut::<3, 3>(3, 3).copy_from(&(-rt));
    j
}

impl RigCovariance {
    /// The covariance of `rig` from the calibration `cal` it was built from, or `None` when
    /// the file has no `covariance` block. Errors on a listed parameter that is not a rig
    /// parameter are not raised: other entries (per-frame poses) are simply not used.
    pub fn from_calibration(cal: &Calibration, rig: &Rig) -> Result<Option<RigCovariance>> {
        let Some(file) = &cal.covariance else {
            return Ok(None);
        };
        let index: std::collections::HashMap<&str, usize> = file
            .parameters
            .iter()
            .enumerate()
            .map(|(i, p)| (p.as_str(), i))
            .collect();
        // θ layout and, per θ row, the file entries it is made of (M's sparse rows).
        let mut rows: Vec<Vec<(usize, f64)>> = Vec::new();
        let mut blocks = Vec::with_capacity(rig.cameras.len());
        let mut unlisted = Vec::new();
        for (k, cam) in rig.cameras.iter().enumerate() {
            let calibrated = &cal.cameras[k];
            let intrinsics = rows.len();
            for name in cam.camera.param_names() {
                let key = format!("{}.{name}", cam.name);
                match index.get(key.as_str()) {
                    Some(&i) => rows.push(vec![(i, 1.0)]),
                    None => {
                        if !calibrated.fixed.iter().any(|f| f == name) {
                            unlisted.push(key);
                        }
                        rows.push(Vec::new());
                    }
                }
            }
            let pose = rows.len();
            let find = |frame: &str| -> Option<[usize; 6]> {
                let mut out = [0; 6];
                for (o, n) in out.iter_mut().zip(POSE_TANGENT_NAMES) {
                    *o = *index.get(format!("{}.{frame}.{n}", cam.name).as_str())?;
                }
                Some(out)
            };
            let partial = |frame: &str| {
                POSE_TANGENT_NAMES
                    .iter()
                    .any(|n| index.contains_key(format!("{}.{frame}.{n}", cam.name).as_str()))
            };
            for frame in ["rig_from_camera", "cam_from_rig"] {
                if partial(frame) && find(frame).is_none() {
                    return Err(Error::Invalid(format!(
                        "calibration covariance lists only some of {}.{frame}.[{}]: a pose needs all six",
                        cam.name,
                        POSE_TANGENT_NAMES.join(", ")
                    )));
                }
            }
            if let Some(cols) = find("cam_from_rig") {
                for &c in &cols {
                    rows.push(vec![(c, 1.0)]);
                }
            } else if let Some(cols) = find("rig_from_camera") {
                let j = dcam_from_rig_drig_from_camera(&cam.rig_from_camera);
                for r in 0..6 {
                    rows.push((0..6).map(|c| (cols[c], j[(r, c)])).collect());
                }
            } else {
                if k != 0 {
                    unlisted.push(format!("{}.rig_from_camera", cam.name));
                }
                rows.extend(std::iter::repeat_with(Vec::new).take(6));
            }
            blocks.push(ParameterBlocks {
                intrinsics: Some(intrinsics),
                cam_from_rig: Some(pose),
            });
        }
        let dim = rows.len();
        let mut cov = DMatrix::zeros(dim, dim);
        for (a, ra) in rows.iter().enumerate() {
            for (b, rb) in rows.iter().enumerate().skip(a) {
                let mut s = 0.0;
                for &(i, wi) in ra {
                    for &(j, wj) in rb {
                        s += wi * wj * file.matrix[(i, j)];
                    }
                }
                cov[(a, b)] = s;
                cov[(b, a)] = s;
            }
        }
        Ok(Some(RigCovariance {
            covariance: cov,
            blocks,
            unlisted,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::calibration::Covariance;
    use crate::testing::{assert_jacobian_close, numeric_jacobian, rng};
    use indexmap::IndexMap;
    use nalgebra::{UnitQuaternion, Vector3, Vector6};
    use rand::Rng;

    fn calibrated(name: &str, model: &str, params: &[(&str, f64)], pose: Pose) -> CalibratedCamera {
        CalibratedCamera {
            name: name.into(),
            width: 640,
            height: 480,
            model: model.into(),
            intrinsics: params.iter().map(|(k, v)| ((*k).to_string(), *v)).collect(),
            constants: IndexMap::new(),
            std: IndexMap::new(),
            fixed: vec![],
            rig_from_camera: pose,
            rms_px: None,
        }
    }

    fn pinhole(name: &str, pose: Pose) -> CalibratedCamera {
        calibrated(
            name,
            "pinhole",
            &[("fx", 500.0), ("fy", 501.0), ("cx", 320.0), ("cy", 240.0)],
            pose,
        )
    }

    fn calibration(cameras: Vec<CalibratedCamera>, cov: Option<Covariance>) -> Calibration {
        Calibration {
            units: Some("mm".into()),
            rms_px: None,
            sigma0: None,
            observations: None,
            parameters: None,
            cameras,
            frames: vec![],
            correlations: vec![],
            warnings: vec![],
            covariance: cov,
        }
    }

    #[test]
    fn pose_tangent_map_matches_finite_differences() {
        let mut rng = rng(5);
        for _ in 0..1000 {
            let pose = Pose::new(
                UnitQuaternion::from_scaled_axis(Vector3::from_fn(|_, _| {
                    rng.random_range(-2.0..2.0)
                })),
                Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0)),
            );
            let inv = pose.inverse();
            let f = |d: &Vector6<f64>| pose.boxplus(d).inverse().boxminus(&inv);
            let num = numeric_jacobian(f, &Vector6::zeros());
            assert_jacobian_close(
                &dcam_from_rig_drig_from_camera(&pose),
                &num,
                1e-6,
                1e-9,
                "J",
            );
        }
    }

    #[test]
    fn cameras_are_built_and_checked_by_name() {
        let mut bad = pinhole("left", Pose::identity());
        bad.intrinsics.shift_remove("cy");
        bad.intrinsics.insert("k9".into(), 0.0);
        let err = Rig::from_calibration(&calibration(vec![bad], None)).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("missing [cy]") && msg.contains("unknown [k9]"),
            "{msg}"
        );
        let mut model = pinhole("left", Pose::identity());
        model.model = "fisheye".into();
        let err = Rig::from_calibration(&calibration(vec![model], None)).unwrap_err();
        assert!(err.to_string().contains("unknown model `fisheye`"), "{err}");
        let rig =
            Rig::from_calibration(&calibration(vec![pinhole("left", Pose::identity())], None))
                .unwrap();
        assert_eq!(
            rig.cameras[0].camera.params(),
            vec![500.0, 501.0, 320.0, 240.0]
        );
        assert_eq!(rig.index("left"), Some(0));
    }

    #[test]
    fn covariance_is_gathered_and_the_rig_pose_mapped() {
        let right_pose = Pose::new(
            UnitQuaternion::from_euler_angles(0.01, -0.03, 0.02),
            Vector3::new(120.0, 1.0, -2.0),
        );
        let mut params: Vec<String> = ["fx", "fy", "cx", "cy"]
            .iter()
            .map(|n| format!("right.{n}"))
            .collect();
        params.extend(
            POSE_TANGENT_NAMES
                .iter()
                .map(|n| format!("right.rig_from_camera.{n}")),
        );
        params.push("left.fx".into());
        params.push("frame.01.wx".into());
        let n = params.len();
        let mut rng = rng(2);
        let a = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
        let matrix = &a * a.transpose();
        let cal = calibration(
            vec![
                pinhole("left", Pose::identity()),
                pinhole("right", right_pose),
            ],
            Some(Covariance {
                parameters: params,
                matrix: matrix.clone(),
            }),
        );
        let rig = Rig::from_calibration(&cal).unwrap();
        let cov = RigCovariance::from_calibration(&cal, &rig)
            .unwrap()
            .unwrap();
        assert_eq!(cov.covariance.nrows(), 20);
        assert_eq!(cov.blocks[1].intrinsics, Some(10));
        assert_eq!(cov.blocks[1].cam_from_rig, Some(14));
        assert_eq!(cov.unlisted, ["left.fy", "left.cx", "left.cy"]);
        // left.fx (file 10) and right.fx (file 0).
        assert_eq!(cov.covariance[(0, 0)], matrix[(10, 10)]);
        assert_eq!(cov.covariance[(0, 10)], matrix[(10, 0)]);
        // The pose block is J Σ Jᵀ.
        let j = dcam_from_rig_drig_from_camera(&right_pose);
        let sub = matrix.view((4, 4), (6, 6)).into_owned();
        let want = DMatrix::from_column_slice(6, 6, j.as_slice())
            * sub
            * DMatrix::from_column_slice(6, 6, j.transpose().as_slice());
        let got = cov.covariance.view((14, 14), (6, 6)).into_owned();
        assert!((got - want).norm() < 1e-9 * matrix.norm());
        // No covariance block: None.
        let none = calibration(vec![pinhole("left", Pose::identity())], None);
        let rig = Rig::from_calibration(&none).unwrap();
        assert!(
            RigCovariance::from_calibration(&none, &rig)
                .unwrap()
                .is_none()
        );
    }
}
