//! What the data cannot determine, found by counting before a solve.
//!
//! ```text
//! per-frame model   a frame needs ≥ 3 distinct points (6 pose unknowns, 2 rows per point);
//!                   the kept frames must form one rigid block: two frames are linked when
//!                   they share ≥ 3 points (a similarity that fixes 3 non-collinear points is
//!                   the identity), and only the largest connected group of linked frames is
//!                   kept — groups joined by fewer shared points can turn against each other
//!                   (two shared points leave the rotation about their line free)
//! every model       a point needs ≥ 2 frames (one ray leaves its depth free)
//! ```
//!
//! The rules are applied in turn until nothing changes: dropping a frame can starve a point and
//! vice versa. The spline models keep every frame (the curve carries a frame without points and
//! bridges groups the points do not link), so only the point rule applies to them. What the
//! counting misses (collinear points, a degenerate motion) is left to the engine's rank check.

use std::collections::HashMap;

use super::data::MovingCamera;

/// Fewest distinct points that determine a per-frame pose.
pub const MIN_POINTS_PER_FRAME: usize = 3;

/// Fewest frames that must see a point to determine it.
pub const MIN_FRAMES_PER_POINT: usize = 2;

/// Fewest shared points that link two per-frame poses rigidly.
pub const MIN_SHARED_POINTS: usize = 3;

/// Why a frame was excluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameExclusion {
    /// It sees fewer than [`MIN_POINTS_PER_FRAME`] points (the count it sees).
    FewPoints(usize),
    /// It is not rigidly linked to the largest group of frames.
    Disconnected,
    /// The caller (or the engine's rank check) asked for it.
    Requested,
}

/// What was left out before solving, and why.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Exclusions {
    /// Frames without a pose estimate (per-frame model), increasing.
    pub frames: Vec<usize>,
    /// Why each of `frames` was excluded.
    pub frame_reasons: Vec<FrameExclusion>,
    /// Points without an estimate, increasing.
    pub points: Vec<usize>,
}

impl Exclusions {
    /// Requested exclusions (their reason is [`FrameExclusion::Requested`]).
    pub fn requested(frames: &[usize], points: &[usize]) -> Exclusions {
        Exclusions {
            frames: frames.to_vec(),
            frame_reasons: vec![FrameExclusion::Requested; frames.len()],
            points: points.to_vec(),
        }
    }
}

