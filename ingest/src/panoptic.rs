//! CMU Panoptic `body3DScene_{N}.json`: both bodies per frame, tracked over time, and the
//! automatic choice of the camera wearer.
//!
//! Bodies are tracked by continuity of `BodyCenter` (ids and list order are not trusted:
//! "the same person may have multiple ids"). The wearer is the track whose torso yaw rate
//! explains the camera's yaw rate seen in the homographies (`yaw-rate-correlation`): the
//! chest camera turns with the wearer's torso, not with the interactee's. The score is the
//! margin |r_wearer| - |r_other| of the two Pearson correlations.

use crate::error::{IngestError, Result};
use crate::text;
use serde::Deserialize;
use std::path::Path;
use you2me_core::format::WearerChoice;
use you2me_core::skeleton::{panoptic, Pose};

pub const MAX_BODIES: usize = 16;
/// Below this score neither body explains what the camera sees.
pub const MIN_SCORE: f64 = 0.5;
/// Below this margin the two bodies explain it equally well.
pub const MIN_MARGIN: f64 = 0.2;
/// The bearing cue needs at least this many frames with a detected neck.
pub const MIN_BEARING_FRAMES: usize = 10;

#[derive(Deserialize)]
struct SceneFile {
    #[serde(default)]
    bodies: Vec<BodyJson>,
}

#[derive(Deserialize)]
struct BodyJson {
    id: i64,
    joints19: Vec<f64>,
}

#[derive(Debug, Clone)]
pub struct Body {
    pub id: i64,
    pub pose: Pose,
    pub confidence: Vec<f64>,
}

pub fn read_scene(path: &Path) -> Result<Vec<Body>> {
    let f: SceneFile = text::json(path)?;
    if f.bodies.len() > MAX_BODIES {
        return Err(IngestError::parse(
            path,
            format!("{} bodies (limit {MAX_BODIES})", f.bodies.len()),
        ));
    }
    let mut out = Vec::with_capacity(f.bodies.len());
    for (i, b) in f.bodies.into_iter().enumerate() {
        if b.joints19.len() != 76 {
            return Err(IngestError::parse(
                path,
                format!(
                    "bodies[{i}].joints19 has {} values, expected 76",
                    b.joints19.len()
                ),
            ));
        }
        if b.joints19.iter().any(|v| !v.is_finite() || v.abs() > 1e5) {
            return Err(IngestError::parse(
                path,
                format!("bodies[{i}]: absurd coordinate (limit 1e5 cm)"),
            ));
        }
        let pose = b
            .joints19
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let confidence = b.joints19.chunks_exact(4).map(|c| c[3]).collect();
        out.push(Body {
            id: b.id,
            pose,
            confidence,
        });
    }
    Ok(out)
}

/// What the wearer choice needs of one frame's two tracks, and which body of the frame's list
/// each track took (`None` where the track had no body in that frame). A few words per frame:
/// a streaming ingest keeps these while it tracks, and reads the bodies again to write them.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameTracks {
    pub body: [Option<usize>; 2],
    pub id: [Option<i64>; 2],
    /// Torso yaw of each track's body.
    pub yaw: [Option<f64>; 2],
    /// For each track as the wearer: the other track's bearing from it.
    pub bearing: [Option<f64>; 2],
}

/// Two tracks over the sequence, frame by frame.
#[derive(Debug, Clone, Default)]
pub struct Tracks {
    pub frames: Vec<FrameTracks>,
}

impl Tracks {
    /// The most frequent body id of a track.
    pub fn majority_id(&self, track: usize) -> Option<i64> {
        let mut counts: std::collections::BTreeMap<i64, usize> = Default::default();
        for id in self.frames.iter().filter_map(|f| f.id[track]) {
            *counts.entry(id).or_default() += 1;
        }
        counts
            .into_iter()
            .max_by_key(|&(id, c)| (c, std::cmp::Reverse(id)))
            .map(|(id, _)| id)
    }
}

