//! Scoring throughput: joint-frames per second of both protocols on 100k Kinect frames x 25
//! joints x 10 methods, against a floor measured in the same run (one pass summing the
//! coordinates the protocols read), so the ratio says how far scoring is from memory speed.
//!
//! Run: `cargo bench -p you2me-eval --bench throughput` (plain `main`, no harness).
//! `THROUGHPUT_FRAMES` and `THROUGHPUT_METHODS` shrink the workload for a quick look.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::{Duration, Instant};
use you2me_core::{Activity, Capture, Pose, ReleasedPose};
use you2me_eval::{
    evaluate, EvalOptions, GroundTruth, PredictedPoses, Protocol, SequencePrediction,
};

const SEQUENCES: usize = 20;

fn env_or(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A moving, turning Kinect-like body: SpineBase near (0.5, 0.5, 0.5), shoulders 0.1 apart.
fn ground_truth(frames: usize) -> Vec<GroundTruth> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let per = frames / SEQUENCES;
    let tokens = [
        ("convo", Activity::Conversation),
        ("patty", Activity::HandGames),
        ("catch", Activity::ThrowCatch),
        ("sport", Activity::Sports),
    ];
    (0..SEQUENCES)
        .map(|s| {
            let (token, activity) = tokens[s % 4];
            let offsets: Vec<[f64; 3]> = (0..25)
                .map(|_| {
                    [
                        rng.random_range(-0.1..0.1),
                        rng.random_range(-0.3..0.3),
                        rng.random_range(-0.1..0.1),
                    ]
                })
                .collect();
            let released: Vec<Pose> = (0..per)
                .map(|f| {
                    let a = 0.01 * f as f64 + s as f64;
                    let (sn, cs) = a.sin_cos();
                    let mut pose: Pose = offsets
                        .iter()
                        .map(|o| {
                            [
                                0.5 + cs * o[0] + sn * o[2],
                                0.5 + o[1],
                                0.5 - sn * o[0] + cs * o[2],
                            ]
                        })
                        .collect();
                    // shoulders 0.1 apart, across the body
                    pose[4] = [0.5 + 0.05 * sn, 0.7, 0.5 + 0.05 * cs];
                    pose[8] = [0.5 - 0.05 * sn, 0.7, 0.5 - 0.05 * cs];
                    pose
                })
                .collect();
            GroundTruth {
                sequence: format!("{token}{s}"),
                capture: Capture::Kinect,
                activity,
                released: released.into_iter().map(ReleasedPose::new).collect(),
                confidence: None,
            }
        })
        .collect()
}

fn predictions(gt: &[GroundTruth], seed: u64) -> Vec<SequencePrediction> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    gt.iter()
        .map(|g| SequencePrediction {
            sequence: g.sequence.clone(),
            capture: g.capture,
            poses: PredictedPoses::Capture(
                g.released
                    .iter()
                    .map(|p| {
                        p.map_points(|q| {
                            [
                                q[0] + rng.random_range(-0.01..0.01),
                                q[1] + rng.random_range(-0.01..0.01),
                                q[2] + rng.random_range(-0.01..0.01),
                            ]
                        })
                    })
                    .collect(),
            ),
        })
        .collect()
}

/// The floor: read every coordinate of the ground truth and the prediction once.
fn floor_pass(gt: &[GroundTruth], preds: &[SequencePrediction]) -> f64 {
    let mut s = 0.0;
    for (g, p) in gt.iter().zip(preds) {
        for (f, a) in g.released.iter().enumerate() {
            for (x, y) in a.iter().zip(p.poses.get(f).points()) {
                s += x[0] + x[1] + x[2] + y[0] + y[1] + y[2];
            }
        }
    }
    s
}

fn rate(joint_frames: usize, t: Duration) -> f64 {
    joint_frames as f64 / t.as_secs_f64()
}

fn main() {
    let frames = env_or("THROUGHPUT_FRAMES", 100_000);
    let methods = env_or("THROUGHPUT_METHODS", 10);
    let gt = ground_truth(frames);
    let frames = gt.iter().map(|g| g.released.len()).sum::<usize>();
    let joint_frames = frames * 25 * methods;
    println!(
        "workload: {frames} Kinect frames x 25 joints x {methods} methods = {joint_frames} joint-frames, {} sequences, {} threads",
        gt.len(),
        rayon::current_num_threads()
    );
    let mut floor = Duration::ZERO;
    let mut scoring = [Duration::ZERO; 2];
    for m in 0..methods {
        // Predictions are made per method so that only one method's poses are in memory.
        let preds = predictions(&gt, 100 + m as u64);
        let t = Instant::now();
        black_box(floor_pass(black_box(&gt), black_box(&preds)));
        floor += t.elapsed();
        for (i, protocol) in Protocol::ALL.into_iter().enumerate() {
            let opts = EvalOptions {
                protocol,
                ..EvalOptions::default()
            };
            let t = Instant::now();
            let e =
                evaluate(&format!("method{m}"), &gt, &preds, &opts).expect("synthetic data scores");
            scoring[i] += t.elapsed();
            black_box(&e);
        }
    }
    let fr = rate(joint_frames, floor);
    println!(
        "floor (sum of coordinates):   {:>8.3} s  {:>10.1} M joint-frames/s",
        floor.as_secs_f64(),
        fr / 1e6
    );
    for (i, protocol) in Protocol::ALL.into_iter().enumerate() {
        let r = rate(joint_frames, scoring[i]);
        println!(
            "{:<6} (evaluate, bootstrap {:>4}): {:>8.3} s  {:>10.1} M joint-frames/s  {:>6.1}x the floor's time",
            protocol.name(),
            EvalOptions::default().bootstrap_resamples,
            scoring[i].as_secs_f64(),
            r / 1e6,
            fr / r
        );
    }
    // Writing the table is separate from scoring; time it once.
    let preds = predictions(&gt, 100);
    let e =
        evaluate("method0", &gt, &preds, &EvalOptions::default()).expect("synthetic data scores");
    let dir = tempfile::tempdir().expect("temporary directory");
    let t = Instant::now();
    e.write(dir.path()).expect("write results");
    let w = t.elapsed();
    println!(
        "write metrics.json + errors.parquet ({} rows): {:.3} s  {:.1} M rows/s",
        e.table.rows(),
        w.as_secs_f64(),
        rate(e.table.rows(), w) / 1e6
    );
}
