//! A small generator of synthetic [`SequenceData`] with a known link between the two people,
//! for the tests and the benchmark (no real data is needed).
//!
//! * The interactee gestures: its (left, right) arm elevations move continuously between
//!   random targets, rendered as OpenPose BODY_25 keypoints of a person facing the camera (a few
//!   joints dropped, pixel noise), and as a 3D skeleton.
//! * The wearer's upper body answers: when `coupled`, its arms mirror the interactee's
//!   `lag` frames later; otherwise they follow an independent gesture process of the same
//!   statistics, so o_t carries nothing about the wearer.
//! * The wearer's lower body depends on posture (standing or sitting, switching every few
//!   seconds) and on turning (the legs step while the wearer turns). The homographies
//!   reflect both: turning shifts the image sideways, sitting down or standing up shifts it
//!   vertically. The scene feature differs between standing and sitting views.
//!
//! Poses are built in the person-centric frame (forward, left, up; shoulder width 1), turned
//! into the capture's released convention and back through `you2me_core::frame`, so origins
//! and body frames are exactly what ingest would produce.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use you2me_core::format::{KeypointsMsg, SequenceData, SequenceMeta};
use you2me_core::frame::{person_centric_to_released, to_person_centric};
use you2me_core::skeleton::kinect as k;
use you2me_core::{Activity, Capture, PersonCentricPose, Pose, ReleasedPose};

/// Range of the arm elevations (radians from hanging down; pi/2 = pointing forward).
const ARM_MIN: f64 = 0.1;
const ARM_MAX: f64 = 2.8;
const IMAGE_W: u32 = 1920;
const IMAGE_H: u32 = 1080;
/// Released units per shoulder width (Kinect metres, Panoptic centimetres).
fn released_scale(capture: Capture) -> f64 {
    match capture {
        Capture::Kinect => 0.35,
        Capture::Panoptic => 35.0,
    }
}

/// What to generate.
#[derive(Debug, Clone)]
pub struct SynthOptions {
    pub name: String,
    pub capture: Capture,
    pub activity: Activity,
    pub frames: usize,
    /// The wearer's arms answer the interactee's gestures (true) or move independently.
    pub coupled: bool,
    /// Frames between the interactee's gesture and the wearer's answer.
    pub lag: usize,
    /// Numbers in the scene feature (0 = no scene feature).
    pub scene_dim: usize,
    pub seed: u64,
}

impl SynthOptions {
    pub fn new(name: &str, frames: usize, seed: u64) -> SynthOptions {
        SynthOptions {
            name: name.to_string(),
            capture: Capture::Kinect,
            activity: Activity::HandGames,
            frames,
            coupled: true,
            lag: 6,
            scene_dim: 64,
            seed,
        }
    }
}

/// Per-frame (left, right) arm elevations: each arm moves without pause toward a new random
/// elevation every 8-25 frames (eased in and out), so the pose keeps changing and only the
/// interactee's motion tells where the wearer's arms are going next.
fn gesture_track(rng: &mut ChaCha8Rng, n: usize) -> Vec<(f64, f64)> {
    let arm = |rng: &mut ChaCha8Rng| -> Vec<f64> {
        let mut out = Vec::with_capacity(n + 32);
        let mut cur = rng.random_range(ARM_MIN..ARM_MAX);
        while out.len() < n {
            let next = rng.random_range(ARM_MIN..ARM_MAX);
            let len = rng.random_range(8..26);
            for i in 0..len {
                let a = (i + 1) as f64 / len as f64;
                let ease = 0.5 - 0.5 * (std::f64::consts::PI * a).cos();
                out.push(cur + ease * (next - cur));
            }
            cur = next;
        }
        out.truncate(n);
        out
    };
    let l = arm(rng);
    let r = arm(rng);
    l.into_iter().zip(r).collect()
}

/// Posture 0 (standing) .. 1 (sitting): held 150-300 frames, 25-frame transitions.
fn posture_track(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(n);
    let mut cur: f64 = if rng.random::<bool>() { 1.0 } else { 0.0 };
    while out.len() < n {
        let hold = rng.random_range(150..300);
        for _ in 0..hold {
            out.push(cur);
        }
        let next = 1.0 - cur;
        for i in 0..25 {
            let a = (i + 1) as f64 / 25.0;
            out.push(cur + a * (next - cur));
        }
        cur = next;
    }
    out.truncate(n);
    out
}

/// Yaw rate (rad/frame): still 60-150 frames, then turning 20-40 frames at +-0.06.
fn turning_track(rng: &mut ChaCha8Rng, n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let still = rng.random_range(60..150);
        out.resize(out.len() + still, 0.0);
        let w = if rng.random::<bool>() { 0.06 } else { -0.06 };
        let turning = rng.random_range(20..40);
        out.resize(out.len() + turning, w);
    }
    out.truncate(n);
    out
}

