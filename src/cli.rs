//! The command-line grammar (INTERFACE.md). Flags may be added; documented ones stay.

use clap::{Args, Parser, Subcommand};
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "you2me-bench",
    version,
    about = "Egocentric body-pose benchmark: ingest the You2Me release, train and score methods, write reports",
    after_help = "Examples:\n  you2me-bench demo\n  you2me-bench synth --out synth && you2me-bench ingest synth --out data\n  you2me-bench train --data data --method motiongraph\n  you2me-bench eval --data data --method motiongraph --protocol clean\n  you2me-bench report --results you2me-results --out you2me-report"
)]
pub struct Cli {
    /// Print debug detail (and full error chains).
    #[arg(long, short, global = true)]
    pub verbose: bool,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Write a synthetic two-person dataset in the release's exact layout.
    Synth(SynthArgs),
    /// Ingest a release tree (kinect/<seq>, cmu/<seq>) into one MCAP per sequence.
    Ingest(IngestArgs),
    /// Ingest one ROS 2 bag (.db3 or .mcap storage): video and body-tracker skeletons.
    IngestBag(IngestBagArgs),
    /// Summarise an ingested MCAP file.
    Inspect(InspectArgs),
    /// Train a method on the training sequences of a split.
    Train(TrainArgs),
    /// Score a method on the test sequences.
    Eval(EvalArgs),
    /// Turn results folders into report.md and SVG figures.
    Report(ReportArgs),
    /// Test two methods trained several times each (e.g. training seeds) on the same sequences.
    Compare(CompareArgs),
    /// Run synth -> ingest -> train -> eval -> report on the embedded default.
    Demo(DemoArgs),
    /// Run an experiment file (experiments/*.toml): data, runs, trainings, claims.
    Experiment(ExperimentArgs),
    /// Measure throughput of the pipeline's stages against floors measured in the same run.
    Bench(BenchArgs),
    /// Play MCAP files live to Foxglove over its WebSocket protocol, at the capture's rate.
    View(ViewArgs),
}

#[derive(Args, Debug)]
pub struct ViewArgs {
    /// An MCAP file: a sequence of a data folder, or a predictions file of `eval --write-mcap`.
    pub file: PathBuf,
    /// Predictions files of the same sequence, played with FILE (FILE's topics win a clash).
    #[arg(long, num_args = 1..)]
    pub prediction: Vec<PathBuf>,
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// 0 picks a free port.
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Playback rate relative to the capture's.
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Play the files this many times, then stop (default: until interrupted).
    #[arg(long)]
    pub loops: Option<u32>,
}

