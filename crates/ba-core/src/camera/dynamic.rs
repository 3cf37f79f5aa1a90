//! [`Camera`]: any model, chosen at run time by its name, for file I/O and the CLI.
//!
//! The enum itself, its dispatch and the model list are generated from the one list of
//! [`super::registry`]; this file holds the methods every model shares. The names and
//! parameter orders are those of `shared/FORMATS.md` and [`crate::conventions`]. Every call
//! dispatches once, by `match`, to the statically typed model, so `Camera` computes exactly
//! what the typed model does.

use nalgebra::{Matrix2x3, Vector2, Vector3};

use super::registry::{self, ModelConstants, ModelEntry, dispatch};
use super::{CameraModel, ImageGeometry, Projection};
use crate::{Error, Result};

pub use super::registry::Camera;

/// Copies the parameter Jacobian of `proj` into `out` (row-major) and returns the rest.
fn split<const N: usize>(
    proj: Projection<N>,
    duv_dparams: &mut [f64],
) -> Result<(Vector2<f64>, Matrix2x3<f64>)> {
    if duv_dparams.len() != 2 * N {
        return Err(Error::Invalid(format!(
            "parameter Jacobian buffer holds {} values, the model needs 2 × {N}",
            duv_dparams.len()
        )));
    }
    proj.write_duv_dparams_row_major(duv_dparams);
    Ok((proj.uv, proj.duv_dp))
}

impl Camera {
    /// Builds the model named `name` from its parameters (in `PARAM_NAMES` order), validated.
    /// `width`, `height` and `pixel_size` (plane units per pixel, default 1) are the constants
    /// of the `photogrammetric` model; the other models ignore them.
    pub fn from_name_and_params(
        name: &str,
        params: &[f64],
        width: u32,
        height: u32,
        pixel_size: Option<f64>,
    ) -> Result<Self> {
        Self::from_entry_and_params(registry::lookup(name)?, params, width, height, pixel_size)
    }

    /// [`Camera::from_name_and_params`] for a registry entry.
    pub fn from_entry_and_params(
        entry: &ModelEntry,
        params: &[f64],
        width: u32,
        height: u32,
        pixel_size: Option<f64>,
    ) -> Result<Self> {
        let constants = ModelConstants {
            width,
            height,
            pixel_size,
        };
        (entry.build)(params, &constants)
    }

