//! The undistortion map of an image and bilinear resampling through it.
//!
//! ```text
//! output pixel (u', v'):  x_n = ((u' − cx')/fx', (v' − cy')/fy')
//!                         uv  = project_source(x_n, 1)                      (the source pixel)
//! valid when  uv ∈ [0, W−1] × [0, H−1]  and  unproject_source(uv) = x_n     (inner branch)
//! value = bilinear:  (1−a)(1−b) I(i, j) + a(1−b) I(i+1, j) + (1−a) b I(i, j+1) + a b I(i+1, j+1)
//!         i = ⌊u⌋ (at most W − 2), a = u − i, and likewise j, b; invalid pixels get the fill value
//! ```
//! Integer samples are rounded to nearest and clamped; alpha channels are interpolated like
//! the others (not premultiplied). Rows are computed in parallel; the result does not depend on
//! the thread count.

use image::{DynamicImage, ImageBuffer, Pixel, Primitive};
use nalgebra::{Vector2, Vector3};
use rayon::prelude::*;

use super::points::normalized;
use crate::camera::{Camera, CameraModel, Pinhole};
use crate::{Error, Result};

/// Tolerance (normalised units, relative) of the inner-branch check of a map entry.
const BRANCH_TOLERANCE: f64 = 1e-8;

/// For every pixel of the output image, the source pixel it samples (or `None`: invalid).
#[derive(Clone, Debug, PartialEq)]
pub struct PixelMap {
    /// Output width, pixels.
    pub width: u32,
    /// Output height, pixels.
    pub height: u32,
    /// Source image width the map expects, pixels.
    pub source_width: u32,
    /// Source image height the map expects, pixels.
    pub source_height: u32,
    /// Row-major `width × height` source pixels.
    pub source: Vec<Option<Vector2<f64>>>,
}

impl PixelMap {
    /// The source pixel sampled by output pixel `(u, v)`; `None` when invalid or outside.
    pub fn get(&self, u: u32, v: u32) -> Option<Vector2<f64>> {
        if u >= self.width || v >= self.height {
            return None;
        }
        self.source[v as usize * self.width as usize + u as usize]
    }

    /// Number of valid output pixels.
    pub fn valid_count(&self) -> usize {
        self.source.iter().filter(|s| s.is_some()).count()
    }
}

/// Refuses a map that cannot be made: the `bal` model, an empty image, an output beyond the
/// memory budget (checked before allocating).
pub(crate) fn check_map_request(
    camera: &Camera,
    source_width: u32,
    source_height: u32,
    width: u32,
    height: u32,
) -> Result<()> {
    if matches!(camera, Camera::Bal(_)) {
        return Err(Error::Invalid(
            "the `bal` model (looking down −z) cannot be undistorted".into(),
        ));
    }
    if source_width == 0 || source_height == 0 || width == 0 || height == 0 {
        return Err(Error::Invalid(format!(
            "cannot map a {source_width}×{source_height} image onto {width}×{height}"
        )));
    }
    crate::limits::check_image("the undistorted image", width, height, 24)
        .map_err(|e| Error::invalid_argument("width × height", e.to_string()))?;
    Ok(())
}

/// The map from the new pinhole camera `new` (a `width × height` output) into the
/// `source_width × source_height` image of `camera`; see the [module documentation](self).
pub fn undistortion_map(
    camera: &Camera,
    source_width: u32,
    source_height: u32,
    new: &Pinhole,
    width: u32,
    height: u32,
) -> Result<PixelMap> {
    check_map_request(camera, source_width, source_height, width, height)?;
    let k = new.params();
    let (w_max, h_max) = (
        f64::from(source_width) - 1.0,
        f64::from(source_height) - 1.0,
    );
    let entry = |u: u32, v: u32| -> Option<Vector2<f64>> {
        let xn = Vector2::new((f64::from(u) - k[2]) / k[0], (f64::from(v) - k[3]) / k[1]);
        let uv = camera.project(&Vector3::new(xn.x, xn.y, 1.0))?;
        let inside = uv.x >= 0.0 && uv.y >= 0.0 && uv.x <= w_max && uv.y <= h_max;
        if !inside {
            return None;
        }
        let back = normalized(camera, &uv).ok()?;
        ((back - xn).norm() <= BRANCH_TOLERANCE * xn.norm().max(1.0)).then_some(uv)
    };
    let mut source = vec![None; width as usize * height as usize];
    source
        .par_chunks_mut(width as usize)
        .enumerate()
        .for_each(|(v, row)| {
            for (u, dst) in row.iter_mut().enumerate() {
                *dst = entry(u as u32, v as u32);
            }
        });
    Ok(PixelMap {
        width,
        height,
        source_width,
        source_height,
        source,
    })
}

