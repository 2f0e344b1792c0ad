//! The You2Me network in candle (training path; inference has its own incremental step in
//! [`crate::infer`]).
//!
//! Per frame: b_t = m_t (+) o_t (+) x_t (+) z_t with x_t = BatchNorm(W_x s_t) and z_t the
//! embedding of the previous frame's cluster (a row of W_z, which is W_z times the one-hot
//! vector) or, for the regression variant, a linear map of the previous frame's coordinates.
//! Two stacked LSTM layers (hidden D, PyTorch gate order i, f, g, o) and a linear head (K
//! logits, or 3J coordinates).
//!
//! Tensors are time-major: row `t * B + b` is frame t of window b. The input projection of
//! each layer and its recurrence are one fused op (the private `lstm` module).
//!
//! Weights are drawn from a ChaCha stream (PyTorch's default ranges), never from candle's
//! global RNG, so a seed fixes the model.

use crate::error::{ModelError, TensorCtx};
use crate::head::{HeadLoss, Targets};
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// What the output layer predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Head {
    /// K cluster logits, cross-entropy loss; the previous frame enters as a cluster embedding.
    Classify { k: usize },
    /// `dim` coordinates, mean squared error; the previous frame enters as coordinates.
    Regress { dim: usize },
}

/// Sizes of one network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct NetShape {
    /// m_t (+) o_t columns.
    pub static_dim: usize,
    /// s_t columns (0 = no x_t).
    pub scene_dim: usize,
    pub embed: usize,
    pub hidden: usize,
    pub head: Head,
}

#[derive(Debug, Clone, Copy)]
enum Init {
    Uniform(f64),
    Normal(f64),
    Ones,
    Zeros,
}

impl NetShape {
    pub fn uses_scene(&self) -> bool {
        self.scene_dim > 0
    }
    /// Columns of b_t.
    pub fn lstm_in(&self) -> usize {
        self.static_dim + if self.uses_scene() { self.embed } else { 0 } + self.embed
    }
    pub fn out_dim(&self) -> usize {
        match self.head {
            Head::Classify { k } => k,
            Head::Regress { dim } => dim,
        }
    }

    /// Trainable parameters: name, shape, initialisation (PyTorch's defaults: nn.Linear and
    /// nn.LSTM uniform in +-1/sqrt(fan), nn.Embedding standard normal, BatchNorm 1 and 0).
    fn params(&self) -> Vec<(&'static str, Vec<usize>, Init)> {
        let (e, d) = (self.embed, self.hidden);
        let g = 4 * d;
        let ud = Init::Uniform(1.0 / (d as f64).sqrt());
        let mut v = Vec::new();
        if self.uses_scene() {
            let us = Init::Uniform(1.0 / (self.scene_dim as f64).sqrt());
            v.push(("x.w", vec![e, self.scene_dim], us));
            v.push(("x.b", vec![e], us));
            v.push(("bn.weight", vec![e], Init::Ones));
            v.push(("bn.bias", vec![e], Init::Zeros));
        }
        match self.head {
            Head::Classify { k } => v.push(("z.w", vec![k, e], Init::Normal(1.0))),
            Head::Regress { dim } => {
                let u = Init::Uniform(1.0 / (dim as f64).sqrt());
                v.push(("z.w", vec![e, dim], u));
                v.push(("z.b", vec![e], u));
            }
        }
        v.push(("lstm0.w_ih", vec![g, self.lstm_in()], ud));
        v.push(("lstm0.w_hh", vec![g, d], ud));
        v.push(("lstm0.b", vec![g], ud));
        v.push(("lstm1.w_ih", vec![g, d], ud));
        v.push(("lstm1.w_hh", vec![g, d], ud));
        v.push(("lstm1.b", vec![g], ud));
        v.push(("out.w", vec![self.out_dim(), d], ud));
        v.push(("out.b", vec![self.out_dim()], ud));
        v
    }

    /// Every tensor of a saved network: the parameters and the batch-norm running statistics.
    pub fn tensor_shapes(&self) -> Vec<(String, Vec<usize>)> {
        let mut v: Vec<(String, Vec<usize>)> = self
            .params()
            .into_iter()
            .map(|(n, s, _)| (n.to_string(), s))
            .collect();
        if self.uses_scene() {
            v.push((BN_MEAN.into(), vec![self.embed]));
            v.push((BN_VAR.into(), vec![self.embed]));
        }
        v
    }