#[derive(Args, Debug)]
pub struct SynthArgs {
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Comma-separated: kinect, panoptic.
    #[arg(long, default_value = "kinect,panoptic")]
    pub captures: String,
    #[arg(long, default_value_t = 1)]
    pub sequences_per_activity: usize,
    #[arg(long, default_value_t = 360)]
    pub frames: usize,
    /// Strength of the wearer's response to the interactee (0 = independent people).
    #[arg(long, default_value_t = 1.0)]
    pub coupling: f64,
    /// Also write raw, unsynchronised recordings (MP4 + skeleton streams).
    #[arg(long)]
    pub unprocessed: bool,
    /// The simulated OpenPose sees through the wearer's own limbs. A control for the o_t
    /// ablation: hidden keypoints reveal the wearer's hands even at --coupling 0.
    #[arg(long)]
    pub no_self_occlusion: bool,
    /// Nobody sits: every sitting stretch of the posture schedules becomes standing, all else
    /// unchanged (a control for what sitting costs a method).
    #[arg(long)]
    pub no_sitting: bool,
    /// Homography files from the project's extractor run on the rendered frames (parallax,
    /// noise) or the exact rotation-only ones.
    #[arg(long, default_value = "extracted", value_parser = ["extracted", "exact"])]
    pub homography: String,
    /// Standard deviation of the log exposure gain, which drifts over seconds (0 = fixed).
    #[arg(long, default_value_t = you2me_synth::Imaging::default().exposure_sd)]
    pub exposure_sd: f64,
    /// Share of the frame interval the shutter is open: motion blur (0 = none).
    #[arg(long, default_value_t = you2me_synth::Imaging::default().shutter)]
    pub shutter: f64,
    /// Probability per frame that OpenPose exchanges the interactee's left and right.
    #[arg(long, default_value_t = you2me_synth::DetectorNoise::default().swap_rate)]
    pub swap_rate: f64,
    /// OpenPose's resolution floor: per-axis keypoint noise in pixels at any person size.
    #[arg(long, default_value_t = you2me_synth::DetectorNoise::default().pixel_sigma)]
    pub keypoint_pixel_sigma: f64,
    /// OpenPose's size-relative keypoint noise, in units of COCO's per-keypoint annotator
    /// spreads (0 = the floor only).
    #[arg(long, default_value_t = you2me_synth::DetectorNoise::default().body_sigma)]
    pub keypoint_body_sigma: f64,
    /// Standard deviation of the Kinect tracker's per-frame jitter of the wrists and hands,
    /// metres (the elbows half, the other joints a fifth).
    #[arg(long, default_value_t = you2me_synth::KinectNoise::default().jitter_m)]
    pub kinect_jitter: f64,
    /// Probability per Kinect frame that a wrist or hand is thrown off by 5-25 cm (the
    /// other joints half as often).
    #[arg(long, default_value_t = you2me_synth::KinectNoise::default().outlier_rate)]
    pub kinect_outlier_rate: f64,
    /// The Kinect sees through bodies: no inferred joints.
    #[arg(long)]
    pub no_kinect_inferred: bool,
    /// The Kinect tells a back from a front: no left/right exchange when facing away.
    #[arg(long)]
    pub no_kinect_facing_away: bool,
    /// Largest roll of a Kinect about its optical axis, degrees: each sensor is turned by
    /// half to all of it, either way, so the ground truth's up leans off the floor's normal
    /// (0 = level sensors; the default, 7-14 deg, gives the release's Kinect sessions' leans).
    #[arg(long, default_value_t = you2me_synth::KINECT_ROLL_DEFAULT_DEG)]
    pub kinect_roll: f64,
    /// Consecutive sequences of an activity per recording session, sharing the room, the
    /// clothes and the Kinects' roll (1 = each sequence its own session).
    #[arg(long, default_value_t = 1)]
    pub sequences_per_session: usize,
}

#[derive(Args, Debug)]
pub struct IngestArgs {
    /// Folder under which kinect/<seq>/synchronized and/or cmu/<seq>/synchronized exist.
    pub release_root: PathBuf,
    #[arg(long, default_value = "you2me-data")]
    pub out: PathBuf,
    /// JSON object: Panoptic sequence -> body id of the camera wearer.
    #[arg(long)]
    pub wearer_map: Option<PathBuf>,
    /// Parallel sequences (0 = all cores).
    #[arg(long, default_value_t = 0)]
    pub jobs: usize,
    /// Ingest the good sequences and list the failed ones.
    #[arg(long)]
    pub keep_going: bool,
    /// Process the K-th of N parts (1-based K), e.g. --shard 2/4.
    #[arg(long)]
    pub shard: Option<String>,
    /// Do not pass the JPEG frames into the MCAP files.
    #[arg(long)]
    pub no_images: bool,
    /// Compute the homography stacks from the frames (DIS flow + normalised DLT) instead of
    /// reading the shipped files.
    #[arg(long)]
    pub recompute_homography: bool,
    /// Ingest the raw, unsynchronised recordings (<seq>/unprocessed: one video plus the skeleton
    /// stream), aligning the clocks by the camera's rotation against the wearer's trunk rotation.
    #[arg(long)]
    pub raw: bool,
    /// With --raw: align by hand instead of estimating. SECONDS (skeleton time of video frame
    /// 0) or SECONDS@RATE for every sequence, SEQ=SECONDS[@RATE] for one; repeatable.
    #[arg(long, value_name = "[SEQ=]SECONDS[@RATE]")]
    pub offset: Vec<String>,
    /// Scene feature s_t: thumbnail (built in, 8x8 grey), gradients (built in, 4x4 cells of
    /// gradient orientations), npy:DIR (DIR/<seq>.npy, frames x D) or onnx:MODEL.onnx (an
    /// image model, 1x3xHxW RGB in [0,1]).
    #[arg(long, default_value = "thumbnail")]
    pub scene: String,
    /// Turn each Kinect skeleton stream so that its floor's normal, estimated from the body
    /// (a person leans as far left as right over a sequence), is the capture's up: the
    /// paper's person-centric frame has its third axis perpendicular to the ground, and a
    /// sensor that is not level puts its tilt into every released pose. Both protocols then
    /// score the levelled poses; each MCAP records the tilts removed.
    #[arg(long)]
    pub level_kinect: bool,
}

