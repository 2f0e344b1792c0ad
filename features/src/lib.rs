//! Features computed from raw pixels and raw recordings, for data that does not ship them.
//!
//! * [`homography`]: the release's camera-motion feature (paper: m_t). Frames are reduced to
//!   100x100 grey and mirrored left-right ([`grey100_from_jpeg`], [`grey100_from_bgr`]);
//!   dense flow (DIS, the default, or Farneback) between successive frames is sampled on the
//!   17x17 grid at 0-based pixels 9, 14, ..., 89 (MATLAB's 10..90), or (`Flow::SparseLk`)
//!   Lucas-Kanade tracks those points alone; a Hartley-normalised DLT gives the
//!   pairwise homography, divided by H11; frame t's 135-number stack holds the motions
//!   (t-15 -> t-14) ... (t-1 -> t), oldest first, each block column-major, identity before
//!   frame 1. This is the convention of `you2me-ingest` and of the synthetic generator
//!   (`H = M K100 R_rel K100^-1 M`, M the mirror x -> 99 - x).
//! * [`sync`]: the offset and rate between the ego video's clock and a skeleton stream's
//!   clock, from the camera's rotation rates against the trunk's (yaw, pitch, roll); [`raw`]
//!   reads the unsynchronised streams (Kinect CSV, Panoptic `hdPose3d` JSON).
//! * [`npy`]: scene features computed elsewhere, imported from a numpy `.npy` file.
//!
//! Every function returns a typed [`FeatureError`] naming the file and line or frame.
//!
//! It must never depend on a method, on eval or on reports: it computes inputs, from pixels
//! and streams alone.

pub mod dlt;
mod error;
pub mod homography;
pub mod npy;
pub mod raw;
pub mod sync;

pub use dlt::dlt_homography;

/// Turn off OpenCV's own thread pool (unless `OPENCV_THREADS` is set): the pipeline
/// parallelises over frames and sequences with rayon, and a second pool inside every call
/// oversubscribes small machines (`cargo bench -p you2me-features` shows it, with
/// `OPENCV_THREADS` unset and set). Call once at start-up, before any worker thread runs.
pub fn use_frame_parallelism() {
    let n = std::env::var("OPENCV_THREADS")
        .ok()
        .and_then(|v| v.parse::<i32>().ok())
        .unwrap_or(1);
    // a failure leaves OpenCV's default, which is only slower
    let _ = opencv::core::set_num_threads(n);
}
pub use error::FeatureError;
pub use homography::{
    grey100_from_bgr, grey100_from_jpeg, grid_points, pairs_from_video, pairwise_homography,
    stack_from_pairs, stacks_from_frames, stacks_from_jpegs, stacks_from_pairs, stacks_from_video,
    Fit, Flow, HomographyOptions, PairStream, VideoReader, PAIR_BATCH,
};
pub use npy::{scene_from_npy, NpyRows};
pub use raw::{
    integrated_trunk_rotation, kinect_trunk_frame, panoptic_trunk_frame, read_kinect_csv,
    read_panoptic_hdpose, torso_yaw_kinect, torso_yaw_panoptic, trunk_rotation_series_kinect,
    trunk_rotation_series_panoptic, KinectCsv, KinectSample, PanopticBody, PanopticFiles,
    PanopticFrame, TrunkIntegrator,
};
pub use sync::{estimate_offset, rotation_rate_of_stack, rotation_rates_from_stacks, SyncEstimate};
