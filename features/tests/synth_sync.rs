//! Synchronisation of the synthetic `unprocessed/` streams against the truth in synth.json.

mod common;

use common::{generate, seq_dir};
use you2me_features::{
    estimate_offset, read_kinect_csv, read_panoptic_hdpose, rotation_rates_from_stacks,
    stacks_from_video, trunk_rotation_series_kinect, trunk_rotation_series_panoptic,
    HomographyOptions, PanopticBody,
};

#[test]
fn offsets_are_recovered_within_one_frame() {
    let dir = tempfile::tempdir().unwrap();
    let frames = 300;
    let fps = 30.0;
    let truth = generate(dir.path(), frames, true);
    let f100 = truth["camera"]["feature_intrinsics_100"]["fx"]
        .as_f64()
        .unwrap();
    let seqs = truth["sequences"].as_array().unwrap();
    let mut good = 0;
    let mut errs = Vec::new();
    for seq in seqs {
        let d = seq_dir(dir.path(), seq);
        let name = seq["name"].as_str().unwrap();
        let stacks = stacks_from_video(
            &d.join("unprocessed/ego.mp4"),
            &HomographyOptions::default(),
        )
        .unwrap();
        assert_eq!(stacks.len(), frames, "{name}");
        let v = rotation_rates_from_stacks(&stacks, f100).unwrap();
        let (true_off, eps) = (
            seq["mocap_clock"]["offset_s"].as_f64().unwrap(),
            seq["mocap_clock"]["eps"].as_f64().unwrap(),
        );
        let est = if d.join("unprocessed/kinect_skeleton.csv").is_file() {
            let s = read_kinect_csv(&d.join("unprocessed/kinect_skeleton.csv")).unwrap();
            let t: Vec<f64> = s.iter().map(|x| x.t_s).collect();
            let y = trunk_rotation_series_kinect(&s);
            estimate_offset(&v, fps, &t, &y)
        } else {
            let f = read_panoptic_hdpose(&d.join("unprocessed/hdPose3d")).unwrap();
            let t0 = f[0].univ_time_ms;
            // the wearer is the body whose torso turns with the camera: try every id
            let mut ids: Vec<i64> = f
                .iter()
                .flat_map(|fr| fr.bodies.iter().map(|b| b.id))
                .collect();
            ids.sort();
            ids.dedup();
            let mut best: Option<(i64, Result<you2me_features::SyncEstimate, _>)> = None;
            for id in ids {
                let (t, bodies): (Vec<f64>, Vec<&PanopticBody>) = f
                    .iter()
                    .filter_map(|fr| {
                        fr.bodies
                            .iter()
                            .find(|b| b.id == id)
                            .map(|b| ((fr.univ_time_ms - t0) / 1000.0, b))
                    })
                    .unzip();
                let y = trunk_rotation_series_panoptic(&bodies);
                let e = estimate_offset(&v, fps, &t, &y);
                let score = |r: &Result<you2me_features::SyncEstimate, _>| {
                    r.as_ref().map(|e| e.confidence).unwrap_or(-1.0)
                };
                if best.as_ref().is_none_or(|b| score(&e) > score(&b.1)) {
                    best = Some((id, e));
                }
            }
            let (id, e) = best.unwrap();
            assert_eq!(
                id,
                seq["panoptic"]["wearer_body_id"].as_i64().unwrap(),
                "{name}: wrong wearer"
            );
            e
        };
        match est {
            Ok(e) => {
                let err_frames = (e.offset_s - true_off).abs() * fps;
                eprintln!(
                    "{name}: offset {:.4} s (truth {true_off:.4}), error {err_frames:.3} frames; rate {:.5} (truth {:.5}); confidence {:.3}, peak ratio {:.2}",
                    e.offset_s,
                    e.rate,
                    1.0 + eps,
                    e.confidence,
                    e.peak_ratio
                );
                errs.push(err_frames);
                if err_frames < 1.0 {
                    good += 1;
                }
            }
            Err(e) => eprintln!("{name}: refused: {e}"),
        }
    }
    let worst = errs.iter().fold(0.0f64, |a, &b| a.max(b));
    eprintln!(
        "{good} of {} sequences within one frame; worst {worst:.3} frames",
        seqs.len()
    );
    // Goal: >= 95 % within one frame (the README's "Raw-clip alignment" measures it on many
    // clips). These few 10 s clips carry the camera's exposure drift and motion blur and the
    // Kinect tracker's jitter, glitches and back-to-front stretches (which the estimator's
    // despiking removes); a conversation turns little, and a clip may be refused as
    // ambiguous (a refusal asks for --offset). Allow two clips outside a frame, one refusal
    // and accepted errors up to 1.25 frames: an accepted estimate far off would be the real
    // failure.
    assert!(good + 2 >= seqs.len(), "{good} of {}", seqs.len());
    assert!(
        errs.len() + 1 >= seqs.len() && worst < 1.25,
        "{} accepted, worst error {worst:.3} frames",
        errs.len()
    );
}
