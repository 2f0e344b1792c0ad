//! Reports of you2me-bench: `report.md` with pipe tables and the SVG figures it links to.
//!
//! Input is what `eval` wrote, `RESULTS_DIR/<method>/metrics.json` ([`load_results`]), plus
//! optional per-frame material the CLI stores beside it as `<method>/extras.json`
//! ([`load_extras`]): error series, stick-figure snapshots and free-form notes.
//! [`write_report`] turns them into
//!
//! * a provenance section (tool version, data hash, split, protocol, bootstrap, model config);
//! * per protocol: Table 1 (every method), Table 2 (ablations), Table 3 (o_t sources), each
//!   cell `estimate [95 % interval]`, with the You2Me paper's numbers beside in columns
//!   labelled "paper (other data)"; the supplementary per-joint and per-activity tables; the
//!   paired bootstrap tests of `ours` against every other method;
//! * figures: per-joint and per-activity grouped bars, error over time with the interactee's
//!   visibility, and front / side stick figures of the wearer.
//!
//! [`compare_runs`] tests two methods trained several times each (`compare`).
//!
//! A number that is not in the input is printed as "–"; nothing is ever filled in. Output is
//! deterministic (every collection is sorted, no time stamps), so the same input gives
//! byte-identical files, and every file is written atomically, `report.md` last, so a report
//! that exists links only to figures that exist.
//!
//! It must never depend on a method crate or on ingest: it reads results folders only.

mod compare;
mod figures;
pub mod latex;
mod markdown;
mod nan;
pub mod paper;
mod style;

pub use compare::{
    compare_runs, load_method_metrics, Comparison, ComparisonRow, Control, Group, InteractionRow,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use you2me_core::{Capture, JointSet, MethodId, Pose};
pub use you2me_eval::Metrics;

/// The results folders a report is made of.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReportInput {
    /// Each holds `<method>/metrics.json`, optionally `<method>/extras.json`.
    pub results_dirs: Vec<PathBuf>,
}

/// One frame of the wearer drawn as stick figures: the truth and each method's prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    pub capture: Capture,
    pub sequence: String,
    /// 1-based frame number.
    pub frame: u32,
    pub joint_set: JointSet,
    /// Person-centric ground truth (axis 1 forward, axis 2 left, axis 3 up).
    #[serde(deserialize_with = "nan::pose")]
    pub truth: Pose,
    /// (method, person-centric prediction).
    #[serde(deserialize_with = "nan::named_poses")]
    pub predictions: Vec<(String, Pose)>,
    /// Why this frame was chosen, e.g. "best frame of ours".
    #[serde(default)]
    pub label: String,
}

/// Per-frame numbers of one sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeriesData {
    pub capture: Capture,
    pub sequence: String,
    /// (method, all-joint error in cm of frame 1, 2, ...).
    #[serde(deserialize_with = "nan::named_series")]
    pub per_method_error_cm: Vec<(String, Vec<f64>)>,
    /// Fraction of the interactee's 25 OpenPose keypoints detected, per frame.
    #[serde(default, deserialize_with = "nan::series")]
    pub interactee_visible: Vec<f64>,
}

/// Everything besides `metrics.json` that a report can show; `<method>/extras.json` is this,
/// serialised with `serde_json` (every field may be left out).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Extras {
    pub snapshots: Vec<Snapshot>,
    pub series: Vec<SeriesData>,
    /// Provenance lines and method parameters, printed as they are.
    pub notes: Vec<String>,
}

