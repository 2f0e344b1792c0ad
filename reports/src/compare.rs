//! `compare`: two methods, each trained several times, on the same test sequences
//! ([`you2me_eval::runs_test`]), as a pipe table and as JSON.
//!
//! The report's paired tests compare one trained model with another; when trainings of one
//! method differ by as much as the gap between methods (measured on the synthetic o_t
//! ablation: 1.3 cm between two training seeds of `ours`), only a test that resamples the
//! trainings as well says whether the methods differ.

use crate::{read_json, ReportError};
use serde::Serialize;
use std::path::{Path, PathBuf};
use you2me_eval::{interaction_test, runs_test, InteractionTest, Metrics, Part, RunsTest};

/// Which numbers a row compares: a capture, an activity (`None`: all of them), a body part.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Group {
    pub capture: String,
    pub activity: Option<String>,
    pub part: String,
}

impl Group {
    fn new(capture: &str, activity: Option<&str>, part: Part) -> Group {
        Group {
            capture: capture.to_string(),
            activity: activity.map(str::to_string),
            part: part.name().to_string(),
        }
    }

    /// The row's first three table cells.
    fn cells(&self) -> String {
        format!(
            "| {} | {} | {} |",
            self.capture,
            self.activity.as_deref().unwrap_or("all"),
            self.part
        )
    }
}

/// The last two table cells: the difference with its interval, and p.
fn estimate_cells(diff: f64, ci: &you2me_eval::Interval, p: f64) -> String {
    format!(" {diff:+.2} [{:+.2}, {:+.2}] | {p:.3} |\n", ci.lo, ci.hi)
}

/// One group of the runs test.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ComparisonRow {
    #[serde(flatten)]
    pub group: Group,
    /// Difference (a - b, cm), interval, p, sequences and each run's number.
    #[serde(flatten)]
    pub test: RunsTest,
}

/// One group of the interaction test.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InteractionRow {
    #[serde(flatten)]
    pub group: Group,
    #[serde(flatten)]
    pub test: InteractionTest,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub a: Vec<String>,
    pub b: Vec<String>,
    pub protocol: String,
    pub resamples: u32,
    pub seed: u64,
    pub rows: Vec<ComparisonRow>,
    /// With control runs: `(a - b)` minus `(control a - control b)`.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub interaction: Vec<InteractionRow>,
}

/// The control runs of [`compare_runs`]: the same two methods on a control data set.
#[derive(Debug, Clone, Default)]
pub struct Control {
    pub a: Vec<PathBuf>,
    pub b: Vec<PathBuf>,
}

/// Read one method's `metrics.json`: the file itself or a folder holding it.
pub fn load_method_metrics(path: &Path) -> Result<Metrics, ReportError> {
    let file = if path.is_dir() {
        path.join("metrics.json")
    } else {
        path.to_path_buf()
    };
    if !file.is_file() {
        return Err(ReportError::NoResults {
            dir: path.to_path_buf(),
        });
    }
    read_json(&file)
}

fn labels(paths: &[PathBuf], ms: &[Metrics]) -> Vec<String> {
    paths
        .iter()
        .zip(ms)
        .map(|(p, m)| format!("{} ({})", m.method, p.display()))
        .collect()
}

