//! The kinematic skeleton: subjects (bone lengths), pose parameters, forward kinematics, and the
//! three joint sets (Kinect v2 25, Panoptic joints19, OpenPose BODY_25) read off one body.
//!
//! Internal world: metres, +y up, floor at y = 0. Body-local axes are (left, up, forward),
//! a right-handed triple, so a yaw `psi` maps local +z (forward) to world `(sin psi, 0, cos psi)`.
//!
//! Bone lengths are preserved by construction: every joint is its parent plus a constant length
//! times a unit direction, or a constant offset in a rigid frame (pelvis, trunk, head). The
//! trunk (SpineBase..SpineShoulder) is one rigid segment pivoting at SpineBase, and the head
//! pivots at SpineShoulder, so that even Panoptic's virtual links (Neck-BodyCenter, Neck-Nose)
//! keep constant lengths.

use nalgebra::{Matrix3, Vector3};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

pub type V3 = Vector3<f64>;

pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Reference height of the nominal proportions below.
const REF_HEIGHT: f64 = 1.75;

/// One person: constant bone lengths (metres).
#[derive(Debug, Clone, Serialize)]
pub struct Subject {
    pub height_m: f64,
    pub shoulder_width_m: f64,
    /// height / 1.75: the unit of motion templates and face offsets.
    pub scale: f64,
    pub ankle_height: f64,
    pub shank: f64,
    pub thigh: f64,
    pub hip_drop: f64,
    pub hip_half_width: f64,
    pub spine_lower: f64,
    pub spine_upper: f64,
    pub shoulder_drop: f64,
    pub neck: f64,
    pub head: f64,
    pub upper_arm: f64,
    pub forearm: f64,
    pub hand: f64,
    pub hand_tip: f64,
    pub thumb: f64,
    pub foot: f64,
}

impl Subject {
    /// A random adult: height 1.5-1.95 m, proportions scaled with height and jittered by ~3 %,
    /// shoulder width 0.33-0.40 m.
    pub fn sample<R: Rng>(rng: &mut R) -> Subject {
        let height: f64 = rng.random_range(1.5..1.95);
        let k = height / REF_HEIGHT;
        let jit = Normal::new(1.0, 0.03).expect("constant parameters");
        let mut seg = |base: f64| base * k * f64::clamp(jit.sample(rng), 0.92, 1.08);
        let ankle_height = seg(0.07);
        let shank = seg(0.43);
        let thigh = seg(0.43);
        let hip_drop = seg(0.03);
        let hip_half_width = seg(0.08);
        let spine_lower = seg(0.24);
        let spine_upper = seg(0.22);
        let shoulder_drop = seg(0.02);
        let neck = seg(0.08);
        let head = seg(0.12);
        let upper_arm = seg(0.29);
        let forearm = seg(0.25);
        let hand = seg(0.07);
        let hand_tip = seg(0.08);
        let thumb = seg(0.06);
        let foot = seg(0.13);
        let shoulder_width_m = (0.363 * k * jit.sample(rng)).clamp(0.33, 0.40);
        Subject {
            height_m: height,
            shoulder_width_m,
            scale: k,
            ankle_height,
            shank,
            thigh,
            hip_drop,
            hip_half_width,
            spine_lower,
            spine_upper,
            shoulder_drop,
            neck,
            head,
            upper_arm,
            forearm,
            hand,
            hand_tip,
            thumb,
            foot,
        }
    }
}

/// Pose parameters of one person at one instant (angles in radians).
#[derive(Debug, Clone, Copy, Default)]
pub struct PoseParams {
    /// Pelvis position on the floor plane (world x, z); its height follows from the legs.
    pub root_xz: [f64; 2],
    pub yaw: f64,
    /// Forward lean of the rigid trunk about SpineBase (positive = forward).
    pub lean: f64,
    /// Sideways lean (positive = toward the person's left).
    pub roll: f64,
    /// Trunk twist about the vertical relative to the pelvis.
    pub twist: f64,
    /// Head nod (positive = chin down) and turn.
    pub head_pitch: f64,
    pub head_yaw: f64,
    /// Wrist targets [left, right] in the trunk frame relative to SpineShoulder, in metres,
    /// with the lateral coordinate signed toward the hand's own side (+ = outward, 0 = body
    /// midline). Mirroring a person is swapping the two entries. Targets out of reach are
    /// clamped by the IK (the arm stretches toward them).
    pub hands: [[f64; 3]; 2],
    /// Per leg [left, right]: hip flexion, hip abduction (outward), knee flexion.
    pub legs: [[f64; 3]; 2],
}

