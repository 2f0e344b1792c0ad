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
        released,
        confidence: None,
    }
}

pub(crate) fn pred(capture: Capture, name: &str, poses: Vec<Pose>) -> SequencePrediction {
    SequencePrediction {
        sequence: name.to_string(),
        capture,
        frame: PredictionFrame::Capture,
        poses,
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
        you2me_core::frame::to_person_centric(Capture::Panoptic, &y_down(&c)).unwrap();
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

// ---------------------------------------------------------------- inputs and groups

#[test]
fn bad_inputs_are_errors_naming_the_sequence() {
    let c = canonical_kinect();
    let o = opts(Protocol::You2Me);
    let g = || gt(Capture::Kinect, "convo53", vec![c.clone(), c.clone()]);
    let cases: Vec<(Vec<GroundTruth>, Vec<SequencePrediction>, &str)> = vec![
        (vec![], vec![], "no sequences"),
        (vec![g()], vec![], "kinect/convo53: no prediction"),
        (
            vec![g()],
            vec![pred(Capture::Kinect, "convo53", vec![c.clone()])],
            "1 frames",
        ),
        (
            vec![g()],
            vec![pred(Capture::Panoptic, "convo53", vec![c.clone(); 2])],
            "panoptic/convo53",
        ),
        (vec![g(), g()], vec![], "twice"),
        (
            vec![g()],
            vec![
                pred(Capture::Kinect, "convo53", vec![c.clone(); 2]),
                pred(Capture::Kinect, "convo53", vec![c.clone(); 2]),
            ],
            "predicted twice",
        ),
        (
            vec![g()],
            vec![pred(
                Capture::Kinect,
                "convo53",
                vec![c.clone(), c[..20].to_vec()],
            )],
            "frame 2",
        ),
        (
            vec![gt(Capture::Kinect, "convo54", vec![])],
            vec![pred(Capture::Kinect, "convo54", vec![])],
            "no frames",
        ),
    ];
    for (g, p, want) in cases {
        let e = evaluate("m", &g, &p, &o).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should contain {want:?}");
    }
    let mut bad_conf = g();
    bad_conf.confidence = Some(vec![vec![1.0; 25]]);
    let e = evaluate(
        "m",
        &[bad_conf],
        &[pred(Capture::Kinect, "convo53", vec![c.clone(); 2])],
        &o,
    )
    .unwrap_err();
    assert!(e.to_string().contains("confidence"));
    assert!("nope".parse::<Protocol>().is_err());
    assert_eq!("clean".parse::<Protocol>().unwrap(), Protocol::Clean);
}

#[test]
fn garbage_numbers_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let specials = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -0.0,
        1e300,
        -1e-300,
    ];
    for capture in Capture::ALL {
        let j = capture.joint_set().len();
        let mut pose = || -> Pose {
            (0..j)
                .map(|_| {
                    let mut v = [0.0; 3];
                    for x in &mut v {
                        *x = if rng.random_bool(0.2) {
                            specials[rng.random_range(0..specials.len())]
                        } else {
                            rng.random_range(-1.0..1.0)
                        };
                    }
                    v
                })
                .collect()
        };
        let g: Vec<Pose> = (0..30).map(|_| pose()).collect();
        let p: Vec<Pose> = (0..30).map(|_| pose()).collect();
        for protocol in Protocol::ALL {
            // Either a result or an error; what matters is no panic.
            let _ = evaluate(
                "m",
                &[gt(capture, "sport57", g.clone())],
                &[pred(capture, "sport57", p.clone())],
                &opts(protocol),
            );
        }
    }
}

