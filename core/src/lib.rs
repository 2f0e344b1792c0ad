//! Shared vocabulary of you2me-bench.
//!
//! Everything that more than one stage of the pipeline must agree on lives here and nowhere
//! else: the joint sets and their upper/lower split ([`skeleton`]), the paper's person-centric
//! frame ([`frame`]) and poses typed by their convention ([`pose`]), sequence names and activities ([`sequence`]), the MCAP layout that ingest
//! writes and every later stage reads ([`format`](mod@format)), the manifest ([`manifest`]), the
//! methods' names ([`method`]) and the crash-safe file writes ([`atomic`]). The crate knows
//! methods by name only, and no metric.
//!
//! It must never depend on another crate of the workspace: every one of them depends on it.

pub mod atomic;
pub mod bench;
pub mod error;
pub mod fingerprint;
pub mod format;
pub mod frame;
pub mod manifest;
pub mod method;
pub mod pose;
pub mod sequence;
pub mod skeleton;

pub use error::{CoreError, Result};
pub use method::{Family, MethodId};
pub use pose::{Joints, PersonCentricPose, ReleasedPose, UprightPose};
pub use sequence::{Activity, Capture};
pub use skeleton::{JointSet, Pose};

/// Version of the tool, recorded in every artifact it writes.
pub const TOOL_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Frame rate of the released, synchronised sequences (GoPro frames extracted at 30 fps).
pub const RELEASE_FPS: f64 = 30.0;
