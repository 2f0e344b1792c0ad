//! Tests of the protocols against vectors built by hand from the step lists of
//! official-protocol.md, of the statistics, and of the outputs.
//!
//! Expected numbers below are derived on paper: a pose built in the protocol's output frame
//! and moved by a yaw `phi` and a translation comes back from `trans_pose` as itself when
//! `phi >= 0`, and turned by `2 phi` when `phi < 0` (sign-less acos); a turn by `b` moves a
//! joint at horizontal distance `rho` from the centre by the chord `2 |sin(b/2)| rho`.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use you2me_core::skeleton::{kinect as k, panoptic as pj};
use you2me_core::Pose;

mod clean;
mod outputs;
mod statistics;

pub(crate) const TOL: f64 = 1e-9;

pub(crate) fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= TOL,
        "{what}: got {a}, expected {b} (diff {})",
        a - b
    );
}

/// A Kinect pose already in `trans_pose`'s output frame: SpineMid at the origin, y up,
/// ShoulderLeft - ShoulderRight = +0.1 z, hand tips in front at -x. Shoulder width 0.1.
pub(crate) fn canonical_kinect() -> Pose {
    let mut p = vec![[0.0; 3]; 25];
    p[k::SPINE_BASE] = [0.005, -0.1, 0.002];
    p[k::SPINE_MID] = [0.0, 0.0, 0.0];
    p[k::NECK] = [0.01, 0.27, 0.0];
    p[k::HEAD] = [0.015, 0.33, 0.003];
    p[k::SHOULDER_LEFT] = [0.01, 0.2, 0.05];
    p[k::ELBOW_LEFT] = [-0.05, 0.1, 0.12];
    p[k::WRIST_LEFT] = [-0.15, 0.08, 0.12];
    p[k::HAND_LEFT] = [-0.22, 0.09, 0.11];
    p[k::SHOULDER_RIGHT] = [0.01, 0.2, -0.05];
    p[k::ELBOW_RIGHT] = [-0.04, 0.1, -0.13];
    p[k::WRIST_RIGHT] = [-0.14, 0.1, -0.12];
    p[k::HAND_RIGHT] = [-0.2, 0.11, -0.11];
    p[k::HIP_LEFT] = [0.0, -0.12, 0.05];
    p[k::KNEE_LEFT] = [-0.03, -0.35, 0.06];
    p[k::ANKLE_LEFT] = [0.01, -0.6, 0.06];
    p[k::FOOT_LEFT] = [-0.06, -0.63, 0.07];
    p[k::HIP_RIGHT] = [0.0, -0.12, -0.05];
    p[k::KNEE_RIGHT] = [-0.02, -0.36, -0.06];
    p[k::ANKLE_RIGHT] = [0.0, -0.6, -0.065];
    p[k::FOOT_RIGHT] = [-0.07, -0.62, -0.07];
    p[k::SPINE_SHOULDER] = [0.008, 0.22, 0.0];
    p[k::HAND_TIP_LEFT] = [-0.3, 0.1, 0.1];
    p[k::THUMB_LEFT] = [-0.26, 0.12, 0.08];
    p[k::HAND_TIP_RIGHT] = [-0.3, 0.12, -0.1];
    p[k::THUMB_RIGHT] = [-0.25, 0.13, -0.085];
    p
}

/// The same body facing +x: both hand tips at x > 0, so `trans_pose` flips it.
fn facing_wrong_kinect() -> Pose {
    let mut p = canonical_kinect();
    p[k::HAND_TIP_LEFT] = [0.3, 0.1, 0.1];
    p[k::HAND_TIP_RIGHT] = [0.3, 0.12, -0.1];
    p
}

/// Rotation about +y with the rows of trans_pose.m, then a translation.
pub(crate) fn yaw(pose: &[[f64; 3]], a: f64, t: [f64; 3]) -> Pose {
    pose.iter()
        .map(|p| {
            [
                a.cos() * p[0] + a.sin() * p[2] + t[0],
                p[1] + t[1],
                -a.sin() * p[0] + a.cos() * p[2] + t[2],
            ]
        })
        .collect()
}