/// Why a report could not be read or written. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: invalid JSON: {source}")]
    Json {
        path: PathBuf,
        #[source]
        source: serde_json::Error,
    },
    #[error("{dir}: no <method>/metrics.json in this results folder (run `you2me-bench eval --out {dir}` first)")]
    NoResults { dir: PathBuf },
    #[error("{path}: drawing the figure failed: {message}")]
    Plot { path: PathBuf, message: String },
    #[error(transparent)]
    Write(#[from] you2me_core::CoreError),
    #[error("compare: {0}")]
    Compare(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The sub-folders of `dir`, sorted by name, so that every reader sees them in one order.
fn method_dirs(dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io_err(dir))? {
        let entry = entry.map_err(io_err(dir))?;
        let path = entry.path();
        if path.is_dir() {
            out.push(path);
        }
    }
    out.sort();
    Ok(out)
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReportError> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    serde_json::from_slice(&bytes).map_err(|source| ReportError::Json {
        path: path.to_path_buf(),
        source,
    })
}

/// Read every `<dir>/<method>/metrics.json` (and a `<dir>/metrics.json`, for a folder that is
/// itself one method's), folders in the order given, methods sorted by folder name.
///
/// A results folder without any metrics is an error, as is a file that does not parse; both
/// name the path. Other sub-folders (models, scratch) are ignored.
pub fn load_results(dirs: &[PathBuf]) -> Result<Vec<Metrics>, ReportError> {
    let mut all = Vec::new();
    for dir in dirs {
        let mut files = Vec::new();
        let direct = dir.join("metrics.json");
        if direct.is_file() {
            files.push(direct);
        }
        for sub in method_dirs(dir)? {
            let f = sub.join("metrics.json");
            if f.is_file() {
                files.push(f);
            }
        }
        if files.is_empty() {
            return Err(ReportError::NoResults { dir: dir.clone() });
        }
        for f in files {
            all.push(read_json::<Metrics>(&f)?);
        }
    }
    Ok(all)
}

/// Read and merge every `<dir>/<method>/extras.json`. Folders or files that do not exist
/// contribute nothing (extras are optional; [`load_results`] reports a missing folder); a
/// file that exists but does not parse is an error naming it.
pub fn load_extras(dirs: &[PathBuf]) -> Result<Extras, ReportError> {
    let mut merged = Extras::default();
    for dir in dirs {
        if !dir.is_dir() {
            continue;
        }
        let mut files = Vec::new();
        let direct = dir.join("extras.json");
        if direct.is_file() {
            files.push(direct);
        }
        for sub in method_dirs(dir)? {
            let f = sub.join("extras.json");
            if f.is_file() {
                files.push(f);
            }
        }
        for f in files {
            let e: Extras = read_json(&f)?;
            merged.snapshots.extend(e.snapshots);
            merged.series.extend(e.series);
            merged.notes.extend(e.notes);
        }
    }
    Ok(normalise_extras(&merged))
}

/// Rank of a method in every table and legend: the paper's Table 1 order first, then the
/// remaining names alphabetically.
pub(crate) fn method_rank(method: &str) -> (usize, String) {
    const ORDER: [MethodId; 9] = [
        MethodId::Stand,
        MethodId::Sit,
        MethodId::MotionGraph,
        MethodId::MotionGraph2,
        MethodId::DeconvNet,
        MethodId::Ours,
        MethodId::OursNoOt,
        MethodId::OursRegression,
        MethodId::External,
    ];
    (
        ORDER
            .iter()
            .position(|m| m.name() == method)
            .unwrap_or(ORDER.len()),
        method.to_string(),
    )
}

/// Merge extras that describe the same thing, and sort everything.
///
/// Each method's `extras.json` may carry its own copy of a snapshot or series with only its
/// own prediction, so snapshots of one (capture, sequence, frame) and series of one (capture,
/// sequence) are joined into one, keeping the first value of each method. Notes keep their
/// order (a method's notes belong together) but lose exact repeats.
pub(crate) fn normalise_extras(extras: &Extras) -> Extras {
    let mut snaps: BTreeMap<(Capture, String, u32), Snapshot> = BTreeMap::new();
    for s in &extras.snapshots {
        let key = (s.capture, s.sequence.clone(), s.frame);
        match snaps.get_mut(&key) {
            None => {
                snaps.insert(key, s.clone());
            }
            Some(have) => {
                for (m, p) in &s.predictions {
                    if !have.predictions.iter().any(|(n, _)| n == m) {
                        have.predictions.push((m.clone(), p.clone()));
                    }
                }
                if !s.label.is_empty() && !have.label.split("; ").any(|l| l == s.label) {
                    have.label = if have.label.is_empty() {
                        s.label.clone()
                    } else {
                        format!("{}; {}", have.label, s.label)
                    };
                }
            }
        }
    }
    let mut series: BTreeMap<(Capture, String), SeriesData> = BTreeMap::new();
    for s in &extras.series {
        let key = (s.capture, s.sequence.clone());
        match series.get_mut(&key) {
            None => {
                series.insert(key, s.clone());
            }
            Some(have) => {
                for (m, v) in &s.per_method_error_cm {
                    if !have.per_method_error_cm.iter().any(|(n, _)| n == m) {
                        have.per_method_error_cm.push((m.clone(), v.clone()));
                    }
                }
                if have.interactee_visible.is_empty() {
                    have.interactee_visible = s.interactee_visible.clone();
                }
            }
        }
    }
    let mut snapshots: Vec<Snapshot> = snaps.into_values().collect();
    for s in &mut snapshots {
        s.predictions.sort_by_key(|(m, _)| method_rank(m));
    }
    let mut series: Vec<SeriesData> = series.into_values().collect();
    for s in &mut series {
        s.per_method_error_cm.sort_by_key(|(m, _)| method_rank(m));
    }
    let mut notes: Vec<String> = Vec::new();
    for n in &extras.notes {
        if !notes.contains(n) {
            notes.push(n.clone());
        }
    }
    Extras {
        snapshots,
        series,
        notes,
    }
}

/// Everything `you2me-bench report` does: read the results and extras of `input` and write
/// the report into `out`. Returns the path of `report.md`.
pub fn report(input: &ReportInput, out: &Path) -> Result<PathBuf, ReportError> {
    let metrics = load_results(&input.results_dirs)?;
    let extras = load_extras(&input.results_dirs)?;
    write_report(&metrics, &extras, out)
}

/// What a report holds beside `report.md` and its figures.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReportOptions {
    /// Also write the tables as LaTeX: `latex/<table>.tex` fragments and `latex/tables.tex`,
    /// a document holding them all.
    pub latex: bool,
    /// Markdown placed after the report's opening paragraph, before the provenance (an
    /// experiment's claims).
    pub lead: Option<String>,
}

