//! The generated tree: determinism and the release's file formats, read back from disk.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use you2me_core::{Activity, Capture};
use you2me_synth::{generate, SynthConfig, SynthError};

fn small(capture: Capture) -> SynthConfig {
    SynthConfig {
        captures: vec![capture],
        frames: 60,
        ..SynthConfig::default()
    }
}

/// Every file under `root` (relative path -> bytes), in sorted order.
fn tree(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.insert(
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    fs::read(&p).unwrap(),
                );
            }
        }
    }
    out
}

fn numbers(text: &str) -> Vec<f64> {
    text.split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .unwrap_or_else(|_| panic!("not a number: {t:?}"))
        })
        .collect()
}

fn assert_identical(a: &Path, b: &Path) {
    let (ta, tb) = (tree(a), tree(b));
    assert_eq!(
        ta.keys().collect::<Vec<_>>(),
        tb.keys().collect::<Vec<_>>(),
        "same file list"
    );
    for (k, v) in &ta {
        assert!(v == &tb[k], "{} differs", k.display());
    }
    assert!(
        ta.keys().all(|k| !k.to_string_lossy().ends_with(".tmp")),
        "no temporaries left"
    );
}

#[test]
fn same_seed_gives_byte_identical_kinect_trees() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = small(Capture::Kinect);
    generate(a.path(), &cfg, &|_, _| {}).unwrap();
    generate(b.path(), &cfg, &|_, _| {}).unwrap();
    assert_identical(a.path(), b.path());
    // a different seed changes the data
    let c = tempfile::tempdir().unwrap();
    generate(c.path(), &SynthConfig { seed: 8, ..cfg }, &|_, _| {}).unwrap();
    let p = Path::new("kinect/convo43/synchronized/gt-egopose/p10.txt");
    assert_ne!(
        fs::read(a.path().join(p)).unwrap(),
        fs::read(c.path().join(p)).unwrap()
    );
}

#[test]
fn same_seed_gives_byte_identical_panoptic_trees() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = small(Capture::Panoptic);
    let calls = std::sync::atomic::AtomicU64::new(0);
    let s = generate(a.path(), &cfg, &|done, total| {
        calls.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        assert!(done <= total && total == 240);
    })
    .unwrap();
    assert_eq!(calls.into_inner(), 240);
    assert_eq!(s.frames_written, 240);
    generate(b.path(), &cfg, &|_, _| {}).unwrap();
    assert_identical(a.path(), b.path());
    // regenerating over a previous synthetic output replaces it cleanly
    generate(b.path(), &SynthConfig { frames: 30, ..cfg }, &|_, _| {}).unwrap();
    assert!(!b
        .path()
        .join("cmu/1-catch1/synchronized/frames/imxx31.jpg")
        .exists());
}

#[test]
fn kinect_files_follow_the_release_formats() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small(Capture::Kinect);
    let summary = generate(dir.path(), &cfg, &|_, _| {}).unwrap();
    let names: Vec<&str> = summary.sequences.iter().map(|s| s.1.as_str()).collect();
    assert_eq!(names, ["convo43", "patty31", "catch41", "sport57"]);
    for (_, name) in &summary.sequences {
        let seq = dir.path().join("kinect").join(name);
        for n in 1..=cfg.frames {
            let jpg = fs::read(seq.join(format!("synchronized/frames/imxx{n}.jpg"))).unwrap();
            assert_eq!(&jpg[..2], &[0xFF, 0xD8], "JPEG magic");
            for file in [
                format!("synchronized/gt-egopose/p{n}.txt"),
                format!("synchronized/gt-interactee/pose2_{n}.txt"),
            ] {
                let text = fs::read_to_string(seq.join(&file)).unwrap();
                assert_eq!(text.lines().count(), 1, "{file}: one line");
                assert!(!text.contains(','), "{file}: space separated");
                let v = numbers(&text);
                assert_eq!(v.len(), 75, "{file}");
                for tok in text.split_whitespace() {
                    let digits = tok
                        .split('e')
                        .next()
                        .unwrap()
                        .chars()
                        .filter(|c| c.is_ascii_digit())
                        .collect::<String>();
                    assert!(
                        digits.trim_start_matches('0').len() <= 5,
                        "{file}: {tok} has more than 5 significant digits"
                    );
                }
                assert_eq!(&v[..3], &[0.5, 0.5, 0.5], "{file}: SpineBase");
                let (l, r) = (&v[12..15], &v[24..27]);
                let sw =
                    ((l[0] - r[0]).powi(2) + (l[1] - r[1]).powi(2) + (l[2] - r[2]).powi(2)).sqrt();
                assert!((sw - 0.1).abs() < 1e-4, "{file}: shoulder width {sw}");
                // +y up: head above SpineBase above the ankles
                assert!(v[10] > 0.6 && v[14 * 3 + 1] < 0.5, "{file}");
            }
            let op = fs::read_to_string(seq.join(format!(
                "features/openpose/output_json/imxx{n}_keypoints.json"
            )))
            .unwrap();
            let j: serde_json::Value = serde_json::from_str(&op).unwrap();
            for p in j["people"].as_array().unwrap() {
                assert_eq!(p["pose_keypoints_2d"].as_array().unwrap().len(), 75);
            }
        }
        // h0 .. h{frames-2}: 135 numbers, 15 blocks with H11 = 1
        let hom = seq.join("features/homography");
        assert_eq!(fs::read_dir(&hom).unwrap().count(), cfg.frames - 1);
        for k in 0..cfg.frames - 1 {
            let v = numbers(&fs::read_to_string(hom.join(format!("h{k}.txt"))).unwrap());
            assert_eq!(v.len(), 135);
            for b in 0..15 {
                assert_eq!(v[9 * b], 1.0);
            }
            if k == 0 {
                // frame 2: 14 identity blocks, then the motion 1 -> 2
                assert_eq!(&v[..9], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
            }
        }
        // the stack of h{k+1} is the stack of h{k} shifted by one block
        let h5 = numbers(&fs::read_to_string(hom.join("h5.txt")).unwrap());
        let h6 = numbers(&fs::read_to_string(hom.join("h6.txt")).unwrap());
        assert_eq!(&h5[9..], &h6[..126]);
    }
    let truth: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.path().join("synth.json")).unwrap()).unwrap();
    let seqs = truth["sequences"].as_array().unwrap();
    assert_eq!(seqs.len(), 4);
    for s in seqs {
        let act: Activity = serde_json::from_value(s["activity"].clone()).unwrap();
        assert_eq!(
            Activity::from_sequence_name(s["name"].as_str().unwrap()),
            Some(act)
        );
        assert!(s["kinect_sensors"][1].is_object());
        assert!(s["wearer"]["height_m"].as_f64().unwrap() >= 1.5);
    }
}

