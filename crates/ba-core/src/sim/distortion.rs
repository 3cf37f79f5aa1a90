//! How the correction `Δ` of a simulated `photogrammetric` camera enters its observations.
//!
//! ```text
//! x̄ᵢ = (f X_c/Z_c, −f Y_c/Z_c)      ideal image-plane coordinates, relative to (x0, y0)
//! model (default)   x̄ + Δ(x̄) = x̄ᵢ    the camera model (seed 001 eqs. 1.5.13–14): Δ at the
//!                                     measured point, solved for it
//! added             x̄ = x̄ᵢ + Δ(x̄ᵢ)   Δ at the ideal point, added: to first order the opposite
//!                                     sign, since the model gives x̄ ≈ x̄ᵢ − Δ(x̄ᵢ)
//! pixels            u = (W − 1)/2 + (x0 + x̄)/s,   v = (H − 1)/2 − (y0 + ȳ)/s
//! ```
//! Seed 001's own simulation (§6.2, its `proietta.m`) made its image points the `added` way:
//! only then does the DLT on them reproduce the thesis's figures (to 0.01; with the model's
//! way the projection centre of photo 1 is 2–10 units off). `docs/calibration.md` gives the
//! commands and the figures. A scene made the `added` way is not explained exactly by its own
//! truth: calibrating it leaves residuals of the size of the difference (up to ~2 Δ).

use nalgebra::{Vector2, Vector3};

use super::{Scene, SimTarget};
use crate::camera::{Camera, InverseCorrection};
use crate::{Error, Result};

/// How a photogrammetric camera's correction is applied to simulated observations (see the
/// [module documentation](self)).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DistortionApplied {
    /// As the camera model defines it: `x̄ + Δ(x̄) = x̄ᵢ`.
    #[default]
    Model,
    /// Evaluated at the ideal point and added: `x̄ = x̄ᵢ + Δ(x̄ᵢ)` (seed 001 §6.2's way).
    Added,
}

/// The pixel of camera-frame point `p_cam` in the photogrammetric `camera` with `Δ` added at
/// the ideal point (`x̄ = x̄ᵢ + Δ(x̄ᵢ)`); `None` behind the camera or for another model.
pub fn project_added(camera: &Camera, p_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
    let Camera::Photogrammetric(_) = camera else {
        return None;
    };
    let geometry = camera.geometry()?;
    if !p_cam.z.is_finite() || p_cam.z <= 0.0 {
        return None;
    }
    let p = camera.params();
    let (x0, y0, f) = (p[0], p[1], p[2]);
    let correction = InverseCorrection {
        f,
        k1: p[3],
        k2: p[4],
        k3: p[5],
        p1: p[6],
        p2: p[7],
    };
    let ideal = Vector2::new(f * p_cam.x / p_cam.z, -f * p_cam.y / p_cam.z);
    // `InverseCorrection::ideal` is `G(x̄) = x̄ + Δ(x̄)`; here evaluated at the ideal point.
    let measured = correction.ideal(&ideal);
    let centre = geometry.centre_px();
    let s = geometry.pixel_size;
    Some(Vector2::new(
        centre.x + (x0 + measured.x) / s,
        centre.y - (y0 + measured.y) / s,
    ))
}

/// Re-makes the observations of `scene` with `how`: for [`DistortionApplied::Added`] every
/// observation becomes [`project_added`] of its point plus the noise it was drawn with (the
/// difference between it and the model's projection), so the noise stays the same draw.
/// [`DistortionApplied::Model`] leaves the scene as generated.
///
/// Errors when a camera is not `photogrammetric` (naming it) or a point cannot be projected.
pub fn apply(scene: &mut Scene, how: DistortionApplied) -> Result<()> {
    if how == DistortionApplied::Model {
        return Ok(());
    }
    if let Some(cam) = scene
        .cameras
        .iter()
        .find(|c| !matches!(c.camera, Camera::Photogrammetric(_)))
    {
        return Err(Error::invalid_argument(
            "distortion",
            format!(
                "the correction can be added at the ideal point only for photogrammetric \
                 cameras; camera \"{}\" is {}",
                cam.name,
                cam.camera.model_name()
            ),
        ));
    }
    for f in 0..scene.frames.len() {
        for v in 0..scene.frames[f].views.len() {
            let view = &scene.frames[f].views[v];
            let cam = &scene.cameras[view.camera];
            let cam_from_world = cam.rig_from_camera.inverse() * scene.frames[f].rig_from_world;
            let mut points = Vec::with_capacity(view.points.len());
            for &(id, uv) in &view.points {
                let p_world = world_point(scene, view.target, id)?;
                let p_cam = cam_from_world.transform_point(&p_world);
                let unprojectable = || {
                    Error::Invalid(format!(
                        "point {id} cannot be projected into camera \"{}\"",
                        cam.name
                    ))
                };
                let model = cam.camera.project(&p_cam).ok_or_else(unprojectable)?;
                let added = project_added(&cam.camera, &p_cam).ok_or_else(unprojectable)?;
                points.push((id, added + (uv - model)));
            }
            scene.frames[f].views[v].points = points;
        }
    }
    Ok(())
}