fn center(b: &Body) -> [f64; 3] {
    b.pose[panoptic::BODY_CENTER]
}

fn d2(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)
}

/// Assigns each frame's bodies to two tracks by nearest previous position, one frame at a time.
#[derive(Debug, Default)]
pub struct Tracker {
    last: [Option<[f64; 3]>; 2],
    pub tracks: Tracks,
}

impl Tracker {
    /// Track the next frame's bodies; returns which body each track took.
    pub fn push(&mut self, bodies: &[Body]) -> [Option<usize>; 2] {
        let last = self.last;
        let choice: [Option<usize>; 2] = match (last[0], last[1]) {
            (None, None) => [
                (!bodies.is_empty()).then_some(0),
                (bodies.len() > 1).then_some(1),
            ],
            _ => {
                // Best assignment of the frame's bodies to the two tracks.
                let cost = |body: &Body, t: usize| {
                    last[t]
                        .map(|p| d2(center(body), p))
                        .unwrap_or(f64::MAX / 4.0)
                };
                let mut choice = [None, None];
                if bodies.len() == 1 {
                    choice = if cost(&bodies[0], 0) <= cost(&bodies[0], 1) {
                        [Some(0), None]
                    } else {
                        [None, Some(0)]
                    };
                } else if bodies.len() > 1 {
                    let mut best = f64::INFINITY;
                    for i in 0..bodies.len() {
                        for j in (0..bodies.len()).filter(|&j| j != i) {
                            let c = cost(&bodies[i], 0) + cost(&bodies[j], 1);
                            if c < best {
                                best = c;
                                choice = [Some(i), Some(j)];
                            }
                        }
                    }
                }
                choice
            }
        };
        let of = |t: usize| choice[t].map(|i| &bodies[i]);
        let mut frame = FrameTracks {
            body: choice,
            ..Default::default()
        };
        for t in 0..2 {
            if let Some(body) = of(t) {
                self.last[t] = Some(center(body));
                frame.id[t] = Some(body.id);
                frame.yaw[t] = torso_yaw(body);
                if let Some(other) = of(1 - t) {
                    frame.bearing[t] = bearing(body, other);
                }
            }
        }
        self.tracks.frames.push(frame);
        choice
    }
}

/// [`Tracker`] over a whole sequence's frames.
pub fn track(frames: &[Vec<Body>]) -> Tracks {
    let mut tracker = Tracker::default();
    for bodies in frames {
        tracker.push(bodies);
    }
    tracker.tracks
}

/// Horizontal yaw of the shoulder line (Panoptic: up = -y, so the horizontal plane is x-z).
fn torso_yaw(b: &Body) -> Option<f64> {
    let l = b.pose[panoptic::L_SHOULDER];
    let r = b.pose[panoptic::R_SHOULDER];
    let (dx, dz) = (l[0] - r[0], l[2] - r[2]);
    (dx * dx + dz * dz > 1e-9).then(|| dz.atan2(dx))
}

fn wrap(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    }
    if a < -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

fn pearson(xs: &[f64], ys: &[f64]) -> f64 {
    let n = xs.len() as f64;
    if xs.len() < 3 {
        return 0.0;
    }
    let mx = xs.iter().sum::<f64>() / n;
    let my = ys.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (x, y) in xs.iter().zip(ys) {
        sxy += (x - mx) * (y - my);
        sxx += (x - mx).powi(2);
        syy += (y - my).powi(2);
    }
    if sxx <= 0.0 || syy <= 0.0 {
        0.0
    } else {
        sxy / (sxx * syy).sqrt()
    }
}

/// Camera yaw rate of frame t (t-1 -> t) from its homography stack: the horizontal
/// translation H13 of the newest block (column-major index 6), which for a camera turning
/// about its vertical axis is f * tan(dyaw) in the 100x100 image.
pub fn camera_yaw_rate(stack: &[f64]) -> f64 {
    stack[126 + 6]
}

