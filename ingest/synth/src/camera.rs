//! The chest camera and the homography conventions of the release.
//!
//! Pixel convention everywhere: 0-based, pixel centres at integer coordinates, x to the right,
//! y down; an image of width W spans [-0.5, W - 0.5]. Camera frame: OpenCV (x right, y down,
//! z forward).
//!
//! The feature pipeline of the release resizes each frame to 100x100 and mirrors it left-right
//! before computing flow and homographies. A centre-aligned resize maps x to
//! `(x + 0.5) * 100 / W - 0.5`, so the 100x100 intrinsics are the frame's with that map
//! applied; mirroring maps x to `99 - x`, i.e. conjugation of H by
//! `M = [[-1, 0, 99], [0, 1, 0], [0, 0, 1]]`.

use crate::body::{Body, V3};
use nalgebra::Matrix3;
use serde::Serialize;

/// Horizontal (= vertical, square image) field of view of the GoPro-like chest camera.
pub const HFOV_DEG: f64 = 110.0;

/// Side of the feature pipeline's image.
pub const FEATURE_SIZE: u32 = 100;

/// Pinhole intrinsics (no distortion).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The chest camera for a square `size` x `size` image: fx = (size / 2) / tan(HFOV / 2),
    /// principal point at the image centre ((size - 1) / 2 in the 0-based convention).
    pub fn chest(size: u32) -> Intrinsics {
        let f = (size as f64 / 2.0) / (HFOV_DEG.to_radians() / 2.0).tan();
        let c = (size as f64 - 1.0) / 2.0;
        Intrinsics {
            width: size,
            height: size,
            fx: f,
            fy: f,
            cx: c,
            cy: c,
        }
    }

    /// The same camera seen through a centre-aligned resize to `w` x `h`.
    pub fn resized(&self, w: u32, h: u32) -> Intrinsics {
        let sx = w as f64 / self.width as f64;
        let sy = h as f64 / self.height as f64;
        Intrinsics {
            width: w,
            height: h,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: (self.cx + 0.5) * sx - 0.5,
            cy: (self.cy + 0.5) * sy - 0.5,
        }
    }

    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    pub fn k_inv(&self) -> Matrix3<f64> {
        Matrix3::new(
            1.0 / self.fx,
            0.0,
            -self.cx / self.fx,
            0.0,
            1.0 / self.fy,
            -self.cy / self.fy,
            0.0,
            0.0,
            1.0,
        )
    }

    /// Pixel of a camera-frame point (None behind the camera).
    pub fn project(&self, p: V3) -> Option<[f64; 2]> {
        if p.z <= 1e-9 {
            return None;
        }
        Some([self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy])
    }

    pub fn in_image(&self, uv: [f64; 2]) -> bool {
        uv[0] >= 0.0
            && uv[1] >= 0.0
            && uv[0] <= self.width as f64 - 1.0
            && uv[1] <= self.height as f64 - 1.0
    }
}

/// Pose of a camera: `r_wc` has the camera's x (right), y (down), z (forward) axes as columns
/// in world coordinates.
#[derive(Debug, Clone, Copy)]
pub struct CameraPose {
    pub origin: V3,
    pub r_wc: Matrix3<f64>,
}

impl CameraPose {
    /// The chest camera of a wearer: between SpineMid and SpineShoulder (60 % of the way up),
    /// 11 cm (scaled by body size) in front of the spine, looking along the trunk's forward
    /// direction with the trunk's up as image up; it rolls and pitches with the trunk.
    pub fn chest(body: &Body, scale: f64) -> CameraPose {
        let l = body.trunk.column(0).into_owned();
        let u = body.trunk.column(1).into_owned();
        let f = body.trunk.column(2).into_owned();
        let origin = body.spine_mid * 0.4 + body.spine_shoulder * 0.6 + f * (0.11 * scale);
        CameraPose {
            origin,
            r_wc: Matrix3::from_columns(&[-l, -u, f]),
        }
    }

    pub fn to_cam(&self, p: V3) -> V3 {
        self.r_wc.transpose() * (p - self.origin)
    }
}

/// The mirror of the 100x100 feature image (0-based x -> 99 - x).
pub fn mirror_100() -> Matrix3<f64> {
    let m = FEATURE_SIZE as f64 - 1.0;
    Matrix3::new(-1.0, 0.0, m, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)
}

/// A frame pixel in the mirrored 100x100 feature image.
pub fn to_feature_pixel(intr: &Intrinsics, uv: [f64; 2]) -> [f64; 2] {
    let n = FEATURE_SIZE as f64;
    let x = (uv[0] + 0.5) * n / intr.width as f64 - 0.5;
    let y = (uv[1] + 0.5) * n / intr.height as f64 - 0.5;
    [n - 1.0 - x, y]
}