fn arm(pose: &mut Pose, shoulder: usize, joints: [usize; 5], side: f64, elevation: f64) {
    // joints: elbow, wrist, hand, hand tip, thumb
    let s = pose[shoulder];
    let (st, ct) = elevation.sin_cos();
    let d = [st, side * 0.25 * st, -ct];
    let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let d = [d[0] / norm, d[1] / norm, d[2] / norm];
    let at = |len: f64, from: [f64; 3]| {
        [
            from[0] + len * d[0],
            from[1] + len * d[1],
            from[2] + len * d[2],
        ]
    };
    let elbow = at(0.9, s);
    let wrist = at(0.85, elbow);
    pose[joints[0]] = elbow;
    pose[joints[1]] = wrist;
    pose[joints[2]] = at(0.2, wrist);
    pose[joints[3]] = at(0.35, wrist);
    let th = at(0.2, wrist);
    pose[joints[4]] = [th[0], th[1] + side * 0.1, th[2]];
}

/// A Kinect-25 person-centric pose (origin SpineMid, shoulder width 1).
fn kinect_pose(arms: (f64, f64), sit: f64, step: (f64, f64)) -> Pose {
    let mut p = vec![[0.0; 3]; 25];
    p[k::SPINE_BASE] = [0.0, 0.0, -0.85];
    p[k::SPINE_MID] = [0.0, 0.0, 0.0];
    p[k::SPINE_SHOULDER] = [0.0, 0.0, 0.88];
    p[k::NECK] = [0.0, 0.0, 1.05];
    p[k::HEAD] = [0.05, 0.0, 1.45];
    p[k::SHOULDER_LEFT] = [0.0, 0.5, 0.85];
    p[k::SHOULDER_RIGHT] = [0.0, -0.5, 0.85];
    arm(
        &mut p,
        k::SHOULDER_LEFT,
        [
            k::ELBOW_LEFT,
            k::WRIST_LEFT,
            k::HAND_LEFT,
            k::HAND_TIP_LEFT,
            k::THUMB_LEFT,
        ],
        1.0,
        arms.0,
    );
    arm(
        &mut p,
        k::SHOULDER_RIGHT,
        [
            k::ELBOW_RIGHT,
            k::WRIST_RIGHT,
            k::HAND_RIGHT,
            k::HAND_TIP_RIGHT,
            k::THUMB_RIGHT,
        ],
        -1.0,
        arms.1,
    );
    for (hip, knee, ankle, foot, side, lift) in [
        (
            k::HIP_LEFT,
            k::KNEE_LEFT,
            k::ANKLE_LEFT,
            k::FOOT_LEFT,
            1.0,
            step.0,
        ),
        (
            k::HIP_RIGHT,
            k::KNEE_RIGHT,
            k::ANKLE_RIGHT,
            k::FOOT_RIGHT,
            -1.0,
            step.1,
        ),
    ] {
        let h = [0.0, side * 0.28, -0.9];
        let alpha = sit * std::f64::consts::FRAC_PI_2 + lift;
        let kn = [h[0] + 1.35 * alpha.sin(), h[1], h[2] - 1.35 * alpha.cos()];
        let an = [kn[0] + 0.3 * lift, kn[1], kn[2] - 1.35];
        p[hip] = h;
        p[knee] = kn;
        p[ankle] = an;
        p[foot] = [an[0] + 0.35, an[1], an[2] - 0.1];
    }
    p
}

/// Panoptic joints19 from the Kinect-style body (eyes and ears around the head).
fn panoptic_from_kinect(q: &Pose) -> Pose {
    let head = q[k::HEAD];
    let off = |f: f64, l: f64, u: f64| [head[0] + f, head[1] + l, head[2] + u];
    vec![
        q[k::SPINE_SHOULDER],
        off(0.15, 0.0, -0.05),
        q[k::SPINE_BASE],
        q[k::SHOULDER_LEFT],
        q[k::ELBOW_LEFT],
        q[k::WRIST_LEFT],
        q[k::HIP_LEFT],
        q[k::KNEE_LEFT],
        q[k::ANKLE_LEFT],
        q[k::SHOULDER_RIGHT],
        q[k::ELBOW_RIGHT],
        q[k::WRIST_RIGHT],
        q[k::HIP_RIGHT],
        q[k::KNEE_RIGHT],
        q[k::ANKLE_RIGHT],
        off(0.12, 0.1, 0.05),
        off(0.0, 0.2, 0.0),
        off(0.12, -0.1, 0.05),
        off(0.0, -0.2, 0.0),
    ]
}

/// A person-centric Kinect body `q` in `capture`'s joint set.
fn body_for(capture: Capture, q: Pose) -> PersonCentricPose {
    PersonCentricPose::new(match capture {
        Capture::Kinect => q,
        Capture::Panoptic => panoptic_from_kinect(&q),
    })
}

