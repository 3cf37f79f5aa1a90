//! Reading images for the detectors: PNG and JPEG, 8- and 16-bit, grey and colour, into a
//! [`GrayImage`].
//!
//! - The format comes from the file's content (its magic bytes), not its name.
//! - Grey levels stay on a 0–255 scale: 8-bit values as they are, 16-bit values scaled by
//!   255/65535; colour becomes luma `0.299 R + 0.587 G + 0.114 B` (ITU-R BT.601, the weights of
//!   OpenCV's `cvtColor` and of a JPEG's own Y channel); alpha is ignored.
//! - The header's size is checked against [`MAX_PIXELS`] and [`MAX_SIDE`] before any pixel is
//!   allocated, and the file's length against [`MAX_FILE_BYTES`] before it is read.
//! - A JPEG must be complete: its markers are walked from the start-of-image to the
//!   end-of-image marker, because the decoder fills a truncated scan with grey without a word.
//!   A truncated PNG fails in the decoder.
//!
//! Every error is a [`DetectError::Image`] naming the file.

use std::fs::File;
use std::io::{BufReader, Cursor};
use std::path::Path;

use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader, Limits};

use super::GrayImage;
use super::error::DetectError;

/// Largest image accepted, in pixels (a 250-megapixel grey image is 1 GB of `f32`).
pub const MAX_PIXELS: u64 = 250_000_000;

/// Largest width or height accepted, in pixels.
pub const MAX_SIDE: u32 = 65_535;

/// Largest image file accepted, in bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 30;

fn image_error(path: &Path, msg: impl Into<String>) -> DetectError {
    DetectError::Image {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

fn check_format(format: Option<ImageFormat>, path: &Path) -> Result<ImageFormat, DetectError> {
    match format {
        Some(f @ (ImageFormat::Png | ImageFormat::Jpeg)) => Ok(f),
        Some(f) => Err(image_error(
            path,
            format!(
                "a {} image; only PNG and JPEG are read",
                f.extensions_str().first().unwrap_or(&"?")
            ),
        )),
        None => Err(image_error(path, "not a PNG or JPEG image")),
    }
}

fn check_size(width: u32, height: u32, path: &Path) -> Result<(), DetectError> {
    if width == 0 || height == 0 {
        return Err(image_error(path, format!("empty image ({width}×{height})")));
    }
    if width > MAX_SIDE || height > MAX_SIDE || u64::from(width) * u64::from(height) > MAX_PIXELS {
        return Err(image_error(
            path,
            format!(
                "{width}×{height} pixels is larger than bacal reads (at most {MAX_SIDE} per side \
                 and {MAX_PIXELS} pixels)"
            ),
        ));
    }
    Ok(())
}

fn limits() -> Limits {
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    // The largest decoded buffer: 16-bit RGBA, 8 bytes a pixel.
    limits.max_alloc = Some(MAX_PIXELS * 8);
    limits
}

/// The `(width, height)` of an image, from its header only (the pixels are not decoded).
pub fn image_size(path: &Path) -> Result<(u32, u32), DetectError> {
    let file = File::open(path).map_err(|e| image_error(path, e.to_string()))?;
    let reader = ImageReader::new(BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| image_error(path, e.to_string()))?;
    check_format(reader.format(), path)?;
    let (w, h) = reader
        .into_dimensions()
        .map_err(|e| image_error(path, format!("unreadable header: {e}")))?;
    check_size(w, h, path)?;
    Ok((w, h))
}

/// Reads a PNG or JPEG file into a [`GrayImage`] (see the [module docs](self)).
pub fn read_gray(path: &Path) -> Result<GrayImage, DetectError> {
    let image = read_image(path)?;
    to_gray(&image).ok_or_else(|| image_error(path, "decoded image has an unexpected layout"))
}

/// Reads a PNG or JPEG file as it is (colour and bit depth kept), with the checks of
/// [`read_gray`]: file and pixel limits before allocating, and a JPEG must be complete.
pub fn read_image(path: &Path) -> Result<DynamicImage, DetectError> {
    let len = std::fs::metadata(path)
        .map_err(|e| image_error(path, e.to_string()))?
        .len();
    if len > MAX_FILE_BYTES {
        return Err(image_error(
            path,
            format!("{len} bytes is larger than bacal reads (at most {MAX_FILE_BYTES})"),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| image_error(path, e.to_string()))?;
    decode_image(&bytes, path)
}

/// Decodes the bytes of a PNG or JPEG file into a [`GrayImage`]; `path` names it in errors.
pub fn decode_gray(bytes: &[u8], path: &Path) -> Result<GrayImage, DetectError> {
    let image = decode_image(bytes, path)?;
    to_gray(&image).ok_or_else(|| image_error(path, "decoded image has an unexpected layout"))
}

/// Decodes the bytes of a PNG or JPEG file as they are; `path` names it in errors.
pub fn decode_image(bytes: &[u8], path: &Path) -> Result<DynamicImage, DetectError> {
    let mut reader = ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| image_error(path, e.to_string()))?;
    let format = check_format(reader.format(), path)?;
    if format == ImageFormat::Jpeg {
        jpeg_complete(bytes).map_err(|m| image_error(path, m))?;
    }
    reader.limits(limits());
    let decoder = reader
        .into_decoder()
        .map_err(|e| image_error(path, format!("unreadable header: {e}")))?;
    let (w, h) = decoder.dimensions();
    check_size(w, h, path)?;
    DynamicImage::from_decoder(decoder)
        .map_err(|e| image_error(path, format!("corrupt or truncated image: {e}")))
}

/// Grey levels on a 0–255 scale (see the [module docs](self)).
pub fn to_gray(image: &DynamicImage) -> Option<GrayImage> {
    const S16: f32 = 255.0 / 65535.0;
    let luma = |r: f32, g: f32, b: f32| 0.299 * r + 0.587 * g + 0.114 * b;
    let (w, h) = (image.width(), image.height());
    let data: Vec<f32> = match image {
        DynamicImage::ImageLuma8(b) => b.as_raw().iter().map(|&v| f32::from(v)).collect(),
        DynamicImage::ImageLumaA8(b) => b.pixels().map(|p| f32::from(p[0])).collect(),
        DynamicImage::ImageRgb8(b) => b
            .pixels()
            .map(|p| luma(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])))
            .collect(),
        DynamicImage::ImageRgba8(b) => b
            .pixels()
            .map(|p| luma(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])))
            .collect(),
        DynamicImage::ImageLuma16(b) => b.as_raw().iter().map(|&v| f32::from(v) * S16).collect(),
        DynamicImage::ImageLumaA16(b) => b.pixels().map(|p| f32::from(p[0]) * S16).collect(),
        DynamicImage::ImageRgb16(b) => b
            .pixels()
            .map(|p| S16 * luma(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])))
            .collect(),
        DynamicImage::ImageRgba16(b) => b
            .pixels()
            .map(|p| S16 * luma(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])))
            .collect(),
        other => other
            .to_rgb32f()
            .pixels()
            .map(|p| 255.0 * luma(p[0], p[1], p[2]))
            .collect(),
    };
    GrayImage::from_raw(w, h, data)
}