/// Correlation of each track's torso yaw rate with the camera's yaw rate (`camera_yaw[f]`:
/// [`camera_yaw_rate`] of frame f's stack, 0-based).
pub fn yaw_rate_correlations(tracks: &Tracks, camera_yaw: &[f64]) -> [f64; 2] {
    let mut out = [0.0; 2];
    for (t, slot) in out.iter_mut().enumerate() {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        let steps = tracks.frames.windows(2).zip(camera_yaw.iter().skip(1));
        for (pair, &camera) in steps {
            if let (Some(a), Some(b)) = (pair[0].yaw[t], pair[1].yaw[t]) {
                xs.push(wrap(b - a));
                ys.push(camera);
            }
        }
        *slot = pearson(&xs, &ys);
    }
    out
}

/// Horizontal bearing (radians, positive to the left) of `other`'s neck seen from
/// `wearer`'s chest, relative to `wearer`'s forward direction (Panoptic: up = -y).
fn bearing(wearer: &Body, other: &Body) -> Option<f64> {
    let l = wearer.pose[panoptic::L_SHOULDER];
    let r = wearer.pose[panoptic::R_SHOULDER];
    let (lx, lz) = (l[0] - r[0], l[2] - r[2]);
    let norm = (lx * lx + lz * lz).sqrt();
    if norm < 1e-9 {
        return None;
    }
    let (lx, lz) = (lx / norm, lz / norm);
    // forward = left x up with up = (0, -1, 0): (lx, 0, lz) x (0, -1, 0) = (lz, 0, -lx)
    let (fx, fz) = (lz, -lx);
    let n = wearer.pose[panoptic::NECK];
    let c = wearer.pose[panoptic::BODY_CENTER];
    let chest = [(n[0] + c[0]) / 2.0, (n[2] + c[2]) / 2.0];
    let t = other.pose[panoptic::NECK];
    let (vx, vz) = (t[0] - chest[0], t[2] - chest[1]);
    Some((vx * lx + vz * lz).atan2(vx * fx + vz * fz))
}

/// Correlation, for each track as the wearer, of the other track's bearing with the
/// detected neck's horizontal image position (`neck_x[f]`: x / width - 0.5, `None` when
/// undetected). `None` when too few frames have both.
pub fn bearing_correlations(tracks: &Tracks, neck_x: &[Option<f64>]) -> [Option<f64>; 2] {
    let mut out = [None, None];
    for (w, slot) in out.iter_mut().enumerate() {
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for (&neck, frame) in neck_x.iter().zip(&tracks.frames) {
            if let (Some(x), Some(angle)) = (neck, frame.bearing[w]) {
                xs.push(angle);
                ys.push(x);
            }
        }
        if xs.len() >= MIN_BEARING_FRAMES {
            *slot = Some(pearson(&xs, &ys));
        }
    }
    out
}

/// Per-body evidence: (|r_yaw| + max(0, -r_bearing), r_yaw, r_bearing).
pub fn wearer_scores(
    tracks: &Tracks,
    camera_yaw: &[f64],
    neck_x: &[Option<f64>],
) -> [(f64, f64, Option<f64>); 2] {
    let yaw = yaw_rate_correlations(tracks, camera_yaw);
    let bear = bearing_correlations(tracks, neck_x);
    [0, 1].map(|t| {
        (
            yaw[t].abs() + bear[t].map(|b| (-b).max(0.0)).unwrap_or(0.0),
            yaw[t],
            bear[t],
        )
    })
}

fn describe(tracks: &Tracks, scores: &[(f64, f64, Option<f64>); 2]) -> String {
    let one = |t: usize| {
        let (s, y, b) = scores[t];
        let b = b.map(|b| format!("{b:.3}")).unwrap_or_else(|| "n/a".into());
        format!(
            "body {}: score {s:.3} (r_yaw {y:.3}, r_bearing {b})",
            tracks
                .majority_id(t)
                .map(|i| i.to_string())
                .unwrap_or("?".into())
        )
    };
    format!("{}; {}", one(0), one(1))
}

