//! Test-time decoding with an incremental LSTM step.
//!
//! Everything that does not depend on the fed-back prediction is computed for all frames at once:
//! x_t (batch norm folded into an affine map with the running statistics) and the first layer's
//! input projection of m_t (+) o_t (+) x_t, as one matrix product. The pose embedding's
//! contribution to the first layer is precomputed per cluster (W_ih,z times row c of W_z), so
//! feeding back cluster c is a row lookup. What remains per frame is the recurrent product of layer
//! 1, layer 2's products and the output layer, run by the private `kernels` module (in half
//! precision for large networks, see [`HALF_ABOVE_BYTES`]); the two networks of a split model
//! decode in parallel.

use crate::error::{ModelError, TensorCtx};
use crate::features::Inputs;
use crate::kernels::{matvec_add, matvec_add_f16, to_f16};
use crate::lstm::matmul;
use crate::net::{Head, Net};
use candle_core::Tensor;

/// The previous-frame input at t = 0.
#[derive(Debug, Clone, PartialEq)]
pub enum Init {
    Cluster(usize),
    Coords(Vec<f32>),
}

/// Where a decoding stands between two frames: both layers' hidden and cell states and the
/// previous frame's output (fed back as the next frame's previous-pose input).
#[derive(Debug, Clone)]
pub struct DecodeState {
    /// Layer-1 hidden state, then layer 2's.
    hcat: Vec<f32>,
    c0: Vec<f32>,
    c1: Vec<f32>,
    prev_cluster: usize,
    prev_coords: Vec<f32>,
}

/// The index of the largest value, the first of equals (0 for an empty row).
fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, &v) in row.iter().enumerate() {
        if v > row[best] {
            best = i;
        }
    }
    best
}

/// A decoded sequence.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Clusters(Vec<u32>),
    /// frames x clusters, row-major: each frame's softmax ([`crate::Config::expected_pose`]).
    Probabilities(Vec<f32>),
    /// frames x dim, row-major.
    Coords(Vec<f32>),
}

impl Decoded {
    /// Consecutive decodings of one network joined (all of the same kind).
    pub fn concat(parts: Vec<Decoded>) -> Decoded {
        let mut it = parts.into_iter();
        let Some(mut first) = it.next() else {
            return Decoded::Clusters(Vec::new());
        };
        for p in it {
            match (&mut first, p) {
                (Decoded::Clusters(a), Decoded::Clusters(b)) => a.extend(b),
                (Decoded::Probabilities(a), Decoded::Probabilities(b)) => a.extend(b),
                (Decoded::Coords(a), Decoded::Coords(b)) => a.extend(b),
                // one network decodes one kind; nothing else is ever joined
                _ => {}
            }
        }
        first
    }
}

/// Networks whose per-frame weights (layer-1 recurrent, layer 2, output) exceed this many
/// bytes in f32 decode with half-precision weights: they no longer fit a core's L2 cache, so
/// the loop is bound by how fast they stream (the paper's size: 13 MB per network). Smaller
/// networks keep f32 and decode exactly like the training graph.
pub const HALF_ABOVE_BYTES: usize = 4 << 20;

/// Frames per input projection when predicting (see [`InferNet::precompute_rows`]).
pub const PRE_ROWS: usize = 64;

/// A row-major matrix in f32 or in half precision.
enum Weights {
    F32(Vec<f32>),
    F16(Vec<u16>),
}

impl Weights {
    fn new(v: Vec<f32>, half: bool) -> Weights {
        if half {
            Weights::F16(to_f16(&v))
        } else {
            Weights::F32(v)
        }
    }
    #[inline]
    fn matvec_add(&self, rows: usize, cols: usize, x: &[f32], y: &mut [f32]) {
        match self {
            Weights::F32(w) => matvec_add(w, rows, cols, x, y),
            Weights::F16(w) => matvec_add_f16(w, rows, cols, x, y),
        }
    }
}

struct SceneMap {
    w: Vec<f32>,
    b: Vec<f32>,
    scale: Vec<f32>,
    shift: Vec<f32>,
}

