//! train, eval, report and compare: flags parsed into `you2me_runner` requests, results
//! printed.

use crate::cli::*;
use crate::failure::{CmdResult, Failure};
use anyhow::{anyhow, Context};
use std::path::{Path, PathBuf};
use you2me_core::{Family, MethodId};
use you2me_eval::{PredictionFrame, Protocol};
use you2me_runner::{evaluate_method, train_method, EvalRequest, ExternalPredictions, OT_SOURCES};

/// The method named `name`, or a usage error listing the methods.
fn parse_method(name: &str) -> Result<MethodId, Failure> {
    MethodId::parse(name).ok_or_else(|| {
        Failure::Usage(format!(
            "unknown method {name:?}; one of: {}",
            MethodId::list(&MethodId::ALL)
        ))
    })
}

fn read_config(path: &Option<PathBuf>) -> anyhow::Result<Option<serde_json::Value>> {
    match path {
        None => Ok(None),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("{}", p.display()))?;
            Ok(Some(serde_json::from_str(&text).with_context(|| {
                format!("{}: invalid JSON", p.display())
            })?))
        }
    }
}

/// Train one method and say so on stderr.
pub fn train_and_tell(
    data: &Path,
    method: MethodId,
    split: &str,
    config: Option<serde_json::Value>,
    out: &Path,
    seed: u64,
) -> anyhow::Result<()> {
    let done = train_method(data, method, split, config, out, seed)?;
    eprintln!(
        "trained {method} on {} sequence(s) of split {} in {:.1} s",
        done.sequences, done.split, done.seconds
    );
    Ok(())
}

pub fn train(a: TrainArgs) -> CmdResult {
    let method = parse_method(&a.method)?;
    if method.family() == Family::External {
        return Err(Failure::Usage(
            "`external` is not trained: give its predictions to eval with --predictions".into(),
        ));
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| a.data.join("models").join(method.name()));
    let config = read_config(&a.config)?;
    train_and_tell(&a.data, method, &a.split, config, &out, a.seed)?;
    println!("model -> {}", out.display());
    Ok(())
}

pub fn eval(a: EvalArgs) -> CmdResult {
    let method = parse_method(&a.method)?;
    let protocol = Protocol::parse(&a.protocol)
        .ok_or_else(|| Failure::Usage(format!("--protocol {:?}: you2me or clean", a.protocol)))?;
    if !OT_SOURCES.contains(&a.ot_source.as_str()) {
        return Err(Failure::Usage(format!(
            "--ot-source {:?}: one of {}",
            a.ot_source,
            OT_SOURCES.join(", ")
        )));
    }
    let prediction_frame = PredictionFrame::parse(&a.prediction_frame).ok_or_else(|| {
        Failure::Usage(format!(
            "--prediction-frame {:?}: capture or person-centric",
            a.prediction_frame
        ))
    })?;
    if method.family() != Family::External && a.prediction_frame != PredictionFrame::Capture.name()
    {
        return Err(Failure::Usage(
            "--prediction-frame applies to --method external (every other method predicts \
             person-centric poses)"
                .into(),
        ));
    }
    let sequences = a.sequences.as_ref().map(|s| {
        s.split(',')
            .map(|x| x.trim().to_string())
            .filter(|x| !x.is_empty())
            .collect()
    });
    let results = evaluate_method(&EvalRequest {
        data: &a.data,
        method,
        model: a.model.clone(),
        predictions: a.predictions.clone().map(ExternalPredictions::Folder),
        protocols: vec![protocol],
        split: &a.split,
        sequences,
        ot_source: &a.ot_source,
        prediction_frame,
        bootstrap: a.bootstrap,
        seed: a.seed,
        write_mcap: a.write_mcap.then(|| {
            a.out
                .join(you2me_runner::results_name(method.name(), &a.ot_source))
                .join("predictions")
        }),
        label: None,
    })?;
    let mut dir = None;
    for r in &results {
        dir = Some(r.write(&a.out)?);
    }
    let Some(dir) = dir else {
        return Err(Failure::Run(anyhow!("internal: eval scored no protocol")));
    };
    let m = you2me_eval::load_metrics(dir.join("metrics.json"))?;
    for (cap, cm) in &m.captures {
        if let Some(o) = &cm.overall {
            println!(
                "{} {} [{}]: upper {:.1} cm, lower {:.1} cm, all {:.1} cm ({} frames)",
                m.method, cap, m.protocol, o.upper_cm, o.lower_cm, o.all_cm, o.frames
            );
        }
    }
    println!("results -> {}", dir.display());
    if a.write_mcap {
        println!("predictions -> {}", dir.join("predictions").display());
    }
    Ok(())
}

