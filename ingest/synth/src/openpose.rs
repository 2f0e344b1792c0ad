//! A simulated OpenPose: the interactee's BODY_25 joints projected into the chest camera, with
//! the failure modes a real detector has on ego video.

use crate::body::Body;
use crate::camera::{CameraPose, Intrinsics};
use crate::num::join_g_comma;
use crate::render::{occluded, Prim};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

/// Detector noise model.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct DetectorNoise {
    /// Probability that a visible keypoint is missed (written as 0,0,0).
    pub miss_rate: f64,
    /// Probability that a frame with a visible interactee has no detection at all.
    pub drop_rate: f64,
    /// Probability of an extra low-confidence false positive in a frame.
    pub spurious_rate: f64,
    /// The detector's resolution floor: per-axis standard deviation of every keypoint's
    /// position noise in pixels, whatever the person's size in the image.
    pub pixel_sigma: f64,
    /// The size-relative part of the noise, in units of COCO's per-keypoint spreads: keypoint
    /// j gets a per-axis standard deviation of `body_sigma` x `COCO_SIGMA[j]` x the person's
    /// scale in pixels (the square root of their silhouette's area, as COCO's OKS takes it),
    /// combined with the floor in quadrature. 1 is a detector as consistent as COCO's human
    /// annotators. Relative to the person, the noise grows with distance: the floor stays
    /// while the person shrinks.
    pub body_sigma: f64,
    /// Probability that a detection has the interactee's left and right exchanged (every
    /// BODY_25 pair at once), drawn per frame as OpenPose decides per frame. (The generator's
    /// interactee always faces the wearer, where such swaps are rare; from behind they
    /// would be near a coin toss.)
    pub swap_rate: f64,
    /// Whether the wearer's own arms and legs hide the interactee's keypoints behind them (as
    /// they hide them from a real detector). The hidden keypoints tell where the wearer's
    /// hands are even when the two people move independently, so `false` is the control
    /// that isolates the interaction signal in o_t.
    pub self_occlusion: bool,
}

impl Default for DetectorNoise {
    fn default() -> Self {
        DetectorNoise {
            miss_rate: 0.10,
            drop_rate: 0.03,
            spurious_rate: 0.02,
            pixel_sigma: 1.0,
            body_sigma: 1.0,
            swap_rate: 0.03,
            self_occlusion: true,
        }
    }
}

/// COCO's per-keypoint standard deviations of human annotations, relative to the object's
/// scale (the `sigmas` of the COCO keypoint evaluation: nose 0.026, eyes 0.025, ears 0.035,
/// shoulders 0.079, elbows 0.072, wrists 0.062, hips 0.107, knees 0.087, ankles 0.089), in
/// BODY_25's order. BODY_25's neck takes the shoulders' value, its mid-hip the hips', its toes
/// and heels the ankles'.
pub const COCO_SIGMA: [f64; 25] = [
    0.026, 0.079, 0.079, 0.072, 0.062, 0.079, 0.072, 0.062, 0.107, 0.107, 0.087, 0.089, 0.107,
    0.087, 0.089, 0.025, 0.025, 0.035, 0.035, 0.089, 0.089, 0.089, 0.089, 0.089, 0.089,
];

/// A standing adult's silhouette area is about (0.43 height)^2 (a frontal projected area of
/// about 0.57 m^2 at 1.75 m), so the OKS scale of a person is this fraction of their height.
pub const SCALE_PER_HEIGHT: f64 = 0.43;

/// Minimum number of keypoints inside the image for OpenPose to report a person.
const MIN_VISIBLE: usize = 5;

/// The OpenPose output of one frame plus what happened, for the truth file and tests.
#[derive(Debug, Clone, Default)]
pub struct Detection {
    /// Each person: 75 numbers (x, y, c) in pixels.
    pub people: Vec<Vec<f64>>,
    /// Index of the interactee in `people`, if detected.
    pub interactee: Option<usize>,
    /// Interactee keypoints that were in view, not hidden behind the wearer's limbs, and (for
    /// the face points) facing the camera.
    pub visible: usize,
    /// Of those, how many the detector missed.
    pub missed: usize,
    pub dropped: bool,
    pub spurious: bool,
    /// The interactee's left and right were exchanged.
    pub swapped: bool,
}

/// BODY_25's (right, left) pairs: shoulder, elbow, wrist, hip, knee, ankle, eye, ear, big
/// toe, small toe, heel.
const LEFT_RIGHT: [(usize, usize); 11] = [
    (2, 5),
    (3, 6),
    (4, 7),
    (9, 12),
    (10, 13),
    (11, 14),
    (15, 16),
    (17, 18),
    (22, 19),
    (23, 20),
    (24, 21),
];

