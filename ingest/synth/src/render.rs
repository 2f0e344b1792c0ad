//! Rendering of the ego frames: a procedurally textured room by per-pixel ray casting, then the
//! people as thick limbs (OpenCV lines, circles, polygons) in depth order, then JPEG.
//!
//! Textures are analytically pre-filtered by the pixel footprint (distance / focal length /
//! obliquity), so distant checkers and stripes fade to their mean instead of aliasing into
//! flicker: optical flow on the frames then reflects the camera motion.

use crate::body::{Body, V3};
use crate::camera::{CameraPose, Intrinsics};
use crate::furniture::{self, Block};
use opencv::core::{self, Mat, Point, Scalar, Vector};
use opencv::prelude::*;
use opencv::{imgcodecs, imgproc};
use rand::Rng;
use rayon::prelude::*;

/// Room half extents (x, z) and height, metres. The room is centred on the world origin.
pub const ROOM_HALF: f64 = 4.0;
pub const ROOM_HEIGHT: f64 = 3.0;

#[derive(Debug, Clone, Copy)]
struct Poster {
    wall: usize,
    u0: f64,
    u1: f64,
    v0: f64,
    v1: f64,
    col: [f64; 3],
}

/// A room's look, drawn once per recording session.
#[derive(Debug, Clone)]
pub struct Room {
    seed: u32,
    floor: [[f64; 3]; 2],
    tile: f64,
    ceiling: [f64; 3],
    wall_style: [u8; 4],
    wall_col: [[f64; 3]; 4],
    wall_col2: [[f64; 3]; 4],
    period: [f64; 4],
    posters: Vec<Poster>,
    furniture: Vec<Block>,
}

pub(crate) fn colour<R: Rng>(rng: &mut R, lo: f64, hi: f64) -> [f64; 3] {
    [
        rng.random_range(lo..hi),
        rng.random_range(lo..hi),
        rng.random_range(lo..hi),
    ]
}

impl Room {
    pub fn random<R: Rng>(rng: &mut R) -> Room {
        let mut posters = Vec::new();
        for wall in 0..4 {
            let n = rng.random_range(1..4);
            for _ in 0..n {
                let u0 = rng.random_range(-3.5..2.5);
                let v0 = rng.random_range(0.6..1.8);
                posters.push(Poster {
                    wall,
                    u0,
                    u1: u0 + rng.random_range(0.4..1.2),
                    v0,
                    v1: v0 + rng.random_range(0.3..0.9),
                    col: colour(rng, 20.0, 235.0),
                });
            }
        }
        let mut wall_style = [0u8; 4];
        for s in wall_style.iter_mut() {
            *s = rng.random_range(0..4);
        }
        Room {
            seed: rng.random(),
            floor: [colour(rng, 60.0, 200.0), colour(rng, 30.0, 120.0)],
            tile: rng.random_range(0.4..0.8),
            ceiling: colour(rng, 190.0, 240.0),
            wall_style,
            wall_col: [
                colour(rng, 90.0, 230.0),
                colour(rng, 90.0, 230.0),
                colour(rng, 90.0, 230.0),
                colour(rng, 90.0, 230.0),
            ],
            wall_col2: [
                colour(rng, 30.0, 160.0),
                colour(rng, 30.0, 160.0),
                colour(rng, 30.0, 160.0),
                colour(rng, 30.0, 160.0),
            ],
            period: [
                rng.random_range(0.2..0.6),
                rng.random_range(0.2..0.6),
                rng.random_range(0.2..0.6),
                rng.random_range(0.2..0.6),
            ],
            posters,
            furniture: furniture::random(rng),
        }
    }