#[test]
fn panoptic_files_follow_the_release_formats() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = small(Capture::Panoptic);
    let summary = generate(dir.path(), &cfg, &|_, _| {}).unwrap();
    let names: Vec<&str> = summary.sequences.iter().map(|s| s.1.as_str()).collect();
    assert_eq!(names, ["1-catch1", "2-convo1", "3-hand1", "4-sports1"]);
    let truth: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(dir.path().join("synth.json")).unwrap()).unwrap();
    let mut wearer_ids = Vec::new();
    let mut wearer_pos = Vec::new();
    for s in truth["sequences"].as_array().unwrap() {
        let name = s["name"].as_str().unwrap();
        let wid = s["panoptic"]["wearer_body_id"].as_i64().unwrap();
        let widx = s["panoptic"]["wearer_list_index"].as_u64().unwrap() as usize;
        wearer_ids.push(wid);
        wearer_pos.push(widx);
        let seq = dir.path().join("cmu").join(name);
        let mut prev_univ = f64::NEG_INFINITY;
        for n in 1..=cfg.frames {
            let j: serde_json::Value = serde_json::from_str(
                &fs::read_to_string(
                    seq.join(format!("synchronized/gt-skeletons/body3DScene_{n}.json")),
                )
                .unwrap(),
            )
            .unwrap();
            assert_eq!(j["fpsType"], "hd_29_97");
            let univ = j["univTime"].as_f64().unwrap();
            assert!(univ > prev_univ, "univTime increases");
            prev_univ = univ;
            let bodies = j["bodies"].as_array().unwrap();
            assert_eq!(bodies.len(), 2);
            assert_eq!(
                bodies[widx]["id"].as_i64().unwrap(),
                wid,
                "stable order within the sequence"
            );
            for b in bodies {
                let v: Vec<f64> = b["joints19"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap())
                    .collect();
                assert_eq!(v.len(), 76);
                for j in 0..19 {
                    let c = v[4 * j + 3];
                    assert!(c == -1.0 || (0.3..=0.9).contains(&c), "confidence {c}");
                }
                // centimetres, y down: the neck is 0.5-1.75 m above the floor (squatting to
                // standing)
                assert!(v[1] < -50.0 && v[1] > -175.0, "neck y {}", v[1]);
                let sw =
                    ((v[12] - v[36]).powi(2) + (v[13] - v[37]).powi(2) + (v[14] - v[38]).powi(2))
                        .sqrt();
                assert!((32.9..=40.1).contains(&sw), "shoulder width {sw} cm");
            }
        }
        let hom = seq.join("features/homography");
        assert_eq!(fs::read_dir(&hom).unwrap().count(), cfg.frames - 1);
        let text = fs::read_to_string(hom.join("h3.txt")).unwrap();
        assert_eq!(text.lines().count(), 3);
        assert!(text.lines().all(|l| l.split_whitespace().count() == 3));
        assert_eq!(numbers(&text)[0], 1.0);
        assert!(fs::read_dir(seq.join("synchronized")).unwrap().all(|e| {
            let n = e.unwrap().file_name();
            n == "frames" || n == "gt-skeletons"
        }));
    }
    assert!(
        wearer_ids.contains(&0) && wearer_ids.contains(&1),
        "{wearer_ids:?}"
    );
    assert!(
        wearer_pos.contains(&0) && wearer_pos.contains(&1),
        "{wearer_pos:?}"
    );
}

