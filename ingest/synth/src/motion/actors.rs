//! The actors of each activity: conversation gestures, hand games, throw-catch chains and sports
//! play.

use super::*;

// ---------------------------------------------------------------- conversation

#[derive(Debug, Clone)]
pub(crate) struct Gesture {
    t0: f64,
    dur: f64,
    on: [f64; 2],
    centre: [[f64; 3]; 2],
}

#[derive(Debug, Clone)]
pub(crate) struct ConvoActor {
    gestures: Vec<Gesture>,
    wave: [[Osc; 3]; 2],
    nod: Osc,
    lean: Osc,
    head_yaw: Osc,
}

impl ConvoActor {
    pub(crate) fn new<R: Rng>(rng: &mut R, k: f64, t0: f64, t1: f64) -> ConvoActor {
        let mut gestures = Vec::new();
        let mut t = t0 + rng.random_range(0.0..2.0);
        while t < t1 {
            let dur = rng.random_range(1.0..3.5);
            let which: f64 = rng.random_range(0.0..1.0);
            let on = if which < 0.3 {
                [1.0, 0.0]
            } else if which < 0.7 {
                [0.0, 1.0]
            } else {
                [1.0, 1.0]
            };
            let mut centre = [[0.0; 3]; 2];
            for c in centre.iter_mut() {
                *c = [
                    rng.random_range(-0.05..0.35) * k,
                    rng.random_range(-0.35..-0.05) * k,
                    rng.random_range(0.22..0.38) * k,
                ];
            }
            gestures.push(Gesture {
                t0: t,
                dur,
                on,
                centre,
            });
            t += dur + rng.random_range(0.9..4.0);
        }
        ConvoActor {
            gestures,
            wave: [osc3(rng, 0.8, 2.0, 0.06 * k), osc3(rng, 0.8, 2.0, 0.06 * k)],
            nod: Osc::new(rng, 3, 0.2, 0.8, 0.05),
            lean: Osc::new(rng, 3, 0.05, 0.2, 0.04),
            head_yaw: Osc::new(rng, 3, 0.05, 0.3, 0.12),
        }
    }

    pub(crate) fn action(&self, t: f64) -> Action {
        let mut act = Action {
            lean: self.lean.at(t),
            nod: self.nod.at(t),
            head_yaw: self.head_yaw.at(t),
            ..Default::default()
        };
        let idx = self.gestures.partition_point(|g| g.t0 - 0.4 <= t);
        if idx > 0 {
            let g = &self.gestures[idx - 1];
            let e = bump(t, g.t0, 0.4, g.dur, 0.4);
            for i in 0..2 {
                act.env[i] = e * g.on[i];
                act.hands[i] = add3(g.centre[i], at3(&self.wave[i], t));
            }
        }
        act
    }
}

// ---------------------------------------------------------------- hand games

#[derive(Debug, Clone)]
pub(crate) struct ClapActor {
    tempo: f64,
    phase0: f64,
    /// (start, end, how much higher than chest height the round's claps are)
    rounds: Vec<(f64, f64, f64)>,
    k: f64,
    reach: f64,
    nod: Osc,
    head_yaw: Osc,
}

impl ClapActor {
    pub(crate) fn new<R: Rng>(rng: &mut R, k: f64, distance: f64, t0: f64, t1: f64) -> ClapActor {
        let mut rounds = Vec::new();
        let mut t = t0 + rng.random_range(0.0..2.0);
        while t < t1 {
            let play = rng.random_range(5.0..14.0);
            rounds.push((t, t + play, rng.random_range(-0.05..0.15)));
            t += play + rng.random_range(1.0..2.5);
        }
        ClapActor {
            tempo: rng.random_range(0.7..1.3),
            phase0: rng.random_range(0.0..1.0),
            rounds,
            k,
            // the two people's hands meet half-way between their chests
            reach: distance / 2.0 - 0.03,
            nod: Osc::new(rng, 3, 0.3, 1.0, 0.04),
            head_yaw: Osc::new(rng, 3, 0.05, 0.3, 0.06),
        }
    }