    /// Colour (BGR, 0..255) of the surface point `p` on `face`, seen with footprint `fp` (m).
    fn shade(&self, face: usize, p: V3, fp: f64) -> [f64; 3] {
        match face {
            0 => {
                let (x, z) = (p.x / self.tile, p.z / self.tile);
                let c = filtered_checker(x, z, fp / self.tile);
                let mut col = mix(self.floor[0], self.floor[1], c);
                let n = fbm(p.x * 1.7, p.z * 1.7, self.seed, fp * 1.7);
                let fine =
                    faded_vnoise(p.x * 9.0, p.z * 9.0, self.seed ^ 0x55, fade(fp, 1.0 / 9.0));
                let g = 0.8 + 0.3 * n + 0.15 * (fine - 0.5);
                for v in col.iter_mut() {
                    *v *= g;
                }
                col
            }
            1 => {
                let grid =
                    filtered_lines(p.x, 1.2, 0.05, fp).max(filtered_lines(p.z, 1.2, 0.05, fp));
                let mut col = self.ceiling;
                let n = fbm(p.x * 0.8, p.z * 0.8, self.seed ^ 0x1234, fp * 0.8);
                for v in col.iter_mut() {
                    *v *= (0.9 + 0.15 * n) * (1.0 - 0.5 * grid);
                }
                col
            }
            _ => {
                let wall = face - 2;
                // wall coordinates: u along the wall, v = height
                let u = if wall < 2 { p.z } else { p.x };
                let v = p.y;
                let style = self.wall_style[wall];
                let (a, b) = (self.wall_col[wall], self.wall_col2[wall]);
                let per = self.period[wall];
                let s = self.seed.wrapping_add(wall as u32 * 7919);
                let mut col = match style {
                    0 => {
                        // soft vertical stripes
                        let w = 0.5 + 0.5 * (std::f64::consts::TAU * u / per).sin() * fade(fp, per);
                        mix(a, b, w * 0.7)
                    }
                    1 => {
                        // bricks
                        let bh = 0.12;
                        let row = floor(v / bh);
                        let off = if (row as i64).rem_euclid(2) == 0 {
                            0.0
                        } else {
                            0.15
                        };
                        let mortar = filtered_lines(v, bh, 0.015, fp).max(filtered_lines(
                            u + off,
                            0.3,
                            0.015,
                            fp,
                        ));
                        let tint = hash01((u + off).div_euclid(0.3) as i32, row as i32, s);
                        let brick = mix(a, b, 0.3 + 0.4 * lerp_f(0.5, tint, fade(fp, 0.3)));
                        mix(brick, [200.0, 200.0, 200.0], mortar)
                    }
                    2 => {
                        // large blotches
                        let n = fbm(u * 0.9, v * 0.9, s, fp * 0.9);
                        mix(a, b, n)
                    }
                    _ => {
                        // horizontal bands and a wainscot
                        let w = 0.5
                            + 0.5
                                * (std::f64::consts::TAU * v / (per * 0.7)).sin()
                                * fade(fp, per * 0.7);
                        let c = mix(a, b, 0.4 * w);
                        if v < 0.9 {
                            mix(c, b, 0.6)
                        } else {
                            c
                        }
                    }
                };
                for po in &self.posters {
                    if po.wall == wall && u >= po.u0 && u <= po.u1 && v >= po.v0 && v <= po.v1 {
                        let n = faded_vnoise(u * 6.0, v * 6.0, s ^ 0x77, fade(fp, 1.0 / 6.0));
                        col = po.col;
                        for c in col.iter_mut() {
                            *c *= 0.85 + 0.3 * n;
                        }
                    }
                }
                // skirting board
                if v < 0.08 {
                    col = mix(col, [40.0, 40.0, 40.0], 0.8);
                }
                let n = fbm(u * 3.0, v * 3.0, s ^ 0x99, fp * 3.0);
                for c in col.iter_mut() {
                    *c *= 0.9 + 0.2 * n;
                }
                col
            }
        }
    }
}

pub(crate) fn lerp_f(a: f64, b: f64, s: f64) -> f64 {
    a + (b - a) * s
}

pub(crate) fn mix(a: [f64; 3], b: [f64; 3], s: f64) -> [f64; 3] {
    [
        lerp_f(a[0], b[0], s),
        lerp_f(a[1], b[1], s),
        lerp_f(a[2], b[2], s),
    ]
}

/// Contrast that survives a footprint `fp` for a pattern of period `per`.
pub(crate) fn fade(fp: f64, per: f64) -> f64 {
    (1.0 - 2.0 * fp / per).clamp(0.0, 1.0)
}

fn hash(x: i32, y: i32, s: u32) -> u32 {
    let mut h = (x as u32).wrapping_mul(0x8da6_b343)
        ^ (y as u32).wrapping_mul(0xd816_3841)
        ^ s.wrapping_mul(0xcb1a_b31f);
    h ^= h >> 13;
    h = h.wrapping_mul(0x5bd1_e995);
    h ^= h >> 15;
    h
}

