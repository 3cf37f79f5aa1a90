//! A renderer of synthetic target images with known truth: any [`Target`] (chessboard,
//! AprilGrid) seen through any [`Lens`] (a ba-core [`Camera`] or an [`Equidistant`] fisheye),
//! with the photometric effects of a real camera.
//!
//! ```text
//! geometry:    target coordinates at the pixel corners (u ± ½, v ± ½) from the lens's inverse
//!              and the target plane; inside a pixel they are interpolated bilinearly (the map
//!              is smooth at the scale of a pixel); a pixel whose 3 × 3 probes agree takes that
//!              value, the others average (4n)² sub-samples (R2 sequence, shifted per pixel); grey = dark + reflectance·(light − dark), background off the target
//! optics:      Gaussian point-spread function of σ = blur_sigma_px (0: none)
//! lighting:    grey ← grey·g(u, v), a smooth gain field, g = 1 − falloff·t,
//!              t = ½·(linear ramp across the image along a seeded direction, 0 → 1)
//!                + ½·(r/r_max)² about a seeded centre (vignetting-like),  t ∈ [0, 1]
//! response:    grey ← 255·(grey/255)^gamma
//! sensor:      grey ← grey + N(0, noise_grey²), seeded (ChaCha8), then rounded to 8 bits
//! truth:       every target point projected through the lens (no noise), kept when it falls
//!              inside [0, W − 1] × [0, H − 1]
//! ```
//! Pixel coordinates follow [`crate::conventions`]: `(0, 0)` is the centre of the top-left
//! pixel. The truth is exact: the rendered image is a sampled, blurred copy of the same
//! geometry, so a perfect detector lands on it up to the sampling (about 0.01 px at 8×8
//! sub-samples).

pub mod equidistant;
pub mod target;

pub use equidistant::Equidistant;
pub use target::{Board, Target, tag36h11_code};

use image::{GrayImage, ImageBuffer, Luma};
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::geometry::Pose;

/// A 16-bit grey image.
pub type Gray16 = ImageBuffer<Luma<u16>, Vec<u16>>;

/// What the renderer images through.
#[derive(Clone, Debug)]
pub enum Lens {
    /// A ba-core camera model (pinhole, Brown, photogrammetric).
    Camera(Camera),
    /// The equidistant fisheye of [`equidistant`].
    Equidistant(Equidistant),
}

impl From<Camera> for Lens {
    fn from(camera: Camera) -> Self {
        Lens::Camera(camera)
    }
}

impl Lens {
    /// The pixel of camera-frame point `p`, `None` when the lens does not image it.
    pub fn project(&self, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        match self {
            Lens::Camera(c) => c.project(p),
            Lens::Equidistant(e) => e.project(p),
        }
    }

    /// A ray (camera frame) through pixel `uv`, `None` where the lens has none.
    pub fn unproject(&self, uv: &Vector2<f64>) -> Option<Vector3<f64>> {
        match self {
            Lens::Camera(c) => c.unproject(uv),
            Lens::Equidistant(e) => e.unproject(uv),
        }
    }
}

/// The photometric side of a render; see the [module documentation](self).
#[derive(Clone, Debug, PartialEq)]
pub struct Photometric {
    /// Grey level (0–255) of black print under full light.
    pub dark: f64,
    /// Grey level of white print under full light.
    pub light: f64,
    /// Grey level off the target.
    pub background: f64,
    /// σ of the Gaussian point-spread function, pixels (0: none).
    pub blur_sigma_px: f64,
    /// Exponent of the response curve `255·(grey/255)^gamma` (1: linear).
    pub gamma: f64,
    /// Depth of the gain field, in `[0, 1)`: the darkest part of the image gets
    /// `1 − falloff` of the light (0: even lighting).
    pub falloff: f64,
    /// σ of the sensor noise in grey levels (0: none).
    pub noise_grey: f64,
    /// Seed of the noise and of the gain field's direction and centre.
    pub seed: u64,
}

impl Default for Photometric {
    fn default() -> Self {
        Photometric {
            dark: 30.0,
            light: 220.0,
            background: 128.0,
            blur_sigma_px: 1.0,
            gamma: 1.0,
            falloff: 0.0,
            noise_grey: 0.0,
            seed: 1,
        }
    }
}

/// Size, sampling and photometry of a render.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// `n`: pixels on an edge average `(4n)²` reflectance samples (see the module docs).
    pub supersample: u32,
    /// Photometric effects.
    pub photometric: Photometric,
}

/// A rendered image with its truth.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The 8-bit grey image.
    pub image: GrayImage,
    /// `(id, uv)` of every target point inside the image, exact, in id order.
    pub truth: Vec<(usize, Vector2<f64>)>,
}