/// Compare the runs in `a` with those in `b` on every capture all of them scored, and with
/// `by_activity` on each activity of it as well; with `control` runs, also test whether the
/// gap is larger than on the control data ([`interaction_test`]).
pub fn compare_runs(
    a: &[PathBuf],
    b: &[PathBuf],
    control: &Control,
    by_activity: bool,
    resamples: u32,
    seed: u64,
) -> Result<Comparison, ReportError> {
    let load = |ps: &[PathBuf]| {
        ps.iter()
            .map(|p| load_method_metrics(p))
            .collect::<Result<Vec<_>, _>>()
    };
    let (ma, mb) = (load(a)?, load(b)?);
    let (ca, cb) = (load(&control.a)?, load(&control.b)?);
    if ca.is_empty() != cb.is_empty() {
        return Err(ReportError::Compare(
            "give control runs on both sides (--control-a and --control-b) or none".into(),
        ));
    }
    let all: Vec<(&PathBuf, &Metrics)> = a
        .iter()
        .zip(&ma)
        .chain(b.iter().zip(&mb))
        .chain(control.a.iter().zip(&ca))
        .chain(control.b.iter().zip(&cb))
        .collect();
    let Some((_, first)) = all.first() else {
        return Err(ReportError::Compare(
            "give at least one run on each side (--a, --b)".into(),
        ));
    };
    if let Some((p, m)) = all.iter().find(|(_, m)| m.protocol != first.protocol) {
        return Err(ReportError::Compare(format!(
            "{}: scored under protocol {:?}, the first run under {:?}; compare runs of one protocol",
            p.display(),
            m.protocol,
            first.protocol
        )));
    }
    let (ra, rb): (Vec<&Metrics>, Vec<&Metrics>) = (ma.iter().collect(), mb.iter().collect());
    let (rca, rcb): (Vec<&Metrics>, Vec<&Metrics>) = (ca.iter().collect(), cb.iter().collect());
    let mut rows = Vec::new();
    let mut interaction = Vec::new();
    for (capture, cm) in &first.captures {
        let mut groups: Vec<Option<&str>> = vec![None];
        if by_activity {
            let acts: std::collections::BTreeSet<&str> =
                cm.sequence_activity.values().map(String::as_str).collect();
            groups.extend(acts.into_iter().map(Some));
        }
        for (activity, part) in groups.iter().flat_map(|g| Part::ALL.map(|p| (*g, p))) {
            if let Some(t) = runs_test(&ra, &rb, capture, activity, part, resamples, seed) {
                rows.push(ComparisonRow {
                    group: Group::new(capture, activity, part),
                    test: t,
                });
            }
            if rca.is_empty() {
                continue;
            }
            if let Some(t) = interaction_test(
                (&ra, &rb),
                (&rca, &rcb),
                capture,
                activity,
                part,
                resamples,
                seed,
            ) {
                interaction.push(InteractionRow {
                    group: Group::new(capture, activity, part),
                    test: t,
                });
            }
        }
    }
    if rows.is_empty() {
        return Err(ReportError::Compare(format!(
            "no capture with test sequences shared by all {} runs (or --bootstrap 0)",
            all.len()
        )));
    }
    if !rca.is_empty() && interaction.is_empty() {
        return Err(ReportError::Compare(
            "no capture with test sequences shared by all control runs".into(),
        ));
    }
    Ok(Comparison {
        a: labels(a, &ma),
        b: labels(b, &mb),
        protocol: first.protocol.clone(),
        resamples,
        seed,
        rows,
        interaction,
    })
}

fn runs_cell(v: &[f64]) -> String {
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let list: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
    format!("{mean:.2} ({})", list.join(", "))
}

impl Comparison {
    /// A pipe table, one row per capture and part, with the legend under it.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "Protocol `{}`. A: {}. B: {}.\n\n| capture | activity | part | sequences | A, cm: mean (runs) | B, cm: mean (runs) | A - B, cm [95 %] | p |\n|---|---|---|---:|---|---|---|---:|\n",
            self.protocol,
            self.a.join("; "),
            self.b.join("; ")
        );
        for r in &self.rows {
            let t = &r.test;
            s.push_str(&format!(
                "{} {} | {} | {} |{}",
                r.group.cells(),
                t.sequences,
                runs_cell(&t.runs_a),
                runs_cell(&t.runs_b),
                estimate_cells(t.diff_cm, &t.ci, t.p_value)
            ));
        }
        s.push_str(&format!(
            "\nTwo-level paired bootstrap ({} resamples, seed {}): each resample draws the test sequences \
             (the same for every run) and, on each side, the runs with replacement. Negative: A is better.\n",
            self.resamples, self.seed
        ));
        if !self.interaction.is_empty() {
            s.push_str("\nInteraction: the gap A - B on this data minus the same gap on the control data.\n\n| capture | activity | part | sequences (control) | A - B, cm | control A - B, cm | difference, cm [95 %] | p |\n|---|---|---|---:|---:|---:|---|---:|\n");
            for r in &self.interaction {
                let t = &r.test;
                s.push_str(&format!(
                    "{} {} ({}) | {:+.2} | {:+.2} |{}",
                    r.group.cells(),
                    t.sequences_main,
                    t.sequences_control,
                    t.gap_main_cm,
                    t.gap_control_cm,
                    estimate_cells(t.diff_cm, &t.ci, t.p_value)
                ));
            }
            s.push_str("\nEach resample draws both data sets' sequences and every side's runs independently.\n");
        }
        s
    }
}