    pub(crate) fn action(&self, t: f64) -> Action {
        let idx = self.rounds.partition_point(|r| r.0 - 0.5 <= t);
        let (env, lift) = if idx > 0 {
            let r = self.rounds[idx - 1];
            (bump(t, r.0, 0.5, r.1 - r.0, 0.5), r.2)
        } else {
            (0.0, 0.0)
        };
        let phi = self.tempo * t + self.phase0;
        let n = phi.floor();
        let f = phi - n;
        // 0 at the own clap (f = 0), 1 at the partner's hands (f = 0.5)
        let s = 0.5 - 0.5 * (TAU * f).cos();
        let k = self.k;
        // lateral (outward), up from SpineShoulder, forward
        let own_clap = [0.02, -0.12 * k + lift * k, 0.32 * k];
        let straight = [0.18, -0.02 * k + lift * k, self.reach];
        let crossed = [-0.22, -0.02 * k + lift * k, self.reach];
        let drawn_back = [0.32, -0.20 * k, 0.16 * k];
        // the beat cycle of pat-a-cake: both hands, the right one across, both, the left across
        let partner = match (n as i64).rem_euclid(4) {
            1 => [drawn_back, crossed],
            3 => [crossed, drawn_back],
            _ => [straight, straight],
        };
        let mut hands = [[0.0; 3]; 2];
        for i in 0..2 {
            let mut h = lerp3(own_clap, partner[i], s);
            // the hands open outward between the claps
            h[0] += 0.18 * k * (PI * s).sin();
            hands[i] = h;
        }
        Action {
            hands,
            env: [env, env],
            lean: 0.06 * s * env,
            nod: self.nod.at(t),
            head_yaw: self.head_yaw.at(t),
        }
    }
}

// ---------------------------------------------------------------- throw and catch

#[derive(Debug, Clone, Copy)]
pub(crate) enum Ev {
    Throw {
        overhand: bool,
    },
    /// `side`: how far the ball arrives toward the catcher's left (m; negative = right)
    Catch {
        height: f64,
        side: f64,
    },
}

/// One flight of the ball.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Flight {
    pub release: f64,
    pub arrive: f64,
    pub by_wearer: bool,
}

#[derive(Debug, Clone)]
pub(crate) struct Chain {
    /// events of [wearer, interactee], sorted by time
    events: [Vec<(f64, Ev)>; 2],
    pub(crate) flights: Vec<Flight>,
}

impl Chain {
    pub(crate) fn new<R: Rng>(rng: &mut R, distance: f64, t0: f64, t1: f64) -> Chain {
        let mut events: [Vec<(f64, Ev)>; 2] = [Vec::new(), Vec::new()];
        let mut flights = Vec::new();
        let mut t = t0 + rng.random_range(0.0..2.0);
        let ev_throw = |rng: &mut R| Ev::Throw {
            overhand: rng.random_range(0.0..1.0) < 0.6,
        };
        while t < t1 {
            // interactee throws, wearer catches after the flight
            let fl = distance / rng.random_range(3.0..4.0);
            events[1].push((t, ev_throw(rng)));
            events[0].push((
                t + fl,
                Ev::Catch {
                    height: rng.random_range(-0.15..0.15),
                    side: rng.random_range(-0.25..0.25),
                },
            ));
            flights.push(Flight {
                release: t,
                arrive: t + fl,
                by_wearer: false,
            });
            // wearer returns it
            let t2 = t + fl + rng.random_range(1.0..2.5);
            let fl2 = distance / rng.random_range(3.0..4.0);
            events[0].push((t2, ev_throw(rng)));
            events[1].push((
                t2 + fl2,
                Ev::Catch {
                    height: rng.random_range(-0.15..0.15),
                    side: rng.random_range(-0.25..0.25),
                },
            ));
            flights.push(Flight {
                release: t2,
                arrive: t2 + fl2,
                by_wearer: true,
            });
            t = t2 + fl2 + rng.random_range(1.0..2.5);
        }
        Chain { events, flights }
    }

