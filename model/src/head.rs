//! The output layer and the sequence loss as one candle op.
//!
//! Input h [N, D] (the top LSTM layer's states, N = T*B), W [O, D], b [O]; output the scalar
//! loss. Classification: mean over the unmasked frames of -log softmax(W h + b)[target];
//! regression: mean over the unmasked frames of the mean squared coordinate error. The
//! targets and the mask live in the op. Fused for the same reason as [`crate::lstm`]: the
//! logits of the paper's configuration are 16k x 700 numbers, and candle's elementwise ops of
//! that size would each go through its spinning thread pool.

use crate::lstm::matmul;
use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};

type CResult<T> = candle_core::Result<T>;

fn msg(s: impl Into<String>) -> candle_core::Error {
    candle_core::Error::Msg(s.into())
}

pub enum Targets {
    /// One cluster id per frame.
    Clusters(Vec<u32>),
    /// `out` coordinates per frame.
    Coords(Vec<f32>),
}

pub struct HeadLoss {
    pub n: usize,
    pub d: usize,
    pub out: usize,
    pub targets: Targets,
    /// 1 for frames that count.
    pub mask: Vec<f32>,
    /// d loss / d outputs from the forward pass, taken by the backward pass (which would
    /// otherwise repeat the output product and the softmax).
    pub cache: std::sync::Mutex<Option<Vec<f32>>>,
}

impl HeadLoss {
    fn count(&self) -> f64 {
        self.mask.iter().map(|&m| m as f64).sum::<f64>().max(1.0)
    }

    fn check(&self) -> CResult<()> {
        let ok = self.mask.len() == self.n
            && match &self.targets {
                Targets::Clusters(t) => {
                    t.len() == self.n && t.iter().all(|&c| (c as usize) < self.out)
                }
                Targets::Coords(t) => t.len() == self.n * self.out,
            };
        if ok {
            Ok(())
        } else {
            Err(msg("head: targets or mask do not match the batch"))
        }
    }

    /// Outputs [N, O] = h W^T + b.
    fn outputs(&self, h: &[f32], w: &[f32], b: &[f32]) -> CResult<Vec<f32>> {
        let mut y = vec![0.0f32; self.n * self.out];
        for row in y.chunks_exact_mut(self.out) {
            row.copy_from_slice(b);
        }
        matmul(
            self.n, self.out, self.d, &mut y, true, h, self.d, 1, w, 1, self.d,
        )?;
        Ok(y)
    }

    /// The loss and d loss / d outputs. Rows in parallel, each row's loss kept apart and the
    /// total summed in row order, so the thread count does not change a bit of it.
    fn loss_and_grad(&self, y: &[f32]) -> (f64, Vec<f32>) {
        use rayon::prelude::*;
        const ROWS_PER_TASK: usize = 256;
        let o = self.out;
        let inv = 1.0 / self.count();
        let mut grad = vec![0.0f32; y.len()];
        let mut row_loss = vec![0.0f64; self.n];
        y.par_chunks(o * ROWS_PER_TASK)
            .zip(grad.par_chunks_mut(o * ROWS_PER_TASK))
            .zip(row_loss.par_chunks_mut(ROWS_PER_TASK))
            .enumerate()
            .for_each(|(task, ((rows, grads), losses))| {
                for (i, ((row, g), loss)) in rows
                    .chunks_exact(o)
                    .zip(grads.chunks_exact_mut(o))
                    .zip(losses.iter_mut())
                    .enumerate()
                {
                    let r = task * ROWS_PER_TASK + i;
                    *loss = self.row_loss_and_grad(r, row, g, inv);
                }
            });
        (row_loss.iter().sum::<f64>() * inv, grad)
    }

    /// One row's (mask-weighted) loss; its gradient, already divided by the frame count, into `g`.
    fn row_loss_and_grad(&self, r: usize, row: &[f32], g: &mut [f32], inv: f64) -> f64 {
        let o = self.out;
        let m = self.mask[r] as f64;
        if m == 0.0 {
            return 0.0;
        }
        match &self.targets {
            Targets::Clusters(t) => {
                let target = t[r] as usize;
                let max = row.iter().fold(f32::NEG_INFINITY, |a, &v| a.max(v)) as f64;
                // e^(v - max) once per logit: kept in g, then scaled into the softmax
                let mut sum = 0.0f64;
                for (gk, &v) in g.iter_mut().zip(row) {
                    let e = (v as f64 - max).exp();
                    sum += e;
                    *gk = e as f32;
                }
                let lse = max + sum.ln();
                let scale = m * inv / sum;
                for gk in g.iter_mut() {
                    *gk = (*gk as f64 * scale) as f32;
                }
                // the target's (p - 1) in f64 from its exact exponential: p can be close to 1
                let p_target = (row[target] as f64 - max).exp() / sum;
                g[target] = (m * inv * (p_target - 1.0)) as f32;
                m * (lse - row[target] as f64)
            }
            Targets::Coords(t) => {
                let tr = &t[r * o..(r + 1) * o];
                let mut se = 0.0f64;
                for k in 0..o {
                    let e = row[k] as f64 - tr[k] as f64;
                    se += e * e;
                    g[k] = (m * inv * 2.0 * e / o as f64) as f32;
                }
                m * se / o as f64
            }
        }
    }
}

fn slice<'a>(s: &'a CpuStorage, l: &Layout, len: usize, what: &str) -> CResult<&'a [f32]> {
    let v = match s {
        CpuStorage::F32(v) => v.as_slice(),
        _ => return Err(msg(format!("head: {what} must be f32"))),
    };
    let (start, end) = l
        .contiguous_offsets()
        .ok_or_else(|| msg(format!("head: {what} must be contiguous")))?;
    if end - start != len {
        return Err(msg(format!(
            "head: {what} has {} values, expected {len}",
            end - start
        )));
    }
    Ok(&v[start..end])
}

