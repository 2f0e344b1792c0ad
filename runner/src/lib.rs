//! Runs methods over sequences: what turns an ingested data folder and a method into a model
//! folder ([`train_method`]) and into scored results ([`evaluate_method`]: method x sequences ->
//! `metrics.json`, per-frame errors and the report's figure data).
//!
//! The registry ([`registry`]) is the one place that maps a [`MethodId`] to the crate that
//! trains and runs it; adding a method adds a line there. Splits ([`resolve_split`]) and the
//! clean protocol's inputs that need the whole data folder (shoulder widths, fallback poses)
//! are computed here too, so a library user scores a method without the CLI.
//!
//! It sits above every method crate, `eval` and `reports`, and below the CLI; nothing but the
//! CLI (and benches, tests) depends on it. It never parses command lines or prints results.

mod data;
mod error;
mod eval;
pub mod experiment;
mod figures;
mod folder;
mod inputs;
pub mod progress;
pub mod registry;
mod scoring;
mod train;
mod truth;

pub use data::{read_manifest, resolve_split};
pub use error::RunError;
pub use eval::{evaluate_method, results_name, EvalRequest, MethodResults, OT_SOURCES};
pub use folder::{ModelFolder, TIMING_FILE};
pub use train::{train_method, TrainSummary};
pub use you2me_baselines::ExternalPredictions;
pub use you2me_core::MethodId;