/// BODY_25 keypoints (pixels, confidence) of the interactee facing the camera.
fn keypoints(rng: &mut ChaCha8Rng, q: &Pose, centre: (f64, f64), px: f64) -> Vec<f64> {
    let head = q[k::HEAD];
    let h = |l: f64, u: f64| [head[0], head[1] + l, head[2] + u];
    let src: [[f64; 3]; 25] = [
        h(0.0, -0.05),
        q[k::SPINE_SHOULDER],
        q[k::SHOULDER_RIGHT],
        q[k::ELBOW_RIGHT],
        q[k::WRIST_RIGHT],
        q[k::SHOULDER_LEFT],
        q[k::ELBOW_LEFT],
        q[k::WRIST_LEFT],
        q[k::SPINE_BASE],
        q[k::HIP_RIGHT],
        q[k::KNEE_RIGHT],
        q[k::ANKLE_RIGHT],
        q[k::HIP_LEFT],
        q[k::KNEE_LEFT],
        q[k::ANKLE_LEFT],
        h(-0.1, 0.05),
        h(0.1, 0.05),
        h(-0.2, 0.0),
        h(0.2, 0.0),
        q[k::FOOT_LEFT],
        q[k::FOOT_LEFT],
        q[k::ANKLE_LEFT],
        q[k::FOOT_RIGHT],
        q[k::FOOT_RIGHT],
        q[k::ANKLE_RIGHT],
    ];
    let mut out = Vec::with_capacity(75);
    for p in src {
        if rng.random::<f64>() < 0.03 {
            out.extend_from_slice(&[0.0, 0.0, 0.0]);
            continue;
        }
        // Facing the camera: the person's left is on the image's right, up is -y.
        let x = centre.0 + px * p[1] + (rng.random::<f64>() - 0.5) * 6.0;
        let y = centre.1 - px * p[2] + (rng.random::<f64>() - 0.5) * 6.0;
        out.extend_from_slice(&[
            x.clamp(1.0, IMAGE_W as f64 - 1.0),
            y.clamp(1.0, IMAGE_H as f64 - 1.0),
            0.8,
        ]);
    }
    out
}

/// One pairwise homography, column-major with H11 = 1: a sideways shift for turning, a
/// vertical one for sitting down or standing up, plus noise.
fn pair_homography(rng: &mut ChaCha8Rng, yaw_rate: f64, dsit: f64) -> [f64; 9] {
    let n = |rng: &mut ChaCha8Rng, s: f64| (rng.random::<f64>() - 0.5) * 2.0 * s;
    let tx = 60.0 * yaw_rate + n(rng, 0.3);
    let ty = 40.0 * dsit + n(rng, 0.3);
    [
        1.0,
        n(rng, 0.002),
        n(rng, 1e-5),
        n(rng, 0.002),
        1.0 + n(rng, 0.002),
        n(rng, 1e-5),
        tx,
        ty,
        1.0,
    ]
}

/// A fixed pair of scene "views" (standing, sitting), the same for every sequence.
fn scene_basis(dim: usize) -> (Vec<f64>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5ce4e);
    let a = (0..dim).map(|_| rng.random::<f64>() * 2.0).collect();
    let b = (0..dim).map(|_| rng.random::<f64>() * 2.0).collect();
    (a, b)
}

