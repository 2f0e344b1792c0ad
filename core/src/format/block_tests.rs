//! Block-wise reading gives what whole reading gives.

use super::*;

/// A Panoptic sequence of `n` frames with interactee poses and scene features.
fn write_sequence(path: &Path, n: u32) -> SequenceMeta {
    write_frames(path, n, &(1..=n).collect::<Vec<u32>>())
}

/// The same, its frames written in the order given.
fn write_frames(path: &Path, n: u32, order: &[u32]) -> SequenceMeta {
    let capture = Capture::Panoptic;
    let j = capture.joint_set().len();
    let mut w = SequenceWriter::create(path, capture, 30.0).unwrap();
    for &f in order {
        let pose = ReleasedPose::new(
            (0..j)
                .map(|k| {
                    [
                        k as f64 + f as f64 * 0.01,
                        -(k as f64),
                        0.5 * k as f64 + 1.0,
                    ]
                })
                .collect(),
        );
        let inter = pose.map_points(|p| [p[0] + 100.0, p[1], p[2]]);
        let conf: Vec<f64> = (0..j)
            .map(|k| {
                if (k + f as usize).is_multiple_of(5) {
                    -1.0
                } else {
                    0.9
                }
            })
            .collect();
        let kp = KeypointsMsg {
            frame: f,
            image_width: 640,
            image_height: 480,
            people: Some(1),
            chosen: Some(0),
            keypoints: vec![f as f64; 75],
        };
        let h = HomographyMsg {
            frame: f,
            source: "shipped".into(),
            values: vec![f as f64 * 0.5; 135],
        };
        let scene = vec![f as f32; 4];
        w.write_frame(&FrameRecord {
            frame: f,
            wearer_released: &pose,
            wearer_confidence: Some(&conf),
            wearer_body_id: Some(1),
            interactee_released: Some(&inter),
            interactee_confidence: None,
            interactee_body_id: Some(2),
            keypoints: &kp,
            homography: &h,
            scene: Some(("test", &scene)),
            jpeg: None,
        })
        .unwrap();
    }
    let meta = SequenceMeta {
        sequence: "11-hand1".into(),
        capture,
        activity: Activity::HandGames,
        frames: n,
        fps: 30.0,
        image_width: 640,
        image_height: 480,
        has_interactee_3d: true,
        has_images: false,
        homography_layout: "test".into(),
        scene_extractor: Some("test".into()),
        scene_dim: Some(4),
        openpose_scale: "pixels".into(),
        wearer: None,
        source_hashes: BTreeMap::new(),
        warnings: Vec::new(),
        tool_version: "test".into(),
        sync: None,
        levelled: None,
    };
    w.finish(&meta).unwrap();
    meta
}

fn bits<C>(p: &[Joints<C>]) -> Vec<u64> {
    p.iter()
        .flat_map(|q| q.iter())
        .flatten()
        .map(|v| v.to_bits())
        .collect()
}

/// Blocks of any size, put together, are the whole sequence, each block knowing where it
/// starts; a stop from the callback ends the walk.
#[test]
fn blocks_put_together_are_the_whole_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.mcap");
    write_sequence(&path, 23);
    let whole = load_sequence(&path).unwrap();
    assert_eq!((whole.frames(), whole.first_frame), (23, 0));
    for block in [1usize, 5, 22, 23, 24, 4096] {
        let mut got: Vec<SequenceData> = Vec::new();
        stream_sequence::<CoreError>(&path, block, |b| {
            got.push(b);
            Ok(())
        })
        .unwrap();
        assert_eq!(got.len(), 23usize.div_ceil(block), "block {block}");
        let mut at = 0;
        for b in &got {
            assert_eq!(b.first_frame, at, "block {block}");
            assert!(b.frames() <= block && b.frames() > 0);
            at += b.frames();
        }
        assert_eq!(at, 23);
        let cat =
            |f: &dyn Fn(&SequenceData) -> Vec<u64>| got.iter().flat_map(f).collect::<Vec<_>>();
        assert_eq!(
            cat(&|b| bits(&b.wearer_released)),
            bits(&whole.wearer_released)
        );
        assert_eq!(cat(&|b| bits(&b.wearer_pc)), bits(&whole.wearer_pc));
        assert_eq!(
            cat(&|b| bits(b.interactee_released.as_ref().unwrap())),
            bits(whole.interactee_released.as_ref().unwrap())
        );
        let conf: Vec<Vec<f64>> = got
            .iter()
            .flat_map(|b| b.wearer_confidence.clone().unwrap())
            .collect();
        assert_eq!(&conf, whole.wearer_confidence.as_ref().unwrap());
        let hom: Vec<Vec<f64>> = got.iter().flat_map(|b| b.homography.clone()).collect();
        assert_eq!(hom, whole.homography);
        let kp: Vec<u32> = got
            .iter()
            .flat_map(|b| b.keypoints.iter().map(|k| k.frame))
            .collect();
        assert_eq!(kp, (1..=23).collect::<Vec<u32>>());
        let sc: Vec<Vec<f32>> = got.iter().flat_map(|b| b.scene.clone().unwrap()).collect();
        assert_eq!(&sc, whole.scene.as_ref().unwrap());
        assert_eq!(got.iter().flat_map(|b| b.body_frames.clone()).count(), 23);
    }
    // the first pass over the released wearer poses sees the same poses, in order
    let mut first: Vec<ReleasedPose> = Vec::new();
    stream_wearer_released::<CoreError>(&path, |i, p, c| {
        assert_eq!(i, first.len());
        assert_eq!(
            c.map(<[f64]>::to_vec),
            Some(whole.wearer_confidence.as_ref().unwrap()[i].clone())
        );
        first.push(p.clone());
        Ok(())
    })
    .unwrap();
    assert_eq!(bits(&first), bits(&whole.wearer_released));
    // the callback's error ends the walk and comes back unchanged
    let mut seen = 0;
    let r = stream_sequence::<CoreError>(&path, 5, |_| {
        seen += 1;
        if seen == 2 {
            Err(CoreError::format(Path::new("x"), "stop"))
        } else {
            Ok(())
        }
    });
    assert!(r.unwrap_err().to_string().contains("stop"));
    assert_eq!(seen, 2);
}

/// A file whose frames are not in order loads whole, but cannot be read in blocks: an
/// error naming the frames, not blocks with holes.
#[test]
fn frames_out_of_order_are_an_error_for_blocks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("o.mcap");
    write_frames(&path, 4, &[1, 3, 2, 4]);
    assert_eq!(load_sequence(&path).unwrap().frames(), 4);
    let e = stream_sequence::<CoreError>(&path, 2, |_| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("frame 2") && e.contains("frame 3") && e.contains("not in frame order"),
        "{e}"
    );
    let e = stream_wearer_released::<CoreError>(&path, |_, _, _| Ok(()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("not in frame order"), "{e}");
}

/// A sequence of no frames is one empty block.
#[test]
fn an_empty_sequence_is_one_empty_block() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("e.mcap");
    write_sequence(&path, 0);
    let mut blocks = Vec::new();
    stream_sequence::<CoreError>(&path, 8, |b| {
        blocks.push(b.frames());
        Ok(())
    })
    .unwrap();
    assert_eq!(blocks, vec![0]);
}
