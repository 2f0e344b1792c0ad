//! What a Kinect v2's skeleton tracker does to the bodies it measures: jitter at every frame,
//! joints it cannot see replaced by guesses from their neighbours ("inferred"), and a body
//! whose back faces the sensor taken for one facing it (left and right exchanged).
//!
//! The release's Kinect ground truth is that measurement, not the bodies themselves, so methods
//! are trained on it and scored against it, as on the real data. The sensor samples at its own
//! 30 Hz on the mocap clock; the synchronised release is that stream resampled (linearly) at the
//! video's frame times, the way the raw-recording ingest resamples `unprocessed/`.

use crate::body::{Body, V3};
use crate::sim::{stream, MocapClock, Simulation};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Serialize;

/// The Kinect's sampling rate on its own clock.
pub const KINECT_FPS: f64 = 30.0;

/// The tracker's error model. The defaults reproduce the release's frame-to-frame statistics
/// (`scripts/calibration/kinect_tracking_stats.py`, see the crate's README).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct KinectNoise {
    /// Standard deviation (per axis, metres) of the independent per-frame jitter of the
    /// wrists and hands; `jitter_scale` gives the other joints' share.
    pub jitter_m: f64,
    /// Probability per sensor frame that a wrist or hand joint is thrown off by 5-25 cm in a
    /// random direction (a tracking glitch); `outlier_scale` gives the other joints' share.
    pub outlier_rate: f64,
    /// Whether a limb joint hidden from the sensor (behind any body part of either person, or
    /// behind its own limb pointing at the sensor) is inferred: placed from its parent with
    /// the bone direction pulled half-way towards hanging down, plus `inferred_sd_m` noise.
    pub inferred: bool,
    /// Standard deviation (per axis, metres) of an inferred joint's extra noise.
    pub inferred_sd_m: f64,
    /// Whether a person facing more than `FACING_AWAY_DEG` away from the sensor is measured
    /// with left and right exchanged: the tracker cannot tell a back from a front.
    pub facing_away: bool,
}

impl Default for KinectNoise {
    fn default() -> Self {
        KinectNoise {
            jitter_m: 0.005,
            outlier_rate: 0.02,
            inferred: true,
            inferred_sd_m: 0.03,
            facing_away: true,
        }
    }
}

impl KinectNoise {
    /// A perfect tracker: the bodies as they are.
    pub const EXACT: KinectNoise = KinectNoise {
        jitter_m: 0.0,
        outlier_rate: 0.0,
        inferred: false,
        inferred_sd_m: 0.0,
        facing_away: false,
    };

    pub fn is_valid(&self) -> bool {
        [self.jitter_m, self.inferred_sd_m]
            .iter()
            .all(|s| s.is_finite() && (0.0..=0.5).contains(s))
            && self.outlier_rate.is_finite()
            && (0.0..=1.0).contains(&self.outlier_rate)
    }
}

/// Angle between a person's forward and the direction to the sensor beyond which the tracker
/// sees a back and fits a front to it. 90 deg is side-on; the margin keeps side views (where
/// the real tracker is unsure rather than wrong) as they are.
pub const FACING_AWAY_DEG: f64 = 110.0;

/// Kinect v2 JointType parents for the limb joints that can be inferred, in an order where
/// every parent comes before its children.
const LIMB_PARENTS: [(usize, usize); 16] = [
    (5, 4),
    (6, 5),
    (7, 6),
    (21, 7),
    (22, 7),
    (9, 8),
    (10, 9),
    (11, 10),
    (23, 11),
    (24, 11),
    (13, 12),
    (14, 13),
    (15, 14),
    (17, 16),
    (18, 17),
    (19, 18),
];

/// Kinect v2 (left, right) joint pairs: shoulder .. hand, hip .. foot, hand tip, thumb.
const LEFT_RIGHT: [(usize, usize); 10] = [
    (4, 8),
    (5, 9),
    (6, 10),
    (7, 11),
    (12, 16),
    (13, 17),
    (14, 18),
    (15, 19),
    (21, 23),
    (22, 24),
];

/// Jitter of each Kinect joint relative to the wrists' `jitter_m`: in the release the torso,
/// knees and ankles shake about a fifth as much as the wrists, the elbows half as much.
fn jitter_scale(j: usize) -> f64 {
    match j {
        5 | 9 => 0.5,
        6 | 7 | 10 | 11 | 21..=24 => 1.0,
        _ => 0.2,
    }
}

/// Outlier rate of each Kinect joint relative to the wrists' `outlier_rate`.
fn outlier_scale(j: usize) -> f64 {
    match j {
        5 | 9 => 0.5,
        6 | 7 | 10 | 11 | 21..=24 => 1.0,
        _ => 0.5,
    }
}