pub(crate) fn hash01(x: i32, y: i32, s: u32) -> f64 {
    hash(x, y, s) as f64 / u32::MAX as f64
}

// Rendering is the synth's hot loop. On the x86-64 baseline `f64::floor` and `f64::round` are
// calls into libm; these inline versions give the same results for the finite values the
// renderer computes (up to the sign of a zero, which no pixel can see), so every frame stays
// byte-identical.

/// `x.floor()` for finite `x` of magnitude below 2^62 (a zero result may be +0.0 where std's is
/// -0.0).
#[inline]
pub(crate) fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x {
        t - 1.0
    } else {
        t
    }
}

/// `x.rem_euclid(1.0)` for finite `x` of magnitude below 2^62: both round the same exact value
/// (up to the sign of a zero).
#[inline]
fn fract_euclid(x: f64) -> f64 {
    x - floor(x)
}

/// `x.round().clamp(0.0, 255.0) as u8` for finite `x`: round half away from zero, exactly
/// (`c - trunc(c)` has no rounding error).
#[inline]
fn round_to_u8(x: f64) -> u8 {
    let c = x.clamp(0.0, 255.0);
    let t = c as u8;
    if c - t as f64 >= 0.5 {
        t + 1
    } else {
        t
    }
}

/// `lerp_f(0.5, vnoise(x, y, s), w)`: where the pattern has faded out (`w == 0`) the noise is
/// not evaluated, the result being 0.5 exactly either way.
#[inline]
fn faded_vnoise(x: f64, y: f64, s: u32, w: f64) -> f64 {
    if w == 0.0 {
        0.5
    } else {
        lerp_f(0.5, vnoise(x, y, s), w)
    }
}

/// Value noise in [0, 1], smooth (quintic interpolation).
fn vnoise(x: f64, y: f64, s: u32) -> f64 {
    let (xf, yf) = (floor(x), floor(y));
    let (xi, yi) = (xf as i32, yf as i32);
    let (fx, fy) = (x - xf, y - yf);
    let q = |t: f64| t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    let (ux, uy) = (q(fx), q(fy));
    let a = hash01(xi, yi, s);
    let b = hash01(xi + 1, yi, s);
    let c = hash01(xi, yi + 1, s);
    let d = hash01(xi + 1, yi + 1, s);
    lerp_f(lerp_f(a, b, ux), lerp_f(c, d, ux), uy)
}

/// Three octaves of value noise, octaves finer than the footprint fade to their mean.
pub(crate) fn fbm(x: f64, y: f64, s: u32, fp: f64) -> f64 {
    let mut sum = 0.0;
    let mut amp = 0.5;
    let mut f = 1.0;
    let mut norm = 0.0;
    for o in 0..3 {
        let w = fade(fp * f, 1.0);
        sum += amp * faded_vnoise(x * f, y * f, s.wrapping_add(o * 1013), w);
        norm += amp;
        amp *= 0.5;
        f *= 2.0;
    }
    sum / norm
}

/// Box-filtered checkerboard (unit tiles) with filter width `w` in tile units: 0 or 1 inside
/// tiles, 0.5 where the footprint covers many tiles.
fn filtered_checker(x: f64, z: f64, w: f64) -> f64 {
    let w = w.max(1e-4);
    let tri = |p: f64| {
        let f = |q: f64| (q / 2.0 - floor(q / 2.0) - 0.5).abs();
        2.0 * (f(p - 0.5 * w) - f(p + 0.5 * w)) / w
    };
    // tri() is the filtered integral of a +-1 square wave, in [-1, 1]
    let i = tri(x) * tri(z);
    0.5 - 0.5 * i
}

/// Coverage in [0, 1] of lines of width `width` every `period`, seen with footprint `fp`.
pub(crate) fn filtered_lines(x: f64, period: f64, width: f64, fp: f64) -> f64 {
    let d = (fract_euclid(x / period + 0.5) - 0.5).abs() * period;
    let fpw = fp.max(1e-4);
    let c = ((width / 2.0 - d) / fpw + 0.5).clamp(0.0, 1.0);
    let mean = width / period;
    lerp_f(c, mean, (fp / period * 2.0 - 0.5).clamp(0.0, 1.0))
}

