//! libmv camera-track problems (binary), as dumped by Blender's motion tracker and shipped with
//! Ceres (`data/libmv-ba-problems/`, documented in `examples/libmv_bundle_adjuster.cc`).
//!
//! ```text
//! u8      endianness: 'v' little, 'V' big
//! u8      marker space: 'P' pixels, 'N' normalized coordinates
//! 8 × f32 focal length, principal point x, y, k1, k2, k3, p1, p2
//! i32     number of cameras, then per camera: i32 image, 9 × f32 R (column-major), 3 × f32 t
//! i32     number of points,  then per point:  i32 track, 3 × f32 X
//! i32     number of markers, then per marker: i32 image, i32 track, 2 × f32 x, y
//! ```
//! Ids are non-negative, may have gaps and come in any order.
//!
//! # Projection (verified on the Tears of Steel problem)
//! ```text
//! x_cam = R X + t                     (R as stored, column-major: the pose is cam_from_world)
//! x = x_cam/z, y = y_cam/z, r² = x² + y²
//! x' = x(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)
//! y' = y(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y
//! u = f x' + cx,  v = f y' + cy
//! ```
//! This is the `brown` model of `shared/FORMATS.md` with `fx = fy = f`. On
//! `problem_01.bin` the stored solution reprojects with an RMS of 1.30 px over its 5421
//! markers, while the transposed rotation gives ~1700 px, which settles the convention.
//!
//! Rotations are stored as `f32` matrices; the reader projects each onto the nearest rotation
//! (SVD) after checking that it is orthonormal to within [`ORTHONORMALITY_TOLERANCE`].

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector2, Vector3};

use crate::geometry::pose::Pose;
use crate::{Error, Result};

/// Largest accepted entry of `RᵀR − I` for a stored rotation (the file holds `f32`s).
pub const ORTHONORMALITY_TOLERANCE: f64 = 1e-4;

/// How marker coordinates are expressed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerSpace {
    /// Pixels (`'P'`).
    Pixels,
    /// Normalized image coordinates (`'N'`).
    Normalized,
}

/// The intrinsics shared by every camera of the problem.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LibmvIntrinsics {
    /// Focal length, pixels.
    pub focal_px: f64,
    /// Principal point `x`, pixels.
    pub cx: f64,
    /// Principal point `y`, pixels.
    pub cy: f64,
    /// Radial coefficient of `r²`.
    pub k1: f64,
    /// Radial coefficient of `r⁴`.
    pub k2: f64,
    /// Radial coefficient of `r⁶`.
    pub k3: f64,
    /// Tangential coefficient.
    pub p1: f64,
    /// Tangential coefficient.
    pub p2: f64,
}

/// The camera of one image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LibmvCamera {
    /// The image id.
    pub image: u32,
    /// World to camera: `x_cam = R X + t`.
    pub cam_from_world: Pose,
}

/// The 3-D point of one track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LibmvPoint {
    /// The track id.
    pub track: u32,
    /// World coordinates.
    pub xyz: Vector3<f64>,
}

/// One 2-D marker: track `track` seen in image `image`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LibmvMarker {
    /// The image id.
    pub image: u32,
    /// The track id.
    pub track: u32,
    /// Marker position in [`LibmvProblem::marker_space`].
    pub xy: Vector2<f64>,
}

/// A marker whose image has a camera and whose track has a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResolvedMarker {
    /// Index into [`LibmvProblem::cameras`].
    pub camera: usize,
    /// Index into [`LibmvProblem::points`].
    pub point: usize,
    /// Marker position.
    pub xy: Vector2<f64>,
}

/// A whole libmv problem, in file order.
#[derive(Clone, Debug, PartialEq)]
pub struct LibmvProblem {
    /// Space of the marker coordinates.
    pub marker_space: MarkerSpace,
    /// Shared intrinsics.
    pub intrinsics: LibmvIntrinsics,
    /// Cameras, image ids distinct.
    pub cameras: Vec<LibmvCamera>,
    /// Points, track ids distinct.
    pub points: Vec<LibmvPoint>,
    /// Markers; some may name an image without camera or a track without point (libmv skips
    /// those, see [`LibmvProblem::resolve_markers`]).
    pub markers: Vec<LibmvMarker>,
}

