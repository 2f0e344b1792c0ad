//! Training of one network: windows, batches, Adam, checkpoints.
//!
//! * Windows of W frames (see [`crate::features::windows`]) are shuffled each epoch with a
//!   ChaCha stream seeded from (seed, network, epoch), so an epoch's order does not depend on
//!   whether the run was resumed.
//! * Teacher forcing: the previous-frame input of frame t is the true cluster (or
//!   coordinates) of frame t-1, also at the first frame of a window that starts mid-sequence;
//!   at the first frame of a sequence it is the average training pose's. With `prev_noise`
//!   p > 0, each frame's previous-frame input is, with probability p, the label of a random
//!   valid frame of the same sequence instead (its own ChaCha stream per epoch). Without
//!   `pose_feedback` it is the average training pose's at every frame. With `own_feedback` it
//!   is the network's own output of frame t-1, decoded before each step (a window's first
//!   frame keeps its label).
//! * Frames whose ground truth is not finite, and the padding of windows shorter than the
//!   longest in the batch, are masked out of the loss.
//! * Adam (bias-corrected), learning rate `lr` for the first half of the epochs and `lr_late`
//!   after, optional global-norm gradient clipping. Adam is written here rather than taken
//!   from candle-nn because its moments must go into the checkpoint.
//! * After every epoch the parameters, the batch-norm statistics, the Adam moments and step,
//!   and the per-epoch learning rates and losses are written as one safetensors file (the
//!   counters in its metadata), atomically. A run with the same out dir and the same inputs
//!   and config (the epoch count aside) continues after the last completed epoch.

use crate::config::Config;
use crate::error::{ModelError, TensorCtx};
use crate::features::Inputs;
use crate::head::Targets;
use crate::infer::{Decoded, InferNet, Init};
use crate::net::{Batch, Head, Net, NetShape};
use crate::store::{read_tensors, write_tensors, Fnv};
use candle_core::{DType, Device, Tensor};
use rand::seq::SliceRandom;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use you2me_core::fingerprint::mix;
use you2me_core::Capture;
use you2me_nn::{Adam, AdamSettings};

const CKPT_FORMAT: &str = "you2me-model-checkpoint-1";

/// Per-frame targets and teacher-forced previous-frame inputs of one sequence.
pub enum Labels {
    /// Cluster ids (0 where the frame is not valid).
    Clusters { prev: Vec<u32>, target: Vec<u32> },
    /// frames x dim coordinates.
    Coords {
        prev: Vec<f32>,
        target: Vec<f32>,
        dim: usize,
    },
}

pub struct NetSeq<'a> {
    pub name: &'a str,
    pub inputs: &'a Inputs,
    pub labels: Labels,
    pub valid: &'a [bool],
}

/// Everything one network's training needs.
pub struct Job<'a> {
    pub method: &'a str,
    pub capture: Capture,
    pub net_name: String,
    pub shape: NetShape,
    pub cfg: &'a Config,
    pub seed: u64,
    pub seqs: Vec<NetSeq<'a>>,
    /// (sequence, start, length)
    pub windows: Vec<(usize, usize, usize)>,
    pub checkpoint: PathBuf,
}

/// What the model card records about one network's training.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Report {
    pub windows: usize,
    pub batches_per_epoch: usize,
    pub parameters: usize,
    pub epochs_resumed: usize,
    pub epochs_trained: usize,
    pub adam_steps: u64,
    pub lr_per_epoch: Vec<f64>,
    pub loss_per_epoch: Vec<f64>,
    /// Why an existing checkpoint was not resumed, if there was one.
    pub checkpoint_discarded: Option<String>,
    /// Wall-clock time; not written, so that a seed gives byte-identical model folders.
    #[serde(skip_serializing, default)]
    pub seconds_this_run: f64,
}

/// The previous-frame cluster inputs of a training sequence: teacher-forced (the last valid
/// frame's target, `init` before the first) or, without `feedback`
/// ([`crate::Config::pose_feedback`]), `init` at every frame.
pub fn prev_clusters(target: &[u32], valid: &[bool], init: u32, feedback: bool) -> Vec<u32> {
    let mut prev = Vec::with_capacity(target.len());
    let mut last = init;
    for (t, &v) in valid.iter().enumerate() {
        prev.push(last);
        if v && feedback {
            last = target[t];
        }
    }
    prev
}