/// Render the room (BGR bytes, row-major) as seen by `cam`.
pub fn render_room(room: &Room, cam: &CameraPose, intr: &Intrinsics, frame: u32) -> Vec<u8> {
    let w = intr.width as usize;
    let h = intr.height as usize;
    let mut buf = vec![0u8; w * h * 3];
    let r = cam.r_wc;
    let cx_col = r.column(0).into_owned();
    let cy_col = r.column(1).into_owned();
    let cz_col = r.column(2).into_owned();
    let o = cam.origin;
    let lamp = V3::new(0.0, ROOM_HEIGHT - 0.1, 0.0);
    let lo = [-ROOM_HALF, 0.0, -ROOM_HALF];
    let hi = [ROOM_HALF, ROOM_HEIGHT, ROOM_HALF];
    buf.par_chunks_mut(w * 3).enumerate().for_each(|(v, row)| {
        let b = (v as f64 - intr.cy) / intr.fy;
        let base = cy_col * b + cz_col;
        for u in 0..w {
            let a = (u as f64 - intr.cx) / intr.fx;
            let d = cx_col * a + base;
            // exit point of the ray from inside the box
            let mut t_best = f64::INFINITY;
            let mut face = 0usize;
            for axis in 0..3 {
                let di = d[axis];
                if di.abs() < 1e-12 {
                    continue;
                }
                let (bound, f) = if di > 0.0 {
                    (hi[axis], 2 * axis + 1)
                } else {
                    (lo[axis], 2 * axis)
                };
                let t = (bound - o[axis]) / di;
                if t > 0.0 && t < t_best {
                    t_best = t;
                    face = f;
                }
            }
            // faces: axis y -> 0 floor / 1 ceiling; x -> walls; z -> walls
            let (face_id, normal_comp) = match face {
                2 => (0usize, d.y),
                3 => (1, d.y),
                0 => (3, d.x),
                1 => (2, d.x),
                4 => (5, d.z),
                _ => (4, d.z),
            };
            let mut t = if t_best.is_finite() { t_best } else { 1.0 };
            // the nearest piece of furniture in front of the wall, if any
            let mut piece = None;
            for b in &room.furniture {
                if let Some((tb, axis, sign)) = furniture::enter(b, o, d) {
                    if tb < t {
                        t = tb;
                        piece = Some((b, axis, sign));
                    }
                }
            }
            let p = o + d * t;
            let dn = d.norm();
            let dist = t * dn;
            let normal_comp = piece.map_or(normal_comp, |(_, axis, _)| d[axis]);
            let cos_i = (normal_comp.abs() / dn).max(0.12);
            let fp = dist / (intr.fx * cos_i);
            let (col, face_gain) = match piece {
                Some((b, axis, sign)) => (furniture::shade(b, p, axis, sign, fp), 1.0),
                None => (
                    room.shade(face_id, p, fp),
                    match face_id {
                        0 => 0.95,
                        1 => 0.85,
                        2 | 3 => 0.92,
                        _ => 1.0,
                    },
                ),
            };
            let light = 0.55 + 0.6 / (1.0 + (p - lamp).norm_squared() / 9.0);
            let noise =
                (hash(u as i32, v as i32, frame.wrapping_mul(2_654_435_761)) % 7) as f64 - 3.0;
            for c in 0..3 {
                let val = col[c] * light * face_gain + noise;
                row[3 * u + c] = round_to_u8(val);
            }
        }
    });
    buf
}

/// Clothing and skin colours of one person (BGR).
#[derive(Debug, Clone, Copy)]
pub struct Look {
    pub shirt: [f64; 3],
    pub pants: [f64; 3],
    pub skin: [f64; 3],
    pub shoes: [f64; 3],
    pub hair: [f64; 3],
}