#[derive(Args, Debug)]
pub struct IngestBagArgs {
    /// The bag: its folder (metadata.yaml + storage), a .db3 file or a .mcap file.
    pub bag: PathBuf,
    /// Name of the sequence written (must hold an activity token, e.g. 1-convo1).
    #[arg(long)]
    pub sequence: String,
    /// sensor_msgs/msg/CompressedImage or sensor_msgs/msg/Image topic of the ego camera.
    #[arg(long)]
    pub video_topic: String,
    /// visualization_msgs/msg/MarkerArray (one namespace per person) or
    /// geometry_msgs/msg/PoseArray (the wearer) topic; 25 Kinect v2 joints in order.
    #[arg(long)]
    pub skeleton_topic: String,
    /// PoseArray topic of the interactee (MarkerArray bags use --interactee-ns).
    #[arg(long)]
    pub interactee_topic: Option<String>,
    /// MarkerArray namespace of the wearer (needed when there are several).
    #[arg(long)]
    pub wearer_ns: Option<String>,
    /// MarkerArray namespace of the interactee (default: the one other namespace).
    #[arg(long)]
    pub interactee_ns: Option<String>,
    /// Frame of the joint positions: kinect (x left, y up, z forward) or optical (x right, y down,
    /// z forward).
    #[arg(long, default_value = "kinect")]
    pub skeleton_frame: String,
    /// OpenPose output for the bag's images (<name>_{F:012}_keypoints.json, F = 0-based image).
    #[arg(long)]
    pub openpose: Option<PathBuf>,
    #[arg(long, default_value = "you2me-data")]
    pub out: PathBuf,
    /// Do not pass the images into the MCAP file.
    #[arg(long)]
    pub no_images: bool,
    /// Scene feature s_t: thumbnail, gradients, npy:DIR (DIR/<NAME>.npy, one row per image)
    /// or onnx:MODEL.onnx.
    #[arg(long, default_value = "thumbnail")]
    pub scene: String,
    /// Turn each skeleton stream so that its floor's normal, estimated from the body
    /// (a person leans as far left as right over a sequence), is the capture's up: the
    /// paper's person-centric frame has its third axis perpendicular to the ground, and a
    /// sensor that is not level puts its tilt into every released pose. Both protocols then
    /// score the levelled poses; each MCAP records the tilts removed.
    #[arg(long)]
    pub level_kinect: bool,
}

#[derive(Args, Debug)]
pub struct InspectArgs {
    pub file: PathBuf,
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(long, default_value = "you2me-data")]
    pub data: PathBuf,
    #[arg(long)]
    pub method: String,
    /// auto (the unofficial public split on the real release, else alternating), alternating,
    /// unofficial-age, all, or a TOML file.
    #[arg(long, default_value = "auto")]
    pub split: String,
    /// JSON file of method parameters.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Default: DATA/models/METHOD.
    #[arg(long)]
    pub out: Option<PathBuf>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[arg(long, default_value = "you2me-data")]
    pub data: PathBuf,
    #[arg(long)]
    pub method: String,
    /// Default: DATA/models/METHOD.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// For --method external: PRED_DIR/<capture>/<sequence>/r{N}.txt.
    #[arg(long)]
    pub predictions: Option<PathBuf>,
    /// For --method external: the coordinates of the predictions. capture: the capture's
    /// released convention (what the original sample.py writes); person-centric: the frame and
    /// units of the /wearer/pose_person_centric topic (the ground truth's own per frame).
    #[arg(long, default_value = "capture")]
    pub prediction_frame: String,
    #[arg(long, default_value = "you2me")]
    pub protocol: String,
    /// auto, alternating, unofficial-age, all, or a TOML file (as for train).
    #[arg(long, default_value = "auto")]
    pub split: String,
    /// Comma-separated sequence names (overrides the split's test set).
    #[arg(long)]
    pub sequences: Option<String>,
    #[arg(long, default_value = "you2me-results")]
    pub out: PathBuf,
    /// Source of the interactee pose o_t at test time (You2Me methods): openpose, gt3d, still,
    /// zero, random.
    #[arg(long, default_value = "openpose")]
    pub ot_source: String,
    /// Bootstrap resamples for the confidence intervals.
    #[arg(long, default_value_t = 2000)]
    pub bootstrap: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also write one predictions MCAP per sequence for Foxglove (OUT/METHOD/predictions/
    /// <capture>/<sequence>.mcap): truth and prediction skeletons, the frames, the per-frame errors.
    #[arg(long)]
    pub write_mcap: bool,
}

