//! Generate the default synthetic set and report the wall time: `cargo run --release -p
//! you2me-synth --example synth_default -- OUT [--unprocessed] [--frames N]`.

use std::path::PathBuf;
use std::time::Instant;
use you2me_synth::{generate, SynthConfig};

fn main() {
    let mut args = std::env::args().skip(1);
    let mut out: Option<PathBuf> = None;
    let mut cfg = SynthConfig::default();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--unprocessed" => cfg.unprocessed = true,
            "--frames" => {
                cfg.frames = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(cfg.frames)
            }
            "--coupling" => {
                cfg.coupling = args
                    .next()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(cfg.coupling)
            }
            "--seed" => cfg.seed = args.next().and_then(|v| v.parse().ok()).unwrap_or(cfg.seed),
            _ => out = Some(PathBuf::from(a)),
        }
    }
    let Some(out) = out else {
        eprintln!(
            "usage: synth_default OUT [--unprocessed] [--frames N] [--coupling C] [--seed S]"
        );
        std::process::exit(2);
    };
    let start = Instant::now();
    match generate(&out, &cfg, &|_, _| {}) {
        Ok(s) => println!(
            "{} sequences, {} frames in {:.2} s",
            s.sequences.len(),
            s.frames_written,
            start.elapsed().as_secs_f64()
        ),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