/// [`prev_clusters`] for coordinates (`init.len()` numbers per frame).
pub fn prev_coords(target: &[f32], valid: &[bool], init: &[f32], feedback: bool) -> Vec<f32> {
    let dim = init.len();
    let mut prev = Vec::with_capacity(target.len());
    let mut last = init.to_vec();
    for (t, &v) in valid.iter().enumerate() {
        prev.extend_from_slice(&last);
        if v && feedback {
            last.copy_from_slice(&target[t * dim..(t + 1) * dim]);
        }
    }
    prev
}

fn fingerprint(job: &Job) -> u64 {
    let mut h = Fnv::default();
    h.str(CKPT_FORMAT);
    h.str(job.method);
    h.str(job.capture.name());
    h.str(&job.net_name);
    h.str(&job.cfg.resume_key().to_string());
    h.str(&serde_json::to_string(&job.shape).unwrap_or_default());
    h.u64(job.seed);
    for s in &job.seqs {
        h.str(s.name);
        h.f32s(&s.inputs.stat);
        h.f32s(&s.inputs.scene);
        h.bytes(&s.valid.iter().map(|&v| v as u8).collect::<Vec<_>>());
        match &s.labels {
            Labels::Clusters { prev, target } => {
                for v in prev.iter().chain(target) {
                    h.bytes(&v.to_le_bytes());
                }
            }
            Labels::Coords { prev, target, .. } => {
                h.f32s(prev);
                h.f32s(target);
            }
        }
    }
    for &(s, a, l) in &job.windows {
        h.u64(s as u64);
        h.u64(a as u64);
        h.u64(l as u64);
    }
    h.finish()
}

/// The optimiser's constants of a configuration.
fn adam_settings(cfg: &Config) -> AdamSettings {
    AdamSettings {
        beta1: cfg.adam_beta1,
        beta2: cfg.adam_beta2,
        eps: cfg.adam_eps,
        clip_grad_norm: cfg.clip_grad_norm,
    }
}

/// Assemble the windows `idx` into one batch. `rng` draws the frames whose previous-frame
/// input is replaced (see [`Config::prev_noise`]); it is only consulted when that is above 0.
fn build_batch(job: &Job, idx: &[usize], rng: &mut ChaCha8Rng) -> Result<Batch, ModelError> {
    let ctx = "building a batch";
    let b = idx.len();
    let t = idx.iter().map(|&w| job.windows[w].2).max().unwrap_or(0);
    let rows = t * b;
    let sd = job.shape.static_dim;
    let scd = job.shape.scene_dim;
    let noise = job.cfg.prev_noise;
    let mut stat = vec![0.0f32; rows * sd];
    let mut scene = vec![0.0f32; rows * scd];
    let mut mask = vec![0.0f32; rows];
    let (mut prev_c, mut tgt_c) = (Vec::new(), Vec::new());
    let (mut prev_x, mut tgt_x) = (Vec::new(), Vec::new());
    let dim = match job.shape.head {
        Head::Classify { .. } => {
            prev_c = vec![0u32; rows];
            tgt_c = vec![0u32; rows];
            0
        }
        Head::Regress { dim } => {
            prev_x = vec![0.0f32; rows * dim];
            tgt_x = vec![0.0f32; rows * dim];
            dim
        }
    };
    for (bi, &w) in idx.iter().enumerate() {
        let (si, start, len) = job.windows[w];
        let seq = &job.seqs[si];
        for tt in 0..t {
            // Windows shorter than the batch's longest repeat their last frame (masked), so
            // batch-norm statistics see real inputs only.
            let f = start + tt.min(len - 1);
            let r = tt * b + bi;
            stat[r * sd..(r + 1) * sd].copy_from_slice(&seq.inputs.stat[f * sd..(f + 1) * sd]);
            if scd > 0 {
                scene[r * scd..(r + 1) * scd]
                    .copy_from_slice(&seq.inputs.scene[f * scd..(f + 1) * scd]);
            }
            mask[r] = if tt < len && seq.valid[f] { 1.0 } else { 0.0 };
            // The frame whose label stands in for the previous one: the true previous frame
            // (teacher forcing), or with probability prev_noise a random frame of the sequence.
            // Frames without ground truth have no label to lend, so they leave teacher forcing on.
            let p = if noise > 0.0 && rng.random::<f64>() < noise {
                rng.random_range(0..seq.valid.len())
            } else {
                f
            };
            let from_target = p != f && seq.valid[p];
            let p = if from_target { p } else { f };
            match &seq.labels {
                Labels::Clusters { prev, target } => {
                    prev_c[r] = if from_target { target[p] } else { prev[f] };
                    tgt_c[r] = target[f];
                }
                Labels::Coords { prev, target, .. } => {
                    let src = if from_target { target } else { prev };
                    prev_x[r * dim..(r + 1) * dim].copy_from_slice(&src[p * dim..(p + 1) * dim]);
                    tgt_x[r * dim..(r + 1) * dim].copy_from_slice(&target[f * dim..(f + 1) * dim]);
                }
            }
        }
    }
    let dev = Device::Cpu;
    let count = mask.iter().map(|&m| m as f64).sum();
    let (prev, target) = match job.shape.head {
        Head::Classify { .. } => (
            Tensor::from_vec(prev_c, rows, &dev).ctx(ctx)?,
            Targets::Clusters(tgt_c),
        ),
        Head::Regress { .. } => (
            Tensor::from_vec(prev_x, (rows, dim), &dev).ctx(ctx)?,
            Targets::Coords(tgt_x),
        ),
    };
    Ok(Batch {
        t,
        b,
        stat: std::sync::Arc::new(stat),
        scene: if scd > 0 {
            Some(Tensor::from_vec(scene, (rows, scd), &dev).ctx(ctx)?)
        } else {
            None
        },
        prev,
        target,
        mask,
        count,
    })
}