pub fn view(a: ViewArgs) -> CmdResult {
    let opts = you2me_viewer::PlayerOptions {
        host: a.host,
        port: a.port,
        speed: a.speed,
        loops: a.loops,
    };
    let mut files = vec![a.file];
    files.extend(a.prediction);
    let player = you2me_viewer::play(&files, &opts)?;
    for topic in &player.shadowed {
        eprintln!("view: {topic} is played from the first file that has it");
    }
    println!(
        "view: serving {} on {} (Foxglove: Open connection -> Foxglove WebSocket)",
        files
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        player.address()
    );
    use std::io::Write;
    let _ = std::io::stdout().flush();
    player.run(&opts);
    Ok(())
}

pub fn report(a: ReportArgs) -> CmdResult {
    for d in &a.results {
        if !d.is_dir() {
            return Err(Failure::Run(anyhow!(
                "{}: no results folder; run `you2me-bench eval` first",
                d.display()
            )));
        }
    }
    let metrics = you2me_reports::load_results(&a.results)?;
    let extras = you2me_reports::load_extras(&a.results)?;
    let options = you2me_reports::ReportOptions {
        latex: a.latex,
        lead: None,
    };
    let path = you2me_reports::write_report_with(&metrics, &extras, &a.out, options)?;
    println!("report -> {}", path.display());
    if a.latex {
        println!(
            "latex  -> {}",
            a.out.join("latex").join("tables.tex").display()
        );
    }
    Ok(())
}

pub fn compare(a: CompareArgs) -> CmdResult {
    if a.bootstrap == 0 {
        return Err(Failure::Usage(
            "compare: --bootstrap must be at least 1".into(),
        ));
    }
    let c = you2me_reports::compare_runs(
        &a.a,
        &a.b,
        &you2me_reports::Control {
            a: a.control_a.clone(),
            b: a.control_b.clone(),
        },
        a.by_activity,
        a.bootstrap,
        a.seed,
    )?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&c).map_err(|e| Failure::Run(e.into()))?
        );
    } else {
        print!("{}", c.to_markdown());
    }
    Ok(())
}

/// One line per claim of an experiment, as tested.
pub fn print_claims(
    summary: &you2me_runner::experiment::ExperimentSummary,
    out: &mut dyn std::io::Write,
) {
    for c in &summary.claims {
        let verdict = match c.holds {
            Some(true) => "holds",
            Some(false) => "does not hold",
            None => "reported",
        };
        // a closed stdout or stderr is no reason to fail a finished run
        let _ = writeln!(
            out,
            "{}: {} - {} = {:+.2} cm [{:+.2}, {:+.2}], p = {:.3} ({} expected: {verdict})",
            c.name, c.a, c.b, c.diff_cm, c.ci95[0], c.ci95[1], c.p, c.expected
        );
    }
}

pub fn experiment(a: ExperimentArgs) -> CmdResult {
    if a.jobs == 0 {
        return Err(Failure::Usage("--jobs must be at least 1".into()));
    }
    let summary = you2me_runner::experiment::run_experiment(
        &a.file,
        &you2me_runner::experiment::ExperimentOptions {
            out: a.out.clone(),
            seed: a.seed,
            jobs: a.jobs,
            level_kinect: a.level_kinect,
        },
    )?;
    print_claims(&summary, &mut std::io::stdout());
    println!("report -> {}", a.out.join("report.md").display());
    println!("summary -> {}", a.out.join("summary.json").display());
    Ok(())
}