/// Eight sequences (five Kinect, three Panoptic) of noisy copies of the GT; `bias` (in cm
/// for 30 cm shoulders) deforms the body (a different direction per joint, so no protocol
/// can remove it as a translation).
fn dataset(seed: u64, noise: f64, bias: f64) -> (Vec<GroundTruth>, Vec<SequencePrediction>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gts = Vec::new();
    let mut preds = Vec::new();
    let names = [
        (Capture::Kinect, "convo43"),
        (Capture::Kinect, "convo46"),
        (Capture::Kinect, "patty31"),
        (Capture::Kinect, "patty32"),
        (Capture::Kinect, "catch41"),
        (Capture::Panoptic, "3-catch3"),
        (Capture::Panoptic, "7-convo4"),
        (Capture::Panoptic, "8-convo5"),
    ];
    for (i, (capture, name)) in names.into_iter().enumerate() {
        let n = 20 + 7 * i;
        let base = match capture {
            Capture::Kinect => canonical_kinect(),
            Capture::Panoptic => y_down(&canonical_panoptic()),
        };
        let unit = if capture == Capture::Kinect {
            0.1 / 30.0
        } else {
            34.0 / 30.0
        };
        let g: Vec<Pose> = (0..n)
            .map(|f| yaw(&base, 0.1 * f as f64, [0.0; 3]))
            .collect();
        let seq_bias = bias + rng.random_range(-1.0..1.0);
        let p: Vec<Pose> = g
            .iter()
            .map(|pose| {
                pose.iter()
                    .enumerate()
                    .map(|(j, q)| {
                        let jf = j as f64;
                        let dir = [jf.sin(), (2.0 * jf).cos(), (3.0 * jf).sin()];
                        let mut v = *q;
                        for (x, dx) in v.iter_mut().zip(dir) {
                            *x += unit * (seq_bias * dx + noise * rng.random_range(-1.0..1.0));
                        }
                        v
                    })
                    .collect()
            })
            .collect();
        gts.push(gt(capture, name, g));
        preds.push(pred(capture, name, p));
    }
    (gts, preds)
}

#[test]
fn groups_are_frame_weighted_means_with_intervals() {
    let (g, p) = dataset(11, 1.0, 2.0);
    for protocol in Protocol::ALL {
        let e = evaluate("m", &g, &p, &opts(protocol)).unwrap();
        let km = &e.metrics.captures["kinect"];
        let o = km.overall.as_ref().unwrap();
        let (mut num, mut den) = (0.0, 0.0);
        for s in km.per_sequence.values() {
            num += s.all_cm * s.frames as f64;
            den += s.frames as f64;
        }
        close(o.all_cm, num / den, "frame-weighted overall");
        assert_eq!(o.frames, den as u64);
        assert_eq!(o.sequences, Some(5));
        let ci = o.all_ci.unwrap();
        assert!(
            ci.lo <= o.all_cm && o.all_cm <= ci.hi,
            "{ci:?} vs {}",
            o.all_cm
        );
        let conv = &km.per_activity["conversation"];
        assert!(conv.all_ci.is_some() && km.per_activity["throw_catch"].all_ci.is_none());
        assert_eq!(km.sequence_activity["patty31"], "hand_games");
        if protocol == Protocol::Clean {
            assert!(o.mpjpe_ci.is_some() && o.pa_mpjpe_ci.is_some() && o.accel_ci.is_some());
        } else {
            assert!(o.mpjpe_cm.is_none());
        }
        // Deterministic, and independent of the input order.
        let mut g2 = g.clone();
        g2.reverse();
        let e2 = evaluate("m", &g2, &p, &opts(protocol)).unwrap();
        assert_eq!(e.metrics, e2.metrics);
        // Another seed moves the intervals, not the numbers.
        let mut o3 = opts(protocol);
        o3.seed = 8;
        let e3 = evaluate("m", &g, &p, &o3).unwrap();
        let k3 = e3.metrics.captures["kinect"].overall.as_ref().unwrap();
        assert_eq!(k3.all_cm, o.all_cm);
        assert_ne!(k3.all_ci, o.all_ci);
    }
}

/// Standard normal by Box-Muller.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn bootstrap_intervals_reach_nominal_coverage() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let (datasets, m, mu) = (300, 20, 15.0);
    let mut covered = 0;
    for d in 0..datasets {
        let weights: Vec<f64> = (0..m).map(|_| rng.random_range(100..1000) as f64).collect();
        let values: Vec<[f64; 1]> = (0..m).map(|_| [mu + 4.0 * normal(&mut rng)]).collect();
        let [ci] =
            stats::bootstrap_means(&values, &weights, false, 1000, stats::group_seed(d, "sim"));
        let ci = ci.unwrap();
        if ci.lo <= mu && mu <= ci.hi {
            covered += 1;
        }
    }
    let coverage = covered as f64 / datasets as f64;
    println!("coverage of the 95 % interval over {datasets} datasets of {m} sequences: {coverage}");
    assert!((0.90..=0.98).contains(&coverage), "coverage {coverage}");
}

