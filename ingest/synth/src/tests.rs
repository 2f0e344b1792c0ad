//! In-memory statistical tests of the generative model (before any rounding to text).

use crate::motion::Posture;
use crate::openpose::{arm_keypoints, DetectorNoise};
use crate::sim::{SeqSpec, Simulation};
use crate::{sequence_names, specs, SynthConfig};
use you2me_core::skeleton::{dist, JointSet};
use you2me_core::{Activity, Capture};

fn spec(activity: Activity, seed: u64) -> SeqSpec {
    SeqSpec {
        capture: Capture::Kinect,
        name: format!("test{seed}"),
        activity,
        seed,
        wearer_id: 0,
        wearer_first: true,
        sitting: true,
        kinect_roll_deg: 0.0,
        session_seed: seed,
        session: None,
    }
}

fn rel_std(v: &[f64]) -> f64 {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n;
    var.sqrt() / m
}

#[test]
fn bone_lengths_are_constant_per_subject() {
    for act in Activity::ALL {
        let sim = Simulation::new(&spec(act, 11), 300, 1.0, 64, &DetectorNoise::default());
        for who in 0..2 {
            for set in [JointSet::Kinect25, JointSet::Panoptic19] {
                for &(a, b) in set.bones() {
                    let lens: Vec<f64> = sim
                        .frames
                        .iter()
                        .map(|f| {
                            let body = if who == 0 { &f.wearer } else { &f.interactee };
                            match set {
                                JointSet::Kinect25 => {
                                    let k = body.kinect25();
                                    dist(k[a], k[b])
                                }
                                _ => {
                                    let p = Simulation::panoptic_cm(body);
                                    dist(p[a], p[b])
                                }
                            }
                        })
                        .collect();
                    let r = rel_std(&lens);
                    assert!(
                        r < 1e-3,
                        "{act:?} person {who} {set:?} bone {a}-{b}: relative std {r}"
                    );
                }
            }
        }
    }
}

#[test]
fn joints_have_human_ranges_and_stay_in_the_room() {
    for act in Activity::ALL {
        let sim = Simulation::new(&spec(act, 12), 450, 1.0, 64, &DetectorNoise::default());
        let mut sit_frames = 0;
        for f in &sim.frames {
            for (who, body) in [(0, &f.wearer), (1, &f.interactee)] {
                let sub = if who == 0 {
                    &sim.scenario.wearer
                } else {
                    &sim.scenario.interactee
                };
                assert!((1.5..=1.95).contains(&sub.height_m));
                assert!((0.33..=0.40).contains(&sub.shoulder_width_m));
                let k = body.kinect25();
                for p in &k {
                    assert!(
                        p[0].abs() < 4.0 && p[2].abs() < 4.0,
                        "{act:?}: joint outside the room {p:?}"
                    );
                    assert!(p[1] > -0.02 && p[1] < 2.3, "{act:?}: joint height {}", p[1]);
                }
                let head = k[3][1];
                assert!(head > 0.7 && head < 1.95, "{act:?}: head height {head}");
                // SpineBase height: standing ~0.55 h, sitting ~0.3 h, squatting lower
                assert!(
                    k[0][1] > 0.2 && k[0][1] < 1.15,
                    "{act:?}: pelvis {}",
                    k[0][1]
                );
                if k[0][1] < 0.6 {
                    sit_frames += 1;
                }
                let p = Simulation::panoptic_cm(body);
                assert!(
                    p[0][1] < -50.0 && p[0][1] > -175.0,
                    "panoptic neck y {}",
                    p[0][1]
                );
            }
        }
        if act == Activity::Sports {
            assert_eq!(sit_frames, 0, "nobody sits in sports");
        }
    }
}