/// Write `out/report.md` and its figures; returns the path of `report.md`.
///
/// Figures are written first and `report.md` last, each atomically, so an interrupted run
/// leaves either the previous report or a complete new one.
pub fn write_report(
    metrics: &[Metrics],
    extras: &Extras,
    out: &Path,
) -> Result<PathBuf, ReportError> {
    write_report_with(metrics, extras, out, ReportOptions::default())
}

/// [`write_report`], with the extra outputs `options` ask for (written before `report.md`).
pub fn write_report_with(
    metrics: &[Metrics],
    extras: &Extras,
    out: &Path,
    options: ReportOptions,
) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(out).map_err(io_err(out))?;
    let extras = normalise_extras(extras);
    let (text, svgs, tables) = markdown::render(metrics, &extras, out, options.lead.as_deref())?;
    for svg in &svgs {
        you2me_core::atomic::write_bytes(&out.join(&svg.name), svg.content.as_bytes())?;
    }
    if options.latex {
        let dir = out.join("latex");
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        for t in &tables {
            let path = dir.join(format!("{}.tex", t.stem));
            you2me_core::atomic::write_bytes(&path, t.render().as_bytes())?;
        }
        let doc = latex::document(&tables);
        you2me_core::atomic::write_bytes(&dir.join("tables.tex"), doc.as_bytes())?;
    }
    let report = out.join("report.md");
    you2me_core::atomic::write_bytes(&report, text.as_bytes())?;
    Ok(report)
}
