//! The claims of an experiment, tested: each a comparison of two runs over their trainings and
//! the test sequences (`you2me_eval::runs_test`), or, with a control data set, the interaction
//! (`you2me_eval::interaction_test`). A claim holds when the difference has the expected sign
//! and p < [`ALPHA`].

use super::config::{Expected, Experiment};
use super::results_dir;
use crate::error::{fail, RunError};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// The significance level of every claim.
pub const ALPHA: f64 = 0.05;

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ExperimentSummary {
    pub experiment: String,
    pub seed: u64,
    pub protocol: String,
    pub trainings: usize,
    pub claims: Vec<ClaimResult>,
}

/// One claim as tested.
#[derive(Debug, Clone, Serialize)]
pub struct ClaimResult {
    pub name: String,
    pub a: String,
    pub b: String,
    pub capture: String,
    pub part: String,
    pub data: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub control: Option<String>,
    /// a - b in cm (for an interaction: the gap on `data` minus the gap on `control`).
    pub diff_cm: f64,
    pub ci95: [f64; 2],
    pub p: f64,
    pub expected: String,
    /// `null` for a pair reported without a claim (`expected = "none"`).
    pub holds: Option<bool>,
    /// Test sequences every training of both sides was scored on.
    pub sequences: usize,
}

fn dirs(exp: &Experiment, out: &Path, set: &str, run: &str) -> Vec<PathBuf> {
    (0..exp.trainings)
        .map(|k| results_dir(out, set, run, k))
        .collect()
}

pub(super) fn test_claims(
    exp: &Experiment,
    out: &Path,
    seed: u64,
) -> Result<ExperimentSummary, RunError> {
    let mut claims = Vec::new();
    for c in &exp.claims {
        let set = c.data.as_deref().unwrap_or(exp.main_data());
        let control = match &c.control {
            Some(ctl) => you2me_reports::Control {
                a: dirs(exp, out, ctl, &c.a),
                b: dirs(exp, out, ctl, &c.b),
            },
            None => you2me_reports::Control::default(),
        };
        let cmp = you2me_reports::compare_runs(
            &dirs(exp, out, set, &c.a),
            &dirs(exp, out, set, &c.b),
            &control,
            false,
            exp.bootstrap,
            seed,
        )?;
        let same = |g: &you2me_reports::Group| {
            g.capture == c.capture && g.part == c.part && g.activity.is_none()
        };
        let (diff, ci, p, sequences) = if c.control.is_some() {
            let Some(row) = cmp.interaction.iter().find(|r| same(&r.group)) else {
                fail!(
                    "claim {:?}: no {} {} interaction to test (did both data sets score {}?)",
                    c.name,
                    c.capture,
                    c.part,
                    c.capture
                );
            };
            let t = &row.test;
            (t.diff_cm, t.ci, t.p_value, t.sequences_main)
        } else {
            let Some(row) = cmp.rows.iter().find(|r| same(&r.group)) else {
                fail!(
                    "claim {:?}: no {} {} result to compare",
                    c.name,
                    c.capture,
                    c.part
                );
            };
            let t = &row.test;
            (t.diff_cm, t.ci, t.p_value, t.sequences)
        };
        let holds = match Expected::parse(&c.expected) {
            Some(Expected::Less) => Some(diff < 0.0 && p < ALPHA),
            Some(Expected::Greater) => Some(diff > 0.0 && p < ALPHA),
            _ => None,
        };
        claims.push(ClaimResult {
            name: c.name.clone(),
            a: c.a.clone(),
            b: c.b.clone(),
            capture: c.capture.clone(),
            part: c.part.clone(),
            data: set.to_string(),
            control: c.control.clone(),
            diff_cm: diff,
            ci95: [ci.lo, ci.hi],
            p,
            expected: c.expected.clone(),
            holds,
            sequences,
        });
    }
    Ok(ExperimentSummary {
        experiment: exp.name.clone(),
        seed,
        protocol: exp.protocol.clone(),
        trainings: exp.trainings,
        claims,
    })
}