pub struct InferNet {
    head: Head,
    hidden: usize,
    static_dim: usize,
    /// x_t = (W_x s_t + b_x) * scale + shift (batch norm folded): W_x [E, S], b_x, scale,
    /// shift [E].
    scene: Option<SceneMap>,
    embed: usize,
    /// Layer-1 input weights of m_t (+) o_t (+) x_t: [4D, static_dim (+ E)].
    w_pre: Vec<f32>,
    pre_cols: usize,
    /// Layer-1 bias (+ the regression embedding's bias pushed through W_ih,z).
    b_pre: Vec<f32>,
    /// Classify: [K, 4D] per-cluster contribution; Regress: [4D, dim] matrix.
    prev_w: Vec<f32>,
    whh0: Weights,
    /// [4D, 2D]: W_ih of layer 2 beside W_hh of layer 2, applied to (h1 (+) h2).
    w1: Weights,
    b1: Vec<f32>,
    wout: Weights,
    bout: Vec<f32>,
    half: bool,
    /// Whether each frame's output becomes the next frame's previous-pose input
    /// ([`crate::Config::pose_feedback`]); if not, that input stays the initial one.
    pose_feedback: bool,
    /// Whether a classification network returns each frame's softmax rather than its argmax
    /// ([`crate::Config::expected_pose`]).
    expected_pose: bool,
}

fn vec_of(t: &Tensor, what: &str) -> Result<Vec<f32>, ModelError> {
    t.flatten_all().ctx(what)?.to_vec1::<f32>().ctx(what)
}

impl InferNet {
    /// Decoding weights for `net`, in half precision when they exceed [`HALF_ABOVE_BYTES`].
    pub fn new(net: &Net) -> Result<InferNet, ModelError> {
        let s = net.shape;
        let d = s.hidden;
        let bytes = 4 * (4 * d * d + 4 * d * 2 * d + s.out_dim() * d);
        InferNet::with_precision(net, bytes > HALF_ABOVE_BYTES)
    }

    /// Decoding weights for `net`, in half precision if `half`.
    pub fn with_precision(net: &Net, half: bool) -> Result<InferNet, ModelError> {
        let s = net.shape;
        let ctx = "preparing inference weights";
        let p = |n: &str| -> Result<Tensor, ModelError> { Ok(net.var(n)?.as_tensor().detach()) };
        let (d, e) = (s.hidden, s.embed);
        let w_ih0 = p("lstm0.w_ih")?;
        let pre_cols = s.static_dim + if s.uses_scene() { e } else { 0 };
        let w_pre = w_ih0
            .narrow(1, 0, pre_cols)
            .ctx(ctx)?
            .contiguous()
            .ctx(ctx)?;
        let w_z = w_ih0
            .narrow(1, pre_cols, e)
            .ctx(ctx)?
            .contiguous()
            .ctx(ctx)?; // [4D, E]
        let mut b_pre = p("lstm0.b")?;
        let prev_w = match s.head {
            // row c = W_ih,z z_c, z_c = row c of the embedding table [K, E]
            Head::Classify { .. } => vec_of(&p("z.w")?.matmul(&w_z.t().ctx(ctx)?).ctx(ctx)?, ctx)?,
            Head::Regress { .. } => {
                // W_ih,z (W_z p + b_z) = (W_ih,z W_z) p + W_ih,z b_z
                let zw = p("z.w")?; // [E, dim]
                let zb = p("z.b")?.unsqueeze(1).ctx(ctx)?; // [E, 1]
                b_pre = (b_pre + w_z.matmul(&zb).ctx(ctx)?.squeeze(1).ctx(ctx)?).ctx(ctx)?;
                vec_of(&w_z.matmul(&zw).ctx(ctx)?, ctx)?
            }
        };
        let scene = if s.uses_scene() {
            let scale: Vec<f32> = net
                .bn_var
                .iter()
                .zip(vec_of(&p("bn.weight")?, ctx)?)
                .map(|(v, gmm)| (gmm as f64 / (*v as f64 + net.bn_eps).sqrt()) as f32)
                .collect();
            let beta = vec_of(&p("bn.bias")?, ctx)?;
            let shift: Vec<f32> = net
                .bn_mean
                .iter()
                .zip(&scale)
                .zip(beta)
                .map(|((m, sc), b)| b - m * sc)
                .collect();
            Some(SceneMap {
                w: vec_of(&p("x.w")?, ctx)?,
                b: vec_of(&p("x.b")?, ctx)?,
                scale,
                shift,
            })
        } else {
            None
        };
        let w1 = Tensor::cat(&[p("lstm1.w_ih")?, p("lstm1.w_hh")?], 1).ctx(ctx)?;
        Ok(InferNet {
            head: s.head,
            hidden: d,
            static_dim: s.static_dim,
            scene,
            embed: e,
            w_pre: vec_of(&w_pre, ctx)?,
            pre_cols,
            b_pre: vec_of(&b_pre, ctx)?,
            prev_w,
            whh0: Weights::new(vec_of(&p("lstm0.w_hh")?, ctx)?, half),
            w1: Weights::new(vec_of(&w1, ctx)?, half),
            b1: vec_of(&p("lstm1.b")?, ctx)?,
            wout: Weights::new(vec_of(&p("out.w")?, ctx)?, half),
            bout: vec_of(&p("out.b")?, ctx)?,
            half,
            pose_feedback: true,
            expected_pose: false,
        })
    }

