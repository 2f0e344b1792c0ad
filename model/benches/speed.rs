//! Inference and training speed of `ours` (two networks) at the `paper` and `small` presets,
//! on synthetic data: `cargo bench -p you2me-model --bench speed`.
//!
//! * Inference: `predict_with(OpenPose)` on one sequence, everything included (features,
//!   input projections, the frame-by-frame decoding of both networks, pose assembly); best of
//!   three runs, plus the CPU time per frame (both networks, summed over threads), which does
//!   not depend on what else the machine runs.
//! * Training: frames per second through both networks, from the progress callbacks, so
//!   k-means and data preparation are not counted (checkpoint writing after each epoch is).
//!   `paper` runs four epochs of one batch (B x W = 32 x 512 frames) per network: four Adam
//!   steps each, the median of steps 2-4 timed (as the PyTorch script times its median step
//!   after a warm-up). `small` runs three epochs over ~3000 frames.
//!
//! The floor for training is the same step in PyTorch on the same CPU:
//! `python3 model/benches/pytorch_reference.py` (needs `pip install torch`). When
//! `python3` can import torch, the paper preset and the script run interleaved,
//! `YOU2ME_BENCH_PAIRS` (default 5) pairs, and the bench prints the median ratio, its range
//! and the hypervisor's steal during those runs.

use std::sync::Mutex;
use std::time::Instant;
use you2me_core::bench::{median_spread, Steal};
use you2me_model::synthetic::{sequence, sequences, SynthOptions};
use you2me_model::{load, train, OtSource};

/// CPU seconds (user + system) of this process so far, from /proc (Linux; 0 elsewhere).
fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let f: Vec<&str> = s
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let t = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

struct Result {
    preset: &'static str,
    infer_fps: f64,
    infer_cpu_per_frame_ms: f64,
    infer_frames: usize,
    train_fps: f64,
    train_note: String,
    train_total_s: f64,
}

fn run(preset: &'static str) -> Result {
    let dir = tempfile::tempdir().expect("temporary folder");
    let out = dir.path().join(preset);
    let (train_seqs, epochs, window, batch) = match preset {
        // one sequence giving exactly B windows of W frames: one batch per epoch
        "paper" => (
            vec![sequence(&SynthOptions::new("bench", 512 + 31 * 32, 1))],
            4usize,
            512usize,
            32usize,
        ),
        _ => (sequences("bench", 6, 500, 1, true), 3, 64, 8),
    };
    let cfg = serde_json::json!({"preset": preset, "epochs": epochs});
    let stamps = Mutex::new(Vec::new());
    let start = Instant::now();
    let record = |e: usize, total: usize, loss: f64| {
        stamps.lock().unwrap().push((Instant::now(), e));
        eprintln!(
            "  {preset}: epoch {e}/{total} loss {loss:.3} at {:.1}s",
            start.elapsed().as_secs_f64()
        );
    };
    let card = train(
        you2me_core::MethodId::Ours.name(),
        &train_seqs,
        Some(&cfg),
        1,
        &out,
        &record,
    )
    .expect("training");
    let total_s = start.elapsed().as_secs_f64();
    let stamps = stamps.into_inner().unwrap();
    let windows = card.parameters["captures"]["kinect"]["windows"]
        .as_u64()
        .unwrap_or(0) as usize;
    let frames_per_epoch = windows * window;
    let (train_fps, note) = match preset {
        "paper" => {
            // networks train one after the other: upper epochs 1-4, then lower epochs 1-4
            let median_step = |net: usize| {
                let mut d: Vec<f64> = (1..epochs)
                    .map(|e| {
                        (stamps[net * epochs + e].0 - stamps[net * epochs + e - 1].0).as_secs_f64()
                    })
                    .collect();
                d.sort_by(f64::total_cmp);
                d[d.len() / 2]
            };
            let t = median_step(0) + median_step(1);
            (
                frames_per_epoch as f64 / t,
                format!("median step of B={batch} x W={window} per network"),
            )
        }
        _ => {
            // networks train side by side: epochs 2 and 3 of both end at stamps 2..6
            let t = stamps[5].0 - stamps[1].0;
            (
                2.0 * frames_per_epoch as f64 / t.as_secs_f64(),
                format!("{windows} windows x W={window}, epochs 2-3 timed"),
            )
        }
    };
    let model = load(&out).expect("loading");
    let n = if preset == "paper" { 2000 } else { 3000 };
    let test = sequence(&SynthOptions::new("bench-test", n, 99));
    let mut best = f64::INFINITY;
    let c0 = cpu_seconds();
    for _ in 0..3 {
        let s = Instant::now();
        let p = model
            .predict_with(&test, &OtSource::OpenPose)
            .expect("prediction");
        best = best.min(s.elapsed().as_secs_f64());
        assert_eq!(p.len(), n);
    }
    let cpu = (cpu_seconds() - c0) / 3.0;
    Result {
        preset,
        infer_fps: n as f64 / best,
        infer_cpu_per_frame_ms: cpu / n as f64 * 1e3,
        infer_frames: n,
        train_fps,
        train_note: note,
        train_total_s: total_s,
    }
}