/// A subpixel type the resampler reads and writes.
pub trait Sample: Primitive + Send + Sync {
    /// The value as `f64`.
    fn to_f64(self) -> f64;
    /// The nearest representable value (rounded and clamped for integers).
    fn from_f64(x: f64) -> Self;
}

impl Sample for u8 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(x: f64) -> Self {
        x.round().clamp(0.0, 255.0) as u8
    }
}

impl Sample for u16 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(x: f64) -> Self {
        x.round().clamp(0.0, 65535.0) as u16
    }
}

impl Sample for f32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

/// Resamples `image` through `map` (bilinear); invalid pixels get `fill`.
pub fn remap<P>(
    image: &ImageBuffer<P, Vec<P::Subpixel>>,
    map: &PixelMap,
    fill: P,
) -> Result<ImageBuffer<P, Vec<P::Subpixel>>>
where
    P: Pixel + Send + Sync,
    P::Subpixel: Sample,
{
    let (sw, sh) = image.dimensions();
    if (sw, sh) != (map.source_width, map.source_height) {
        return Err(Error::Invalid(format!(
            "the image is {sw}×{sh} pixels but the camera's images are {}×{}",
            map.source_width, map.source_height
        )));
    }
    let n = usize::from(P::CHANNEL_COUNT);
    let src: &[P::Subpixel] = image.as_raw();
    let at = |i: usize, j: usize, c: usize| src[(j * sw as usize + i) * n + c].to_f64();
    let fill_channels = fill.channels().to_vec();
    let mut out = ImageBuffer::<P, Vec<P::Subpixel>>::from_pixel(map.width, map.height, fill);
    let row_len = map.width as usize * n;
    let out_raw: &mut [P::Subpixel] = &mut out;
    out_raw
        .par_chunks_mut(row_len)
        .zip(map.source.par_chunks(map.width as usize))
        .for_each(|(row, sources)| {
            for (px, s) in row.chunks_mut(n).zip(sources) {
                let Some(uv) = s else {
                    px.copy_from_slice(&fill_channels);
                    continue;
                };
                // i ≤ W − 2 so that i + 1 exists; a reaches 1 at the last column.
                let i = (uv.x.floor() as usize).min((sw as usize).saturating_sub(2));
                let j = (uv.y.floor() as usize).min((sh as usize).saturating_sub(2));
                let (i1, j1) = ((i + 1).min(sw as usize - 1), (j + 1).min(sh as usize - 1));
                let (a, b) = (uv.x - i as f64, uv.y - j as f64);
                for (c, dst) in px.iter_mut().enumerate() {
                    let value = (1.0 - a) * (1.0 - b) * at(i, j, c)
                        + a * (1.0 - b) * at(i1, j, c)
                        + (1.0 - a) * b * at(i, j1, c)
                        + a * b * at(i1, j1, c);
                    *dst = P::Subpixel::from_f64(value);
                }
            }
        });
    Ok(out)
}