fn scaled(pose: &[[f64; 3]], s: f64) -> Pose {
    pose.iter()
        .map(|p| [p[0] * s, p[1] * s, p[2] * s])
        .collect()
}

pub(crate) fn moved(mut pose: Pose, joint: usize, d: [f64; 3]) -> Pose {
    for c in 0..3 {
        pose[joint][c] += d[c];
    }
    pose
}

fn len3(d: [f64; 3]) -> f64 {
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

/// Horizontal distance from the y axis.
fn rho(p: [f64; 3]) -> f64 {
    (p[0] * p[0] + p[2] * p[2]).sqrt()
}

pub(crate) fn gt(capture: Capture, name: &str, released: Vec<Pose>) -> GroundTruth {
    GroundTruth {
        sequence: name.to_string(),
        capture,
        activity: Activity::from_sequence_name(name).unwrap(),
        released: released.into_iter().map(ReleasedPose::new).collect(),
        confidence: None,
    }
}

pub(crate) fn pred(capture: Capture, name: &str, poses: Vec<Pose>) -> SequencePrediction {
    SequencePrediction {
        sequence: name.to_string(),
        capture,
        poses: PredictedPoses::from_points(PredictionFrame::Capture, poses),
    }
}

pub(crate) fn opts(protocol: Protocol) -> EvalOptions {
    EvalOptions {
        protocol,
        bootstrap_resamples: 200,
        seed: 7,
        split_name: "test".into(),
        fallback: Default::default(),
    }
}

fn run(protocol: Protocol, g: GroundTruth, p: SequencePrediction) -> Evaluation {
    evaluate("m", &[g], &[p], &opts(protocol)).unwrap()
}

pub(crate) fn seq<'a>(e: &'a Evaluation, capture: &str, name: &str) -> &'a GroupMetrics {
    &e.metrics.captures[capture].per_sequence[name]
}

// ---------------------------------------------------------------- you2me, Kinect

#[test]
fn you2me_positive_yaw_displaced_joints_and_scale_from_last_prediction() {
    let c = canonical_kinect();
    let d1 = [0.01, -0.02, 0.005];
    let d2 = [0.0, 0.03, 0.0];
    // Last predicted frame: ShoulderLeft 0.02 further along +z -> width 0.12, r = 250.
    let wide = moved(c.clone(), k::SHOULDER_LEFT, [0.0, 0.0, 0.02]);
    let gts = vec![
        yaw(&c, 0.3, [0.5, 0.5, 0.5]),
        yaw(&c, 1.2, [0.1, -0.2, 0.3]),
        yaw(&c, 2.5, [-1.0, 0.0, 2.0]),
    ];
    let preds = vec![
        yaw(&moved(c.clone(), k::ELBOW_LEFT, d1), 0.1, [0.4, 0.5, 0.6]),
        yaw(&moved(c.clone(), k::KNEE_RIGHT, d2), 0.7, [0.0, 0.0, 0.0]),
        yaw(&wide, 3.0, [2.0, 1.0, -1.0]),
    ];
    let e = run(
        Protocol::You2Me,
        gt(Capture::Kinect, "convo43", gts),
        pred(Capture::Kinect, "convo43", preds),
    );
    let s = seq(&e, "kinect", "convo43");
    let r = 30.0 / 0.12;
    let (e1, e2, e3) = (len3(d1), len3(d2), 0.02);
    close(s.all_cm, (e1 + e2 + e3) / 3.0 * r / 25.0, "all");
    close(s.upper_cm, (e1 + e3) * r / 15.0 / 3.0, "upper");
    close(s.lower_cm, e2 * r / 9.0 / 3.0, "lower");
    assert_eq!((s.frames, s.excluded), (3, 0));
    let pj = &e.metrics.captures["kinect"].per_joint;
    close(pj["ElbowLeft"], e1 * r / 3.0, "per joint ElbowLeft");
    close(pj["ShoulderLeft"], e3 * r / 3.0, "per joint ShoulderLeft");
    close(pj["SpineMid"], 0.0, "SpineMid");
    let t = &e.table.sequences[0];
    close(t.get(1, k::ELBOW_LEFT).unwrap(), e1 * r, "table frame 1");
    close(t.get(2, k::KNEE_RIGHT).unwrap(), e2 * r, "table frame 2");
    close(t.get(3, k::HEAD).unwrap(), 0.0, "table frame 3");
    // A group of one sequence has the sequence's numbers.
    let o = e.metrics.captures["kinect"].overall.as_ref().unwrap();
    close(o.all_cm, s.all_cm, "overall");
    assert!(o.all_ci.is_none(), "no interval from a single sequence");
}

