//! The clean protocol against hand-computed errors.

use super::*;
use you2me_core::Pose;

#[test]
fn clean_is_zero_up_to_per_frame_yaw_translation_and_sequence_scale() {
    let bodies = kinect_motion(6);
    let yaws_gt = [-2.0, -0.5, 0.3, 1.8, 3.0, -3.1];
    let yaws_pr = [1.0, 2.9, -1.4, 0.0, -0.2, 2.2];
    for unit in [1.0, 7.3] {
        let gts: Vec<Pose> = bodies
            .iter()
            .zip(yaws_gt)
            .enumerate()
            .map(|(f, (b, a))| scaled(&yaw(b, a, [0.5, 0.5 + f as f64, 0.5]), unit))
            .collect();
        let preds: Vec<Pose> = bodies
            .iter()
            .zip(yaws_pr)
            .enumerate()
            .map(|(f, (b, a))| scaled(&yaw(b, a, [-(f as f64), 2.0, 0.1]), unit))
            .collect();
        let e = run(
            Protocol::Clean,
            gt(Capture::Kinect, "catch40", gts),
            pred(Capture::Kinect, "catch40", preds),
        );
        let s = seq(&e, "kinect", "catch40");
        for (v, what) in [
            (s.upper_cm, "upper"),
            (s.lower_cm, "lower"),
            (s.all_cm, "all"),
        ] {
            assert!(v.abs() < 1e-9, "{what} = {v} at unit {unit}");
        }
        assert!(s.pa_mpjpe_cm.unwrap() < 1e-9);
        assert!(s.mpjpe_cm.unwrap() > 1.0, "MPJPE does not remove the yaw");
        assert_eq!((s.frames, s.excluded), (6, 0));
        // The origin joint is in no average and has no table entry.
        assert!(!e.metrics.captures["kinect"]
            .per_joint
            .contains_key("SpineMid"));
        assert_eq!(e.metrics.captures["kinect"].per_joint.len(), 24);
        assert!(e.table.sequences[0].get(1, k::SPINE_MID).is_none());
    }
}

#[test]
fn clean_hand_computed_errors() {
    // ElbowLeft off by 0.01 (shoulders 0.1 -> 30 cm, so 3 cm) in every frame, same yaw.
    let bodies = kinect_motion(4);
    let d = [0.006, 0.0, 0.008];
    for unit in [1.0, 40.0] {
        let gts: Vec<Pose> = bodies
            .iter()
            .map(|b| scaled(&yaw(b, -1.3, [0.5; 3]), unit))
            .collect();
        let preds: Vec<Pose> = bodies
            .iter()
            .map(|b| {
                scaled(
                    &yaw(&moved(b.clone(), k::ELBOW_LEFT, d), -1.3, [0.5; 3]),
                    unit,
                )
            })
            .collect();
        let e = run(
            Protocol::Clean,
            gt(Capture::Kinect, "patty26", gts),
            pred(Capture::Kinect, "patty26", preds),
        );
        let s = seq(&e, "kinect", "patty26");
        close(
            s.upper_cm,
            3.0 / 15.0,
            "upper (15 upper joints without SpineMid)",
        );
        close(s.lower_cm, 0.0, "lower");
        close(s.all_cm, 3.0 / 24.0, "all (24 joints)");
        close(s.mpjpe_cm.unwrap(), 3.0 / 24.0, "mpjpe");
        // Procrustes minimises the squared errors, so its RMS (and so its mean) error is at
        // most the RMS error without alignment, 3 / sqrt(24); it spreads the single joint's
        // error over the body, so it is not 0.
        let pa = s.pa_mpjpe_cm.unwrap();
        assert!(pa > 0.01 && pa <= 3.0 / 24f64.sqrt() + 1e-12, "{pa}");
        close(
            s.accel_cm.unwrap(),
            0.0,
            "a constant offset has no acceleration",
        );
        close(
            e.metrics.captures["kinect"].per_joint["ElbowLeft"],
            3.0,
            "ElbowLeft",
        );
        close(
            e.table.sequences[0].get(3, k::ELBOW_LEFT).unwrap(),
            3.0,
            "table",
        );
    }

    // A prediction at 1.1 times the GT's size (about SpineMid) is penalised: the prediction
    // is taken to be in the ground truth's units. Joint j is off by 0.1 |c_j| -> * 300 cm.
    let c = canonical_kinect();
    let big: Pose = scaled(&c, 1.1);
    let e = run(
        Protocol::Clean,
        gt(Capture::Kinect, "patty27", vec![c.clone()]),
        pred(Capture::Kinect, "patty27", vec![big]),
    );
    let expected: f64 = (0..25)
        .filter(|&j| j != k::SPINE_MID)
        .map(|j| 0.1 * len3(c[j]) * 300.0)
        .sum::<f64>()
        / 24.0;
    close(
        seq(&e, "kinect", "patty27").all_cm,
        expected,
        "scaled prediction",
    );

    // Acceleration: ElbowLeft offsets 0, 0, 0.01, 0 along x -> second differences 0.01, 0.02.
    let c4 = vec![c.clone(); 4];
    let offs = [0.0, 0.0, 0.01, 0.0];
    let p4: Vec<Pose> = offs
        .iter()
        .map(|&o| moved(c.clone(), k::ELBOW_LEFT, [o, 0.0, 0.0]))
        .collect();
    let e = run(
        Protocol::Clean,
        gt(Capture::Kinect, "patty28", c4),
        pred(Capture::Kinect, "patty28", p4),
    );
    close(
        seq(&e, "kinect", "patty28").accel_cm.unwrap(),
        (0.01 + 0.02) * 300.0 / 48.0,
        "accel",
    );
}

