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
    /// Run with `experiment --level-kinect` (absent otherwise).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub level_kinect: bool,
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
        level_kinect: false,
        claims,
    })
}

impl ExperimentSummary {
    /// The report's opening section: the experiment, its description and a table of its
    /// claims as tested.
    pub fn to_markdown(&self, description: Option<&str>) -> String {
        use std::fmt::Write;
        let mut t = String::new();
        let _ = writeln!(t, "## Experiment `{}`\n", self.experiment);
        if let Some(d) = description {
            let _ = writeln!(t, "{}\n", d.trim());
        }
        let _ = writeln!(
            t,
            "Seed {}, protocol `{}`, {} training(s) per run. Each claim is tested by the \
             two-level paired bootstrap over the test sequences and the trainings; it holds when \
             a - b has the expected sign with p < {ALPHA}. All numbers are in `summary.json`.\n",
            self.seed, self.protocol, self.trainings
        );
        if self.level_kinect {
            t.push_str(
                "Every Kinect stream levelled (`experiment --level-kinect`): its sensor's \
                 estimated roll turned out, so that the floor's normal is the capture's up.\n\n",
            );
        }
        if self.claims.is_empty() {
            t.push_str("The experiment states no claims.\n\n");
            return t;
        }
        t.push_str(
            "| claim | a | b | capture | part | a - b (cm) [95 %] | p | expected | holds |\n",
        );
        t.push_str("|---|---|---|---|---|---:|---:|---|---|\n");
        for c in &self.claims {
            let holds = match c.holds {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "(reported)",
            };
            let _ = writeln!(
                t,
                "| {} | `{}` | `{}` | {} | {} | {:+.2} [{:+.2}, {:+.2}] | {:.3} | {} | {} |",
                c.name.replace('|', "\\|"),
                c.a,
                c.b,
                c.capture,
                c.part,
                c.diff_cm,
                c.ci95[0],
                c.ci95[1],
                c.p,
                c.expected,
                holds
            );
        }
        t.push('\n');
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn claim(holds: Option<bool>) -> ClaimResult {
        ClaimResult {
            name: "ours beats stand | kinect".into(),
            a: "ours".into(),
            b: "stand".into(),
            capture: "kinect".into(),
            part: "all".into(),
            data: "main".into(),
            control: None,
            diff_cm: -1.234,
            ci95: [-2.0, -0.5],
            p: 0.004,
            expected: "a<b".into(),
            holds,
            sequences: 8,
        }
    }

    #[test]
    fn the_claims_table_shows_every_claim_and_its_verdict() {
        let s = ExperimentSummary {
            experiment: "demo".into(),
            seed: 7,
            protocol: "clean".into(),
            trainings: 1,
            level_kinect: false,
            claims: vec![claim(Some(true)), claim(Some(false)), claim(None)],
        };
        let md = s.to_markdown(Some("Next: the full tables."));
        assert!(md.starts_with("## Experiment `demo`\n\nNext: the full tables.\n"));
        assert!(
            md.contains("| -1.23 [-2.00, -0.50] | 0.004 | a<b | yes |"),
            "{md}"
        );
        assert!(md.contains("| **no** |"));
        assert!(md.contains("| (reported) |"));
        assert!(
            md.contains("ours beats stand \\| kinect"),
            "a | in a name is escaped"
        );
        assert_eq!(
            md.lines().filter(|l| l.starts_with("| ours beats")).count(),
            3
        );
    }
}