/// Choose the wearer track automatically, or refuse when the evidence is ambiguous.
pub fn identify_wearer(
    sequence: &str,
    tracks: &Tracks,
    camera_yaw: &[f64],
    neck_x: &[Option<f64>],
) -> Result<(usize, WearerChoice)> {
    let scores = wearer_scores(tracks, camera_yaw, neck_x);
    let (w, o) = if scores[0].0 >= scores[1].0 {
        (0, 1)
    } else {
        (1, 0)
    };
    let margin = scores[w].0 - scores[o].0;
    let detail = describe(tracks, &scores);
    if scores[w].0 < MIN_SCORE || margin < MIN_MARGIN {
        return Err(IngestError::seq(
            sequence,
            format!(
                "cannot tell which Panoptic body wears the camera ({detail}; need a score >= {MIN_SCORE} and a margin >= {MIN_MARGIN}); give it with --wearer-map"
            ),
        ));
    }
    let body_id = tracks
        .majority_id(w)
        .ok_or_else(|| IngestError::seq(sequence, "wearer track is empty"))?;
    Ok((
        w,
        WearerChoice {
            body_id,
            interactee_id: tracks.majority_id(o),
            rule: "yaw-rate+bearing".into(),
            score: Some(margin),
            detail,
        },
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(id: i64, x: f64, yaw: f64) -> Body {
        let mut pose = vec![[x, -100.0, 0.0]; 19];
        pose[panoptic::BODY_CENTER] = [x, -90.0, 0.0];
        pose[panoptic::L_SHOULDER] = [x + 17.0 * yaw.cos(), -140.0, 17.0 * yaw.sin()];
        pose[panoptic::R_SHOULDER] = [x - 17.0 * yaw.cos(), -140.0, -17.0 * yaw.sin()];
        Body {
            id,
            pose,
            confidence: vec![0.5; 19],
        }
    }

    #[test]
    fn tracks_survive_shuffled_order_and_ids_and_the_turning_body_is_the_wearer() {
        let n = 200;
        let mut frames = Vec::new();
        let mut stacks = Vec::new();
        let mut yaw_w = 0.0f64;
        for f in 0..n {
            let rate = (f as f64 * 0.15).sin() * 0.05;
            yaw_w += rate;
            let wearer = body(if f < 100 { 3 } else { 7 }, 0.0, yaw_w);
            let other = body(1, 200.0, (f as f64 * 0.37).cos() * 0.3);
            frames.push(if f % 2 == 0 {
                vec![other, wearer]
            } else {
                vec![wearer, other]
            });
            let mut s = crate::homography::IDENTITY_COL_MAJOR.repeat(15);
            s[132] = -60.0 * rate.tan();
            stacks.push(camera_yaw_rate(&s));
        }
        let tracks = track(&frames);
        // track 0 started as the interactee (listed first in frame 0), whatever the list order
        assert!(tracks.frames.iter().all(|f| f.id[0] == Some(1)));
        assert!(tracks
            .frames
            .iter()
            .enumerate()
            .all(|(i, f)| f.body[0] == Some(if i % 2 == 0 { 0 } else { 1 })));
        let (w, choice) = identify_wearer("x", &tracks, &stacks, &[]).unwrap();
        assert_eq!(w, 1);
        assert!(choice.score.unwrap() > 0.5);
        assert!(choice.body_id == 3 || choice.body_id == 7);
    }

    #[test]
    fn no_camera_motion_is_ambiguous() {
        let frames: Vec<Vec<Body>> = (0..50)
            .map(|f| vec![body(0, 0.0, f as f64 * 0.01), body(1, 200.0, 0.0)])
            .collect();
        let stacks = vec![camera_yaw_rate(&crate::homography::IDENTITY_COL_MAJOR.repeat(15)); 50];
        let e = identify_wearer("4-convo1", &track(&frames), &stacks, &[])
            .unwrap_err()
            .to_string();
        assert!(e.contains("4-convo1") && e.contains("--wearer-map"), "{e}");
    }
}
