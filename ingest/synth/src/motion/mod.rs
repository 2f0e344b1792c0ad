//! The generative motion model: one [`Scenario`] per sequence, a pure function of time.
//!
//! Everything is closed-form in continuous time (sums of sinusoids, smoothed step schedules,
//! event trains), so a pose can be evaluated at any instant: the synchronised frames at
//! `(N-1)/30 s`, and the unsynchronised mocap streams on their own clocks.
//!
//! Each person has an "own" activity generator. The interactee's motion is exactly its own.
//! The wearer's upper body (hand targets, lean, nods, head turn) and, in sports, its lateral
//! shuffle and crouch are `(1 - c) * own + c * response`, where the response is an
//! activity-specific function of the interactee's motion and `c` is the coupling.

use crate::body::{PoseParams, Subject};
use crate::num::{bump, lerp, lerp3, smoothstep};
use rand::Rng;
use serde::Serialize;
use std::f64::consts::{PI, TAU};
use you2me_core::Activity;

mod actors;
pub use actors::*;

/// Sum of sinusoids: a smooth, bounded random process.
#[derive(Debug, Clone)]
pub struct Osc {
    terms: Vec<[f64; 3]>,
}

impl Osc {
    pub fn new<R: Rng>(rng: &mut R, n: usize, f_lo: f64, f_hi: f64, rms: f64) -> Osc {
        let a = rms * (2.0 / n.max(1) as f64).sqrt();
        let terms = (0..n)
            .map(|_| {
                [
                    a * rng.random_range(0.6..1.4),
                    TAU * rng.random_range(f_lo..f_hi),
                    rng.random_range(0.0..TAU),
                ]
            })
            .collect();
        Osc { terms }
    }
    pub fn at(&self, t: f64) -> f64 {
        self.terms
            .iter()
            .map(|[a, w, p]| a * (w * t + p).sin())
            .sum()
    }
}

fn osc3<R: Rng>(rng: &mut R, f_lo: f64, f_hi: f64, rms: f64) -> [Osc; 3] {
    [
        Osc::new(rng, 3, f_lo, f_hi, rms),
        Osc::new(rng, 3, f_lo, f_hi, rms),
        Osc::new(rng, 3, f_lo, f_hi, rms),
    ]
}

fn at3(o: &[Osc; 3], t: f64) -> [f64; 3] {
    [o[0].at(t), o[1].at(t), o[2].at(t)]
}

fn add3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Piecewise-constant values with smooth transitions of `trans` seconds at each start.
#[derive(Debug, Clone)]
pub struct Steps<const N: usize> {
    starts: Vec<f64>,
    values: Vec<[f64; N]>,
    trans: f64,
}

impl<const N: usize> Steps<N> {
    pub fn constant(value: [f64; N]) -> Steps<N> {
        Steps {
            starts: Vec::new(),
            values: vec![value],
            trans: 1.0,
        }
    }

    pub fn at(&self, t: f64) -> [f64; N] {
        let idx = self.starts.partition_point(|&s| s <= t);
        if idx == 0 {
            return self.values[0];
        }
        let i = idx - 1;
        if i == 0 {
            return self.values[0];
        }
        let s = smoothstep((t - self.starts[i]) / self.trans);
        let (a, b) = (self.values[i - 1], self.values[i]);
        let mut out = [0.0; N];
        for k in 0..N {
            out[k] = lerp(a[k], b[k], s);
        }
        out
    }
}

/// Postures and their leg/trunk parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Posture {
    Stand,
    Sit,
    Squat,
    Lean,
}

impl Posture {
    /// [hip flexion, knee flexion, trunk lean, sitting weight (hands rest on the lap)].
    fn params(self) -> [f64; 4] {
        match self {
            Posture::Stand => [0.05, 0.07, 0.03, 0.0],
            Posture::Sit => [1.52, 1.55, -0.05, 1.0],
            Posture::Squat => [1.85, 2.1, 0.55, 0.0],
            Posture::Lean => [0.15, 0.08, 0.40, 0.0],
        }
    }
}

