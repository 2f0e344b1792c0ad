//! Throughput of the homography features against a decode-only floor.
//!
//! (a) 60 JPEG frames at 1920x1080: `stacks_from_jpegs` vs decoding the same frames at the
//!     reduced DCT size only (both with rayon over frames); (a') the same with the sparse
//!     Lucas-Kanade option instead of the default DIS flow.
//! (b) the same frames as a 1080p H.264 video: `stacks_from_video` vs a VideoCapture read loop.
//!
//! Each comparison runs the floor and the features interleaved, A B A B, over
//! `YOU2ME_BENCH_PAIRS` pairs (default 5), and prints the median ratio, its range and the
//! hypervisor's steal during the runs.
//!
//! `cargo bench -p you2me-features --bench homography`

use opencv::core::{self, Mat, Rect, Scalar, Size, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc, videoio};
use rayon::prelude::*;
use std::time::Instant;
use you2me_core::bench::{interleaved, Steal};
use you2me_features::homography::decode_reduced_grey;
use you2me_features::{stacks_from_jpegs, stacks_from_video, HomographyOptions};

const W: i32 = 1920;
const H: i32 = 1080;
const N: usize = 60;
/// Standard deviation of the per-frame noise of the video frames (grey levels).
const NOISE_SIGMA: f64 = 16.0;

fn texture() -> opencv::Result<Mat> {
    let mut noise =
        Mat::new_rows_cols_with_default(H + 200, W + 200, core::CV_8UC3, Scalar::all(0.0))?;
    core::randu(&mut noise, &Scalar::all(0.0), &Scalar::all(255.0))?;
    let mut blurred = Mat::default();
    imgproc::gaussian_blur_def(&noise, &mut blurred, Size::new(0, 0), 3.0)?;
    // restore contrast after the blur
    let mut out = Mat::default();
    core::normalize(
        &blurred,
        &mut out,
        0.0,
        255.0,
        core::NORM_MINMAX,
        -1,
        &core::no_array(),
    )?;
    Ok(out)
}

fn frames(tex: &Mat) -> opencv::Result<Vec<Mat>> {
    (0..N)
        .map(|i| {
            let roi = Mat::roi(tex, Rect::new(2 * i as i32, i as i32, W, H))?;
            roi.try_clone()
        })
        .collect()
}

type BenchResult<T> = Result<T, Box<dyn std::error::Error>>;

/// Seconds one run of `f` takes.
fn seconds(f: &mut impl FnMut() -> BenchResult<()>) -> BenchResult<f64> {
    let t = Instant::now();
    f()?;
    Ok(t.elapsed().as_secs_f64())
}