/// Replace the previous-frame inputs of a batch built from the windows `idx` by the
/// network's own outputs ([`Config::own_feedback`]): each window is decoded from its first
/// frame's true previous label, and frame t > 0 gets the output of frame t - 1. Padding rows
/// keep their labels (they are masked, and come after the window's frames).
fn feed_own_outputs(
    net: &Net,
    job: &Job,
    idx: &[usize],
    batch: &mut Batch,
) -> Result<(), ModelError> {
    let ctx = "feeding back the network's outputs";
    let decoder = InferNet::with_precision(net, false)?;
    let decoded: Vec<(usize, Decoded)> = idx
        .par_iter()
        .map(|&w| {
            let (si, start, len) = job.windows[w];
            let seq = &job.seqs[si];
            let init = match &seq.labels {
                Labels::Clusters { prev, .. } => Init::Cluster(prev[start] as usize),
                Labels::Coords { prev, dim, .. } => {
                    Init::Coords(prev[start * dim..(start + 1) * dim].to_vec())
                }
            };
            let pre = decoder.precompute_range(seq.inputs, start, len)?;
            Ok((len, decoder.decode(&pre, len, &init, None).0))
        })
        .collect::<Result<_, ModelError>>()?;
    let b = batch.b;
    let dev = Device::Cpu;
    // row tt * b + bi is frame tt of window bi; frames 1..len take the outputs of 0..len-1
    batch.prev = match job.shape.head {
        Head::Classify { .. } => {
            let mut prev = batch.prev.to_vec1::<u32>().ctx(ctx)?;
            for (bi, (len, d)) in decoded.iter().enumerate() {
                if let Decoded::Clusters(ids) = d {
                    for tt in 1..*len {
                        prev[tt * b + bi] = ids[tt - 1];
                    }
                }
            }
            Tensor::from_vec(prev, batch.t * b, &dev).ctx(ctx)?
        }
        Head::Regress { dim } => {
            let mut prev = batch
                .prev
                .flatten_all()
                .ctx(ctx)?
                .to_vec1::<f32>()
                .ctx(ctx)?;
            for (bi, (len, d)) in decoded.iter().enumerate() {
                if let Decoded::Coords(v) = d {
                    for tt in 1..*len {
                        let r = tt * b + bi;
                        prev[r * dim..(r + 1) * dim].copy_from_slice(&v[(tt - 1) * dim..tt * dim]);
                    }
                }
            }
            Tensor::from_vec(prev, (batch.t * b, dim), &dev).ctx(ctx)?
        }
    };
    Ok(())
}

struct Resumed {
    net: Net,
    adam: Adam,
    lrs: Vec<f64>,
    losses: Vec<f64>,
}