/// How far in front of a joint (towards the sensor) a body part must be to hide it, metres.
const HIDE_MARGIN_M: f64 = 0.03;

/// A body part as the sensor sees it: a capsule (axis end points, radius) in sensor space,
/// whose person, and the Kinect joints it carries, which it cannot hide.
#[derive(Debug, Clone, Copy)]
struct Part {
    a: V3,
    b: V3,
    r: f64,
    person: usize,
    carries: [usize; 4],
}

impl Part {
    fn carries(&self, person: usize, joint: usize) -> bool {
        self.person == person && self.carries.contains(&joint)
    }
}

/// What one sensor frame measured of one person.
#[derive(Debug, Clone, Copy)]
struct Measured {
    joints: [[f64; 3]; 25],
    inferred: usize,
    facing_away: bool,
}

/// The Kinect's stream of one sequence: sample k is taken at mocap time k / `KINECT_FPS`.
#[derive(Debug, Clone)]
pub struct KinectTrack {
    /// [wearer, interactee] per sample, Kinect camera space (metres).
    samples: Vec<[Measured; 2]>,
}

/// What the tracker did over a sequence's synchronised frames, for `synth.json`.
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct KinectTruth {
    /// Fraction of the limb joints inferred, [wearer, interactee].
    pub inferred_fraction: [f64; 2],
    /// Fraction of the frames measured with left and right exchanged, [wearer, interactee].
    pub facing_away_fraction: [f64; 2],
}

/// The parts of `person`'s body `b`, in sensor space.
fn capsules(b: &Body, person: usize, to_sensor: &impl Fn(V3) -> V3, out: &mut Vec<Part>) {
    let mut add = |a: V3, c: V3, r: f64, carries: [usize; 4]| {
        out.push(Part {
            a: to_sensor(a),
            b: to_sensor(c),
            r,
            person,
            carries,
        })
    };
    // Kinect joints: left shoulder, elbow, wrist, hand 4-7, hand tip 21, thumb 22; right
    // 8-11, 23, 24; left hip .. foot 12-15, right 16-19
    for (i, [sh, el, wr, ha, tip, th, hip, kn, an, ft]) in [
        [4, 5, 6, 7, 21, 22, 12, 13, 14, 15],
        [8, 9, 10, 11, 23, 24, 16, 17, 18, 19],
    ]
    .into_iter()
    .enumerate()
    {
        add(b.shoulder[i], b.elbow[i], 0.048, [sh, el, el, el]);
        add(b.elbow[i], b.wrist[i], 0.038, [el, wr, wr, wr]);
        add(b.wrist[i], b.hand_tip[i], 0.035, [wr, ha, tip, th]);
        add(b.hip[i], b.knee[i], 0.07, [hip, kn, kn, kn]);
        add(b.knee[i], b.ankle[i], 0.055, [kn, an, an, an]);
        add(b.ankle[i], b.foot[i], 0.045, [an, ft, ft, ft]);
    }
    add(b.spine_base, b.spine_shoulder, 0.14, [0, 1, 20, 20]);
    add(b.head, b.head, 0.1, [2, 3, 3, 3]);
}

/// Closest distance between segments p0-p1 and q0-q1.
fn segment_distance(p0: V3, p1: V3, q0: V3, q1: V3) -> f64 {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (s, t) = if a <= 1e-12 && e <= 1e-12 {
        (0.0, 0.0)
    } else if a <= 1e-12 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= 1e-12 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > 1e-12 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p0 + d1 * s) - (q0 + d2 * t)).norm()
}

/// Whether a body part other than those carrying it stands between the sensor (at the origin)
/// and joint `joint` of `person`, at `p`.
fn hidden(p: V3, person: usize, joint: usize, parts: &[Part]) -> bool {
    let dist = p.norm();
    if dist <= HIDE_MARGIN_M {
        return false;
    }
    let ray_end = p * ((dist - HIDE_MARGIN_M) / dist);
    parts.iter().any(|part| {
        !part.carries(person, joint)
            && segment_distance(V3::zeros(), ray_end, part.a, part.b) < part.r
    })
}

fn v3(p: [f64; 3]) -> V3 {
    V3::new(p[0], p[1], p[2])
}