/// All points of one posed body (world metres, y up). Index 0 = left, 1 = right.
#[derive(Debug, Clone)]
pub struct Body {
    pub spine_base: V3,
    pub spine_mid: V3,
    pub spine_shoulder: V3,
    pub neck: V3,
    pub head: V3,
    pub nose: V3,
    pub eye: [V3; 2],
    pub ear: [V3; 2],
    pub shoulder: [V3; 2],
    pub elbow: [V3; 2],
    pub wrist: [V3; 2],
    pub hand: [V3; 2],
    pub hand_tip: [V3; 2],
    pub thumb: [V3; 2],
    pub hip: [V3; 2],
    pub knee: [V3; 2],
    pub ankle: [V3; 2],
    pub foot: [V3; 2],
    pub heel: [V3; 2],
    pub big_toe: [V3; 2],
    pub small_toe: [V3; 2],
    /// Columns: left, up, forward of the trunk (the chest camera rides on it).
    pub trunk: Matrix3<f64>,
    /// Columns: left, up, forward of the head.
    pub head_rot: Matrix3<f64>,
}

fn side(i: usize) -> f64 {
    if i == 0 {
        1.0
    } else {
        -1.0
    }
}

/// Two-bone IK from shoulder `s` toward `target`: returns (elbow, wrist, bend direction).
/// Lengths are exact: |elbow - s| = a and |wrist - elbow| = b whatever the target.
fn two_bone(s: V3, target: V3, a: f64, b: f64, pole: V3) -> (V3, V3, V3) {
    let d_vec = target - s;
    let n = d_vec.norm();
    let u = if n > 1e-9 {
        d_vec / n
    } else {
        V3::new(0.0, -1.0, 0.0)
    };
    // A wrist never comes closer to its shoulder than ~30 % of the arm's reach: near the
    // shoulder the arm direction (and so the elbow) would swing wildly.
    let d = n.clamp(((a - b).abs() + 1e-3).max(0.3 * (a + b)), (a + b) * 0.9995);
    let cos_a = ((a * a + d * d - b * b) / (2.0 * a * d)).clamp(-1.0, 1.0);
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    let mut w = pole - u * pole.dot(&u);
    if w.norm() < 1e-6 {
        // pole parallel to the arm: any perpendicular will do
        let alt = if u.x.abs() < 0.9 { V3::x() } else { V3::z() };
        w = alt - u * alt.dot(&u);
    }
    let w = w.normalize();
    let elbow = s + (u * cos_a + w * sin_a) * a;
    let wrist = s + u * d;
    (elbow, wrist, w)
}