/// Posture mix per activity: (posture, weight, min s, max s).
fn posture_mix(activity: Activity) -> &'static [(Posture, f64, f64, f64)] {
    match activity {
        // The release's three labelled Kinect conversations never sit, two of its five hand
        // games partly do (29 % and 40 % of their frames), and its six throw-catch sequences
        // crouch in 2-7 % of theirs (the lower vocabulary, `crate::calibration`).
        Activity::Conversation => &[
            (Posture::Stand, 0.8, 8.0, 25.0),
            (Posture::Sit, 0.1, 8.0, 25.0),
            (Posture::Lean, 0.1, 3.0, 8.0),
        ],
        Activity::HandGames => &[
            (Posture::Stand, 0.7, 10.0, 30.0),
            (Posture::Sit, 0.3, 10.0, 30.0),
        ],
        Activity::ThrowCatch => &[
            (Posture::Stand, 0.88, 6.0, 15.0),
            (Posture::Squat, 0.07, 1.5, 3.0),
            (Posture::Lean, 0.05, 1.5, 3.0),
        ],
        Activity::Sports => &[
            (Posture::Stand, 0.85, 4.0, 10.0),
            (Posture::Lean, 0.15, 1.0, 2.5),
        ],
    }
}

/// One entry of a (value, weight, min s, max s) mix, drawn with probability proportional to
/// its weight.
fn pick_weighted<R: Rng, V: Copy>(rng: &mut R, mix: &[(V, f64, f64, f64)]) -> (V, f64, f64, f64) {
    let total: f64 = mix.iter().map(|m| m.1).sum();
    let mut x = rng.random_range(0.0..total);
    for m in mix {
        if x < m.1 {
            return *m;
        }
        x -= m.1;
    }
    mix[0]
}

fn posture_schedule<R: Rng>(
    rng: &mut R,
    activity: Activity,
    t0: f64,
    t1: f64,
    sitting: bool,
) -> (Steps<4>, Vec<(f64, Posture)>) {
    let mix = posture_mix(activity);
    let mut starts = Vec::new();
    let mut values = Vec::new();
    let mut labels = Vec::new();
    let mut t = t0;
    while t < t1 {
        let mut pick = pick_weighted(rng, mix);
        if !sitting && pick.0 == Posture::Sit {
            pick.0 = Posture::Stand;
        }
        starts.push(t);
        values.push(pick.0.params());
        labels.push((t, pick.0));
        t += rng.random_range(pick.2..pick.3);
    }
    (
        Steps {
            starts,
            values,
            trans: 1.2,
        },
        labels,
    )
}

/// Twist of the trunk against the pelvis (rms, radians). The release's hip line turns against
/// the shoulder line by 11 deg (sd) in throw-catch and 6 deg in conversation
/// (`crate::calibration`); in hand games most of the chest's turn from the partner is twist.
fn twist_rms(activity: Activity) -> f64 {
    match activity {
        Activity::ThrowCatch => 0.19,
        Activity::Conversation => 0.10,
        Activity::HandGames => 0.06,
        Activity::Sports => 0.12,
    }
}

/// How a standing person places the feet: per leg an abduction (stance width) and a hip
/// flexion (one foot ahead of the other), held 2-8 s. The release's standing ankles range
/// 12-15 cm (sd) sideways and 3-5 cm fore and aft (`crate::calibration`).
fn stance_schedule<R: Rng>(rng: &mut R, t0: f64, t1: f64) -> Steps<4> {
    let (mut starts, mut values) = (Vec::new(), Vec::new());
    let mut t = t0;
    while t < t1 {
        starts.push(t);
        values.push([
            rng.random_range(-0.06..0.12),
            rng.random_range(-0.06..0.12),
            rng.random_range(-0.08..0.08),
            rng.random_range(-0.08..0.08),
        ]);
        t += rng.random_range(2.0..8.0);
    }
    Steps {
        starts,
        values,
        trans: 0.6,
    }
}

