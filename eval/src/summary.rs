//! From scored sequences to the metrics: frame-weighted group means, bootstrap intervals, per
//! joint, per activity, per sequence.

use super::*;

/// The metrics and the error table of sequences scored one by one with [`score_sequence`]
/// (in any order; each (capture, name) once, all with `opts.protocol`).
pub fn summarise(
    method: &str,
    mut scored: Vec<ScoredSequence>,
    opts: &EvalOptions,
) -> Result<Evaluation, EvalError> {
    if scored.is_empty() {
        return Err(EvalError::NoSequences);
    }
    scored.sort_by(|a, b| (a.capture, &a.sequence).cmp(&(b.capture, &b.sequence)));
    for w in scored.windows(2) {
        if (w[0].capture, &w[0].sequence) == (w[1].capture, &w[1].sequence) {
            return Err(EvalError::DuplicateGroundTruth {
                capture: w[1].capture.name().into(),
                sequence: w[1].sequence.clone(),
            });
        }
    }
    if let Some(s) = scored.iter().find(|s| s.protocol != opts.protocol) {
        return Err(EvalError::Degenerate {
            capture: s.capture.name().into(),
            sequence: s.sequence.clone(),
            why: format!(
                "scored with protocol {}, summarised as {}",
                s.protocol, opts.protocol
            ),
        });
    }
    let mut captures = BTreeMap::new();
    for capture in Capture::ALL {
        let members: Vec<&ScoredSequence> =
            scored.iter().filter(|s| s.capture == capture).collect();
        captures.insert(
            capture.name().to_string(),
            capture_metrics(capture, &members, opts),
        );
    }
    let table = FrameErrors {
        method: method.to_string(),
        protocol: opts.protocol,
        sequences: scored
            .into_iter()
            .map(|s| SequenceErrors {
                capture: s.capture,
                joints: s.capture.joint_set().len(),
                sequence: s.sequence,
                activity: s.activity,
                errors_cm: s.errors,
            })
            .collect(),
    };
    let metrics = Metrics {
        method: method.to_string(),
        protocol: opts.protocol.name().to_string(),
        captures,
        provenance: Provenance {
            tool_version: you2me_core::TOOL_VERSION.to_string(),
            data_hash: String::new(),
            split: opts.split_name.clone(),
            bootstrap_seed: opts.seed,
            bootstrap_resamples: opts.bootstrap_resamples,
            model: None,
            ot_source: None,
        },
    };
    Ok(Evaluation { metrics, table })
}

pub(crate) fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Predicted frames / scored frames (`None` when nothing was scored).
pub(crate) fn coverage(predicted: u64, frames: u64) -> Option<f64> {
    (frames > 0).then(|| predicted as f64 / frames as f64)
}

pub(crate) fn sequence_metrics(s: &SequenceScore) -> GroupMetrics {
    GroupMetrics {
        upper_cm: s.upper,
        lower_cm: s.lower,
        all_cm: s.all,
        frames: s.frames,
        coverage: coverage(s.predicted, s.frames),
        upper_ci: None,
        lower_ci: None,
        all_ci: None,
        mpjpe_cm: finite(s.mpjpe),
        pa_mpjpe_cm: finite(s.pa_mpjpe),
        accel_cm: finite(s.accel),
        excluded: s.excluded,
        mpjpe_ci: None,
        pa_mpjpe_ci: None,
        accel_ci: None,
        sequences: None,
    }
}

/// Frame-weighted group numbers with bootstrap intervals. `group` names the random stream.
pub(crate) fn group_metrics(
    capture: Capture,
    group: &str,
    members: &[&SequenceScore],
    opts: &EvalOptions,
) -> GroupMetrics {
    let clean = opts.protocol == Protocol::Clean;
    let values: Vec<[f64; 6]> = members.iter().map(|s| s.values()).collect();
    let weights: Vec<f64> = members.iter().map(|s| s.frames as f64).collect();
    let mean = |k: usize| {
        let v: Vec<f64> = values.iter().map(|r| r[k]).collect();
        stats::weighted_mean(&v, &weights, clean)
    };
    let seed = stats::group_seed(opts.seed, &format!("{}/{}/{group}", opts.protocol, capture));
    let ci = stats::bootstrap_means(&values, &weights, clean, opts.bootstrap_resamples, seed);
    let extra = |k: usize| if clean { finite(mean(k)) } else { None };
    let extra_ci = |k: usize| if clean { ci[k] } else { None };
    GroupMetrics {
        upper_cm: mean(0),
        lower_cm: mean(1),
        all_cm: mean(2),
        frames: members.iter().map(|s| s.frames).sum(),
        coverage: coverage(
            members.iter().map(|s| s.predicted).sum(),
            members.iter().map(|s| s.frames).sum(),
        ),
        upper_ci: ci[0],
        lower_ci: ci[1],
        all_ci: ci[2],
        mpjpe_cm: extra(3),
        pa_mpjpe_cm: extra(4),
        accel_cm: extra(5),
        excluded: members.iter().map(|s| s.excluded).sum(),
        mpjpe_ci: extra_ci(3),
        pa_mpjpe_ci: extra_ci(4),
        accel_ci: extra_ci(5),
        sequences: Some(members.len() as u64),
    }
}

pub(crate) fn capture_metrics(
    capture: Capture,
    members: &[&ScoredSequence],
    opts: &EvalOptions,
) -> CaptureMetrics {
    if members.is_empty() {
        return CaptureMetrics::default();
    }
    let clean = opts.protocol == Protocol::Clean;
    let all: Vec<&SequenceScore> = members.iter().map(|s| &s.score).collect();
    let mut per_activity = BTreeMap::new();
    for activity in Activity::ALL {
        let group: Vec<&SequenceScore> = members
            .iter()
            .filter(|s| s.activity == activity)
            .map(|s| &s.score)
            .collect();
        if !group.is_empty() {
            let name = format!("activity/{}", activity.key());
            per_activity.insert(
                activity.key().to_string(),
                group_metrics(capture, &name, &group, opts),
            );
        }
    }
    let names = capture.joint_set().names();
    let mut per_joint = BTreeMap::new();
    for (j, name) in names.iter().enumerate() {
        let v: Vec<f64> = all.iter().map(|s| s.per_joint[j]).collect();
        let w: Vec<f64> = all.iter().map(|s| s.per_joint_weight[j]).collect();
        let m = stats::weighted_mean(&v, &w, clean);
        // `clean` leaves out joints without any valid frame (and the origin joint).
        if !clean || m.is_finite() {
            per_joint.insert(name.to_string(), m);
        }
    }
    CaptureMetrics {
        overall: Some(group_metrics(capture, "overall", &all, opts)),
        per_activity,
        per_sequence: members
            .iter()
            .map(|s| (s.sequence.clone(), sequence_metrics(&s.score)))
            .collect(),
        per_joint,
        sequence_activity: members
            .iter()
            .map(|s| (s.sequence.clone(), s.activity.key().to_string()))
            .collect(),
    }
}
