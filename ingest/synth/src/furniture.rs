//! Furniture along the room's walls: cabinets, bookshelves, tables and sofas as axis-aligned
//! boxes that the room's ray caster hits before the walls. They stand between the walls and the
//! people, at depths of their own, so the chest camera's homographies carry more parallax than
//! a bare room's, and the scene feature sees objects as well as wall patterns.

use crate::body::V3;
use crate::render::ROOM_HALF;
use crate::render::{colour, fade, fbm, filtered_lines, floor, hash01, mix};
use rand::Rng;

/// How a box's faces are textured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Grain along the box's longest horizontal axis.
    Wood,
    /// Soft fine noise.
    Fabric,
    /// A cabinet's front: doors split by dark seams every `0.45 m`.
    Doors,
    /// A bookshelf's front: boards every `0.35 m` with books of random colours between.
    Books,
}

/// One box of furniture, `lo..hi` in world metres.
#[derive(Debug, Clone, Copy)]
pub struct Block {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub material: Material,
    /// Which side faces the room: the front is textured by `material`, the rest as wood.
    /// (axis, +1 or -1)
    pub front: (usize, f64),
    pub col: [f64; 3],
    pub col2: [f64; 3],
    pub seed: u32,
}

/// The deepest piece (a sofa): furniture stays beyond 4 - 0.85 = 3.15 m of the room's centre
/// on its wall's axis, where people keep their pelvis within 3.4 m (`motion::ROOM_LIMIT`).
const MAX_DEPTH: f64 = 0.85;

/// A room's furniture: one to three pieces per wall, side by side, not overlapping.
pub fn random<R: Rng>(rng: &mut R) -> Vec<Block> {
    let mut out = Vec::new();
    for wall in 0..4usize {
        // wall 0: x = -4, 1: x = +4, 2: z = -4, 3: z = +4
        let axis = if wall < 2 { 0 } else { 2 };
        let side = if wall % 2 == 0 { -1.0 } else { 1.0 };
        let along = 2 - axis;
        let n = rng.random_range(1..4);
        // clear of the corners, where the neighbouring walls' pieces stand
        let end = ROOM_HALF - MAX_DEPTH - 0.05;
        let mut u = -end + rng.random_range(0.0..0.6);
        for _ in 0..n {
            let kind = rng.random_range(0..4u8);
            let (width, depth, height) = match kind {
                0 => (
                    rng.random_range(0.6..1.4),
                    rng.random_range(0.35..0.5),
                    rng.random_range(0.8..1.2),
                ),
                1 => (
                    rng.random_range(0.6..1.2),
                    rng.random_range(0.3..0.4),
                    rng.random_range(1.6..2.1),
                ),
                2 => (
                    rng.random_range(0.8..1.6),
                    rng.random_range(0.5..0.8),
                    rng.random_range(0.72..0.78),
                ),
                _ => (
                    rng.random_range(1.4..2.0),
                    rng.random_range(0.7..MAX_DEPTH),
                    rng.random_range(0.8..0.9),
                ),
            };
            let gap = rng.random_range(0.2..1.5);
            let col = colour(rng, 40.0, 200.0);
            let col2 = colour(rng, 20.0, 120.0);
            let seed: u32 = rng.random();
            if u + width > end {
                break;
            }
            let (u0, u1) = (u, u + width);
            u = u1 + gap;
            let wall_at = side * ROOM_HALF;
            let inner = wall_at - side * depth;
            let (d0, d1) = (wall_at.min(inner), wall_at.max(inner));
            let mut block = |lo_d: f64, hi_d: f64, lo_u: f64, hi_u: f64, y0: f64, y1: f64, m| {
                let mut lo = [0.0, y0, 0.0];
                let mut hi = [0.0, y1, 0.0];
                (lo[axis], hi[axis]) = (lo_d, hi_d);
                (lo[along], hi[along]) = (lo_u, hi_u);
                out.push(Block {
                    lo,
                    hi,
                    material: m,
                    front: (axis, -side),
                    col,
                    col2,
                    seed,
                });
            };
            match kind {
                0 => block(d0, d1, u0, u1, 0.0, height, Material::Doors),
                1 => block(d0, d1, u0, u1, 0.0, height, Material::Books),
                2 => {
                    // a table: its top and four legs
                    block(d0, d1, u0, u1, height - 0.04, height, Material::Wood);
                    let leg = 0.05;
                    for (a, b) in [(d0, d0 + leg), (d1 - leg, d1)] {
                        for (c, d) in [(u0, u0 + leg), (u1 - leg, u1)] {
                            block(a, b, c, d, 0.0, height - 0.04, Material::Wood);
                        }
                    }
                }
                _ => {
                    // a sofa: the seat, and the back against the wall
                    block(d0, d1, u0, u1, 0.0, 0.45, Material::Fabric);
                    let back = 0.2;
                    let (b0, b1) = if side < 0.0 {
                        (d0, d0 + back)
                    } else {
                        (d1 - back, d1)
                    };
                    block(b0, b1, u0, u1, 0.45, height, Material::Fabric);
                }
            }
        }
    }
    out
}

