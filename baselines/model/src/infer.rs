//! Test-time decoding with an incremental LSTM step.
//!
//! Everything that does not depend on the fed-back prediction is computed for all frames at
//! once: x_t (batch norm folded into an affine map with the running statistics) and the
//! first layer's input projection of m_t (+) o_t (+) x_t, as one matrix product. The pose
//! embedding's contribution to the first layer is precomputed per cluster (W_ih,z times row c
//! of W_z), so feeding back cluster c is a row lookup. What remains per frame is the
//! recurrent product of layer 1, layer 2's products and the output layer, run by
//! [`crate::kernels::matvec_add`]; the two networks of a split model decode in parallel.

use crate::error::{ModelError, TensorCtx};
use crate::features::Inputs;
use crate::kernels::{matvec_add, sigmoid};
use crate::net::{Head, Net};
use candle_core::{Device, Tensor};

/// The previous-frame input at t = 0.
#[derive(Debug, Clone, PartialEq)]
pub enum Init {
    Cluster(usize),
    Coords(Vec<f32>),
}

/// A decoded sequence.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Clusters(Vec<u32>),
    /// frames x dim, row-major.
    Coords(Vec<f32>),
}

pub struct InferNet {
    head: Head,
    hidden: usize,
    static_dim: usize,
    /// x_t = (W_x s_t + b_x) * scale + shift (batch norm folded).
    scene: Option<(Tensor, Tensor, Tensor, Tensor)>,
    /// Layer-1 input weights of m_t (+) o_t (+) x_t: [4D, static_dim (+ E)].
    w_pre: Tensor,
    /// Layer-1 bias (+ the regression embedding's bias pushed through W_ih,z).
    b_pre: Tensor,
    /// Classify: [K, 4D] per-cluster contribution; Regress: [4D, dim] matrix.
    prev_w: Vec<f32>,
    whh0: Vec<f32>,
    /// [4D, 2D]: W_ih of layer 2 beside W_hh of layer 2, applied to (h1 (+) h2).
    w1: Vec<f32>,
    b1: Vec<f32>,
    wout: Vec<f32>,
    bout: Vec<f32>,
}

fn vec_of(t: &Tensor, what: &str) -> Result<Vec<f32>, ModelError> {
    t.flatten_all().ctx(what)?.to_vec1::<f32>().ctx(what)
}

