//! Tests of the frames the numbers live in: Panoptic turned upright (never mirrored) by the
//! `you2me` analogue, and MPJPE / acceleration error in the ground-truth wearer's body frame.

use crate::tests::{
    canonical_kinect, canonical_panoptic, close, gt, kinect_motion, opts, pred, seq, y_down, yaw,
};
use crate::*;
use you2me_core::frame::to_person_centric;
use you2me_core::skeleton::{kinect as k, panoptic as pj};
use you2me_core::Pose;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// (forward x left) . up of a Panoptic body with up = `up`: positive for a real body,
/// negative for its mirror image.
fn handedness(p: &[[f64; 3]], up: [f64; 3]) -> f64 {
    let forward = sub(p[pj::NOSE], p[pj::NECK]);
    let left = sub(p[pj::L_SHOULDER], p[pj::R_SHOULDER]);
    dot(cross(forward, left), up)
}

#[test]
fn panoptic_analogue_turns_a_real_body_upright_without_mirroring_it() {
    let c = canonical_panoptic();
    assert!(
        handedness(&c, [0.0, 1.0, 0.0]) > 0.0,
        "the fixture is a real body (y up)"
    );
    let l = crate::you2me::layout(Capture::Panoptic);
    let mut out = vec![[0.0; 3]; 19];
    let (mut turned, mut checked) = (0, 0);
    for i in 0..72 {
        let a = (i as f64 * 5.0 - 180.0).to_radians();
        let released = y_down(&yaw(&c, a, [30.0, -20.0, 100.0]));
        // The release is y down and right-handed: core's person-centric frame (up = -y) sees
        // the nose in front of the neck and the left shoulder on the left.
        let (pc, _) =
            to_person_centric(Capture::Panoptic, &ReleasedPose::new(released.clone())).unwrap();
        assert!(
            pc[pj::NOSE][0] > pc[pj::NECK][0] + 0.1,
            "nose in front, yaw {a}"
        );
        assert!(
            pc[pj::L_SHOULDER][1] > 0.4 && pc[pj::R_SHOULDER][1] < -0.4,
            "left on the left, yaw {a}"
        );
        crate::you2me::trans_pose(&l, &released, &mut out);
        // Only proper rotations follow the upright turn: the body stays a real body, y up.
        assert!(
            handedness(&out, [0.0, 1.0, 0.0]) > 0.0,
            "mirrored at yaw {a}"
        );
        assert!(
            out[pj::NOSE][1] > out[pj::BODY_CENTER][1],
            "upright at yaw {a}"
        );
        // Where the sign-less acos lands the shoulder line on +z (u.x >= 0), the body faces
        // -x with its left shoulder at +z, and the wrists in front never turn it around.
        let up = |p: [f64; 3]| [p[0], -p[1], -p[2]];
        if up(released[pj::L_SHOULDER])[0] - up(released[pj::R_SHOULDER])[0] >= 0.0 {
            checked += 1;
            assert!(
                out[pj::L_SHOULDER][2] > 10.0 && out[pj::R_SHOULDER][2] < -10.0,
                "left shoulder at +z, yaw {a}"
            );
            assert!(
                out[pj::NOSE][0] < out[pj::NECK][0],
                "nose in front (-x), yaw {a}"
            );
            if out[pj::L_WRIST][0] > 0.0 && out[pj::R_WRIST][0] > 0.0 {
                turned += 1;
            }
        }
    }
    assert!(checked >= 30);
    assert_eq!(
        turned, 0,
        "the hand test turned correctly facing bodies around"
    );
}

#[test]
fn panoptic_near_perfect_prediction_is_not_charged_a_half_turn() {
    // The left wrist well in front, the right one near the frontal plane; the prediction is
    // the truth with the right wrist up to 1 cm off, to and fro across that plane. A
    // mirroring analogue sees both wrists "behind" the mirrored body and turns it around on
    // the frames where the prediction's right wrist is on the same side as the truth's, and
    // not on the others: a half-turn charged to a prediction 1 cm off. Yaws in (0, pi) keep
    // the sign-less acos exact.
    let mut c = canonical_panoptic();
    c[pj::R_WRIST] = [-0.5, 2.0, -14.0];
    let n = 40;
    let a = |f: usize| 0.1 + 2.9 * f as f64 / n as f64;
    let gts: Vec<Pose> = (0..n)
        .map(|f| y_down(&yaw(&c, a(f), [10.0, -90.0, 40.0])))
        .collect();
    let preds: Vec<Pose> = (0..n)
        .map(|f| {
            let mut p = c.clone();
            p[pj::R_WRIST][0] += (1.7 * f as f64).sin();
            y_down(&yaw(&p, a(f), [10.0, -90.0, 40.0]))
        })
        .collect();
    let e = evaluate(
        "m",
        &[gt(Capture::Panoptic, "5-convo2", gts)],
        &[pred(Capture::Panoptic, "5-convo2", preds)],
        &opts(Protocol::You2Me),
    )
    .unwrap();
    let s = seq(&e, "panoptic", "5-convo2");
    let r = 30.0 / 34.0;
    assert!(
        s.upper_cm < r / 12.0 && s.lower_cm < 1e-9,
        "charged a half-turn: {s:?}"
    );
}

/// A person-centric prediction of `released` (the ground truth's own frame and units).
fn person_centric(capture: Capture, released: &[Pose]) -> Vec<Pose> {
    released
        .iter()
        .map(|p| {
            to_person_centric(capture, &ReleasedPose::new(p.clone()))
                .unwrap()
                .0
                .into_points()
        })
        .collect()
}

fn with_frame(mut p: SequencePrediction, frame: PredictionFrame) -> SequencePrediction {
    p.poses = PredictedPoses::from_points(frame, p.poses.into_points());
    p
}

