//! End-to-end: raw, unsynchronised recordings (`ingest --raw`) and ROS 2 bags (`ingest-bag`).
//!
//! The bags in tests/fixtures/rosbags were written by the Python `rosbags` package
//! (make_bags.py there; both storages, MarkerArray + CompressedImage and PoseArray + Image);
//! truth.json holds the joint coordinates that went into them.

mod common;

use common::{run, run_ok, stderr, tree};
use std::path::{Path, PathBuf};
use you2me_core::skeleton::kinect_release_normalise;

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/rosbags")
}

fn truth() -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(fixtures().join("truth.json")).unwrap()).unwrap()
}

fn person(truth: &serde_json::Value, frame: usize, p: &str) -> Vec<[f64; 3]> {
    truth["frames"][frame]["people"][p]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| {
            let v = j.as_array().unwrap();
            [
                v[0].as_f64().unwrap(),
                v[1].as_f64().unwrap(),
                v[2].as_f64().unwrap(),
            ]
        })
        .collect()
}

fn assert_close(a: &[[f64; 3]], b: &[[f64; 3]], what: &str) {
    for (j, (x, y)) in a.iter().zip(b).enumerate() {
        for c in 0..3 {
            assert!(
                (x[c] - y[c]).abs() < 1e-9,
                "{what}: joint {j} axis {c}: {} vs {}",
                x[c],
                y[c]
            );
        }
    }
}

#[test]
fn ros2_bags_of_both_storages_give_the_recorded_skeletons() {
    let t = truth();
    let n = t["n_frames"].as_u64().unwrap() as usize;
    let dir = tempfile::tempdir().unwrap();
    for (bag, video, skeleton, two_people) in [
        (
            "markers_sqlite3",
            "/camera/image/compressed",
            "/body_tracking/skeleton",
            true,
        ),
        (
            "markers_mcap",
            "/camera/image/compressed",
            "/body_tracking/skeleton",
            true,
        ),
        (
            "posearray_sqlite3",
            "/camera/image_raw",
            "/skeleton/poses",
            false,
        ),
        (
            "posearray_mcap",
            "/camera/image_raw",
            "/skeleton/poses",
            false,
        ),
    ] {
        let out = dir.path().join(bag);
        let mut args = vec![
            "ingest-bag",
            "--sequence",
            "1-convo1",
            "--video-topic",
            video,
            "--skeleton-topic",
            skeleton,
        ];
        if two_people {
            args.extend(["--wearer-ns", "body_0"]);
        }
        let bag_path = fixtures().join(bag);
        args.push(bag_path.to_str().unwrap());
        args.extend(["--out", out.to_str().unwrap()]);
        run_ok(&args);
        let d = you2me_core::format::load_sequence(&out.join("kinect/1-convo1.mcap")).unwrap();
        assert_eq!(d.frames(), n, "{bag}");
        assert_eq!((d.meta.image_width, d.meta.image_height), (64, 48), "{bag}");
        assert!((d.meta.fps - 30.0).abs() < 1e-3, "{bag}: {}", d.meta.fps);
        for k in 0..n {
            assert_close(
                &d.wearer_released[k],
                &kinect_release_normalise(&person(&t, k, "0")),
                &format!("{bag} frame {k} wearer"),
            );
            let sw = you2me_core::skeleton::shoulder_width(
                you2me_core::JointSet::Kinect25,
                &d.wearer_pc[k],
            );
            assert!((sw - 1.0).abs() < 1e-6, "{bag}: shoulder width {sw}");
        }
        match (two_people, &d.interactee_released) {
            (true, Some(i)) => {
                for (k, pose) in i.iter().enumerate() {
                    assert_close(
                        pose,
                        &kinect_release_normalise(&person(&t, k, "1")),
                        &format!("{bag} frame {k} interactee"),
                    );
                }
            }
            (false, None) => {}
            (want, got) => panic!("{bag}: interactee expected {want}, got {}", got.is_some()),
        }
        // the images are passed through (JPEG as recorded, raw images encoded) and decode
        let images = you2me_core::format::load_images(&out.join("kinect/1-convo1.mcap")).unwrap();
        assert_eq!(images.len(), n);
        assert!(images.iter().all(|b| b.starts_with(&[0xFF, 0xD8])), "{bag}");
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(m["sequences"][0]["sequence"], "1-convo1");
    }
    // both storages of one bag give identical files
    let a = std::fs::read(dir.path().join("markers_sqlite3/kinect/1-convo1.mcap")).unwrap();
    let b = std::fs::read(dir.path().join("markers_mcap/kinect/1-convo1.mcap")).unwrap();
    assert!(
        a == b,
        "db3 and mcap storage of the same recording give byte-identical sequences"
    );
}