#[test]
fn you2me_signless_acos_turns_negative_yaw_by_twice_its_angle() {
    let c = canonical_kinect();
    // GT at yaw -0.4 comes back turned by -0.8; the prediction at +0.5 comes back as itself.
    let g = gt(
        Capture::Kinect,
        "patty31",
        vec![yaw(&c, -0.4, [0.5, 0.5, 0.5])],
    );
    let p = pred(
        Capture::Kinect,
        "patty31",
        vec![yaw(&c, 0.5, [0.2, 0.4, 0.1])],
    );
    let e = run(Protocol::You2Me, g.clone(), p.clone());
    let s = seq(&e, "kinect", "patty31");
    let chord: Vec<f64> = c.iter().map(|q| 2.0 * (0.4f64).sin() * rho(*q)).collect();
    let r = 300.0;
    close(s.all_cm, chord.iter().sum::<f64>() * r / 25.0, "all");
    close(
        s.upper_cm,
        k::UPPER.iter().map(|&j| chord[j]).sum::<f64>() * r / 15.0,
        "upper",
    );
    close(
        s.lower_cm,
        k::LOWER.iter().map(|&j| chord[j]).sum::<f64>() * r / 9.0,
        "lower",
    );
    // A signed yaw (the clean protocol) sees two copies of the same pose.
    let clean = run(Protocol::Clean, g, p);
    assert!(seq(&clean, "kinect", "patty31").all_cm < 1e-9);
    assert!(s.all_cm > 1.0, "the quirk is visible: {} cm", s.all_cm);

    // Both at the same negative yaw: both turned by the same 2 phi, so no error.
    let g = gt(Capture::Kinect, "patty32", vec![yaw(&c, -1.0, [0.0; 3])]);
    let p = pred(
        Capture::Kinect,
        "patty32",
        vec![yaw(&c, -1.0, [1.0, 2.0, 3.0])],
    );
    assert!(seq(&run(Protocol::You2Me, g, p), "kinect", "patty32").all_cm < 1e-9);
}