/// [`remap`] for any image the `image` crate decodes into 8-bit, 16-bit or 32-bit float
/// luma, luma-alpha, RGB or RGBA; invalid pixels are black (and transparent).
pub fn remap_image(image: &DynamicImage, map: &PixelMap) -> Result<DynamicImage> {
    use image::{Luma, LumaA, Rgb, Rgba};
    Ok(match image {
        DynamicImage::ImageLuma8(b) => DynamicImage::ImageLuma8(remap(b, map, Luma([0]))?),
        DynamicImage::ImageLumaA8(b) => DynamicImage::ImageLumaA8(remap(b, map, LumaA([0, 0]))?),
        DynamicImage::ImageRgb8(b) => DynamicImage::ImageRgb8(remap(b, map, Rgb([0; 3]))?),
        DynamicImage::ImageRgba8(b) => DynamicImage::ImageRgba8(remap(b, map, Rgba([0; 4]))?),
        DynamicImage::ImageLuma16(b) => DynamicImage::ImageLuma16(remap(b, map, Luma([0]))?),
        DynamicImage::ImageLumaA16(b) => DynamicImage::ImageLumaA16(remap(b, map, LumaA([0, 0]))?),
        DynamicImage::ImageRgb16(b) => DynamicImage::ImageRgb16(remap(b, map, Rgb([0; 3]))?),
        DynamicImage::ImageRgba16(b) => DynamicImage::ImageRgba16(remap(b, map, Rgba([0; 4]))?),
        DynamicImage::ImageRgb32F(b) => DynamicImage::ImageRgb32F(remap(b, map, Rgb([0.0; 3]))?),
        DynamicImage::ImageRgba32F(b) => DynamicImage::ImageRgba32F(remap(b, map, Rgba([0.0; 4]))?),
        other => {
            return Err(Error::Invalid(format!(
                "unsupported pixel type {:?} for undistortion",
                other.color()
            )));
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Luma, Rgb};

    #[test]
    fn bilinear_reproduces_a_linear_ramp_exactly() {
        // I(u, v) = 3u + 5v + 7 is reproduced exactly by bilinear interpolation at any
        // in-range source position; use a pure shift-and-scale pinhole mapping.
        let src = ImageBuffer::<Luma<f32>, Vec<f32>>::from_fn(40, 30, |u, v| {
            Luma([3.0 * u as f32 + 5.0 * v as f32 + 7.0])
        });
        let cam =
            Camera::from_name_and_params("pinhole", &[100.0, 100.0, 19.5, 14.5], 40, 30, None)
                .unwrap();
        let new = Pinhole::from_params(&[80.0, 75.0, 21.3, 15.9]).unwrap();
        let map = undistortion_map(&cam, 40, 30, &new, 40, 30).unwrap();
        let out = remap(&src, &map, Luma([-1.0])).unwrap();
        let mut checked = 0;
        for v in 0..30 {
            for u in 0..40 {
                let value = f64::from(out.get_pixel(u, v)[0]);
                match map.get(u, v) {
                    Some(uv) => {
                        let want = 3.0 * uv.x + 5.0 * uv.y + 7.0;
                        assert!((value - want).abs() < 1e-4, "({u}, {v}): {value} vs {want}");
                        checked += 1;
                    }
                    None => assert_eq!(value, -1.0),
                }
            }
        }
        assert!(checked > 600, "{checked}");
        assert!(map.valid_count() < 1200, "a zoom-out leaves invalid pixels");
    }

    #[test]
    fn identity_map_copies_the_image_and_sizes_are_checked() {
        let cam = Camera::from_name_and_params("pinhole", &[100.0, 90.0, 10.0, 8.0], 20, 16, None)
            .unwrap();
        let Camera::Pinhole(same) = cam else {
            unreachable!()
        };
        let map = undistortion_map(&cam, 20, 16, &same, 20, 16).unwrap();
        assert_eq!(map.valid_count(), 320);
        let src = ImageBuffer::<Rgb<u8>, Vec<u8>>::from_fn(20, 16, |u, v| {
            Rgb([(u * 7) as u8, (v * 11) as u8, (u + v) as u8])
        });
        let out = remap_image(&DynamicImage::ImageRgb8(src.clone()), &map).unwrap();
        assert_eq!(out.as_rgb8().unwrap(), &src);
        let wrong = DynamicImage::ImageRgb8(ImageBuffer::new(21, 16));
        let err = remap_image(&wrong, &map).unwrap_err();
        assert!(err.to_string().contains("21×16"), "{err}");
    }

    #[test]
    fn pixels_beyond_the_fold_are_invalid() {
        // k1 = −0.6 folds at r ≈ 0.745 (value ≈ 0.497): an alpha = 1-like wide camera sees
        // normalised points beyond the fold, which must not wrap back into the image.
        let cam = Camera::from_name_and_params(
            "brown",
            &[300.0, 300.0, 159.5, 119.5, -0.6, 0.0, 0.0, 0.0, 0.0],
            320,
            240,
            None,
        )
        .unwrap();
        let wide = Pinhole::from_params(&[60.0, 60.0, 159.5, 119.5]).unwrap();
        let map = undistortion_map(&cam, 320, 240, &wide, 320, 240).unwrap();
        for v in 0..240 {
            for u in 0..320 {
                let xn = Vector2::new((f64::from(u) - 159.5) / 60.0, (f64::from(v) - 119.5) / 60.0);
                if xn.norm() > 0.75 {
                    assert!(map.get(u, v).is_none(), "({u}, {v}) r = {}", xn.norm());
                }
            }
        }
        assert!(map.valid_count() > 0);
    }
}
