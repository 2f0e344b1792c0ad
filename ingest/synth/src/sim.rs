//! One sequence in memory: the scenario sampled at the frame times, the chest camera, the
//! simulated detections, the homographies, and the fixed sensors (Kinect, mocap clock).

use crate::body::{pose_body, rot_y, rot_z, Body, V3};
use crate::camera::{pairwise_homography, CameraPose, Intrinsics};
use crate::motion::Scenario;
use crate::num::mix64;
use crate::openpose::{detect, Detection, DetectorNoise};
use crate::render::{body_prims, Look, Room};
use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::f64::consts::PI;
use you2me_core::{Activity, Capture};

/// Frame rate of the synchronised release (GoPro frames at 30 fps).
pub const FPS: f64 = 30.0;

/// What defines one sequence.
#[derive(Debug, Clone)]
pub struct SeqSpec {
    pub capture: Capture,
    pub name: String,
    pub activity: Activity,
    pub seed: u64,
    /// Panoptic: the wearer's body id (the interactee has the other of 0/1).
    pub wearer_id: i64,
    /// Panoptic: whether the wearer is listed first in `bodies`.
    pub wearer_first: bool,
    /// Whether people may sit ([`crate::SynthConfig::sitting`]).
    pub sitting: bool,
    /// The Kinects' roll ([`crate::SynthConfig::kinect_roll_deg`]).
    pub kinect_roll_deg: f64,
    /// The seed of what a session shares (the room, the clothes, the Kinects' roll); the
    /// sequence's own seed when it is a session of its own.
    pub session_seed: u64,
    /// The session's name (its first sequence's), when sessions hold several sequences.
    pub session: Option<String>,
}

/// A fixed Kinect v2 in the room. Camera space: X to the sensor's left, Y up, Z out of the
/// sensor (Microsoft's CameraSpacePoint), i.e. our body-local (left, up, forward) convention.
///
/// Each person has their own sensor in front of them, past the partner and off to one side so
/// that the partner rarely blocks the view: the Kinect tracks a body facing it (it cannot tell
/// a back from a front), and the release's gt-interactee poses face one axis of their frame
/// (`scripts/calibration/kinect_tracking_stats.py`), as a sensor in front gives.
///
/// A sensor that is not level is rolled about its optical axis (`roll_rad`, positive turning
/// its X axis up): its Y, the ground truth's up, then leans away from the floor's normal.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct KinectSensor {
    pub position_world_m: [f64; 3],
    pub yaw_rad: f64,
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub roll_rad: f64,
}

impl KinectSensor {
    pub fn to_sensor(self, p: [f64; 3]) -> [f64; 3] {
        let d = V3::new(p[0], p[1], p[2])
            - V3::new(
                self.position_world_m[0],
                self.position_world_m[1],
                self.position_world_m[2],
            );
        let q = self.to_sensor_dir(d);
        [q.x, q.y, q.z]
    }

    /// A world direction in sensor space (the rotation only).
    pub fn to_sensor_dir(self, d: V3) -> V3 {
        let level = rot_y(self.yaw_rad).transpose() * d;
        if self.roll_rad == 0.0 {
            // bit for bit the level sensor's numbers
            level
        } else {
            rot_z(self.roll_rad).transpose() * level
        }
    }
}

/// The mocap's own clock: `mocap_s = offset_s + video_s * (1 + eps)`; Panoptic
/// `univTime = univ_zero_ms + 1000 * mocap_s`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct MocapClock {
    pub offset_s: f64,
    pub eps: f64,
    pub univ_zero_ms: f64,
}

impl MocapClock {
    pub fn mocap_s(&self, video_s: f64) -> f64 {
        self.offset_s + video_s * (1.0 + self.eps)
    }
    pub fn video_s(&self, mocap_s: f64) -> f64 {
        (mocap_s - self.offset_s) / (1.0 + self.eps)
    }
}

/// Everything about one frame.
#[derive(Debug, Clone)]
pub struct FrameSim {
    pub t: f64,
    pub wearer: Body,
    pub interactee: Body,
    pub cam: CameraPose,
    pub det: Detection,
    pub ball: Option<V3>,
    /// Panoptic per-joint confidences of [wearer, interactee].
    pub conf: [[f64; 19]; 2],
}

