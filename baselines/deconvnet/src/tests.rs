//! Tests on synthetic frames whose content encodes the pose: a bright blob whose image
//! position follows two latent numbers (a, b), every joint coordinate being a linear function
//! of (a, b).

use super::*;
use opencv::core::{Mat, Scalar, Vector};
use opencv::prelude::*;
use rand::Rng;
use std::collections::BTreeMap;
use you2me_core::format::SequenceMeta;
use you2me_core::{Activity, PersonCentricPose, ReleasedPose};

const W: usize = 96;
const H: usize = 72;

fn jpeg(a: f64, b: f64) -> Vec<u8> {
    let (cx, cy) = ((0.5 + 0.3 * a) * W as f64, (0.5 + 0.3 * b) * H as f64);
    let mut buf = vec![0u8; W * H * 3];
    for y in 0..H {
        for x in 0..W {
            let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
            let v = 40.0 + 200.0 * (-d2 / 60.0).exp();
            let px = &mut buf[(y * W + x) * 3..(y * W + x) * 3 + 3];
            px.copy_from_slice(&[v as u8, (v * 0.8) as u8, (v * 0.6) as u8]);
        }
    }
    let mut m = Mat::new_rows_cols_with_default(
        H as i32,
        W as i32,
        opencv::core::CV_8UC3,
        Scalar::all(0.0),
    )
    .unwrap();
    m.data_bytes_mut().unwrap().copy_from_slice(&buf);
    let mut out = Vector::<u8>::new();
    opencv::imgcodecs::imencode(".jpg", &m, &mut out, &Vector::new()).unwrap();
    out.to_vec()
}

fn pose(a: f64, b: f64, joints: usize) -> PersonCentricPose {
    (0..joints)
        .map(|j| {
            let t = j as f64 / joints as f64;
            [
                0.2 * a * (1.0 + t),
                -0.5 + b * t,
                1.0 - 2.0 * t + 0.3 * a * b,
            ]
        })
        .collect()
}

fn sequence(name: &str, frames: usize, seed: u64) -> (SequenceData, Vec<Vec<u8>>) {
    let capture = Capture::Kinect;
    let j = capture.joint_set().len();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut poses = Vec::new();
    let mut jpegs = Vec::new();
    for t in 0..frames {
        let (a, b) = (
            rng.random::<f64>() * 2.0 - 1.0,
            rng.random::<f64>() * 2.0 - 1.0,
        );
        // One frame without a defined person-centric pose: must be skipped, not trained on.
        poses.push(if t == 3 {
            PersonCentricPose::missing(j)
        } else {
            pose(a, b, j)
        });
        jpegs.push(jpeg(a, b));
    }
    let meta = SequenceMeta {
        sequence: name.to_string(),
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
        // DeconvNet learns the person-centric pose alone; the released one is a stand-in.
        wearer_released: poses
            .iter()
            .map(|p| ReleasedPose::new(p.points().to_vec()))
            .collect(),
        wearer_confidence: None,
        wearer_pc: poses,
        body_frames: vec![None; frames],
        interactee_released: None,
        keypoints: Vec::new(),
        homography: Vec::new(),
        scene: None,
    };
    (seq, jpegs)
}

fn mse(pred: &[PersonCentricPose], truth: &[PersonCentricPose]) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for (p, t) in pred.iter().zip(truth) {
        for (a, b) in p.iter().zip(t) {
            for d in 0..3 {
                if b[d].is_finite() {
                    s += (a[d] - b[d]).powi(2);
                    n += 1;
                }
            }
        }
    }
    s / n as f64
}

fn no_progress(_: usize, _: usize, _: f64) {}

#[test]
fn learns_the_blob_and_reloads_identically() {
    let train_set = vec![sequence("train0", 160, 1), sequence("train1", 160, 2)];
    let (test_seq, test_jpegs) = sequence("test", 120, 3);
    let dir = tempfile::tempdir().unwrap();
    let calls = std::sync::Mutex::new(Vec::new());
    let progress = |d: usize, t: usize, l: f64| calls.lock().unwrap().push((d, t, l));
    // The small network on 32x32 frames (a 2x2 backbone output, 16x16 after the deconvolutions)
    // keeps the test well under a minute.
    let cfg =
        serde_json::json!({"preset": "small", "epochs": 10, "input_size": 32, "lr_steps": []});
    let (model, card) = train_model(&train_set, Some(&cfg), 7, dir.path(), &progress).unwrap();
    assert_eq!(card.method, "deconvnet");
    let calls = calls.into_inner().unwrap();
    assert_eq!(calls.len(), 10);
    assert_eq!(calls.last().unwrap().0, 10);
    let losses: Vec<f64> = calls.iter().map(|c| c.2).collect();
    assert!(losses[9] < 0.5 * losses[0], "loss did not fall: {losses:?}");
    assert_eq!(
        card.parameters["captures"]["kinect"]["training_frames"],
        318
    );

    // Held out: better than the mean training pose.
    let pred = model.predict_frames(&test_seq, &test_jpegs).unwrap();
    assert_eq!(pred.len(), 120);
    let j = Capture::Kinect.joint_set().len();
    let all: Vec<&PersonCentricPose> = train_set
        .iter()
        .flat_map(|(s, _)| s.wearer_pc.iter())
        .filter(|p| p[0][0].is_finite())
        .collect();
    let mean: PersonCentricPose = (0..j)
        .map(|k| {
            let m = |d: usize| all.iter().map(|p| p[k][d]).sum::<f64>() / all.len() as f64;
            [m(0), m(1), m(2)]
        })
        .collect();
    let base = mse(&vec![mean; 120], &test_seq.wearer_pc);
    let ours = mse(&pred, &test_seq.wearer_pc);
    eprintln!("losses {losses:?}; held-out MSE {ours:.5} vs mean pose {base:.5}");
    assert!(
        ours < 0.1 * base,
        "held-out MSE {ours} not below a tenth of the mean-pose MSE {base}"
    );

    // Save / reload: bit-identical predictions.
    let loaded = load(dir.path()).unwrap();
    let again = loaded.predict_frames(&test_seq, &test_jpegs).unwrap();
    assert_eq!(pred, again);
    assert!(dir.path().join("kinect.safetensors").exists());
    assert!(dir.path().join("kinect.checkpoint.safetensors").exists());
}

