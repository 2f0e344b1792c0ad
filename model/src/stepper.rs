//! Decoding a sequence block by block ([`ModelStepper`]).

use super::*;

/// One sequence's decoding in progress: the o_t source and, per network, where its LSTMs
/// stand. Frames must come in order; blocks of any size give the poses of the whole.
pub struct ModelStepper<'a> {
    pub(crate) model: &'a You2MeModel,
    pub(crate) part: &'a Part,
    pub(crate) ot: OtSource,
    pub(crate) states: Vec<infer::DecodeState>,
}

impl ModelStepper<'_> {
    /// The person-centric poses of the block's frames.
    pub fn step(&mut self, block: &SequenceData) -> Result<Vec<PersonCentricPose>, ModelError> {
        let part = self.part;
        let n = block.frames();
        if n == 0 {
            return Ok(Vec::new());
        }
        let rows = if part.meta.inputs.use_ot {
            Some(self.model.ot_rows(part, block, &self.ot)?)
        } else {
            None
        };
        let inputs = assemble(&part.meta.inputs, block, rows.as_deref())?;
        // Projected PRE_ROWS frames at a time, counted from the sequence's first frame, so that
        // every frame meets the same product whatever the block size (and memory holds one
        // chunk of projections, not the sequence's).
        let decode =
            |net: &InferNet, state: &mut infer::DecodeState| -> Result<Decoded, ModelError> {
                let mut parts = Vec::new();
                let mut t = 0;
                while t < n {
                    let lead = (block.first_frame + t) % infer::PRE_ROWS;
                    let len = (infer::PRE_ROWS - lead).min(n - t);
                    let pre = net.precompute_rows(&inputs, t, lead)?;
                    parts.push(
                        net.decode_more(state, &pre[lead * net.gates()..], len, None)
                            .0,
                    );
                    t += len;
                }
                Ok(Decoded::concat(parts))
            };
        let decoded: Vec<Decoded> = match self.states.as_mut_slice() {
            [a, b] => {
                let (x, y) = rayon::join(|| decode(&part.nets[0], a), || decode(&part.nets[1], b));
                vec![x?, y?]
            }
            [a] => vec![decode(&part.nets[0], a)?],
            _ => {
                return Err(ModelError::artifact(
                    &self.model.dir,
                    "internal: a model part has neither one nor two networks",
                ))
            }
        };
        let j = block.joint_set().len();
        let mut out = vec![PersonCentricPose::new(part.meta.mean_pose.clone()); n];
        for (i, d) in decoded.iter().enumerate() {
            match d {
                Decoded::Clusters(ids) => {
                    let cb = self.codebook(i)?;
                    out.par_iter_mut()
                        .zip(ids.par_iter())
                        .for_each(|(p, &c)| cb.fill(c as usize, p));
                }
                Decoded::Probabilities(probs) => {
                    let cb = self.codebook(i)?;
                    let k = cb.centroids.len().max(1);
                    out.par_iter_mut()
                        .zip(probs.par_chunks(k))
                        .for_each(|(p, w)| cb.fill_mean(w, p));
                }
                Decoded::Coords(c) => {
                    for (t, p) in out.iter_mut().enumerate() {
                        for (jj, q) in p.iter_mut().enumerate().take(j) {
                            for k in 0..3 {
                                q[k] = c[t * 3 * j + 3 * jj + k] as f64;
                            }
                        }
                    }
                }
            }
        }
        Ok(out)
    }
}

impl ModelStepper<'_> {
    /// The codebook of classification network `i` of the part.
    fn codebook(&self, i: usize) -> Result<&Codebook, ModelError> {
        match (&self.part.vocab, self.part.meta.nets[i].codebook) {
            (Some(v), Some(ci)) => Ok(&v.codebooks[ci]),
            _ => Err(ModelError::artifact(
                &self.model.dir,
                "internal: classification network without codebook",
            )),
        }
    }
}

impl you2me_baselines::FrameStepper for ModelStepper<'_> {
    fn step(&mut self, block: &SequenceData) -> Result<Vec<PersonCentricPose>, MethodError> {
        ModelStepper::step(self, block).map_err(|e| error::to_method_error(e, &block.meta.sequence))
    }
}