#[test]
fn every_activity_is_generated_with_release_style_names() {
    let cfg = SynthConfig::default();
    let all = specs(&cfg);
    assert_eq!(all.len(), 8);
    for cap in Capture::ALL {
        for act in Activity::ALL {
            assert!(
                all.iter().any(|s| s.capture == cap && s.activity == act),
                "{cap:?} {act:?}"
            );
        }
    }
    let k: Vec<String> = sequence_names(Capture::Kinect, 2)
        .into_iter()
        .map(|x| x.0)
        .collect();
    assert_eq!(
        k,
        ["convo43", "convo46", "patty31", "patty26", "catch41", "catch36", "sport57", "sport56"]
    );
    let c: Vec<String> = sequence_names(Capture::Panoptic, 1)
        .into_iter()
        .map(|x| x.0)
        .collect();
    assert_eq!(c, ["1-catch1", "2-convo1", "3-hand1", "4-sports1"]);
    let many: Vec<String> = sequence_names(Capture::Kinect, 8)
        .into_iter()
        .map(|x| x.0)
        .collect();
    let mut uniq = many.clone();
    uniq.sort();
    uniq.dedup();
    assert_eq!(uniq.len(), many.len(), "names are unique: {many:?}");
    for (n, s) in many.iter().zip(
        Activity::ALL
            .iter()
            .flat_map(|a| std::iter::repeat_n(*a, 8)),
    ) {
        assert_eq!(Activity::from_sequence_name(n), Some(s), "{n}");
    }
    // Panoptic wearer ids and list order differ between sequences
    let pan: Vec<&SeqSpec> = all
        .iter()
        .filter(|s| s.capture == Capture::Panoptic)
        .collect();
    assert!(pan.iter().any(|s| s.wearer_id == 0) && pan.iter().any(|s| s.wearer_id == 1));
    assert!(pan.iter().any(|s| s.wearer_first) && pan.iter().any(|s| !s.wearer_first));
}

#[test]
fn the_no_sitting_control_stands_where_the_default_sits() {
    let noise = DetectorNoise::default();
    let mut sat = 0;
    for seed in 40..52 {
        let on = Simulation::new(&spec(Activity::HandGames, seed), 300, 1.0, 64, &noise);
        let off_spec = SeqSpec {
            sitting: false,
            ..spec(Activity::HandGames, seed)
        };
        let off = Simulation::new(&off_spec, 300, 1.0, 64, &noise);
        for who in 0..2 {
            let (a, b) = (&on.scenario.postures[who], &off.scenario.postures[who]);
            // the same schedule times; only the sitting stretches change
            assert_eq!(a.len(), b.len());
            for ((ta, pa), (tb, pb)) in a.iter().zip(b) {
                assert_eq!(ta, tb);
                assert_eq!(
                    *pb,
                    if *pa == Posture::Sit {
                        Posture::Stand
                    } else {
                        *pa
                    }
                );
            }
        }
        for (f, g) in on.frames.iter().zip(&off.frames) {
            sat += usize::from(f.wearer.kinect25()[0][1] < 0.6);
            assert!(g.wearer.kinect25()[0][1] > 0.6 && g.interactee.kinect25()[0][1] > 0.6);
        }
    }
    assert!(
        sat > 300,
        "the default sits in some of these sequences: {sat} frames"
    );
}

/// Median signed lean, degrees, of the hip midpoint over the ankle midpoint in a sensor's
/// space (+ = towards the sensor's X): the floor's normal as the ground truth sees it.
fn legs_lean_deg(sim: &Simulation, who: usize) -> f64 {
    let mut lean: Vec<f64> = sim
        .frames
        .iter()
        .map(|f| {
            let k = sim.kinect_raw(who, if who == 0 { &f.wearer } else { &f.interactee });
            // Kinect v2: hips 12 and 16, ankles 14 and 18
            let d: Vec<f64> = (0..3)
                .map(|c| (k[12][c] + k[16][c] - k[14][c] - k[18][c]) / 2.0)
                .collect();
            d[0].atan2(d[1]).to_degrees()
        })
        .collect();
    lean.sort_by(f64::total_cmp);
    lean[lean.len() / 2]
}