impl Look {
    pub fn random<R: Rng>(rng: &mut R) -> Look {
        let skins = [
            [150.0, 180.0, 230.0],
            [110.0, 150.0, 200.0],
            [70.0, 110.0, 160.0],
            [50.0, 75.0, 110.0],
        ];
        let hairs = [
            [20.0, 20.0, 25.0],
            [30.0, 60.0, 100.0],
            [90.0, 160.0, 200.0],
            [60.0, 60.0, 60.0],
        ];
        Look {
            shirt: colour(rng, 20.0, 240.0),
            pants: colour(rng, 20.0, 160.0),
            skin: skins[rng.random_range(0..skins.len())],
            shoes: colour(rng, 10.0, 80.0),
            hair: hairs[rng.random_range(0..hairs.len())],
        }
    }
}

/// A drawable part in world coordinates.
#[derive(Debug, Clone, Copy)]
pub enum Prim {
    /// `near`: clipping distance; the wearer's own limbs are cut at 15 cm so an arm sweeping
    /// past the lens does not blot out the frame.
    Limb {
        a: V3,
        b: V3,
        r: f64,
        col: [f64; 3],
        near: f64,
    },
    Blob {
        c: V3,
        r: f64,
        col: [f64; 3],
    },
    Quad {
        p: [V3; 4],
        col: [f64; 3],
    },
}

/// The parts of a body. With `own` (the wearer seen from its own chest camera) only the limbs
/// are drawn: the torso and head are behind the camera.
pub fn body_prims(b: &Body, look: &Look, own: bool, out: &mut Vec<Prim>) {
    let near = if own { NEAR_OWN } else { NEAR };
    let mut limb = |a: V3, bb: V3, r: f64, col: [f64; 3]| {
        out.push(Prim::Limb {
            a,
            b: bb,
            r,
            col,
            near,
        })
    };
    for i in 0..2 {
        limb(b.shoulder[i], b.elbow[i], 0.048, look.shirt);
        limb(b.elbow[i], b.wrist[i], 0.038, look.skin);
        limb(b.wrist[i], b.hand_tip[i], 0.035, look.skin);
        limb(b.hip[i], b.knee[i], 0.07, look.pants);
        limb(b.knee[i], b.ankle[i], 0.055, look.pants);
        limb(b.ankle[i], b.foot[i], 0.045, look.shoes);
    }
    if !own {
        limb(b.spine_base, b.spine_shoulder, 0.13, look.shirt);
        limb(b.spine_shoulder, b.neck, 0.05, look.skin);
        out.push(Prim::Quad {
            p: [b.shoulder[0], b.shoulder[1], b.hip[1], b.hip[0]],
            col: look.shirt,
        });
        // hair slightly behind the face, so a face turned away shows the hair
        let back = b.head - b.head_rot.column(2).into_owned() * 0.03
            + b.head_rot.column(1).into_owned() * 0.02;
        out.push(Prim::Blob {
            c: back,
            r: 0.105,
            col: look.hair,
        });
        out.push(Prim::Blob {
            c: b.head,
            r: 0.1,
            col: look.skin,
        });
    }
}

const NEAR: f64 = 0.05;
const NEAR_OWN: f64 = 0.15;
const SHIFT: i32 = 4;

fn to_point(uv: [f64; 2]) -> Point {
    let s = (1 << SHIFT) as f64;
    let cl = |x: f64| (x * s).round().clamp(-1.0e6, 1.0e6) as i32;
    Point::new(cl(uv[0]), cl(uv[1]))
}

fn scalar(col: [f64; 3], gain: f64) -> Scalar {
    Scalar::new(
        (col[0] * gain).clamp(0.0, 255.0),
        (col[1] * gain).clamp(0.0, 255.0),
        (col[2] * gain).clamp(0.0, 255.0),
        0.0,
    )
}

