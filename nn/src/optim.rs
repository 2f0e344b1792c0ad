//! Adam on plain vectors, shared by the You2Me model and DeconvNet: the parameters' master
//! copies live here and are written into the candle variables after each step, and the
//! moments are plain vectors so checkpoints can save them.

use crate::error::{NnError, TensorCtx};
use candle_core::{backprop::GradStore, Device, Tensor, Var};

/// The optimiser's constants.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamSettings {
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Clip the global gradient norm to this value (0 = no clipping).
    pub clip_grad_norm: f64,
}

/// Adam on plain vectors: the parameters' master copies live here and are written into the
/// candle variables after each step (a handful of large elementwise candle ops per parameter
/// would cost more than the update itself).
pub struct Adam {
    pub vars: Vec<Var>,
    pub shapes: Vec<Vec<usize>>,
    pub params: Vec<Vec<f32>>,
    pub m: Vec<Vec<f32>>,
    pub v: Vec<Vec<f32>>,
    pub step: u64,
}

impl Adam {
    pub fn new(vars: Vec<Var>) -> Result<Adam, NnError> {
        let ctx = "optimiser state";
        let mut params = Vec::new();
        let mut shapes = Vec::new();
        for v in &vars {
            params.push(
                v.as_tensor()
                    .flatten_all()
                    .ctx(ctx)?
                    .to_vec1::<f32>()
                    .ctx(ctx)?,
            );
            shapes.push(v.as_tensor().dims().to_vec());
        }
        let m: Vec<Vec<f32>> = params.iter().map(|p| vec![0.0; p.len()]).collect();
        let v = m.clone();
        Ok(Adam {
            vars,
            shapes,
            params,
            m,
            v,
            step: 0,
        })
    }

    /// One update; returns the gradient norm before clipping.
    pub fn step(&mut self, grads: &GradStore, lr: f64, cfg: &AdamSettings) -> Result<f64, NnError> {
        let ctx = "optimiser step";
        let mut gs: Vec<Option<Vec<f32>>> = Vec::with_capacity(self.vars.len());
        for v in &self.vars {
            gs.push(match grads.get(v.as_tensor()) {
                Some(g) => Some(g.flatten_all().ctx(ctx)?.to_vec1::<f32>().ctx(ctx)?),
                None => None,
            });
        }
        let sq: f64 = gs
            .iter()
            .flatten()
            .map(|g| g.iter().map(|&x| x as f64 * x as f64).sum::<f64>())
            .sum();
        let norm = sq.sqrt();
        if !norm.is_finite() {
            return Err(NnError::Tensor {
                context: ctx.into(),
                source: candle_core::Error::Msg(
                    "the gradient is not finite (training diverged); lower `lr`".into(),
                ),
            });
        }
        let scale = if cfg.clip_grad_norm > 0.0 && norm > cfg.clip_grad_norm {
            cfg.clip_grad_norm / norm
        } else {
            1.0
        };
        self.step += 1;
        let (b1, b2) = (cfg.beta1, cfg.beta2);
        let e = self.step.min(i32::MAX as u64) as i32;
        let (bc1, bc2) = (1.0 - b1.powi(e), 1.0 - b2.powi(e));
        let (b1f, b2f, eps) = (b1 as f32, b2 as f32, cfg.eps as f32);
        let step_size = (lr / bc1) as f32;
        let inv_bc2 = (1.0 / bc2) as f32;
        let scale = scale as f32;
        for (i, g) in gs.into_iter().enumerate() {
            let Some(g) = g else { continue };
            let (p, m, v) = (&mut self.params[i], &mut self.m[i], &mut self.v[i]);
            for k in 0..p.len() {
                let gk = g[k] * scale;
                m[k] = b1f * m[k] + (1.0 - b1f) * gk;
                v[k] = b2f * v[k] + (1.0 - b2f) * gk * gk;
                p[k] -= step_size * m[k] / ((v[k] * inv_bc2).sqrt() + eps);
            }
            let t = Tensor::from_slice(p, self.shapes[i].as_slice(), &Device::Cpu).ctx(ctx)?;
            self.vars[i].set(&t).ctx(ctx)?;
        }
        Ok(norm)
    }

    pub fn moments(&self, i: usize) -> Result<(Tensor, Tensor), NnError> {
        let s = self.shapes[i].as_slice();
        Ok((
            Tensor::from_slice(&self.m[i], s, &Device::Cpu).ctx("saving optimiser state")?,
            Tensor::from_slice(&self.v[i], s, &Device::Cpu).ctx("saving optimiser state")?,
        ))
    }
}