#[test]
fn paired_test_detects_real_differences_only() {
    let (g, p_good) = dataset(5, 1.0, 0.0);
    let (_, p_bad) = dataset(5, 1.0, 3.0);
    let o = opts(Protocol::Clean);
    let a = evaluate("good", &g, &p_good, &o).unwrap().metrics;
    let b = evaluate("bad", &g, &p_bad, &o).unwrap().metrics;
    let t = paired_test(&a, &b, "kinect", Part::All, 2000, 1).unwrap();
    assert_eq!(t.sequences, 5);
    let oa = a.captures["kinect"].overall.as_ref().unwrap().all_cm;
    let ob = b.captures["kinect"].overall.as_ref().unwrap().all_cm;
    close(t.diff_cm, oa - ob, "diff of the overall numbers");
    assert!(
        t.diff_cm < 0.0 && t.ci.hi < 0.0 && t.p_value < 0.01,
        "{t:?}"
    );
    let same = paired_test(&a, &a, "kinect", Part::Upper, 500, 1).unwrap();
    assert_eq!(same.diff_cm, 0.0);
    assert_eq!(same.p_value, 1.0);
    assert!(paired_test(&a, &b, "mars", Part::All, 100, 1).is_none());
    let other = evaluate("x", &g, &p_bad, &opts(Protocol::You2Me))
        .unwrap()
        .metrics;
    assert!(
        paired_test(&a, &other, "kinect", Part::All, 100, 1).is_none(),
        "protocols differ"
    );
}

/// `base` with sequence `s`'s upper error set to `10 + s + offset` (frames unchanged).
fn with_upper(base: &Metrics, offset: f64) -> Metrics {
    let mut m = base.clone();
    for (s, g) in m
        .captures
        .get_mut("kinect")
        .unwrap()
        .per_sequence
        .values_mut()
        .enumerate()
    {
        g.upper_cm = 10.0 + s as f64 + offset;
    }
    m
}

#[test]
fn runs_test_counts_the_spread_between_trainings() {
    let (g, p) = dataset(5, 1.0, 0.0);
    let base = evaluate("m", &g, &p, &opts(Protocol::Clean))
        .unwrap()
        .metrics;
    let runs = |offsets: &[f64]| -> Vec<Metrics> {
        offsets.iter().map(|&o| with_upper(&base, o)).collect()
    };
    // a gap of 3 cm with trainings that agree to 0.2 cm: found
    let (a, b) = (runs(&[-0.2, 0.0, 0.2]), runs(&[3.0, 2.9, 3.1]));
    let (ra, rb): (Vec<&Metrics>, Vec<&Metrics>) = (a.iter().collect(), b.iter().collect());
    let t = runs_test(&ra, &rb, "kinect", None, Part::Upper, 2000, 1).unwrap();
    assert_eq!(t.sequences, 5);
    close(t.diff_cm, -3.0, "mean over runs");
    assert!(t.ci.hi < 0.0 && t.p_value < 0.01, "{t:?}");
    assert_eq!(t.runs_a.len(), 3);
    close(t.runs_a[2] - t.runs_a[0], 0.4, "per-run means");
    // trainings that differ by 4 cm and no gap between the methods: one seed against one
    // looks significant to the sequence-only test, the runs test sees the spread
    let (a, b) = (runs(&[-2.0, 0.0, 2.0]), runs(&[-1.5, 0.5, 1.0]));
    let single = paired_test(&a[0], &b[0], "kinect", Part::Upper, 2000, 1).unwrap();
    assert!(single.p_value < 0.01, "{single:?}");
    let (ra, rb): (Vec<&Metrics>, Vec<&Metrics>) = (a.iter().collect(), b.iter().collect());
    let t = runs_test(&ra, &rb, "kinect", None, Part::Upper, 2000, 1).unwrap();
    close(t.diff_cm, 0.0, "no gap");
    assert!(t.p_value > 0.5 && t.ci.lo < 0.0 && t.ci.hi > 0.0, "{t:?}");
    // the same inputs and seed give the same numbers; no run or an unknown capture gives none
    assert_eq!(
        runs_test(&ra, &rb, "kinect", None, Part::Upper, 2000, 1),
        Some(t)
    );
    assert!(runs_test(&[], &rb, "kinect", None, Part::Upper, 100, 1).is_none());
    assert!(runs_test(&ra, &rb, "mars", None, Part::Upper, 100, 1).is_none());
    // a sequence missing from one run is left out of every run
    let mut short = a[1].clone();
    let first = short.captures["kinect"]
        .per_sequence
        .keys()
        .next()
        .unwrap()
        .clone();
    short
        .captures
        .get_mut("kinect")
        .unwrap()
        .per_sequence
        .remove(&first);
    let t = runs_test(&[&a[0], &short], &rb, "kinect", None, Part::Upper, 100, 1).unwrap();
    assert_eq!(t.sequences, 4);
    // one activity: its sequences only
    let cap = &a[0].captures["kinect"];
    let (first_seq, act) = cap.sequence_activity.iter().next().unwrap();
    let of_act = cap.sequence_activity.values().filter(|x| *x == act).count();
    let t = runs_test(&ra, &rb, "kinect", Some(act), Part::Upper, 100, 1).unwrap();
    assert_eq!(t.sequences, of_act, "{first_seq} is {act}");
    assert!(runs_test(&ra, &rb, "kinect", Some("juggling"), Part::Upper, 100, 1).is_none());
}