/// Renders `target` seen through `lens` at `cam_from_target`; see the
/// [module documentation](self).
pub fn render(
    target: &Target,
    lens: &Lens,
    cam_from_target: &Pose,
    settings: &RenderSettings,
) -> Rendered {
    let (w, h) = (settings.width, settings.height);
    let ph = &settings.photometric;
    let mut grey = render_levels(
        target,
        lens,
        cam_from_target,
        w,
        h,
        settings.supersample,
        [ph.dark, ph.light, ph.background],
    );
    if ph.blur_sigma_px > 0.0 {
        grey = blur(&grey, w as usize, h as usize, ph.blur_sigma_px);
    }
    let mut rng = ChaCha8Rng::seed_from_u64(ph.seed);
    let gain = gain_field(w, h, ph.falloff, &mut rng);
    let noise = Normal::new(0.0, ph.noise_grey.max(0.0)).ok();
    let mut image = GrayImage::new(w, h);
    for ((dst, g), gain) in image.iter_mut().zip(grey).zip(gain) {
        let lit = (g * gain).clamp(0.0, 255.0);
        let shaped = if ph.gamma == 1.0 {
            lit
        } else {
            255.0 * (lit / 255.0).powf(ph.gamma)
        };
        let noisy = match noise {
            Some(n) if ph.noise_grey > 0.0 => shaped + n.sample(&mut rng),
            _ => shaped,
        };
        *dst = noisy.round().clamp(0.0, 255.0) as u8;
    }
    Rendered {
        image,
        truth: truth(target, lens, cam_from_target, w, h),
    }
}

/// `(id, uv)` of every point of `target` that `lens` images inside a `width × height` image
/// at `cam_from_target` (exact projections), in id order.
pub fn truth(
    target: &Target,
    lens: &Lens,
    cam_from_target: &Pose,
    width: u32,
    height: u32,
) -> Vec<(usize, Vector2<f64>)> {
    let (umax, vmax) = (f64::from(width) - 1.0, f64::from(height) - 1.0);
    target
        .points()
        .into_iter()
        .filter_map(|(id, p)| {
            let uv = lens.project(&cam_from_target.transform_point(&p))?;
            (uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= umax && uv.y <= vmax).then_some((id, uv))
        })
        .collect()
}

/// The noise-free, unblurred grey levels (row-major) of `target` in a `width × height` image:
/// `levels = [dark, light, background]`.
fn render_levels(
    target: &Target,
    lens: &Lens,
    cam_from_target: &Pose,
    width: u32,
    height: u32,
    supersample: u32,
    levels: [f64; 3],
) -> Vec<f64> {
    let [dark, light, background] = levels;
    let target_from_cam = cam_from_target.inverse();
    let r = target_from_cam.rotation.to_rotation_matrix().into_inner();
    let origin = target_from_cam.translation;
    // Target coordinates where the ray through pixel position (u, v) meets the target plane.
    let hit = |u: f64, v: f64| -> Option<Vector2<f64>> {
        let d = r * lens.unproject(&Vector2::new(u, v))?;
        let lambda = -origin.z / d.z;
        (lambda.is_finite() && lambda > 0.0).then(|| (origin + d * lambda).xy())
    };
    let w1 = width as usize + 1;
    let h1 = height as usize + 1;
    let mut corners = vec![None; w1 * h1];
    corners.par_chunks_mut(w1).enumerate().for_each(|(j, row)| {
        for (i, dst) in row.iter_mut().enumerate() {
            *dst = hit(i as f64 - 0.5, j as f64 - 0.5);
        }
    });
    let n = supersample.max(1);
    let mut out = vec![background; width as usize * height as usize];
    out.par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(j, row)| {
            for (i, dst) in row.iter_mut().enumerate() {
                let quad = [
                    corners[j * w1 + i],
                    corners[j * w1 + i + 1],
                    corners[(j + 1) * w1 + i],
                    corners[(j + 1) * w1 + i + 1],
                ];
                let [Some(p00), Some(p10), Some(p01), Some(p11)] = quad else {
                    continue;
                };
                let at = |a: f64, b: f64| {
                    let p = p00 * ((1.0 - a) * (1.0 - b))
                        + p10 * (a * (1.0 - b))
                        + p01 * ((1.0 - a) * b)
                        + p11 * (a * b);
                    match target.reflectance(p.x, p.y) {
                        Some(rho) => dark + rho * (light - dark),
                        None => background,
                    }
                };
                // A pixel whose 3 × 3 probes agree is uniform; only the others (edges,
                // about one pixel in ten) are integrated with (4n)² sub-samples.
                let probe = at(0.5, 0.5);
                let uniform = [0.0, 0.5, 1.0]
                    .iter()
                    .all(|&a| [0.0, 0.5, 1.0].iter().all(|&b| at(a, b) == probe));
                if uniform {
                    *dst = probe;
                    continue;
                }
                let shift = pixel_shift(i, j);
                let m = (4 * n) * (4 * n);
                let sum: f64 = (0..m)
                    .map(|k| {
                        let (a, b) = sample_offset(k, shift);
                        at(a, b)
                    })
                    .sum();
                *dst = sum / f64::from(m);
            }
        });
    out
}