impl KinectTrack {
    /// Measure both people at every sensor frame from mocap time 0 until `until_mocap_s`.
    pub fn measure(sim: &Simulation, noise: &KinectNoise, until_mocap_s: f64) -> KinectTrack {
        let mut rng = stream(sim.spec.seed, 7);
        let n = (until_mocap_s.max(0.0) * KINECT_FPS).ceil() as usize + 2;
        let cos_away = FACING_AWAY_DEG.to_radians().cos();
        let mut parts = Vec::with_capacity(32);
        let samples = (0..n)
            .map(|k| {
                let t = sim.clock.video_s(k as f64 / KINECT_FPS);
                let (w, i) = sim.bodies_at(t);
                [0usize, 1].map(|who| {
                    let sensor = sim.kinect[who];
                    let to_sensor = |p: V3| v3(sensor.to_sensor([p.x, p.y, p.z]));
                    parts.clear();
                    capsules(&w, 0, &to_sensor, &mut parts);
                    capsules(&i, 1, &to_sensor, &mut parts);
                    let b = if who == 0 { &w } else { &i };
                    // every draw is taken whatever the branches, so streams never shift
                    let jitter: [[f64; 3]; 25] = std::array::from_fn(|_| {
                        std::array::from_fn(|_| StandardNormal.sample(&mut rng))
                    });
                    let extra: [[f64; 3]; 25] = std::array::from_fn(|_| {
                        std::array::from_fn(|_| StandardNormal.sample(&mut rng))
                    });
                    let glitch: [[f64; 5]; 25] = std::array::from_fn(|_| {
                        let mut g: [f64; 5] =
                            std::array::from_fn(|_| StandardNormal.sample(&mut rng));
                        g[3] = rng.random_range(0.0..1.0);
                        g[4] = rng.random_range(0.05..0.25);
                        g
                    });
                    measure_body(
                        sim, who, b, &parts, noise, cos_away, &jitter, &extra, &glitch,
                    )
                })
            })
            .collect();
        KinectTrack { samples }
    }

    fn sample(&self, k: usize) -> &[Measured; 2] {
        &self.samples[k.min(self.samples.len() - 1)]
    }

    /// Sensor frame k, [wearer, interactee], Kinect camera space.
    pub fn frame(&self, k: usize) -> [[[f64; 3]; 25]; 2] {
        self.sample(k).map(|m| m.joints)
    }

    /// The stream resampled at video time `t`: linear between the two sensor frames around it.
    pub fn at_video(&self, clock: &MocapClock, t: f64) -> [[[f64; 3]; 25]; 2] {
        let x = (clock.mocap_s(t) * KINECT_FPS).max(0.0);
        let k = x.floor() as usize;
        let s = x - k as f64;
        let (a, b) = (self.frame(k), self.frame(k + 1));
        std::array::from_fn(|who| {
            std::array::from_fn(|j| {
                std::array::from_fn(|c| a[who][j][c] + s * (b[who][j][c] - a[who][j][c]))
            })
        })
    }

    /// What the tracker did at the sensor frames nearest the video frame times `ts`.
    pub fn truth(&self, clock: &MocapClock, ts: impl Iterator<Item = f64>) -> KinectTruth {
        let (mut inferred, mut away, mut n) = ([0usize; 2], [0usize; 2], 0usize);
        for t in ts {
            let k = (clock.mocap_s(t) * KINECT_FPS).max(0.0).round() as usize;
            for (who, m) in self.sample(k).iter().enumerate() {
                inferred[who] += m.inferred;
                away[who] += m.facing_away as usize;
            }
            n += 1;
        }
        let n = n.max(1) as f64;
        KinectTruth {
            inferred_fraction: inferred.map(|c| c as f64 / (n * LIMB_PARENTS.len() as f64)),
            facing_away_fraction: away.map(|c| c as f64 / n),
        }
    }
}