#[test]
#[allow(clippy::approx_constant)] // the script's literal, on purpose
fn you2me_hand_tip_flip_uses_3_14159() {
    let h = facing_wrong_kinect();
    let a = 3.14159f64;
    // GT: both tips at x > 0 -> turned by 3.14159. Prediction: the same body with its tips
    // behind (x < 0) -> not turned.
    let mut behind = h.clone();
    behind[k::HAND_TIP_LEFT] = [-0.3, 0.1, 0.1];
    behind[k::HAND_TIP_RIGHT] = [-0.3, 0.12, -0.1];
    let g = gt(
        Capture::Kinect,
        "catch36",
        vec![yaw(&h, 0.8, [0.5, 0.5, 0.5])],
    );
    let p = pred(
        Capture::Kinect,
        "catch36",
        vec![yaw(&behind, 0.2, [0.0; 3])],
    );
    let s = seq(&run(Protocol::You2Me, g, p), "kinect", "catch36").clone();
    // By hand: the GT joint (x, y, z) goes to (cos a x + sin a z, y, -sin a x + cos a z).
    let turned = |q: [f64; 3]| {
        [
            a.cos() * q[0] + a.sin() * q[2],
            q[1],
            -a.sin() * q[0] + a.cos() * q[2],
        ]
    };
    let d: Vec<f64> = (0..25)
        .map(|j| len3(crate::geometry::sub(turned(h[j]), behind[j])))
        .collect();
    close(s.all_cm, d.iter().sum::<f64>() * 300.0 / 25.0, "all");
    close(
        d[k::HEAD],
        2.0 * (a / 2.0).sin() * rho(h[k::HEAD]),
        "chord check of the hand formula",
    );

    // Only one tip in front: no flip.
    let mut one = h.clone();
    one[k::HAND_TIP_RIGHT] = [-0.3, 0.12, -0.1];
    let g = gt(Capture::Kinect, "catch37", vec![one.clone()]);
    let p = pred(
        Capture::Kinect,
        "catch37",
        vec![yaw(&one, 1.0, [0.3, 0.0, 0.0])],
    );
    assert!(seq(&run(Protocol::You2Me, g, p), "kinect", "catch37").all_cm < 1e-9);

    // The literal 3.14159 is visible: the prediction is the GT turned by exactly pi (reached
    // through the sign-less acos at yaw -pi/2, where no flip happens), so the only error is
    // the chord of pi - 3.14159.
    let pi = std::f64::consts::PI;
    let g = gt(Capture::Kinect, "catch39", vec![h.clone()]);
    let p = pred(
        Capture::Kinect,
        "catch39",
        vec![yaw(&h, -pi / 2.0, [0.1, 0.2, 0.3])],
    );
    let s = seq(&run(Protocol::You2Me, g, p), "kinect", "catch39").clone();
    let expected: f64 = h
        .iter()
        .map(|q| 2.0 * ((pi - a) / 2.0).sin() * rho(*q))
        .sum::<f64>()
        * 300.0
        / 25.0;
    assert!(expected > 1e-5);
    close(s.all_cm, expected, "all with pi vs 3.14159");
}

#[test]
fn you2me_nan_joint_poisons_its_total_and_skips_the_frame_in_all() {
    let c = canonical_kinect();
    let gts = vec![
        yaw(&c, 0.2, [0.5; 3]),
        yaw(&c, 0.4, [0.5; 3]),
        yaw(&c, 0.6, [0.5; 3]),
    ];
    let mut p2 = moved(c.clone(), k::KNEE_RIGHT, [0.04, 0.0, 0.0]);
    p2[k::ELBOW_LEFT] = [f64::NAN; 3];
    let preds = vec![
        moved(c.clone(), k::KNEE_RIGHT, [0.0, 0.03, 0.0]),
        p2,
        c.clone(),
    ];
    let e = run(
        Protocol::You2Me,
        gt(Capture::Kinect, "sport56", gts),
        pred(Capture::Kinect, "sport56", preds),
    );
    let s = seq(&e, "kinect", "sport56");
    let r = 300.0;
    assert!(s.upper_cm.is_nan(), "ElbowLeft's NaN total poisons upper");
    // Per-joint totals include frame 2 (KneeRight 0.04), the frame sums do not.
    close(s.lower_cm, (0.03 + 0.04) * r / 9.0 / 3.0, "lower");
    close(
        s.all_cm,
        0.03 / 2.0 * r / 25.0,
        "all over the 2 non-NaN frames",
    );
    assert_eq!((s.frames, s.excluded), (3, 1));
    let pj = &e.metrics.captures["kinect"].per_joint;
    assert!(pj["ElbowLeft"].is_nan());
    close(pj["KneeRight"], 0.07 * r / 3.0, "KneeRight");
    assert!(e.table.sequences[0].get(2, k::ELBOW_LEFT).is_none());
    // NaN survives metrics.json (written as null, read back as NaN).
    let dir = tempfile::tempdir().unwrap();
    e.write(dir.path()).unwrap();
    let back = load_metrics(dir.path().join("metrics.json")).unwrap();
    let b = &back.captures["kinect"].per_sequence["sport56"];
    assert!(b.upper_cm.is_nan() && back.captures["kinect"].per_joint["ElbowLeft"].is_nan());
    close(b.lower_cm, s.lower_cm, "lower after reading back");
}