    pub fn parameter_count(&self) -> usize {
        self.params()
            .iter()
            .map(|(_, s, _)| s.iter().product::<usize>())
            .sum()
    }
}

pub const BN_MEAN: &str = "bn.running_mean";
pub const BN_VAR: &str = "bn.running_var";

/// A standard normal draw (Box-Muller), so no distribution crate is needed.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

/// One network's parameters (in a candle [`VarMap`]) and batch-norm running statistics.
pub struct Net {
    pub shape: NetShape,
    pub varmap: VarMap,
    /// Parameter names in a fixed order (the optimiser's and the checkpoint's).
    pub names: Vec<String>,
    pub bn_mean: Vec<f32>,
    pub bn_var: Vec<f32>,
    pub bn_eps: f64,
}

/// One training batch, time-major.
pub struct Batch {
    pub t: usize,
    pub b: usize,
    /// [T*B, static_dim] row-major (m_t and o_t need no gradient: they go into the first
    /// LSTM op as data).
    pub stat: std::sync::Arc<Vec<f32>>,
    /// [T*B, scene_dim]
    pub scene: Option<Tensor>,
    /// Cluster ids `[T*B]` (u32) or coordinates `[T*B, dim]` (f32) of the previous frame.
    pub prev: Tensor,
    /// Cluster ids or coordinates of every row.
    pub target: Targets,
    /// 1 for rows that count in the loss.
    pub mask: Vec<f32>,
    pub count: f64,
}

/// Batch statistics of the scene embedding (for the running averages).
pub struct BnBatch {
    pub mean: Vec<f32>,
    pub var: Vec<f32>,
    pub rows: usize,
}

fn linear(x: &Tensor, w: &Tensor, b: &Tensor) -> candle_core::Result<Tensor> {
    x.matmul(&w.t()?)?.broadcast_add(b)
}

impl Net {
    /// Fresh weights from `rng`.
    pub fn init(shape: NetShape, bn_eps: f64, rng: &mut ChaCha8Rng) -> Result<Net, ModelError> {
        let varmap = VarMap::new();
        let mut names = Vec::new();
        {
            let mut data = varmap.data().lock().map_err(|_| poisoned())?;
            for (name, dims, init) in shape.params() {
                let n: usize = dims.iter().product();
                let values: Vec<f32> = (0..n)
                    .map(|_| match init {
                        Init::Uniform(a) => ((rng.random::<f64>() * 2.0 - 1.0) * a) as f32,
                        Init::Normal(s) => (normal(rng) * s) as f32,
                        Init::Ones => 1.0,
                        Init::Zeros => 0.0,
                    })
                    .collect();
                let t = Tensor::from_vec(values, dims, &Device::Cpu).ctx("initialising weights")?;
                data.insert(
                    name.to_string(),
                    Var::from_tensor(&t).ctx("initialising weights")?,
                );
                names.push(name.to_string());
            }
        }
        names.sort();
        let e = shape.embed;
        let (bn_mean, bn_var) = if shape.uses_scene() {
            (vec![0.0; e], vec![1.0; e])
        } else {
            (Vec::new(), Vec::new())
        };
        Ok(Net {
            shape,
            varmap,
            names,
            bn_mean,
            bn_var,
            bn_eps,
        })
    }

    /// Rebuild from saved tensors (checked against the shape).
    pub fn from_tensors(
        shape: NetShape,
        bn_eps: f64,
        tensors: &HashMap<String, Tensor>,
        prefix: &str,
        path: &std::path::Path,
    ) -> Result<Net, ModelError> {
        let varmap = VarMap::new();
        let mut names = Vec::new();
        let get = |name: &str, dims: &[usize]| -> Result<Tensor, ModelError> {
            let key = format!("{prefix}{name}");
            let t = tensors
                .get(&key)
                .ok_or_else(|| ModelError::artifact(path, format!("tensor `{key}` is missing")))?;
            if t.dims() != dims || t.dtype() != DType::F32 {
                return Err(ModelError::artifact(
                    path,
                    format!(
                        "tensor `{key}` is {:?} {:?}, expected F32 {dims:?}",
                        t.dtype(),
                        t.dims()
                    ),
                ));
            }
            Ok(t.clone())
        };
        {
            let mut data = varmap.data().lock().map_err(|_| poisoned())?;
            for (name, dims, _) in shape.params() {
                let t = get(name, &dims)?;
                data.insert(
                    name.to_string(),
                    Var::from_tensor(&t).ctx("loading weights")?,
                );
                names.push(name.to_string());
            }
        }
        names.sort();
        let (bn_mean, bn_var) = if shape.uses_scene() {
            let m = get(BN_MEAN, &[shape.embed])?
                .to_vec1::<f32>()
                .ctx("loading batch-norm statistics")?;
            let v = get(BN_VAR, &[shape.embed])?
                .to_vec1::<f32>()
                .ctx("loading batch-norm statistics")?;
            (m, v)
        } else {
            (Vec::new(), Vec::new())
        };
        Ok(Net {
            shape,
            varmap,
            names,
            bn_mean,
            bn_var,
            bn_eps,
        })
    }