#[test]
fn interaction_test_takes_the_control_gap_away() {
    let (g, p) = dataset(5, 1.0, 0.0);
    let base = evaluate("m", &g, &p, &opts(Protocol::Clean))
        .unwrap()
        .metrics;
    let runs = |offsets: &[f64]| -> Vec<Metrics> {
        offsets.iter().map(|&o| with_upper(&base, o)).collect()
    };
    fn refs(v: &[Metrics]) -> Vec<&Metrics> {
        v.iter().collect()
    }
    let (a, b) = (runs(&[-0.2, 0.0, 0.2]), runs(&[3.0, 2.9, 3.1]));
    // the same 3 cm gap on the control data: no interaction
    let (ca, cb) = (runs(&[0.1, -0.1, 0.0]), runs(&[3.1, 2.9, 3.0]));
    let t = interaction_test(
        (&refs(&a), &refs(&b)),
        (&refs(&ca), &refs(&cb)),
        "kinect",
        None,
        Part::Upper,
        2000,
        1,
    )
    .unwrap();
    close(t.gap_main_cm, -3.0, "main gap");
    close(t.gap_control_cm, -3.0, "control gap");
    assert!(t.diff_cm.abs() < 1e-9 && t.p_value > 0.5, "{t:?}");
    // no gap on the control data: the whole 3 cm is the interaction
    let (ca, cb) = (runs(&[0.1, -0.1, 0.0]), runs(&[0.0, 0.2, -0.2]));
    let t = interaction_test(
        (&refs(&a), &refs(&b)),
        (&refs(&ca), &refs(&cb)),
        "kinect",
        None,
        Part::Upper,
        2000,
        1,
    )
    .unwrap();
    close(t.diff_cm, -3.0, "interaction");
    assert!(t.ci.hi < 0.0 && t.p_value < 0.01, "{t:?}");
    assert_eq!((t.sequences_main, t.sequences_control), (5, 5));
    assert!(interaction_test(
        (&refs(&a), &refs(&b)),
        (&[], &refs(&cb)),
        "kinect",
        None,
        Part::Upper,
        100,
        1
    )
    .is_none());
}

// ---------------------------------------------------------------- outputs