/// One person at one sensor frame.
#[allow(clippy::too_many_arguments)]
fn measure_body(
    sim: &Simulation,
    who: usize,
    b: &Body,
    parts: &[Part],
    noise: &KinectNoise,
    cos_away: f64,
    jitter: &[[f64; 3]; 25],
    extra: &[[f64; 3]; 25],
    glitch: &[[f64; 5]; 25],
) -> Measured {
    let truth = sim.kinect_raw(who, b);
    let mut out = truth;
    for (j, p) in out.iter_mut().enumerate() {
        for c in 0..3 {
            p[c] += noise.jitter_m * jitter_scale(j) * jitter[j][c];
        }
        // glitch[j]: a direction (0..3), a uniform draw (3) and a size in metres (4)
        let g = glitch[j];
        if g[3] < noise.outlier_rate * outlier_scale(j) {
            let dir = V3::new(g[0], g[1], g[2]).normalize();
            for c in 0..3 {
                p[c] += g[4] * dir[c];
            }
        }
    }
    let mut inferred = 0;
    if noise.inferred {
        let down = V3::new(0.0, -1.0, 0.0);
        for &(j, parent) in &LIMB_PARENTS {
            if !hidden(v3(truth[j]), who, j, parts) {
                continue;
            }
            inferred += 1;
            let bone = v3(truth[j]) - v3(truth[parent]);
            let len = bone.norm();
            let dir = (bone / len.max(1e-9) + down).normalize();
            let guess = v3(out[parent]) + dir * len;
            for c in 0..3 {
                out[j][c] = guess[c] + noise.inferred_sd_m * extra[j][c];
            }
        }
    }
    let forward = sim.kinect[who].to_sensor_dir(b.forward());
    let to_sensor = -v3(truth[1]);
    let (f, s) = (
        V3::new(forward.x, 0.0, forward.z),
        V3::new(to_sensor.x, 0.0, to_sensor.z),
    );
    let facing_away =
        noise.facing_away && f.norm() > 1e-9 && f.normalize().dot(&s.normalize()) < cos_away;
    if facing_away {
        for &(l, r) in &LEFT_RIGHT {
            out.swap(l, r);
        }
    }
    Measured {
        joints: out,
        inferred,
        facing_away,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::openpose::DetectorNoise;
    use crate::sim::SeqSpec;
    use you2me_core::{Activity, Capture};

    fn sim(activity: Activity, seed: u64, frames: usize) -> Simulation {
        let spec = SeqSpec {
            capture: Capture::Kinect,
            name: format!("k{seed}"),
            activity,
            seed,
            wearer_id: 0,
            wearer_first: true,
            sitting: true,
            kinect_roll_deg: 0.0,
            session_seed: seed,
            session: None,
        };
        Simulation::new(&spec, frames, 1.0, 64, &DetectorNoise::default())
    }

    fn track(sim: &Simulation, noise: &KinectNoise) -> KinectTrack {
        let end = sim.frames.last().map_or(0.0, |f| f.t);
        KinectTrack::measure(sim, noise, sim.clock.mocap_s(end))
    }

    #[test]
    fn a_perfect_tracker_resamples_the_truth() {
        let s = sim(Activity::Sports, 3, 120);
        let t = track(&s, &KinectNoise::EXACT);
        let mut d = Vec::new();
        for f in &s.frames {
            let m = t.at_video(&s.clock, f.t);
            for (who, b) in [&f.wearer, &f.interactee].into_iter().enumerate() {
                let truth = s.kinect_raw(who, b);
                for j in 0..25 {
                    d.push((v3(m[who][j]) - v3(truth[j])).norm());
                }
            }
        }
        // linear between sensor frames 33 ms apart: millimetres, 2 cm for a running foot
        d.sort_by(f64::total_cmp);
        assert!(
            d[d.len() / 2] < 0.002 && d[d.len() - 1] < 0.02,
            "{:?}",
            &d[d.len() - 3..]
        );
    }

    #[test]
    fn jitter_has_its_spread_and_backs_are_taken_for_fronts() {
        let noise = KinectNoise {
            inferred: false,
            outlier_rate: 0.0,
            ..KinectNoise::default()
        };
        let (mut sq, mut n, mut swapped) = (0.0, 0, 0);
        let mut runs: Vec<Simulation> = (0..4)
            .map(|i| sim(Activity::ALL[i], 70 + i as u64, 600))
            .collect();
        // and a conversation whose wearer's sensor stands behind them instead
        let mut behind = sim(Activity::Conversation, 75, 300);
        let (k, place) = (behind.kinect[0], behind.frames[0].wearer.spine_base);
        let p = k.position_world_m;
        behind.kinect[0] = crate::sim::KinectSensor {
            position_world_m: [2.0 * place.x - p[0], p[1], 2.0 * place.z - p[2]],
            yaw_rad: k.yaw_rad + std::f64::consts::PI,
            ..k
        };
        runs.push(behind);
        for s in &runs {
            let t = track(s, &noise);
            for (k, m) in t.samples.iter().enumerate() {
                let (w, _) = s.bodies_at(s.clock.video_s(k as f64 / KINECT_FPS));
                let truth = s.kinect_raw(0, &w);
                let m = &m[0];
                if m.facing_away {
                    swapped += 1;
                    // the measured left shoulder is the true right one, up to jitter
                    assert!((v3(m.joints[4]) - v3(truth[8])).norm() < 0.05);
                    continue;
                }
                // SpineShoulder: a fifth of the wrists' jitter
                sq += (v3(m.joints[20]) - v3(truth[20])).norm_squared();
                n += 3;
            }
        }
        let sd = (sq / n as f64).sqrt();
        let expected = jitter_scale(20) * noise.jitter_m;
        assert!(
            (sd - expected).abs() < 0.1 * expected,
            "torso jitter {sd} m"
        );
        // the conversation's wearer faces the partner, so away from a sensor behind them
        assert!(
            swapped >= 300,
            "{swapped} frames faced away from the sensor"
        );
    }

    #[test]
    fn glitches_come_at_their_rate() {
        let noise = KinectNoise {
            jitter_m: 0.0,
            inferred: false,
            facing_away: false,
            ..KinectNoise::default()
        };
        let (mut thrown, mut n) = (0, 0);
        for (i, act) in Activity::ALL.into_iter().enumerate() {
            let s = sim(act, 90 + i as u64, 600);
            let t = track(&s, &noise);
            for (k, m) in t.samples.iter().enumerate() {
                let (w, _) = s.bodies_at(s.clock.video_s(k as f64 / KINECT_FPS));
                let truth = s.kinect_raw(0, &w);
                // the left wrist: thrown by 5-25 cm or exactly in place
                let d = (v3(m[0].joints[6]) - v3(truth[6])).norm();
                assert!(d < 1e-9 || (0.05 - 1e-9..0.25 + 1e-9).contains(&d), "{d}");
                thrown += (d > 0.01) as usize;
                n += 1;
            }
        }
        let rate = thrown as f64 / n as f64;
        assert!((rate - noise.outlier_rate).abs() < 0.006, "{thrown} of {n}");
    }

    #[test]
    fn hidden_limb_joints_are_inferred_now_and_then() {
        let noise = KinectNoise::default();
        let mut fractions = Vec::new();
        for (i, act) in Activity::ALL.into_iter().enumerate() {
            let s = sim(act, 80 + i as u64, 600);
            let t = track(&s, &noise);
            let truth = t.truth(&s.clock, s.frames.iter().map(|f| f.t));
            fractions.extend(truth.inferred_fraction);
        }
        // each person has a sensor in front: the partner and their own limbs hide some joints
        // some of the time, never most of them
        let mean = fractions.iter().sum::<f64>() / fractions.len() as f64;
        assert!(mean > 0.02 && mean < 0.3, "{fractions:?}");
        assert!(fractions.iter().all(|f| *f < 0.5), "{fractions:?}");
    }

    #[test]
    fn segment_distance_of_known_cases() {
        let z = V3::zeros();
        let x = V3::new(1.0, 0.0, 0.0);
        // parallel, one above the other
        let d = segment_distance(z, x, V3::new(0.0, 0.5, 0.0), V3::new(1.0, 0.5, 0.0));
        assert!((d - 0.5).abs() < 1e-12);
        // crossing at right angles, 0.2 apart in z
        let d = segment_distance(z, x, V3::new(0.5, -1.0, 0.2), V3::new(0.5, 1.0, 0.2));
        assert!((d - 0.2).abs() < 1e-12);
        // beyond the end: end point to end point
        let d = segment_distance(z, x, V3::new(2.0, 0.0, 0.0), V3::new(3.0, 0.0, 0.0));
        assert!((d - 1.0).abs() < 1e-12);
        // a point
        let d = segment_distance(z, x, V3::new(0.5, 0.3, 0.0), V3::new(0.5, 0.3, 0.0));
        assert!((d - 0.3).abs() < 1e-12);
    }

    #[test]
    fn a_part_in_front_hides_and_one_behind_does_not() {
        let joint = V3::new(0.0, 0.0, 3.0);
        let part = |a: V3, b: V3, person: usize, carries: [usize; 4]| Part {
            a,
            b,
            r: 0.05,
            person,
            carries,
        };
        let (x0, x1) = (V3::new(-0.3, 0.0, 2.5), V3::new(0.3, 0.0, 2.5));
        let front = [part(x0, x1, 1, [9; 4])];
        let behind = [part(
            x0 + V3::new(0.0, 0.0, 1.0),
            x1 + V3::new(0.0, 0.0, 1.0),
            1,
            [9; 4],
        )];
        // the bone carrying the joint never hides it, even pointing at the sensor; the same
        // bone of the other person does
        let own = [part(joint, V3::new(0.0, 0.0, 2.7), 0, [5; 4])];
        let others = [part(joint, V3::new(0.0, 0.0, 2.7), 1, [5; 4])];
        assert!(hidden(joint, 0, 5, &front));
        assert!(!hidden(joint, 0, 5, &behind));
        assert!(!hidden(joint, 0, 5, &own));
        assert!(hidden(joint, 0, 5, &others));
    }
}