#[test]
fn you2me_scale_comes_from_the_last_predicted_frame_raw() {
    let c = canonical_kinect();
    let d = [0.0, 0.0, 0.01];
    // The prediction's first frame is twice as big; only the last frame's width (0.1 * 1.5)
    // matters, the GT's does not.
    let gts = vec![scaled(&c, 3.0), c.clone()];
    let preds = vec![scaled(&c, 2.0), scaled(&moved(c.clone(), k::HEAD, d), 1.5)];
    let e = run(
        Protocol::You2Me,
        gt(Capture::Kinect, "convo46", gts),
        pred(Capture::Kinect, "convo46", preds),
    );
    let s = seq(&e, "kinect", "convo46");
    let r = 30.0 / 0.15;
    // Frame 1: GT 3c vs prediction 2c, both centred on SpineMid: joint j differs by |c_j|.
    // Frame 2: GT c vs 1.5 (c + d): differs by |0.5 c_j + 1.5 d| (d only at Head).
    let f1: Vec<f64> = c.iter().map(|q| len3(*q)).collect();
    let f2: Vec<f64> = (0..25)
        .map(|j| {
            let extra = if j == k::HEAD { d } else { [0.0; 3] };
            len3([
                0.5 * c[j][0] + 1.5 * extra[0],
                0.5 * c[j][1] + 1.5 * extra[1],
                0.5 * c[j][2] + 1.5 * extra[2],
            ])
        })
        .collect();
    close(
        s.all_cm,
        (f1.iter().sum::<f64>() + f2.iter().sum::<f64>()) / 2.0 * r / 25.0,
        "all",
    );
    close(
        s.upper_cm,
        k::UPPER.iter().map(|&j| f1[j] + f2[j]).sum::<f64>() * r / 15.0 / 2.0,
        "upper",
    );

    // Last predicted shoulders missing: an error naming the sequence and frame.
    let mut bad = c.clone();
    bad[k::SHOULDER_LEFT] = [f64::NAN; 3];
    let err = evaluate(
        "m",
        &[gt(Capture::Kinect, "convo47", vec![c.clone(), c.clone()])],
        &[pred(Capture::Kinect, "convo47", vec![c.clone(), bad])],
        &opts(Protocol::You2Me),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("kinect/convo47") && err.contains("frame 2"),
        "{err}"
    );
}

// ---------------------------------------------------------------- you2me, Panoptic

/// A Panoptic pose in the analogue's output frame (cm, y up): mid Neck/BodyCenter at the
/// origin, lShoulder - rShoulder = +34 z, wrists in front at -x.
pub(crate) fn canonical_panoptic() -> Pose {
    let mut p = vec![[0.0; 3]; 19];
    p[pj::NECK] = [1.0, 25.0, 0.0];
    p[pj::BODY_CENTER] = [-1.0, -25.0, 0.0];
    p[pj::NOSE] = [-8.0, 35.0, 0.5];
    p[pj::L_SHOULDER] = [2.0, 20.0, 17.0];
    p[pj::R_SHOULDER] = [2.0, 20.0, -17.0];
    p[pj::L_ELBOW] = [-5.0, -5.0, 22.0];
    p[pj::R_ELBOW] = [-4.0, -4.0, -23.0];
    p[pj::L_WRIST] = [-30.0, 0.0, 15.0];
    p[pj::R_WRIST] = [-28.0, 2.0, -14.0];
    p[pj::L_HIP] = [0.0, -30.0, 10.0];
    p[pj::R_HIP] = [0.0, -30.0, -10.0];
    p[pj::L_KNEE] = [-3.0, -70.0, 11.0];
    p[pj::R_KNEE] = [-2.0, -71.0, -11.0];
    p[pj::L_ANKLE] = [1.0, -110.0, 12.0];
    p[pj::R_ANKLE] = [0.0, -110.0, -12.0];
    p[pj::L_EYE] = [-9.0, 38.0, 3.0];
    p[pj::L_EAR] = [-4.0, 37.0, 7.0];
    p[pj::R_EYE] = [-9.0, 38.0, -3.0];
    p[pj::R_EAR] = [-4.0, 37.0, -7.0];
    p
}

