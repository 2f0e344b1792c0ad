//! The network in candle: ResNet backbone, deconvolution blocks, regression head.
//!
//! Weights are drawn from a ChaCha stream (Kaiming-normal convolutions, PyTorch-style uniform
//! linear layers, BatchNorm 1 and 0), never from candle's global RNG, so a seed fixes the
//! model. BatchNorm is written out here: in training it normalises with the batch statistics
//! and returns them so that the caller can update the running statistics (kept as plain
//! vectors, saved with the weights); at inference it uses the running statistics.

use crate::config::Config;
use crate::error::{DeconvError, TensorCtx};
use candle_core::{Device, Tensor, Var};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

const BN_EPS: f64 = 1e-5;

#[derive(Debug, Clone, Copy)]
enum Init {
    /// Normal with this standard deviation.
    Normal(f64),
    Uniform(f64),
    Ones,
    Zeros,
}

/// One trainable tensor's description.
struct ParamSpec {
    name: String,
    shape: Vec<usize>,
    init: Init,
}

/// Names and shapes of every parameter and BatchNorm of a config with `dim` outputs.
pub(crate) struct Layout {
    params: Vec<ParamSpec>,
    /// BatchNorm name -> channels.
    bns: Vec<(String, usize)>,
}

impl Layout {
    fn conv(&mut self, name: &str, cout: usize, cin: usize, k: usize) {
        let std = (2.0 / (cout * k * k) as f64).sqrt();
        self.params.push(ParamSpec {
            name: format!("{name}.weight"),
            shape: vec![cout, cin, k, k],
            init: Init::Normal(std),
        });
    }
    fn bn(&mut self, name: &str, c: usize) {
        self.params.push(ParamSpec {
            name: format!("{name}.weight"),
            shape: vec![c],
            init: Init::Ones,
        });
        self.params.push(ParamSpec {
            name: format!("{name}.bias"),
            shape: vec![c],
            init: Init::Zeros,
        });
        self.bns.push((name.to_string(), c));
    }

    pub(crate) fn new(cfg: &Config, dim: usize) -> Layout {
        let mut l = Layout {
            params: Vec::new(),
            bns: Vec::new(),
        };
        l.conv("stem.conv", cfg.stem_channels, 3, cfg.stem_kernel);
        l.bn("stem.bn", cfg.stem_channels);
        let mut cin = cfg.stem_channels;
        for (s, (&blocks, &width)) in cfg.stage_blocks.iter().zip(&cfg.stage_channels).enumerate() {
            for b in 0..blocks {
                let stride = if s > 0 && b == 0 { 2 } else { 1 };
                let p = format!("layer{}.{b}", s + 1);
                let cout = if cfg.bottleneck { 4 * width } else { width };
                if cfg.bottleneck {
                    l.conv(&format!("{p}.conv1"), width, cin, 1);
                    l.bn(&format!("{p}.bn1"), width);
                    l.conv(&format!("{p}.conv2"), width, width, 3);
                    l.bn(&format!("{p}.bn2"), width);
                    l.conv(&format!("{p}.conv3"), cout, width, 1);
                    l.bn(&format!("{p}.bn3"), cout);
                } else {
                    l.conv(&format!("{p}.conv1"), width, cin, 3);
                    l.bn(&format!("{p}.bn1"), width);
                    l.conv(&format!("{p}.conv2"), width, width, 3);
                    l.bn(&format!("{p}.bn2"), width);
                }
                if stride != 1 || cin != cout {
                    l.conv(&format!("{p}.down"), cout, cin, 1);
                    l.bn(&format!("{p}.down_bn"), cout);
                }
                cin = cout;
            }
        }
        for d in 0..cfg.deconv_layers {
            let f = cfg.deconv_filters;
            // Transposed-convolution weights are [in, out, 4, 4]; each output pixel sums
            // cin * 4 taps (stride 2), which sets the Kaiming scale.
            let std = (2.0 / (cin * 4) as f64).sqrt();
            l.params.push(ParamSpec {
                name: format!("deconv{d}.weight"),
                shape: vec![cin, f, 4, 4],
                init: Init::Normal(std),
            });
            l.bn(&format!("deconv{d}.bn"), f);
            cin = f;
        }
        let u = 1.0 / (cin as f64).sqrt();
        l.params.push(ParamSpec {
            name: "head.conv.weight".into(),
            shape: vec![cfg.head_channels, cin, 1, 1],
            init: Init::Uniform(u),
        });
        l.params.push(ParamSpec {
            name: "head.conv.bias".into(),
            shape: vec![cfg.head_channels],
            init: Init::Zeros,
        });
        let flat = cfg.head_channels * cfg.head_grid * cfg.head_grid;
        let u = 1.0 / (flat as f64).sqrt();
        l.params.push(ParamSpec {
            name: "head.fc.weight".into(),
            shape: vec![dim, flat],
            init: Init::Uniform(u),
        });
        l.params.push(ParamSpec {
            name: "head.fc.bias".into(),
            shape: vec![dim],
            init: Init::Zeros,
        });
        l
    }

