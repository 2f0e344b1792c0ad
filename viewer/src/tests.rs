//! The predictions file read back: the `mcap` crate for the records, prost for the Foxglove
//! messages (the crate's own types), and its bytes twice for determinism.

use crate::{PredictionsMcap, SKELETON_TOPIC};
use foxglove::messages::{CompressedImage, SceneUpdate};
use prost::Message;
use std::collections::BTreeMap;
use std::path::Path;
use you2me_core::format::{topics, SequenceMeta, METRES_PER_SHOULDER};
use you2me_core::{Activity, Capture, PersonCentricPose};

/// A message read back: log time, payload, schema name, message encoding.
type Read = (u64, Vec<u8>, String, String);

fn meta(frames: u32) -> SequenceMeta {
    SequenceMeta {
        sequence: "convo43".into(),
        capture: Capture::Kinect,
        activity: Activity::Conversation,
        frames,
        fps: 30.0,
        image_width: 640,
        image_height: 480,
        has_interactee_3d: true,
        has_images: true,
        homography_layout: "test".into(),
        scene_extractor: None,
        scene_dim: None,
        openpose_scale: "pixels".into(),
        wearer: None,
        source_hashes: BTreeMap::new(),
        warnings: Vec::new(),
        tool_version: "test".into(),
        sync: None,
        levelled: None,
    }
}

fn pose(shift: f64) -> PersonCentricPose {
    PersonCentricPose::new(
        (0..25)
            .map(|j| [j as f64 * 0.1 + shift, 0.0, 1.0])
            .collect(),
    )
}

fn write(path: &Path) {
    let mut w = PredictionsMcap::create(path, &meta(3), "stand", &["you2me", "clean"]).unwrap();
    let mut missing_elbow = pose(0.5);
    missing_elbow[5] = [f64::NAN; 3];
    for f in 1..=3 {
        let prediction = if f == 2 {
            missing_elbow.clone()
        } else {
            pose(0.5)
        };
        w.frame(
            f,
            &pose(0.0),
            &prediction,
            Some(&[0xff, 0xd8, 0xff, f as u8]),
        )
        .unwrap();
    }
    for f in 1..=3 {
        w.errors("you2me", f, 1.0, f64::NAN, 2.0).unwrap();
        w.errors("clean", f, 3.0, 4.0, 5.0).unwrap();
    }
    assert!(w.errors("other", 1, 0.0, 0.0, 0.0).is_err());
    w.finish().unwrap();
}

#[test]
fn predictions_file_holds_both_skeletons_the_frames_and_the_errors() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("kinect/convo43.mcap");
    write(&path);
    let bytes = std::fs::read(&path).unwrap();
    let mut by_topic: BTreeMap<String, Vec<Read>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        by_topic.entry(m.channel.topic.clone()).or_default().push((
            m.log_time,
            m.data.to_vec(),
            schema.name.clone(),
            m.channel.message_encoding.clone(),
        ));
    }
    let skeletons = &by_topic[SKELETON_TOPIC];
    assert_eq!(skeletons.len(), 3);
    assert_eq!(
        (skeletons[1].2.as_str(), skeletons[1].3.as_str()),
        ("foxglove.SceneUpdate", "protobuf")
    );
    assert_eq!(skeletons[1].0, 33_333_333);
    let update = SceneUpdate::decode(skeletons[1].1.as_slice()).unwrap();
    let ids: Vec<&str> = update.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["truth", "prediction"]);
    let truth = &update.entities[0];
    assert_eq!(truth.frame_id, "wearer");
    assert_eq!(truth.spheres.len(), 25);
    // 24 bones as a line list: two points each
    assert_eq!(truth.lines[0].points.len(), 48);
    let p = truth.spheres[3].pose.unwrap().position.unwrap();
    assert!(
        (p.x - 0.3 * METRES_PER_SHOULDER).abs() < 1e-12
            && (p.z - METRES_PER_SHOULDER).abs() < 1e-12
    );
    // the prediction's missing elbow: no sphere, none of its bones
    let prediction = &update.entities[1];
    assert_eq!(prediction.spheres.len(), 24);
    assert!(prediction.lines[0].points.len() < 48);
    assert_ne!(truth.lines[0].color, prediction.lines[0].color);

    let images = &by_topic[topics::IMAGE];
    assert_eq!(images[2].2, "foxglove.CompressedImage");
    let image = CompressedImage::decode(images[2].1.as_slice()).unwrap();
    assert_eq!(
        (image.format.as_str(), &image.data[..]),
        ("jpeg", &[0xff, 0xd8, 0xff, 3][..])
    );

    let errors = &by_topic["/error/you2me"];
    assert_eq!(
        (errors[0].2.as_str(), errors[0].3.as_str()),
        ("you2me.FrameError", "json")
    );
    let e: serde_json::Value = serde_json::from_slice(&errors[2].1).unwrap();
    assert_eq!(
        e,
        serde_json::json!({"frame": 3, "upper_cm": 1.0, "lower_cm": null, "all_cm": 2.0})
    );
    assert_eq!(by_topic["/error/clean"].len(), 3);
}

#[test]
fn same_inputs_same_bytes_and_no_file_when_unfinished() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.mcap"), dir.path().join("b.mcap"));
    write(&a);
    write(&b);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let c = dir.path().join("c.mcap");
    let mut w = PredictionsMcap::create(&c, &meta(3), "stand", &["clean"]).unwrap();
    w.frame(1, &pose(0.0), &pose(0.0), None).unwrap();
    drop(w);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
}