#[test]
fn a_rolled_kinect_tilts_the_ground_truth_and_nothing_else() {
    let noise = DetectorNoise::default();
    let mut signs = [0, 0];
    for seed in 60..68 {
        let level = Simulation::new(&spec(Activity::Conversation, seed), 150, 1.0, 64, &noise);
        let rolled_spec = SeqSpec {
            kinect_roll_deg: 12.0,
            ..spec(Activity::Conversation, seed)
        };
        let rolled = Simulation::new(&rolled_spec, 150, 1.0, 64, &noise);
        for (f, g) in level.frames.iter().zip(&rolled.frames) {
            assert_eq!(
                f.wearer.kinect25(),
                g.wearer.kinect25(),
                "the world is unchanged"
            );
            assert_eq!(f.det.people, g.det.people, "and so is what the camera sees");
        }
        for who in 0..2 {
            let (k0, k1) = (level.kinect[who], rolled.kinect[who]);
            assert_eq!(k0.roll_rad, 0.0);
            assert_eq!(
                (k0.position_world_m, k0.yaw_rad),
                (k1.position_world_m, k1.yaw_rad)
            );
            let roll = k1.roll_rad.to_degrees();
            assert!(
                (6.0..=12.0).contains(&roll.abs()),
                "seed {seed}: roll {roll}"
            );
            signs[usize::from(roll > 0.0)] += 1;
            // a level sensor sees people upright, a rolled one sees them lean by its roll
            let (upright, leaning) = (legs_lean_deg(&level, who), legs_lean_deg(&rolled, who));
            assert!(upright.abs() < 4.0, "seed {seed}: level lean {upright}");
            assert!(
                (leaning - roll).abs() < 4.0,
                "seed {seed}: lean {leaning}, roll {roll}"
            );
        }
    }
    assert!(signs[0] >= 3 && signs[1] >= 3, "both signs: {signs:?}");
}

#[test]
fn a_session_shares_its_room_clothes_and_sensor_roll_and_nothing_else() {
    let cfg = |per_session| SynthConfig {
        captures: vec![Capture::Kinect],
        sequences_per_activity: 8,
        sequences_per_session: per_session,
        kinect_roll_deg: 14.0,
        ..SynthConfig::default()
    };
    // one sequence per session: the default's draws, bit for bit
    for s in specs(&cfg(1)) {
        assert_eq!((s.session_seed, s.session.as_deref()), (s.seed, None));
    }
    let all = specs(&cfg(4));
    let mut sessions = std::collections::BTreeMap::new();
    for s in &all {
        let name = s.session.clone().expect("sessions of 4");
        sessions
            .entry(name)
            .or_insert_with(Vec::new)
            .push(s.clone());
    }
    assert_eq!(sessions.len(), 8, "two sessions per activity");
    let noise = DetectorNoise::default();
    let mut rooms = Vec::new();
    for (name, seqs) in &sessions {
        assert_eq!(seqs.len(), 4, "{name}");
        assert_eq!(
            &seqs[0].name, name,
            "a session is named after its first sequence"
        );
        let sims: Vec<Simulation> = seqs
            .iter()
            .take(2)
            .map(|s| Simulation::new(s, 60, 1.0, 64, &noise))
            .collect();
        let (a, b) = (&sims[0], &sims[1]);
        assert!(seqs.iter().all(|s| s.activity == seqs[0].activity));
        assert_eq!(
            format!("{:?}", a.room),
            format!("{:?}", b.room),
            "{name}: one room"
        );
        assert_eq!(
            format!("{:?}", a.looks),
            format!("{:?}", b.looks),
            "{name}: one set of clothes"
        );
        for who in 0..2 {
            assert_eq!(
                a.kinect[who].roll_rad, b.kinect[who].roll_rad,
                "{name}: one roll"
            );
            assert_ne!(
                a.kinect[who].position_world_m,
                b.kinect[who].position_world_m
            );
        }
        assert_ne!(
            a.frames[30].wearer.kinect25(),
            b.frames[30].wearer.kinect25(),
            "{name}: each sequence moves its own way"
        );
        rooms.push(format!("{:?}", a.room));
    }
    rooms.sort();
    rooms.dedup();
    assert_eq!(rooms.len(), 8, "every session its own room");
}

