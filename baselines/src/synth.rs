//! Synthetic person-centric sequences for the tests and the benchmark (`benches/methods.rs`
//! includes this file by path, so it uses only public APIs).
//!
//! A wearer alternates standing, sitting and squatting segments with smooth transitions; arms
//! gesture throughout. The homography features carry what a chest camera would see: vertical
//! motion while sitting down or standing up, less sway when seated, and a small pitch-like
//! perspective term while seated or squatting. The optional scene feature is a noisy view of
//! the posture (what a scene classifier would give).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use you2me_core::format::{KeypointsMsg, SequenceData, SequenceMeta};
use you2me_core::frame::person_centric_to_released;
use you2me_core::skeleton::{kinect, panoptic};
use you2me_core::{Activity, Capture, PersonCentricPose, Pose};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Posture {
    Stand,
    Sit,
    Squat,
}

/// (hip flexion, knee flexion, torso lean), radians.
fn angles(p: Posture) -> [f64; 3] {
    match p {
        Posture::Stand => [0.05, 0.05, 0.0],
        Posture::Sit => [1.55, 1.55, 0.1],
        Posture::Squat => [1.3, 2.3, 0.45],
    }
}

pub struct Synth {
    pub seq: SequenceData,
    /// The posture of each frame; `None` during transitions.
    pub posture: Vec<Option<Posture>>,
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box-Muller
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

/// A Kinect-order person-centric pose: SpineMid at the origin, shoulders 1 apart.
fn kinect_pose(
    hip: f64,
    knee: f64,
    lean: f64,
    arm_raise: f64,
    elbow: f64,
    legs: f64,
    spread: f64,
) -> Pose {
    let mut p = vec![[0.0; 3]; 25];
    let (sl, cl) = lean.sin_cos();
    p[kinect::SPINE_MID] = [0.0, 0.0, 0.0];
    p[kinect::SPINE_SHOULDER] = [0.0, 0.0, 0.5];
    p[kinect::NECK] = [0.02, 0.0, 0.65];
    p[kinect::HEAD] = [0.06, 0.0, 0.9];
    // the pelvis swings back when the torso leans forward
    let pelvis = [-0.55 * sl, 0.0, -0.55 * cl];
    p[kinect::SPINE_BASE] = pelvis;
    for (side, s) in [(0usize, 1.0), (1, -1.0)] {
        let (sh, el, wr, ha, tip, th) = if side == 0 {
            (
                kinect::SHOULDER_LEFT,
                kinect::ELBOW_LEFT,
                kinect::WRIST_LEFT,
                kinect::HAND_LEFT,
                kinect::HAND_TIP_LEFT,
                kinect::THUMB_LEFT,
            )
        } else {
            (
                kinect::SHOULDER_RIGHT,
                kinect::ELBOW_RIGHT,
                kinect::WRIST_RIGHT,
                kinect::HAND_RIGHT,
                kinect::HAND_TIP_RIGHT,
                kinect::THUMB_RIGHT,
            )
        };
        let shoulder = [0.0, 0.5 * s, 0.45];
        let ua = [arm_raise.sin(), 0.0, -arm_raise.cos()];
        let fa = [(arm_raise + elbow).sin(), 0.0, -(arm_raise + elbow).cos()];
        let add = |a: [f64; 3], d: [f64; 3], l: f64| {
            [a[0] + d[0] * l, a[1] + d[1] * l + 0.02 * s, a[2] + d[2] * l]
        };
        p[sh] = shoulder;
        p[el] = add(shoulder, ua, 0.55);
        p[wr] = add(p[el], fa, 0.5);
        p[ha] = add(p[wr], fa, 0.15);
        p[tip] = add(p[ha], fa, 0.1);
        p[th] = [p[ha][0] + 0.05, p[ha][1] - 0.05 * s, p[ha][2]];

        let (hi, kn, an, ft) = if side == 0 {
            (
                kinect::HIP_LEFT,
                kinect::KNEE_LEFT,
                kinect::ANKLE_LEFT,
                kinect::FOOT_LEFT,
            )
        } else {
            (
                kinect::HIP_RIGHT,
                kinect::KNEE_RIGHT,
                kinect::ANKLE_RIGHT,
                kinect::FOOT_RIGHT,
            )
        };
        let hip_p = [pelvis[0], (0.28 + spread) * s, pelvis[2] - 0.1];
        let thigh = [hip.sin(), 0.0, -hip.cos()];
        let shin = [(hip - knee).sin(), 0.0, -(hip - knee).cos()];
        let knee_p = [
            hip_p[0] + thigh[0] * 1.25 * legs,
            hip_p[1],
            hip_p[2] + thigh[2] * 1.25 * legs,
        ];
        let ankle_p = [
            knee_p[0] + shin[0] * 1.25 * legs,
            knee_p[1],
            knee_p[2] + shin[2] * 1.25 * legs,
        ];
        p[hi] = hip_p;
        p[kn] = knee_p;
        p[an] = ankle_p;
        p[ft] = [ankle_p[0] + 0.3, ankle_p[1], ankle_p[2] - 0.1];
    }
    p
}

/// The Panoptic joints19 pose of the same body, re-centred on the Neck/BodyCenter midpoint.
fn panoptic_pose(k: &Pose) -> Pose {
    let mut p = vec![[0.0; 3]; 19];
    let head = k[kinect::HEAD];
    let off = |a: [f64; 3], d: [f64; 3]| [a[0] + d[0], a[1] + d[1], a[2] + d[2]];
    p[panoptic::NECK] = k[kinect::SPINE_SHOULDER];
    p[panoptic::NOSE] = off(head, [0.15, 0.0, -0.05]);
    p[panoptic::BODY_CENTER] = k[kinect::SPINE_BASE];
    for (a, b) in [
        (panoptic::L_SHOULDER, kinect::SHOULDER_LEFT),
        (panoptic::L_ELBOW, kinect::ELBOW_LEFT),
        (panoptic::L_WRIST, kinect::WRIST_LEFT),
        (panoptic::L_HIP, kinect::HIP_LEFT),
        (panoptic::L_KNEE, kinect::KNEE_LEFT),
        (panoptic::L_ANKLE, kinect::ANKLE_LEFT),
        (panoptic::R_SHOULDER, kinect::SHOULDER_RIGHT),
        (panoptic::R_ELBOW, kinect::ELBOW_RIGHT),
        (panoptic::R_WRIST, kinect::WRIST_RIGHT),
        (panoptic::R_HIP, kinect::HIP_RIGHT),
        (panoptic::R_KNEE, kinect::KNEE_RIGHT),
        (panoptic::R_ANKLE, kinect::ANKLE_RIGHT),
    ] {
        p[a] = k[b];
    }
    p[panoptic::L_EYE] = off(head, [0.12, 0.08, 0.05]);
    p[panoptic::R_EYE] = off(head, [0.12, -0.08, 0.05]);
    p[panoptic::L_EAR] = off(head, [0.0, 0.2, 0.0]);
    p[panoptic::R_EAR] = off(head, [0.0, -0.2, 0.0]);
    let n = p[panoptic::NECK];
    let b = p[panoptic::BODY_CENTER];
    let o = [
        (n[0] + b[0]) / 2.0,
        (n[1] + b[1]) / 2.0,
        (n[2] + b[2]) / 2.0,
    ];
    p.iter()
        .map(|q| [q[0] - o[0], q[1] - o[1], q[2] - o[2]])
        .collect()
}

/// Posture mix: relative weights of the next segment's posture (stand, sit, squat).
pub type Mix = [f64; 3];

pub const SCENE_DIM: usize = 8;

/// One synthetic sequence.
pub fn sequence(
    capture: Capture,
    name: &str,
    frames: usize,
    mix: Mix,
    scene: bool,
    seed: u64,
) -> Synth {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    // Posture timeline: segments of 80..220 frames, 30-frame cosine transitions.
    let pick = |rng: &mut ChaCha8Rng| {
        let total = mix[0] + mix[1] + mix[2];
        let u = rng.random::<f64>() * total;
        if u < mix[0] {
            Posture::Stand
        } else if u < mix[0] + mix[1] {
            Posture::Sit
        } else {
            Posture::Squat
        }
    };
    let mut target = Vec::with_capacity(frames);
    let mut label = Vec::with_capacity(frames);
    let mut cur = pick(&mut rng);
    let trans = 30usize;
    while target.len() < frames {
        let len = rng.random_range(80..220usize);
        for _ in 0..len {
            target.push(angles(cur));
            label.push(Some(cur));
        }
        let next = pick(&mut rng);
        if next != cur {
            let (a, b) = (angles(cur), angles(next));
            for i in 0..trans {
                let w = 0.5 - 0.5 * (PI * (i as f64 + 1.0) / (trans as f64 + 1.0)).cos();
                target.push([
                    a[0] + w * (b[0] - a[0]),
                    a[1] + w * (b[1] - a[1]),
                    a[2] + w * (b[2] - a[2]),
                ]);
                label.push(None);
            }
        }
        cur = next;
    }
    target.truncate(frames);
    label.truncate(frames);

    // Per-wearer proportions and slowly varying jitter.
    let legs = 0.95 + 0.1 * rng.random::<f64>();
    let spread = 0.03 * gauss(&mut rng);
    let gesture_rate = 0.03 + 0.04 * rng.random::<f64>();
    let phase = 2.0 * PI * rng.random::<f64>();
    let mut jitter = [0.0f64; 3];
    let mut sway = 0.0f64;
    let mut poses = Vec::with_capacity(frames);
    let mut heights = Vec::with_capacity(frames);
    let mut seated = Vec::with_capacity(frames);
    let mut hs: Vec<[f64; 9]> = Vec::with_capacity(frames);
    for (t, a) in target.iter().enumerate() {
        for j in &mut jitter {
            *j = 0.95 * *j + 0.02 * gauss(&mut rng);
        }
        let sit_amount = (a[1] / 1.55).clamp(0.0, 1.0);
        let g = 0.5 + 0.5 * (gesture_rate * t as f64 + phase).sin();
        let (raise, elbow) = (
            0.1 + 0.4 * sit_amount + 0.3 * g,
            0.2 + 0.8 * sit_amount + 0.6 * g,
        );
        let mut k = kinect_pose(
            a[0] + jitter[0],
            a[1] + jitter[1],
            a[2] + jitter[2],
            raise,
            elbow,
            legs,
            spread,
        );
        for q in k.iter_mut().skip(1) {
            for c in q.iter_mut() {
                *c += 0.01 * gauss(&mut rng);
            }
        }
        k[kinect::SPINE_MID] = [0.0; 3];
        let ankles = (k[kinect::ANKLE_LEFT][2] + k[kinect::ANKLE_RIGHT][2]) / 2.0;
        heights.push(-ankles);
        seated.push(sit_amount);
        poses.push(PersonCentricPose::new(match capture {
            Capture::Kinect => k,
            Capture::Panoptic => panoptic_pose(&k),
        }));
        // The pairwise homography of motion t-1 -> t (identity before the first frame).
        if t == 0 {
            hs.push([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
            continue;
        }
        let amp = 0.6 - 0.4 * sit_amount;
        sway = 0.8 * sway + amp * gauss(&mut rng);
        let v = heights[t] - heights[t - 1];
        let r = 0.005 * gauss(&mut rng);
        let s = 0.01 * gauss(&mut rng);
        let tx = sway;
        let ty = 20.0 * v + 0.1 * gauss(&mut rng);
        let px = 0.001 * gauss(&mut rng);
        let py = 0.004 * seated[t] + 0.001 * gauss(&mut rng);
        // column-major, H11 = 1
        hs.push([1.0, r, px, -r, 1.0 + s, py, tx, ty, 1.0]);
    }
    let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let homography: Vec<Vec<f64>> = (0..frames)
        .map(|t| {
            let mut m = Vec::with_capacity(135);
            for back in (0..15).rev() {
                let h = if t >= back { &hs[t - back] } else { &identity };
                m.extend_from_slice(h);
            }
            m
        })
        .collect();
    let scene_feats = scene.then(|| {
        (0..frames)
            .map(|t| {
                let squat = matches!(label[t], Some(Posture::Squat)) as u8 as f64;
                let mut v = vec![
                    (seated[t] + 0.15 * gauss(&mut rng)) as f32,
                    (squat + 0.15 * gauss(&mut rng)) as f32,
                ];
                v.extend((2..SCENE_DIM).map(|_| gauss(&mut rng) as f32));
                v
            })
            .collect::<Vec<_>>()
    });
    let scale = match capture {
        Capture::Kinect => 0.1,
        Capture::Panoptic => 35.0,
    };
    let released = poses
        .iter()
        .map(|p| person_centric_to_released(capture, p, scale))
        .collect();
    let keypoints = (0..frames)
        .map(|t| KeypointsMsg {
            frame: t as u32 + 1,
            image_width: 224,
            image_height: 224,
            people: Some(0),
            chosen: None,
            keypoints: vec![0.0; 75],
        })
        .collect();
    let meta = SequenceMeta {
        sequence: name.to_string(),
        capture,
        activity: Activity::Conversation,
        frames: frames as u32,
        fps: 30.0,
        image_width: 224,
        image_height: 224,
        has_interactee_3d: false,
        has_images: false,
        homography_layout: "synthetic".into(),
        scene_extractor: scene.then(|| "synthetic".to_string()),
        scene_dim: scene.then_some(SCENE_DIM as u32),
        openpose_scale: "pixels".into(),
        wearer: None,
        source_hashes: BTreeMap::new(),
        warnings: vec![],
        tool_version: you2me_core::TOOL_VERSION.into(),
        sync: None,
        levelled: None,
    };
    let seq = SequenceData {
        meta,
        wearer_released: released,
        wearer_confidence: None,
        wearer_pc: poses,
        body_frames: vec![None; frames],
        interactee_released: None,
        keypoints,
        homography,
        scene: scene_feats,
        first_frame: 0,
    };
    Synth {
        seq,
        posture: label,
    }
}

/// Mean joint distance over `joints`, averaged over frames.
pub fn mean_error(
    pred: &[PersonCentricPose],
    truth: &[PersonCentricPose],
    joints: &[usize],
) -> f64 {
    let mut s = 0.0;
    let mut n = 0usize;
    for (p, t) in pred.iter().zip(truth) {
        for &j in joints {
            s += you2me_core::skeleton::dist(p[j], t[j]);
            n += 1;
        }
    }
    s / n.max(1) as f64
}