/// Sub-sample `k` inside a pixel: the R2 low-discrepancy sequence, shifted by `shift`
/// (modulo 1). A regular n × n grid would put the edges of a nearly axis-aligned square at
/// multiples of 1/n in every pixel alike, a bias of up to 1/(2n) px; the per-pixel shift makes
/// those errors independent from pixel to pixel, so they average out along an edge.
fn sample_offset(k: u32, shift: (f64, f64)) -> (f64, f64) {
    const A1: f64 = 0.754_877_666_246_692_7;
    const A2: f64 = 0.569_840_290_998_053_3;
    let k = f64::from(k);
    ((shift.0 + k * A1).fract(), (shift.1 + k * A2).fract())
}

/// A pseudo-random shift in `[0, 1)²` for pixel `(i, j)` (an integer hash, deterministic).
fn pixel_shift(i: usize, j: usize) -> (f64, f64) {
    let mut x = (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (j as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    x ^= x >> 31;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 29;
    let unit = |v: u64| (v >> 11) as f64 / (1u64 << 53) as f64;
    (unit(x), unit(x.rotate_left(32)))
}

/// The gain field `g = 1 − falloff·t` of the [module documentation](self), row-major.
fn gain_field(width: u32, height: u32, falloff: f64, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let n = width as usize * height as usize;
    if falloff <= 0.0 {
        return vec![1.0; n];
    }
    let (w, h) = (f64::from(width), f64::from(height));
    let angle = super::uniform(rng, 0.0, std::f64::consts::TAU);
    let (cu, cv) = (
        super::uniform(rng, 0.0, w - 1.0),
        super::uniform(rng, 0.0, h - 1.0),
    );
    let dir = Vector2::new(angle.cos(), angle.sin());
    let project = |u: f64, v: f64| dir.dot(&Vector2::new(u, v));
    let ends = [
        (0.0, 0.0),
        (w - 1.0, 0.0),
        (0.0, h - 1.0),
        (w - 1.0, h - 1.0),
    ];
    let lo = ends
        .iter()
        .map(|&(u, v)| project(u, v))
        .fold(f64::MAX, f64::min);
    let hi = ends
        .iter()
        .map(|&(u, v)| project(u, v))
        .fold(f64::MIN, f64::max);
    let r2max = ends
        .iter()
        .map(|&(u, v)| (u - cu).powi(2) + (v - cv).powi(2))
        .fold(0.0, f64::max)
        .max(1.0);
    let falloff = falloff.min(0.99);
    let t: Vec<f64> = (0..n)
        .map(|k| {
            let (u, v) = ((k % width as usize) as f64, (k / width as usize) as f64);
            let ramp = (project(u, v) - lo) / (hi - lo).max(1e-9);
            let radial = ((u - cu).powi(2) + (v - cv).powi(2)) / r2max;
            0.5 * ramp + 0.5 * radial
        })
        .collect();
    let (tmin, tmax) = t
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    let span = (tmax - tmin).max(1e-12);
    t.into_iter()
        .map(|x| 1.0 - falloff * (x - tmin) / span)
        .collect()
}

/// `src` (row-major `w × h`) convolved with a separable Gaussian of `sigma` pixels (radius
/// ⌈3σ⌉, edges clamped).
fn blur(src: &[f64], w: usize, h: usize, sigma: f64) -> Vec<f64> {
    let radius = (3.0 * sigma).ceil() as i64;
    let kernel: Vec<f64> = (-radius..=radius)
        .map(|k| (-((k * k) as f64) / (2.0 * sigma * sigma)).exp())
        .collect();
    let norm: f64 = kernel.iter().sum();
    let (wi, hi) = (w as i64, h as i64);
    let pass = |src: &[f64], horizontal: bool| -> Vec<f64> {
        let mut out = vec![0.0; src.len()];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, dst) in row.iter_mut().enumerate() {
                let mut acc = 0.0;
                for (k, c) in kernel.iter().enumerate() {
                    let o = k as i64 - radius;
                    let (xx, yy) = if horizontal {
                        ((x as i64 + o).clamp(0, wi - 1), y as i64)
                    } else {
                        (x as i64, (y as i64 + o).clamp(0, hi - 1))
                    };
                    acc += c * src[(yy * wi + xx) as usize];
                }
                *dst = acc / norm;
            }
        });
        out
    };
    pass(&pass(src, true), false)
}