    pub fn var(&self, name: &str) -> Result<Var, ModelError> {
        let data = self.varmap.data().lock().map_err(|_| poisoned())?;
        data.get(name).cloned().ok_or_else(|| ModelError::Tensor {
            context: format!("parameter {name}"),
            source: candle_core::Error::Msg("missing from the VarMap".into()),
        })
    }

    /// Parameters in `names` order.
    pub fn vars(&self) -> Result<Vec<Var>, ModelError> {
        self.names.iter().map(|n| self.var(n)).collect()
    }

    /// Parameters and running statistics under their names (`prefix` prepended), for saving.
    pub fn tensors(&self, prefix: &str) -> Result<Vec<(String, Tensor)>, ModelError> {
        let mut out = Vec::new();
        for n in &self.names {
            out.push((format!("{prefix}{n}"), self.var(n)?.as_tensor().detach()));
        }
        if self.shape.uses_scene() {
            let e = self.shape.embed;
            out.push((
                format!("{prefix}{BN_MEAN}"),
                Tensor::from_slice(&self.bn_mean, e, &Device::Cpu).ctx("saving")?,
            ));
            out.push((
                format!("{prefix}{BN_VAR}"),
                Tensor::from_slice(&self.bn_var, e, &Device::Cpu).ctx("saving")?,
            ));
        }
        Ok(out)
    }