/// Draw the parts into `img` (far first), clipping at the near plane.
pub fn draw_prims(
    img: &mut Mat,
    prims: &[Prim],
    cam: &CameraPose,
    intr: &Intrinsics,
) -> opencv::Result<()> {
    let mut items: Vec<(f64, usize)> = Vec::with_capacity(prims.len());
    for (i, p) in prims.iter().enumerate() {
        let z = match p {
            Prim::Limb { a, b, .. } => (cam.to_cam(*a).z + cam.to_cam(*b).z) / 2.0,
            Prim::Blob { c, .. } => cam.to_cam(*c).z,
            Prim::Quad { p, .. } => p.iter().map(|q| cam.to_cam(*q).z).sum::<f64>() / 4.0,
        };
        items.push((z, i));
    }
    // far first; ties by index keep the order deterministic
    items.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
    let max_t = (intr.width.max(intr.height) * 2) as f64;
    for &(z, i) in &items {
        let gain = 1.0 - 0.15 * ((z - 1.0) / 3.0).clamp(0.0, 1.0);
        match prims[i] {
            Prim::Limb { a, b, r, col, near } => {
                let (mut pa, mut pb) = (cam.to_cam(a), cam.to_cam(b));
                if pa.z < near && pb.z < near {
                    continue;
                }
                if pa.z < near {
                    pa = pb + (pa - pb) * ((pb.z - near) / (pb.z - pa.z));
                } else if pb.z < near {
                    pb = pa + (pb - pa) * ((pa.z - near) / (pa.z - pb.z));
                }
                let (Some(ua), Some(ub)) = (intr.project(pa), intr.project(pb)) else {
                    continue;
                };
                // A limb is a tapered band with round ends, each end's width from its own
                // depth: a limb reaching past the lens then flares toward the image border
                // instead of becoming one huge uniform stroke.
                let ra = (r * intr.fx / pa.z).min(max_t);
                let rb = (r * intr.fx / pb.z).min(max_t);
                let c = scalar(col, gain);
                let (dx, dy) = (ub[0] - ua[0], ub[1] - ua[1]);
                let len = (dx * dx + dy * dy).sqrt();
                if len > 1e-6 {
                    let (nx, ny) = (-dy / len, dx / len);
                    let quad = Vector::<Point>::from_iter([
                        to_point([ua[0] + nx * ra, ua[1] + ny * ra]),
                        to_point([ub[0] + nx * rb, ub[1] + ny * rb]),
                        to_point([ub[0] - nx * rb, ub[1] - ny * rb]),
                        to_point([ua[0] - nx * ra, ua[1] - ny * ra]),
                    ]);
                    imgproc::fill_convex_poly(img, &quad, c, imgproc::LINE_AA, SHIFT)?;
                }
                for (uv, rr) in [(ua, ra), (ub, rb)] {
                    let rad = (rr * (1 << SHIFT) as f64).round().max(16.0) as i32;
                    imgproc::circle(img, to_point(uv), rad, c, -1, imgproc::LINE_AA, SHIFT)?;
                }
            }
            Prim::Blob { c, r, col } => {
                let pc = cam.to_cam(c);
                if pc.z < NEAR + r {
                    continue;
                }
                let Some(uc) = intr.project(pc) else { continue };
                let rad = (r * intr.fx / pc.z * (1 << SHIFT) as f64)
                    .round()
                    .clamp(1.0, max_t * 16.0) as i32;
                imgproc::circle(
                    img,
                    to_point(uc),
                    rad,
                    scalar(col, gain),
                    -1,
                    imgproc::LINE_AA,
                    SHIFT,
                )?;
            }
            Prim::Quad { p, col } => {
                let mut pts = Vector::<Point>::new();
                let mut ok = true;
                for q in p {
                    let pc = cam.to_cam(q);
                    match (pc.z >= NEAR).then(|| intr.project(pc)).flatten() {
                        Some(uv) => pts.push(to_point(uv)),
                        None => ok = false,
                    }
                }
                if ok {
                    imgproc::fill_convex_poly(
                        img,
                        &pts,
                        scalar(col, gain * 0.95),
                        imgproc::LINE_AA,
                        SHIFT,
                    )?;
                }
            }
        }
    }
    Ok(())
}