fn pairs() -> usize {
    std::env::var("YOU2ME_BENCH_PAIRS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(5)
}

/// `floor / features` over interleaved pairs, printed with the frame rates of the median pair.
fn compare(
    label: &str,
    mut floor: impl FnMut() -> BenchResult<()>,
    mut features: impl FnMut() -> BenchResult<()>,
) -> BenchResult<()> {
    let pairs = pairs();
    let steal = Steal::start();
    let (mut f_times, mut s_times) = (Vec::new(), Vec::new());
    let (ratio, lo, hi) = interleaved(
        pairs,
        || {
            let t = seconds(&mut floor)?;
            f_times.push(t);
            BenchResult::Ok(t)
        },
        || {
            let t = seconds(&mut features)?;
            s_times.push(t);
            Ok(t)
        },
    )?;
    let fps = |v: Vec<f64>| N as f64 / you2me_core::bench::median_spread(v).0;
    let steal = steal
        .share()
        .map_or("n/a".to_string(), |s| format!("{:.0} %", 100.0 * s));
    println!(
        "{label}: decode-only {:.1} fps, features {:.1} fps (medians); ratio {ratio:.2} median, {lo:.2}-{hi:.2} over {pairs} interleaved pairs; steal {steal}",
        fps(f_times),
        fps(s_times),
    );
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let tex = texture()?;
    let imgs = frames(&tex)?;
    let opts = HomographyOptions::default();
    // as the CLI runs (OPENCV_THREADS=N to compare with OpenCV's own pool)
    you2me_features::use_frame_parallelism();
    println!(
        "rayon threads: {}, OpenCV threads: {}",
        rayon::current_num_threads(),
        core::get_num_threads()?
    );

    // per-stage costs, one thread
    let stage = |name: &str, f: &mut dyn FnMut() -> BenchResult<()>| -> BenchResult<()> {
        let t = Instant::now();
        for _ in 0..200 {
            f()?;
        }
        println!(
            "  stage {name}: {:.2} ms",
            t.elapsed().as_secs_f64() * 1e3 / 200.0
        );
        Ok(())
    };
    let grey: Vec<Mat> = imgs
        .iter()
        .take(2)
        .map(you2me_features::grey100_from_bgr)
        .collect::<Result<_, _>>()?;
    stage("grey100_from_bgr (1080p BGR)", &mut || {
        you2me_features::grey100_from_bgr(&imgs[0])?;
        Ok(())
    })?;
    for (flow, fit) in [
        (you2me_features::Flow::Dis, you2me_features::Fit::Robust),
        (you2me_features::Flow::Dis, you2me_features::Fit::AllPoints),
        (
            you2me_features::Flow::Farneback,
            you2me_features::Fit::Robust,
        ),
        (
            you2me_features::Flow::SparseLk,
            you2me_features::Fit::Robust,
        ),
    ] {
        let o = HomographyOptions { flow, fit };
        stage(
            &format!("pairwise_homography {flow:?} {fit:?}"),
            &mut || {
                you2me_features::pairwise_homography(&grey[0], &grey[1], &o)?;
                Ok(())
            },
        )?;
    }

    // (a) JPEG
    let params = Vector::<i32>::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, 90]);
    let jpegs: Vec<Vec<u8>> = imgs
        .iter()
        .map(|m| {
            let mut buf = Vector::<u8>::new();
            imgcodecs::imencode(".jpg", m, &mut buf, &params).map(|_| buf.to_vec())
        })
        .collect::<Result<_, _>>()?;
    stage("decode_reduced_grey (1080p JPEG, 1/8)", &mut || {
        decode_reduced_grey(&jpegs[0])?;
        Ok(())
    })?;
    stage("grey100_from_jpeg", &mut || {
        you2me_features::grey100_from_jpeg(&jpegs[0])?;
        Ok(())
    })?;
    let kb = jpegs.iter().map(|j| j.len()).sum::<usize>() as f64 / N as f64 / 1024.0;
    let lk = HomographyOptions {
        flow: you2me_features::Flow::SparseLk,
        ..opts
    };
    for (label, o) in [
        (
            format!("(a) JPEG 1920x1080 ({kb:.0} KiB/frame), {N} frames, reduced-DCT floor"),
            opts,
        ),
        (
            "(a') the same with Flow::SparseLk (an option; the default is Dis)".to_string(),
            lk,
        ),
    ] {
        compare(
            &label,
            || {
                let decoded: Result<Vec<Mat>, _> =
                    jpegs.par_iter().map(|j| decode_reduced_grey(j)).collect();
                decoded?;
                Ok(())
            },
            || {
                let s = stacks_from_jpegs(&jpegs, &o)?;
                assert_eq!(s.len(), N);
                Ok(())
            },
        )?;
    }
    let s = stacks_from_jpegs(&jpegs, &opts)?;
    let tx: f64 = s[1..].iter().map(|v| v[132]).sum::<f64>() / (N - 1) as f64;
    println!(
        "    mean H13 {tx:.3} (expect about +{:.3}: content moves left, mirrored)",
        2.0 * 100.0 / W as f64
    );

    // (b) H.264 video
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("bench.mp4");
    {
        let fourcc = videoio::VideoWriter::fourcc('a', 'v', 'c', '1')?;
        let mut w = videoio::VideoWriter::new_with_backend(
            path.to_str().unwrap_or("bench.mp4"),
            videoio::CAP_FFMPEG,
            fourcc,
            30.0,
            Size::new(W, H),
            true,
        )?;
        if !w.is_opened()? {
            return Err("VideoWriter avc1 did not open".into());
        }
        // sensor-like noise per frame, so that the encoder spends bits as a GoPro does
        // (tens of Mbit/s; a clean shifted texture compresses to almost nothing and decodes
        // three times faster than real footage, which would understate the ratio)
        core::set_rng_seed(7)?;
        for m in &imgs {
            let mut noise =
                Mat::new_rows_cols_with_default(H, W, core::CV_16SC3, Scalar::all(0.0))?;
            core::randn(&mut noise, &Scalar::all(0.0), &Scalar::all(NOISE_SIGMA))?;
            let mut noisy = Mat::default();
            core::add(m, &noise, &mut noisy, &core::no_array(), core::CV_8UC3)?;
            w.write(&noisy)?;
        }
        w.release()?;
    }
    let mb = std::fs::metadata(&path)?.len() as f64 / 1e6;
    println!(
        "    video bitrate {:.0} Mbit/s at 30 fps",
        mb * 8.0 * 30.0 / N as f64
    );
    compare(
        &format!("(b) H.264 1920x1080 ({mb:.1} MB, {N} frames), VideoCapture read floor"),
        || {
            let mut cap =
                videoio::VideoCapture::from_file(path.to_str().unwrap_or(""), videoio::CAP_FFMPEG)?;
            let mut n = 0;
            loop {
                let mut f = Mat::default();
                if !cap.read(&mut f)? || f.empty() {
                    break;
                }
                n += 1;
            }
            assert_eq!(n, N);
            Ok(())
        },
        || {
            let s = stacks_from_video(&path, &opts)?;
            assert_eq!(s.len(), N);
            Ok(())
        },
    )?;
    Ok(())
}
