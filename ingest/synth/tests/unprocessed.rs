//! The unsynchronised `unprocessed/` part: video, skeleton streams on the mocap clock.

use opencv::prelude::*;
use opencv::videoio;
use std::fs;
use std::path::Path;
use you2me_core::Capture;
use you2me_synth::{generate, SynthConfig};

const FRAMES: usize = 45;

/// The tests of this file run one at a time: byte-identical H.264 output is only guaranteed
/// when no other generation runs in the same process at the same time (see the crate README).
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn cfg() -> SynthConfig {
    SynthConfig {
        frames: FRAMES,
        unprocessed: true,
        ..SynthConfig::default()
    }
}

fn truth(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&fs::read_to_string(dir.join("synth.json")).unwrap()).unwrap()
}

/// Kinect release normalisation of 25 raw joints (flat, 75 numbers).
fn normalise(raw: &[f64]) -> Vec<f64> {
    let (l, r) = (&raw[12..15], &raw[24..27]);
    let sw = ((l[0] - r[0]).powi(2) + (l[1] - r[1]).powi(2) + (l[2] - r[2]).powi(2)).sqrt();
    let s = 0.1 / sw;
    raw.iter()
        .enumerate()
        .map(|(i, v)| (v - raw[i % 3]) * s + 0.5)
        .collect()
}

#[test]
fn unprocessed_streams_are_consistent_with_the_synchronised_release() {
    let _serial = serial();
    let dir = tempfile::tempdir().unwrap();
    let summary = generate(dir.path(), &cfg(), &|_, _| {}).unwrap();
    assert_eq!(summary.sequences.len(), 8);
    let t = truth(dir.path());
    for s in t["sequences"].as_array().unwrap() {
        let capture: Capture = serde_json::from_value(s["capture"].clone()).unwrap();
        let name = s["name"].as_str().unwrap();
        let seq = dir.path().join(capture.release_dir()).join(name);
        let un = seq.join("unprocessed");

        // the video has the frames, at an even size (227 padded to 228)
        let cap = videoio::VideoCapture::from_file(
            un.join("ego.mp4").to_str().unwrap(),
            videoio::CAP_FFMPEG,
        )
        .unwrap();
        assert!(cap.is_opened().unwrap());
        assert_eq!(
            cap.get(videoio::CAP_PROP_FRAME_COUNT).unwrap() as usize,
            FRAMES
        );
        assert_eq!(cap.get(videoio::CAP_PROP_FRAME_WIDTH).unwrap(), 228.0);
        assert_eq!(cap.get(videoio::CAP_PROP_FPS).unwrap(), 30.0);

        let clock = &s["mocap_clock"];
        let (offset, eps) = (
            clock["offset_s"].as_f64().unwrap(),
            clock["eps"].as_f64().unwrap(),
        );
        assert!((2.0..6.0).contains(&offset) && eps.abs() <= 1e-3 && eps != 0.0);
        match capture {
            Capture::Kinect => {
                let csv = fs::read_to_string(un.join("kinect_skeleton.csv")).unwrap();
                let mut lines = csv.lines();
                let header = lines.next().unwrap();
                assert!(header.starts_with("timestamp_s,joint0_x,joint0_y,joint0_z,joint1_x"));
                assert!(header.ends_with("joint24_x,joint24_y,joint24_z"));
                let rows: Vec<Vec<f64>> = lines
                    .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
                    .collect();
                assert!(rows.iter().all(|r| r.len() == 76));
                for w in rows.windows(2) {
                    assert!(
                        (w[1][0] - w[0][0] - 1.0 / 30.0).abs() < 2e-6,
                        "30 Hz on the Kinect clock"
                    );
                }
                // the stream starts before the video and ends after it
                assert!(rows.len() as f64 > (FRAMES as f64 / 30.0 + offset) * 30.0);
                // map a few frames through the clock, interpolate the stream, normalise: it is
                // the released gt-egopose pose
                for n in [1usize, 20, FRAMES] {
                    let video_s = (n - 1) as f64 / 30.0;
                    let tau = offset + video_s * (1.0 + eps);
                    let k = rows.partition_point(|r| r[0] <= tau) - 1;
                    let a = (tau - rows[k][0]) / (rows[k + 1][0] - rows[k][0]);
                    let raw: Vec<f64> = (1..76)
                        .map(|c| rows[k][c] + a * (rows[k + 1][c] - rows[k][c]))
                        .collect();
                    let ours = normalise(&raw);
                    let text =
                        fs::read_to_string(seq.join(format!("synchronized/gt-egopose/p{n}.txt")))
                            .unwrap();
                    let released: Vec<f64> = text
                        .split_whitespace()
                        .map(|v| v.parse().unwrap())
                        .collect();
                    let err = ours
                        .iter()
                        .zip(&released)
                        .map(|(x, y)| (x - y).abs())
                        .fold(0.0, f64::max);
                    assert!(
                        err < 3e-3,
                        "{name} frame {n}: interpolated stream differs by {err}"
                    );
                }
                assert!(un.join("kinect_skeleton_interactee.csv").is_file());
            }
            Capture::Panoptic => {
                let hd = un.join("hdPose3d");
                let n_files = fs::read_dir(&hd).unwrap().count();
                assert_eq!(
                    n_files as u64,
                    s["unprocessed"]["samples"].as_u64().unwrap()
                );
                let read = |k: usize| -> serde_json::Value {
                    serde_json::from_str(
                        &fs::read_to_string(hd.join(format!("body3DScene_{k}.json"))).unwrap(),
                    )
                    .unwrap()
                };
                let (a, b) = (read(0), read(1));
                let dt = b["univTime"].as_f64().unwrap() - a["univTime"].as_f64().unwrap();
                assert!(
                    (dt - 1000.0 / 29.97).abs() < 2e-3,
                    "29.97 fps in univTime: {dt}"
                );
                assert_eq!(a["bodies"].as_array().unwrap().len(), 2);
                // synchronised univTime follows the same clock
                let sync1: serde_json::Value = serde_json::from_str(
                    &fs::read_to_string(seq.join("synchronized/gt-skeletons/body3DScene_1.json"))
                        .unwrap(),
                )
                .unwrap();
                let u0 = clock["univ_zero_ms"].as_f64().unwrap();
                assert!(
                    (sync1["univTime"].as_f64().unwrap() - (u0 + 1000.0 * offset)).abs() < 1e-3
                );
            }
        }
    }
}

#[test]
fn unprocessed_output_is_byte_identical_too() {
    let _serial = serial();
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = SynthConfig {
        captures: vec![Capture::Panoptic],
        ..cfg()
    };
    generate(a.path(), &cfg, &|_, _| {}).unwrap();
    generate(b.path(), &cfg, &|_, _| {}).unwrap();
    for name in ["1-catch1", "2-convo1", "3-hand1", "4-sports1"] {
        let p = Path::new("cmu").join(name).join("unprocessed/ego.mp4");
        assert!(
            fs::read(a.path().join(&p)).unwrap() == fs::read(b.path().join(&p)).unwrap(),
            "{name}: video differs"
        );
        let j = Path::new("cmu")
            .join(name)
            .join("unprocessed/hdPose3d/body3DScene_10.json");
        assert_eq!(
            fs::read(a.path().join(&j)).unwrap(),
            fs::read(b.path().join(&j)).unwrap()
        );
    }
    assert_eq!(
        fs::read(a.path().join("synth.json")).unwrap(),
        fs::read(b.path().join("synth.json")).unwrap()
    );
}