/// Whether pixel `uv` of a point at depth `z` is hidden behind one of the limbs in `prims`
/// (same clipping and widths as [`draw_prims`]). Used to hide the interactee's keypoints
/// behind the wearer's own arms and legs.
pub fn occluded(prims: &[Prim], cam: &CameraPose, intr: &Intrinsics, uv: [f64; 2], z: f64) -> bool {
    for p in prims {
        let Prim::Limb { a, b, r, near, .. } = *p else {
            continue;
        };
        let (mut pa, mut pb) = (cam.to_cam(a), cam.to_cam(b));
        if (pa.z < near && pb.z < near) || pa.z.min(pb.z) >= z {
            continue;
        }
        if pa.z < near {
            pa = pb + (pa - pb) * ((pb.z - near) / (pb.z - pa.z));
        } else if pb.z < near {
            pb = pa + (pb - pa) * ((pa.z - near) / (pa.z - pb.z));
        }
        let (Some(ua), Some(ub)) = (intr.project(pa), intr.project(pb)) else {
            continue;
        };
        let (dx, dy) = (ub[0] - ua[0], ub[1] - ua[1]);
        let l2 = dx * dx + dy * dy;
        let s = if l2 > 1e-12 {
            (((uv[0] - ua[0]) * dx + (uv[1] - ua[1]) * dy) / l2).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let (qx, qy) = (ua[0] + s * dx, ua[1] + s * dy);
        let rad = r * intr.fx / (pa.z + s * (pb.z - pa.z));
        if (uv[0] - qx).powi(2) + (uv[1] - qy).powi(2) <= rad * rad {
            return true;
        }
    }
    false
}

/// Wrap BGR bytes in a Mat (copied).
pub fn to_mat(buf: &[u8], intr: &Intrinsics) -> opencv::Result<Mat> {
    let mut m = Mat::new_rows_cols_with_default(
        intr.height as i32,
        intr.width as i32,
        core::CV_8UC3,
        Scalar::all(0.0),
    )?;
    m.data_bytes_mut()?.copy_from_slice(buf);
    Ok(m)
}

/// JPEG bytes at quality 90.
pub fn encode_jpeg(img: &Mat) -> opencv::Result<Vec<u8>> {
    let mut out = Vector::<u8>::new();
    let params = Vector::<i32>::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, 90]);
    let ok = imgcodecs::imencode(".jpg", img, &mut out, &params)?;
    if !ok {
        return Err(opencv::Error::new(
            core::StsError,
            "imencode returned false".to_string(),
        ));
    }
    Ok(out.to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The inline helpers must give std's results, or every frame would change.
    #[test]
    fn inline_math_gives_the_std_results() {
        let mut rng = <rand::rngs::StdRng as rand::SeedableRng>::seed_from_u64(3);
        let mut values: Vec<f64> = vec![0.0, -0.0, 0.5, -0.5, 1.5, 2.5, -1.0, 254.5, 255.5, 1e-300];
        values.push(0.5 - f64::EPSILON / 4.0);
        values.push(-(0.5 - f64::EPSILON / 4.0));
        for _ in 0..200_000 {
            let scale = 10f64.powi(rng.random_range(-3..4));
            values.push(rng.random_range(-1.0..1.0) * scale);
        }
        for &x in &values {
            // equal as numbers: a zero may come out +0.0 where std gives -0.0, which the
            // renderer only ever adds to or subtracts from
            assert_eq!(floor(x), x.floor(), "{x}");
            assert_eq!(fract_euclid(x), x.rem_euclid(1.0), "{x}");
            assert_eq!(round_to_u8(x), x.round().clamp(0.0, 255.0) as u8, "{x}");
            assert_eq!(
                round_to_u8(x * 100.0),
                (x * 100.0).round().clamp(0.0, 255.0) as u8
            );
        }
        assert_eq!(
            round_to_u8(f64::NAN),
            f64::NAN.round().clamp(0.0, 255.0) as u8
        );
        for w in [0.0, 0.3, 1.0] {
            let (x, y) = (1.3, -2.7);
            assert_eq!(faded_vnoise(x, y, 9, w), lerp_f(0.5, vnoise(x, y, 9), w));
        }
    }

    #[test]
    fn filters_fade_to_the_mean() {
        assert!(
            (filtered_checker(0.25, 0.25, 1e-4) - 0.0).abs() < 1e-6
                || (filtered_checker(0.25, 0.25, 1e-4) - 1.0).abs() < 1e-6
        );
        assert!((filtered_checker(0.3, 0.7, 50.0) - 0.5).abs() < 0.05);
        assert!((filtered_lines(0.0, 1.0, 0.1, 1e-4) - 1.0).abs() < 1e-6);
        assert!((filtered_lines(0.5, 1.0, 0.1, 1e-4)).abs() < 1e-6);
        assert!((filtered_lines(0.3, 1.0, 0.1, 10.0) - 0.1).abs() < 1e-9);
        let n = vnoise(3.3, -7.1, 9);
        assert!((0.0..=1.0).contains(&n));
    }
}
