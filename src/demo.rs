//! `demo`: the whole chain on the embedded synthetic default (synth, ingest, train every
//! method with small presets, eval under both protocols, report), resumable.

use crate::cli::DemoArgs;
use crate::commands::{ingest_tree, run_synth};
use crate::failure::CmdResult;
use crate::pipeline::train_and_tell;
use you2me_core::{Family, MethodId};
use you2me_eval::{PredictionFrame, Protocol};
use you2me_runner::{evaluate_method, EvalRequest, ModelFolder};

/// The demo's configuration of a method: the small presets, so the whole demo runs on a laptop CPU.
fn demo_config(method: MethodId) -> Option<serde_json::Value> {
    match method.family() {
        Family::You2Me => Some(serde_json::json!({"preset": "small"})),
        // the small preset at 32 px, 3 epochs: a baseline row, not a tuned network
        Family::DeconvNet => {
            Some(serde_json::json!({"preset": "small", "input_size": 32, "epochs": 3}))
        }
        Family::Baseline | Family::External => None,
    }
}

pub fn demo(a: DemoArgs) -> CmdResult {
    let t0 = std::time::Instant::now();
    let release = a.out.join("release");
    let data = a.out.join("data");
    let results = a.out.join("results");
    let report_dir = a.out.join("report");
    eprintln!("[1/5] synth -> {}", release.display());
    let cfg = you2me_synth::SynthConfig {
        seed: a.seed,
        sequences_per_activity: 2,
        frames: 300,
        ..Default::default()
    };
    run_synth(&release, &cfg)?;
    eprintln!("[2/5] ingest -> {}", data.display());
    ingest_tree(&release, &data, &you2me_ingest::IngestOptions::default())?;
    let methods = MethodId::trained();
    eprintln!("[3/5] train {} methods (small configs)", methods.len());
    for &m in &methods {
        let out = data.join("models").join(m.name());
        if ModelFolder::new(&out).is_complete() {
            continue; // resume: finished models are kept
        }
        train_and_tell(&data, m, "alternating", demo_config(m), &out, a.seed)?;
    }
    eprintln!("[4/5] eval");
    let mut runs: Vec<(MethodId, &str)> = methods.iter().map(|&m| (m, "openpose")).collect();
    runs.extend(["still", "zero", "random"].map(|o| (MethodId::Ours, o)));
    for &(method, ot) in &runs {
        let scored = evaluate_method(&EvalRequest {
            data: &data,
            method,
            model: None,
            predictions: None,
            protocols: vec![Protocol::You2Me, Protocol::Clean],
            split: "alternating",
            sequences: None,
            ot_source: ot,
            prediction_frame: PredictionFrame::Capture,
            bootstrap: 1000,
            seed: a.seed,
            write_mcap: None,
            label: None,
        })?;
        for r in &scored {
            r.write(&results.join(r.protocol.name()))?;
        }
    }
    eprintln!("[5/5] report");
    let dirs = vec![results.join("you2me"), results.join("clean")];
    let metrics = you2me_reports::load_results(&dirs)?;
    let extras = you2me_reports::load_extras(&dirs)?;
    let path = you2me_reports::write_report(&metrics, &extras, &report_dir)?;
    eprintln!("demo finished in {:.0} s", t0.elapsed().as_secs_f64());
    println!("{}", path.display());
    Ok(())
}
