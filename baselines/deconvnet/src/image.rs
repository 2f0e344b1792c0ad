//! Frame decoding with OpenCV: JPEG decoded at reduced size in the DCT domain when the frame
//! is large enough (IMREAD_REDUCED_COLOR_2/4/8), resized with INTER_AREA to S x S (aspect ratio
//! not kept), stored as RGB bytes (HWC) and normalised with the ImageNet mean and std when a
//! batch is built.

use crate::error::{DeconvError, TensorCtx};
use candle_core::{Device, Tensor};
use opencv::core::{Mat, Size, Vector};
use opencv::prelude::*;
use rayon::prelude::*;

pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// The reduced-decode flag for a frame of `w` x `h` pixels going to `size` x `size`.
fn decode_flag(w: u32, h: u32, size: usize) -> i32 {
    let short = w.min(h) as usize;
    if short >= 8 * size {
        opencv::imgcodecs::IMREAD_REDUCED_COLOR_8
    } else if short >= 4 * size {
        opencv::imgcodecs::IMREAD_REDUCED_COLOR_4
    } else if short >= 2 * size {
        opencv::imgcodecs::IMREAD_REDUCED_COLOR_2
    } else {
        opencv::imgcodecs::IMREAD_COLOR
    }
}

/// Decode one JPEG to `size` x `size` RGB bytes.
pub fn decode(bytes: &[u8], hint: (u32, u32), size: usize) -> Result<Vec<u8>, String> {
    let buf = Vector::<u8>::from_slice(bytes);
    let flag = if hint.0 > 0 && hint.1 > 0 {
        decode_flag(hint.0, hint.1, size)
    } else {
        opencv::imgcodecs::IMREAD_COLOR
    };
    let img = opencv::imgcodecs::imdecode(&buf, flag).map_err(|e| format!("corrupt JPEG: {e}"))?;
    if img.empty() {
        return Err("corrupt JPEG: OpenCV could not decode it".into());
    }
    let mut small = Mat::default();
    let s = size as i32;
    opencv::imgproc::resize(
        &img,
        &mut small,
        Size::new(s, s),
        0.0,
        0.0,
        opencv::imgproc::INTER_AREA,
    )
    .map_err(|e| format!("cannot resize: {e}"))?;
    let data = small
        .data_bytes()
        .map_err(|e| format!("cannot read pixels: {e}"))?;
    if data.len() != size * size * 3 {
        return Err(format!(
            "decoded {} bytes, expected {}",
            data.len(),
            size * size * 3
        ));
    }
    // BGR -> RGB.
    let mut out = Vec::with_capacity(data.len());
    for px in data.chunks_exact(3) {
        out.extend_from_slice(&[px[2], px[1], px[0]]);
    }
    Ok(out)
}

/// Decode every frame of a sequence in parallel (errors name the sequence and the 1-based frame).
pub fn decode_all(
    sequence: &str,
    jpegs: &[Vec<u8>],
    hint: (u32, u32),
    size: usize,
) -> Result<Vec<Vec<u8>>, DeconvError> {
    jpegs
        .par_iter()
        .enumerate()
        .map(|(i, b)| decode(b, hint, size).map_err(|m| DeconvError::frame(sequence, i + 1, m)))
        .collect()
}

/// A normalised batch [N, 3, S, S] from RGB frames.
pub fn batch(frames: &[&[u8]], size: usize) -> Result<Tensor, DeconvError> {
    let plane = size * size;
    let mut data = vec![0f32; frames.len() * 3 * plane];
    data.par_chunks_mut(3 * plane)
        .zip(frames.par_iter())
        .for_each(|(dst, src)| {
            for c in 0..3 {
                let (m, s) = (IMAGENET_MEAN[c], IMAGENET_STD[c]);
                for p in 0..plane {
                    dst[c * plane + p] = (src[p * 3 + c] as f32 / 255.0 - m) / s;
                }
            }
        });
    Tensor::from_vec(data, (frames.len(), 3, size, size), &Device::Cpu).ctx("building a batch")
}