    /// The model's name, as written in files.
    pub fn model_name(&self) -> &'static str {
        self.entry().name
    }

    /// The parameter names, in parameter-block order.
    pub fn param_names(&self) -> &'static [&'static str] {
        self.entry().param_names
    }

    /// The number of parameters.
    pub fn num_params(&self) -> usize {
        self.param_names().len()
    }

    /// The parameters, in [`Camera::param_names`] order.
    pub fn params(&self) -> Vec<f64> {
        dispatch!(self, m => m.params().as_slice().to_vec())
    }

    /// The same model (and constants) with new parameters, validated.
    pub fn with_params(&self, params: &[f64]) -> Result<Self> {
        dispatch!(self, m => Ok(Camera::from(m.with_params(params)?)))
    }

    /// The constants of the model (the image geometry of `photogrammetric`; `width` and
    /// `height` 0 for the models without constants).
    pub fn constants(&self) -> ModelConstants {
        match self.geometry() {
            Some(g) => ModelConstants {
                width: g.width,
                height: g.height,
                pixel_size: Some(g.pixel_size),
            },
            None => ModelConstants {
                width: 0,
                height: 0,
                pixel_size: None,
            },
        }
    }

    /// The image geometry of a `photogrammetric` camera, `None` for the other models.
    pub fn geometry(&self) -> Option<ImageGeometry> {
        match self {
            Camera::Photogrammetric(m) => Some(m.constants()),
            _ => None,
        }
    }

    /// See [`CameraModel::project`].
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
        dispatch!(self, m => m.project(p_cam))
    }

    /// See [`CameraModel::project_with_jacobians`]: returns `uv` and `duv_dp`, and writes
    /// `duv_dparams` row-major into `duv_dparams` (`2 × num_params` values). `Ok(None)` when
    /// the point does not project; `Err` when the buffer has the wrong length.
    pub fn project_with_jacobians(
        &self,
        p_cam: &Vector3<f64>,
        duv_dparams: &mut [f64],
    ) -> Result<Option<(Vector2<f64>, Matrix2x3<f64>)>> {
        dispatch!(self, m => m
            .project_with_jacobians(p_cam)
            .map(|proj| split(proj, duv_dparams))
            .transpose())
    }

    /// See [`CameraModel::unproject`].
    pub fn unproject(&self, uv: &Vector2<f64>) -> Option<Vector3<f64>> {
        dispatch!(self, m => m.unproject(uv))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Brown;

    fn examples() -> Vec<(&'static str, Vec<f64>, Vector3<f64>)> {
        vec![
            (
                "pinhole",
                vec![800.0, 805.0, 640.0, 480.0],
                Vector3::new(0.2, -0.1, 2.0),
            ),
            (
                "brown",
                vec![800.0, 805.0, 640.0, 480.0, -0.2, 0.05, 0.0, 1e-3, -5e-4],
                Vector3::new(0.2, -0.1, 2.0),
            ),
            (
                "photogrammetric",
                vec![0.05, -0.02, 4.0, -1e-3, 1e-5, 0.0, 2e-5, -1e-5],
                Vector3::new(0.2, -0.1, 2.0),
            ),
            (
                "bal",
                vec![700.0, -0.1, 0.01],
                Vector3::new(0.2, -0.1, -2.0),
            ),
        ]
    }

    #[test]
    fn names_and_params_round_trip() {
        for (name, params, p) in examples() {
            let cam = Camera::from_name_and_params(name, &params, 1280, 960, Some(0.005)).unwrap();
            assert_eq!(cam.model_name(), name);
            assert_eq!(cam.params(), params);
            assert_eq!(cam.param_names().len(), params.len());
            assert_eq!(cam.with_params(&params).unwrap(), cam);
            let uv = cam.project(&p).unwrap();
            let ray = cam.unproject(&uv).unwrap();
            assert!((cam.project(&ray).unwrap() - uv).norm() < 1e-9, "{name}");

            let mut buffer = vec![0.0; 2 * params.len()];
            let (uv2, _) = cam
                .project_with_jacobians(&p, &mut buffer)
                .unwrap()
                .unwrap();
            assert_eq!(uv, uv2);
            assert!(cam.project_with_jacobians(&p, &mut [0.0; 1]).is_err());
        }
    }

    #[test]
    fn dynamic_matches_the_typed_model() {
        let params = [800.0, 805.0, 640.0, 480.0, -0.2, 0.05, 0.0, 1e-3, -5e-4];
        let typed = Brown::from_params(&params).unwrap();
        let cam = Camera::from(typed);
        let p = Vector3::new(-0.3, 0.25, 1.5);
        let proj = typed.project_with_jacobians(&p).unwrap();
        let mut rows = [0.0; 18];
        let (uv, duv_dp) = cam.project_with_jacobians(&p, &mut rows).unwrap().unwrap();
        assert_eq!((uv, duv_dp), (proj.uv, proj.duv_dp));
        let mut expected = [0.0; 18];
        proj.write_duv_dparams_row_major(&mut expected);
        assert_eq!(rows, expected);
    }

    #[test]
    fn unknown_names_and_bad_geometry_are_errors() {
        let err = Camera::from_name_and_params("fisheye", &[1.0], 640, 480, None).unwrap_err();
        assert!(
            err.to_string()
                .contains("pinhole, brown, photogrammetric, bal"),
            "{err}"
        );
        let params = [0.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert!(Camera::from_name_and_params("photogrammetric", &params, 0, 480, None).is_err());
        let cam = Camera::from_name_and_params("photogrammetric", &params, 640, 480, None).unwrap();
        assert_eq!(cam.geometry().unwrap().pixel_size, 1.0);
        assert!(Camera::from_name_and_params("brown", &params, 640, 480, None).is_err());
    }
}
