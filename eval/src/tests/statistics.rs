//! Bad inputs, group means and the statistics (bootstrap intervals, paired and interaction tests).

use super::*;
use you2me_core::Pose;

// ---------------------------------------------------------------- inputs and groups

#[test]
fn bad_inputs_are_errors_naming_the_sequence() {
    let c = canonical_kinect();
    let o = opts(Protocol::You2Me);
    let g = || gt(Capture::Kinect, "convo53", vec![c.clone(), c.clone()]);
    let cases: Vec<(Vec<GroundTruth>, Vec<SequencePrediction>, &str)> = vec![
        (vec![], vec![], "no sequences"),
        (vec![g()], vec![], "kinect/convo53: no prediction"),
        (
            vec![g()],
            vec![pred(Capture::Kinect, "convo53", vec![c.clone()])],
            "1 frames",
        ),
        (
            vec![g()],
            vec![pred(Capture::Panoptic, "convo53", vec![c.clone(); 2])],
            "panoptic/convo53",
        ),
        (vec![g(), g()], vec![], "twice"),
        (
            vec![g()],
            vec![
                pred(Capture::Kinect, "convo53", vec![c.clone(); 2]),
                pred(Capture::Kinect, "convo53", vec![c.clone(); 2]),
            ],
            "predicted twice",
        ),
        (
            vec![g()],
            vec![pred(
                Capture::Kinect,
                "convo53",
                vec![c.clone(), c[..20].to_vec()],
            )],
            "frame 2",
        ),
        (
            vec![gt(Capture::Kinect, "convo54", vec![])],
            vec![pred(Capture::Kinect, "convo54", vec![])],
            "no frames",
        ),
    ];
    for (g, p, want) in cases {
        let e = evaluate("m", &g, &p, &o).unwrap_err().to_string();
        assert!(e.contains(want), "{e:?} should contain {want:?}");
    }
    let mut bad_conf = g();
    bad_conf.confidence = Some(vec![vec![1.0; 25]]);
    let e = evaluate(
        "m",
        &[bad_conf],
        &[pred(Capture::Kinect, "convo53", vec![c.clone(); 2])],
        &o,
    )
    .unwrap_err();
    assert!(e.to_string().contains("confidence"));
    assert!("nope".parse::<Protocol>().is_err());
    assert_eq!("clean".parse::<Protocol>().unwrap(), Protocol::Clean);
}

#[test]
fn garbage_numbers_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let specials = [
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        0.0,
        -0.0,
        1e300,
        -1e-300,
    ];
    for capture in Capture::ALL {
        let j = capture.joint_set().len();
        let mut pose = || -> Pose {
            (0..j)
                .map(|_| {
                    let mut v = [0.0; 3];
                    for x in &mut v {
                        *x = if rng.random_bool(0.2) {
                            specials[rng.random_range(0..specials.len())]
                        } else {
                            rng.random_range(-1.0..1.0)
                        };
                    }
                    v
                })
                .collect()
        };
        let g: Vec<Pose> = (0..30).map(|_| pose()).collect();
        let p: Vec<Pose> = (0..30).map(|_| pose()).collect();
        for protocol in Protocol::ALL {
            // Either a result or an error; what matters is no panic.
            let _ = evaluate(
                "m",
                &[gt(capture, "sport57", g.clone())],
                &[pred(capture, "sport57", p.clone())],
                &opts(protocol),
            );
        }
    }
}