#[derive(Args, Debug)]
pub struct ReportArgs {
    /// One or more results folders.
    #[arg(long, num_args = 1.., default_value = "you2me-results")]
    pub results: Vec<PathBuf>,
    #[arg(long, default_value = "you2me-report")]
    pub out: PathBuf,
    /// Also write Tables 1-3 and the per-activity tables as booktabs LaTeX (`OUT/latex/`).
    #[arg(long)]
    pub latex: bool,
}

#[derive(Args, Debug)]
pub struct CompareArgs {
    /// Runs of the first method: `RESULTS_DIR/<method>` folders (or their metrics.json), one
    /// per training.
    #[arg(long, num_args = 1.., required = true)]
    pub a: Vec<PathBuf>,
    /// Runs of the second method, likewise.
    #[arg(long, num_args = 1.., required = true)]
    pub b: Vec<PathBuf>,
    /// Bootstrap resamples.
    #[arg(long, default_value_t = 2000)]
    pub bootstrap: u32,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Runs of the first method on a control data set (e.g. coupling 0): adds the test of
    /// whether the gap is larger than on the control.
    #[arg(long, num_args = 1..)]
    pub control_a: Vec<PathBuf>,
    /// Runs of the second method on the control data set.
    #[arg(long, num_args = 1..)]
    pub control_b: Vec<PathBuf>,
    /// Also compare within each activity.
    #[arg(long)]
    pub by_activity: bool,
    /// Print JSON instead of the markdown table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ExperimentArgs {
    /// The experiment file (TOML).
    pub file: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Replaces the file's seed: the data's and the trainings' seeds change together.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Trainings run at once.
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Ingest every synthetic data set of the file with `ingest --level-kinect` (each Kinect
    /// stream's sensor roll turned out); give it an --out of its own, as every data set,
    /// training and score differs.
    #[arg(long)]
    pub level_kinect: bool,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    #[arg(long, default_value = "you2me-demo")]
    pub out: PathBuf,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
}

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct BenchArgs {
    /// A single benchmark instead of the pipeline's.
    #[command(subcommand)]
    pub what: Option<BenchCommand>,
    /// Scratch folder (default: a temporary folder).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Frames per synthetic sequence.
    #[arg(long, default_value_t = 600)]
    pub frames: usize,
    /// Also measure the peak memory of ingest and eval (child processes) on Kinect sequences
    /// of these lengths, e.g. 1000,8000.
    #[arg(long, value_delimiter = ',')]
    pub memory: Vec<usize>,
    /// Interleaved runs of each stage and its floor (the median ratio is printed).
    #[arg(long, default_value_t = 5)]
    pub pairs: usize,
}

#[derive(Subcommand, Debug)]
pub enum BenchCommand {
    /// K-means (k-means++ seeds, Lloyd's iterations) on a float32/float64 .npy matrix, timed
    /// apart, against scikit-learn's KMeans(n_init=1, algorithm="lloyd") from the same seeds
    /// where Python has it, interleaved.
    Kmeans(KmeansBenchArgs),
}

#[derive(Args, Debug)]
pub struct KmeansBenchArgs {
    /// A rows x dim .npy matrix (float32 or float64).
    #[arg(long)]
    pub data: PathBuf,
    #[arg(long)]
    pub k: usize,
    #[arg(long, default_value_t = 300)]
    pub max_iter: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Interleaved runs of each side.
    #[arg(long, default_value_t = 5)]
    pub pairs: usize,
    /// Skip the scikit-learn side.
    #[arg(long)]
    pub no_sklearn: bool,
    #[arg(long)]
    pub json: bool,
}
