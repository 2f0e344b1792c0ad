//! Training one capture's network: the training frames, checkpoints to resume from, the epochs, and
//! the saved part.

use super::*;

/// One capture's training frames.
pub(crate) struct CaptureData {
    capture: Capture,
    frames: Vec<Vec<u8>>,
    /// Standardised targets, frames x dim.
    targets: Vec<f32>,
    mean: Vec<f32>,
    std: Vec<f32>,
    dim: usize,
    total_frames: usize,
}

pub(crate) fn gather(
    capture: Capture,
    seqs: &[&(SequenceData, Vec<Vec<u8>>)],
    cfg: &Config,
) -> Result<CaptureData, DeconvError> {
    let j = capture.joint_set().len();
    let dim = 3 * j;
    let mut frames = Vec::new();
    let mut raw: Vec<f32> = Vec::new();
    let mut total_frames = 0;
    for (seq, jpegs) in seqs {
        let name = &seq.meta.sequence;
        if jpegs.len() != seq.frames() {
            return Err(DeconvError::sequence(
                name,
                format!("{} frames but {} images", seq.frames(), jpegs.len()),
            ));
        }
        total_frames += seq.frames();
        let mut keep = Vec::new();
        for (i, pose) in seq.wearer_pc.iter().enumerate() {
            if pose.len() != j {
                return Err(DeconvError::frame(
                    name,
                    i + 1,
                    format!(
                        "person-centric pose has {} joints, {capture} has {j}",
                        pose.len()
                    ),
                ));
            }
            if pose.iter().all(|p| p.iter().all(|v| v.is_finite())) {
                keep.push(i);
                raw.extend(pose.iter().flat_map(|p| p.iter().map(|&v| v as f32)));
            }
        }
        let sel: Vec<Vec<u8>> = keep.iter().map(|&i| jpegs[i].clone()).collect();
        let decoded = image::decode_all(
            name,
            &sel,
            (seq.meta.image_width, seq.meta.image_height),
            cfg.input_size,
        )
        .map_err(|e| match e {
            DeconvError::Frame {
                sequence,
                frame,
                message,
            } => DeconvError::Frame {
                sequence,
                frame: keep[frame - 1] + 1,
                message,
            },
            other => other,
        })?;
        frames.extend(decoded);
    }
    let n = frames.len();
    if n == 0 {
        return Err(DeconvError::Training {
            capture,
            message: "no training frame has a finite person-centric pose".into(),
        });
    }
    let mut mean = vec![0f64; dim];
    for row in raw.chunks_exact(dim) {
        for (m, &v) in mean.iter_mut().zip(row) {
            *m += v as f64;
        }
    }
    mean.iter_mut().for_each(|m| *m /= n as f64);
    let mut var = vec![0f64; dim];
    for row in raw.chunks_exact(dim) {
        for k in 0..dim {
            var[k] += (row[k] as f64 - mean[k]).powi(2);
        }
    }
    let std: Vec<f32> = var
        .iter()
        .map(|v| {
            let s = (v / n as f64).sqrt();
            if s > 1e-6 {
                s as f32
            } else {
                1.0
            }
        })
        .collect();
    let mean: Vec<f32> = mean.iter().map(|&m| m as f32).collect();
    let targets: Vec<f32> = raw
        .chunks_exact(dim)
        .flat_map(|row| {
            (0..dim)
                .map(|k| (row[k] - mean[k]) / std[k])
                .collect::<Vec<_>>()
        })
        .collect();
    Ok(CaptureData {
        capture,
        frames,
        targets,
        mean,
        std,
        dim,
        total_frames,
    })
}

pub(crate) fn fingerprint(cfg: &Config, seed: u64, d: &CaptureData) -> u64 {
    let mut h = Fnv::default();
    h.str(CKPT_FORMAT);
    h.str(&cfg.resume_key().to_string());
    h.u64(seed);
    h.str(d.capture.name());
    h.u64(d.frames.len() as u64);
    for f in &d.frames {
        h.bytes(f);
    }
    h.f32s(&d.targets);
    h.finish()
}

pub(crate) struct State {
    net: Net,
    adam: Adam,
    losses: Vec<f64>,
    lrs: Vec<f64>,
}