/// Where the ray `o + t d` enters `b` (t > 0) and the entered face's axis and sign, or `None`
/// when it misses or starts inside.
pub fn enter(b: &Block, o: V3, d: V3) -> Option<(f64, usize, f64)> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut face = (0usize, 0.0);
    for axis in 0..3 {
        let (oi, di) = (o[axis], d[axis]);
        if di.abs() < 1e-12 {
            if oi < b.lo[axis] || oi > b.hi[axis] {
                return None;
            }
            continue;
        }
        let (ta, tb) = ((b.lo[axis] - oi) / di, (b.hi[axis] - oi) / di);
        let (near, far, sign) = if ta < tb {
            (ta, tb, -1.0)
        } else {
            (tb, ta, 1.0)
        };
        if near > t0 {
            t0 = near;
            face = (axis, sign);
        }
        t1 = t1.min(far);
    }
    (t0 > 0.0 && t0 <= t1).then_some((t0, face.0, face.1))
}

/// Colour (BGR, before lighting) of `b` at `p` on the face (`axis`, `sign`), footprint `fp` m.
pub fn shade(b: &Block, p: V3, axis: usize, sign: f64, fp: f64) -> [f64; 3] {
    // face coordinates: u horizontal along the face, v up (or the other horizontal on a top)
    let (u, v) = match axis {
        0 => (p.z, p.y),
        1 => (p.x, p.z),
        _ => (p.x, p.y),
    };
    let material = if (axis, sign) == b.front {
        b.material
    } else if b.material == Material::Fabric {
        Material::Fabric
    } else {
        Material::Wood
    };
    let s = b.seed;
    let mut col = match material {
        Material::Wood => {
            let grain = fbm(u * 1.5, v * 18.0, s, fp * 18.0);
            mix(b.col, b.col2, 0.25 + 0.5 * grain)
        }
        Material::Fabric => {
            let n = fbm(u * 12.0, v * 12.0, s, fp * 12.0);
            mix(b.col, b.col2, 0.3 * n)
        }
        Material::Doors => {
            let seam = filtered_lines(u - b.lo[2 - axis], 0.45, 0.012, fp);
            let knob = filtered_lines(v, 0.9, 0.03, fp) * 0.5;
            mix(mix(b.col, b.col2, 0.15), [25.0, 25.0, 25.0], seam.max(knob))
        }
        Material::Books => {
            let board = filtered_lines(v, 0.35, 0.025, fp);
            // books: a colour per 4 cm along the shelf and per shelf, faded with distance
            let tint = hash01(floor(u / 0.04) as i32, floor(v / 0.35) as i32, s);
            let spine = mix(b.col, b.col2, 0.5 + (tint - 0.5) * fade(fp, 0.04));
            let shade = 0.6 + 0.8 * tint * fade(fp, 0.04) + 0.4 * (1.0 - fade(fp, 0.04));
            let book = spine.map(|c| c * shade);
            mix(book, b.col2, board)
        }
    };
    // tops catch the ceiling lamp; sides are in the boxes' own shade
    let g = if axis == 1 { 1.05 } else { 0.85 };
    for c in col.iter_mut() {
        *c *= g;
    }
    col
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::ROOM_HEIGHT;
    use rand::SeedableRng;

    /// Every piece lies inside the room and beyond 3.15 m of its centre on its wall's axis.
    fn inside_room(b: &Block) -> bool {
        let axis = b.front.0;
        let inner = if b.front.1 > 0.0 {
            b.hi[axis]
        } else {
            b.lo[axis]
        };
        (0..3).all(|a| {
            let (lo, hi) = if a == 1 {
                (0.0, ROOM_HEIGHT)
            } else {
                (-ROOM_HALF, ROOM_HALF)
            };
            b.lo[a] >= lo - 1e-9 && b.hi[a] <= hi + 1e-9
        }) && inner.abs() >= ROOM_HALF - MAX_DEPTH - 1e-9
    }

    #[test]
    fn furniture_stands_against_the_walls_without_overlaps() {
        for seed in 0..50 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
            let blocks = random(&mut rng);
            assert!(blocks.len() >= 4, "one piece per wall at least");
            for b in &blocks {
                assert!(inside_room(b), "{b:?}");
            }
            // boxes of different pieces do not intersect (a table's legs sit under its top)
            for (i, a) in blocks.iter().enumerate() {
                for b in &blocks[i + 1..] {
                    let overlap =
                        (0..3).all(|k| a.lo[k] < b.hi[k] - 1e-9 && b.lo[k] < a.hi[k] - 1e-9);
                    assert!(!overlap || a.seed == b.seed, "{a:?} {b:?}");
                }
            }
        }
    }

    #[test]
    fn a_ray_enters_a_box_through_the_face_it_meets() {
        let b = Block {
            lo: [1.0, 0.0, -0.5],
            hi: [2.0, 1.0, 0.5],
            material: Material::Wood,
            front: (0, -1.0),
            col: [100.0; 3],
            col2: [50.0; 3],
            seed: 1,
        };
        let o = V3::new(0.0, 0.5, 0.0);
        assert_eq!(enter(&b, o, V3::new(1.0, 0.0, 0.0)), Some((1.0, 0, -1.0)));
        // from above: the top
        let (t, axis, sign) = enter(&b, V3::new(1.5, 2.0, 0.0), V3::new(0.0, -1.0, 0.0)).unwrap();
        assert!((t - 1.0).abs() < 1e-12 && axis == 1 && sign > 0.0);
        // away from it, past it, and from inside: no hit
        assert_eq!(enter(&b, o, V3::new(-1.0, 0.0, 0.0)), None);
        assert_eq!(enter(&b, o, V3::new(1.0, 0.0, 1.0)), None);
        assert_eq!(
            enter(&b, V3::new(1.5, 0.5, 0.0), V3::new(1.0, 0.0, 0.0)),
            None
        );
    }
}