    /// The top layer's hidden states [T*B, D]; in training mode also the scene embedding's
    /// batch statistics (batch norm normalises with them; inference uses the running
    /// averages).
    pub fn hidden(
        &self,
        batch: &Batch,
        train: bool,
    ) -> Result<(Tensor, Option<BnBatch>), ModelError> {
        let s = &self.shape;
        let p = |n: &str| self.var(n).map(|v| v.as_tensor().clone());
        let ctx = "network forward";
        let rows = batch.t * batch.b;
        let mut parts = Vec::new();
        let mut bn = None;
        if s.uses_scene() {
            let scene = batch.scene.as_ref().ok_or_else(|| ModelError::Tensor {
                context: ctx.into(),
                source: candle_core::Error::Msg("batch has no scene features".into()),
            })?;
            let xs = linear(scene, &p("x.w")?, &p("x.b")?).ctx(ctx)?;
            let xn = if train {
                let mean = xs.mean_keepdim(0).ctx(ctx)?;
                let centred = xs.broadcast_sub(&mean).ctx(ctx)?;
                let var = centred.sqr().ctx(ctx)?.mean_keepdim(0).ctx(ctx)?;
                let denom = var.affine(1.0, self.bn_eps).ctx(ctx)?.sqrt().ctx(ctx)?;
                bn = Some(BnBatch {
                    mean: mean.flatten_all().ctx(ctx)?.to_vec1::<f32>().ctx(ctx)?,
                    var: var.flatten_all().ctx(ctx)?.to_vec1::<f32>().ctx(ctx)?,
                    rows,
                });
                centred.broadcast_div(&denom).ctx(ctx)?
            } else {
                let e = s.embed;
                let m = Tensor::from_slice(&self.bn_mean, (1, e), &Device::Cpu).ctx(ctx)?;
                let sd: Vec<f32> = self
                    .bn_var
                    .iter()
                    .map(|v| (*v as f64 + self.bn_eps).sqrt() as f32)
                    .collect();
                let sd = Tensor::from_slice(&sd, (1, e), &Device::Cpu).ctx(ctx)?;
                xs.broadcast_sub(&m).ctx(ctx)?.broadcast_div(&sd).ctx(ctx)?
            };
            let x = xn
                .broadcast_mul(&p("bn.weight")?)
                .ctx(ctx)?
                .broadcast_add(&p("bn.bias")?)
                .ctx(ctx)?;
            parts.push(x);
        }
        let (t, b, d) = (batch.t, batch.b, s.hidden);
        let w_ih0 = p("lstm0.w_ih")?;
        // Classification: z_t is a row of the embedding E, so its part of the gates is taken
        // from the table W_z E^T [4D, K] inside the layer (see the `lstm` module) rather than
        // fed as K-independent input columns. Regression: z_t is dense, an input like x_t.
        let (w_in, table) = match s.head {
            Head::Classify { .. } => {
                let zcol = s.lstm_in() - s.embed;
                let w_z = w_ih0.narrow(1, zcol, s.embed).ctx(ctx)?;
                let table = w_z.matmul(&p("z.w")?.t().ctx(ctx)?).ctx(ctx)?;
                let ids = std::sync::Arc::new(batch.prev.to_vec1::<u32>().ctx(ctx)?);
                (w_ih0.narrow(1, 0, zcol).ctx(ctx)?, Some((table, ids)))
            }
            Head::Regress { .. } => {
                parts.push(linear(&batch.prev, &p("z.w")?, &p("z.b")?).ctx(ctx)?);
                (w_ih0, None)
            }
        };
        let x = match parts.len() {
            0 => Tensor::zeros((rows, 0), DType::F32, &Device::Cpu).ctx(ctx)?,
            1 => parts.remove(0),
            _ => Tensor::cat(&parts, 1).ctx(ctx)?,
        };
        let layer = |x: &Tensor,
                     stat: std::sync::Arc<Vec<f32>>,
                     cols: usize,
                     w_ih: &Tensor,
                     table: Option<(&Tensor, std::sync::Arc<Vec<u32>>)>,
                     l: usize|
         -> Result<Tensor, ModelError> {
            crate::lstm::layer(
                x,
                stat,
                cols,
                w_ih,
                &p(&format!("lstm{l}.w_hh"))?,
                &p(&format!("lstm{l}.b"))?,
                table,
                t,
                b,
                d,
            )
            .ctx(ctx)?
            .reshape((rows, d))
            .ctx(ctx)
        };
        let table = table.as_ref().map(|(tab, ids)| (tab, ids.clone()));
        let h0 = layer(&x, batch.stat.clone(), s.static_dim, &w_in, table, 0)?;
        let h1 = layer(
            &h0,
            std::sync::Arc::new(Vec::new()),
            0,
            &p("lstm1.w_ih")?,
            None,
            1,
        )?;
        Ok((h1, bn))
    }

    /// The outputs [T*B, out_dim] from the hidden states (logits or coordinates).
    pub fn outputs(&self, h: &Tensor) -> Result<Tensor, ModelError> {
        linear(
            h,
            self.var("out.w")?.as_tensor(),
            self.var("out.b")?.as_tensor(),
        )
        .ctx("output layer")
    }

    /// The sequence loss of a batch from its hidden states: masked mean cross-entropy of the true
    /// cluster, or masked mean squared coordinate error (one fused op, the private `head` module).
    pub fn loss(&self, h: &Tensor, batch: Batch) -> Result<Tensor, ModelError> {
        let ctx = "loss";
        let n = batch.t * batch.b;
        let op = HeadLoss {
            n,
            d: self.shape.hidden,
            out: self.shape.out_dim(),
            targets: batch.target,
            mask: batch.mask,
            cache: Default::default(),
        };
        h.apply_op3(
            self.var("out.w")?.as_tensor(),
            self.var("out.b")?.as_tensor(),
            op,
        )
        .ctx(ctx)
    }

    /// Fold a batch's statistics into the running averages (PyTorch: unbiased variance).
    pub fn update_bn(&mut self, bn: &BnBatch, momentum: f64) {
        let unbias = if bn.rows > 1 {
            bn.rows as f64 / (bn.rows as f64 - 1.0)
        } else {
            1.0
        };
        for (r, &m) in self.bn_mean.iter_mut().zip(&bn.mean) {
            *r = ((1.0 - momentum) * *r as f64 + momentum * m as f64) as f32;
        }
        for (r, &v) in self.bn_var.iter_mut().zip(&bn.var) {
            *r = ((1.0 - momentum) * *r as f64 + momentum * v as f64 * unbias) as f32;
        }
    }
}

fn poisoned() -> ModelError {
    ModelError::Tensor {
        context: "VarMap".into(),
        source: candle_core::Error::Msg("lock poisoned".into()),
    }
}