#[test]
fn openpose_rates_match_the_noise_model() {
    let noise = DetectorNoise::default();
    let (mut visible, mut missed, mut in_view, mut dropped, mut spurious, mut frames) =
        (0, 0, 0, 0, 0, 0);
    for (i, act) in Activity::ALL.into_iter().enumerate() {
        let sim = Simulation::new(&spec(act, 20 + i as u64), 900, 1.0, 227, &noise);
        for f in &sim.frames {
            frames += 1;
            let d = &f.det;
            if d.visible >= 5 {
                in_view += 1;
            }
            if d.dropped {
                dropped += 1;
            }
            if d.spurious {
                spurious += 1;
            }
            if let Some(k) = d.interactee {
                visible += d.visible;
                missed += d.missed;
                // every missed or invisible keypoint is written as exactly (0, 0, 0)
                let kp = &d.people[k];
                let zeros = (0..25)
                    .filter(|&j| kp[3 * j] == 0.0 && kp[3 * j + 1] == 0.0 && kp[3 * j + 2] == 0.0)
                    .count();
                assert!(zeros >= d.missed);
                for j in 0..25 {
                    let c = kp[3 * j + 2];
                    assert!(c == 0.0 || (0.05..=0.98).contains(&c));
                    assert!(
                        kp[3 * j] >= 0.0
                            && kp[3 * j] <= 226.0
                            && kp[3 * j + 1] >= 0.0
                            && kp[3 * j + 1] <= 226.0
                    );
                }
            } else {
                assert!(d.dropped || d.visible < 5);
            }
        }
    }
    let miss = missed as f64 / visible as f64;
    assert!((miss - noise.miss_rate).abs() < 0.015, "miss rate {miss}");
    let drop = dropped as f64 / in_view as f64;
    assert!((drop - noise.drop_rate).abs() < 0.015, "drop rate {drop}");
    let spur = spurious as f64 / frames as f64;
    assert!(
        (spur - noise.spurious_rate).abs() < 0.012,
        "spurious rate {spur}"
    );
    // the interactee is in view most of the time but not always (sports look-aways)
    let seen = in_view as f64 / frames as f64;
    assert!(seen > 0.6 && seen < 0.999, "in view {seen}");
}

#[test]
fn openpose_swaps_left_and_right_at_the_modelled_rate() {
    let noise = DetectorNoise::default();
    let (mut detected, mut swapped) = (0u32, 0u32);
    // of the frames with both shoulders found, how often the right shoulder is on the
    // image's left: [unswapped, swapped] x [frames, on the left]
    let mut sides = [[0u32; 2]; 2];
    for (i, act) in Activity::ALL.into_iter().enumerate() {
        let sim = Simulation::new(&spec(act, 60 + i as u64), 900, 1.0, 227, &noise);
        for d in sim.frames.iter().map(|f| &f.det) {
            let Some(k) = d.interactee else { continue };
            detected += 1;
            swapped += u32::from(d.swapped);
            let kp = &d.people[k];
            if kp[3 * 2 + 2] > 0.0 && kp[3 * 5 + 2] > 0.0 {
                let s = &mut sides[usize::from(d.swapped)];
                s[0] += 1;
                s[1] += u32::from(kp[3 * 2] < kp[3 * 5]);
            }
        }
    }
    let rate = swapped as f64 / detected as f64;
    assert!(
        detected > 1000 && (rate - noise.swap_rate).abs() < 0.015,
        "{swapped}/{detected}"
    );
    // the interactee faces the wearer, so their right shoulder is on the image's left unless
    // swapped
    let share = |c: [u32; 2]| c[1] as f64 / c[0].max(1) as f64;
    assert!(sides[1][0] > 30, "{sides:?}");
    assert!(share(sides[0]) > 0.9 && share(sides[1]) < 0.1, "{sides:?}");
}

/// Keypoint errors in units of the person's scale at the keypoint's depth, from repeated
/// detections of the same frames against a noise-free detection: per BODY_25 joint and for
/// keypoints nearer and farther than `split_m`, the mean squared normalised error per axis,
/// what the noise model expects of it, and the count.
fn normalised_keypoint_errors(
    sim: &Simulation,
    noise: &DetectorNoise,
    split_m: f64,
) -> [[(f64, f64, u32); 2]; 25] {
    use crate::openpose::{detect, COCO_SIGMA, SCALE_PER_HEIGHT};
    use rand::SeedableRng;
    let exact = DetectorNoise {
        pixel_sigma: 0.0,
        body_sigma: 0.0,
        ..*noise
    };
    let height = sim.scenario.interactee.height_m;
    let mut acc = [[(0.0, 0.0, 0u32); 2]; 25];
    for (n, f) in sim.frames.iter().enumerate().step_by(5) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
        let truth = detect(
            &mut rng,
            &f.interactee,
            height,
            &f.cam,
            &sim.intr,
            &exact,
            &[],
        );
        let Some(k) = truth.interactee else { continue };
        let clean = &truth.people[k];
        let pts = f.interactee.body25();
        for draw in 0..32u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 * n as u64 + draw);
            let det = detect(
                &mut rng,
                &f.interactee,
                height,
                &f.cam,
                &sim.intr,
                noise,
                &[],
            );
            let noisy = &det.people[det.interactee.expect("drop rate 0")];
            for j in 0..25 {
                let (x, y) = (clean[3 * j], clean[3 * j + 1]);
                // keypoints near the border are clamped into the image, which hides noise
                if clean[3 * j + 2] == 0.0
                    || !(10.0..=216.0).contains(&x)
                    || !(10.0..=216.0).contains(&y)
                {
                    continue;
                }
                let z = f.cam.to_cam(pts[j]).z;
                let scale_px = sim.intr.fx * SCALE_PER_HEIGHT * height / z;
                let e2 = ((noisy[3 * j] - x).powi(2) + (noisy[3 * j + 1] - y).powi(2))
                    / (2.0 * scale_px * scale_px);
                let slot = &mut acc[j][usize::from(z > split_m)];
                slot.0 += e2;
                slot.1 += (noise.body_sigma * COCO_SIGMA[j]).powi(2)
                    + (noise.pixel_sigma / scale_px).powi(2);
                slot.2 += 1;
            }
        }
    }
    for j in acc.iter_mut() {
        for s in j.iter_mut() {
            s.0 /= f64::from(s.2.max(1));
            s.1 /= f64::from(s.2.max(1));
        }
    }
    acc
}