#[test]
fn outputs_round_trip_and_parquet_reads_back() {
    use polars::prelude::*;
    let (g, p) = dataset(9, 1.0, 1.0);
    let frames: usize = g
        .iter()
        .map(|s| s.released.len() * s.capture.joint_set().len())
        .sum();
    for protocol in Protocol::ALL {
        let e = evaluate("ours", &g, &p, &opts(protocol)).unwrap();
        assert_eq!(e.table.rows(), frames);
        let dir = tempfile::tempdir().unwrap();
        e.write(dir.path()).unwrap();
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|d| d.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 2, "no temporary left behind: {names:?}");
        let back = load_metrics(dir.path().join("metrics.json")).unwrap();
        assert_eq!(back, e.metrics);
        let file = std::fs::File::open(dir.path().join("errors.parquet")).unwrap();
        let df = ParquetReader::new(file).finish().unwrap();
        assert_eq!(df.height(), frames);
        let cols: Vec<String> = df
            .get_column_names()
            .iter()
            .map(|c| c.to_string())
            .collect();
        assert_eq!(
            cols,
            [
                "method", "protocol", "capture", "sequence", "activity", "frame", "joint", "part",
                "error_cm"
            ]
        );
        assert_eq!(df.column("frame").unwrap().dtype(), &DataType::UInt32);
        assert_eq!(df.column("error_cm").unwrap().dtype(), &DataType::Float64);
        let nulls = df.column("error_cm").unwrap().null_count();
        // clean: the Kinect origin joint in every Kinect frame; you2me: nothing is NaN.
        let kinect_frames: usize = g
            .iter()
            .filter(|s| s.capture == Capture::Kinect)
            .map(|s| s.released.len())
            .sum();
        assert_eq!(
            nulls,
            if protocol == Protocol::Clean {
                kinect_frames
            } else {
                0
            }
        );
        let first = df.column("frame").unwrap().u32().unwrap().get(0);
        assert_eq!(first, Some(1));
        let m = df
            .column("method")
            .unwrap()
            .str()
            .unwrap()
            .get(0)
            .map(|s| s.to_string());
        assert_eq!(m.as_deref(), Some("ours"));
        let part = df
            .column("part")
            .unwrap()
            .str()
            .unwrap()
            .get(0)
            .map(|s| s.to_string());
        assert_eq!(part.as_deref(), Some("lower"), "SpineBase is a lower joint");
    }
    // A capture without sequences is written as {}.
    let only_kinect: Vec<GroundTruth> = g
        .iter()
        .filter(|s| s.capture == Capture::Kinect)
        .cloned()
        .collect();
    let pk: Vec<SequencePrediction> = p
        .iter()
        .filter(|s| s.capture == Capture::Kinect)
        .cloned()
        .collect();
    let e = evaluate("ours", &only_kinect, &pk, &opts(Protocol::You2Me)).unwrap();
    let json = serde_json::to_value(&e.metrics).unwrap();
    assert_eq!(json["captures"]["panoptic"], serde_json::json!({}));
}