/// Read a checkpoint if it belongs to this job; `Err(reason)` when it exists but cannot be used.
fn try_resume(job: &Job, fp: u64) -> Result<Option<Resumed>, String> {
    let path = &job.checkpoint;
    if !path.exists() {
        return Ok(None);
    }
    let (tensors, meta) = read_tensors(path).map_err(|e| e.to_string())?;
    if meta.get("format").map(String::as_str) != Some(CKPT_FORMAT) {
        return Err("it was written by another version".into());
    }
    if meta.get("fingerprint") != Some(&format!("{fp:016x}")) {
        return Err("it was trained on other data, seed or settings".into());
    }
    let lrs: Vec<f64> = meta
        .get("lr_per_epoch")
        .and_then(|s| serde_json::from_str(s).ok())
        .ok_or("no learning-rate history")?;
    let losses: Vec<f64> = meta
        .get("loss_per_epoch")
        .and_then(|s| serde_json::from_str(s).ok())
        .ok_or("no loss history")?;
    let step: u64 = meta
        .get("adam_step")
        .and_then(|s| s.parse().ok())
        .ok_or("no optimiser step")?;
    if lrs.len() != losses.len() {
        return Err("inconsistent history".into());
    }
    if lrs.len() > job.cfg.epochs {
        return Err(format!(
            "it has {} epochs, more than the {} asked for",
            lrs.len(),
            job.cfg.epochs
        ));
    }
    for (e, &lr) in lrs.iter().enumerate() {
        if lr.to_bits() != job.cfg.lr_at(e).to_bits() {
            return Err(format!(
                "epoch {} ran at learning rate {lr}, the schedule for {} epochs has {}",
                e + 1,
                job.cfg.epochs,
                job.cfg.lr_at(e)
            ));
        }
    }
    let net = Net::from_tensors(job.shape, job.cfg.bn_eps, &tensors, "param.", path)
        .map_err(|e| e.to_string())?;
    let vars = net.vars().map_err(|e| e.to_string())?;
    let mut adam = Adam::new(vars).map_err(|e| e.to_string())?;
    for (i, name) in net.names.iter().enumerate() {
        for (store, prefix) in [(&mut adam.m, "adam_m."), (&mut adam.v, "adam_v.")] {
            let key = format!("{prefix}{name}");
            let t = tensors
                .get(&key)
                .ok_or_else(|| format!("tensor {key} is missing"))?;
            if t.dims() != adam.shapes[i].as_slice() {
                return Err(format!("tensor {key} has the wrong shape"));
            }
            store[i] = t
                .flatten_all()
                .and_then(|t| t.to_vec1::<f32>())
                .map_err(|e| e.to_string())?;
        }
    }
    adam.step = step;
    Ok(Some(Resumed {
        net,
        adam,
        lrs,
        losses,
    }))
}

fn save_checkpoint(job: &Job, fp: u64, r: &Resumed) -> Result<(), ModelError> {
    let mut tensors = r.net.tensors("param.")?;
    for (i, name) in r.net.names.iter().enumerate() {
        let (m, v) = r.adam.moments(i)?;
        tensors.push((format!("adam_m.{name}"), m));
        tensors.push((format!("adam_v.{name}"), v));
    }
    let mut meta = HashMap::new();
    meta.insert("format".to_string(), CKPT_FORMAT.to_string());
    meta.insert("fingerprint".to_string(), format!("{fp:016x}"));
    meta.insert("epochs_done".to_string(), r.lrs.len().to_string());
    meta.insert("adam_step".to_string(), r.adam.step.to_string());
    meta.insert(
        "lr_per_epoch".to_string(),
        serde_json::to_string(&r.lrs).unwrap_or_default(),
    );
    meta.insert(
        "loss_per_epoch".to_string(),
        serde_json::to_string(&r.losses).unwrap_or_default(),
    );
    Ok(write_tensors(&job.checkpoint, &tensors, meta)?)
}

/// A network ready to train: restored from its checkpoint or freshly initialised.
pub struct Prepared {
    state: Resumed,
    fingerprint: u64,
    discarded: Option<String>,
}

impl Prepared {
    /// Epochs already done (restored from the checkpoint).
    pub fn epochs_done(&self) -> usize {
        self.state.lrs.len()
    }
}