#[test]
fn openpose_noise_follows_the_joint_and_grows_with_distance() {
    let noise = DetectorNoise {
        miss_rate: 0.0,
        drop_rate: 0.0,
        spurious_rate: 0.0,
        swap_rate: 0.0,
        ..DetectorNoise::default()
    };
    // sports: the interactee dodges and runs, so it is seen both near and far
    let sim = Simulation::new(&spec(Activity::Sports, 31), 1800, 1.0, 227, &noise);
    for noise in [
        noise,
        // the size-relative part alone, and a floor that dominates
        DetectorNoise {
            pixel_sigma: 0.0,
            ..noise
        },
        DetectorNoise {
            pixel_sigma: 3.0,
            ..noise
        },
    ] {
        let err = normalised_keypoint_errors(&sim, &noise, 2.1);
        for (j, halves) in err.iter().enumerate() {
            for &(measured, expected, n) in halves {
                if n < 600 {
                    continue;
                }
                let ratio = measured / expected;
                assert!(
                    (ratio - 1.0).abs() < 0.12,
                    "joint {j}: {ratio} ({n}), {noise:?}"
                );
            }
        }
        let [(near, _, n), (far, _, m)] = err[1];
        assert!(n > 600 && m > 600, "neck: {n} near, {m} far");
        // relative to the person, the far half is noisier unless there is no floor
        if noise.pixel_sigma > 0.0 {
            assert!(far > near, "neck: near {near}, far {far}, {noise:?}");
        }
        // hips are the least certain, the neck next, the nose the most precise
        let pooled = |j: usize| err[j][0].0 + err[j][1].0;
        assert!(pooled(9) > pooled(1) && pooled(1) > pooled(0), "{err:?}");
    }
}

type Sample = (Vec<Option<[f64; 2]>>, [f64; 12]);

/// Pairs (interactee 2D arm keypoints, wearer arm directions) of the frames with a detection.
fn pairs(sim: &Simulation) -> Vec<Sample> {
    sim.frames
        .iter()
        .filter_map(|f| {
            let k = f.det.interactee?;
            let x = arm_keypoints(&f.det.people[k])?;
            Some((x, f.wearer.arm_directions()))
        })
        .collect()
}

/// Mean squared distance over the joints detected in both (None below 3 common joints).
fn masked_dist(a: &[Option<[f64; 2]>], b: &[Option<[f64; 2]>]) -> Option<f64> {
    let mut sum = 0.0;
    let mut n = 0;
    for (p, q) in a.iter().zip(b) {
        if let (Some(p), Some(q)) = (p, q) {
            sum += (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2);
            n += 1;
        }
    }
    (n >= 3).then(|| sum / n as f64)
}