impl CustomOp3 for HeadLoss {
    fn name(&self) -> &'static str {
        "head-loss"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> CResult<(CpuStorage, Shape)> {
        self.check()?;
        let h = slice(s1, l1, self.n * self.d, "h")?;
        let w = slice(s2, l2, self.out * self.d, "w")?;
        let b = slice(s3, l3, self.out, "b")?;
        let y = self.outputs(h, w, b)?;
        let (loss, dy) = self.loss_and_grad(&y);
        if let Ok(mut c) = self.cache.lock() {
            *c = Some(dy);
        }
        Ok((CpuStorage::F32(vec![loss as f32]), Shape::from(())))
    }

    fn bwd(
        &self,
        h: &Tensor,
        w: &Tensor,
        b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> CResult<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (n, d, o) = (self.n, self.d, self.out);
        let hv = h.flatten_all()?.to_vec1::<f32>()?;
        let wv = w.flatten_all()?.to_vec1::<f32>()?;
        let g = grad
            .flatten_all()?
            .to_vec1::<f32>()?
            .first()
            .copied()
            .unwrap_or(0.0);
        let cached = self.cache.lock().ok().and_then(|mut c| c.take());
        let mut dy = match cached {
            Some(dy) => dy,
            None => {
                self.loss_and_grad(&self.outputs(&hv, &wv, &b.flatten_all()?.to_vec1::<f32>()?)?)
                    .1
            }
        };
        if g != 1.0 {
            dy.iter_mut().for_each(|v| *v *= g);
        }
        // dh = dy W, dW = dy^T h, db = column sums of dy
        let mut dh = vec![0.0f32; n * d];
        matmul(n, d, o, &mut dh, false, &dy, o, 1, &wv, d, 1)?;
        let mut dw = vec![0.0f32; o * d];
        matmul(o, d, n, &mut dw, false, &dy, 1, o, &hv, d, 1)?;
        let mut db = vec![0.0f32; o];
        for row in dy.chunks_exact(o) {
            for (a, v) in db.iter_mut().zip(row) {
                *a += v;
            }
        }
        let dev = h.device();
        Ok((
            Some(Tensor::from_vec(dh, (n, d), dev)?),
            Some(Tensor::from_vec(dw, (o, d), dev)?),
            Some(Tensor::from_vec(db, o, dev)?),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn vals(n: usize, s: u64) -> Vec<f32> {
        (0..n)
            .map(|i| (((i as u64 * 2654435761 + s * 97) % 1000) as f32 / 500.0 - 1.0) * 0.8)
            .collect()
    }

    #[test]
    fn fused_head_matches_autograd() {
        let (n, d, o) = (9usize, 4usize, 6usize);
        let dev = Device::Cpu;
        let mask: Vec<f32> = (0..n).map(|i| if i % 4 == 3 { 0.0 } else { 1.0 }).collect();
        let count = mask.iter().sum::<f32>() as f64;
        for regress in [false, true] {
            let h = Var::from_vec(vals(n * d, 1), (n, d), &dev).unwrap();
            let w = Var::from_vec(vals(o * d, 2), (o, d), &dev).unwrap();
            let b = Var::from_vec(vals(o, 3), o, &dev).unwrap();
            let mt = Tensor::from_vec(mask.clone(), n, &dev).unwrap();
            let y = h
                .as_tensor()
                .matmul(&w.as_tensor().t().unwrap())
                .unwrap()
                .broadcast_add(b.as_tensor())
                .unwrap();
            let (targets, reference) = if regress {
                let t = vals(n * o, 5);
                let tt = Tensor::from_vec(t.clone(), (n, o), &dev).unwrap();
                let per = (&y - &tt)
                    .unwrap()
                    .sqr()
                    .unwrap()
                    .mean_keepdim(1)
                    .unwrap()
                    .squeeze(1)
                    .unwrap();
                (Targets::Coords(t), per)
            } else {
                let t: Vec<u32> = (0..n as u32).map(|i| (i * 5) % o as u32).collect();
                let idx = Tensor::from_vec(t.clone(), (n, 1), &dev).unwrap();
                let lp = candle_nn::ops::log_softmax(&y, 1).unwrap();
                (
                    Targets::Clusters(t),
                    lp.gather(&idx, 1)
                        .unwrap()
                        .squeeze(1)
                        .unwrap()
                        .neg()
                        .unwrap(),
                )
            };
            let reference = (reference * &mt)
                .unwrap()
                .sum_all()
                .unwrap()
                .affine(1.0 / count, 0.0)
                .unwrap();
            let op = HeadLoss {
                n,
                d,
                out: o,
                targets,
                mask: mask.clone(),
                cache: Default::default(),
            };
            let ours = h
                .as_tensor()
                .apply_op3(w.as_tensor(), b.as_tensor(), op)
                .unwrap();
            let (a, r) = (
                ours.to_scalar::<f32>().unwrap(),
                reference.to_scalar::<f32>().unwrap(),
            );
            assert!((a - r).abs() < 1e-5, "loss {a} vs {r}");
            let g1 = ours.backward().unwrap();
            let g2 = reference.backward().unwrap();
            for v in [&h, &w, &b] {
                let diff = (g1.get(v.as_tensor()).unwrap() - g2.get(v.as_tensor()).unwrap())
                    .unwrap()
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(diff < 1e-5, "regress={regress}: gradient differs by {diff}");
            }
        }
    }
}