/// Eight sequences (five Kinect, three Panoptic) of noisy copies of the GT; `bias` (in cm
/// for 30 cm shoulders) deforms the body (a different direction per joint, so no protocol
/// can remove it as a translation).
pub(super) fn dataset(
    seed: u64,
    noise: f64,
    bias: f64,
) -> (Vec<GroundTruth>, Vec<SequencePrediction>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut gts = Vec::new();
    let mut preds = Vec::new();
    let names = [
        (Capture::Kinect, "convo43"),
        (Capture::Kinect, "convo46"),
        (Capture::Kinect, "patty31"),
        (Capture::Kinect, "patty32"),
        (Capture::Kinect, "catch41"),
        (Capture::Panoptic, "3-catch3"),
        (Capture::Panoptic, "7-convo4"),
        (Capture::Panoptic, "8-convo5"),
    ];
    for (i, (capture, name)) in names.into_iter().enumerate() {
        let n = 20 + 7 * i;
        let base = match capture {
            Capture::Kinect => canonical_kinect(),
            Capture::Panoptic => y_down(&canonical_panoptic()),
        };
        let unit = if capture == Capture::Kinect {
            0.1 / 30.0
        } else {
            34.0 / 30.0
        };
        let g: Vec<Pose> = (0..n)
            .map(|f| yaw(&base, 0.1 * f as f64, [0.0; 3]))
            .collect();
        let seq_bias = bias + rng.random_range(-1.0..1.0);
        let p: Vec<Pose> = g
            .iter()
            .map(|pose| {
                pose.iter()
                    .enumerate()
                    .map(|(j, q)| {
                        let jf = j as f64;
                        let dir = [jf.sin(), (2.0 * jf).cos(), (3.0 * jf).sin()];
                        let mut v = *q;
                        for (x, dx) in v.iter_mut().zip(dir) {
                            *x += unit * (seq_bias * dx + noise * rng.random_range(-1.0..1.0));
                        }
                        v
                    })
                    .collect()
            })
            .collect();
        gts.push(gt(capture, name, g));
        preds.push(pred(capture, name, p));
    }
    (gts, preds)
}

#[test]
fn groups_are_frame_weighted_means_with_intervals() {
    let (g, p) = dataset(11, 1.0, 2.0);
    for protocol in Protocol::ALL {
        let e = evaluate("m", &g, &p, &opts(protocol)).unwrap();
        let km = &e.metrics.captures["kinect"];
        let o = km.overall.as_ref().unwrap();
        let (mut num, mut den) = (0.0, 0.0);
        for s in km.per_sequence.values() {
            num += s.all_cm * s.frames as f64;
            den += s.frames as f64;
        }
        close(o.all_cm, num / den, "frame-weighted overall");
        assert_eq!(o.frames, den as u64);
        assert_eq!(o.sequences, Some(5));
        let ci = o.all_ci.unwrap();
        assert!(
            ci.lo <= o.all_cm && o.all_cm <= ci.hi,
            "{ci:?} vs {}",
            o.all_cm
        );
        let conv = &km.per_activity["conversation"];
        assert!(conv.all_ci.is_some() && km.per_activity["throw_catch"].all_ci.is_none());
        assert_eq!(km.sequence_activity["patty31"], "hand_games");
        if protocol == Protocol::Clean {
            assert!(o.mpjpe_ci.is_some() && o.pa_mpjpe_ci.is_some() && o.accel_ci.is_some());
        } else {
            assert!(o.mpjpe_cm.is_none());
        }
        // Deterministic, and independent of the input order.
        let mut g2 = g.clone();
        g2.reverse();
        let e2 = evaluate("m", &g2, &p, &opts(protocol)).unwrap();
        assert_eq!(e.metrics, e2.metrics);
        // Another seed moves the intervals, not the numbers.
        let mut o3 = opts(protocol);
        o3.seed = 8;
        let e3 = evaluate("m", &g, &p, &o3).unwrap();
        let k3 = e3.metrics.captures["kinect"].overall.as_ref().unwrap();
        assert_eq!(k3.all_cm, o.all_cm);
        assert_ne!(k3.all_ci, o.all_ci);
    }
}

/// Standard normal by Box-Muller.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[test]
fn bootstrap_intervals_reach_nominal_coverage() {
    let mut rng = ChaCha8Rng::seed_from_u64(2024);
    let (datasets, m, mu) = (300, 20, 15.0);
    let mut covered = 0;
    for d in 0..datasets {
        let weights: Vec<f64> = (0..m).map(|_| rng.random_range(100..1000) as f64).collect();
        let values: Vec<[f64; 1]> = (0..m).map(|_| [mu + 4.0 * normal(&mut rng)]).collect();
        let [ci] =
            stats::bootstrap_means(&values, &weights, false, 1000, stats::group_seed(d, "sim"));
        let ci = ci.unwrap();
        if ci.lo <= mu && mu <= ci.hi {
            covered += 1;
        }
    }
    let coverage = covered as f64 / datasets as f64;
    println!("coverage of the 95 % interval over {datasets} datasets of {m} sequences: {coverage}");
    assert!((0.90..=0.98).contains(&coverage), "coverage {coverage}");
}