/// Forward kinematics.
pub fn pose_body(sub: &Subject, p: &PoseParams) -> Body {
    let k = sub.scale;
    let rp = rot_y(p.yaw);
    let rt = rp * rot_y(p.twist) * rot_x(p.lean) * rot_z(-p.roll);
    let rh = rt * rot_y(p.head_yaw) * rot_x(p.head_pitch);
    let up = V3::new(0.0, 1.0, 0.0);

    // Legs first, with the pelvis at height 0, to find where the floor is.
    let foot_local = V3::new(0.0, -0.3, 0.95).normalize();
    let mut hip = [V3::zeros(); 2];
    let mut knee = [V3::zeros(); 2];
    let mut ankle = [V3::zeros(); 2];
    let mut foot = [V3::zeros(); 2];
    let mut heel = [V3::zeros(); 2];
    let mut big_toe = [V3::zeros(); 2];
    let mut small_toe = [V3::zeros(); 2];
    for i in 0..2 {
        let s = side(i);
        let [flex, abd, kn] = p.legs[i];
        hip[i] = rp * V3::new(s * sub.hip_half_width, -sub.hip_drop, 0.0);
        let r_thigh = rp * rot_z(s * abd) * rot_x(-flex);
        let r_shank = r_thigh * rot_x(kn);
        knee[i] = hip[i] + r_thigh * V3::new(0.0, -sub.thigh, 0.0);
        ankle[i] = knee[i] + r_shank * V3::new(0.0, -sub.shank, 0.0);
        foot[i] = ankle[i] + r_shank * foot_local * sub.foot;
        heel[i] = ankle[i] + r_shank * V3::new(0.0, -0.05 * k, -0.06 * k);
        big_toe[i] = ankle[i] + r_shank * V3::new(-s * 0.025 * k, -0.06 * k, 0.17 * k);
        small_toe[i] = ankle[i] + r_shank * V3::new(s * 0.04 * k, -0.06 * k, 0.14 * k);
    }
    // Support: the lowest ankle rests at ankle height, the lowest toe point at ~3 cm.
    let mut lowest = f64::INFINITY;
    for i in 0..2 {
        lowest = lowest
            .min(ankle[i].y - sub.ankle_height)
            .min(foot[i].y - 0.03 * k);
    }
    let root = V3::new(p.root_xz[0], -lowest, p.root_xz[1]);
    for arr in [
        &mut hip,
        &mut knee,
        &mut ankle,
        &mut foot,
        &mut heel,
        &mut big_toe,
        &mut small_toe,
    ] {
        for v in arr.iter_mut() {
            *v += root;
        }
    }

    let spine_base = root;
    let spine_mid = spine_base + rt * V3::new(0.0, sub.spine_lower, 0.0);
    let spine_shoulder = spine_mid + rt * V3::new(0.0, sub.spine_upper, 0.0);
    let neck = spine_shoulder + rh * V3::new(0.0, sub.neck, 0.0);
    let head = spine_shoulder + rh * V3::new(0.0, sub.neck + sub.head, 0.012 * k);
    let nose = head + rh * V3::new(0.0, -0.02 * k, 0.10 * k);
    let eye = [
        head + rh * V3::new(0.032 * k, 0.015 * k, 0.085 * k),
        head + rh * V3::new(-0.032 * k, 0.015 * k, 0.085 * k),
    ];
    let ear = [
        head + rh * V3::new(0.075 * k, 0.0, 0.0),
        head + rh * V3::new(-0.075 * k, 0.0, 0.0),
    ];

    let mut shoulder = [V3::zeros(); 2];
    let mut elbow = [V3::zeros(); 2];
    let mut wrist = [V3::zeros(); 2];
    let mut hand = [V3::zeros(); 2];
    let mut hand_tip = [V3::zeros(); 2];
    let mut thumb = [V3::zeros(); 2];
    for i in 0..2 {
        let s = side(i);
        shoulder[i] =
            spine_shoulder + rt * V3::new(s * sub.shoulder_width_m / 2.0, -sub.shoulder_drop, 0.0);
        let h = p.hands[i];
        let target = spine_shoulder + rt * V3::new(s * h[0], h[1], h[2]);
        // Elbows bend down, out and back: the pole is far from every target the motion uses.
        let pole = rt * V3::new(s * 0.6, -0.5, -0.6);
        let (e, w, bend) = two_bone(shoulder[i], target, sub.upper_arm, sub.forearm, pole);
        elbow[i] = e;
        wrist[i] = w;
        let fore = (w - e).normalize();
        hand[i] = w + fore * sub.hand;
        hand_tip[i] = hand[i] + fore * sub.hand_tip;
        // The thumb sits on the side opposite the elbow's bend (forward for a hanging arm).
        let mut side_dir = -(bend - fore * bend.dot(&fore));
        if side_dir.norm() < 1e-6 {
            side_dir = rt * up;
        }
        let side_dir = side_dir.normalize();
        thumb[i] = w + (fore * 0.5 + side_dir * 0.866).normalize() * sub.thumb;
    }

    Body {
        spine_base,
        spine_mid,
        spine_shoulder,
        neck,
        head,
        nose,
        eye,
        ear,
        shoulder,
        elbow,
        wrist,
        hand,
        hand_tip,
        thumb,
        hip,
        knee,
        ankle,
        foot,
        heel,
        big_toe,
        small_toe,
        trunk: rt,
        head_rot: rh,
    }
}

