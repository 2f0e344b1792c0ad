//! Loading a model folder, and predicting whole sequences with it.

use super::*;

/// Load a model folder written by [`train()`].
pub fn load(dir: &Path) -> Result<You2MeModel, ModelError> {
    let card_path = dir.join(MODEL_CARD_FILE);
    let card: ModelCard = store::read_json(&card_path)?;
    let variant = Variant::of(&card.method).ok_or_else(|| {
        ModelError::artifact(
            &card_path,
            format!(
                "method {:?} is not a You2Me method ({})",
                card.method,
                METHODS.join(", ")
            ),
        )
    })?;
    let mut captures: Vec<Capture> = card.train_sequences.iter().map(|(c, _)| *c).collect();
    captures.sort();
    captures.dedup();
    if captures.is_empty() {
        return Err(ModelError::artifact(
            &card_path,
            "the card lists no training sequences",
        ));
    }
    let mut parts = BTreeMap::new();
    for capture in captures {
        let cdir = dir.join(capture.name());
        let part_path = cdir.join(PART_FILE);
        let meta: PartMeta = store::read_json(&part_path)?;
        if meta.format != PART_FORMAT
            || meta.method != card.method
            || meta.capture != capture
            || meta.joint_set != capture.joint_set()
            || meta.variant != variant
        {
            return Err(ModelError::artifact(
                &part_path,
                format!(
                    "holds a {} {} part (format {}), expected {} {capture} (format {PART_FORMAT})",
                    meta.method, meta.capture, meta.format, card.method
                ),
            ));
        }
        let j = capture.joint_set().len();
        if meta.mean_pose.len() != j || meta.inputs.m_norm.dim() != M_DIM {
            return Err(ModelError::artifact(&part_path, "inconsistent sizes"));
        }
        if meta.inputs.use_ot
            && meta.inputs.ot_input.is_3d()
            && meta.inputs.ot_frame.as_deref() != Some(features::OT_FRAME_INTERACTEE)
        {
            return Err(ModelError::artifact(
                &part_path,
                "its 3D o_t was expressed in the wearer's ground-truth frame by an older version (a leak of the \
                 wearer's heading); retrain it",
            ));
        }
        let vocab: Option<Vocabulary> = match variant.output {
            Output::Regression => None,
            _ => {
                let vp = cdir.join(VOCAB_FILE);
                let v: Vocabulary = store::read_json(&vp)?;
                for cb in &v.codebooks {
                    if cb.joints.iter().any(|&x| x >= j)
                        || cb.centroids.iter().any(|c| c.len() != 3 * cb.joints.len())
                        || cb.centroids.is_empty()
                    {
                        return Err(ModelError::artifact(
                            &vp,
                            format!(
                                "codebook {} does not fit the {} joints",
                                cb.name,
                                capture.joint_set().len()
                            ),
                        ));
                    }
                }
                Some(v)
            }
        };
        let mut nets = Vec::new();
        for nm in &meta.nets {
            let path = cdir.join(&nm.file);
            let (tensors, m) = store::read_tensors(&path)?;
            if m.get("format").map(String::as_str) != Some(NET_FORMAT) {
                return Err(ModelError::artifact(
                    &path,
                    "not a network file of this version",
                ));
            }
            if nm.shape.static_dim != meta.inputs.static_dim()
                || nm.shape.scene_dim != meta.inputs.scene_dim
            {
                return Err(ModelError::artifact(
                    &part_path,
                    format!("network {} does not match the inputs", nm.name),
                ));
            }
            match (nm.shape.head, nm.codebook, &vocab) {
                (Head::Classify { k }, Some(ci), Some(v))
                    if v.codebooks.get(ci).map(|c| c.k()) == Some(k) => {}
                (Head::Regress { dim }, None, None)
                    if dim == 3 * j && nm.init_coords.as_ref().map(|c| c.len()) == Some(dim) => {}
                _ => {
                    return Err(ModelError::artifact(
                        &part_path,
                        format!("network {} does not match the vocabulary", nm.name),
                    ))
                }
            }
            let net = Net::from_tensors(nm.shape, nm.bn_eps, &tensors, "", &path)?;
            nets.push(
                InferNet::new(&net)?
                    .with_pose_feedback(nm.pose_feedback)
                    .with_expected_pose(nm.expected_pose),
            );
        }
        let expected = match variant.output {
            Output::Split => 2,
            _ => 1,
        };
        if nets.len() != expected {
            return Err(ModelError::artifact(
                &part_path,
                format!("{} networks, expected {expected}", nets.len()),
            ));
        }
        parts.insert(capture, Part { meta, vocab, nets });
    }
    Ok(You2MeModel {
        name: card.method.clone(),
        dir: dir.to_path_buf(),
        card,
        parts,
    })
}

