//! The `metrics.json` schema (INTERFACE.md), shared with the report writer.
//!
//! JSON has no NaN: `serde_json` writes a non-finite number as `null`. The bug-compatible
//! `you2me` protocol legitimately produces NaN (a NaN joint poisons its totals, as in the
//! original script), so every required number here also reads `null` back as NaN; without
//! that, a file this crate wrote could not be read again.

use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;

/// `null` (how serde_json writes NaN) reads back as NaN.
fn nullable_f64<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn nullable_f64_map<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
    let m = BTreeMap::<String, Option<f64>>::deserialize(d)?;
    Ok(m.into_iter()
        .map(|(k, v)| (k, v.unwrap_or(f64::NAN)))
        .collect())
}

/// A 95 % interval from the sequence-level bootstrap.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    #[serde(deserialize_with = "nullable_f64")]
    pub lo: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub hi: f64,
}

/// Upper / lower / all error of one group (a sequence, an activity, a capture), in cm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroupMetrics {
    #[serde(deserialize_with = "nullable_f64")]
    pub upper_cm: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub lower_cm: f64,
    #[serde(deserialize_with = "nullable_f64")]
    pub all_cm: f64,
    /// Frames scored (frame-weighting of groups uses this).
    pub frames: u64,
    /// Predicted frames / scored frames: the share of `frames` the method predicted (every
    /// joint a finite number). Under `clean` the rest were scored as the fallback pose; under
    /// `you2me` they poison the totals, as in the original script. Absent in older files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage: Option<f64>,
    /// Bootstrap 95 % intervals (absent for single sequences).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper_ci: Option<Interval>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_ci: Option<Interval>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub all_ci: Option<Interval>,
    /// `clean` protocol extras, in cm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpjpe_cm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pa_mpjpe_cm: Option<f64>,
    /// Acceleration error, cm / frame^2.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_cm: Option<f64>,
    /// Joint-frames left out as invalid (`clean`) or frames whose sum was NaN (`you2me`).
    #[serde(default)]
    pub excluded: u64,
    /// Bootstrap 95 % intervals of the `clean` extras (groups of two or more sequences).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpjpe_ci: Option<Interval>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pa_mpjpe_ci: Option<Interval>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_ci: Option<Interval>,
    /// Number of sequences in the group (absent for single sequences).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequences: Option<u64>,
}

/// Everything about one capture.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
// Empty parts are skipped so that a capture without sequences is written as `{}`
// (INTERFACE.md), and every part defaults so that `{}` reads back.
pub struct CaptureMetrics {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub overall: Option<GroupMetrics>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub per_activity: BTreeMap<String, GroupMetrics>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub per_sequence: BTreeMap<String, GroupMetrics>,
    /// Joint name -> error in cm.
    #[serde(
        default,
        skip_serializing_if = "BTreeMap::is_empty",
        deserialize_with = "nullable_f64_map"
    )]
    pub per_joint: BTreeMap<String, f64>,
    /// Sequence -> activity key, so readers can regroup.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub sequence_activity: BTreeMap<String, String>,
}

/// Provenance of a results folder.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Provenance {
    pub tool_version: String,
    /// Hash of the data's manifest (sequence names and MCAP hashes).
    pub data_hash: String,
    pub split: String,
    pub bootstrap_seed: u64,
    pub bootstrap_resamples: u32,
    /// The method's model folder and its config, when there is one.
    #[serde(default)]
    pub model: Option<serde_json::Value>,
    /// The o_t source used at test time (You2Me variants).
    #[serde(default)]
    pub ot_source: Option<String>,
}

/// `RESULTS_DIR/<method>/metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub method: String,
    /// `you2me` or `clean`.
    pub protocol: String,
    /// Capture name (`kinect`, `panoptic`) -> metrics; a capture without sequences is `{}`.
    pub captures: BTreeMap<String, CaptureMetrics>,
    #[serde(default)]
    pub provenance: Provenance,
}