#[test]
fn clean_excludes_invalid_ground_truth_and_charges_missing_predictions() {
    let c = canonical_panoptic();
    let d = [0.0, 2.0, 0.0];
    let gts: Vec<Pose> = (0..4)
        .map(|f| y_down(&yaw(&c, 0.5 * f as f64 - 1.0, [5.0; 3])))
        .collect();
    let mut preds: Vec<Pose> = (0..4)
        .map(|f| {
            y_down(&yaw(
                &moved(c.clone(), pj::L_KNEE, d),
                1.0 - f as f64,
                [0.0; 3],
            ))
        })
        .collect();
    preds[2][pj::R_SHOULDER] = [f64::NAN; 3]; // frame 3 is not predicted
    let mut conf = vec![vec![0.9; 19]; 4];
    conf[1][pj::L_KNEE] = -1.0; // frame 2: lKnee invalid in the GT
    let mut g = gt(Capture::Panoptic, "9-convo6", gts);
    g.confidence = Some(conf);
    // The fallback is the GT body's own person-centric pose, so frame 3 costs nothing here:
    // what is checked is that it is scored, not left out.
    let (fallback, _) =
        you2me_core::frame::to_person_centric(Capture::Panoptic, &ReleasedPose::new(y_down(&c)))
            .unwrap();
    let score = |o: &EvalOptions| {
        evaluate(
            "m",
            std::slice::from_ref(&g),
            &[pred(Capture::Panoptic, "9-convo6", preds.clone())],
            o,
        )
    };
    let mut o = opts(Protocol::Clean);
    o.fallback.insert(Capture::Panoptic, fallback.clone());
    let e = score(&o).unwrap();
    let s = seq(&e, "panoptic", "9-convo6");
    let err = 2.0 * 30.0 / 34.0;
    assert_eq!(s.frames, 4, "a frame without a prediction is still scored");
    assert_eq!(s.excluded, 1, "only the invalid GT joint is left out");
    close(s.coverage.unwrap(), 0.75, "coverage");
    close(s.lower_cm, 2.0 * err / (7.0 + 6.0 + 7.0 + 7.0), "lower");
    close(s.upper_cm, 0.0, "upper");
    close(s.all_cm, 2.0 * err / (4.0 * 19.0 - 1.0), "all");
    close(
        e.metrics.captures["panoptic"].per_joint["lKnee"],
        2.0 * err / 3.0,
        "lKnee over its 3 valid frames",
    );
    close(
        e.metrics.captures["panoptic"]
            .overall
            .as_ref()
            .unwrap()
            .coverage
            .unwrap(),
        0.75,
        "overall coverage",
    );
    let t = &e.table.sequences[0];
    assert!(t.get(2, pj::L_KNEE).is_none());
    close(
        t.get(3, pj::NECK).unwrap(),
        0.0,
        "frame 3 scored as the fallback",
    );
    close(t.get(4, pj::L_KNEE).unwrap(), err, "table");
    // A worse fallback costs: abstaining cannot beat predicting.
    let mut far = fallback.clone();
    far[pj::L_ANKLE][2] += 0.5;
    o.fallback.insert(Capture::Panoptic, far);
    let worse = score(&o).unwrap();
    // 0.5 shoulder widths (15 cm) on one of the 27 lower joint-frames
    assert!(seq(&worse, "panoptic", "9-convo6").lower_cm > s.lower_cm + 0.5);
    // Without a fallback a missing prediction is an error naming the frame.
    let err = score(&opts(Protocol::Clean)).unwrap_err().to_string();
    assert!(err.contains("9-convo6") && err.contains("frame 3"), "{err}");
    // The you2me protocol keeps the script's NaN behaviour, and reports the coverage too.
    let e = score(&opts(Protocol::You2Me)).unwrap();
    let s = seq(&e, "panoptic", "9-convo6");
    assert_eq!(s.excluded, 1, "the NaN frame is skipped in all");
    assert!(s.upper_cm.is_nan(), "a NaN joint poisons its total");
    close(s.coverage.unwrap(), 0.75, "you2me coverage");
    // No valid GT shoulder at all: an error naming the sequence.
    let mut g = gt(Capture::Panoptic, "9-convo6", vec![c.clone()]);
    g.confidence = Some(vec![vec![-1.0; 19]]);
    let err = evaluate(
        "m",
        &[g],
        &[pred(Capture::Panoptic, "9-convo6", vec![c])],
        &opts(Protocol::Clean),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("panoptic/9-convo6") && err.contains("shoulder"),
        "{err}"
    );
}