#[test]
fn paired_test_detects_real_differences_only() {
    let (g, p_good) = dataset(5, 1.0, 0.0);
    let (_, p_bad) = dataset(5, 1.0, 3.0);
    let o = opts(Protocol::Clean);
    let a = evaluate("good", &g, &p_good, &o).unwrap().metrics;
    let b = evaluate("bad", &g, &p_bad, &o).unwrap().metrics;
    let t = paired_test(&a, &b, "kinect", Part::All, 2000, 1).unwrap();
    assert_eq!(t.sequences, 5);
    let oa = a.captures["kinect"].overall.as_ref().unwrap().all_cm;
    let ob = b.captures["kinect"].overall.as_ref().unwrap().all_cm;
    close(t.diff_cm, oa - ob, "diff of the overall numbers");
    assert!(
        t.diff_cm < 0.0 && t.ci.hi < 0.0 && t.p_value < 0.01,
        "{t:?}"
    );
    let same = paired_test(&a, &a, "kinect", Part::Upper, 500, 1).unwrap();
    assert_eq!(same.diff_cm, 0.0);
    assert_eq!(same.p_value, 1.0);
    assert!(paired_test(&a, &b, "mars", Part::All, 100, 1).is_none());
    let other = evaluate("x", &g, &p_bad, &opts(Protocol::You2Me))
        .unwrap()
        .metrics;
    assert!(
        paired_test(&a, &other, "kinect", Part::All, 100, 1).is_none(),
        "protocols differ"
    );
}

/// `base` with sequence `s`'s upper error set to `10 + s + offset` (frames unchanged).
fn with_upper(base: &Metrics, offset: f64) -> Metrics {
    let mut m = base.clone();
    for (s, g) in m
        .captures
        .get_mut("kinect")
        .unwrap()
        .per_sequence
        .values_mut()
        .enumerate()
    {
        g.upper_cm = 10.0 + s as f64 + offset;
    }
    m
}