    /// The same network, its outputs fed back as the next previous-pose input or not.
    pub fn with_pose_feedback(mut self, pose_feedback: bool) -> InferNet {
        self.pose_feedback = pose_feedback;
        self
    }

    /// The same network, returning each frame's softmax (classification) or not.
    pub fn with_expected_pose(mut self, expected_pose: bool) -> InferNet {
        self.expected_pose = expected_pose;
        self
    }

    /// The first layer's input projection (without the previous-pose term) of every frame,
    /// frames x 4D row-major. Plain matrix products and loops: candle's large elementwise ops
    /// would run on its spinning thread pool while the other network decodes.
    pub fn precompute(&self, inputs: &Inputs) -> Result<Vec<f32>, ModelError> {
        self.precompute_range(inputs, 0, inputs.frames)
    }

    /// [`precompute`](Self::precompute) of frames `start..` as rows `lead..PRE_ROWS` of a
    /// product of exactly [`PRE_ROWS`] rows (the other rows are zero input and come out as
    /// garbage to skip). A product's kernel, and so the rounding of a row, can depend on the
    /// row count and on where the row sits, so a caller that puts frame g of a sequence at
    /// row `g % PRE_ROWS` gets the same projection for it whichever block it arrives in.
    pub fn precompute_rows(
        &self,
        inputs: &Inputs,
        start: usize,
        lead: usize,
    ) -> Result<Vec<f32>, ModelError> {
        let (sd, scd) = (inputs.static_dim, inputs.scene_dim);
        let lead = lead.min(PRE_ROWS);
        let end = (start + PRE_ROWS - lead).min(inputs.frames);
        let mut stat = vec![0.0f32; PRE_ROWS * sd];
        let mut scene = vec![0.0f32; PRE_ROWS * scd];
        if start < end {
            let rows = end - start;
            stat[lead * sd..(lead + rows) * sd].copy_from_slice(&inputs.stat[start * sd..end * sd]);
            if scd > 0 {
                scene[lead * scd..(lead + rows) * scd]
                    .copy_from_slice(&inputs.scene[start * scd..end * scd]);
            }
        }
        self.project(PRE_ROWS, &stat, &scene, sd, scd)
    }