fn a(v: V3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

impl Body {
    /// Kinect v2 JointType order, world metres.
    pub fn kinect25(&self) -> [[f64; 3]; 25] {
        [
            a(self.spine_base),
            a(self.spine_mid),
            a(self.neck),
            a(self.head),
            a(self.shoulder[0]),
            a(self.elbow[0]),
            a(self.wrist[0]),
            a(self.hand[0]),
            a(self.shoulder[1]),
            a(self.elbow[1]),
            a(self.wrist[1]),
            a(self.hand[1]),
            a(self.hip[0]),
            a(self.knee[0]),
            a(self.ankle[0]),
            a(self.foot[0]),
            a(self.hip[1]),
            a(self.knee[1]),
            a(self.ankle[1]),
            a(self.foot[1]),
            a(self.spine_shoulder),
            a(self.hand_tip[0]),
            a(self.thumb[0]),
            a(self.hand_tip[1]),
            a(self.thumb[1]),
        ]
    }

    /// Panoptic joints19 order, world metres (y up; conversion to the Panoptic frame is
    /// separate). Panoptic Neck is SpineShoulder and BodyCenter is SpineBase.
    pub fn panoptic19(&self) -> [[f64; 3]; 19] {
        [
            a(self.spine_shoulder),
            a(self.nose),
            a(self.spine_base),
            a(self.shoulder[0]),
            a(self.elbow[0]),
            a(self.wrist[0]),
            a(self.hip[0]),
            a(self.knee[0]),
            a(self.ankle[0]),
            a(self.shoulder[1]),
            a(self.elbow[1]),
            a(self.wrist[1]),
            a(self.hip[1]),
            a(self.knee[1]),
            a(self.ankle[1]),
            a(self.eye[0]),
            a(self.ear[0]),
            a(self.eye[1]),
            a(self.ear[1]),
        ]
    }

    /// OpenPose BODY_25 order, world metres.
    pub fn body25(&self) -> [V3; 25] {
        let mid_hip = (self.hip[0] + self.hip[1]) * 0.5;
        [
            self.nose,
            self.spine_shoulder,
            self.shoulder[1],
            self.elbow[1],
            self.wrist[1],
            self.shoulder[0],
            self.elbow[0],
            self.wrist[0],
            mid_hip,
            self.hip[1],
            self.knee[1],
            self.ankle[1],
            self.hip[0],
            self.knee[0],
            self.ankle[0],
            self.eye[1],
            self.eye[0],
            self.ear[1],
            self.ear[0],
            self.big_toe[0],
            self.small_toe[0],
            self.heel[0],
            self.big_toe[1],
            self.small_toe[1],
            self.heel[1],
        ]
    }

    pub fn forward(&self) -> V3 {
        self.trunk.column(2).into_owned()
    }

    /// Unit directions of the upper arms and forearms in the trunk frame (12 numbers): the
    /// arm's joint angles in a form free of gimbal wrap-around.
    pub fn arm_directions(&self) -> [f64; 12] {
        let inv = self.trunk.transpose();
        let mut out = [0.0; 12];
        for i in 0..2 {
            let up = inv * (self.elbow[i] - self.shoulder[i]).normalize();
            let fo = inv * (self.wrist[i] - self.elbow[i]).normalize();
            out[6 * i..6 * i + 3].copy_from_slice(&[up.x, up.y, up.z]);
            out[6 * i + 3..6 * i + 6].copy_from_slice(&[fo.x, fo.y, fo.z]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use you2me_core::skeleton::{dist, JointSet};

    fn standing() -> PoseParams {
        PoseParams {
            hands: [[0.22, -0.52, 0.03]; 2],
            legs: [[0.05, 0.03, 0.07]; 2],
            ..Default::default()
        }
    }

    #[test]
    fn standing_body_is_upright_human_and_oriented() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let sub = Subject::sample(&mut rng);
        let b = pose_body(&sub, &standing());
        let k = b.kinect25();
        // head above pelvis above knees; height plausible
        assert!(k[3][1] > k[0][1] && k[0][1] > k[13][1]);
        let top = k[3][1] + 0.12 * sub.scale;
        assert!(
            (top - sub.height_m).abs() < 0.12,
            "top {top} vs height {}",
            sub.height_m
        );
        // yaw 0: forward is +z, left is +x
        assert!(k[4][0] > k[8][0], "left shoulder at +x");
        assert!(k[15][2] > k[14][2], "feet point forward");
        assert!(b.nose.z > b.head.z, "nose in front");
        assert!(k[22][2] > k[6][2], "thumbs forward for hanging arms");
        let sw = you2me_core::skeleton::shoulder_width(JointSet::Kinect25, &k);
        assert!((sw - sub.shoulder_width_m).abs() < 1e-12);
        // feet on the floor
        assert!((k[14][1] - sub.ankle_height).abs() < 0.02);
    }

    #[test]
    fn hands_reach_their_targets_and_bones_keep_length() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let sub = Subject::sample(&mut rng);
        let mut p = standing();
        p.hands = [[0.02, -0.25, 0.28]; 2]; // clap in front of the chest
        p.lean = 0.2;
        p.yaw = 0.7;
        let b = pose_body(&sub, &p);
        let gap = (b.wrist[0] - b.wrist[1]).norm();
        assert!(gap < 0.06, "hands meet, gap {gap}");
        for set in [JointSet::Kinect25, JointSet::Panoptic19] {
            let ref_body = pose_body(&sub, &standing());
            let (x, y): (Vec<[f64; 3]>, Vec<[f64; 3]>) = match set {
                JointSet::Kinect25 => (b.kinect25().to_vec(), ref_body.kinect25().to_vec()),
                _ => (b.panoptic19().to_vec(), ref_body.panoptic19().to_vec()),
            };
            for &(i, j) in set.bones() {
                let l1 = dist(x[i], x[j]);
                let l2 = dist(y[i], y[j]);
                assert!((l1 - l2).abs() < 1e-9, "{set:?} bone {i}-{j}: {l1} vs {l2}");
            }
        }
    }
}