/// y up -> the release's y down, by half a turn about x (Panoptic is right-handed: negating
/// y alone would mirror the body).
pub(crate) fn y_down(pose: &[[f64; 3]]) -> Pose {
    pose.iter().map(|p| [p[0], -p[1], -p[2]]).collect()
}

#[test]
fn you2me_panoptic_analogue_turns_upright_and_divides_by_joint_counts() {
    let c = canonical_panoptic();
    let d = [3.0, -4.0, 0.0];
    let gts = vec![
        y_down(&yaw(&c, 0.4, [100.0, -150.0, 30.0])),
        y_down(&yaw(&c, 2.0, [0.0; 3])),
    ];
    let preds = vec![
        y_down(&yaw(&moved(c.clone(), pj::L_KNEE, d), 1.0, [10.0; 3])),
        y_down(&yaw(
            &moved(c.clone(), pj::L_KNEE, d),
            0.2,
            [-5.0, 0.0, 9.0],
        )),
    ];
    let e = run(
        Protocol::You2Me,
        gt(Capture::Panoptic, "3-catch3", gts),
        pred(Capture::Panoptic, "3-catch3", preds),
    );
    let s = seq(&e, "panoptic", "3-catch3");
    let r = 30.0 / 34.0;
    close(s.all_cm, 5.0 * r / 19.0, "all");
    close(s.lower_cm, 5.0 * r / 7.0, "lower");
    close(s.upper_cm, 0.0, "upper");
    close(
        e.metrics.captures["panoptic"].per_joint["lKnee"],
        5.0 * r,
        "lKnee",
    );
    assert_eq!(e.metrics.captures["panoptic"].per_joint.len(), 19);
    assert_eq!(e.metrics.captures["kinect"], CaptureMetrics::default());
    // The wrists stand in for the hand tips: both in front -> the GT is flipped.
    let mut front = c.clone();
    front[pj::L_WRIST][0] = 30.0;
    front[pj::R_WRIST][0] = 28.0;
    let g = gt(Capture::Panoptic, "7-convo4", vec![y_down(&front)]);
    let p = pred(Capture::Panoptic, "7-convo4", vec![y_down(&c)]);
    let s = seq(&run(Protocol::You2Me, g, p), "panoptic", "7-convo4").clone();
    assert!(
        s.upper_cm > 1.0,
        "the GT was flipped by its wrists: {}",
        s.upper_cm
    );
}

// ---------------------------------------------------------------- clean

/// A few different Kinect bodies: the canonical one with per-frame joint offsets.
pub(crate) fn kinect_motion(n: usize) -> Vec<Pose> {
    (0..n)
        .map(|f| {
            let t = f as f64;
            let mut p = canonical_kinect();
            for (j, q) in p.iter_mut().enumerate() {
                if j != k::SHOULDER_LEFT && j != k::SHOULDER_RIGHT && j != k::SPINE_MID {
                    q[0] += 0.01 * (0.7 * t + j as f64).sin();
                    q[1] += 0.01 * (0.3 * t + 2.0 * j as f64).cos();
                    q[2] += 0.01 * (0.5 * t - j as f64).sin();
                }
            }
            p
        })
        .collect()
}