    /// The action of person `who` (0 = wearer, 1 = interactee) at `t`.
    pub(crate) fn action(&self, who: usize, k: f64, t: f64) -> Action {
        let evs = &self.events[who];
        let lo = evs.partition_point(|e| e.0 < t - 1.2);
        let hi = evs.partition_point(|e| e.0 <= t + 1.2);
        let mut sum_env = [0.0; 2];
        let mut acc = [[0.0; 3]; 2];
        let mut max_env: [f64; 2] = [0.0; 2];
        let mut lean = 0.0;
        for &(te, ev) in &evs[lo..hi] {
            let tau = t - te;
            let (targets, envs, l) = event_pose(ev, tau, k);
            for i in 0..2 {
                if envs[i] > 0.0 {
                    sum_env[i] += envs[i];
                    max_env[i] = max_env[i].max(envs[i]);
                    for c in 0..3 {
                        acc[i][c] += envs[i] * targets[i][c];
                    }
                }
            }
            lean += l;
        }
        let mut act = Action {
            lean,
            ..Default::default()
        };
        for i in 0..2 {
            if sum_env[i] > 0.0 {
                act.hands[i] = [
                    acc[i][0] / sum_env[i],
                    acc[i][1] / sum_env[i],
                    acc[i][2] / sum_env[i],
                ];
                act.env[i] = max_env[i].min(1.0);
            }
        }
        act
    }
}

/// Smooth interpolation through keyframes (tau, target).
pub(crate) fn keys(tau: f64, ks: &[(f64, [f64; 3])]) -> [f64; 3] {
    if tau <= ks[0].0 {
        return ks[0].1;
    }
    for w in ks.windows(2) {
        if tau <= w[1].0 {
            let s = smoothstep((tau - w[0].0) / (w[1].0 - w[0].0));
            return lerp3(w[0].1, w[1].1, s);
        }
    }
    ks[ks.len() - 1].1
}

pub(crate) fn scale3(v: [f64; 3], k: f64) -> [f64; 3] {
    [v[0] * k, v[1] * k, v[2] * k]
}

/// Targets, envelopes and lean of one throw/catch event, `tau` seconds after it.
pub(crate) fn event_pose(ev: Ev, tau: f64, k: f64) -> ([[f64; 3]; 2], [f64; 2], f64) {
    match ev {
        Ev::Throw { overhand: true } => {
            let e = bump(tau, -0.7, 0.3, 1.0, 0.4);
            let right = keys(
                tau,
                &[
                    // the wind-up goes out and up around the shoulder, never through it
                    (-0.7, [0.15, -0.30, 0.20]),
                    (-0.45, [0.40, -0.12, -0.02]),
                    (-0.25, [0.34, 0.22, -0.15]),
                    (-0.10, [0.30, 0.30, -0.02]),
                    (0.0, [0.10, 0.15, 0.45]),
                    (0.25, [0.0, -0.15, 0.40]),
                    (0.6, [0.12, -0.35, 0.25]),
                ],
            );
            let left = [0.20, -0.15, 0.30];
            ([scale3(left, k), scale3(right, k)], [0.5 * e, e], 0.08 * e)
        }
        Ev::Throw { overhand: false } => {
            let e = bump(tau, -0.6, 0.3, 0.9, 0.4);
            let h = keys(
                tau,
                &[
                    (-0.6, [0.06, -0.28, 0.25]),
                    (-0.25, [0.05, -0.48, 0.12]),
                    (0.0, [0.05, -0.05, 0.42]),
                    (0.3, [0.05, -0.08, 0.40]),
                    (0.6, [0.10, -0.30, 0.25]),
                ],
            );
            ([scale3(h, k), scale3(h, k)], [e, e], 0.1 * e)
        }
        Ev::Catch { height, side } => {
            let e = bump(tau, -0.6, 0.3, 1.0, 0.4);
            let h = keys(
                tau,
                &[
                    (-0.6, [0.12, -0.25, 0.30]),
                    (-0.2, [0.10, height, 0.45]),
                    (0.0, [0.07, height - 0.03, 0.42]),
                    (0.25, [0.05, -0.20, 0.25]),
                    (0.6, [0.06, -0.28, 0.22]),
                ],
            );
            // the hands follow the ball sideways as it arrives, and come back to the chest
            let reach = bump(tau, -0.2, 0.4, 0.2, 0.4) * side;
            let (left, right) = (scale3(h, k), scale3(h, k));
            (
                [
                    [left[0] + reach, left[1], left[2]],
                    [right[0] - reach, right[1], right[2]],
                ],
                [e, e],
                0.1 * e,
            )
        }
    }
}

// ---------------------------------------------------------------- sports