pub struct Simulation {
    pub spec: SeqSpec,
    pub scenario: Scenario,
    pub intr: Intrinsics,
    pub frames: Vec<FrameSim>,
    /// `pairs[n - 1]`: homography of the motion frame n -> n+1 (mirrored 100x100, H11 = 1).
    pub pairs: Vec<Matrix3<f64>>,
    pub room: Room,
    pub looks: [Look; 2],
    /// The Kinects of [wearer, interactee].
    pub kinect: [KinectSensor; 2],
    pub clock: MocapClock,
    /// Panoptic base confidence per joint of [wearer, interactee].
    conf_base: [[f64; 19]; 2],
}

/// Independent random streams of one sequence, so that e.g. detector draws never shift motion.
pub(crate) fn stream(seed: u64, which: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix64(seed ^ mix64(which)))
}

/// -1 or +1 with equal odds (one uniform draw).
fn random_sign(rng: &mut ChaCha8Rng) -> f64 {
    if rng.random_range(0.0..1.0_f64) < 0.5 {
        -1.0
    } else {
        1.0
    }
}

/// Wrists' midpoint when the hands are together, else the right wrist: where a ball is held.
fn ball_hold(b: &Body) -> V3 {
    let f = b.forward();
    if (b.wrist[0] - b.wrist[1]).norm() < 0.3 {
        (b.wrist[0] + b.wrist[1]) * 0.5 + f * 0.06
    } else {
        b.wrist[1] + f * 0.06
    }
}

impl Simulation {
    pub fn new(
        spec: &SeqSpec,
        frames: usize,
        coupling: f64,
        image_size: u32,
        noise: &DetectorNoise,
    ) -> Simulation {
        let mut rng_motion = stream(spec.seed, 1);
        let mut rng_look = stream(spec.session_seed, 2);
        let mut rng_det = stream(spec.seed, 3);
        let mut rng_clock = stream(spec.seed, 4);
        let mut rng_conf = stream(spec.seed, 5);
        // its own stream, so that level sensors leave every other draw as it was
        let mut rng_roll = stream(spec.session_seed, 8);
        let duration = frames as f64 / FPS;
        let scenario = Scenario::new(
            &mut rng_motion,
            spec.activity,
            coupling,
            duration,
            spec.sitting,
        );
        let intr = Intrinsics::chest(image_size);
        let room = Room::random(&mut rng_look);
        let looks = [Look::random(&mut rng_look), Look::random(&mut rng_look)];

        let lay = &scenario.layout;
        let kinect = [0usize, 1].map(|who| {
            // the person's place, and the yaw from them towards the partner
            let toward = if who == 0 { 0.0 } else { PI };
            let place = scenario.home_xz(who);
            let side = random_sign(&mut rng_clock);
            let yaw =
                lay.axis_yaw + toward + side * rng_clock.random_range(10.0..25.0_f64).to_radians();
            let range = rng_clock.random_range(2.6..3.4);
            let kpos = [
                place[0] + range * yaw.sin(),
                rng_clock.random_range(0.8..1.2),
                place[1] + range * yaw.cos(),
            ];
            // facing back at the person, aimed within a few degrees
            let yaw_rad = yaw + PI + rng_clock.random_range(-0.1..0.1);
            let roll_rad = if spec.kinect_roll_deg > 0.0 {
                let sign = random_sign(&mut rng_roll);
                let max = spec.kinect_roll_deg.to_radians();
                sign * rng_roll.random_range(0.5 * max..=max)
            } else {
                0.0
            };
            KinectSensor {
                position_world_m: kpos,
                yaw_rad,
                roll_rad,
            }
        });
        let eps_sign = random_sign(&mut rng_clock);
        let clock = MocapClock {
            offset_s: rng_clock.random_range(2.0..6.0),
            eps: eps_sign * rng_clock.random_range(2e-4..1e-3),
            univ_zero_ms: rng_clock.random_range(30_000.0..90_000.0_f64).round(),
        };
        let mut conf_base = [[0.0; 19]; 2];
        for b in conf_base.iter_mut() {
            for c in b.iter_mut() {
                *c = rng_conf.random_range(0.45..0.85);
            }
        }

        let mut sim = Simulation {
            spec: spec.clone(),
            scenario,
            intr,
            frames: Vec::with_capacity(frames),
            pairs: Vec::new(),
            room,
            looks,
            kinect,
            clock,
            conf_base,
        };
        for n in 0..frames {
            let t = n as f64 / FPS;
            let (wearer, interactee) = sim.bodies_at(t);
            let cam = CameraPose::chest(&wearer, sim.scenario.wearer.scale);
            let mut own = Vec::new();
            body_prims(&wearer, &sim.looks[0], true, &mut own);
            let det = detect(
                &mut rng_det,
                &interactee,
                sim.scenario.interactee.height_m,
                &cam,
                &sim.intr,
                noise,
                &own,
            );
            let ball = sim.ball_at(t, &wearer, &interactee);
            let conf = sim.draw_conf(&mut rng_conf);
            sim.frames.push(FrameSim {
                t,
                wearer,
                interactee,
                cam,
                det,
                ball,
                conf,
            });
        }
        sim.pairs = sim
            .frames
            .windows(2)
            .map(|w| pairwise_homography(&sim.intr, &w[0].cam.r_wc, &w[1].cam.r_wc))
            .collect();
        sim
    }