impl InferNet {
    pub fn new(net: &Net) -> Result<InferNet, ModelError> {
        let s = net.shape;
        let ctx = "preparing inference weights";
        let p = |n: &str| -> Result<Tensor, ModelError> { Ok(net.var(n)?.as_tensor().detach()) };
        let (d, e) = (s.hidden, s.embed);
        let w_ih0 = p("lstm0.w_ih")?;
        let pre_cols = s.static_dim + if s.uses_scene() { e } else { 0 };
        let w_pre = w_ih0.narrow(1, 0, pre_cols).ctx(ctx)?.contiguous().ctx(ctx)?;
        let w_z = w_ih0.narrow(1, pre_cols, e).ctx(ctx)?.contiguous().ctx(ctx)?; // [4D, E]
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
            let shift: Vec<f32> = net.bn_mean.iter().zip(&scale).zip(beta).map(|((m, sc), b)| b - m * sc).collect();
            Some((
                p("x.w")?,
                p("x.b")?,
                Tensor::from_vec(scale, (1, e), &Device::Cpu).ctx(ctx)?,
                Tensor::from_vec(shift, (1, e), &Device::Cpu).ctx(ctx)?,
            ))
        } else {
            None
        };
        let w1 = Tensor::cat(&[p("lstm1.w_ih")?, p("lstm1.w_hh")?], 1).ctx(ctx)?;
        Ok(InferNet {
            head: s.head,
            hidden: d,
            static_dim: s.static_dim,
            scene,
            w_pre,
            b_pre,
            prev_w,
            whh0: vec_of(&p("lstm0.w_hh")?, ctx)?,
            w1: vec_of(&w1, ctx)?,
            b1: vec_of(&p("lstm1.b")?, ctx)?,
            wout: vec_of(&p("out.w")?, ctx)?,
            bout: vec_of(&p("out.b")?, ctx)?,
        })
    }

    /// The first layer's input projection (without the previous-pose term) of every frame,
    /// frames x 4D row-major.
    pub fn precompute(&self, inputs: &Inputs) -> Result<Vec<f32>, ModelError> {
        let ctx = "inference input projection";
        let n = inputs.frames;
        if n == 0 {
            return Ok(Vec::new());
        }
        if inputs.static_dim != self.static_dim {
            return Err(ModelError::Tensor {
                context: ctx.into(),
                source: candle_core::Error::Msg(format!("{} input columns, the network has {}", inputs.static_dim, self.static_dim)),
            });
        }
        let stat = Tensor::from_slice(&inputs.stat, (n, inputs.static_dim), &Device::Cpu).ctx(ctx)?;
        let u = match &self.scene {
            Some((w, b, scale, shift)) => {
                let s = Tensor::from_slice(&inputs.scene, (n, inputs.scene_dim), &Device::Cpu).ctx(ctx)?;
                let x = s
                    .matmul(&w.t().ctx(ctx)?)
                    .ctx(ctx)?
                    .broadcast_add(b)
                    .ctx(ctx)?
                    .broadcast_mul(scale)
                    .ctx(ctx)?
                    .broadcast_add(shift)
                    .ctx(ctx)?;
                Tensor::cat(&[stat, x], 1).ctx(ctx)?
            }
            None => stat,
        };
        let pre = u.matmul(&self.w_pre.t().ctx(ctx)?).ctx(ctx)?.broadcast_add(&self.b_pre).ctx(ctx)?;
        vec_of(&pre, ctx)
    }

    pub fn out_dim(&self) -> usize {
        match self.head {
            Head::Classify { k } => k,
            Head::Regress { dim } => dim,
        }
    }

    /// Decode `n` frames: greedy argmax fed back (classification) or the predicted
    /// coordinates fed back (regression). With `forced`, the previous-frame input of frame t
    /// is `forced[t]` instead (teacher forcing, used to check this path against the training
    /// forward), and every frame's raw outputs are returned as well.
    pub fn decode(&self, pre: &[f32], n: usize, init: &Init, forced: Option<&Decoded>) -> (Decoded, Vec<f32>) {
        let d = self.hidden;
        let g4 = 4 * d;
        let od = self.out_dim();
        let mut hcat = vec![0.0f32; 2 * d]; // h1 | h2
        let mut c0 = vec![0.0f32; d];
        let mut c1 = vec![0.0f32; d];
        let mut g = vec![0.0f32; g4];
        let mut out = vec![0.0f32; od];
        let keep_raw = forced.is_some();
        let mut raw = Vec::with_capacity(if keep_raw { n * od } else { 0 });
        let mut clusters = Vec::new();
        let mut coords = Vec::new();
        let mut prev_cluster = match init {
            Init::Cluster(c) => *c,
            Init::Coords(_) => 0,
        };
        let mut prev_coords: Vec<f32> = match init {
            Init::Coords(v) => v.clone(),
            Init::Cluster(_) => Vec::new(),
        };
        for t in 0..n {
            if let Some(f) = forced {
                if t > 0 {
                    match f {
                        Decoded::Clusters(ids) => prev_cluster = ids[t - 1] as usize,
                        Decoded::Coords(v) => prev_coords.copy_from_slice(&v[(t - 1) * od..t * od]),
                    }
                }
            }
            g.copy_from_slice(&pre[t * g4..(t + 1) * g4]);
            match self.head {
                Head::Classify { .. } => {
                    let row = &self.prev_w[prev_cluster * g4..(prev_cluster + 1) * g4];
                    for (a, b) in g.iter_mut().zip(row) {
                        *a += b;
                    }
                }
                Head::Regress { dim } => matvec_add(&self.prev_w, g4, dim, &prev_coords, &mut g),
            }
            matvec_add(&self.whh0, g4, d, &hcat[..d], &mut g);
            cell(&g, &mut c0, &mut hcat[..d]);
            g.copy_from_slice(&self.b1);
            matvec_add(&self.w1, g4, 2 * d, &hcat, &mut g);
            cell(&g, &mut c1, &mut hcat[d..]);
            out.copy_from_slice(&self.bout);
            matvec_add(&self.wout, od, d, &hcat[d..], &mut out);
            if keep_raw {
                raw.extend_from_slice(&out);
            }
            match self.head {
                Head::Classify { .. } => {
                    let mut best = 0usize;
                    for (i, &v) in out.iter().enumerate() {
                        if v > out[best] {
                            best = i;
                        }
                    }
                    clusters.push(best as u32);
                    prev_cluster = best;
                }
                Head::Regress { .. } => {
                    coords.extend_from_slice(&out);
                    prev_coords.copy_from_slice(&out);
                }
            }
        }
        let decoded = match self.head {
            Head::Classify { .. } => Decoded::Clusters(clusters),
            Head::Regress { .. } => Decoded::Coords(coords),
        };
        (decoded, raw)
    }
}

/// One LSTM cell update from the gate pre-activations g = (i, f, g, o).
#[inline]
fn cell(g: &[f32], c: &mut [f32], h: &mut [f32]) {
    let d = c.len();
    for j in 0..d {
        let i = sigmoid(g[j]);
        let f = sigmoid(g[d + j]);
        let gg = g[2 * d + j].tanh();
        let o = sigmoid(g[3 * d + j]);
        c[j] = f * c[j] + i * gg;
        h[j] = o * c[j].tanh();
    }
}