/// The exclusions of the module doc for `data`; `per_frame` applies the frame rules; `extra`
/// is excluded first.
pub fn structural_exclusions(
    data: &MovingCamera,
    per_frame: bool,
    extra: &Exclusions,
) -> Exclusions {
    let (nf, np) = (data.frames.len(), data.points.len());
    let mut frame_out: Vec<Option<FrameExclusion>> = vec![None; nf];
    let mut point_out = vec![false; np];
    for &f in &extra.frames {
        if let Some(x) = frame_out.get_mut(f) {
            *x = Some(FrameExclusion::Requested);
        }
    }
    for &p in &extra.points {
        if let Some(x) = point_out.get_mut(p) {
            *x = true;
        }
    }
    loop {
        let (frame_points, point_frames) = incidence(data, &frame_out, &point_out);
        let mut changed = false;
        if per_frame {
            for (f, pts) in frame_points.iter().enumerate() {
                if frame_out[f].is_none() && pts.len() < MIN_POINTS_PER_FRAME {
                    frame_out[f] = Some(FrameExclusion::FewPoints(pts.len()));
                    changed = true;
                }
            }
        }
        for (p, frames) in point_frames.iter().enumerate() {
            if !point_out[p] && frames.len() < MIN_FRAMES_PER_POINT {
                point_out[p] = true;
                changed = true;
            }
        }
        if !changed && per_frame {
            for f in disconnected(&frame_points, &point_frames, &frame_out) {
                frame_out[f] = Some(FrameExclusion::Disconnected);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    let frames: Vec<usize> = (0..nf).filter(|&f| frame_out[f].is_some()).collect();
    Exclusions {
        frame_reasons: frames.iter().filter_map(|&f| frame_out[f]).collect(),
        frames,
        points: (0..np).filter(|&p| point_out[p]).collect(),
    }
}

/// Distinct kept points per kept frame and kept frames per kept point.
fn incidence(
    data: &MovingCamera,
    frame_out: &[Option<FrameExclusion>],
    point_out: &[bool],
) -> (Vec<Vec<usize>>, Vec<Vec<usize>>) {
    let mut frame_points: Vec<Vec<usize>> = vec![Vec::new(); data.frames.len()];
    let mut point_frames: Vec<Vec<usize>> = vec![Vec::new(); data.points.len()];
    for o in &data.observations {
        if frame_out[o.frame].is_some() || point_out[o.point] {
            continue;
        }
        frame_points[o.frame].push(o.point);
        point_frames[o.point].push(o.frame);
    }
    // Sorted and distinct (a repeated observation counts once): linear in the observations,
    // where a `contains` per observation is quadratic in the track length.
    for list in frame_points.iter_mut().chain(point_frames.iter_mut()) {
        list.sort_unstable();
        list.dedup();
    }
    (frame_points, point_frames)
}

/// The kept frames outside the largest group of frames linked by ≥ [`MIN_SHARED_POINTS`]
/// shared points (ties: the group with the earliest frame).
fn disconnected(
    frame_points: &[Vec<usize>],
    point_frames: &[Vec<usize>],
    frame_out: &[Option<FrameExclusion>],
) -> Vec<usize> {
    let nf = frame_points.len();
    // Links `(a, b)`, `a < b`, in increasing order: for each frame `a`, the points it sees
    // are counted in the later frames that see them too (a dense counter per frame, no hashing:
    // a long track makes its frame pairs the bulk of the work).
    let mut links: Vec<(usize, usize)> = Vec::new();
    let mut count = vec![0usize; nf];
    let mut touched: Vec<usize> = Vec::new();
    for (a, points) in frame_points.iter().enumerate() {
        for &p in points {
            for &b in &point_frames[p] {
                if b > a {
                    if count[b] == 0 {
                        touched.push(b);
                    }
                    count[b] += 1;
                }
            }
        }
        touched.sort_unstable();
        for &b in &touched {
            if count[b] >= MIN_SHARED_POINTS {
                links.push((a, b));
            }
            count[b] = 0;
        }
        touched.clear();
    }
    // Union–find over the links.
    let mut parent: Vec<usize> = (0..nf).collect();
    fn root(parent: &mut [usize], mut x: usize) -> usize {
        while parent[x] != x {
            parent[x] = parent[parent[x]];
            x = parent[x];
        }
        x
    }
    for (a, b) in links {
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        if ra != rb {
            parent[ra.max(rb)] = ra.min(rb);
        }
    }
    let kept: Vec<usize> = (0..nf)
        .filter(|&f| frame_out[f].is_none() && !frame_points[f].is_empty())
        .collect();
    let mut size: HashMap<usize, usize> = HashMap::new();
    for &f in &kept {
        *size.entry(root(&mut parent, f)).or_insert(0) += 1;
    }
    // Roots are the smallest frame of their group, so ties go to the earliest group.
    let Some(best) = size
        .iter()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
        .map(|(r, _)| *r)
    else {
        return Vec::new();
    };
    kept.into_iter()
        .filter(|&f| root(&mut parent, f) != best)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::adjust::data::{FrameData, Observation, PointData};
    use ba_core::camera::Camera;
    use ba_core::geometry::Pose;
    use nalgebra::{Vector2, Vector3};

    /// Frames seeing the listed point indices.
    fn problem(views: &[&[usize]], points: usize) -> MovingCamera {
        let camera =
            Camera::from_name_and_params("pinhole", &[500.0, 500.0, 320.0, 240.0], 640, 480, None)
                .unwrap();
        MovingCamera {
            camera,
            frames: (0..views.len())
                .map(|k| FrameData {
                    name: format!("f{k}"),
                    time_s: Some(k as f64),
                    cam_from_world: Pose::identity(),
                })
                .collect(),
            points: (0..points)
                .map(|id| PointData {
                    id: id as u32,
                    xyz: Vector3::zeros(),
                })
                .collect(),
            observations: views
                .iter()
                .enumerate()
                .flat_map(|(f, pts)| {
                    pts.iter().map(move |&p| Observation {
                        frame: f,
                        point: p,
                        uv_px: Vector2::zeros(),
                        sigma_px: 1.0,
                    })
                })
                .collect(),
        }
    }

    #[test]
    fn starved_frames_single_views_and_weak_links_are_found() {
        // f0–f2 share points 0..4; f3 sees 2 points; f4, f5 share 5..9 and only 2 points
        // (3, 4) with the first group; point 10 is seen once.
        let data = problem(
            &[
                &[0, 1, 2, 3, 4],
                &[0, 1, 2, 3, 4],
                &[0, 1, 2, 3, 4, 10],
                &[0, 1],
                &[3, 4, 5, 6, 7, 8],
                &[5, 6, 7, 8],
            ],
            11,
        );
        let e = structural_exclusions(&data, true, &Exclusions::default());
        assert_eq!(e.frames, vec![3, 4, 5]);
        assert_eq!(
            e.frame_reasons,
            vec![
                FrameExclusion::FewPoints(2),
                FrameExclusion::Disconnected,
                FrameExclusion::Disconnected
            ]
        );
        // Points of the dropped group are seen by < 2 kept frames afterwards.
        assert_eq!(e.points, vec![5, 6, 7, 8, 9, 10]);
        // The splines keep every frame and drop only the single-view and unseen points.
        let e = structural_exclusions(&data, false, &Exclusions::default());
        assert!(e.frames.is_empty());
        assert_eq!(e.points, vec![9, 10]);
        // Requested exclusions come first.
        let e = structural_exclusions(&data, true, &Exclusions::requested(&[0], &[]));
        assert_eq!(e.frames[0], 0);
        assert_eq!(e.frame_reasons[0], FrameExclusion::Requested);
    }
}