#[test]
fn resume_matches_an_uninterrupted_run() {
    let train_set = vec![sequence("r", 48, 5)];
    let (test_seq, test_jpegs) = sequence("rt", 16, 6);
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let tiny = |e: usize| serde_json::json!({"epochs": e, "batch_size": 8, "input_size": 32});
    train(&train_set, Some(&tiny(2)), 3, a.path(), &no_progress).unwrap();
    let card = train(&train_set, Some(&tiny(3)), 3, a.path(), &no_progress).unwrap();
    assert_eq!(card.parameters["captures"]["kinect"]["epochs_resumed"], 2);
    let (fresh, card_b) =
        train_model(&train_set, Some(&tiny(3)), 3, b.path(), &no_progress).unwrap();
    assert_eq!(card_b.parameters["captures"]["kinect"]["epochs_resumed"], 0);
    let resumed = load(a.path()).unwrap();
    assert_eq!(
        fresh.predict_frames(&test_seq, &test_jpegs).unwrap(),
        resumed.predict_frames(&test_seq, &test_jpegs).unwrap()
    );
    // A different seed is a different run: the checkpoint is not resumed.
    let card_c = train(&train_set, Some(&tiny(3)), 4, a.path(), &no_progress).unwrap();
    assert_eq!(card_c.parameters["captures"]["kinect"]["epochs_resumed"], 0);
    assert!(card_c.parameters["captures"]["kinect"]["checkpoint_discarded"].is_string());
}

#[test]
fn config_errors_are_clear() {
    let err = |v: serde_json::Value| Config::from_json(Some(&v)).unwrap_err().to_string();
    assert!(err(serde_json::json!({"epoch": 3})).contains("unknown key \"epoch\""));
    assert!(err(serde_json::json!({"preset": "huge"})).contains("preset"));
    assert!(err(serde_json::json!({"lr": "fast"})).contains("invalid type"));
    assert!(err(serde_json::json!({"head_grid": 5})).contains("head_grid"));
    assert!(err(serde_json::json!({"input_size": 60})).contains("multiple of the backbone stride"));
    assert!(err(serde_json::json!({"stage_blocks": [1, 1]})).contains("equal length"));
    assert!(err(serde_json::json!([1])).contains("JSON object"));
    assert_eq!(Config::from_json(None).unwrap(), Config::small());
    let paper = Config::from_json(Some(&serde_json::json!({"preset": "paper"}))).unwrap();
    assert_eq!(paper, Config::paper());
    assert_eq!(paper.output_size(), 64);
    let over =
        Config::from_json(Some(&serde_json::json!({"preset": "paper", "epochs": 2}))).unwrap();
    assert_eq!((over.epochs, over.input_size), (2, 256));
    // ResNet-50's parameter count (backbone without fc: 23.5M) plus the deconvolutions.
    let n = net::Layout::new(&paper, 75).parameter_count();
    assert!(n > 23_000_000 && n < 40_000_000, "{n}");
}

#[test]
fn input_errors_name_sequence_and_frame() {
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(
        train(&[], None, 1, dir.path(), &no_progress),
        Err(DeconvError::NoTrainingData)
    ));
    let (seq, mut jpegs) = sequence("bad", 8, 9);
    jpegs[5] = b"not a jpeg".to_vec();
    let e = train(
        &[(seq.clone(), jpegs.clone())],
        None,
        1,
        dir.path(),
        &no_progress,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("bad") && e.contains("frame 6"), "{e}");
    jpegs.pop();
    let e = train(&[(seq, jpegs)], None, 1, dir.path(), &no_progress)
        .unwrap_err()
        .to_string();
    assert!(e.contains("8 frames but 7 images"), "{e}");
    assert!(!dir.path().join("model.json").exists());
    let e = load(dir.path()).err().unwrap().to_string();
    assert!(e.contains("model.json"), "{e}");
}