    /// [`precompute`](Self::precompute) of frames `start..start + n` only (also the training
    /// windows decoded for [`crate::Config::own_feedback`]).
    pub(crate) fn precompute_range(
        &self,
        inputs: &Inputs,
        start: usize,
        n: usize,
    ) -> Result<Vec<f32>, ModelError> {
        let (sd, scd) = (inputs.static_dim, inputs.scene_dim);
        let stat = inputs.stat.get(start * sd..(start + n) * sd);
        let scene = inputs.scene.get(start * scd..(start + n) * scd);
        match (stat, scene) {
            (Some(stat), Some(scene)) => self.project(n, stat, scene, sd, scd),
            _ => Err(ModelError::Tensor {
                context: "inference input projection".into(),
                source: candle_core::Error::Msg(format!(
                    "frames {start}..{} of a sequence of {}",
                    start + n,
                    inputs.frames
                )),
            }),
        }
    }

    fn project(
        &self,
        n: usize,
        stat: &[f32],
        scene: &[f32],
        static_dim: usize,
        scene_dim: usize,
    ) -> Result<Vec<f32>, ModelError> {
        let ctx = "inference input projection";
        let err = |m: String| ModelError::Tensor {
            context: ctx.into(),
            source: candle_core::Error::Msg(m),
        };
        if static_dim != self.static_dim {
            return Err(err(format!(
                "{static_dim} input columns, the network has {}",
                self.static_dim
            )));
        }
        let g4 = 4 * self.hidden;
        let mut pre = vec![0.0f32; n * g4];
        if n == 0 {
            return Ok(pre);
        }
        for row in pre.chunks_exact_mut(g4) {
            row.copy_from_slice(&self.b_pre);
        }
        let sd = self.static_dim;
        matmul(
            n,
            g4,
            sd,
            &mut pre,
            true,
            stat,
            sd,
            1,
            &self.w_pre,
            1,
            self.pre_cols,
        )
        .ctx(ctx)?;
        if let Some(sc) = &self.scene {
            let (e, s) = (self.embed, scene_dim);
            if scene.len() != n * s || sc.w.len() != e * s {
                return Err(err(format!(
                    "scene features have {s} columns, the network expects {}",
                    sc.w.len() / e.max(1)
                )));
            }
            let mut x = vec![0.0f32; n * e];
            for row in x.chunks_exact_mut(e) {
                row.copy_from_slice(&sc.b);
            }
            matmul(n, e, s, &mut x, true, scene, s, 1, &sc.w, 1, s).ctx(ctx)?;
            for row in x.chunks_exact_mut(e) {
                for ((v, a), b) in row.iter_mut().zip(&sc.scale).zip(&sc.shift) {
                    *v = *v * a + b;
                }
            }
            matmul(
                n,
                g4,
                e,
                &mut pre,
                true,
                &x,
                e,
                1,
                &self.w_pre[sd..],
                1,
                self.pre_cols,
            )
            .ctx(ctx)?;
        }
        Ok(pre)
    }

    /// Whether the per-frame weights are stored in half precision.
    pub fn is_half(&self) -> bool {
        self.half
    }

    /// Columns of a projection row (4D).
    pub fn gates(&self) -> usize {
        4 * self.hidden
    }

    pub fn out_dim(&self) -> usize {
        match self.head {
            Head::Classify { k } => k,
            Head::Regress { dim } => dim,
        }
    }

    /// Decode `n` frames: greedy argmax fed back (classification) or the predicted
    /// coordinates fed back (regression), unless the network has no pose feedback. With
    /// `forced`, the previous-frame input of frame t is `forced[t]` instead (teacher forcing,
    /// used to check this path against the training forward), and every frame's raw outputs
    /// are returned as well.
    pub fn decode(
        &self,
        pre: &[f32],
        n: usize,
        init: &Init,
        forced: Option<&Decoded>,
    ) -> (Decoded, Vec<f32>) {
        let mut state = self.start(init);
        self.decode_more(&mut state, pre, n, forced)
    }

    /// The state before a sequence's first frame.
    pub fn start(&self, init: &Init) -> DecodeState {
        let d = self.hidden;
        DecodeState {
            hcat: vec![0.0; 2 * d],
            c0: vec![0.0; d],
            c1: vec![0.0; d],
            prev_cluster: match init {
                Init::Cluster(c) => *c,
                Init::Coords(_) => 0,
            },
            prev_coords: match init {
                Init::Coords(v) => v.clone(),
                Init::Cluster(_) => Vec::new(),
            },
        }
    }