/// Detect the interactee `body` (of height `height_m`) in the frame of `cam`; `occluders` (the
/// wearer's own limbs) hide the keypoints behind them unless `noise.self_occlusion` is off.
pub fn detect<R: Rng>(
    rng: &mut R,
    body: &Body,
    height_m: f64,
    cam: &CameraPose,
    intr: &Intrinsics,
    noise: &DetectorNoise,
    occluders: &[Prim],
) -> Detection {
    let pts = body.body25();
    let head_fwd = body.head_rot.column(2).into_owned();
    let to_cam_dir = cam.origin - body.head;
    let face_visible = head_fwd.dot(&to_cam_dir) > 0.0;
    let mut proj: Vec<Option<[f64; 2]>> = Vec::with_capacity(25);
    // per-axis noise of each keypoint in pixels, from the person's scale at that keypoint's depth
    let mut sigma = [0.0; 25];
    for (j, p) in pts.iter().enumerate() {
        let pc = cam.to_cam(*p);
        let scale_px = intr.fx * SCALE_PER_HEIGHT * height_m / pc.z.max(0.1);
        sigma[j] = noise
            .pixel_sigma
            .hypot(noise.body_sigma * COCO_SIGMA[j] * scale_px);
        let mut uv = if pc.z > 0.1 {
            intr.project(pc).filter(|uv| intr.in_image(*uv))
        } else {
            None
        };
        if noise.self_occlusion && uv.is_some_and(|uv| occluded(occluders, cam, intr, uv, pc.z)) {
            uv = None;
        }
        // nose and eyes (BODY_25 0, 15, 16) vanish when the face is turned away
        if matches!(j, 0 | 15 | 16) && !face_visible {
            uv = None;
        }
        proj.push(uv);
    }
    let visible = proj.iter().filter(|p| p.is_some()).count();
    let mut det = Detection::default();
    // Draw every random number unconditionally, so the stream does not depend on branches.
    let drop_draw: f64 = rng.random_range(0.0..1.0);
    let spur_draw: f64 = rng.random_range(0.0..1.0);
    let swap_draw: f64 = rng.random_range(0.0..1.0);
    let px = Normal::new(0.0, 1.0).expect("constant parameters");
    let conf = Normal::new(0.75, 0.12).expect("constant parameters");
    let mut kp = vec![0.0; 75];
    let mut missed = 0;
    for (j, uv) in proj.iter().enumerate() {
        let miss: f64 = rng.random_range(0.0..1.0);
        let (dx, dy, c): (f64, f64, f64) = (
            sigma[j] * px.sample(rng),
            sigma[j] * px.sample(rng),
            conf.sample(rng),
        );
        if let Some(uv) = uv {
            if miss < noise.miss_rate {
                missed += 1;
                continue;
            }
            let x = (uv[0] + dx).clamp(0.0, intr.width as f64 - 1.0);
            let y = (uv[1] + dy).clamp(0.0, intr.height as f64 - 1.0);
            kp[3 * j] = x;
            kp[3 * j + 1] = y;
            kp[3 * j + 2] = c.clamp(0.05, 0.98);
        }
    }
    if swap_draw < noise.swap_rate {
        det.swapped = true;
        for (r, l) in LEFT_RIGHT {
            for k in 0..3 {
                kp.swap(3 * r + k, 3 * l + k);
            }
        }
    }
    if visible >= MIN_VISIBLE {
        det.visible = visible;
        if drop_draw < noise.drop_rate {
            det.dropped = true;
        } else {
            det.missed = missed;
            det.people.push(kp);
            det.interactee = Some(0);
        }
    }
    // A false positive: a few scattered low-confidence keypoints, listed first half the time.
    let first: f64 = rng.random_range(0.0..1.0);
    let centre = [
        rng.random_range(0.0..intr.width as f64),
        rng.random_range(0.0..intr.height as f64),
    ];
    let mut ghost = vec![0.0; 75];
    let n_kp = rng.random_range(3..9);
    for _ in 0..n_kp {
        let j = rng.random_range(0..25usize);
        ghost[3 * j] =
            (centre[0] + rng.random_range(-20.0..20.0)).clamp(0.0, intr.width as f64 - 1.0);
        ghost[3 * j + 1] =
            (centre[1] + rng.random_range(-30.0..30.0)).clamp(0.0, intr.height as f64 - 1.0);
        ghost[3 * j + 2] = rng.random_range(0.05..0.3);
    }
    if spur_draw < noise.spurious_rate && !det.dropped {
        det.spurious = true;
        if first < 0.5 {
            det.people.insert(0, ghost);
            det.interactee = det.interactee.map(|i| i + 1);
        } else {
            det.people.push(ghost);
        }
    }
    det
}

/// The keypoints JSON of one frame, in OpenPose 1.3's shape (one line).
pub fn keypoints_json(det: &Detection) -> String {
    let mut s = String::from("{\"version\":1.3,\"people\":[");
    for (i, p) in det.people.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str("{\"person_id\":[-1],\"pose_keypoints_2d\":[");
        s.push_str(&join_g_comma(p.iter().copied(), 6));
        s.push_str(
            "],\"face_keypoints_2d\":[],\"hand_left_keypoints_2d\":[],\"hand_right_keypoints_2d\":[],\
             \"pose_keypoints_3d\":[],\"face_keypoints_3d\":[],\"hand_left_keypoints_3d\":[],\
             \"hand_right_keypoints_3d\":[]}",
        );
    }
    s.push_str("]}\n");
    s
}

/// The interactee's arm keypoints (BODY_25 shoulders, elbows, wrists) relative to the neck and
/// divided by the neck-to-mid-hip length in pixels: a pose description free of where the person
/// is in the image and how far away. `None` per undetected joint; `None` overall without a
/// neck or mid-hip. Used by the coupling test.
#[cfg(test)]
pub fn arm_keypoints(kp: &[f64]) -> Option<Vec<Option<[f64; 2]>>> {
    let get = |j: usize| (kp[3 * j + 2] > 0.0).then(|| [kp[3 * j], kp[3 * j + 1]]);
    let neck = get(1)?;
    let hip = get(8)?;
    let torso = ((neck[0] - hip[0]).powi(2) + (neck[1] - hip[1]).powi(2)).sqrt();
    if torso < 1.0 {
        return None;
    }
    Some(
        [2, 3, 4, 5, 6, 7]
            .iter()
            .map(|&j| get(j).map(|p| [(p[0] - neck[0]) / torso, (p[1] - neck[1]) / torso]))
            .collect(),
    )
}