    /// [wearer, interactee] bodies at video time `t`.
    pub fn bodies_at(&self, t: f64) -> (Body, Body) {
        let [pw, pi] = self.scenario.sample(t);
        (
            pose_body(&self.scenario.wearer, &pw),
            pose_body(&self.scenario.interactee, &pi),
        )
    }

    /// Panoptic-style confidences for one frame: around each joint's base, rarely -1.
    pub fn draw_conf<R: Rng>(&self, rng: &mut R) -> [[f64; 19]; 2] {
        let mut out = [[0.0; 19]; 2];
        for (b, row) in out.iter_mut().enumerate() {
            for (j, c) in row.iter_mut().enumerate() {
                let invalid: f64 = rng.random_range(0.0..1.0);
                let jitter: f64 = rng.random_range(-0.08..0.08);
                *c = if invalid < 0.003 {
                    -1.0
                } else {
                    (self.conf_base[b][j] + jitter).clamp(0.3, 0.9)
                };
            }
        }
        out
    }

    /// The ball (throw-catch): in flight on a parabola between the hands, else in the hands
    /// of whoever caught it last.
    fn ball_at(&self, t: f64, wearer: &Body, interactee: &Body) -> Option<V3> {
        let flights = self.scenario.flights();
        if flights.is_empty() {
            return None;
        }
        let idx = flights.partition_point(|f| f.release <= t);
        if idx > 0 {
            let f = flights[idx - 1];
            if t <= f.arrive {
                let (w0, i0) = self.bodies_at(f.release);
                let (w1, i1) = self.bodies_at(f.arrive);
                let (from, to) = if f.by_wearer {
                    (ball_hold(&w0), ball_hold(&i1))
                } else {
                    (ball_hold(&i0), ball_hold(&w1))
                };
                let dur = (f.arrive - f.release).max(1e-6);
                let s = (t - f.release) / dur;
                let h = 9.81 * dur * dur / 8.0;
                return Some(from + (to - from) * s + V3::new(0.0, 4.0 * h * s * (1.0 - s), 0.0));
            }
            // caught: with the catcher until the next release
            return Some(if f.by_wearer {
                ball_hold(interactee)
            } else {
                ball_hold(wearer)
            });
        }
        let first = flights[0];
        Some(if first.by_wearer {
            ball_hold(wearer)
        } else {
            ball_hold(interactee)
        })
    }

    /// Kinect camera-space joints (metres) of a body, in the sensor of person `who` (0 the
    /// wearer, 1 the interactee).
    pub fn kinect_raw(&self, who: usize, b: &Body) -> [[f64; 3]; 25] {
        let mut out = b.kinect25();
        for p in out.iter_mut() {
            *p = self.kinect[who].to_sensor(*p);
        }
        out
    }

    /// Panoptic joints19 in the Panoptic world frame: centimetres, y down; z is negated too so
    /// the frame stays right-handed (a rotation by pi about x).
    pub fn panoptic_cm(b: &Body) -> [[f64; 3]; 19] {
        let mut out = b.panoptic19();
        for p in out.iter_mut() {
            *p = [100.0 * p[0], -100.0 * p[1], -100.0 * p[2]];
        }
        out
    }
}

/// Kinect release normalisation (shoulder width 0.1, SpineBase at 0.5): the one of
/// `you2me_core`, which the raw-recording ingest applies too.
pub fn kinect_released(raw: &[[f64; 3]; 25]) -> [[f64; 3]; 25] {
    let v = you2me_core::skeleton::kinect_release_normalise(raw);
    let mut out = [[0.0; 3]; 25];
    out.copy_from_slice(&v);
    out
}