#[test]
fn refuses_to_write_over_a_release_it_did_not_write() {
    let dir = tempfile::tempdir().unwrap();
    fs::create_dir_all(dir.path().join("kinect/convo43")).unwrap();
    match generate(dir.path(), &small(Capture::Kinect), &|_, _| {}) {
        Err(SynthError::NotOurs { path }) => assert!(path.ends_with("kinect")),
        other => panic!("expected NotOurs, got {other:?}"),
    }
    assert!(dir.path().join("kinect/convo43").exists());
    let bad = SynthConfig {
        coupling: 1.5,
        ..small(Capture::Kinect)
    };
    assert!(matches!(
        generate(&dir.path().join("x"), &bad, &|_, _| {}),
        Err(SynthError::Config { .. })
    ));
    for (exposure_sd, shutter) in [(0.1, 1.5), (-0.1, 0.5), (f64::NAN, 0.5)] {
        let bad = SynthConfig {
            imaging: you2me_synth::Imaging {
                exposure_sd,
                shutter,
            },
            ..small(Capture::Kinect)
        };
        match generate(&dir.path().join("y"), &bad, &|_, _| {}) {
            Err(SynthError::Config { message, .. }) => assert!(message.contains("imaging")),
            other => panic!("expected a Config error, got {other:?}"),
        }
        assert!(!dir.path().join("y").exists());
    }
    for (pixel_sigma, body_sigma) in [(-1.0, 1.0), (1.0, f64::NAN), (1.0, f64::INFINITY)] {
        let noise = you2me_synth::DetectorNoise {
            pixel_sigma,
            body_sigma,
            ..Default::default()
        };
        let out = dir.path().join("z");
        match you2me_synth::generate_with_noise(&out, &small(Capture::Kinect), &noise, &|_, _| {}) {
            Err(SynthError::Config { message, .. }) => assert!(message.contains("sigmas")),
            other => panic!("expected a Config error, got {other:?}"),
        }
        assert!(!out.exists());
    }
}

/// By default the homography files are what the project's extractor computes from the frames
/// written beside them; they follow the true camera motion, but not exactly (parallax of the
/// room, the people in view, JPEG blocks).
#[test]
fn homographies_are_extracted_from_the_rendered_frames_by_default() {
    use you2me_synth::HomographySource;
    let (x, e) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let cfg = SynthConfig {
        frames: 40,
        ..small(Capture::Kinect)
    };
    assert_eq!(cfg.homography, HomographySource::Extracted);
    generate(x.path(), &cfg, &|_, _| {}).unwrap();
    let exact = SynthConfig {
        homography: HomographySource::Exact,
        ..cfg.clone()
    };
    generate(e.path(), &exact, &|_, _| {}).unwrap();
    let seq = x.path().join("kinect").join("convo43");
    let jpegs: Vec<Vec<u8>> = (1..=40)
        .map(|n| fs::read(seq.join(format!("synchronized/frames/imxx{n}.jpg"))).unwrap())
        .collect();
    let opts = you2me_features::HomographyOptions::default();
    let stacks = you2me_features::stacks_from_jpegs(&jpegs, &opts).unwrap();
    let (mut worst_rel, mut centre_moves) = (0.0f64, Vec::new());
    for t in 2..=40 {
        let name = format!("features/homography/h{}.txt", t - 2);
        let shipped = numbers(&fs::read_to_string(seq.join(&name)).unwrap());
        let truth =
            numbers(&fs::read_to_string(e.path().join("kinect/convo43").join(&name)).unwrap());
        for (a, b) in shipped.iter().zip(&stacks[t - 1]) {
            // written with 5 significant digits
            worst_rel = worst_rel.max((a - b).abs() / b.abs().max(1e-3));
        }
        // where the newest block sends the image centre, extracted against true
        let centre = |h: &[f64]| {
            let m = &h[126..135];
            let w = m[2] * 49.5 + m[5] * 49.5 + m[8];
            (
                (m[0] * 49.5 + m[3] * 49.5 + m[6]) / w,
                (m[1] * 49.5 + m[4] * 49.5 + m[7]) / w,
            )
        };
        let (p, q) = (centre(&shipped), centre(&truth));
        centre_moves.push((p.0 - q.0).hypot(p.1 - q.1));
    }
    assert!(
        worst_rel < 1e-4,
        "shipped files are the extractor's: {worst_rel}"
    );
    centre_moves.sort_by(f64::total_cmp);
    let median = centre_moves[centre_moves.len() / 2];
    let max = centre_moves[centre_moves.len() - 1];
    assert!(
        median < 1.0,
        "the extractor follows the camera: median {median} px"
    );
    assert!(max > 0.05, "and is not the exact homography: max {max} px");
}