impl You2MeModel {
    pub fn card(&self) -> &ModelCard {
        &self.card
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The o_t input the part of `capture` was trained on (`None` without o_t or part).
    pub fn ot_input(&self, capture: Capture) -> Option<OtInput> {
        self.parts
            .get(&capture)
            .filter(|p| p.meta.inputs.use_ot)
            .map(|p| p.meta.inputs.ot_input)
    }

    /// The o_t rows of `other` in this model's representation, for a `Random` source (the
    /// lifted input goes through the model's own lifter).
    pub fn random_ot_rows(
        &self,
        capture: Capture,
        other: &SequenceData,
    ) -> Result<Vec<Vec<f64>>, ModelError> {
        match self.parts.get(&capture).filter(|p| p.meta.inputs.use_ot) {
            Some(p) => native_rows(p.meta.inputs.ot_input, p.meta.inputs.lifter.as_ref(), other),
            None => native_rows(OtInput::Openpose, None, other),
        }
    }

    /// The vocabulary of a capture's part (classification variants).
    pub fn vocabulary(&self, capture: Capture) -> Option<&Vocabulary> {
        self.parts.get(&capture).and_then(|p| p.vocab.as_ref())
    }

    /// The source [`Method::predict`] uses: the model's own training input (OpenPose unless
    /// it was trained on GT 3D, which cannot take OpenPose keypoints).
    pub fn default_source(&self, capture: Capture) -> OtSource {
        match self.ot_input(capture) {
            Some(OtInput::Gt3d) => OtSource::GroundTruth3d,
            _ => OtSource::OpenPose,
        }
    }

    /// Predict the wearer's person-centric pose of every frame, with o_t from `ot`. Models
    /// without o_t (`ours-no-ot`, `ours-no-both`) ignore `ot`.
    pub fn predict_with(
        &self,
        seq: &SequenceData,
        ot: &OtSource,
    ) -> Result<Vec<PersonCentricPose>, ModelError> {
        self.stepper_with(seq.meta.capture, ot.clone())?.step(seq)
    }

    /// Predict a sequence of `capture` block by block ([`ModelStepper::step`]), with o_t from `ot`.
    pub fn stepper_with(
        &self,
        capture: Capture,
        ot: OtSource,
    ) -> Result<ModelStepper<'_>, ModelError> {
        let part = self
            .parts
            .get(&capture)
            .ok_or_else(|| ModelError::MissingCapture {
                dir: self.dir.clone(),
                capture,
            })?;
        let states = part
            .nets
            .iter()
            .zip(&part.meta.nets)
            .map(|(net, nm)| {
                let init = match (&nm.init_coords, nm.codebook, &part.vocab) {
                    (Some(c), _, _) => Init::Coords(c.clone()),
                    (None, Some(ci), Some(v)) => Init::Cluster(v.codebooks[ci].init),
                    _ => Init::Cluster(0),
                };
                net.start(&init)
            })
            .collect();
        Ok(ModelStepper {
            model: self,
            part,
            ot,
            states,
        })
    }

    pub(crate) fn ot_rows(
        &self,
        part: &Part,
        seq: &SequenceData,
        ot: &OtSource,
    ) -> Result<Vec<Vec<f64>>, ModelError> {
        let spec = &part.meta.inputs;
        let n = seq.frames();
        match ot {
            OtSource::OpenPose => {
                if spec.ot_input == OtInput::Gt3d {
                    return Err(ModelError::ot(
                        ot.name(),
                        format!(
                            "the model in {} was trained on the interactee's 3D ground truth (ot_input gt3d) and cannot take \
                             OpenPose keypoints; predict with the gt3d source, or use a model trained on OpenPose o_t",
                            self.dir.display()
                        ),
                    ));
                }
                if spec.ot_input == OtInput::OpenposeLifted
                    && !spec
                        .lifter
                        .as_ref()
                        .is_some_and(|l| l.is_consistent() && l.outputs == spec.ot_dim)
                {
                    return Err(ModelError::artifact(&self.dir, "the model uses openpose_lifted o_t but its lifter is missing or does not fit its sizes"));
                }
                native_rows(spec.ot_input, spec.lifter.as_ref(), seq)
            }
            OtSource::GroundTruth3d => {
                if spec.ot_input != OtInput::Gt3d {
                    return Err(ModelError::ot(
                        ot.name(),
                        format!(
                            "the model in {} was trained on OpenPose o_t; GT-3D o_t needs a model trained with it: {}",
                            self.dir.display(),
                            train_command_hint(&self.name)
                        ),
                    ));
                }
                gt3d_rows(seq)
            }
            OtSource::Still => Ok(vec![spec.still_ot.clone(); n]),
            OtSource::Zero => Ok(vec![
                match spec.ot_input {
                    OtInput::Openpose
                    | OtInput::OpenposeCentred
                    | OtInput::OpenposeArticulation => vec![0.0; spec.ot_dim],
                    // unknown, as a frame without a detection lifts to
                    OtInput::Gt3d | OtInput::OpenposeLifted => vec![f64::NAN; spec.ot_dim],
                };
                n
            ]),
            OtSource::Random { rows } => {
                if rows.is_empty() {
                    return Err(ModelError::ot(ot.name(), "no o_t rows were given"));
                }
                if let Some(i) = rows.iter().position(|r| r.len() != spec.ot_dim) {
                    return Err(ModelError::ot(
                        ot.name(),
                        format!(
                            "row {i} has {} numbers; this model takes {} per frame",
                            rows[i].len(),
                            spec.ot_dim
                        ),
                    ));
                }
                // cycled over the whole sequence, so a block continues where the last one ended
                let first = seq.first_frame;
                Ok((0..n)
                    .map(|t| rows[(first + t) % rows.len()].clone())
                    .collect())
            }
        }
    }
}

impl Method for You2MeModel {
    fn name(&self) -> &str {
        &self.name
    }
    fn predict(&self, seq: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        let source = self.default_source(seq.meta.capture);
        self.predict_with(seq, &source)
            .map_err(|e| error::to_method_error(e, &seq.meta.sequence))
    }
    fn stepper(
        &self,
        capture: Capture,
    ) -> Result<Option<Box<dyn you2me_baselines::FrameStepper + '_>>, MethodError> {
        let stepper = self
            .stepper_with(capture, self.default_source(capture))
            .map_err(|e| error::to_method_error(e, capture.name()))?;
        Ok(Some(Box::new(stepper)))
    }
}