/// Grey levels of [`render_chessboard`] (16-bit).
const DARK16: f64 = 4000.0;
const LIGHT16: f64 = 60000.0;
const BACKGROUND16: f64 = 30000.0;
/// The optical blur of [`render_chessboard`] (σ in pixels): real lenses do not image edges
/// sharper than about a pixel, and bilinear resampling of a sharper edge moves it by up to
/// 0.1 px depending on its sub-pixel phase.
const PSF_SIGMA: f64 = 1.0;

/// Renders `board` seen by `camera` at `cam_from_board` into a 16-bit `width × height` image
/// with `supersample × supersample` samples per pixel, blurred by a Gaussian PSF of σ = 1 px,
/// without noise (the renderer the undistortion tests use).
pub fn render_chessboard(
    camera: &Camera,
    cam_from_board: &Pose,
    board: &Board,
    width: u32,
    height: u32,
    supersample: u32,
) -> Gray16 {
    let levels = render_levels(
        &Target::Chessboard(*board),
        &Lens::Camera(*camera),
        cam_from_board,
        width,
        height,
        supersample,
        [DARK16, LIGHT16, BACKGROUND16],
    );
    let blurred = blur(&levels, width as usize, height as usize, PSF_SIGMA);
    let mut out = Gray16::new(width, height);
    for (dst, v) in out.iter_mut().zip(blurred) {
        *dst = v.round().clamp(0.0, 65535.0) as u16;
    }
    out
}

/// `image` convolved with a separable Gaussian of `sigma` pixels (radius ⌈3σ⌉, edges clamped).
pub fn gaussian_blur(image: &Gray16, sigma: f64) -> Gray16 {
    let src: Vec<f64> = image.as_raw().iter().map(|&v| f64::from(v)).collect();
    let blurred = blur(&src, image.width() as usize, image.height() as usize, sigma);
    let mut out = Gray16::new(image.width(), image.height());
    for (dst, v) in out.iter_mut().zip(blurred) {
        *dst = v.round().clamp(0.0, 65535.0) as u16;
    }
    out
}

/// The detectors' grey image ([`crate::detect::GrayImage`]) of an 8-bit render.
pub fn to_detector_image(image: &GrayImage) -> crate::detect::GrayImage {
    let (w, h) = image.dimensions();
    let data = image.as_raw().iter().map(|&v| f32::from(v)).collect();
    crate::detect::GrayImage::from_raw(w, h, data)
        .unwrap_or_else(|| crate::detect::GrayImage::new(w, h))
}

#[cfg(test)]
mod tests;

/// Renders every view of a simulated `scene` whose targets are chessboards (the `chessboard`
/// preset): `images[f][v]` is view `v` of frame `f`, seen by its camera at the frame's pose.
/// The seed of view `v` of frame `f` is `photometric.seed + 1000·f + v`, so every image has
/// its own noise. Other targets are an [`Error::Invalid`](crate::Error::Invalid).
pub fn render_scene_views(
    scene: &super::Scene,
    photometric: &Photometric,
    supersample: u32,
) -> crate::Result<Vec<Vec<GrayImage>>> {
    let targets = scene
        .targets
        .iter()
        .map(|t| match t {
            super::SimTarget::Chessboard {
                rows,
                cols,
                spacing,
                ..
            } => Ok(Target::Chessboard(Board {
                rows: *rows,
                cols: *cols,
                spacing: *spacing,
            })),
            other => Err(crate::Error::Invalid(format!(
                "images can be rendered only of chessboard targets, not of `{}`",
                other.name()
            ))),
        })
        .collect::<crate::Result<Vec<_>>>()?;
    let mut images = Vec::with_capacity(scene.frames.len());
    for (f, frame) in scene.frames.iter().enumerate() {
        let mut row = Vec::with_capacity(frame.views.len());
        for (v, view) in frame.views.iter().enumerate() {
            let cam = scene.cameras.get(view.camera).ok_or_else(|| {
                crate::Error::Invalid(format!("view {v} of frame {f}: no camera"))
            })?;
            let target = targets.get(view.target).ok_or_else(|| {
                crate::Error::Invalid(format!("view {v} of frame {f}: no target"))
            })?;
            let cam_from_target = cam.rig_from_camera.inverse() * frame.rig_from_world;
            let settings = RenderSettings {
                width: cam.width,
                height: cam.height,
                supersample,
                photometric: Photometric {
                    seed: photometric.seed.wrapping_add(1000 * f as u64 + v as u64),
                    ..photometric.clone()
                },
            };
            row.push(
                render(
                    target,
                    &Lens::Camera(cam.camera),
                    &cam_from_target,
                    &settings,
                )
                .image,
            );
        }
        images.push(row);
    }
    Ok(images)
}