#[test]
fn runs_test_counts_the_spread_between_trainings() {
    let (g, p) = dataset(5, 1.0, 0.0);
    let base = evaluate("m", &g, &p, &opts(Protocol::Clean))
        .unwrap()
        .metrics;
    let runs = |offsets: &[f64]| -> Vec<Metrics> {
        offsets.iter().map(|&o| with_upper(&base, o)).collect()
    };
    // a gap of 3 cm with trainings that agree to 0.2 cm: found
    let (a, b) = (runs(&[-0.2, 0.0, 0.2]), runs(&[3.0, 2.9, 3.1]));
    let (ra, rb): (Vec<&Metrics>, Vec<&Metrics>) = (a.iter().collect(), b.iter().collect());
    let t = runs_test(&ra, &rb, "kinect", None, Part::Upper, 2000, 1).unwrap();
    assert_eq!(t.sequences, 5);
    close(t.diff_cm, -3.0, "mean over runs");
    assert!(t.ci.hi < 0.0 && t.p_value < 0.01, "{t:?}");
    assert_eq!(t.runs_a.len(), 3);
    close(t.runs_a[2] - t.runs_a[0], 0.4, "per-run means");
    // trainings that differ by 4 cm and no gap between the methods: one seed against one
    // looks significant to the sequence-only test, the runs test sees the spread
    let (a, b) = (runs(&[-2.0, 0.0, 2.0]), runs(&[-1.5, 0.5, 1.0]));
    let single = paired_test(&a[0], &b[0], "kinect", Part::Upper, 2000, 1).unwrap();
    assert!(single.p_value < 0.01, "{single:?}");
    let (ra, rb): (Vec<&Metrics>, Vec<&Metrics>) = (a.iter().collect(), b.iter().collect());
    let t = runs_test(&ra, &rb, "kinect", None, Part::Upper, 2000, 1).unwrap();
    close(t.diff_cm, 0.0, "no gap");
    assert!(t.p_value > 0.5 && t.ci.lo < 0.0 && t.ci.hi > 0.0, "{t:?}");
    // the same inputs and seed give the same numbers; no run or an unknown capture gives none
    assert_eq!(
        runs_test(&ra, &rb, "kinect", None, Part::Upper, 2000, 1),
        Some(t)
    );
    assert!(runs_test(&[], &rb, "kinect", None, Part::Upper, 100, 1).is_none());
    assert!(runs_test(&ra, &rb, "mars", None, Part::Upper, 100, 1).is_none());
    // a sequence missing from one run is left out of every run
    let mut short = a[1].clone();
    let first = short.captures["kinect"]
        .per_sequence
        .keys()
        .next()
        .unwrap()
        .clone();
    short
        .captures
        .get_mut("kinect")
        .unwrap()
        .per_sequence
        .remove(&first);
    let t = runs_test(&[&a[0], &short], &rb, "kinect", None, Part::Upper, 100, 1).unwrap();
    assert_eq!(t.sequences, 4);
    // one activity: its sequences only
    let cap = &a[0].captures["kinect"];
    let (first_seq, act) = cap.sequence_activity.iter().next().unwrap();
    let of_act = cap.sequence_activity.values().filter(|x| *x == act).count();
    let t = runs_test(&ra, &rb, "kinect", Some(act), Part::Upper, 100, 1).unwrap();
    assert_eq!(t.sequences, of_act, "{first_seq} is {act}");
    assert!(runs_test(&ra, &rb, "kinect", Some("juggling"), Part::Upper, 100, 1).is_none());
}

#[test]
fn interaction_test_takes_the_control_gap_away() {
    let (g, p) = dataset(5, 1.0, 0.0);
    let base = evaluate("m", &g, &p, &opts(Protocol::Clean))
        .unwrap()
        .metrics;
    let runs = |offsets: &[f64]| -> Vec<Metrics> {
        offsets.iter().map(|&o| with_upper(&base, o)).collect()
    };
    fn refs(v: &[Metrics]) -> Vec<&Metrics> {
        v.iter().collect()
    }
    let (a, b) = (runs(&[-0.2, 0.0, 0.2]), runs(&[3.0, 2.9, 3.1]));
    // the same 3 cm gap on the control data: no interaction
    let (ca, cb) = (runs(&[0.1, -0.1, 0.0]), runs(&[3.1, 2.9, 3.0]));
    let t = interaction_test(
        (&refs(&a), &refs(&b)),
        (&refs(&ca), &refs(&cb)),
        "kinect",
        None,
        Part::Upper,
        2000,
        1,
    )
    .unwrap();
    close(t.gap_main_cm, -3.0, "main gap");
    close(t.gap_control_cm, -3.0, "control gap");
    assert!(t.diff_cm.abs() < 1e-9 && t.p_value > 0.5, "{t:?}");
    // no gap on the control data: the whole 3 cm is the interaction
    let (ca, cb) = (runs(&[0.1, -0.1, 0.0]), runs(&[0.0, 0.2, -0.2]));
    let t = interaction_test(
        (&refs(&a), &refs(&b)),
        (&refs(&ca), &refs(&cb)),
        "kinect",
        None,
        Part::Upper,
        2000,
        1,
    )
    .unwrap();
    close(t.diff_cm, -3.0, "interaction");
    assert!(t.ci.hi < 0.0 && t.p_value < 0.01, "{t:?}");
    assert_eq!((t.sequences_main, t.sequences_control), (5, 5));
    assert!(interaction_test(
        (&refs(&a), &refs(&b)),
        (&[], &refs(&cb)),
        "kinect",
        None,
        Part::Upper,
        100,
        1
    )
    .is_none());
}
