//! A built-in scene feature that keeps the frame's layout: histograms of gradient
//! orientations over a 4x4 grid of the 64x64 grey frame (8 unsigned orientation bins,
//! magnitude-weighted, each cell scaled to unit length: 128 values), in the manner of HOG.
//! The 8x8 thumbnail averages a sitting wearer's own thighs at the bottom of the chest
//! camera's view into the floor's colour; edges keep them, whatever the room's colours.

use crate::error::{IngestError, Result};
use opencv::core::{Mat, Vector};
use opencv::prelude::*;
use std::path::Path;

/// Name of the gradient descriptor (recorded in the MCAP, part of the input hash).
pub const GRADIENTS_EXTRACTOR: &str = "grey-gradients-4x4x8";
/// Its dimension: 4 x 4 cells of 8 bins.
pub const GRADIENTS_DIM: usize = GRID * GRID * BINS;

const SIDE: usize = 64;
const GRID: usize = 4;
const BINS: usize = 8;
/// The smallest side a reduced JPEG decode may leave: twice the descriptor's, so the area
/// resize to 64 still averages.
const MIN_DECODED_SIDE: u32 = 2 * SIDE as u32;

/// The descriptor of a JPEG frame, decoded at the coarsest DCT reduction that keeps both
/// sides at 128 pixels or more (a 1920x1080 frame at 1/8, a 227x227 one whole).
pub fn gradient_feature(path: &Path, bytes: &[u8]) -> Result<Vec<f32>> {
    let err = |m: String| IngestError::parse(path, format!("corrupt JPEG: {m}"));
    let (w, h) = crate::jpeg::jpeg_size(path, bytes)?;
    let flag = [
        (8, opencv::imgcodecs::IMREAD_REDUCED_GRAYSCALE_8),
        (4, opencv::imgcodecs::IMREAD_REDUCED_GRAYSCALE_4),
        (2, opencv::imgcodecs::IMREAD_REDUCED_GRAYSCALE_2),
    ]
    .into_iter()
    .find(|(f, _)| w.min(h) / f >= MIN_DECODED_SIDE)
    .map_or(opencv::imgcodecs::IMREAD_GRAYSCALE, |(_, flag)| flag);
    let img = opencv::imgcodecs::imdecode(&Vector::<u8>::from_slice(bytes), flag)
        .map_err(|e| err(e.to_string()))?;
    if img.empty() {
        return Err(err("OpenCV could not decode it".into()));
    }
    gradients_from_bgr(&img).map_err(err)
}

/// The descriptor of a decoded BGR (or grey) frame, e.g. from a video.
pub fn gradients_from_bgr(frame: &Mat) -> std::result::Result<Vec<f32>, String> {
    Ok(histograms(&crate::jpeg::grey_pixels(frame, SIDE as i32)?))
}