/// What a standing person's arms do between actions: hang, rest on the hips, or fold across the
/// chest. The release's standing wrists sit further out and spread more sideways than hanging
/// arms alone give (`crate::calibration`).
fn idle_mix(activity: Activity) -> &'static [([f64; 2], f64, f64, f64)] {
    // ([on the hips, folded], weight, min s, max s)
    match activity {
        Activity::Conversation => &[
            ([0.0, 0.0], 0.7, 4.0, 15.0),
            ([1.0, 0.0], 0.18, 4.0, 12.0),
            ([0.0, 1.0], 0.12, 4.0, 12.0),
        ],
        Activity::HandGames => &[
            ([0.0, 0.0], 0.8, 4.0, 15.0),
            ([1.0, 0.0], 0.1, 3.0, 8.0),
            ([0.0, 1.0], 0.1, 3.0, 8.0),
        ],
        Activity::ThrowCatch => &[([0.0, 0.0], 0.85, 4.0, 15.0), ([1.0, 0.0], 0.15, 3.0, 8.0)],
        Activity::Sports => &[([0.0, 0.0], 1.0, 10.0, 20.0)],
    }
}

fn idle_schedule<R: Rng>(rng: &mut R, activity: Activity, t0: f64, t1: f64) -> Steps<2> {
    let mix = idle_mix(activity);
    let (mut starts, mut values) = (Vec::new(), Vec::new());
    let mut t = t0;
    while t < t1 {
        let pick = pick_weighted(rng, mix);
        starts.push(t);
        values.push(pick.0);
        t += rng.random_range(pick.2..pick.3);
    }
    Steps {
        starts,
        values,
        trans: 0.8,
    }
}

/// The upper-body "action" of a person: wrist targets with per-hand envelopes (0 = rest pose),
/// and small trunk/head offsets.
#[derive(Debug, Clone, Copy, Default)]
pub struct Action {
    pub hands: [[f64; 3]; 2],
    pub env: [f64; 2],
    pub lean: f64,
    pub nod: f64,
    pub head_yaw: f64,
}

impl Action {
    /// The hand targets turned about the vertical through SpineShoulder by `angle` (radians,
    /// positive = to the left): an action aimed straight ahead, aimed at a partner who stands
    /// `angle` to the left of the chest's forward.
    pub fn toward(self, angle: f64) -> Action {
        if angle == 0.0 {
            return self;
        }
        let (sin, cos) = angle.sin_cos();
        let mut hands = self.hands;
        for (i, h) in hands.iter_mut().enumerate() {
            // hand targets are [outward, up, forward]; outward is +left for the left hand
            let side = if i == 0 { 1.0 } else { -1.0 };
            let (left, forward) = (side * h[0], h[2]);
            let (left, forward) = (forward * sin + left * cos, forward * cos - left * sin);
            h[0] = side * left;
            h[2] = forward;
        }
        Action { hands, ..self }
    }

    /// A mirror image: left and right swap (targets are already side-relative), turns reverse.
    pub fn mirrored(self) -> Action {
        Action {
            hands: [self.hands[1], self.hands[0]],
            env: [self.env[1], self.env[0]],
            head_yaw: -self.head_yaw,
            ..self
        }
    }
}

// ---------------------------------------------------------------- the scenario

#[derive(Debug, Clone)]
enum Actor {
    Convo(ConvoActor),
    Clap(ClapActor),
    Catch,
    Sports(SportsActor),
}

/// Facts about the sequence that the truth file records.
#[derive(Debug, Clone, Serialize)]
pub struct Layout {
    pub distance_m: f64,
    pub centre_xz: [f64; 2],
    /// Heading of the wearer->interactee axis (radians, world yaw convention).
    pub axis_yaw: f64,
    /// Response lag of the wearer (s).
    pub lag_s: f64,
    /// How far the wearer's chest is turned from the interactee (radians, positive = to the
    /// wearer's left), held for the sequence. In the release's hand games the wrists meet
    /// 14-21 cm to one side of the chest (`crate::calibration`); in its other activities the
    /// chest faces the partner.
    pub facing_offset: f64,
}