/// The world coordinates of point `id` of target `target` of `scene`.
fn world_point(scene: &Scene, target: usize, id: u32) -> Result<Vector3<f64>> {
    let missing = || Error::Invalid(format!("the scene has no point {id} of target {target}"));
    match scene.targets.get(target).ok_or_else(missing)? {
        SimTarget::Chessboard { cols, spacing, .. } => Ok(Vector3::new(
            f64::from(id % cols) * spacing,
            f64::from(id / cols) * spacing,
            0.0,
        )),
        SimTarget::Points { points, .. } => points
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, p)| *p)
            .ok_or_else(missing),
        SimTarget::Static { .. } => scene
            .points
            .iter()
            .find(|(i, _)| *i == id)
            .map(|(_, p)| *p)
            .ok_or_else(missing),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{ChessboardOptions, Preset, SimOptions, generate};

    fn thesis(noise_px: f64) -> Scene {
        generate(&Preset::ThesisTwoPlane, &SimOptions { noise_px, seed: 3 }).unwrap()
    }

    #[test]
    fn added_is_the_ideal_point_plus_the_correction_at_it() {
        let scene = thesis(0.0);
        let cam = &scene.cameras[0];
        let Camera::Photogrammetric(_) = cam.camera else {
            panic!("photogrammetric")
        };
        let p = cam.camera.params();
        let (f, k1, k3, p2) = (p[2], p[3], p[5], p[7]);
        let p_cam = Vector3::new(1000.0, -700.0, 1500.0);
        let uv = project_added(&cam.camera, &p_cam).unwrap();
        // By hand (K2 = P1 = 0 for photo 1): x̄ = x̄ᵢ + Δ(x̄ᵢ).
        let (x, y) = (f * p_cam.x / p_cam.z, -f * p_cam.y / p_cam.z);
        let r2 = x * x + y * y;
        let radial = k1 * r2 + k3 * r2 * r2 * r2;
        let xm = x + x * radial + 2.0 * p2 * x * y;
        let ym = y + y * radial + p2 * (r2 + 2.0 * y * y);
        let g = cam.camera.geometry().unwrap();
        let expect = Vector2::new(
            (f64::from(g.width) - 1.0) / 2.0 + (p[0] + xm) / g.pixel_size,
            (f64::from(g.height) - 1.0) / 2.0 - (p[1] + ym) / g.pixel_size,
        );
        assert!((uv - expect).norm() < 1e-9, "{uv} vs {expect}");
        // The model's projection is displaced the other way, by the same to first order
        // (the second order, dΔ/dx̄ · Δ, is a few % here).
        let model = cam.camera.project(&p_cam).unwrap();
        let ideal = Vector2::new(
            (f64::from(g.width) - 1.0) / 2.0 + (p[0] + x) / g.pixel_size,
            (f64::from(g.height) - 1.0) / 2.0 - (p[1] + y) / g.pixel_size,
        );
        let (d_added, d_model) = (uv - ideal, model - ideal);
        assert!(d_added.norm() > 1.0, "Δ of {} px", d_added.norm());
        assert!(
            (d_added + d_model).norm() < 0.1 * d_added.norm(),
            "{d_added} vs {d_model}"
        );
    }

    #[test]
    fn applying_keeps_the_noise_draw_and_refuses_other_models() {
        let (clean, noisy) = (thesis(0.0), thesis(0.5));
        let (mut clean_added, mut noisy_added) = (clean.clone(), noisy.clone());
        apply(&mut clean_added, DistortionApplied::Added).unwrap();
        apply(&mut noisy_added, DistortionApplied::Added).unwrap();
        let pairs = |a: &Scene, b: &Scene| -> Vec<Vector2<f64>> {
            a.frames[0]
                .views
                .iter()
                .zip(&b.frames[0].views)
                .flat_map(|(va, vb)| va.points.iter().zip(&vb.points))
                .map(|((ia, ua), (ib, ub))| {
                    assert_eq!(ia, ib);
                    ua - ub
                })
                .collect()
        };
        let noise = pairs(&noisy, &clean);
        let noise_added = pairs(&noisy_added, &clean_added);
        assert_eq!(noise.len(), 120);
        for (a, b) in noise.iter().zip(&noise_added) {
            assert!((a - b).norm() < 1e-9, "{a} vs {b}");
        }
        // The observations moved (by the difference of the two ways, pixels here).
        let moved = pairs(&clean_added, &clean);
        assert!(moved.iter().any(|d| d.norm() > 1.0));
        let mut model = clean.clone();
        apply(&mut model, DistortionApplied::Model).unwrap();
        assert!(pairs(&model, &clean).iter().all(|d| d.norm() == 0.0));
        let mut brown = generate(
            &Preset::Chessboard(ChessboardOptions {
                views: 2,
                ..ChessboardOptions::default()
            }),
            &SimOptions::default(),
        )
        .unwrap();
        let err = apply(&mut brown, DistortionApplied::Added).unwrap_err();
        assert!(err.to_string().contains("\"left\" is brown"), "{err}");
    }
}