/// The 4x4x8 histograms of a 64x64 grey image in [0, 1], row-major: cells row by row, each
/// cell's 8 bins of orientation in [0, pi) (an edge and its reverse are one edge).
/// Derivatives are central differences inside the image, one-sided at its border.
fn histograms(g: &[f32]) -> Vec<f32> {
    debug_assert_eq!(g.len(), SIDE * SIDE);
    let at = |y: usize, x: usize| g[y * SIDE + x];
    let derivative = |lo: f32, hi: f32, span: usize| (hi - lo) / span as f32;
    let cell = SIDE / GRID;
    let mut out = vec![0f32; GRADIENTS_DIM];
    for y in 0..SIDE {
        let (y0, y1) = (y.saturating_sub(1), (y + 1).min(SIDE - 1));
        for x in 0..SIDE {
            let (x0, x1) = (x.saturating_sub(1), (x + 1).min(SIDE - 1));
            let gx = derivative(at(y, x0), at(y, x1), x1 - x0);
            let gy = derivative(at(y0, x), at(y1, x), y1 - y0);
            let magnitude = gx.hypot(gy);
            if magnitude == 0.0 {
                continue;
            }
            let orientation = gy.atan2(gx).rem_euclid(std::f32::consts::PI);
            let bin = ((orientation / std::f32::consts::PI * BINS as f32) as usize).min(BINS - 1);
            out[((y / cell) * GRID + x / cell) * BINS + bin] += magnitude;
        }
    }
    for h in out.chunks_mut(BINS) {
        let norm = h.iter().map(|v| v * v).sum::<f32>().sqrt() + 1e-6;
        h.iter_mut().for_each(|v| *v /= norm);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 64x64 image, 0 left of column `edge` and 1 from it on.
    fn vertical_edge(edge: usize) -> Vec<f32> {
        (0..SIDE * SIDE)
            .map(|i| if i % SIDE >= edge { 1.0 } else { 0.0 })
            .collect()
    }

    #[test]
    fn an_edge_fills_the_bin_of_its_orientation_in_its_cells_only() {
        // a vertical edge inside the second column of cells: horizontal gradient, bin 0
        let h = histograms(&vertical_edge(20));
        for row in 0..GRID {
            for col in 0..GRID {
                let cell = &h[(row * GRID + col) * BINS..][..BINS];
                if col == 1 {
                    assert!((cell[0] - 1.0).abs() < 1e-4, "{cell:?}");
                    assert!(cell[1..].iter().all(|v| *v == 0.0), "{cell:?}");
                } else {
                    assert!(cell.iter().all(|v| *v == 0.0), "cell {row},{col}: {cell:?}");
                }
            }
        }
        // the transposed image: vertical gradient, bin 4 (pi / 2), same cells transposed
        let edge = vertical_edge(20);
        let t: Vec<f32> = (0..SIDE * SIDE)
            .map(|i| edge[(i % SIDE) * SIDE + i / SIDE])
            .collect();
        let h = histograms(&t);
        assert!((h[(GRID * BINS) + 4] - 1.0).abs() < 1e-4);
        // the reversed edge (dark to light the other way) is the same edge
        let dark_right: Vec<f32> = vertical_edge(20).iter().map(|v| 1.0 - v).collect();
        assert_eq!(histograms(&dark_right), histograms(&vertical_edge(20)));
    }

    #[test]
    fn a_flat_frame_is_all_zeros_and_brightness_does_not_change_the_shape() {
        assert!(histograms(&vec![0.5; SIDE * SIDE])
            .iter()
            .all(|v| *v == 0.0));
        // a ramp and the same ramp at half the contrast: unit-length cells agree
        let ramp: Vec<f32> = (0..SIDE * SIDE)
            .map(|i| ((i % SIDE) as f32 * 0.7 + (i / SIDE) as f32 * 0.3) / 64.0)
            .collect();
        let half: Vec<f32> = ramp.iter().map(|v| 0.25 + v / 2.0).collect();
        for (a, b) in histograms(&ramp).iter().zip(histograms(&half)) {
            assert!((a - b).abs() < 1e-4);
        }
    }

    #[test]
    fn jpeg_and_decoded_frames_agree_and_garbage_is_an_error() {
        // a dark frame with a bright rectangle, as JPEG and as pixels
        let mut frame = Mat::new_rows_cols_with_default(
            240,
            320,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(30.0),
        )
        .unwrap();
        opencv::imgproc::rectangle(
            &mut frame,
            opencv::core::Rect::new(80, 60, 120, 100),
            opencv::core::Scalar::all(220.0),
            -1,
            opencv::imgproc::LINE_8,
            0,
        )
        .unwrap();
        let jpeg = crate::jpeg::encode_bgr(&frame).unwrap();
        let a = gradient_feature(Path::new("x.jpg"), &jpeg).unwrap();
        let b = gradients_from_bgr(&frame).unwrap();
        assert_eq!((a.len(), b.len()), (GRADIENTS_DIM, GRADIENTS_DIM));
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(diff < 0.1, "largest difference {diff}");
        assert!(b.iter().any(|v| *v > 0.5), "the rectangle's edges show");
        // libjpeg decodes a truncated file partially (the rest grey); one without a frame
        // header cannot be decoded at all
        let e = gradient_feature(Path::new("a.jpg"), b"\xFF\xD8garbage");
        assert!(e.is_err_and(|e| e.to_string().contains("a.jpg")));
    }
}