    pub(crate) fn parameter_count(&self) -> usize {
        self.params
            .iter()
            .map(|p| p.shape.iter().product::<usize>())
            .sum()
    }
}

/// Batch statistics of one BatchNorm in a training forward pass: (name, mean, biased var, n).
pub(crate) type BnBatch = (String, Tensor, Tensor, usize);

pub(crate) struct Net {
    pub cfg: Config,
    pub dim: usize,
    /// Parameters in layout order.
    pub names: Vec<String>,
    pub vars: BTreeMap<String, Var>,
    /// BatchNorm running (mean, var).
    pub running: BTreeMap<String, (Vec<f32>, Vec<f32>)>,
}

fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl Net {
    pub(crate) fn init(cfg: &Config, dim: usize, rng: &mut ChaCha8Rng) -> Result<Net, DeconvError> {
        let layout = Layout::new(cfg, dim);
        let mut tensors = BTreeMap::new();
        for p in &layout.params {
            let n: usize = p.shape.iter().product();
            let data: Vec<f32> = (0..n)
                .map(|_| match p.init {
                    Init::Normal(s) => (gaussian(rng) * s) as f32,
                    Init::Uniform(u) => ((rng.random::<f64>() * 2.0 - 1.0) * u) as f32,
                    Init::Ones => 1.0,
                    Init::Zeros => 0.0,
                })
                .collect();
            let t = Tensor::from_vec(data, p.shape.as_slice(), &Device::Cpu)
                .ctx("initialising weights")?;
            tensors.insert(p.name.clone(), t);
        }
        let running = layout
            .bns
            .iter()
            .map(|(n, c)| (n.clone(), (vec![0.0; *c], vec![1.0; *c])))
            .collect();
        Net::from_tensors(cfg, dim, tensors, running, Path::new("(initialisation)"))
    }

    /// Build from saved tensors, checking every name and shape against the layout.
    pub(crate) fn from_tensors(
        cfg: &Config,
        dim: usize,
        mut tensors: BTreeMap<String, Tensor>,
        running: BTreeMap<String, (Vec<f32>, Vec<f32>)>,
        path: &Path,
    ) -> Result<Net, DeconvError> {
        let layout = Layout::new(cfg, dim);
        let mut vars = BTreeMap::new();
        let mut names = Vec::new();
        for p in &layout.params {
            let t = tensors
                .remove(&p.name)
                .ok_or_else(|| DeconvError::artifact(path, format!("missing tensor {}", p.name)))?;
            if t.dims() != p.shape.as_slice() {
                return Err(DeconvError::artifact(
                    path,
                    format!(
                        "tensor {} has shape {:?}, expected {:?}",
                        p.name,
                        t.dims(),
                        p.shape
                    ),
                ));
            }
            let t = t.to_dtype(candle_core::DType::F32).ctx("loading weights")?;
            vars.insert(p.name.clone(), Var::from_tensor(&t).ctx("loading weights")?);
            names.push(p.name.clone());
        }
        for (n, c) in &layout.bns {
            match running.get(n) {
                Some((m, v)) if m.len() == *c && v.len() == *c => {}
                _ => {
                    return Err(DeconvError::artifact(
                        path,
                        format!("missing or misshapen running statistics of {n}"),
                    ))
                }
            }
        }
        Ok(Net {
            cfg: cfg.clone(),
            dim,
            names,
            vars,
            running,
        })
    }

    pub(crate) fn var_list(&self) -> Vec<Var> {
        self.names.iter().map(|n| self.vars[n].clone()).collect()
    }

    fn p(&self, name: &str) -> Result<&Tensor, DeconvError> {
        self.vars
            .get(name)
            .map(|v| v.as_tensor())
            .ok_or_else(|| DeconvError::Tensor {
                context: "forward".into(),
                source: candle_core::Error::Msg(format!("no parameter {name}")),
            })
    }

    fn bn(
        &self,
        x: &Tensor,
        name: &str,
        train: bool,
        stats: &mut Vec<BnBatch>,
    ) -> Result<Tensor, DeconvError> {
        let ctx = "batch norm";
        let c = x.dim(1).ctx(ctx)?;
        let w = self
            .p(&format!("{name}.weight"))?
            .reshape((1, c, 1, 1))
            .ctx(ctx)?;
        let b = self
            .p(&format!("{name}.bias"))?
            .reshape((1, c, 1, 1))
            .ctx(ctx)?;
        if train {
            let (n, _, h, wd) = x.dims4().ctx(ctx)?;
            let mean = x.mean_keepdim((0, 2, 3)).ctx(ctx)?;
            let xc = x.broadcast_sub(&mean).ctx(ctx)?;
            let var = xc.sqr().ctx(ctx)?.mean_keepdim((0, 2, 3)).ctx(ctx)?;
            let inv = (var.clone() + BN_EPS)
                .ctx(ctx)?
                .sqrt()
                .ctx(ctx)?
                .recip()
                .ctx(ctx)?;
            let y = xc
                .broadcast_mul(&inv.broadcast_mul(&w).ctx(ctx)?)
                .ctx(ctx)?
                .broadcast_add(&b)
                .ctx(ctx)?;
            stats.push((name.to_string(), mean.detach(), var.detach(), n * h * wd));
            Ok(y)
        } else {
            let (m, v) = &self.running[name];
            let scale: Vec<f32> = v
                .iter()
                .map(|&v| 1.0 / (v as f64 + BN_EPS).sqrt() as f32)
                .collect();
            let scale = Tensor::from_vec(scale, (1, c, 1, 1), &Device::Cpu)
                .ctx(ctx)?
                .mul(&w)
                .ctx(ctx)?;
            let mean = Tensor::from_slice(m, (1, c, 1, 1), &Device::Cpu).ctx(ctx)?;
            let shift = b.sub(&mean.mul(&scale).ctx(ctx)?).ctx(ctx)?;
            x.broadcast_mul(&scale)
                .ctx(ctx)?
                .broadcast_add(&shift)
                .ctx(ctx)
        }
    }

    fn conv(&self, x: &Tensor, name: &str, stride: usize) -> Result<Tensor, DeconvError> {
        let w = self.p(&format!("{name}.weight"))?;
        let k = w.dim(2).ctx("conv")?;
        x.conv2d(w, k / 2, stride, 1, 1).ctx(name)
    }

    /// Standardised 3J coordinates for a batch `x` of shape [N, 3, S, S]; in training also the
    /// batch statistics of every BatchNorm.
    pub(crate) fn forward(
        &self,
        x: &Tensor,
        train: bool,
    ) -> Result<(Tensor, Vec<BnBatch>), DeconvError> {
        let cfg = &self.cfg;
        let mut st = Vec::new();
        let mut h = self.conv(x, "stem.conv", 2)?;
        h = self.bn(&h, "stem.bn", train, &mut st)?.relu().ctx("relu")?;
        if cfg.stem_pool {
            h = h.max_pool2d(2).ctx("stem pool")?;
        }
        let mut cin = cfg.stem_channels;
        for (s, (&blocks, &width)) in cfg.stage_blocks.iter().zip(&cfg.stage_channels).enumerate() {
            for b in 0..blocks {
                let stride = if s > 0 && b == 0 { 2 } else { 1 };
                let p = format!("layer{}.{b}", s + 1);
                let cout = if cfg.bottleneck { 4 * width } else { width };
                let r = if cfg.bottleneck {
                    let r = self.conv(&h, &format!("{p}.conv1"), 1)?;
                    let r = self
                        .bn(&r, &format!("{p}.bn1"), train, &mut st)?
                        .relu()
                        .ctx("relu")?;
                    let r = self.conv(&r, &format!("{p}.conv2"), stride)?;
                    let r = self
                        .bn(&r, &format!("{p}.bn2"), train, &mut st)?
                        .relu()
                        .ctx("relu")?;
                    let r = self.conv(&r, &format!("{p}.conv3"), 1)?;
                    self.bn(&r, &format!("{p}.bn3"), train, &mut st)?
                } else {
                    let r = self.conv(&h, &format!("{p}.conv1"), stride)?;
                    let r = self
                        .bn(&r, &format!("{p}.bn1"), train, &mut st)?
                        .relu()
                        .ctx("relu")?;
                    let r = self.conv(&r, &format!("{p}.conv2"), 1)?;
                    self.bn(&r, &format!("{p}.bn2"), train, &mut st)?
                };
                let short = if stride != 1 || cin != cout {
                    let d = self.conv(&h, &format!("{p}.down"), stride)?;
                    self.bn(&d, &format!("{p}.down_bn"), train, &mut st)?
                } else {
                    h.clone()
                };
                h = (r + short).ctx("residual")?.relu().ctx("relu")?;
                cin = cout;
            }
        }
        for d in 0..cfg.deconv_layers {
            let w = self.p(&format!("deconv{d}.weight"))?;
            h = h.conv_transpose2d(w, 1, 0, 2, 1).ctx("deconvolution")?;
            h = self
                .bn(&h, &format!("deconv{d}.bn"), train, &mut st)?
                .relu()
                .ctx("relu")?;
        }
        let ctx = "head";
        let hw = self.p("head.conv.weight")?;
        let hb = self
            .p("head.conv.bias")?
            .reshape((1, cfg.head_channels, 1, 1))
            .ctx(ctx)?;
        h = h
            .conv2d(hw, 0, 1, 1, 1)
            .ctx(ctx)?
            .broadcast_add(&hb)
            .ctx(ctx)?;
        let size = h.dim(2).ctx(ctx)?;
        let pool = size / cfg.head_grid;
        if pool > 1 {
            h = h.avg_pool2d(pool).ctx(ctx)?;
        }
        let n = h.dim(0).ctx(ctx)?;
        let flat = h
            .reshape((n, cfg.head_channels * cfg.head_grid * cfg.head_grid))
            .ctx(ctx)?;
        let out = flat
            .matmul(&self.p("head.fc.weight")?.t().ctx(ctx)?)
            .ctx(ctx)?
            .broadcast_add(self.p("head.fc.bias")?)
            .ctx(ctx)?;
        Ok((out, st))
    }

    /// Fold a training step's batch statistics into the running statistics.
    pub(crate) fn update_bn(&mut self, stats: &[BnBatch]) -> Result<(), DeconvError> {
        let m = self.cfg.bn_momentum as f32;
        for (name, mean, var, n) in stats {
            let mean = mean
                .flatten_all()
                .ctx("bn stats")?
                .to_vec1::<f32>()
                .ctx("bn stats")?;
            let var = var
                .flatten_all()
                .ctx("bn stats")?
                .to_vec1::<f32>()
                .ctx("bn stats")?;
            let unbias = if *n > 1 {
                *n as f32 / (*n as f32 - 1.0)
            } else {
                1.0
            };
            if let Some((rm, rv)) = self.running.get_mut(name) {
                for i in 0..rm.len() {
                    rm[i] = (1.0 - m) * rm[i] + m * mean[i];
                    rv[i] = (1.0 - m) * rv[i] + m * var[i] * unbias;
                }
            }
        }
        Ok(())
    }

    /// Every tensor to save: parameters and `<bn>.running_mean` / `<bn>.running_var`.
    pub(crate) fn tensors(&self) -> Result<Vec<(String, Tensor)>, DeconvError> {
        let mut v = Vec::new();
        for n in &self.names {
            v.push((n.clone(), self.vars[n].as_tensor().clone()));
        }
        for (n, (m, r)) in &self.running {
            v.push((
                format!("{n}.running_mean"),
                Tensor::from_slice(m, m.len(), &Device::Cpu).ctx("saving")?,
            ));
            v.push((
                format!("{n}.running_var"),
                Tensor::from_slice(r, r.len(), &Device::Cpu).ctx("saving")?,
            ));
        }
        Ok(v)
    }

    /// Inverse of [`Net::tensors`].
    pub(crate) fn from_saved(
        cfg: &Config,
        dim: usize,
        mut t: BTreeMap<String, Tensor>,
        path: &Path,
    ) -> Result<Net, DeconvError> {
        let layout = Layout::new(cfg, dim);
        let mut running = BTreeMap::new();
        for (n, _) in &layout.bns {
            let mut get = |suffix: &str| -> Result<Vec<f32>, DeconvError> {
                let key = format!("{n}.{suffix}");
                let x = t
                    .remove(&key)
                    .ok_or_else(|| DeconvError::artifact(path, format!("missing tensor {key}")))?;
                x.to_dtype(candle_core::DType::F32)
                    .and_then(|x| x.flatten_all())
                    .and_then(|x| x.to_vec1::<f32>())
                    .map_err(|e| DeconvError::artifact(path, format!("tensor {key}: {e}")))
            };
            let m = get("running_mean")?;
            let v = get("running_var")?;
            running.insert(n.clone(), (m, v));
        }
        Net::from_tensors(cfg, dim, t, running, path)
    }
}

use std::path::Path;