#[test]
fn a_perfect_person_centric_prediction_scores_zero_whichever_way_the_wearer_turns() {
    let n = 48;
    let turn = |f: usize| std::f64::consts::TAU * f as f64 / n as f64 - 3.0;
    let kinect: Vec<Pose> = kinect_motion(n)
        .iter()
        .enumerate()
        .map(|(f, b)| yaw(b, turn(f), [0.5 + 0.01 * f as f64, 0.5, 0.5]))
        .collect();
    let panoptic: Vec<Pose> = (0..n)
        .map(|f| {
            y_down(&yaw(
                &canonical_panoptic(),
                turn(f),
                [3.0 * f as f64, 0.0, -50.0],
            ))
        })
        .collect();
    for (capture, name, released) in [
        (Capture::Kinect, "convo60", kinect),
        (Capture::Panoptic, "6-convo3", panoptic),
    ] {
        let p = with_frame(
            pred(capture, name, person_centric(capture, &released)),
            PredictionFrame::PersonCentric,
        );
        let e = evaluate(
            "m",
            &[gt(capture, name, released)],
            &[p],
            &opts(Protocol::Clean),
        )
        .unwrap();
        let s = seq(&e, capture.name(), name);
        for (v, what) in [
            (s.mpjpe_cm, "mpjpe"),
            (s.accel_cm, "accel"),
            (s.pa_mpjpe_cm, "pa-mpjpe"),
            (Some(s.all_cm), "all"),
        ] {
            let v = v.unwrap();
            assert!(v.abs() < 1e-6, "{capture} {what}: {v}");
        }
        assert_eq!(s.coverage, Some(1.0));
    }
}

#[test]
fn a_torso_turned_30_degrees_costs_mpjpe_but_not_the_aligned_errors() {
    let c = canonical_kinect();
    let a = 30f64.to_radians();
    let root = c[k::SPINE_MID];
    let k_scale = 30.0 / 0.1;
    // Hand-computed: a joint at horizontal distance rho from the vertical through the root
    // moves by 2 rho sin(15 deg); MPJPE averages the 24 joints other than the root.
    let expected: f64 = (0..25)
        .filter(|&j| j != k::SPINE_MID)
        .map(|j| {
            let d = sub(c[j], root);
            2.0 * (d[0] * d[0] + d[2] * d[2]).sqrt() * (a / 2.0).sin()
        })
        .sum::<f64>()
        / 24.0
        * k_scale;
    let heading = 1.1;
    let place = |p: &[[f64; 3]]| yaw(p, heading, [0.5, 0.5, 0.5]);
    let gts: Vec<Pose> = vec![place(&c); 3];
    // In capture coordinates: the GT turned by 30 degrees about the vertical through its root.
    let relative: Pose = c.iter().map(|p| sub(*p, root)).collect();
    let capture_pred = pred(
        Capture::Kinect,
        "catch41",
        vec![place(&yaw(&relative, a, root)); 3],
    );
    // The same prediction in the person-centric frame: a turn about up, in (forward, left, up)
    // coordinates (its sense does not change the distances).
    let (s, co) = a.sin_cos();
    let turned_pc: Pose = person_centric(Capture::Kinect, &gts[..1])[0]
        .iter()
        .map(|q| [co * q[0] - s * q[1], s * q[0] + co * q[1], q[2]])
        .collect();
    let pc_pred = with_frame(
        pred(Capture::Kinect, "catch41", vec![turned_pc; 3]),
        PredictionFrame::PersonCentric,
    );
    for p in [capture_pred, pc_pred] {
        let frame = p.poses.frame();
        let e = evaluate(
            "m",
            &[gt(Capture::Kinect, "catch41", gts.clone())],
            &[p],
            &opts(Protocol::Clean),
        )
        .unwrap();
        let s = seq(&e, "kinect", "catch41");
        let mpjpe = s.mpjpe_cm.unwrap();
        assert!(
            (mpjpe - expected).abs() < 1e-9,
            "{frame:?}: mpjpe {mpjpe}, hand-computed {expected}"
        );
        assert!(expected > 3.0);
        close(s.all_cm, 0.0, "the aligned error forgives the turn");
        assert!(s.pa_mpjpe_cm.unwrap() < 1e-9);
        close(
            s.accel_cm.unwrap(),
            0.0,
            "a constant turn has no acceleration",
        );
    }
}

#[test]
fn acceleration_is_measured_in_the_wearers_frame() {
    // A capture-frame prediction that copies the GT's joints but not its spin: in capture axes
    // both bodies spin alike up to a constant offset; in the GT's body frame the prediction
    // is still and the GT's articulation is not, or the reverse. Here the GT spins rigidly, so
    // in its own frame it is still: a still prediction in the person-centric frame has no
    // acceleration error, however fast the wearer turns.
    let c = canonical_kinect();
    let n = 20;
    let gts: Vec<Pose> = (0..n)
        .map(|f| yaw(&c, 0.3 * (f * f) as f64 / 10.0, [0.5, 0.5, 0.5]))
        .collect();
    let pc = vec![person_centric(Capture::Kinect, &gts[..1])[0].clone(); n];
    let p = with_frame(
        pred(Capture::Kinect, "patty30", pc),
        PredictionFrame::PersonCentric,
    );
    let e = evaluate(
        "m",
        &[gt(Capture::Kinect, "patty30", gts)],
        &[p],
        &opts(Protocol::Clean),
    )
    .unwrap();
    let s = seq(&e, "kinect", "patty30");
    assert!(
        s.accel_cm.unwrap() < 1e-9 && s.mpjpe_cm.unwrap() < 1e-9,
        "{s:?}"
    );
}
