//! Training time and prediction speed of every baseline on a few thousand synthetic frames,
//! default configurations. Run with `cargo bench -p you2me-baselines --bench methods`.
//! Plain `main` with `Instant`: the numbers of interest are seconds, not nanoseconds.
//! `BENCH_SCALE=N` multiplies the number of sequences (e.g. 10 for real-data-sized training).

#[path = "../src/synth.rs"]
#[allow(dead_code)]
mod synth;

use std::time::Instant;
use you2me_baselines::{load_baseline, train_baseline, BASELINES};
use you2me_core::Capture;

fn main() {
    let mix = [0.45, 0.35, 0.2];
    let scale: u64 = std::env::var("BENCH_SCALE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1)
        .max(1);
    let train: Vec<_> = (0..8 * scale)
        .map(|i| {
            synth::sequence(
                Capture::Kinect,
                &format!("convo{i}"),
                500,
                mix,
                true,
                100 + i,
            )
            .seq
        })
        .collect();
    let test: Vec<_> = (0..4 * scale)
        .map(|i| {
            synth::sequence(
                Capture::Kinect,
                &format!("catch{i}"),
                500,
                mix,
                true,
                100_000 + i,
            )
            .seq
        })
        .collect();
    let train_frames: usize = train.iter().map(|s| s.frames()).sum();
    let test_frames: usize = test.iter().map(|s| s.frames()).sum();
    println!(
        "{} threads; train {train_frames} frames ({} sequences), predict {test_frames} frames ({} sequences), Kinect, default configs",
        rayon::current_num_threads(),
        train.len(),
        test.len()
    );
    println!(
        "{:<14} {:>10} {:>10} {:>14} {:>12} {:>12}",
        "method", "train s", "load s", "predict fps", "lower err", "all err"
    );
    let set = Capture::Kinect.joint_set();
    let all: Vec<usize> = (0..set.len()).collect();
    for method in BASELINES {
        let dir = tempfile::tempdir().expect("temporary directory");
        let t0 = Instant::now();
        let card = match train_baseline(method, &train, None, 7, dir.path()) {
            Ok(c) => c,
            Err(e) => {
                println!("{method}: training failed: {e}");
                continue;
            }
        };
        let train_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        let model = match load_baseline(dir.path()) {
            Ok(m) => m,
            Err(e) => {
                println!("{method}: loading failed: {e}");
                continue;
            }
        };
        let load_s = t1.elapsed().as_secs_f64();
        let t2 = Instant::now();
        let mut preds = Vec::new();
        for seq in &test {
            match model.predict(seq) {
                Ok(p) => preds.push(p),
                Err(e) => {
                    println!("{method}: prediction failed: {e}");
                    return;
                }
            }
        }
        let fps = test_frames as f64 / t2.elapsed().as_secs_f64();
        let (mut lo, mut al) = (0.0, 0.0);
        for (p, seq) in preds.iter().zip(&test) {
            lo += synth::mean_error(p, &seq.wearer_pc, set.lower()) * seq.frames() as f64;
            al += synth::mean_error(p, &seq.wearer_pc, &all) * seq.frames() as f64;
        }
        println!(
            "{method:<14} {train_s:>10.3} {load_s:>10.3} {fps:>14.0} {:>12.3} {:>12.3}   (card training_seconds {:.3})",
            lo / test_frames as f64,
            al / test_frames as f64,
            card.training_seconds
        );
    }
    println!("errors: mean joint distance in shoulder widths (1 shoulder width ~ 35 cm)");
}