#[test]
fn a_table_larger_than_a_row_group_is_written_in_blocks_and_reads_back_whole() {
    use polars::prelude::*;
    // 3 sequences whose rows straddle the row-group boundary at unaligned places
    let sequences: Vec<SequenceErrors> = (0..3)
        .map(|k| SequenceErrors {
            capture: if k == 1 {
                Capture::Panoptic
            } else {
                Capture::Kinect
            },
            sequence: format!("1-convo{k}"),
            activity: Activity::Conversation,
            joints: if k == 1 { 19 } else { 25 },
            errors_cm: (0..(if k == 1 { 19 } else { 25 }) * (1000 + 7 * k))
                .map(|i| {
                    if i % 97 == 5 {
                        f64::NAN
                    } else {
                        (i * 31 % 1009) as f64 / 10.0
                    }
                })
                .collect::<Vec<f64>>()
                .into(),
        })
        .collect();
    let table = FrameErrors {
        method: "ours".into(),
        protocol: Protocol::Clean,
        sequences,
    };
    assert!(
        table.rows() > crate::table::ROW_GROUP_ROWS,
        "the test needs two row groups"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("errors.parquet");
    table.write_parquet(&path).unwrap();
    let back = ParquetReader::new(std::fs::File::open(&path).unwrap())
        .finish()
        .unwrap();
    let whole = table.to_dataframe().unwrap();
    assert_eq!(back.height(), table.rows());
    assert!(
        back.equals_missing(&whole),
        "the blocks read back as the whole table, in order"
    );
    // a block is exactly the corresponding slice of the whole table
    let (a, b) = (
        crate::table::ROW_GROUP_ROWS - 3,
        crate::table::ROW_GROUP_ROWS + 40_000,
    );
    assert!(table
        .rows_dataframe(a, b)
        .unwrap()
        .equals_missing(&whole.slice(a as i64, b - a)));
}

#[test]
fn pyarrow_reads_the_parquet_file() {
    let python = std::process::Command::new("python3")
        .arg("-c")
        .arg("import pyarrow.parquet")
        .output();
    match python {
        Err(e) => {
            println!("skipped: python3 is not available ({e})");
            return;
        }
        Ok(out) if !out.status.success() => {
            println!(
                "skipped: pyarrow is not importable: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
            return;
        }
        Ok(_) => {}
    }
    let (g, p) = dataset(10, 1.0, 1.0);
    let e = evaluate("ours", &g, &p, &opts(Protocol::Clean)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    e.write(dir.path()).unwrap();
    let file = dir.path().join("errors.parquet");
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg("import sys, pyarrow.parquet as pq; t = pq.read_table(sys.argv[1]); print(t.num_rows, t.column('error_cm').null_count)")
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pyarrow failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let got: Vec<usize> = text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let nulls: usize = e
        .table
        .sequences
        .iter()
        .flat_map(|s| s.errors_cm.to_vec().unwrap())
        .filter(|v| !v.is_finite())
        .count();
    assert_eq!(got, vec![e.table.rows(), nulls]);
}

// ---------------------------------------------------------------- one sequence at a time

#[test]
fn sequences_scored_one_by_one_summarise_to_the_batch_result() {
    let (g, p) = dataset(5, 1.5, 0.5);
    for protocol in Protocol::ALL {
        let batch = evaluate("ours", &g, &p, &opts(protocol)).unwrap();
        // in reverse order, as a caller streaming through the manifest might
        let scored: Vec<ScoredSequence> = g
            .iter()
            .zip(&p)
            .rev()
            .map(|(g, p)| score_sequence(g, p, &opts(protocol)).unwrap())
            .collect();
        let one_by_one = summarise("ours", scored, &opts(protocol)).unwrap();
        assert_eq!(one_by_one.metrics, batch.metrics, "{protocol}");
        // the tables hold NaN for excluded joint-frames: compare bit patterns
        let bits = |e: &Evaluation| -> Vec<(String, Vec<u64>)> {
            e.table
                .sequences
                .iter()
                .map(|s| {
                    (
                        s.sequence.clone(),
                        s.errors_cm
                            .to_vec()
                            .unwrap()
                            .iter()
                            .map(|v| v.to_bits())
                            .collect(),
                    )
                })
                .collect()
        };
        assert_eq!(bits(&one_by_one), bits(&batch), "{protocol}");
        // block by block, with the errors parked in a spill: the same numbers, the same bits,
        // the same errors.parquet
        for block in [1usize, 7, 1000] {
            let spill = crate::ErrorSpill::new().unwrap();
            let scored: Vec<ScoredSequence> = g
                .iter()
                .zip(&p)
                .map(|(g, p)| {
                    let mut widths = crate::ShoulderWidths::default();
                    widths.push(g.capture, &g.released, g.confidence.as_deref());
                    let mut s = crate::SequenceScorer::new(
                        g.capture,
                        &g.sequence,
                        g.activity,
                        protocol,
                        &widths,
                        None,
                        Some(spill.clone()),
                    )
                    .unwrap();
                    for start in (0..g.released.len()).step_by(block) {
                        let end = (start + block).min(g.released.len());
                        s.push(
                            &g.released[start..end],
                            g.confidence.as_ref().map(|c| &c[start..end]),
                            &p.poses[start..end],
                            p.frame,
                        )
                        .unwrap();
                    }
                    s.finish().unwrap()
                })
                .collect();
            let streamed = summarise("ours", scored, &opts(protocol)).unwrap();
            assert_eq!(streamed.metrics, batch.metrics, "{protocol}, block {block}");
            assert_eq!(bits(&streamed), bits(&batch), "{protocol}, block {block}");
            let dir = tempfile::tempdir().unwrap();
            streamed.write(&dir.path().join("a")).unwrap();
            batch.write(&dir.path().join("b")).unwrap();
            let read = |d: &str| std::fs::read(dir.path().join(d).join("errors.parquet")).unwrap();
            assert_eq!(read("a"), read("b"), "{protocol}, block {block}");
        }
    }
    // the same sequence twice, a prediction of another sequence, a protocol mix: errors
    let twice = vec![
        score_sequence(&g[0], &p[0], &opts(Protocol::Clean)).unwrap(),
        score_sequence(&g[0], &p[0], &opts(Protocol::Clean)).unwrap(),
    ];
    let e = summarise("ours", twice, &opts(Protocol::Clean)).unwrap_err();
    assert!(e.to_string().contains(&g[0].sequence), "{e}");
    let other = p.iter().find(|x| x.sequence != g[0].sequence).unwrap();
    assert!(score_sequence(&g[0], other, &opts(Protocol::Clean)).is_err());
    let mixed = vec![
        score_sequence(&g[0], &p[0], &opts(Protocol::You2Me)).unwrap(),
        score_sequence(&g[1], &p[1], &opts(Protocol::Clean)).unwrap(),
    ];
    assert!(summarise("ours", mixed, &opts(Protocol::Clean)).is_err());
    assert!(matches!(
        summarise("ours", Vec::new(), &opts(Protocol::Clean)),
        Err(EvalError::NoSequences)
    ));
}
