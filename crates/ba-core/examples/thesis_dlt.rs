//! The DLT of each photo of seed 001 §6.2's simulated experiment, in photogrammetric terms
//! (`X_L Y_L Z_L`, `x0 y0`, `ω φ κ`, `f`), next to the thesis's figures.
//!
//! ```text
//! cargo run -p ba-core --example thesis_dlt                       # simulates both ways itself
//! cargo run -p ba-core --example thesis_dlt -- OBSERVATIONS.json [PIXEL_SIZE]
//! ```
//! Each is computed the seed's way — its least squares (`L12 = 1`, eq. 4.2.5,
//! `ba_core::init::dlt::estimate_seed`) and its decomposition without a skew term (κ from the
//! first row as estimated) — and bacal's way (the normalised DLT, `estimate`, and the
//! decomposition that separates the skew).
//! Without an argument it simulates the `thesis-two-plane` preset without noise twice: with
//! the correction as the camera model defines it (`x̄ + Δ(x̄) = x̄ᵢ`) and added at the ideal
//! point (`x̄ = x̄ᵢ + Δ(x̄ᵢ)`, `bacal simulate --distortion added`, see
//! `ba_core::sim::distortion`). With a file (e.g. the `observations.json` of `bacal simulate
//! --preset thesis-two-plane --noise-px 0 --distortion added --out DIR`) it reads that instead;
//! `PIXEL_SIZE` (plane units per pixel) defaults to the preset's 0.001.

use ba_core::camera::ImageGeometry;
use ba_core::init::dlt;
use ba_core::init::photogrammetric::{PhotogrammetricDecomposition, image_plane_coordinates};
use ba_core::io::observations::{self, Observations, TargetKind};
use ba_core::sim::{self, DistortionApplied, Preset, SimOptions};
use nalgebra::{Vector2, Vector3};

/// The thesis's DLT figures (§6.2, after its figures 6.4 and 6.11), photo 1 and photo 2:
/// `X_L, Y_L, Z_L, x0, y0, ω, φ, κ (degrees), f`.
const THESIS: [[f64; 9]; 2] = [
    [
        48.85, 49.43, 1494.73, 0.23, 0.19, 14.9884, 30.8577, 9.679, 1.18,
    ],
    [
        -30.52, -39.53, 1396.31, -0.15, -0.09, -14.81, 20.43, -9.87, 1.09,
    ],
];

const NAMES: [&str; 9] = ["X_L", "Y_L", "Z_L", "x0", "y0", "ω°", "φ°", "κ°", "f"];

/// The thesis's figures of each camera from the DLT on its points: the seed's least squares
/// (`L12 = 1`, eq. 4.2.5) or bacal's normalised DLT (`ba_core::init::dlt::estimate`).
fn dlt_per_camera(
    obs: &Observations,
    pixel_size: f64,
    seed_least_squares: bool,
) -> Result<Vec<[f64; 9]>, ba_core::Error> {
    let frame = obs
        .frames
        .first()
        .ok_or_else(|| ba_core::Error::Invalid("the observations have no frame".into()))?;
    let mut out = Vec::new();
    for view in &frame.views {
        let spec = obs.camera(view.camera);
        let target = view
            .target
            .map(|t| &obs.targets[t.0 as usize])
            .ok_or_else(|| ba_core::Error::Invalid("a view without a target".into()))?;
        let TargetKind::Points(points) = &target.kind else {
            return Err(ba_core::Error::Invalid(
                "the target is not a set of control points".into(),
            ));
        };
        let (xyz, uv): (Vec<Vector3<f64>>, Vec<Vector2<f64>>) = view
            .points
            .iter()
            .filter_map(|p| points.get(&p.id).map(|x| (*x, p.uv_px)))
            .unzip();
        let geometry = ImageGeometry::try_new(spec.width, spec.height, Some(pixel_size))?;
        let plane = image_plane_coordinates(&geometry, &uv);
        let d: PhotogrammetricDecomposition = if seed_least_squares {
            dlt::estimate_seed(&xyz, &plane)?.decompose_photogrammetric()?
        } else {
            dlt::estimate(&xyz, &plane)?.decompose_photogrammetric()?
        };
        // The seed's decomposition has no skew term: its κ = atan2(−m21, m11) with the first
        // row not orthogonalised (fx m1 + s m2, normalised); bacal's separates the skew.
        let kappa = if seed_least_squares {
            let m11 = (d.fx * d.m[(0, 0)] + d.skew * d.m[(1, 0)]) / d.fx.hypot(d.skew);
            (-d.m[(1, 0)]).atan2(m11)
        } else {
            d.angles.kappa
        };
        out.push([
            d.center.x,
            d.center.y,
            d.center.z,
            d.x0,
            d.y0,
            d.angles.omega.to_degrees(),
            d.angles.phi.to_degrees(),
            kappa.to_degrees(),
            d.f,
        ]);
    }
    Ok(out)
}

fn print(label: &str, figures: &[[f64; 9]]) {
    println!("{label}");
    println!(
        "  {:<6} {:>12} {:>12} {:>12} {:>12} {:>9} {:>9}",
        "", "photo 1", "thesis", "|diff|", "photo 2", "thesis", "|diff|"
    );
    for (k, name) in NAMES.iter().enumerate() {
        let mut line = format!("  {name:<6}");
        for (photo, thesis) in figures.iter().zip(&THESIS) {
            line += &format!(
                " {:>12.4} {:>12} {:>12.4}",
                photo[k],
                thesis[k],
                (photo[k] - thesis[k]).abs()
            );
        }
        println!("{line}");
    }
    let worst = figures
        .iter()
        .zip(&THESIS)
        .flat_map(|(p, t)| p.iter().zip(t).map(|(a, b)| (a - b).abs()))
        .fold(0.0f64, f64::max);
    println!("  largest |diff|: {worst:.4}\n");
}

fn main() -> Result<(), ba_core::Error> {
    let mut args = std::env::args().skip(1);
    if let Some(path) = args.next() {
        let pixel_size = match args.next() {
            Some(s) => s.parse().map_err(|_| {
                ba_core::Error::invalid_argument("PIXEL_SIZE", format!("`{s}` is not a number"))
            })?,
            None => 0.001,
        };
        let obs = observations::read_file(std::path::Path::new(&path))?;
        for (label, seed) in [("the seed's DLT", true), ("bacal's DLT", false)] {
            print(
                &format!("{path}, {label}"),
                &dlt_per_camera(&obs, pixel_size, seed)?,
            );
        }
        return Ok(());
    }
    for (label, how) in [
        (
            "Δ as the camera model defines it (x̄ + Δ(x̄) = x̄ᵢ)",
            DistortionApplied::Model,
        ),
        (
            "Δ added at the ideal point (x̄ = x̄ᵢ + Δ(x̄ᵢ))",
            DistortionApplied::Added,
        ),
    ] {
        let options = SimOptions {
            noise_px: 0.0,
            seed: 1,
        };
        let mut scene = sim::generate(&Preset::ThesisTwoPlane, &options)?;
        sim::distortion::apply(&mut scene, how)?;
        let obs = sim::write::to_observations(&scene);
        for (method, seed) in [("the seed's DLT", true), ("bacal's DLT", false)] {
            print(
                &format!("{label}, {method}"),
                &dlt_per_camera(&obs, 0.001, seed)?,
            );
        }
    }
    Ok(())
}
