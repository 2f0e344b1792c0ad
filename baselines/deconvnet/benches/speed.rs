//! Training and prediction speed (frames per second) of the `small` and `paper` presets on
//! synthetic 320x240 JPEG frames (decoding included). `paper` runs only a couple of steps.
//! `cargo bench -p you2me-deconvnet`.

use opencv::core::{Mat, Scalar, Vector};
use opencv::prelude::*;
use std::collections::BTreeMap;
use std::time::Instant;
use you2me_core::format::{SequenceData, SequenceMeta};
use you2me_core::{Activity, Capture, PersonCentricPose, ReleasedPose};

const W: usize = 320;
const H: usize = 240;

fn jpeg(t: usize) -> Vec<u8> {
    let a = (t as f64 * 0.37).sin();
    let b = (t as f64 * 0.23).cos();
    let mut m = Mat::new_rows_cols_with_default(
        H as i32,
        W as i32,
        opencv::core::CV_8UC3,
        Scalar::all(60.0),
    )
    .unwrap();
    let buf = m.data_bytes_mut().unwrap();
    let (cx, cy) = ((0.5 + 0.3 * a) * W as f64, (0.5 + 0.3 * b) * H as f64);
    for y in 0..H {
        for x in 0..W {
            let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
            let v = (60.0 + 190.0 * (-d2 / 400.0).exp()) as u8;
            buf[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&[
                v,
                v,
                ((x * 7 + y * 3) % 256) as u8,
            ]);
        }
    }
    let mut out = Vector::<u8>::new();
    opencv::imgcodecs::imencode(".jpg", &m, &mut out, &Vector::new()).unwrap();
    out.to_vec()
}

fn sequence(frames: usize) -> (SequenceData, Vec<Vec<u8>>) {
    let capture = Capture::Kinect;
    let j = capture.joint_set().len();
    let poses: Vec<Vec<[f64; 3]>> = (0..frames)
        .map(|t| {
            (0..j)
                .map(|k| {
                    [
                        (t as f64 * 0.37).sin(),
                        k as f64 * 0.1,
                        (t as f64 * 0.23).cos(),
                    ]
                })
                .collect()
        })
        .collect();
    let meta = SequenceMeta {
        sequence: "bench".into(),
        capture,
        activity: Activity::ALL[0],
        frames: frames as u32,
        fps: 30.0,
        image_width: W as u32,
        image_height: H as u32,
        has_interactee_3d: false,
        has_images: true,
        homography_layout: String::new(),
        scene_extractor: None,
        scene_dim: None,
        openpose_scale: String::new(),
        wearer: None,
        source_hashes: BTreeMap::new(),
        warnings: Vec::new(),
        tool_version: you2me_core::TOOL_VERSION.into(),
        sync: None,
        levelled: None,
    };
    let seq = SequenceData {
        meta,
        first_frame: 0,
        // Timing only: the same points stand in for both conventions.
        wearer_released: poses.iter().cloned().map(ReleasedPose::new).collect(),
        wearer_confidence: None,
        wearer_pc: poses.into_iter().map(PersonCentricPose::new).collect(),
        body_frames: vec![None; frames],
        interactee_released: None,
        keypoints: Vec::new(),
        homography: Vec::new(),
        scene: None,
    };
    (seq, (0..frames).map(jpeg).collect())
}

fn run(label: &str, frames: usize, config: serde_json::Value) {
    let data = vec![sequence(frames)];
    let dir = tempfile::tempdir().unwrap();
    let epochs = config["epochs"].as_u64().unwrap_or(1) as usize;
    let t = Instant::now();
    let (model, card) =
        you2me_deconvnet::train_model(&data, Some(&config), 1, dir.path(), &|_, _, _| {}).unwrap();
    let train_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let pred = model.predict_frames(&data[0].0, &data[0].1).unwrap();
    let pred_s = t.elapsed().as_secs_f64();
    assert_eq!(pred.len(), frames);
    let params = &card.parameters["captures"]["kinect"]["parameters"];
    println!(
        "{label:>6}: {params} parameters; training {:.1} frames/s ({frames} frames x {epochs} epochs in {train_s:.2} s, decoding included); prediction {:.1} frames/s",
        (frames * epochs) as f64 / train_s,
        frames as f64 / pred_s
    );
}

/// `cargo bench -p you2me-deconvnet -- small` (or `paper`) runs one preset only.
fn main() {
    let only: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |p: &str| only.is_empty() || only.iter().any(|o| o == p);
    if want("small") {
        let mut cfg = serde_json::json!({"preset": "small", "epochs": 1});
        // Extra overrides for experiments, e.g. DECONV_BENCH_SMALL='{"input_size": 32}'.
        if let Ok(extra) = std::env::var("DECONV_BENCH_SMALL") {
            let extra: serde_json::Value =
                serde_json::from_str(&extra).expect("DECONV_BENCH_SMALL is not JSON");
            for (k, v) in extra
                .as_object()
                .expect("DECONV_BENCH_SMALL is not an object")
            {
                cfg[k] = v.clone();
            }
        }
        run("small", 1200, cfg);
    }
    if want("paper") {
        run(
            "paper",
            8,
            serde_json::json!({"preset": "paper", "epochs": 1, "batch_size": 4}),
        );
    }
}
