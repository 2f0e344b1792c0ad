//! Training a model folder: per capture, the vocabularies, the inputs and targets, the networks of
//! the variant, and the files of its part.

use super::*;

pub(crate) fn train_command_hint(method: &str) -> String {
    format!(
        "train one with `you2me-bench train --method {method} --config gt3d.json --out DIR` where gt3d.json holds \
         {{\"ot_input\": \"gt3d\"}} (plus any other settings), then evaluate that folder with --ot-source gt3d"
    )
}

/// Train `method` on `train` and write the model folder `out` (created if needed). Each
/// capture present in `train` gets its own networks. `config` is a JSON object (see
/// [`Config::from_json`]). `progress(epoch, total_epochs, loss)` is called after every epoch
/// of every network, counting epochs over all networks of all captures (epochs restored from
/// a checkpoint count as done; the upper and lower networks train concurrently, so their
/// calls interleave, from two threads). Training resumes from the checkpoints in `out` when
/// they match the data, seed and config (the epoch count may grow).
pub fn train(
    method: &str,
    train: &[SequenceData],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<ModelCard, ModelError> {
    train_model(method, train, config, seed, out, progress).map(|(_, card)| card)
}

/// [`train()`], also returning the trained model as it is in memory (it predicts exactly what
/// [`load`] of the folder predicts).
pub fn train_model(
    method: &str,
    train: &[SequenceData],
    config: Option<&serde_json::Value>,
    seed: u64,
    out: &Path,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(You2MeModel, ModelCard), ModelError> {
    let start = Instant::now();
    let _keep = heap::KeepLargeBuffers::new();
    let variant =
        Variant::of(method).ok_or_else(|| ModelError::UnknownMethod(method.to_string()))?;
    let cfg = Config::from_json(method, config)?;
    if train.is_empty() {
        return Err(ModelError::NoTrainingData {
            method: method.to_string(),
        });
    }
    let mut by_capture: BTreeMap<Capture, Vec<&SequenceData>> = BTreeMap::new();
    for seq in train {
        check_sequence(method, seq)?;
        by_capture.entry(seq.meta.capture).or_default().push(seq);
    }
    std::fs::create_dir_all(out).map_err(|e| ModelError::io(out, e))?;
    // Until the new card is written the folder is incomplete: never leave an old card beside
    // half-replaced parts.
    let card_path = out.join(MODEL_CARD_FILE);
    if card_path.exists() {
        std::fs::remove_file(&card_path).map_err(|e| ModelError::io(&card_path, e))?;
    }
    let nets_per_capture = match variant.output {
        Output::Split => 2,
        Output::Single | Output::Regression => 1,
    };
    let total = cfg.epochs * nets_per_capture * by_capture.len();
    let mut params = serde_json::Map::new();
    let mut parts = BTreeMap::new();
    let counter = AtomicUsize::new(0);
    for (&capture, seqs) in &by_capture {
        let dir = out.join(capture.name());
        std::fs::create_dir_all(&dir).map_err(|e| ModelError::io(&dir, e))?;
        you2me_core::atomic::sweep_temporaries(&dir);
        let (p, part) = train_capture(
            method, variant, &cfg, seed, capture, seqs, &dir, &counter, total, progress,
        )?;
        params.insert(capture.name().into(), p);
        parts.insert(capture, part);
    }
    // A part of a capture this model was not trained on (left by an earlier run) would be
    // misleading beside the new card.
    for capture in Capture::ALL {
        if !by_capture.contains_key(&capture) {
            let stale = out.join(capture.name()).join(PART_FILE);
            if stale.exists() {
                std::fs::remove_file(&stale).map_err(|e| ModelError::io(&stale, e))?;
            }
        }
    }
    let card = ModelCard {
        method: method.to_string(),
        tool_version: you2me_core::TOOL_VERSION.to_string(),
        config: serde_json::to_value(&cfg)
            .map_err(|e| ModelError::config(method, e.to_string()))?,
        train_sequences: train
            .iter()
            .map(|s| (s.meta.capture, s.meta.sequence.clone()))
            .collect(),
        parameters: serde_json::json!({
            "seed": seed,
            "variant": variant,
            "captures": params,
        }),
        training_seconds: start.elapsed().as_secs_f64(),
    };
    store::write_json(&card_path, &card)?;
    Ok((
        You2MeModel {
            name: method.to_string(),
            dir: out.to_path_buf(),
            card: card.clone(),
            parts,
        },
        card,
    ))
}

pub(crate) fn check_sequence(method: &str, seq: &SequenceData) -> Result<(), ModelError> {
    let j = seq.joint_set().len();
    let name = &seq.meta.sequence;
    if let Some(i) = seq.wearer_pc.iter().position(|p| p.len() != j) {
        return Err(ModelError::sequence(
            name,
            format!(
                "{method}: frame {}: person-centric pose has {} joints, {} has {j}",
                i + 1,
                seq.wearer_pc[i].len(),
                seq.meta.capture
            ),
        ));
    }
    let n = seq.frames();
    if seq.homography.len() != n || seq.keypoints.len() != n {
        return Err(ModelError::sequence(
            name,
            format!(
                "{n} poses but {} homography stacks and {} keypoint records",
                seq.homography.len(),
                seq.keypoints.len()
            ),
        ));
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn train_capture(
    method: &str,
    variant: Variant,
    cfg: &Config,
    seed: u64,
    capture: Capture,
    seqs: &[&SequenceData],
    dir: &Path,
    counter: &AtomicUsize,
    total: usize,
    progress: &(dyn Fn(usize, usize, f64) + Sync),
) -> Result<(serde_json::Value, Part), ModelError> {
    let set = capture.joint_set();
    let j = set.len();
    let mut notes = Vec::new();

    // Ground truth: a frame counts when every joint is finite and, where the capture has
    // confidences (Panoptic), none is negative (the release's mark of an invalid joint).
    let valid: Vec<Vec<bool>> = seqs
        .iter()
        .map(|s| {
            s.wearer_pc
                .iter()
                .enumerate()
                .map(|(t, p)| {
                    let conf_ok = s
                        .wearer_confidence
                        .as_ref()
                        .and_then(|c| c.get(t))
                        .is_none_or(|c| c.iter().all(|&v| v >= 0.0));
                    finite_pose(p, j) && conf_ok
                })
                .collect()
        })
        .collect();
    let poses: Vec<&you2me_core::PersonCentricPose> = seqs
        .iter()
        .zip(&valid)
        .flat_map(|(s, v)| {
            s.wearer_pc
                .iter()
                .zip(v)
                .filter(|(_, ok)| **ok)
                .map(|(p, _)| p)
        })
        .collect();
    let frames: usize = seqs.iter().map(|s| s.frames()).sum();
    if poses.is_empty() {
        return Err(ModelError::training(
            method,
            capture,
            format!(
                "none of the {frames} training frames has a pose with every joint finite and valid"
            ),
        ));
    }
    let mut mean_pose: Pose = vec![[0.0; 3]; j];
    for p in &poses {
        for (m, q) in mean_pose.iter_mut().zip(p.iter()) {
            for c in 0..3 {
                m[c] += q[c];
            }
        }
    }
    for m in mean_pose.iter_mut() {
        for v in m.iter_mut() {
            *v /= poses.len() as f64;
        }
    }

    // o_t (the lifted input from the keypoints its lifter was fitted on, read once)
    let (lifter, lifted_rows) = if variant.use_ot && cfg.ot_input == OtInput::OpenposeLifted {
        let needs = "`ot_input: openpose_lifted` fits its lifter on every training sequence's interactee 3D ground truth";
        let mut pairs = Vec::new();
        for s in seqs {
            let gt = gt3d_rows(s)
                .map_err(|e| ModelError::training(method, capture, format!("{e}; {needs}")))?;
            pairs.push((features::openpose_rows(s)?, gt));
        }
        let lifter = lift::Lifter::fit(
            pairs
                .iter()
                .flat_map(|(r, g)| r.iter().zip(g).map(|(a, b)| (a.as_slice(), b.as_slice()))),
            3 * j,
        )
        .map_err(|e| ModelError::training(method, capture, format!("openpose_lifted: {e}")))?;
        notes.push(format!(
            "o_t lifter fitted on {} training frames: RMS error {:.4} per coordinate (person-centric units), {:.1} % of the variance explained",
            lifter.frames,
            lifter.train_mse.sqrt(),
            100.0 * (1.0 - lifter.train_mse / lifter.target_var.max(f64::MIN_POSITIVE))
        ));
        let rows: Vec<Vec<Vec<f64>>> = pairs
            .iter()
            .map(|(raw, _)| raw.iter().map(|r| lifter.apply(r)).collect())
            .collect();
        (Some(lifter), Some(rows))
    } else {
        (None, None)
    };
    let ot_rows: Vec<Vec<Vec<f64>>> = if let Some(rows) = lifted_rows {
        rows
    } else if variant.use_ot {
        let mut rows = Vec::new();
        for s in seqs {
            rows.push(native_rows(cfg.ot_input, lifter.as_ref(), s).map_err(
                |e| match cfg.ot_input {
                    OtInput::Gt3d => ModelError::training(
                        method,
                        capture,
                        format!("{e}; `ot_input: gt3d` needs every training sequence to have it"),
                    ),
                    OtInput::Openpose
                    | OtInput::OpenposeCentred
                    | OtInput::OpenposeArticulation
                    | OtInput::OpenposeLifted => e,
                },
            )?);
        }
        rows
    } else {
        Vec::new()
    };
    let ot_dim = if !variant.use_ot {
        0
    } else {
        match cfg.ot_input {
            OtInput::Openpose => OPENPOSE_DIM,
            OtInput::OpenposeCentred => features::CENTRED_DIM,
            OtInput::OpenposeArticulation => OPENPOSE_DIM,
            OtInput::Gt3d | OtInput::OpenposeLifted => 3 * j,
        }
    };

    // s_t
    let mut scene_dim = 0;
    let mut scene_extractor = None;
    if variant.use_xt {
        let with: Vec<&&SequenceData> = seqs.iter().filter(|s| s.scene.is_some()).collect();
        if with.is_empty() {
            notes.push("x_t dropped: no training sequence has a scene feature".to_string());
        } else if with.len() < seqs.len() {
            let missing = seqs
                .iter()
                .find(|s| s.scene.is_none())
                .map(|s| s.meta.sequence.clone())
                .unwrap_or_default();
            return Err(ModelError::training(
                method,
                capture,
                format!("sequence {missing} has no scene feature while others do; re-ingest it with the same scene extractor"),
            ));
        } else {
            let first = with[0];
            scene_extractor = first.meta.scene_extractor.clone();
            scene_dim = first
                .scene
                .as_ref()
                .and_then(|s| s.first())
                .map(|r| r.len())
                .unwrap_or(0);
            if scene_dim == 0 {
                return Err(ModelError::training(
                    method,
                    capture,
                    format!("sequence {}: empty scene feature", first.meta.sequence),
                ));
            }
            for s in seqs {
                if s.meta.scene_extractor != scene_extractor {
                    return Err(ModelError::training(
                        method,
                        capture,
                        format!(
                            "sequence {} has scene features from {:?}, sequence {} from {:?}",
                            s.meta.sequence,
                            s.meta.scene_extractor,
                            first.meta.sequence,
                            scene_extractor
                        ),
                    ));
                }
            }
        }
    }

    // Normalisation, fitted on the training frames.
    let m_norm = Standardiser::fit(
        seqs.iter()
            .flat_map(|s| s.homography.iter().map(|h| h.as_slice())),
        M_DIM,
    );
    let o_norm = variant.use_ot.then(|| {
        Standardiser::fit(
            ot_rows.iter().flat_map(|r| r.iter().map(|x| x.as_slice())),
            ot_dim,
        )
    });
    let s_norm = if scene_dim > 0 {
        let rows: Vec<Vec<f64>> = seqs
            .iter()
            .flat_map(|s| {
                s.scene
                    .iter()
                    .flatten()
                    .map(|r| r.iter().map(|&v| v as f64).collect())
            })
            .collect();
        Some(Standardiser::fit(
            rows.iter().map(|r| r.as_slice()),
            scene_dim,
        ))
    } else {
        None
    };
    let still_ot = if variant.use_ot {
        features::still_ot(cfg.ot_input, seqs, &ot_rows, ot_dim)?
    } else {
        Vec::new()
    };
    let spec = InputSpec {
        use_ot: variant.use_ot,
        ot_input: cfg.ot_input,
        ot_dim,
        scene_dim,
        scene_extractor,
        m_norm,
        o_norm,
        s_norm,
        still_ot,
        lifter,
        ot_frame: cfg
            .ot_input
            .is_3d()
            .then(|| features::OT_FRAME_INTERACTEE.to_string()),
    };
    let inputs: Vec<Inputs> = seqs
        .iter()
        .enumerate()
        .map(|(i, s)| {
            assemble(
                &spec,
                s,
                if variant.use_ot {
                    Some(ot_rows[i].as_slice())
                } else {
                    None
                },
            )
        })
        .collect::<Result<_, _>>()?;

    // Quantisation.
    let mut codebooks = Vec::new();
    let mut frame_labels: Vec<Vec<u32>> = Vec::new(); // per codebook, over `poses`
    let all_joints: Vec<usize> = (0..j).collect();
    let books: Vec<(&str, &[usize], usize)> = match variant.output {
        Output::Split => vec![
            ("upper", set.upper(), cfg.k_upper),
            ("lower", set.lower(), cfg.k_lower),
        ],
        Output::Single => vec![("full", all_joints.as_slice(), cfg.k_single)],
        Output::Regression => Vec::new(),
    };
    for (name, joints, k) in books {
        let kseed = store_mix(seed, &format!("kmeans/{}/{name}", capture.name()));
        let (cb, labels) =
            Codebook::fit(name, joints, &poses, &mean_pose, k, cfg.kmeans_iters, kseed)?;
        codebooks.push(cb);
        frame_labels.push(labels);
    }
    let vocab = (!codebooks.is_empty()).then(|| Vocabulary {
        format: PART_FORMAT,
        capture,
        joint_set: set,
        joined_error_cm: joined_error_cm(&codebooks, &poses, &frame_labels),
        codebooks: codebooks.clone(),
    });

    // Per-sequence labels: scatter the per-valid-frame labels back to frames.
    let per_seq_labels = |labels: &[u32]| -> Vec<Vec<u32>> {
        let mut out = Vec::new();
        let mut k = 0;
        for v in &valid {
            let mut l = vec![0u32; v.len()];
            for (t, ok) in v.iter().enumerate() {
                if *ok {
                    l[t] = labels[k];
                    k += 1;
                }
            }
            out.push(l);
        }
        out
    };

    let windows: Vec<(usize, usize, usize)> = seqs
        .iter()
        .enumerate()
        .flat_map(|(i, s)| {
            features::windows(s.frames(), cfg.window, cfg.window_step)
                .into_iter()
                .map(move |(a, l)| (i, a, l))
        })
        .collect();
    let static_dim = spec.static_dim();
    let mut net_metas = Vec::new();
    let mut reports = serde_json::Map::new();
    let mut trained: Vec<(String, Net)> = Vec::new();
    let mut jobs_out = Vec::new();
    match variant.output {
        Output::Split | Output::Single => {
            for (ci, cb) in codebooks.iter().enumerate() {
                let labels = per_seq_labels(&frame_labels[ci]);
                let shape = NetShape {
                    static_dim,
                    scene_dim,
                    embed: cfg.embed,
                    hidden: cfg.hidden,
                    head: Head::Classify { k: cb.k() },
                };
                let net_seqs = seqs
                    .iter()
                    .enumerate()
                    .map(|(i, s)| train::NetSeq {
                        name: &s.meta.sequence,
                        inputs: &inputs[i],
                        labels: train::Labels::Clusters {
                            prev: train::prev_clusters(
                                &labels[i],
                                &valid[i],
                                cb.init as u32,
                                cfg.pose_feedback,
                            ),
                            target: labels[i].clone(),
                        },
                        valid: &valid[i],
                    })
                    .collect();
                jobs_out.push((cb.name.clone(), shape, Some(ci), None, net_seqs));
            }
        }
        Output::Regression => {
            let dim = 3 * j;
            let init = flat32(&mean_pose);
            let shape = NetShape {
                static_dim,
                scene_dim,
                embed: cfg.embed,
                hidden: cfg.hidden,
                head: Head::Regress { dim },
            };
            let net_seqs = seqs
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let target: Vec<f32> = s
                        .wearer_pc
                        .iter()
                        .zip(&valid[i])
                        .flat_map(|(p, ok)| if *ok { flat32(p) } else { vec![0.0; dim] })
                        .collect();
                    train::NetSeq {
                        name: &s.meta.sequence,
                        inputs: &inputs[i],
                        labels: train::Labels::Coords {
                            prev: train::prev_coords(&target, &valid[i], &init, cfg.pose_feedback),
                            target,
                            dim,
                        },
                        valid: &valid[i],
                    }
                })
                .collect();
            jobs_out.push(("full".to_string(), shape, None, Some(init), net_seqs));
        }
    }
    let jobs: Vec<(train::Job, Option<usize>, Option<Vec<f32>>)> = jobs_out
        .into_iter()
        .map(|(name, shape, codebook, init_coords, net_seqs)| {
            let checkpoint = train::checkpoint_path(dir, &name);
            (
                train::Job {
                    method,
                    capture,
                    net_name: name,
                    shape,
                    cfg,
                    seed,
                    seqs: net_seqs,
                    windows: windows.clone(),
                    checkpoint,
                },
                codebook,
                init_coords,
            )
        })
        .collect();
    // The upper and lower networks are independent: at small sizes train them side by side,
    // one per core. At large sizes candle's own threads (matrix products, and the pool that
    // runs its large elementwise ops) already use both cores, and two networks would fight
    // over that pool.
    let concurrent = cfg.window * cfg.batch * 4 * cfg.hidden <= CONCURRENT_MAX_ELEMENTS;
    let mut prepared = Vec::new();
    for (job, _, _) in &jobs {
        let p = train::prepare(job)?;
        counter.fetch_add(p.epochs_done(), std::sync::atomic::Ordering::SeqCst);
        prepared.push(p);
    }
    let mut prepared = prepared.into_iter();
    let results: Vec<Result<(Net, train::Report), ModelError>> =
        match (jobs.as_slice(), prepared.next(), prepared.next()) {
            ([a, b], Some(pa), Some(pb)) if concurrent => {
                let (ra, rb) = rayon::join(
                    || train::train_net(&a.0, pa, counter, total, progress),
                    || train::train_net(&b.0, pb, counter, total, progress),
                );
                vec![ra, rb]
            }
            (js, pa, pb) => js
                .iter()
                .zip(pa.into_iter().chain(pb))
                .map(|(j, p)| train::train_net(&j.0, p, counter, total, progress))
                .collect(),
        };
    for ((job, codebook, init_coords), r) in jobs.iter().zip(results) {
        let (net, report) = r?;
        let name = job.net_name.clone();
        reports.insert(
            name.clone(),
            serde_json::to_value(&report).unwrap_or(serde_json::Value::Null),
        );
        net_metas.push(NetMeta {
            name: name.clone(),
            shape: job.shape,
            bn_eps: cfg.bn_eps,
            file: format!("{name}.safetensors"),
            codebook: *codebook,
            init_coords: init_coords.clone(),
            pose_feedback: cfg.pose_feedback,
            expected_pose: cfg.expected_pose,
        });
        trained.push((name, net));
    }

    // Save: networks and vocabulary first, part.json last within the capture.
    for ((_, net), meta) in trained.iter().zip(&net_metas) {
        let mut m = HashMap::new();
        m.insert("format".to_string(), NET_FORMAT.to_string());
        m.insert("net".to_string(), meta.name.clone());
        store::write_tensors(&dir.join(&meta.file), &net.tensors("")?, m)?;
    }
    if let Some(v) = &vocab {
        store::write_json(&dir.join(VOCAB_FILE), v)?;
    }
    let part = PartMeta {
        format: PART_FORMAT,
        method: method.to_string(),
        capture,
        joint_set: set,
        variant,
        inputs: spec,
        nets: net_metas,
        mean_pose,
        notes: notes.clone(),
    };
    store::write_json(&dir.join(PART_FILE), &part)?;

    let quant = vocab.as_ref().map(|v| {
        serde_json::json!({
            "codebooks": v.codebooks.iter().map(|c| serde_json::json!({
                "name": c.name, "joints": c.joints.len(), "init_cluster": c.init, "error": c.error,
            })).collect::<Vec<_>>(),
            "mean_distance_to_nearest_cluster_cm": v.codebooks.iter().map(|c| (c.name.clone(), c.error.mean_joint_cm)).collect::<BTreeMap<_, _>>(),
            "joined_quantised_to_continuous_cm": v.joined_error_cm,
        })
    });
    let parameter_count: usize = part.nets.iter().map(|n| n.shape.parameter_count()).sum();
    let params = serde_json::json!({
        "sequences": seqs.len(),
        "frames": frames,
        "valid_frames": poses.len(),
        "windows": windows.len(),
        "inputs": {
            "m_t": M_DIM,
            "o_t": part.inputs.ot_dim,
            "o_t_input": if variant.use_ot { serde_json::to_value(cfg.ot_input).unwrap_or_default() } else { serde_json::Value::Null },
            "s_t": part.inputs.scene_dim,
            "scene_extractor": part.inputs.scene_extractor,
        },
        "quantisation": quant,
        "networks": reports,
        "parameter_count": parameter_count,
        "notes": notes,
    });
    let nets = trained
        .iter()
        .map(|(_, net)| {
            InferNet::new(net).map(|n| {
                n.with_pose_feedback(cfg.pose_feedback)
                    .with_expected_pose(cfg.expected_pose)
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok((
        params,
        Part {
            meta: part,
            vocab,
            nets,
        },
    ))
}

pub(crate) fn store_mix(seed: u64, tag: &str) -> u64 {
    let mut h = store::Fnv::default();
    h.u64(seed);
    h.str(tag);
    h.finish()
}
