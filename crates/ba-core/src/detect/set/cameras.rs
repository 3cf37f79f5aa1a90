//! The cameras of a detection from command-line style inputs: images of one camera, or
//! `NAME=IMAGES` per camera.

use super::{CameraImages, collect_images};
use crate::{Error, Result};

/// The cameras and their image files from `images` (files, folders or globs of one camera)
/// and `cameras` (the values of `--camera`: one `NAME` for those images, or `NAME=IMAGES` per
/// camera, repeatable: the images of one name are joined). `default_name` names the one camera
/// when no `NAME` is given. Mixing the two forms, several plain names, an empty name, or no
/// images at all are [`Error::InvalidArgument`]s about `--camera` or `IMAGES`; an input that
/// matches no image is the [`collect_images`] error.
pub fn cameras_from_args(
    images: &[&str],
    cameras: &[&str],
    default_name: &str,
) -> Result<Vec<CameraImages>> {
    let (named, plain): (Vec<&str>, Vec<&str>) = cameras.iter().partition(|c| c.contains('='));
    let bad = |msg: String| Error::invalid_argument("--camera", msg);
    if named.is_empty() {
        if plain.len() > 1 {
            return Err(bad(
                "give one NAME for the images, or NAME=IMAGES for each of several \
                 cameras (e.g. --camera left=imgs/left --camera right=imgs/right)"
                    .into(),
            ));
        }
        if images.is_empty() {
            return Err(Error::invalid_argument(
                "IMAGES",
                "no images: give image files, folders or glob patterns, or --camera \
                 NAME=IMAGES for each camera",
            ));
        }
        let name = plain.first().copied().unwrap_or(default_name);
        if name.is_empty() {
            return Err(bad("empty camera name".into()));
        }
        let mut files = Vec::new();
        for input in images {
            files.extend(collect_images(input)?);
        }
        return Ok(vec![CameraImages {
            name: name.to_string(),
            images: files,
        }]);
    }
    if let Some(first) = plain.first() {
        return Err(bad(format!(
            "either one NAME for the images, or NAME=IMAGES for every camera, not both (got \
             --camera {first})"
        )));
    }
    if let Some(first) = images.first() {
        return Err(bad(format!(
            "with NAME=IMAGES give every camera's images there, not as arguments or --images \
             (got {first})"
        )));
    }
    let mut out: Vec<CameraImages> = Vec::new();
    for c in named {
        let (name, input) = c.split_once('=').unwrap_or((c, ""));
        if name.is_empty() || input.is_empty() {
            return Err(Error::invalid_argument(
                format!("--camera {c}"),
                "expected NAME=IMAGES (a file, folder or glob)",
            ));
        }
        let files = collect_images(input)?;
        match out.iter_mut().find(|cam| cam.name == name) {
            Some(cam) => cam.images.extend(files),
            None => out.push(CameraImages {
                name: name.to_string(),
                images: files,
            }),
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_two_forms_do_not_mix_and_names_must_not_be_empty() {
        let err = |images: &[&str], cameras: &[&str]| {
            cameras_from_args(images, cameras, "cam0")
                .unwrap_err()
                .to_string()
        };
        assert!(err(&[], &[]).contains("no images"));
        assert!(err(&["a.png"], &["x", "y"]).contains("give one NAME"));
        assert!(err(&[], &["x", "l=a"]).contains("not both"));
        assert!(err(&["a.png"], &["l=a"]).contains("give every camera's images there"));
        assert!(err(&[], &["=a"]).contains("expected NAME=IMAGES"));
        assert!(err(&["a.png"], &[""]).contains("empty camera name"));
    }

    #[test]
    fn images_of_one_name_are_joined() {
        let dir = tempfile::tempdir().unwrap();
        for n in ["l1.png", "l2.png"] {
            std::fs::write(dir.path().join(n), b"x").unwrap();
        }
        let p = |n: &str| format!("l={}", dir.path().join(n).display());
        let (a, b) = (p("l1.png"), p("l2.png"));
        let cams = cameras_from_args(&[], &[&a, &b], "cam0").unwrap();
        assert_eq!(cams.len(), 1);
        assert_eq!(cams[0].name, "l");
        assert_eq!(cams[0].images.len(), 2);
        let one = dir.path().join("l1.png");
        let one = one.to_str().unwrap();
        let cams = cameras_from_args(&[one], &[], "cam0").unwrap();
        assert_eq!(cams[0].name, "cam0");
    }
}