/// Generate one sequence.
pub fn sequence(o: &SynthOptions) -> SequenceData {
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    let n = o.frames;
    let inter_arms = gesture_track(&mut rng, n);
    let own_arms = gesture_track(&mut rng, n);
    let posture = posture_track(&mut rng, n);
    let turning = turning_track(&mut rng, n);
    let (view_stand, view_sit) = scene_basis(o.scene_dim);
    let capture = o.capture;
    let set = capture.joint_set();
    let s = released_scale(capture);

    let mut wearer_released = Vec::with_capacity(n);
    let mut wearer_pc = Vec::with_capacity(n);
    let mut body_frames = Vec::with_capacity(n);
    let mut interactee = Vec::with_capacity(n);
    let mut kps = Vec::with_capacity(n);
    let mut homs = Vec::with_capacity(n);
    let mut scene = Vec::with_capacity(n);
    let mut pairs: Vec<[f64; 9]> = Vec::with_capacity(n);
    let mut phase = 0.0f64;
    let mut step_amp = 0.0f64;
    for t in 0..n {
        let arms = if o.coupled {
            let src = inter_arms[t.saturating_sub(o.lag)];
            (src.1, src.0) // mirror: the wearer's left answers the interactee's right
        } else {
            own_arms[t]
        };
        let turning_now = turning[t] != 0.0;
        step_amp += ((if turning_now { 1.0 - posture[t] } else { 0.0 }) - step_amp) * 0.3;
        phase += 2.0 * std::f64::consts::PI / 20.0;
        let lift = 0.5 * step_amp;
        let step = (lift * phase.sin().max(0.0), lift * (-phase.sin()).max(0.0));
        let mut q = kinect_pose(arms, posture[t], step);
        for p in q.iter_mut() {
            for v in p.iter_mut() {
                *v += (rng.random::<f64>() - 0.5) * 0.02;
            }
        }
        let released = person_centric_to_released(capture, &body_for(capture, q), s);
        let (pc, bf) = match to_person_centric(capture, &released) {
            Ok((pc, bf)) => (pc, Some(bf)),
            Err(_) => (PersonCentricPose::missing(set.len()), None),
        };
        wearer_pc.push(pc);
        body_frames.push(bf);
        wearer_released.push(released);

        // The interactee: its own pose, standing, facing the wearer.
        let iq = kinect_pose(inter_arms[t], 0.0, (0.0, 0.0));
        let inter_body = body_for(capture, iq.clone());
        let inter_rel = match (capture, bf) {
            // Kinect interactees are released in their own normalised frame.
            (Capture::Kinect, _) => person_centric_to_released(capture, &inter_body, s)
                .map_points(|p| [p[0] + 0.5, p[1], p[2]]),
            // Panoptic: in the world, 8 shoulder widths in front of the wearer, turned to face it.
            (Capture::Panoptic, Some(bf)) => {
                let faced = inter_body.map_points(|p| [8.0 - p[0], -p[1], p[2]]);
                bf.invert_pose(&faced)
            }
            (Capture::Panoptic, None) => ReleasedPose::missing(set.len()),
        };
        interactee.push(inter_rel);
        let centre = (960.0 + 120.0 * (t as f64 / 90.0).sin(), 560.0);
        let px = 140.0 + 20.0 * (t as f64 / 150.0).cos();
        kps.push(KeypointsMsg {
            frame: t as u32 + 1,
            image_width: IMAGE_W,
            image_height: IMAGE_H,
            people: Some(1),
            chosen: Some(0),
            keypoints: keypoints(&mut rng, &iq, centre, px),
        });

        let dsit = if t > 0 {
            posture[t] - posture[t - 1]
        } else {
            0.0
        };
        pairs.push(pair_homography(&mut rng, turning[t], dsit));
        // Frame t's stack: the 15 motions ending with (t-1 -> t), oldest first; identity
        // before the first frame (motion 0 does not exist).
        let mut stack = Vec::with_capacity(135);
        for m in (t as i64 - 14)..=(t as i64) {
            if m >= 1 {
                stack.extend_from_slice(&pairs[m as usize]);
            } else {
                stack.extend_from_slice(&[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
            }
        }
        homs.push(stack);
        if o.scene_dim > 0 {
            scene.push(
                view_stand
                    .iter()
                    .zip(&view_sit)
                    .map(|(a, b)| {
                        ((1.0 - posture[t]) * a
                            + posture[t] * b
                            + (rng.random::<f64>() - 0.5) * 0.6) as f32
                    })
                    .collect::<Vec<f32>>(),
            );
        }
    }
    let meta = SequenceMeta {
        sequence: o.name.clone(),
        capture,
        activity: o.activity,
        frames: n as u32,
        fps: 30.0,
        image_width: IMAGE_W,
        image_height: IMAGE_H,
        has_interactee_3d: true,
        has_images: false,
        homography_layout: "column-major, oldest first".into(),
        scene_extractor: (o.scene_dim > 0).then(|| "synthetic".to_string()),
        scene_dim: (o.scene_dim > 0).then_some(o.scene_dim as u32),
        openpose_scale: "pixels".into(),
        wearer: None,
        source_hashes: BTreeMap::new(),
        warnings: Vec::new(),
        tool_version: you2me_core::TOOL_VERSION.into(),
        sync: None,
        levelled: None,
    };
    SequenceData {
        meta,
        first_frame: 0,
        wearer_released,
        wearer_confidence: None,
        wearer_pc,
        body_frames,
        interactee_released: Some(interactee),
        keypoints: kps,
        homography: homs,
        scene: (o.scene_dim > 0).then_some(scene),
    }
}

/// `count` sequences named `{prefix}{i}` with consecutive seeds.
pub fn sequences(
    prefix: &str,
    count: usize,
    frames: usize,
    seed: u64,
    coupled: bool,
) -> Vec<SequenceData> {
    (0..count)
        .map(|i| {
            let mut o = SynthOptions::new(
                &format!("{prefix}{i}"),
                frames,
                seed.wrapping_add(i as u64 * 7919),
            );
            o.coupled = coupled;
            sequence(&o)
        })
        .collect()
}
