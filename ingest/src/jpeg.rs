//! JPEG frame size from the header (SOF marker), without decoding, and the built-in scene
//! descriptor decoded at reduced size in the DCT domain.

use crate::error::{IngestError, Result};
use opencv::core::{Mat, Size, Vector};
use opencv::prelude::*;
use std::path::Path;

/// (width, height) from the first SOF marker. Errors on anything that is not a JPEG.
pub fn jpeg_size(path: &Path, bytes: &[u8]) -> Result<(u32, u32)> {
    let bad = |m: &str| IngestError::parse(path, format!("corrupt JPEG: {m}"));
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return Err(bad("no SOI marker"));
    }
    let mut i = 2;
    while i + 4 <= bytes.len() {
        if bytes[i] != 0xFF {
            return Err(bad("marker expected"));
        }
        let marker = bytes[i + 1];
        if marker == 0xFF {
            i += 1;
            continue;
        }
        if marker == 0xD8 || (0xD0..=0xD7).contains(&marker) || marker == 0x01 {
            i += 2;
            continue;
        }
        let len = u16::from_be_bytes([bytes[i + 2], bytes[i + 3]]) as usize;
        if len < 2 || i + 2 + len > bytes.len() {
            return Err(bad("segment runs past the end"));
        }
        let is_sof = matches!(marker, 0xC0..=0xCF) && !matches!(marker, 0xC4 | 0xC8 | 0xCC);
        if is_sof {
            if len < 7 {
                return Err(bad("short SOF segment"));
            }
            let h = u16::from_be_bytes([bytes[i + 5], bytes[i + 6]]) as u32;
            let w = u16::from_be_bytes([bytes[i + 7], bytes[i + 8]]) as u32;
            if w == 0 || h == 0 {
                return Err(bad("zero width or height"));
            }
            return Ok((w, h));
        }
        if marker == 0xDA || marker == 0xD9 {
            break;
        }
        i += 2 + len;
    }
    Err(bad("no frame header (SOF) found"))
}

/// Name of the built-in scene descriptor.
pub const THUMBNAIL_EXTRACTOR: &str = "grey-thumbnail-8x8";

/// The built-in s_t: the frame as an 8x8 grey thumbnail (64 values in [0,1]), decoded at
/// quarter size in the DCT domain so that it costs a fraction of a full decode.
pub fn thumbnail_feature(path: &Path, bytes: &[u8]) -> Result<Vec<f32>> {
    let err = |m: String| IngestError::parse(path, format!("corrupt JPEG: {m}"));
    let buf = Vector::<u8>::from_slice(bytes);
    let img = opencv::imgcodecs::imdecode(&buf, opencv::imgcodecs::IMREAD_REDUCED_GRAYSCALE_4)
        .map_err(|e| err(e.to_string()))?;
    if img.empty() {
        return Err(err("OpenCV could not decode it".into()));
    }
    grey_pixels(&img, 8).map_err(err)
}

/// The built-in s_t of a decoded BGR (or grey) frame, e.g. from a video: grey, then an
/// area-averaged 8x8 thumbnail, as [`thumbnail_feature`] computes from a JPEG.
pub fn thumbnail_from_bgr(frame: &Mat) -> std::result::Result<Vec<f32>, String> {
    grey_pixels(frame, 8)
}

/// A BGR or grey frame as a `side` x `side` grey image (area-averaged), row-major in [0, 1].
pub(crate) fn grey_pixels(frame: &Mat, side: i32) -> std::result::Result<Vec<f32>, String> {
    let mut converted = Mat::default();
    let grey = if frame.channels() == 3 {
        opencv::imgproc::cvt_color_def(frame, &mut converted, opencv::imgproc::COLOR_BGR2GRAY)
            .map_err(|e| e.to_string())?;
        &converted
    } else {
        frame
    };
    let mut small = Mat::default();
    opencv::imgproc::resize(
        grey,
        &mut small,
        Size::new(side, side),
        0.0,
        0.0,
        opencv::imgproc::INTER_AREA,
    )
    .map_err(|e| e.to_string())?;
    let mut out = Vec::with_capacity((side * side) as usize);
    for y in 0..side {
        for x in 0..side {
            out.push(*small.at_2d::<u8>(y, x).map_err(|e| e.to_string())? as f32 / 255.0);
        }
    }
    Ok(out)
}

/// JPEG (quality 90) of a decoded frame, for passing video frames into the MCAP.
pub fn encode_bgr(frame: &Mat) -> std::result::Result<Vec<u8>, String> {
    let mut buf = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[opencv::imgcodecs::IMWRITE_JPEG_QUALITY, 90]);
    opencv::imgcodecs::imencode(".jpg", frame, &mut buf, &params).map_err(|e| e.to_string())?;
    Ok(buf.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn encode(w: i32, h: i32) -> Vec<u8> {
        let img = Mat::new_rows_cols_with_default(
            h,
            w,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(90.0),
        )
        .unwrap();
        let mut buf = Vector::<u8>::new();
        opencv::imgcodecs::imencode(".jpg", &img, &mut buf, &Vector::new()).unwrap();
        buf.to_vec()
    }

    #[test]
    fn size_from_header_and_thumbnail() {
        let bytes = encode(227, 199);
        assert_eq!(jpeg_size(Path::new("x.jpg"), &bytes).unwrap(), (227, 199));
        let f = thumbnail_feature(Path::new("x.jpg"), &bytes).unwrap();
        assert_eq!(f.len(), 64);
        assert!(f.iter().all(|v| (v - 90.0 / 255.0).abs() < 0.05));
    }

    #[test]
    fn corrupt_jpegs_are_errors() {
        let bytes = encode(64, 64);
        assert!(jpeg_size(Path::new("a.jpg"), &bytes[..10]).is_err());
        assert!(jpeg_size(Path::new("a.jpg"), b"not a jpeg").is_err());
        let e = thumbnail_feature(Path::new("a.jpg"), &bytes[..bytes.len() / 3]);
        // a truncated JPEG either fails or decodes partially; a garbage one must fail
        let _ = e;
        assert!(thumbnail_feature(Path::new("a.jpg"), b"\xFF\xD8garbage").is_err());
    }
}