pub(crate) fn save_checkpoint(path: &Path, fp: u64, s: &State) -> Result<(), DeconvError> {
    let mut tensors = s.net.tensors()?;
    for (i, n) in s.net.names.iter().enumerate() {
        let shape = s.adam.shapes[i].as_slice();
        tensors.push((
            format!("adam.m.{n}"),
            Tensor::from_slice(&s.adam.m[i], shape, &Device::Cpu).ctx("checkpoint")?,
        ));
        tensors.push((
            format!("adam.v.{n}"),
            Tensor::from_slice(&s.adam.v[i], shape, &Device::Cpu).ctx("checkpoint")?,
        ));
    }
    let meta = HashMap::from([
        ("format".to_string(), CKPT_FORMAT.to_string()),
        ("fingerprint".to_string(), fp.to_string()),
        ("adam_step".to_string(), s.adam.step.to_string()),
        (
            "losses".to_string(),
            serde_json::to_string(&s.losses).unwrap_or_default(),
        ),
        (
            "lrs".to_string(),
            serde_json::to_string(&s.lrs).unwrap_or_default(),
        ),
    ]);
    write_tensors(path, &tensors, meta)
}

/// Restore a checkpoint that belongs to this run; `Err(reason)` when one exists but cannot be used.
pub(crate) fn try_resume(
    path: &Path,
    fp: u64,
    cfg: &Config,
    dim: usize,
) -> Result<Option<State>, String> {
    if !path.exists() {
        return Ok(None);
    }
    let (mut t, meta) = read_tensors(path).map_err(|e| e.to_string())?;
    if meta.get("format").map(String::as_str) != Some(CKPT_FORMAT) {
        return Err("written by another version".into());
    }
    if meta.get("fingerprint") != Some(&fp.to_string()) {
        return Err("its inputs, config or seed differ".into());
    }
    let losses: Vec<f64> = meta
        .get("losses")
        .and_then(|s| serde_json::from_str(s).ok())
        .ok_or("no losses")?;
    let lrs: Vec<f64> = meta
        .get("lrs")
        .and_then(|s| serde_json::from_str(s).ok())
        .ok_or("no learning rates")?;
    let step: u64 = meta
        .get("adam_step")
        .and_then(|s| s.parse().ok())
        .ok_or("no Adam step")?;
    if losses.len() > cfg.epochs || losses.len() != lrs.len() {
        return Err(format!(
            "it has {} epochs, more than the {} asked for",
            losses.len(),
            cfg.epochs
        ));
    }
    let mut moments = Vec::new();
    let names: Vec<String> = t
        .keys()
        .filter_map(|k| k.strip_prefix("adam.m.").map(str::to_string))
        .collect();
    for n in &names {
        let m = t.remove(&format!("adam.m.{n}")).ok_or("missing moment")?;
        let v = t.remove(&format!("adam.v.{n}")).ok_or("missing moment")?;
        moments.push((n.clone(), m, v));
    }
    let net = Net::from_saved(cfg, dim, t, path).map_err(|e| e.to_string())?;
    let mut adam = Adam::new(net.var_list()).map_err(|e| e.to_string())?;
    let index: HashMap<&String, usize> =
        net.names.iter().enumerate().map(|(i, n)| (n, i)).collect();
    if moments.len() != net.names.len() {
        return Err("Adam moments do not match the parameters".into());
    }
    for (n, m, v) in moments {
        let i = *index.get(&n).ok_or("Adam moment of an unknown parameter")?;
        let flat = |x: Tensor| {
            x.flatten_all()
                .and_then(|x| x.to_vec1::<f32>())
                .map_err(|e| e.to_string())
        };
        adam.m[i] = flat(m)?;
        adam.v[i] = flat(v)?;
        if adam.m[i].len() != adam.params[i].len() || adam.v[i].len() != adam.params[i].len() {
            return Err(format!("Adam moment of {n} has the wrong size"));
        }
    }
    adam.step = step;
    Ok(Some(State {
        net,
        adam,
        losses,
        lrs,
    }))
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn train_capture(
    d: &CaptureData,
    cfg: &Config,
    seed: u64,
    out: &Path,
    done_before: usize,
    total: usize,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(Part, serde_json::Value), DeconvError> {
    let capture = d.capture;
    let fp = fingerprint(cfg, seed, d);
    let ckpt = checkpoint_path(out, capture);
    let (mut state, discarded) = match try_resume(&ckpt, fp, cfg, d.dim) {
        Ok(Some(s)) => (s, None),
        other => {
            let why = other.err().map(|w| {
                format!(
                    "{}: not resumed, {w}; training from scratch",
                    ckpt.display()
                )
            });
            let mut rng =
                ChaCha8Rng::seed_from_u64(mix(seed, &format!("init/{}", capture.name()), 0));
            let net = Net::init(cfg, d.dim, &mut rng)?;
            let adam = Adam::new(net.var_list()).map_err(optimiser_error)?;
            (
                State {
                    net,
                    adam,
                    losses: Vec::new(),
                    lrs: Vec::new(),
                },
                why,
            )
        }
    };
    let resumed = state.losses.len();
    let n = d.frames.len();
    for epoch in resumed..cfg.epochs {
        let lr = cfg.lr_at(epoch);
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(mix(
            seed,
            &format!("order/{}", capture.name()),
            epoch as u64,
        ));
        order.shuffle(&mut rng);
        let (mut sum, mut count) = (0.0f64, 0usize);
        for chunk in order.chunks(cfg.batch_size) {
            // BatchNorm needs more than one frame; a last batch of one joins nothing and is
            // skipped.
            if chunk.len() < 2 && n >= 2 {
                continue;
            }
            let refs: Vec<&[u8]> = chunk.iter().map(|&i| d.frames[i].as_slice()).collect();
            let x = image::batch(&refs, cfg.input_size)?;
            let y: Vec<f32> = chunk
                .iter()
                .flat_map(|&i| d.targets[i * d.dim..(i + 1) * d.dim].iter().copied())
                .collect();
            let y = Tensor::from_vec(y, (chunk.len(), d.dim), &Device::Cpu).ctx("targets")?;
            let (pred, stats) = state.net.forward(&x, true)?;
            let loss = pred
                .sub(&y)
                .ctx("loss")?
                .sqr()
                .ctx("loss")?
                .mean_all()
                .ctx("loss")?;
            let lv = loss
                .to_dtype(DType::F64)
                .ctx("loss")?
                .to_scalar::<f64>()
                .ctx("loss")?;
            if !lv.is_finite() {
                return Err(DeconvError::Training {
                    capture,
                    message: format!(
                        "the loss is not finite at epoch {} (training diverged); lower `lr`",
                        epoch + 1
                    ),
                });
            }
            let grads = loss.backward().ctx("backward pass")?;
            state
                .adam
                .step(&grads, lr, &ADAM)
                .map_err(optimiser_error)?;
            state.net.update_bn(&stats)?;
            sum += lv * chunk.len() as f64;
            count += chunk.len();
        }
        let mean = if count > 0 { sum / count as f64 } else { 0.0 };
        state.losses.push(mean);
        state.lrs.push(lr);
        save_checkpoint(&ckpt, fp, &state)?;
        progress(done_before + epoch + 1, total, mean);
    }
    let params = serde_json::json!({
        "frames": d.total_frames,
        "training_frames": n,
        "parameters": net::Layout::new(cfg, d.dim).parameter_count(),
        "output_size": cfg.output_size(),
        "epochs_resumed": resumed,
        "epochs_trained": cfg.epochs - resumed,
        "adam_steps": state.adam.step,
        "loss_per_epoch": state.losses,
        "lr_per_epoch": state.lrs,
        "checkpoint_discarded": discarded,
    });
    Ok((
        Part {
            net: state.net,
            mean: d.mean.clone(),
            std: d.std.clone(),
        },
        params,
    ))
}

pub(crate) fn save_part(path: &Path, capture: Capture, part: &Part) -> Result<(), DeconvError> {
    let mut tensors = part.net.tensors()?;
    let dim = part.net.dim;
    tensors.push((
        "target.mean".into(),
        Tensor::from_slice(&part.mean, dim, &Device::Cpu).ctx("saving")?,
    ));
    tensors.push((
        "target.std".into(),
        Tensor::from_slice(&part.std, dim, &Device::Cpu).ctx("saving")?,
    ));
    let meta = HashMap::from([
        ("format".to_string(), MODEL_FORMAT.to_string()),
        ("capture".to_string(), capture.name().to_string()),
        ("dim".to_string(), dim.to_string()),
        (
            "config".to_string(),
            serde_json::to_string(&part.net.cfg).unwrap_or_default(),
        ),
    ]);
    write_tensors(path, &tensors, meta)
}