impl LibmvIntrinsics {
    /// Projects a camera-frame point to pixels (see the module doc); `None` unless `z > 0`.
    pub fn project(&self, p_cam: &Vector3<f64>) -> Option<Vector2<f64>> {
        if p_cam.z <= 0.0 {
            return None;
        }
        let (x, y) = (p_cam.x / p_cam.z, p_cam.y / p_cam.z);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        Some(Vector2::new(
            self.focal_px * xd + self.cx,
            self.focal_px * yd + self.cy,
        ))
    }
}

impl LibmvProblem {
    /// The markers whose image and track both exist, as indices, and the number skipped.
    pub fn resolve_markers(&self) -> (Vec<ResolvedMarker>, usize) {
        let cameras: HashMap<u32, usize> = (self.cameras.iter().enumerate())
            .map(|(i, c)| (c.image, i))
            .collect();
        let points: HashMap<u32, usize> = (self.points.iter().enumerate())
            .map(|(i, p)| (p.track, i))
            .collect();
        let resolved: Vec<ResolvedMarker> = (self.markers.iter())
            .filter_map(|m| {
                Some(ResolvedMarker {
                    camera: *cameras.get(&m.image)?,
                    point: *points.get(&m.track)?,
                    xy: m.xy,
                })
            })
            .collect();
        let skipped = self.markers.len() - resolved.len();
        (resolved, skipped)
    }
}

/// Reads a libmv problem file.
pub fn read_file(path: &Path) -> Result<LibmvProblem> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse(&bytes, path)
}

/// A cursor over the file's bytes in its endianness.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    big_endian: bool,
    path: &'a Path,
}

impl Reader<'_> {
    fn error(&self, at: usize, msg: impl std::fmt::Display) -> Error {
        Error::Field {
            path: self.path.to_path_buf(),
            field: format!("byte {at}"),
            msg: msg.to_string(),
        }
    }

    fn take4(&mut self, what: &dyn Fn() -> String) -> Result<[u8; 4]> {
        let end = self.pos + 4;
        let Some(slice) = self.bytes.get(self.pos..end) else {
            return Err(self.error(self.pos, format!("file ends inside {}", what())));
        };
        let mut out = [0; 4];
        out.copy_from_slice(slice);
        self.pos = end;
        Ok(out)
    }

    fn i32(&mut self, what: &dyn Fn() -> String) -> Result<i32> {
        let b = self.take4(what)?;
        Ok(if self.big_endian {
            i32::from_be_bytes(b)
        } else {
            i32::from_le_bytes(b)
        })
    }

    /// A non-negative `i32` (an id or a count).
    fn id(&mut self, what: &dyn Fn() -> String) -> Result<u32> {
        let at = self.pos;
        let n = self.i32(what)?;
        u32::try_from(n).map_err(|_| self.error(at, format!("{} is {n}; expected ≥ 0", what())))
    }

    fn f32(&mut self, what: &dyn Fn() -> String) -> Result<f64> {
        let at = self.pos;
        let b = self.take4(what)?;
        let x = if self.big_endian {
            f32::from_be_bytes(b)
        } else {
            f32::from_le_bytes(b)
        };
        if !x.is_finite() {
            return Err(self.error(at, format!("{} is {x}; expected a finite number", what())));
        }
        Ok(f64::from(x))
    }

    fn f32s<const N: usize>(&mut self, what: &dyn Fn() -> String) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for slot in &mut out {
            *slot = self.f32(what)?;
        }
        Ok(out)
    }

    /// A record count, checked against the bytes left (`record` bytes each).
    fn count(&mut self, name: &str, record: usize) -> Result<usize> {
        let at = self.pos;
        let n = self.id(&|| format!("the number of {name}"))? as usize;
        let left = self.bytes.len() - self.pos;
        if n.saturating_mul(record) > left {
            return Err(self.error(
                at,
                format!(
                    "the file declares {n} {name} ({} bytes) but only {left} bytes remain; is it \
                     truncated?",
                    n.saturating_mul(record)
                ),
            ));
        }
        Ok(n)
    }
}

