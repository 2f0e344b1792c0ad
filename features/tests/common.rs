//! Shared helpers of the synthetic-data tests.
#![allow(dead_code)]

use std::path::Path;
use you2me_core::Capture;
use you2me_synth::SynthConfig;

pub fn generate(out: &Path, frames: usize, unprocessed: bool) -> serde_json::Value {
    let cfg = SynthConfig {
        seed: 11,
        captures: vec![Capture::Kinect, Capture::Panoptic],
        sequences_per_activity: 1,
        frames,
        coupling: 1.0,
        unprocessed,
        image_size: 227,
        // These tests measure the extractor against the truth, so the shipped homographies
        // must be the true ones.
        homography: you2me_synth::HomographySource::Exact,
        imaging: you2me_synth::Imaging::default(),
        kinect: you2me_synth::KinectNoise::default(),
        sitting: true,
        ..SynthConfig::default()
    };
    you2me_synth::generate(out, &cfg, &|_, _| {}).expect("synth generates");
    let text = std::fs::read_to_string(out.join(you2me_synth::TRUTH_FILE)).expect("synth.json");
    serde_json::from_str(&text).expect("synth.json parses")
}

pub fn seq_dir(out: &Path, seq: &serde_json::Value) -> std::path::PathBuf {
    let cap = if seq["capture"]
        .as_str()
        .unwrap_or("")
        .to_lowercase()
        .contains("kinect")
    {
        "kinect"
    } else {
        "cmu"
    };
    out.join(cap).join(seq["name"].as_str().expect("name"))
}

pub fn numbers(path: &Path) -> Vec<f64> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .split_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .unwrap_or_else(|_| panic!("{}: bad number {t}", path.display()))
        })
        .collect()
}

pub fn percentile(v: &[f64], p: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    if s.is_empty() {
        return f64::NAN;
    }
    s[((s.len() - 1) as f64 * p).round() as usize]
}