/// Checks that a JPEG's marker segments run from its start-of-image to an end-of-image marker
/// (bytes after that are allowed). Inside entropy-coded data a `0xFF` byte is followed by a
/// stuffed `0x00`, a restart marker `0xD0..=0xD7` or fill bytes, so the first other marker ends
/// the scan.
fn jpeg_complete(bytes: &[u8]) -> Result<(), String> {
    const TRUNCATED: &str = "truncated JPEG: the file ends before its end-of-image marker";
    if !bytes.starts_with(&[0xFF, 0xD8]) {
        return Err("not a JPEG (no start-of-image marker)".into());
    }
    let n = bytes.len();
    let mut i = 2;
    loop {
        if i >= n {
            return Err(TRUNCATED.into());
        }
        if bytes[i] != 0xFF {
            return Err(format!("corrupt JPEG: no marker at byte {i}"));
        }
        while i < n && bytes[i] == 0xFF {
            i += 1;
        }
        let Some(&marker) = bytes.get(i) else {
            return Err(TRUNCATED.into());
        };
        i += 1;
        match marker {
            0xD9 => return Ok(()),
            0xD0..=0xD7 | 0x01 => continue,
            0x00 => return Err(format!("corrupt JPEG: stray 0xFF00 at byte {}", i - 2)),
            _ => {}
        }
        let (Some(&hi), Some(&lo)) = (bytes.get(i), bytes.get(i + 1)) else {
            return Err(TRUNCATED.into());
        };
        let seg = usize::from(u16::from_be_bytes([hi, lo]));
        if seg < 2 {
            return Err(format!("corrupt JPEG: segment length {seg} at byte {i}"));
        }
        i += seg;
        if i > n {
            return Err(TRUNCATED.into());
        }
        if marker == 0xDA {
            // Entropy-coded data of the scan, up to the next marker.
            loop {
                let Some(j) = bytes[i..].iter().position(|&b| b == 0xFF).map(|j| i + j) else {
                    return Err(TRUNCATED.into());
                };
                match bytes.get(j + 1) {
                    None => return Err(TRUNCATED.into()),
                    Some(0x00 | 0xD0..=0xD7) => i = j + 2,
                    Some(0xFF) => i = j + 1,
                    Some(_) => {
                        i = j;
                        break;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, Luma, Rgb};

    fn encode(image: &DynamicImage, format: ImageFormat) -> Vec<u8> {
        let mut bytes = Vec::new();
        image
            .write_to(&mut Cursor::new(&mut bytes), format)
            .unwrap();
        bytes
    }

    fn gradient() -> ImageBuffer<Rgb<u8>, Vec<u8>> {
        ImageBuffer::from_fn(40, 30, |u, v| {
            Rgb([(u * 6) as u8, (v * 8) as u8, ((u + v) * 3) as u8])
        })
    }

    #[test]
    fn reads_png_grey_and_colour_8_and_16_bit() {
        let p = Path::new("t.png");
        let grey8 = ImageBuffer::from_fn(5, 4, |u, v| Luma([(u * 50 + v) as u8]));
        let g = decode_gray(
            &encode(&DynamicImage::ImageLuma8(grey8), ImageFormat::Png),
            p,
        )
        .unwrap();
        assert_eq!(g.dimensions(), (5, 4));
        assert_eq!(g.get_pixel(3, 2)[0], 152.0);
        let grey16 = ImageBuffer::from_fn(5, 4, |u, _| Luma([(u * 16383) as u16]));
        let g = decode_gray(
            &encode(&DynamicImage::ImageLuma16(grey16), ImageFormat::Png),
            p,
        )
        .unwrap();
        assert!((g.get_pixel(4, 0)[0] - 255.0 * 65532.0 / 65535.0).abs() < 1e-3);
        let rgb = DynamicImage::ImageRgb8(gradient());
        let g = decode_gray(&encode(&rgb, ImageFormat::Png), p).unwrap();
        let want = 0.299 * 60.0 + 0.587 * 40.0 + 0.114 * 45.0;
        assert!((g.get_pixel(10, 5)[0] - want).abs() < 1e-4);
        let rgb16 = DynamicImage::ImageRgb16(ImageBuffer::from_pixel(3, 3, Rgb([65535, 0, 0])));
        let g = decode_gray(&encode(&rgb16, ImageFormat::Png), p).unwrap();
        assert!((g.get_pixel(1, 1)[0] - 0.299 * 255.0).abs() < 1e-3);
    }

    #[test]
    fn reads_jpeg_and_rejects_a_truncated_one() {
        let p = Path::new("shot.jpg");
        let bytes = encode(&DynamicImage::ImageRgb8(gradient()), ImageFormat::Jpeg);
        let g = decode_gray(&bytes, p).unwrap();
        assert_eq!(g.dimensions(), (40, 30));
        // Trailing bytes after the end-of-image marker are fine.
        let mut padded = bytes.clone();
        padded.extend_from_slice(b"trailer");
        assert!(decode_gray(&padded, p).is_ok());
        for cut in [bytes.len() - 2, bytes.len() * 2 / 3, 300, 20, 3] {
            let e = decode_gray(&bytes[..cut], p).unwrap_err().to_string();
            assert!(e.starts_with("shot.jpg: "), "{cut}: {e}");
            assert!(
                e.contains("truncated") || e.contains("corrupt"),
                "{cut}: {e}"
            );
        }
    }

    #[test]
    fn rejects_a_truncated_png() {
        let p = Path::new("t.png");
        let bytes = encode(&DynamicImage::ImageRgb8(gradient()), ImageFormat::Png);
        for cut in [bytes.len() - 12, bytes.len() / 2, 40] {
            let e = decode_gray(&bytes[..cut], p).unwrap_err().to_string();
            assert!(e.starts_with("t.png: "), "{cut}: {e}");
        }
    }

    #[test]
    fn rejects_what_is_not_an_image() {
        let e = decode_gray(b"id x y\n0 1 2\n", Path::new("pts.txt"))
            .unwrap_err()
            .to_string();
        assert_eq!(e, "pts.txt: not a PNG or JPEG image");
        let gif = b"GIF89a\x01\x00\x01\x00\x00\x00\x00;";
        let e = decode_gray(gif, Path::new("a.gif"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("only PNG and JPEG"), "{e}");
    }

    #[test]
    fn checks_the_header_size_before_decoding() {
        // A valid PNG header claiming 70000 × 70000 pixels, with no pixel data.
        let mut png = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR".to_vec();
        let ihdr = [
            70000u32.to_be_bytes().as_slice(),
            70000u32.to_be_bytes().as_slice(),
            &[8, 0, 0, 0, 0],
        ]
        .concat();
        let mut crc_input = b"IHDR".to_vec();
        crc_input.extend_from_slice(&ihdr);
        png.extend_from_slice(&ihdr);
        png.extend_from_slice(&crc32(&crc_input).to_be_bytes());
        let e = decode_gray(&png, Path::new("big.png"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("big.png: "), "{e}");
        assert!(e.contains("larger") || e.contains("limit"), "{e}");
    }

    fn crc32(data: &[u8]) -> u32 {
        let mut crc = 0xFFFF_FFFFu32;
        for &b in data {
            crc ^= u32::from(b);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        !crc
    }
}