/// Restore `job`'s network from its checkpoint when the checkpoint belongs to it, otherwise
/// initialise it from the seed.
pub fn prepare(job: &Job) -> Result<Prepared, ModelError> {
    if job.windows.is_empty() {
        return Err(ModelError::training(
            job.method,
            job.capture,
            "no training windows (every sequence is empty)",
        ));
    }
    let fp = fingerprint(job);
    Ok(match try_resume(job, fp) {
        Ok(Some(state)) => Prepared {
            state,
            fingerprint: fp,
            discarded: None,
        },
        other => {
            let discarded = other.err().map(|why| {
                format!(
                    "{}: not resumed, {why}; training from scratch",
                    job.checkpoint.display()
                )
            });
            let mut rng = ChaCha8Rng::seed_from_u64(mix(
                job.seed,
                &format!("init/{}/{}", job.capture.name(), job.net_name),
                0,
            ));
            let net = Net::init(job.shape, job.cfg.bn_eps, &mut rng)?;
            let adam = Adam::new(net.vars()?)?;
            Prepared {
                state: Resumed {
                    net,
                    adam,
                    lrs: Vec::new(),
                    losses: Vec::new(),
                },
                fingerprint: fp,
                discarded,
            }
        }
    })
}

/// Train a prepared network through the remaining epochs. After every epoch,
/// `progress(done, total, loss)` is called with `done` = the new value of `counter`, which
/// counts completed epochs over every network sharing it (the caller adds restored epochs
/// before any network starts, so the numbers do not depend on thread timing).
pub fn train_net(
    job: &Job,
    prepared: Prepared,
    counter: &AtomicUsize,
    total: usize,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(Net, Report), ModelError> {
    let start = Instant::now();
    let cfg = job.cfg;
    let Prepared {
        mut state,
        fingerprint: fp,
        discarded,
    } = prepared;
    let resumed = state.lrs.len();
    let batches = job.windows.len().div_ceil(cfg.batch);
    for epoch in resumed..cfg.epochs {
        let lr = cfg.lr_at(epoch);
        let mut order: Vec<usize> = (0..job.windows.len()).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(mix(
            job.seed,
            &format!("order/{}/{}", job.capture.name(), job.net_name),
            epoch as u64,
        ));
        order.shuffle(&mut rng);
        let (mut sum, mut frames) = (0.0f64, 0.0f64);
        // Its own stream, so that prev_noise = 0 leaves the window order (and every earlier
        // result) exactly as it was.
        let mut noise_rng = ChaCha8Rng::seed_from_u64(mix(
            job.seed,
            &format!("prev-noise/{}/{}", job.capture.name(), job.net_name),
            epoch as u64,
        ));
        for chunk in order.chunks(cfg.batch) {
            let mut batch = build_batch(job, chunk, &mut noise_rng)?;
            if cfg.own_feedback {
                feed_own_outputs(&state.net, job, chunk, &mut batch)?;
            }
            if batch.count == 0.0 {
                continue;
            }
            let count = batch.count;
            let (h, bn) = state.net.hidden(&batch, true)?;
            let loss = state.net.loss(&h, batch)?;
            let lv = loss
                .to_dtype(DType::F64)
                .ctx("loss")?
                .to_scalar::<f64>()
                .ctx("loss")?;
            if !lv.is_finite() {
                return Err(ModelError::training(
                    job.method,
                    job.capture,
                    format!(
                        "{}: the loss is not finite at epoch {} (training diverged); lower `lr`",
                        job.net_name,
                        epoch + 1
                    ),
                ));
            }
            let grads = loss.backward().ctx("backward pass")?;
            state.adam.step(&grads, lr, &adam_settings(cfg))?;
            if let Some(bn) = bn {
                state.net.update_bn(&bn, cfg.bn_momentum);
            }
            sum += lv * count;
            frames += count;
        }
        let mean = if frames > 0.0 { sum / frames } else { 0.0 };
        state.lrs.push(lr);
        state.losses.push(mean);
        save_checkpoint(job, fp, &state)?;
        let done = counter.fetch_add(1, Ordering::SeqCst) + 1;
        progress(done, total, mean);
    }
    let report = Report {
        windows: job.windows.len(),
        batches_per_epoch: batches,
        parameters: job.shape.parameter_count(),
        epochs_resumed: resumed,
        epochs_trained: cfg.epochs - resumed,
        adam_steps: state.adam.step,
        lr_per_epoch: state.lrs.clone(),
        loss_per_epoch: state.losses.clone(),
        checkpoint_discarded: discarded,
        seconds_this_run: start.elapsed().as_secs_f64(),
    };
    Ok((state.net, report))
}

/// Where a network's checkpoint lives.
pub fn checkpoint_path(dir: &Path, net: &str) -> PathBuf {
    dir.join(format!("{net}.ckpt.safetensors"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job_of<'a>(
        cfg: &'a Config,
        inputs: &'a Inputs,
        valid: &'a [bool],
        target: Vec<u32>,
    ) -> Job<'a> {
        let prev = prev_clusters(&target, valid, 0, true);
        Job {
            method: "ours",
            capture: Capture::Kinect,
            net_name: "upper".into(),
            shape: NetShape {
                static_dim: inputs.static_dim,
                scene_dim: 0,
                embed: 4,
                hidden: 4,
                head: Head::Classify { k: 40 },
            },
            cfg,
            seed: 3,
            seqs: vec![NetSeq {
                name: "s",
                inputs,
                labels: Labels::Clusters { prev, target },
                valid,
            }],
            windows: vec![(0, 0, 20), (0, 20, 20), (0, 40, 20)],
            checkpoint: PathBuf::from("unused"),
        }
    }

    /// Two input columns of uniform noise per frame, no scene.
    fn random_inputs(n: usize, rng: &mut ChaCha8Rng) -> Inputs {
        Inputs {
            frames: n,
            static_dim: 2,
            scene_dim: 0,
            stat: (0..n * 2).map(|_| rng.random_range(-2.0..2.0)).collect(),
            scene: Vec::new(),
        }
    }

    /// With own feedback, frame t > 0 of a window gets the network's decoded output of frame
    /// t - 1 (the window decoded on its own, from its first frame's label); the first frame
    /// and a short window's padding keep their labels.
    #[test]
    fn own_feedback_feeds_each_window_its_decoded_outputs() {
        let n = 60;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let inputs = random_inputs(n, &mut rng);
        let valid = vec![true; n];
        let target: Vec<u32> = (0..n as u32).map(|f| f % 40).collect();
        let cfg = Config {
            own_feedback: true,
            ..Config::small()
        };
        let mut job = job_of(&cfg, &inputs, &valid, target);
        job.windows = vec![(0, 0, 20), (0, 30, 12)];
        let net = Net::init(job.shape, cfg.bn_eps, &mut rng).unwrap();
        let idx = [0usize, 1];
        let mut batch = build_batch(&job, &idx, &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let labels = prev_of(&batch);
        feed_own_outputs(&net, &job, &idx, &mut batch).unwrap();
        let own = prev_of(&batch);
        let decoder = InferNet::with_precision(&net, false).unwrap();
        let mut replaced = 0;
        for (bi, &(_, start, len)) in job.windows.iter().enumerate() {
            let pre = decoder.precompute_range(&inputs, start, len).unwrap();
            let Labels::Clusters { prev, .. } = &job.seqs[0].labels else {
                unreachable!()
            };
            let init = Init::Cluster(prev[start] as usize);
            let (Decoded::Clusters(ids), _) = decoder.decode(&pre, len, &init, None) else {
                panic!("clusters")
            };
            assert_eq!(
                own[bi], labels[bi],
                "window {bi}: the first frame keeps its label"
            );
            for tt in 1..batch.t {
                let r = tt * 2 + bi;
                if tt < len {
                    assert_eq!(own[r], ids[tt - 1], "window {bi}, frame {tt}");
                    replaced += (own[r] != labels[r]) as usize;
                } else {
                    assert_eq!(own[r], labels[r], "window {bi}: padding row {tt}");
                }
            }
        }
        assert!(
            replaced > 20,
            "only {replaced} inputs differ from the labels"
        );
    }

    /// The same for a regression network: the fed-back input is the previous frame's
    /// predicted coordinates.
    #[test]
    fn own_feedback_feeds_a_regression_window_its_predicted_coordinates() {
        let (n, dim) = (30, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let inputs = random_inputs(n, &mut rng);
        let valid = vec![true; n];
        let target: Vec<f32> = (0..n * dim).map(|i| i as f32 / 100.0).collect();
        let cfg = Config {
            own_feedback: true,
            ..Config::small()
        };
        let mut job = job_of(&cfg, &inputs, &valid, vec![0; n]);
        job.shape.head = Head::Regress { dim };
        job.seqs[0].labels = Labels::Coords {
            prev: prev_coords(&target, &valid, &[0.0; 3], true),
            target,
            dim,
        };
        job.windows = vec![(0, 5, 10)];
        let net = Net::init(job.shape, cfg.bn_eps, &mut rng).unwrap();
        let mut batch = build_batch(&job, &[0], &mut ChaCha8Rng::seed_from_u64(1)).unwrap();
        let labels: Vec<f32> = batch.prev.flatten_all().unwrap().to_vec1().unwrap();
        feed_own_outputs(&net, &job, &[0], &mut batch).unwrap();
        let own: Vec<f32> = batch.prev.flatten_all().unwrap().to_vec1().unwrap();
        let decoder = InferNet::with_precision(&net, false).unwrap();
        let pre = decoder.precompute_range(&inputs, 5, 10).unwrap();
        let init = Init::Coords(labels[..dim].to_vec());
        let (Decoded::Coords(v), _) = decoder.decode(&pre, 10, &init, None) else {
            panic!("coordinates")
        };
        assert_eq!(own[..dim], labels[..dim], "the first frame keeps its label");
        assert_eq!(
            own[dim..],
            v[..9 * dim],
            "frame t gets the prediction of t - 1"
        );
        assert_ne!(own, labels);
    }

    fn prev_of(batch: &Batch) -> Vec<u32> {
        batch.prev.to_vec1::<u32>().unwrap()
    }

    /// prev_noise = 0 is exact teacher forcing; prev_noise = 1 replaces the previous-frame
    /// input of (almost) every frame with the label of a valid frame of the same sequence,
    /// leaves the targets alone, and is reproducible from the stream's seed.
    #[test]
    fn prev_noise_replaces_previous_frame_inputs_with_labels_of_the_sequence() {
        let n = 60;
        let inputs = Inputs {
            frames: n,
            static_dim: 2,
            scene_dim: 0,
            stat: vec![0.5; n * 2],
            scene: Vec::new(),
        };
        let valid: Vec<bool> = (0..n).map(|f| f % 7 != 3).collect();
        // labels 0..n (0 where not valid), so every label names its frame
        let target: Vec<u32> = (0..n)
            .map(|f| if valid[f] { f as u32 } else { 0 })
            .collect();
        let idx = [0usize, 1, 2];
        let clean_cfg = Config {
            prev_noise: 0.0,
            ..Config::small()
        };
        let clean = job_of(&clean_cfg, &inputs, &valid, target.clone());
        let forced =
            prev_of(&build_batch(&clean, &idx, &mut ChaCha8Rng::seed_from_u64(1)).unwrap());
        let Labels::Clusters { prev: want, .. } = &clean.seqs[0].labels else {
            unreachable!()
        };
        // rows are tt * b + bi with window bi starting at 20 bi
        for (r, &p) in forced.iter().enumerate() {
            assert_eq!(p, want[(r % 3) * 20 + r / 3], "row {r}");
        }
        let noisy_cfg = Config {
            prev_noise: 1.0,
            ..Config::small()
        };
        let noisy = job_of(&noisy_cfg, &inputs, &valid, target.clone());
        let a = build_batch(&noisy, &idx, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let b = build_batch(&noisy, &idx, &mut ChaCha8Rng::seed_from_u64(9)).unwrap();
        let (pa, pb) = (prev_of(&a), prev_of(&b));
        assert_eq!(pa, pb, "the same stream gives the same batch");
        let changed = pa.iter().zip(&forced).filter(|(x, y)| x != y).count();
        assert!(changed > n * 3 / 4, "only {changed} of {n} inputs replaced");
        for &p in &pa {
            assert!(
                valid[p as usize] || p == 0,
                "input {p} is the label of a frame without ground truth"
            );
        }
        let Targets::Clusters(t) = &a.target else {
            panic!("classification targets")
        };
        for (r, &v) in t.iter().enumerate() {
            assert_eq!(v, target[(r % 3) * 20 + r / 3], "target of row {r} changed");
        }
    }
}