/// Projects a stored (`f32`) matrix onto the nearest rotation, or explains why it is none.
fn nearest_rotation(m: &Matrix3<f64>) -> std::result::Result<UnitQuaternion<f64>, String> {
    let err = (m.transpose() * m - Matrix3::identity()).abs().max();
    if err.is_nan() || err > ORTHONORMALITY_TOLERANCE {
        return Err(format!(
            "rotation matrix is not orthonormal (max |RᵀR − I| = {err:.2e})"
        ));
    }
    if m.determinant() <= 0.0 {
        return Err("rotation matrix has a negative determinant (a reflection)".to_owned());
    }
    let svd = m.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err("SVD of the rotation matrix failed".to_owned());
    };
    let r = Rotation3::from_matrix_unchecked(u * v_t);
    Ok(UnitQuaternion::from_rotation_matrix(&r))
}

/// Parses a libmv problem; `path` names it in errors.
pub fn parse(bytes: &[u8], path: &Path) -> Result<LibmvProblem> {
    let mut r = Reader {
        bytes,
        pos: 0,
        big_endian: false,
        path,
    };
    let (Some(&endian), Some(&space)) = (bytes.first(), bytes.get(1)) else {
        return Err(r.error(0, "file too short for a libmv problem header"));
    };
    r.big_endian = match endian {
        b'v' => false,
        b'V' => true,
        other => {
            return Err(r.error(
                0,
                format!("unknown endianness byte {other:#04x}; expected 'v' (little) or 'V' (big)"),
            ));
        }
    };
    let marker_space = match space {
        b'P' => MarkerSpace::Pixels,
        b'N' => MarkerSpace::Normalized,
        other => {
            return Err(r.error(
                1,
                format!("unknown marker space byte {other:#04x}; expected 'P' or 'N'"),
            ));
        }
    };
    r.pos = 2;
    let [focal_px, cx, cy, k1, k2, k3, p1, p2] = r.f32s::<8>(&|| "the intrinsics".to_owned())?;
    let intrinsics = LibmvIntrinsics {
        focal_px,
        cx,
        cy,
        k1,
        k2,
        k3,
        p1,
        p2,
    };

    let n_cameras = r.count("cameras", 4 + 12 * 4)?;
    let mut cameras = Vec::with_capacity(n_cameras);
    let mut images = HashMap::new();
    for i in 0..n_cameras {
        let at = r.pos;
        let what = || format!("camera {i} of {n_cameras}");
        let image = r.id(&|| format!("the image id of {}", what()))?;
        let rt = r.f32s::<12>(&what)?;
        let m = Matrix3::from_column_slice(&rt[..9]);
        let rotation = nearest_rotation(&m)
            .map_err(|msg| r.error(at, format!("{} (image {image}): {msg}", what())))?;
        if let Some(first) = images.insert(image, i) {
            return Err(r.error(
                at,
                format!("image {image} has two cameras ({first} and {i})"),
            ));
        }
        cameras.push(LibmvCamera {
            image,
            cam_from_world: Pose {
                rotation,
                translation: Vector3::new(rt[9], rt[10], rt[11]),
            },
        });
    }

    let n_points = r.count("points", 4 + 3 * 4)?;
    let mut points = Vec::with_capacity(n_points);
    let mut tracks = HashMap::new();
    for i in 0..n_points {
        let at = r.pos;
        let what = || format!("point {i} of {n_points}");
        let track = r.id(&|| format!("the track id of {}", what()))?;
        let xyz = r.f32s::<3>(&what)?;
        if let Some(first) = tracks.insert(track, i) {
            return Err(r.error(
                at,
                format!("track {track} has two points ({first} and {i})"),
            ));
        }
        points.push(LibmvPoint {
            track,
            xyz: Vector3::from(xyz),
        });
    }

    let n_markers = r.count("markers", 4 * 4)?;
    let mut markers = Vec::with_capacity(n_markers);
    for i in 0..n_markers {
        let what = || format!("marker {i} of {n_markers}");
        let image = r.id(&|| format!("the image id of {}", what()))?;
        let track = r.id(&|| format!("the track id of {}", what()))?;
        let [x, y] = r.f32s::<2>(&what)?;
        markers.push(LibmvMarker {
            image,
            track,
            xy: Vector2::new(x, y),
        });
    }
    if r.pos != bytes.len() {
        return Err(r.error(
            r.pos,
            format!(
                "{} unexpected bytes after the last marker",
                bytes.len() - r.pos
            ),
        ));
    }
    Ok(LibmvProblem {
        marker_space,
        intrinsics,
        cameras,
        points,
        markers,
    })
}

#[cfg(test)]
pub(crate) mod tests;