/// Mean squared error of k-nearest-neighbour prediction (the mean of the k nearest training
/// frames' targets) and of predicting the training mean.
fn nn_vs_mean(train: &[Sample], test: &[Sample], k: usize) -> (f64, f64) {
    let mut mean = [0.0; 12];
    for (_, y) in train {
        for c in 0..12 {
            mean[c] += y[c] / train.len() as f64;
        }
    }
    let (mut e_nn, mut e_mean, mut n) = (0.0, 0.0, 0usize);
    for (x, y) in test {
        let mut near: Vec<(f64, usize)> = train
            .iter()
            .enumerate()
            .filter_map(|(i, (xt, _))| masked_dist(x, xt).map(|d| (d, i)))
            .collect();
        if near.len() < k {
            continue;
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut yp = [0.0; 12];
        for &(_, i) in &near[..k] {
            for (y, v) in yp.iter_mut().zip(&train[i].1) {
                *y += v / k as f64;
            }
        }
        for c in 0..12 {
            e_nn += (y[c] - yp[c]).powi(2);
            e_mean += (y[c] - mean[c]).powi(2);
        }
        n += 1;
    }
    (e_nn / n as f64, e_mean / n as f64)
}

#[test]
fn coupling_makes_the_wearer_predictable_from_the_interactee() {
    let noise = DetectorNoise::default();
    let mut ratios = Vec::new();
    for coupling in [1.0, 0.0] {
        // Several training sequences: each hand game has its own chest turn from the partner
        // (`Layout::facing_offset`), which moves the interactee in the image, and one
        // sequence would cover one turn only.
        let mut tr = Vec::new();
        for seed in 101..113 {
            let train =
                Simulation::new(&spec(Activity::HandGames, seed), 300, coupling, 227, &noise);
            tr.extend(pairs(&train));
        }
        let test = Simulation::new(&spec(Activity::HandGames, 202), 600, coupling, 227, &noise);
        let te = pairs(&test);
        assert!(
            tr.len() > 300 && te.len() > 200,
            "enough detections: {} {}",
            tr.len(),
            te.len()
        );
        let (nn, mean) = nn_vs_mean(&tr, &te, 5);
        ratios.push(nn / mean);
    }
    // coupled: the interactee's pose tells a lot about the wearer's arms (0.61 for these
    // seeds, where the mid-hip's size-relative noise shakes the torso length the keypoints
    // are divided by; 0.39 with a flat 2 px of noise, 0.17-0.35 before the hand games'
    // chest turn)
    assert!(
        ratios[0] < 0.75,
        "coupling 1: 5-NN / mean error = {}",
        ratios[0]
    );
    // independent: neighbours are no better than the mean (for independent variables the
    // k-NN error is about (1 + 1/k) times the mean's; measured 1.08-2.2)
    assert!(
        ratios[1] > 0.9,
        "coupling 0: 5-NN / mean error = {}",
        ratios[1]
    );
}

#[test]
fn kinect_normalisation_is_exact_before_rounding() {
    let sim = Simulation::new(
        &spec(Activity::Sports, 30),
        60,
        1.0,
        64,
        &DetectorNoise::default(),
    );
    for f in &sim.frames {
        for (who, b) in [&f.wearer, &f.interactee].into_iter().enumerate() {
            let rel = crate::sim::kinect_released(&sim.kinect_raw(who, b));
            assert!(
                (you2me_core::skeleton::shoulder_width(JointSet::Kinect25, &rel) - 0.1).abs()
                    < 1e-12
            );
            assert_eq!(rel[0], [0.5, 0.5, 0.5]);
            // +y is up in Kinect space too: the head is above the pelvis
            assert!(rel[3][1] > rel[0][1] + 0.1);
        }
    }
}

#[test]
fn self_occlusion_hides_keypoints_and_can_be_switched_off() {
    // the same motion and random streams; only whether the wearer's limbs hide keypoints
    let with = DetectorNoise::default();
    let without = DetectorNoise {
        self_occlusion: false,
        ..with
    };
    let (mut hidden_frames, mut frames) = (0, 0);
    for (i, act) in Activity::ALL.into_iter().enumerate() {
        let a = Simulation::new(&spec(act, 40 + i as u64), 300, 0.0, 227, &with);
        let b = Simulation::new(&spec(act, 40 + i as u64), 300, 0.0, 227, &without);
        for (fa, fb) in a.frames.iter().zip(&b.frames) {
            frames += 1;
            // hiding only ever removes keypoints
            assert!(fa.det.visible <= fb.det.visible || fa.det.visible < 5);
            if fa.det.visible < fb.det.visible {
                hidden_frames += 1;
            }
        }
    }
    // the wearer's hands pass in front of the interactee now and then, not always
    assert!(
        hidden_frames > frames / 50 && hidden_frames < frames / 2,
        "{hidden_frames} of {frames}"
    );
}