/// The infinite homography between two camera orientations, in the mirrored 100x100 feature
/// image, divided by H11: maps a feature pixel of the earlier frame to the later one.
/// `H = M K100 R_rel K100^-1 M` with `R_rel = R_next^T R_prev` (camera prev -> camera next).
pub fn pairwise_homography(
    intr: &Intrinsics,
    prev: &Matrix3<f64>,
    next: &Matrix3<f64>,
) -> Matrix3<f64> {
    let k100 = intr.resized(FEATURE_SIZE, FEATURE_SIZE);
    let r_rel = next.transpose() * prev;
    let m = mirror_100();
    let h = m * k100.k() * r_rel * k100.k_inv() * m;
    let h11 = h[(0, 0)];
    if h11.abs() > 1e-12 {
        h / h11
    } else {
        h
    }
}

/// Apply a homography to a point.
pub fn apply_h(h: &Matrix3<f64>, p: [f64; 2]) -> [f64; 2] {
    let v = h * V3::new(p[0], p[1], 1.0);
    [v.x / v.z, v.y / v.z]
}

/// The 135-number stack used by frame `t` (1-based): pairwise homographies of the motions
/// (t-15 -> t-14) ... (t-1 -> t), oldest first, identity for motions before frame 1, each
/// flattened column-major. `pairs[n - 1]` is the motion n -> n+1.
pub fn stack_135(pairs: &[Matrix3<f64>], t: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(135);
    for n in (t as i64 - 15)..=(t as i64 - 1) {
        let h = if n >= 1 {
            pairs
                .get(n as usize - 1)
                .copied()
                .unwrap_or_else(Matrix3::identity)
        } else {
            Matrix3::identity()
        };
        for c in 0..3 {
            for r in 0..3 {
                out.push(h[(r, c)]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::body::rot_y;

    #[test]
    fn pure_yaw_homography_matches_projection_in_mirrored_100() {
        let intr = Intrinsics::chest(227);
        // a camera looking along world +z, then yawed by 3 degrees about world up
        let base = Matrix3::from_columns(&[
            V3::new(-1.0, 0.0, 0.0),
            V3::new(0.0, -1.0, 0.0),
            V3::new(0.0, 0.0, 1.0),
        ]);
        let prev = base;
        let next = rot_y(3f64.to_radians()) * base;
        let origin = V3::new(0.3, 1.3, -0.2);
        let cam1 = CameraPose { origin, r_wc: prev };
        let cam2 = CameraPose { origin, r_wc: next };
        let h = pairwise_homography(&intr, &prev, &next);
        assert!((h[(0, 0)] - 1.0).abs() < 1e-12);
        let mut checked = 0;
        for &(x, y, z) in &[
            (0.5, 1.0, 3.0),
            (-1.0, 2.0, 2.0),
            (2.0, 0.2, 4.0),
            (0.0, 1.3, 1.5),
            (-0.4, 0.5, 6.0),
        ] {
            let p = V3::new(x, y, z);
            let (Some(a), Some(b)) = (intr.project(cam1.to_cam(p)), intr.project(cam2.to_cam(p)))
            else {
                continue;
            };
            let fa = to_feature_pixel(&intr, a);
            let fb = to_feature_pixel(&intr, b);
            let mapped = apply_h(&h, fa);
            assert!(
                (mapped[0] - fb[0]).abs() < 1e-9 && (mapped[1] - fb[1]).abs() < 1e-9,
                "{mapped:?} vs {fb:?}"
            );
            checked += 1;
        }
        assert!(checked >= 4);
        // Turning toward the camera's left (world yaw +) moves content right in the frame and
        // left in the mirrored feature image: tx < 0 there.
        let c = apply_h(&h, [49.5, 49.5]);
        assert!(c[0] < 49.5, "{c:?}");
    }

    #[test]
    fn stack_is_oldest_first_column_major_with_identity_padding() {
        let mut pairs = Vec::new();
        for n in 1..=20 {
            let mut m = Matrix3::identity();
            m[(0, 2)] = n as f64; // tx = pair index
            m[(1, 0)] = 0.5; // H21 distinguishes column- from row-major
            pairs.push(m);
        }
        let s = stack_135(&pairs, 2);
        assert_eq!(s.len(), 135);
        // frame 2: 14 identities then the motion 1 -> 2
        assert_eq!(&s[..9], &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        assert_eq!(&s[126..], &[1.0, 0.5, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0]);
        let s = stack_135(&pairs, 20);
        assert_eq!(s[6], 5.0); // oldest block: motion 5 -> 6
        assert_eq!(s[126 + 6], 19.0);
    }
}