fn main() {
    // `cargo bench` passes `--bench`; nothing to parse. YOU2ME_BENCH_PAIRS sets how many
    // interleaved Rust / PyTorch pairs the paper preset runs (default 5).
    // As the CLI runs: candle's own ops on one thread (its pool spin-waits); this crate's
    // products and gate loops on rayon's threads.
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
    let pairs: usize = std::env::var("YOU2ME_BENCH_PAIRS")
        .ok()
        .and_then(|v| v.parse().ok())
        .filter(|&n| n > 0)
        .unwrap_or(5);
    let threads = rayon::current_num_threads();
    eprintln!("you2me-model speed, {threads} threads");
    let small = run("small");
    // The paper preset's training against the same step in PyTorch, interleaved A B A B so
    // that a minute of hypervisor steal hits both sides alike.
    let has_torch = std::process::Command::new("python3")
        .args(["-c", "import torch"])
        .output()
        .is_ok_and(|o| o.status.success());
    let steal = Steal::start();
    let mut paper = Vec::new();
    let mut ratios = Vec::new();
    let mut torch = Vec::new();
    for pair in 0..if has_torch { pairs } else { 1 } {
        let r = run("paper");
        if has_torch {
            match pytorch_training_fps() {
                Some(t) => {
                    ratios.push(r.train_fps / t);
                    torch.push(t);
                }
                None => eprintln!("pair {}: the PyTorch script gave no number", pair + 1),
            }
        }
        paper.push(r);
    }
    let steal = steal.share();
    paper.sort_by(|a, b| a.train_fps.total_cmp(&b.train_fps));
    let median_paper = paper.swap_remove(paper.len() / 2);
    println!();
    println!("| preset | inference frames/s (both LSTMs, wall) | inference CPU ms/frame (both LSTMs) | training frames/s (both LSTMs) | training run incl. k-means, s |");
    println!("|---|---|---|---|---|");
    for r in [&small, &median_paper] {
        println!(
            "| {} | {:.0} ({}-frame sequence) | {:.3} | {:.0} ({}) | {:.1} |",
            r.preset,
            r.infer_fps,
            r.infer_frames,
            r.infer_cpu_per_frame_ms,
            r.train_fps,
            r.train_note,
            r.train_total_s
        );
    }
    if ratios.is_empty() {
        println!("\n(no PyTorch floor: python3 cannot import torch)");
    } else {
        let (m, lo, hi) = median_spread(ratios.clone());
        println!(
            "\npaper training, ours / PyTorch on this CPU: {m:.2} median, {lo:.2}-{hi:.2} over {} interleaved pairs (PyTorch {:.0} frames/s median; the paper row is the median run)",
            ratios.len(),
            median_spread(torch).0
        );
    }
    match steal {
        Some(v) => println!("steal during the paper runs: {:.1} %", 100.0 * v),
        None => println!("steal during the paper runs: unknown (no /proc/stat)"),
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "\nload average at the end: {}",
        load.split_whitespace()
            .take(3)
            .collect::<Vec<_>>()
            .join(" ")
    );
}

/// Training frames/s of the PyTorch reference script, if python3 has torch.
fn pytorch_training_fps() -> Option<f64> {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/pytorch_reference.py");
    let threads = rayon::current_num_threads().to_string();
    let out = std::process::Command::new("python3")
        .args([script, "--threads", &threads])
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    eprint!("{text}");
    let line = text.lines().find(|l| l.starts_with("training:"))?;
    let before = line.split(" frames/s").next()?;
    before.rsplit(' ').next()?.parse().ok()
}