#[derive(Debug, Clone)]
pub(crate) struct SportsActor {
    dodge: Steps<1>,
    /// (start, duration, lateral offset): runs out of the partner's view
    excursions: Vec<(f64, f64, f64)>,
    crouches: Vec<(f64, f64, f64)>,
    feints: Vec<(f64, usize)>,
    arms: [[Osc; 3]; 2],
    k: f64,
    nod: Osc,
    head_yaw: Osc,
}

impl SportsActor {
    pub(crate) fn new<R: Rng>(
        rng: &mut R,
        k: f64,
        excursions: bool,
        t0: f64,
        t1: f64,
    ) -> SportsActor {
        let mut starts = Vec::new();
        let mut values = Vec::new();
        let mut t = t0;
        while t < t1 {
            starts.push(t);
            values.push([rng.random_range(-1.0..1.0)]);
            t += rng.random_range(0.8..2.5);
        }
        let dodge = Steps {
            starts,
            values,
            trans: 0.45,
        };
        let mut exc = Vec::new();
        if excursions {
            let mut t = t0 + rng.random_range(3.0..10.0);
            while t < t1 {
                let dur = rng.random_range(2.5..5.0);
                let sign = if rng.random_range(0.0..1.0) < 0.5 {
                    -1.0
                } else {
                    1.0
                };
                exc.push((t, dur, sign * rng.random_range(2.4..3.0)));
                t += dur + rng.random_range(8.0..16.0);
            }
        }
        let mut crouches = Vec::new();
        let mut t = t0 + rng.random_range(0.0..3.0);
        while t < t1 {
            let dur = rng.random_range(0.3..1.2);
            crouches.push((t, dur, rng.random_range(0.5..1.0)));
            t += dur + rng.random_range(2.0..6.0);
        }
        let mut feints = Vec::new();
        let mut t = t0 + rng.random_range(0.0..2.0);
        while t < t1 {
            feints.push((
                t,
                if rng.random_range(0.0..1.0) < 0.5 {
                    0
                } else {
                    1
                },
            ));
            t += rng.random_range(1.5..4.0);
        }
        SportsActor {
            dodge,
            excursions: exc,
            crouches,
            feints,
            arms: [osc3(rng, 0.4, 1.5, 0.06 * k), osc3(rng, 0.4, 1.5, 0.06 * k)],
            k,
            nod: Osc::new(rng, 3, 0.2, 0.8, 0.05),
            head_yaw: Osc::new(rng, 3, 0.1, 0.5, 0.1),
        }
    }

    pub(crate) fn dodge(&self, t: f64) -> f64 {
        self.dodge.at(t)[0]
    }

    pub(crate) fn excursion(&self, t: f64) -> f64 {
        let idx = self.excursions.partition_point(|e| e.0 - 0.8 <= t);
        if idx == 0 {
            return 0.0;
        }
        let (t0, dur, off) = self.excursions[idx - 1];
        off * bump(t, t0, 0.8, dur, 0.8)
    }

    pub(crate) fn crouch(&self, t: f64) -> f64 {
        let idx = self.crouches.partition_point(|c| c.0 - 0.25 <= t);
        if idx == 0 {
            return 0.0;
        }
        let (t0, dur, depth) = self.crouches[idx - 1];
        depth * bump(t, t0, 0.25, dur, 0.35)
    }

    pub(crate) fn action(&self, t: f64) -> Action {
        let k = self.k;
        // ready stance: hands low and out, below the chest camera's view unless feinting
        let ready = [0.30 * k, -0.32 * k, 0.22 * k];
        let reach = [0.22 * k, 0.0, 0.45 * k];
        let mut hands = [
            add3(ready, at3(&self.arms[0], t)),
            add3(ready, at3(&self.arms[1], t)),
        ];
        let idx = self.feints.partition_point(|f| f.0 - 0.3 <= t);
        if idx > 0 {
            let (t0, hand) = self.feints[idx - 1];
            let e = bump(t, t0, 0.3, 0.2, 0.4);
            hands[hand] = lerp3(hands[hand], reach, e);
        }
        Action {
            hands,
            env: [1.0, 1.0],
            lean: 0.25 * self.crouch(t),
            nod: self.nod.at(t),
            head_yaw: self.head_yaw.at(t),
        }
    }
}
