//! `demo`: the whole chain on the embedded default, which is the committed experiment
//! `experiments/demo.toml` (synth, ingest, train, eval, claims, report), resumable.

use crate::cli::DemoArgs;
use crate::failure::CmdResult;
use crate::pipeline::print_claims;
use you2me_runner::experiment::{run_experiment, ExperimentOptions};

/// The experiment the demo runs: the committed file, built into the binary so that the demo
/// needs nothing beside it.
const DEMO_EXPERIMENT: &str = include_str!("../experiments/demo.toml");

/// Where the demo writes its copy of the experiment file, inside `--out`.
const DEMO_FILE: &str = "demo.toml";

pub fn demo(a: DemoArgs) -> CmdResult {
    let t0 = std::time::Instant::now();
    // The copy lets a user rerun or edit the same experiment with `experiment`.
    let file = a.out.join(DEMO_FILE);
    you2me_core::atomic::write_bytes(&file, DEMO_EXPERIMENT.as_bytes())?;
    eprintln!(
        "demo: running {} (the committed experiments/demo.toml) into {}",
        file.display(),
        a.out.display()
    );
    let summary = run_experiment(
        &file,
        &ExperimentOptions {
            out: a.out.clone(),
            seed: Some(a.seed),
            jobs: 1,
            level_kinect: false,
        },
    )?;
    print_claims(&summary, &mut std::io::stderr());
    eprintln!("demo finished in {:.0} s", t0.elapsed().as_secs_f64());
    println!("{}", a.out.join("report.md").display());
    Ok(())
}