#[test]
fn bad_bag_input_is_refused_with_a_clear_line_and_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let bag = fixtures().join("markers_mcap");
    let b = bag.to_str().unwrap();
    let o = out.to_str().unwrap();
    // an unknown topic: run error, the bag named, the topics listed
    let r = run(&[
        "ingest-bag",
        b,
        "--sequence",
        "1-convo1",
        "--video-topic",
        "/nope",
        "--skeleton-topic",
        "/body_tracking/skeleton",
        "--out",
        o,
    ]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("/nope") && stderr(&r).contains("markers_mcap"),
        "{}",
        stderr(&r)
    );
    // two namespaces and no --wearer-ns: a usage error that says what to give
    let r = run(&[
        "ingest-bag",
        b,
        "--sequence",
        "1-convo1",
        "--video-topic",
        "/camera/image/compressed",
        "--skeleton-topic",
        "/body_tracking/skeleton",
        "--out",
        o,
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("--wearer-ns") && stderr(&r).contains("body_1"),
        "{}",
        stderr(&r)
    );
    // a sequence name without an activity
    let r = run(&[
        "ingest-bag",
        b,
        "--sequence",
        "walk1",
        "--video-topic",
        "/camera/image/compressed",
        "--skeleton-topic",
        "/body_tracking/skeleton",
        "--wearer-ns",
        "body_0",
        "--out",
        o,
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
    // --level-kinect on a bag too short to tell its sensor's roll (12 images): run error
    let r = run(&[
        "ingest-bag",
        b,
        "--sequence",
        "1-convo1",
        "--video-topic",
        "/camera/image/compressed",
        "--skeleton-topic",
        "/body_tracking/skeleton",
        "--wearer-ns",
        "body_0",
        "--level-kinect",
        "--out",
        o,
    ]);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("markers_mcap") && stderr(&r).contains("--level-kinect"),
        "{}",
        stderr(&r)
    );
    // a truncated or corrupt mcap storage: an error naming the file (uncompressed chunks carry
    // no CRC, so damage inside a payload can only be caught where it breaks the structure)
    let src = std::fs::read(fixtures().join("markers_mcap/markers_mcap.mcap")).unwrap();
    for (i, v) in [
        src[..src.len() / 3].to_vec(),
        src[..src.len() - 9].to_vec(),
        {
            let mut v = src.clone();
            v[8..17].fill(0xFF); // the header record's opcode and length
            v
        },
    ]
    .into_iter()
    .enumerate()
    {
        let bad = dir.path().join(format!("bad{i}.mcap"));
        std::fs::write(&bad, &v).unwrap();
        let r = run(&[
            "ingest-bag",
            bad.to_str().unwrap(),
            "--sequence",
            "1-convo1",
            "--video-topic",
            "/camera/image/compressed",
            "--skeleton-topic",
            "/body_tracking/skeleton",
            "--wearer-ns",
            "body_0",
            "--out",
            o,
        ]);
        assert_eq!(r.status.code(), Some(1), "case {i}: {}", stderr(&r));
        assert!(
            stderr(&r).contains(&format!("bad{i}.mcap")),
            "{}",
            stderr(&r)
        );
        assert_eq!(
            stderr(&r).trim().lines().count(),
            1,
            "one line: {}",
            stderr(&r)
        );
    }
    assert!(
        tree(&out)
            .iter()
            .all(|p| !p.to_string_lossy().ends_with(".mcap")),
        "no partial output: {:?}",
        tree(&out)
    );
}

#[test]
fn raw_recordings_are_aligned_and_ingested() {
    let dir = tempfile::tempdir().unwrap();
    let release = dir.path().join("release");
    // 30 s clips (measured with yaw, pitch and roll: 48 of 48 within one frame at 900 frames,
    // seeds 11 and 12; 140 of 144 at the default 360 frames, seeds 11-16, 4 refused as
    // ambiguous, none accepted wrong)
    run_ok(&[
        "synth",
        "--out",
        release.to_str().unwrap(),
        "--frames",
        "900",
        "--seed",
        "21",
        "--unprocessed",
    ]);
    let truth: serde_json::Value =
        serde_json::from_slice(&std::fs::read(release.join("synth.json")).unwrap()).unwrap();
    let data = dir.path().join("data");
    let r = run(&[
        "ingest",
        release.to_str().unwrap(),
        "--raw",
        "--no-images",
        "--keep-going",
        "--out",
        data.to_str().unwrap(),
    ]);
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data.join("manifest.json")).unwrap()).unwrap();
    let seqs = truth["sequences"].as_array().unwrap();
    let mut within = 0;
    for t in seqs {
        let name = t["name"].as_str().unwrap();
        let Some(e) = m["sequences"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["sequence"] == name)
        else {
            // a refusal must say why, naming the sequence
            assert!(
                stderr(&r).contains(name),
                "{name} neither ingested nor reported: {}",
                stderr(&r)
            );
            continue;
        };
        let d =
            you2me_core::format::load_sequence(&data.join(e["file"].as_str().unwrap())).unwrap();
        let sync = d
            .meta
            .sync
            .clone()
            .expect("raw sequences carry their alignment");
        let err_frames =
            (sync.offset_s - t["mocap_clock"]["offset_s"].as_f64().unwrap()).abs() * 30.0;
        eprintln!(
            "{name}: offset error {err_frames:.3} frames, confidence {:?}",
            sync.confidence
        );
        assert!(err_frames < 1.5, "{name}: {err_frames:.3} frames off");
        within += (err_frames < 1.0) as usize;
        if let Some(id) = t["panoptic"]["wearer_body_id"].as_i64() {
            assert_eq!(
                d.meta.wearer.as_ref().unwrap().body_id,
                id,
                "{name}: wrong wearer"
            );
        }
        // the resampled ground truth is a proper person-centric pose
        let ok = d
            .wearer_pc
            .iter()
            .filter(|p| {
                (you2me_core::skeleton::shoulder_width(d.joint_set(), p) - 1.0).abs() < 1e-6
            })
            .count();
        assert!(
            ok * 10 >= d.frames() * 9,
            "{name}: {ok} of {} frames person-centric",
            d.frames()
        );
        assert!(
            d.keypoints.iter().filter(|k| k.chosen.is_some()).count() > d.frames() / 2,
            "{name}: OpenPose of the video is read"
        );
    }
    eprintln!("{within} of {} within one frame", seqs.len());
    // measured at this seed: 8 of 8, the worst 0.40 frames (3-hand1, whose clock runs 7e-4
    // fast; the rate is kept at 1, which costs up to 0.3 frames at time 0)
    assert_eq!(
        within,
        seqs.len(),
        "{within} of {} within one frame",
        seqs.len()
    );

    // --offset overrides the estimate (and is recorded as such)
    let t = &seqs[0];
    let name = t["name"].as_str().unwrap();
    let off = t["mocap_clock"]["offset_s"].as_f64().unwrap();
    let data2 = dir.path().join("data2");
    run_ok(&[
        "ingest",
        release.to_str().unwrap(),
        "--raw",
        "--no-images",
        "--keep-going",
        "--offset",
        &format!("{name}={off}"),
        "--out",
        data2.to_str().unwrap(),
    ]);
    let d = you2me_core::format::load_sequence(
        &data2.join(format!("{}/{name}.mcap", t["capture"].as_str().unwrap())),
    )
    .unwrap();
    let s = d.meta.sync.unwrap();
    assert_eq!(
        (s.method, s.offset_s, s.rate),
        (you2me_core::format::SyncMethod::Override, off, 1.0)
    );
    // --level-kinect turns each Kinect stream by its own sensor's roll, estimated after the
    // resampling (the Kinect sequences alone, at their true offsets)
    let kinect_root = dir.path().join("kinect-only");
    std::fs::create_dir_all(&kinect_root).unwrap();
    let cp = std::process::Command::new("cp")
        .arg("-r")
        .arg(release.join("kinect"))
        .arg(&kinect_root)
        .status()
        .unwrap();
    assert!(cp.success());
    let level = dir.path().join("level");
    let mut args: Vec<String> = [
        "ingest",
        kinect_root.to_str().unwrap(),
        "--raw",
        "--no-images",
    ]
    .map(String::from)
    .to_vec();
    args.extend(["--level-kinect", "--out", level.to_str().unwrap()].map(String::from));
    let kinect: Vec<_> = seqs.iter().filter(|t| t["capture"] == "kinect").collect();
    for t in &kinect {
        let off = t["mocap_clock"]["offset_s"].as_f64().unwrap();
        args.extend([
            "--offset".into(),
            format!("{}={off}", t["name"].as_str().unwrap()),
        ]);
    }
    run_ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(kinect.len(), 4);
    for t in kinect {
        let name = t["name"].as_str().unwrap();
        let d =
            you2me_core::format::load_sequence(&level.join(format!("kinect/{name}.mcap"))).unwrap();
        let levelled = d.meta.levelled.expect("levelled sequences record it");
        let sensors = t["kinect_sensors"].as_array().unwrap();
        let tilts = [Some(levelled.wearer), levelled.interactee];
        for (sensor, tilt) in sensors.iter().zip(tilts) {
            let roll = sensor["roll_rad"].as_f64().unwrap_or(0.0).to_degrees();
            let found = tilt.expect("both streams levelled").roll_deg;
            assert!(
                (found - roll).abs() < 3.0,
                "{name}: sensor roll {roll:.2} deg, estimated {found:.2}"
            );
        }
    }

    // a malformed --offset is a usage error
    let r = run(&[
        "ingest",
        release.to_str().unwrap(),
        "--raw",
        "--offset",
        "soon",
        "--out",
        data2.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
}

/// A float32 `frames x dim` .npy, written by hand (NEP 1 version 1.0).
fn write_npy(path: &Path, rows: &[Vec<f32>]) {
    let header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        rows.len(),
        rows[0].len()
    );
    let mut h = header.into_bytes();
    while (10 + h.len() + 1) % 64 != 0 {
        h.push(b' ');
    }
    h.push(b'\n');
    let mut out = b"\x93NUMPY\x01\x00".to_vec();
    out.extend_from_slice(&(h.len() as u16).to_le_bytes());
    out.extend_from_slice(&h);
    for r in rows {
        for v in r {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    std::fs::write(path, out).unwrap();
}

#[test]
fn scene_features_can_be_imported_computed_by_an_onnx_model_or_built_in() {
    let dir = tempfile::tempdir().unwrap();
    let release = common::synth(dir.path(), "kinect", 40, 5);
    let npy = dir.path().join("npy");
    let npy_scene = format!("npy:{}", npy.display());
    // `ingest RELEASE --no-images --scene SCENE --out OUT`
    let ingest = |scene: &str, out: &Path| {
        run(&[
            "ingest",
            release.to_str().unwrap(),
            "--no-images",
            "--scene",
            scene,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let ingest_ok = |scene: &str, out: &Path| {
        let r = ingest(scene, out);
        assert!(r.status.success(), "{}", stderr(&r));
    };
    // imported: one .npy per sequence, frames x 3
    std::fs::create_dir_all(&npy).unwrap();
    for name in ["convo43", "patty31", "catch41", "sport57"] {
        let rows: Vec<Vec<f32>> = (0..40).map(|k| vec![k as f32, 0.5, -1.0]).collect();
        write_npy(&npy.join(format!("{name}.npy")), &rows);
    }
    let data = dir.path().join("d_npy");
    ingest_ok(&npy_scene, &data);
    let d = you2me_core::format::load_sequence(&data.join("kinect/patty31.mcap")).unwrap();
    assert_eq!(
        (d.meta.scene_extractor.as_deref(), d.meta.scene_dim),
        (Some("npy:patty31.npy"), Some(3))
    );
    let s = d.scene.as_ref().unwrap();
    assert_eq!(s[7], vec![7.0, 0.5, -1.0]);
    // a row count that does not match is refused, naming the file
    write_npy(&npy.join("patty31.npy"), &[vec![1.0, 2.0, 3.0]]);
    let r = ingest(&npy_scene, &dir.path().join("bad"));
    assert_eq!(r.status.code(), Some(1));
    assert!(
        stderr(&r).contains("patty31.npy") && stderr(&r).contains("1 rows"),
        "{}",
        stderr(&r)
    );
    // rows are read as the frames are written: a non-finite value names its file and frame,
    // and the sequence's MCAP is not left behind
    let mut rows: Vec<Vec<f32>> = (0..40).map(|k| vec![k as f32, 0.5, -1.0]).collect();
    rows[22][1] = f32::INFINITY;
    write_npy(&npy.join("patty31.npy"), &rows);
    let bad = dir.path().join("bad2");
    let r = ingest(&npy_scene, &bad);
    assert_eq!(r.status.code(), Some(1), "{}", stderr(&r));
    assert!(
        stderr(&r).contains("patty31.npy")
            && stderr(&r).contains("frame 23: value 2 is not finite"),
        "{}",
        stderr(&r)
    );
    assert!(!bad.join("kinect/patty31.mcap").exists());

    // computed: the tiny ONNX model of tests/fixtures/onnx (4 outputs)
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/onnx/tiny_scene.onnx");
    let data = dir.path().join("d_onnx");
    ingest_ok(&format!("onnx:{}", model.display()), &data);
    let d = you2me_core::format::load_sequence(&data.join("kinect/convo43.mcap")).unwrap();
    assert!(
        d.meta
            .scene_extractor
            .as_deref()
            .unwrap()
            .starts_with("onnx:tiny_scene.onnx#"),
        "{:?}",
        d.meta.scene_extractor
    );
    assert_eq!(d.meta.scene_dim, Some(4));
    let s = d.scene.as_ref().unwrap();
    assert!(
        s.iter()
            .all(|r| r.len() == 4 && r.iter().all(|v| v.is_finite() && *v >= 0.0)),
        "ReLU + average pool gives non-negative features"
    );
    assert!(
        s.windows(2).any(|w| w[0] != w[1]),
        "the features follow the frames"
    );
    // built in: gradient histograms, 16 cells of 8 bins, each of unit length or empty
    let data = dir.path().join("d_gradients");
    ingest_ok("gradients", &data);
    let d = you2me_core::format::load_sequence(&data.join("kinect/convo43.mcap")).unwrap();
    assert_eq!(
        (d.meta.scene_extractor.as_deref(), d.meta.scene_dim),
        (Some("grey-gradients-4x4x8"), Some(128))
    );
    let s = d.scene.as_ref().unwrap();
    for row in s {
        for cell in row.chunks(8) {
            let norm = cell.iter().map(|v| v * v).sum::<f32>().sqrt();
            assert!(norm < 1e-6 || (norm - 1.0).abs() < 1e-3, "{cell:?}");
        }
    }
    assert!(
        s.windows(2).any(|w| w[0] != w[1]),
        "the features follow the frames"
    );
    // an unknown extractor is a usage error
    let r = run(&[
        "ingest",
        release.to_str().unwrap(),
        "--scene",
        "resnet152",
        "--out",
        data.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2), "{}", stderr(&r));
}