    /// [`decode`](Self::decode) of the next `n` frames of a sequence, from `state` (which it
    /// advances): decoding a sequence in blocks gives the same outputs as decoding it whole.
    /// `forced` and the raw outputs are as in `decode`, indexed within this call.
    pub fn decode_more(
        &self,
        state: &mut DecodeState,
        pre: &[f32],
        n: usize,
        forced: Option<&Decoded>,
    ) -> (Decoded, Vec<f32>) {
        let d = self.hidden;
        let g4 = 4 * d;
        let od = self.out_dim();
        let DecodeState {
            hcat,
            c0,
            c1,
            prev_cluster,
            prev_coords,
        } = state;
        let mut g = vec![0.0f32; g4];
        let mut out = vec![0.0f32; od];
        let keep_raw = forced.is_some();
        let mut raw = Vec::with_capacity(if keep_raw { n * od } else { 0 });
        let mut clusters = Vec::new();
        let mut probs = Vec::new();
        // the softmax's unnormalised weights of one frame, in f64
        let mut weights = vec![0.0f64; if self.expected_pose { od } else { 0 }];
        let mut coords = Vec::new();
        for t in 0..n {
            if let Some(f) = forced {
                if t > 0 {
                    match f {
                        Decoded::Clusters(ids) => *prev_cluster = ids[t - 1] as usize,
                        // the most likely cluster, as decoding feeds back
                        Decoded::Probabilities(p) => {
                            *prev_cluster = argmax(&p[(t - 1) * od..t * od])
                        }
                        Decoded::Coords(v) => prev_coords.copy_from_slice(&v[(t - 1) * od..t * od]),
                    }
                }
            }
            g.copy_from_slice(&pre[t * g4..(t + 1) * g4]);
            match self.head {
                Head::Classify { .. } => {
                    let row = &self.prev_w[*prev_cluster * g4..(*prev_cluster + 1) * g4];
                    for (a, b) in g.iter_mut().zip(row) {
                        *a += b;
                    }
                }
                Head::Regress { dim } => matvec_add(&self.prev_w, g4, dim, prev_coords, &mut g),
            }
            self.whh0.matvec_add(g4, d, &hcat[..d], &mut g);
            crate::cell::forward(&mut g, c0, &mut hcat[..d]);
            g.copy_from_slice(&self.b1);
            self.w1.matvec_add(g4, 2 * d, hcat, &mut g);
            crate::cell::forward(&mut g, c1, &mut hcat[d..]);
            out.copy_from_slice(&self.bout);
            self.wout.matvec_add(od, d, &hcat[d..], &mut out);
            if keep_raw {
                raw.extend_from_slice(&out);
            }
            match self.head {
                Head::Classify { .. } => {
                    let best = argmax(&out);
                    clusters.push(best as u32);
                    if self.expected_pose {
                        // softmax in f64: the weights of the centroids
                        let top = f64::from(out[best]);
                        for (w, &v) in weights.iter_mut().zip(&out) {
                            *w = (f64::from(v) - top).exp();
                        }
                        let sum: f64 = weights.iter().sum();
                        probs.extend(weights.iter().map(|v| (v / sum) as f32));
                    }
                    if self.pose_feedback {
                        *prev_cluster = best;
                    }
                }
                Head::Regress { .. } => {
                    coords.extend_from_slice(&out);
                    if self.pose_feedback {
                        prev_coords.copy_from_slice(&out);
                    }
                }
            }
        }
        let decoded = match self.head {
            Head::Classify { .. } if self.expected_pose => Decoded::Probabilities(probs),
            Head::Classify { .. } => Decoded::Clusters(clusters),
            Head::Regress { .. } => Decoded::Coords(coords),
        };
        (decoded, raw)
    }
}