#[derive(Debug, Clone)]
pub struct Scenario {
    pub activity: Activity,
    pub coupling: f64,
    pub wearer: Subject,
    pub interactee: Subject,
    pub layout: Layout,
    pub postures: [Vec<(f64, Posture)>; 2],
    post: [Steps<4>; 2],
    own: [Actor; 2],
    chain: Option<Chain>,
    own_chain: Option<Chain>,
    yaw_osc: [Osc; 2],
    twist: [Osc; 2],
    lean_osc: [Osc; 2],
    sway: [[Osc; 2]; 2],
    look_away: Vec<(f64, f64, f64)>,
    jitter: [[Osc; 3]; 2],
    step_phase: [f64; 2],
    idle: [Steps<2>; 2],
    /// Per person: [left, right] hip abduction and [left, right] hip flexion of the stance.
    stance: [Steps<4>; 2],
}

/// Time margin around the video covered by every schedule (the unsynchronised mocap streams
/// start a few seconds before the video and end after it).
pub const MARGIN_S: f64 = 20.0;

/// Keep people inside the 8 x 8 m room.
const ROOM_LIMIT: f64 = 3.4;

impl Scenario {
    /// `sitting = false` turns every sitting stretch into standing, with the same draws.
    pub fn new<R: Rng>(
        rng: &mut R,
        activity: Activity,
        coupling: f64,
        duration: f64,
        sitting: bool,
    ) -> Scenario {
        let (t0, t1) = (-MARGIN_S, duration + MARGIN_S);
        let wearer = Subject::sample(rng);
        let interactee = Subject::sample(rng);
        let distance = match activity {
            // hands must meet in pat-a-cake, so the pair stands within arm's reach
            Activity::HandGames => rng.random_range(1.1..1.3),
            Activity::Conversation => rng.random_range(1.5..2.2),
            Activity::ThrowCatch => rng.random_range(2.0..2.5),
            Activity::Sports => rng.random_range(1.8..2.5),
        };
        let lag_s = match activity {
            Activity::Conversation => rng.random_range(0.4..0.6),
            Activity::HandGames => 0.03,
            Activity::ThrowCatch => 0.0,
            Activity::Sports => rng.random_range(0.25..0.4),
        };
        let layout = Layout {
            distance_m: distance,
            centre_xz: [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)],
            axis_yaw: rng.random_range(-PI..PI),
            lag_s,
            facing_offset: 0.0,
        };
        let (pw, lw) = posture_schedule(rng, activity, t0, t1, sitting);
        let (pi, li) = posture_schedule(rng, activity, t0, t1, sitting);
        let (kw, ki) = (wearer.scale, interactee.scale);
        let (own, chain, own_chain) = match activity {
            Activity::Conversation => (
                [
                    Actor::Convo(ConvoActor::new(rng, kw, t0, t1)),
                    Actor::Convo(ConvoActor::new(rng, ki, t0, t1)),
                ],
                None,
                None,
            ),
            Activity::HandGames => (
                [
                    Actor::Clap(ClapActor::new(rng, kw, distance, t0, t1)),
                    Actor::Clap(ClapActor::new(rng, ki, distance, t0, t1)),
                ],
                None,
                None,
            ),
            Activity::ThrowCatch => {
                let chain = Chain::new(rng, distance, t0, t1);
                let own_chain = Chain::new(rng, distance, t0, t1);
                ([Actor::Catch, Actor::Catch], Some(chain), Some(own_chain))
            }
            Activity::Sports => (
                [
                    Actor::Sports(SportsActor::new(rng, kw, false, t0, t1)),
                    Actor::Sports(SportsActor::new(rng, ki, true, t0, t1)),
                ],
                None,
                None,
            ),
        };
        let look_away = {
            let (every, dur, ang) = match activity {
                Activity::Sports => ((6.0, 14.0), (1.5, 4.0), (1.2, 1.8)),
                Activity::Conversation => ((15.0, 30.0), (1.0, 2.5), (0.5, 0.9)),
                _ => ((20.0, 40.0), (0.8, 1.5), (0.3, 0.6)),
            };
            let mut v = Vec::new();
            let mut t = t0 + rng.random_range(every.0..every.1) * 0.5;
            while t < t1 {
                let d = rng.random_range(dur.0..dur.1);
                let sign = if rng.random_range(0.0..1.0) < 0.5 {
                    -1.0
                } else {
                    1.0
                };
                v.push((t, d, sign * rng.random_range(ang.0..ang.1)));
                t += d + rng.random_range(every.0..every.1);
            }
            v
        };
        let yaw_rms = if activity == Activity::Sports {
            0.15
        } else {
            0.10
        };
        let mut sc = Scenario {
            activity,
            coupling,
            wearer,
            interactee,
            layout,
            postures: [lw, li],
            post: [pw, pi],
            own,
            chain,
            own_chain,
            yaw_osc: [
                Osc::new(rng, 4, 0.03, 0.4, yaw_rms),
                Osc::new(rng, 4, 0.03, 0.4, yaw_rms),
            ],
            twist: [
                Osc::new(rng, 3, 0.1, 0.6, twist_rms(activity)),
                Osc::new(rng, 3, 0.1, 0.6, twist_rms(activity)),
            ],
            lean_osc: [
                Osc::new(rng, 3, 0.05, 0.3, 0.03),
                Osc::new(rng, 3, 0.05, 0.3, 0.03),
            ],
            sway: [
                [
                    Osc::new(rng, 3, 0.05, 0.3, 0.03),
                    Osc::new(rng, 3, 0.05, 0.3, 0.03),
                ],
                [
                    Osc::new(rng, 3, 0.05, 0.3, 0.03),
                    Osc::new(rng, 3, 0.05, 0.3, 0.03),
                ],
            ],
            look_away,
            jitter: [osc3(rng, 0.3, 1.5, 0.012), osc3(rng, 0.3, 1.5, 0.012)],
            step_phase: [rng.random_range(0.0..TAU), rng.random_range(0.0..TAU)],
            idle: [Steps::constant([0.0; 2]), Steps::constant([0.0; 2])],
            stance: [Steps::constant([0.0; 4]), Steps::constant([0.0; 4])],
        };
        // drawn last, so that every other schedule of a seed is what it was without them
        sc.idle = [
            idle_schedule(rng, activity, t0, t1),
            idle_schedule(rng, activity, t0, t1),
        ];
        if activity == Activity::HandGames {
            let side = if rng.random_range(0.0..1.0) < 0.5 {
                -1.0
            } else {
                1.0
            };
            sc.layout.facing_offset = side * rng.random_range(25.0_f64..40.0).to_radians();
        }
        sc.stance = [stance_schedule(rng, t0, t1), stance_schedule(rng, t0, t1)];
        sc
    }

    fn subject(&self, who: usize) -> &Subject {
        if who == 0 {
            &self.wearer
        } else {
            &self.interactee
        }
    }

    /// Own action of person `who` (0 wearer, 1 interactee).
    fn own_action(&self, who: usize, t: f64) -> Action {
        let k = self.subject(who).scale;
        match &self.own[who] {
            Actor::Convo(a) => a.action(t),
            Actor::Clap(a) => a.action(t),
            Actor::Sports(a) => a.action(t),
            Actor::Catch => {
                // the interactee follows the shared chain; the wearer's "own" chain is an
                // independent one (used with weight 1 - coupling)
                let chain = if who == 1 {
                    self.chain.as_ref()
                } else {
                    self.own_chain.as_ref()
                };
                chain.map(|c| c.action(who, k, t)).unwrap_or_default()
            }
        }
    }

    /// The wearer's response to the interactee.
    fn response(&self, t: f64) -> Action {
        let lag = self.layout.lag_s;
        match self.activity {
            Activity::Conversation | Activity::HandGames | Activity::Sports => {
                self.own_action(1, t - lag).mirrored()
            }
            Activity::ThrowCatch => self
                .chain
                .as_ref()
                .map(|c| c.action(0, self.wearer.scale, t))
                .unwrap_or_default(),
        }
    }

    fn sports(&self, who: usize) -> Option<&SportsActor> {
        match &self.own[who] {
            Actor::Sports(s) => Some(s),
            _ => None,
        }
    }

    /// Lateral offset (m) and crouch depth (0..1) of each person.
    fn lateral_and_crouch(&self, t: f64) -> [(f64, f64); 2] {
        match (self.sports(0), self.sports(1)) {
            (Some(w), Some(i)) => {
                let c = self.coupling;
                let lag = self.layout.lag_s;
                let lat_w = (1.0 - c) * w.dodge(t) + c * 0.9 * i.dodge(t - lag);
                let cr_w = (1.0 - c) * w.crouch(t) + c * i.crouch(t - lag);
                [(lat_w, cr_w), (i.dodge(t) + i.excursion(t), i.crouch(t))]
            }
            _ => [(0.0, 0.0), (0.0, 0.0)],
        }
    }

    /// Balls in flight / held (throw-catch only).
    pub fn flights(&self) -> &[Flight] {
        self.chain
            .as_ref()
            .map(|c| c.flights.as_slice())
            .unwrap_or(&[])
    }

    fn axes(&self) -> ([f64; 2], [f64; 2]) {
        let a = self.layout.axis_yaw;
        ([a.sin(), a.cos()], [a.cos(), -a.sin()])
    }

    /// Where person `who` (0 the wearer, 1 the interactee) stands when not moving aside: on the
    /// pair's axis, half the distance from the centre.
    pub fn home_xz(&self, who: usize) -> [f64; 2] {
        let (fwd, _) = self.axes();
        let c = self.layout.centre_xz;
        let half = self.layout.distance_m / 2.0;
        let dir = if who == 0 { -1.0 } else { 1.0 };
        [c[0] + dir * half * fwd[0], c[1] + dir * half * fwd[1]]
    }

    /// World floor positions of the two people at `t`.
    fn positions(&self, t: f64, lc: &[(f64, f64); 2]) -> [[f64; 2]; 2] {
        let (_, lat) = self.axes();
        let mut out = [[0.0; 2]; 2];
        for who in 0..2 {
            let home = self.home_xz(who);
            let l = lc[who].0;
            let sx = self.sway[who][0].at(t);
            let sz = self.sway[who][1].at(t);
            out[who] = [
                (home[0] + l * lat[0] + sx).clamp(-ROOM_LIMIT, ROOM_LIMIT),
                (home[1] + l * lat[1] + sz).clamp(-ROOM_LIMIT, ROOM_LIMIT),
            ];
        }
        out
    }

    /// Look-away turn of the wearer (radians).
    fn look_away(&self, t: f64) -> f64 {
        let idx = self.look_away.partition_point(|e| e.0 - 0.6 <= t);
        if idx == 0 {
            return 0.0;
        }
        let (t0, d, ang) = self.look_away[idx - 1];
        ang * bump(t, t0, 0.6, d, 0.6)
    }

    /// Pose parameters of [wearer, interactee] at time `t` (seconds of video time).
    pub fn sample(&self, t: f64) -> [PoseParams; 2] {
        let c = self.coupling;
        let lc = self.lateral_and_crouch(t);
        let pos = self.positions(t, &lc);
        // lateral speed drives a stepping motion of the legs
        let dt = 0.05;
        let lc_a = self.lateral_and_crouch(t - dt);
        let lc_b = self.lateral_and_crouch(t + dt);
        let own_i = self.own_action(1, t);
        let act_w = {
            let own = self.own_action(0, t);
            let resp = self.response(t);
            (own, resp)
        };
        let mut out = [PoseParams::default(); 2];
        for who in 0..2 {
            let sub = self.subject(who);
            let k = sub.scale;
            let post = if who == 0 && self.activity == Activity::HandGames {
                // pat-a-cake partners sit or stand together: the wearer takes the
                // interactee's posture to the degree of the coupling
                let (a, b) = (self.post[0].at(t), self.post[1].at(t));
                [
                    lerp(a[0], b[0], c),
                    lerp(a[1], b[1], c),
                    lerp(a[2], b[2], c),
                    lerp(a[3], b[3], c),
                ]
            } else {
                self.post[who].at(t)
            };
            let sit = post[3];
            let arm = sub.upper_arm + sub.forearm;
            let hang = [sub.shoulder_width_m / 2.0 + 0.07, -0.02 - 0.96 * arm, 0.12];
            let on_hips = [
                sub.shoulder_width_m / 2.0 + 0.05 * k,
                -(sub.spine_lower + sub.spine_upper) + 0.06 * k,
                -0.02 * k,
            ];
            let folded = [-0.10 * k, -0.26 * k, 0.17 * k];
            let [w_hips, w_folded] = self.idle[who].at(t);
            let rest_stand = lerp3(lerp3(hang, on_hips, w_hips), folded, w_folded);
            let rest_sit = [
                0.10 * k,
                -(sub.spine_lower + sub.spine_upper) + 0.12 * k,
                0.28 * k,
            ];
            let rest = lerp3(rest_stand, rest_sit, sit);
            let blend_hands = |a: &Action| -> [[f64; 3]; 2] {
                [
                    lerp3(rest, a.hands[0], a.env[0]),
                    lerp3(rest, a.hands[1], a.env[1]),
                ]
            };
            let (hands, lean_a, nod, head_yaw) = if who == 1 {
                (blend_hands(&own_i), own_i.lean, own_i.nod, own_i.head_yaw)
            } else {
                let (own, resp) = &act_w;
                // actions reach toward the partner, wherever the chest is turned
                let partner_dir = -self.layout.facing_offset;
                let ho = blend_hands(&own.toward(partner_dir));
                let hr = blend_hands(&resp.toward(partner_dir));
                let mut h = [lerp3(ho[0], hr[0], c), lerp3(ho[1], hr[1], c)];
                for (i, hi) in h.iter_mut().enumerate() {
                    *hi = add3(*hi, at3(&self.jitter[i], t));
                }
                (
                    h,
                    lerp(own.lean, resp.lean, c),
                    lerp(own.nod, resp.nod, c),
                    lerp(own.head_yaw, resp.head_yaw, c),
                )
            };
            let crouch = lc[who].1;
            let speed = ((lc_b[who].0 - lc_a[who].0) / (2.0 * dt)).abs();
            let step_amp = (speed / 1.5).min(1.0) * (1.0 - sit);
            let ph = TAU * 1.8 * t + self.step_phase[who];
            let stance = self.stance[who].at(t);
            let mut legs = [[0.0; 3]; 2];
            for (i, leg) in legs.iter_mut().enumerate() {
                let s = if i == 0 { ph.sin() } else { -ph.sin() };
                let lift = step_amp * s.max(0.0);
                *leg = [
                    post[0] + 0.7 * crouch + 0.25 * lift + (1.0 - sit) * stance[2 + i],
                    0.04 + 0.12 * step_amp * s.max(0.0) + (1.0 - sit) * stance[i],
                    post[1] + 1.1 * crouch + 0.45 * lift,
                ];
            }
            let other = pos[1 - who];
            let me = pos[who];
            let heading = |to: [f64; 2]| (to[0] - me[0]).atan2(to[1] - me[1]);
            let yaw = if who == 1 {
                heading(other) + self.yaw_osc[1].at(t)
            } else {
                // The wearer follows the interactee's dodges (the defender's job) but not its
                // runs to the side (sports), so the interactee leaves the chest camera's view.
                let (_, lat) = self.axes();
                let exc = match self.sports(1) {
                    Some(s) => s.excursion(t),
                    None => 0.0,
                };
                let target = [other[0] - exc * lat[0], other[1] - exc * lat[1]];
                heading(target)
                    + self.layout.facing_offset / 3.0
                    + self.yaw_osc[0].at(t)
                    + self.look_away(t)
            };
            out[who] = PoseParams {
                root_xz: me,
                yaw,
                lean: post[2] + lean_a + 0.35 * crouch + self.lean_osc[who].at(t),
                roll: 0.4 * self.lean_osc[who].at(t + 7.0),
                // the hips stay nearer the partner than the chest does
                twist: self.twist[who].at(t)
                    + if who == 0 {
                        2.0 * self.layout.facing_offset / 3.0
                    } else {
                        0.0
                    },
                head_pitch: nod + 0.08 * sit,
                head_yaw,
                hands,
                legs,
            };
        }
        out
    }
}

#[cfg(test)]
mod tests;
