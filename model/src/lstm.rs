//! One LSTM layer over a whole window, input projection included, as a single candle op with a
//! hand-written backpropagation through time.
//!
//! Why one op: composed from candle's elementwise ops a layer costs about fifteen graph nodes
//! per frame, and at 2 layers x 512 frames the per-node overhead dominated training (and the
//! recursive backward walk needed a deep stack). And why the projection is inside: candle runs
//! every elementwise op of 64K elements or more (gradient accumulations included) on its own
//! spinning thread pool, which stalls whenever the cores are busy (a second network training
//! beside this one, other tests); with the gate pre-activations and the cell states kept inside
//! the op, no tensor of the small preset's graph reaches that size.
//!
//! Inputs: `x` [T*B, Ix] (differentiable; rows time-major, row t*B + b), `w_ih` [4D, Is + Ix]
//! whose first Is columns act on `stat` [T*B, Is], data owned by the op (m_t and o_t, which
//! need no gradient), and `w_hh_b` [4D, D + 1 (+ K)] = (W_hh | bias (| table)). Gates in
//! PyTorch order (i, f, g, o). Output: the hidden states h [T, B, D]. The forward pass caches
//! the cell states and activated gates for the backward pass.
//!
//! The table: the first layer's input includes z_t, the embedding of the previous frame's
//! cluster, which is row `prev_t` of E [K, E]. Its part of the gates, W_z z_t, is column
//! `prev_t` of the table W_z E^T [4D, K], which the caller computes (a product over K rows
//! instead of T*B) and the op adds row by row; its gradient is the sum of the gate gradients
//! of the frames that had each cluster before them. At the paper size that takes 48 of the
//! upper network's 470 GFLOP per step away (the embedding's columns in the input product,
//! its gradient and the weight gradient) for 2 GFLOP of table products.
//!
//! Every matrix product goes through `gemm`, the kernel candle itself uses.

use candle_core::{CpuStorage, CustomOp3, Layout, Shape, Tensor};
use std::sync::{Arc, Mutex};

type CResult<T> = candle_core::Result<T>;

fn msg(s: impl Into<String>) -> candle_core::Error {
    candle_core::Error::Msg(s.into())
}

/// Threads for this module's products: rayon's pool, which the gate loops use too. Not
/// candle's count: the CLI sets `CANDLE_NUM_THREADS=1` because candle's own pool spin-waits
/// (slower for small networks: the DeconvNet bench compares both), and following it left
/// the LSTM's products, most of a training step, on one core.
pub fn threads() -> usize {
    rayon::current_num_threads()
}

/// C[m x n] (row-major, contiguous) = (accumulate ? C : 0) + A[m x k] B[k x n], A and B given
/// by element strides. Bounds are checked before the unchecked kernel runs.
#[allow(clippy::too_many_arguments)]
pub fn matmul(
    m: usize,
    n: usize,
    k: usize,
    c: &mut [f32],
    accumulate: bool,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    b_cs: usize,
) -> CResult<()> {
    let threads = threads();
    let par = if threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    matmul_with(par, m, n, k, c, accumulate, a, a_rs, a_cs, b, b_rs, b_cs)
}

/// [`matmul`] with the given parallelism (`None`: on the calling thread only).
#[allow(clippy::too_many_arguments)]
fn matmul_with(
    par: gemm::Parallelism,
    m: usize,
    n: usize,
    k: usize,
    c: &mut [f32],
    accumulate: bool,
    a: &[f32],
    a_rs: usize,
    a_cs: usize,
    b: &[f32],
    b_rs: usize,
    b_cs: usize,
) -> CResult<()> {
    if m == 0 || n == 0 {
        return Ok(());
    }
    if k == 0 {
        if !accumulate {
            c[..m * n].fill(0.0);
        }
        return Ok(());
    }
    let last = |rs: usize, cs: usize, r: usize, cc: usize| (r - 1) * rs + (cc - 1) * cs;
    if c.len() < m * n || a.len() <= last(a_rs, a_cs, m, k) || b.len() <= last(b_rs, b_cs, k, n) {
        return Err(msg("lstm: matrix product out of bounds"));
    }
    // SAFETY: every index the kernel touches lies within the slices (checked above); the
    // destination does not alias the inputs (distinct borrows).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            c.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs as isize,
            a_rs as isize,
            b.as_ptr(),
            b_cs as isize,
            b_rs as isize,
            1.0f32,
            1.0f32,
            false,
            false,
            false,
            par,
        );
    }
    Ok(())
}

/// The layer op; sizes are checked against the input shapes.
pub struct LstmLayer {
    pub t: usize,
    pub b: usize,
    pub d: usize,
    /// Non-differentiable input columns, [T*B, stat_cols] (empty when `stat_cols` = 0).
    pub stat: Arc<Vec<f32>>,
    pub stat_cols: usize,
    /// The previous frame's cluster of every row, when `w_hh_b` carries the table.
    pub clusters: Option<Clusters>,
    /// (y [T*B, 6D] = h | c | i | f | g | o) of the last forward pass.
    cache: Mutex<Option<Vec<f32>>>,
}

/// The previous frame's cluster of every row [T*B] and the number of clusters K.
pub struct Clusters {
    pub ids: Arc<Vec<u32>>,
    pub k: usize,
}

impl LstmLayer {
    pub fn new(
        t: usize,
        b: usize,
        d: usize,
        stat: Arc<Vec<f32>>,
        stat_cols: usize,
        clusters: Option<Clusters>,
    ) -> LstmLayer {
        LstmLayer {
            t,
            b,
            d,
            stat,
            stat_cols,
            clusters,
            cache: Mutex::new(None),
        }
    }

    /// The rows (stat | x) [T*B, Is + Ix]: one product over both parts instead of two, since
    /// at T*B = 16384 rows a product with Is = 185 columns ran at half the speed of one
    /// with 697 (its output, 128 MB, is written per pass whatever the depth).
    fn joined<'a>(&self, x: &'a [f32], xcols: usize) -> std::borrow::Cow<'a, [f32]> {
        if self.stat_cols == 0 {
            return std::borrow::Cow::Borrowed(x);
        }
        if xcols == 0 {
            return std::borrow::Cow::Owned(self.stat.to_vec());
        }
        let cols = self.stat_cols + xcols;
        let mut out = Vec::with_capacity(self.t * self.b * cols);
        for (s, xr) in self
            .stat
            .chunks_exact(self.stat_cols)
            .zip(x.chunks_exact(xcols))
        {
            out.extend_from_slice(s);
            out.extend_from_slice(xr);
        }
        std::borrow::Cow::Owned(out)
    }

    /// Columns of the table in `w_hh_b` (0 without one).
    fn table_cols(&self) -> usize {
        self.clusters.as_ref().map_or(0, |c| c.k)
    }

    /// xp [T*B, 4D] = (stat | x) W_ih^T (+ the table's row of each frame's previous cluster;
    /// the bias is added in the recurrence).
    fn project(&self, x: &[f32], xcols: usize, w_ih: &[f32], table: &[f32]) -> CResult<Vec<f32>> {
        use rayon::prelude::*;
        let rows = self.t * self.b;
        let g4 = 4 * self.d;
        let cols = self.stat_cols + xcols;
        let input = self.joined(x, xcols);
        let mut xp = vec![0.0f32; rows * g4];
        matmul(
            rows, g4, cols, &mut xp, false, &input, cols, 1, w_ih, 1, cols,
        )?;
        if let Some(c) = &self.clusters {
            xp.par_chunks_mut(g4)
                .zip(c.ids.par_iter())
                .for_each(|(row, &id)| {
                    let add = &table[id as usize * g4..(id as usize + 1) * g4];
                    for (v, a) in row.iter_mut().zip(add) {
                        *v += a;
                    }
                });
        }
        Ok(xp)
    }
}

fn slice<'a>(s: &'a CpuStorage, l: &Layout, len: usize, what: &str) -> CResult<&'a [f32]> {
    let v = match s {
        CpuStorage::F32(v) => v.as_slice(),
        _ => return Err(msg(format!("lstm: {what} must be f32"))),
    };
    let (start, end) = l
        .contiguous_offsets()
        .ok_or_else(|| msg(format!("lstm: {what} must be contiguous")))?;
    if end - start != len {
        return Err(msg(format!(
            "lstm: {what} has {} values, expected {len}",
            end - start
        )));
    }
    Ok(&v[start..end])
}

/// W_hh [4D, D], the bias [4D] and the table transposed, [K, 4D], from (W_hh | bias | table)
/// [4D, D + 1 + K].
fn split_whb(whb: &[f32], d: usize, k: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let g4 = 4 * d;
    let mut w = Vec::with_capacity(g4 * d);
    let mut b = Vec::with_capacity(g4);
    let mut table = vec![0.0f32; k * g4];
    for (g, row) in whb.chunks_exact(d + 1 + k).enumerate() {
        w.extend_from_slice(&row[..d]);
        b.push(row[d]);
        for (kk, v) in row[d + 1..].iter().enumerate() {
            table[kk * g4 + g] = *v;
        }
    }
    (w, b, table)
}

/// Batch items per part of the recurrence. Each part runs all T frames on one thread with its
/// own serial products, so the parts need no synchronisation per frame; before, each frame's
/// product and gate loop were split over the threads, twice per frame and layer. Measured on
/// 2 cores at the paper size: a 16 x 2048 x 512 product per thread runs at 190-210 GFLOP/s
/// together, a 32-row one split by gemm at 158. The size is fixed rather than derived from the
/// thread count so that every machine sums in the same order and a seed gives the same model.
const ITEMS_PER_PART: usize = if cfg!(test) { 2 } else { 16 };

/// Each part's rows of every frame: `rows` [T*B, cols] time-major, split into one list per
/// part of T slices of `len` rows (the parts of a frame are contiguous).
fn parts_of(rows: &mut [f32], t: usize, b: usize, cols: usize) -> Vec<(usize, Vec<&mut [f32]>)> {
    let starts: Vec<usize> = (0..b).step_by(ITEMS_PER_PART).collect();
    let mut parts: Vec<(usize, Vec<&mut [f32]>)> =
        starts.iter().map(|&s| (s, Vec::with_capacity(t))).collect();
    for frame in rows.chunks_exact_mut(b * cols).take(t) {
        let mut rest = frame;
        for (start, list) in parts.iter_mut() {
            let len = ITEMS_PER_PART.min(b - *start);
            let (mine, tail) = rest.split_at_mut(len * cols);
            list.push(mine);
            rest = tail;
        }
    }
    parts
}

/// The recurrence. `xp` [T*B, 4D], `w` [4D, D], `bias` [4D]; returns [T*B, 6D].
pub fn forward(
    xp: &[f32],
    w: &[f32],
    bias: &[f32],
    t: usize,
    b: usize,
    d: usize,
) -> CResult<Vec<f32>> {
    use rayon::prelude::*;
    let g4 = 4 * d;
    let w6 = 6 * d;
    if xp.len() != t * b * g4 || w.len() != g4 * d || bias.len() != g4 {
        return Err(msg("lstm: forward sizes do not match"));
    }
    // W^T [D, 4D], made once per window: the per-frame product h_{t-1} W^T then reads its
    // right-hand side row-major, which gemm packs much faster at B = 32 rows than the strided W.
    let mut wt = vec![0.0f32; d * g4];
    for (r, row) in w.chunks_exact(d).enumerate() {
        for (c, v) in row.iter().enumerate() {
            wt[c * g4 + r] = *v;
        }
    }
    let mut y = vec![0.0f32; t * b * w6];
    parts_of(&mut y, t, b, w6).into_par_iter().try_for_each(
        |(start, mut frames)| -> CResult<()> {
            let len = frames.first().map_or(0, |f| f.len() / w6);
            let mut g = vec![0.0f32; len * g4];
            let zeros = vec![0.0f32; d];
            for step in 0..frames.len() {
                let first = (step * b + start) * g4;
                g.copy_from_slice(&xp[first..first + len * g4]);
                for row in g.chunks_exact_mut(g4) {
                    for (x, bb) in row.iter_mut().zip(bias) {
                        *x += bb;
                    }
                }
                let (done, rest) = frames.split_at_mut(step);
                let prev: Option<&[f32]> = done.last().map(|p| &**p);
                if let Some(prev) = prev {
                    // g += h_{t-1} W^T: h rows of the previous frame sit at stride 6D.
                    matmul_with(
                        gemm::Parallelism::None,
                        len,
                        g4,
                        d,
                        &mut g,
                        true,
                        prev,
                        w6,
                        1,
                        &wt,
                        g4,
                        1,
                    )?;
                }
                for (k, (row, gr)) in rest[0]
                    .chunks_exact_mut(w6)
                    .zip(g.chunks_exact_mut(g4))
                    .enumerate()
                {
                    let c_prev = prev.map_or(&zeros[..], |p| &p[k * w6 + d..k * w6 + 2 * d]);
                    // y row = h | c | i f g o
                    let (hc, acts) = row.split_at_mut(2 * d);
                    let (h, c) = hc.split_at_mut(d);
                    c.copy_from_slice(c_prev);
                    crate::cell::forward(gr, c, h);
                    acts.copy_from_slice(gr);
                }
            }
            Ok(())
        },
    )?;
    Ok(y)
}

/// BPTT. `y` is the forward output, `dh_out` [T*B, D] the gradient of the layer's outputs h
/// (the cell states are not outputs). Returns (d xp [T*B, 4D], d w [4D, D], d bias [4D]).
pub fn backward(
    y: &[f32],
    dh_out: &[f32],
    w: &[f32],
    t: usize,
    b: usize,
    d: usize,
) -> CResult<(Vec<f32>, Vec<f32>, Vec<f32>)> {
    use rayon::prelude::*;
    let g4 = 4 * d;
    let w6 = 6 * d;
    if y.len() != t * b * w6 || dh_out.len() != t * b * d || w.len() != g4 * d {
        return Err(msg("lstm: backward sizes do not match"));
    }
    let mut dxp = vec![0.0f32; t * b * g4];
    parts_of(&mut dxp, t, b, g4).into_par_iter().try_for_each(
        |(start, mut frames)| -> CResult<()> {
            let len = frames.first().map_or(0, |f| f.len() / g4);
            let mut dh_next = vec![0.0f32; len * d];
            let mut dc_next = vec![0.0f32; len * d];
            let mut dh = vec![0.0f32; d];
            let zeros = vec![0.0f32; d];
            for step in (0..frames.len()).rev() {
                let rows = &y[(step * b + start) * w6..(step * b + start + len) * w6];
                let prev = (step > 0).then(|| {
                    &y[((step - 1) * b + start) * w6..((step - 1) * b + start + len) * w6]
                });
                let dho = &dh_out[(step * b + start) * d..(step * b + start + len) * d];
                let dg_step = &mut *frames[step];
                for (k, (dg, dcn)) in dg_step
                    .chunks_exact_mut(g4)
                    .zip(dc_next.chunks_exact_mut(d))
                    .enumerate()
                {
                    let row = &rows[k * w6..(k + 1) * w6];
                    let c_prev = prev.map_or(&zeros[..], |p| &p[k * w6 + d..k * w6 + 2 * d]);
                    for ((t, a), b) in dh
                        .iter_mut()
                        .zip(&dho[k * d..(k + 1) * d])
                        .zip(&dh_next[k * d..(k + 1) * d])
                    {
                        *t = a + b;
                    }
                    crate::cell::backward(&row[2 * d..], &row[d..2 * d], c_prev, &dh, dcn, dg);
                }
                if step > 0 {
                    // dh_{t-1} = dG_t W
                    matmul_with(
                        gemm::Parallelism::None,
                        len,
                        d,
                        g4,
                        &mut dh_next,
                        false,
                        dg_step,
                        g4,
                        1,
                        w,
                        d,
                        1,
                    )?;
                }
            }
            Ok(())
        },
    )?;
    // dW = sum_t dG_t^T h_{t-1}, as one product over frames 1..T.
    let mut dw = vec![0.0f32; g4 * d];
    if t > 1 {
        let rows = (t - 1) * b;
        matmul(g4, d, rows, &mut dw, false, &dxp[b * g4..], 1, g4, y, w6, 1)?;
    }
    let mut db = vec![0.0f32; g4];
    for row in dxp.chunks_exact(g4) {
        for (a, v) in db.iter_mut().zip(row) {
            *a += v;
        }
    }
    Ok((dxp, dw, db))
}

impl CustomOp3 for LstmLayer {
    fn name(&self) -> &'static str {
        "lstm-layer"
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
        let (t, b, d) = (self.t, self.b, self.d);
        let rows = t * b;
        let xd = l1.shape().dims();
        let xcols = if xd.len() == 2 && xd[0] == rows {
            xd[1]
        } else {
            usize::MAX
        };
        let cols = self.stat_cols.wrapping_add(xcols);
        let k = self.table_cols();
        if xcols == usize::MAX
            || l2.shape().dims() != [4 * d, cols]
            || l3.shape().dims() != [4 * d, d + 1 + k]
            || self.stat.len() != rows * self.stat_cols
        {
            return Err(msg(format!(
                "lstm: shapes {:?}, {:?}, {:?} (+{} static columns) do not match T={t} B={b} D={d}",
                l1.shape(),
                l2.shape(),
                l3.shape(),
                self.stat_cols
            )));
        }
        let x = slice(s1, l1, rows * xcols, "input")?;
        let w_ih = slice(s2, l2, 4 * d * cols, "w_ih")?;
        let whb = slice(s3, l3, 4 * d * (d + 1 + k), "w_hh | bias")?;
        if let Some(c) = &self.clusters {
            if c.ids.len() != rows || c.ids.iter().any(|&id| id as usize >= k) {
                return Err(msg(format!(
                    "lstm: {} cluster ids for {rows} rows, or one not below K = {k}",
                    c.ids.len()
                )));
            }
        }
        let (w_hh, bias, table) = split_whb(whb, d, k);
        let xp = self.project(x, xcols, w_ih, &table)?;
        let y = forward(&xp, &w_hh, &bias, t, b, d)?;
        let h: Vec<f32> = y
            .chunks_exact(6 * d)
            .flat_map(|r| r[..d].iter().copied())
            .collect();
        if let Ok(mut c) = self.cache.lock() {
            *c = Some(y);
        }
        Ok((CpuStorage::F32(h), Shape::from((t, b, d))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w_ih: &Tensor,
        whb: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> CResult<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (t, b, d) = (self.t, self.b, self.d);
        let rows = t * b;
        let g4 = 4 * d;
        let xcols = x.dim(1)?;
        let cols = self.stat_cols + xcols;
        let xv = x.flatten_all()?.to_vec1::<f32>()?;
        let wv = w_ih.flatten_all()?.to_vec1::<f32>()?;
        let k = self.table_cols();
        let (w_hh, bias, table) = split_whb(&whb.flatten_all()?.to_vec1::<f32>()?, d, k);
        let cached = self.cache.lock().ok().and_then(|mut c| c.take());
        let y = match cached {
            Some(y) => y,
            None => forward(
                &self.project(&xv, xcols, &wv, &table)?,
                &w_hh,
                &bias,
                t,
                b,
                d,
            )?,
        };
        let dh = grad.flatten_all()?.to_vec1::<f32>()?;
        let (dxp, dw_hh, db) = backward(&y, &dh, &w_hh, t, b, d)?;
        // dx = dxp W_x; dW_ih = dxp^T (stat | x)
        let mut dx = vec![0.0f32; rows * xcols];
        matmul(
            rows,
            xcols,
            g4,
            &mut dx,
            false,
            &dxp,
            g4,
            1,
            &wv[self.stat_cols..],
            cols,
            1,
        )?;
        let mut dw = vec![0.0f32; g4 * cols];
        let input = self.joined(&xv, xcols);
        matmul(g4, cols, rows, &mut dw, false, &dxp, 1, g4, &input, cols, 1)?;
        // the table's gradient: each row's gate gradient to its previous cluster, in row order
        let mut dtable = vec![0.0f32; k * g4];
        if let Some(c) = &self.clusters {
            for (row, &id) in dxp.chunks_exact(g4).zip(c.ids.iter()) {
                for (a, v) in dtable[id as usize * g4..(id as usize + 1) * g4]
                    .iter_mut()
                    .zip(row)
                {
                    *a += v;
                }
            }
        }
        let mut dwhb = Vec::with_capacity(g4 * (d + 1 + k));
        for (g, (row, bb)) in dw_hh.chunks_exact(d).zip(&db).enumerate() {
            dwhb.extend_from_slice(row);
            dwhb.push(*bb);
            dwhb.extend((0..k).map(|kk| dtable[kk * g4 + g]));
        }
        let dev = x.device();
        Ok((
            Some(Tensor::from_vec(dx, (rows, xcols), dev)?),
            Some(Tensor::from_vec(dw, (g4, cols), dev)?),
            Some(Tensor::from_vec(dwhb, (g4, d + 1 + k), dev)?),
        ))
    }
}

/// Hidden states [T, B, D] of one layer. `x` [T*B, Ix] is the differentiable input,
/// `stat` [T*B, Is] the constant one (`w_ih` [4D, Is + Ix] covers both); `table` [4D, K]
/// with each row's previous cluster adds that cluster's column to the row's gates.
#[allow(clippy::too_many_arguments)]
pub fn layer(
    x: &Tensor,
    stat: Arc<Vec<f32>>,
    stat_cols: usize,
    w_ih: &Tensor,
    w_hh: &Tensor,
    bias: &Tensor,
    table: Option<(&Tensor, Arc<Vec<u32>>)>,
    t: usize,
    b: usize,
    d: usize,
) -> CResult<Tensor> {
    let bias = bias.unsqueeze(1)?;
    let (whb, clusters) = match table {
        Some((table, ids)) => {
            let k = table.dim(1)?;
            (
                Tensor::cat(&[w_hh, &bias, table], 1)?,
                Some(Clusters { ids, k }),
            )
        }
        None => (Tensor::cat(&[w_hh, &bias], 1)?, None),
    };
    x.contiguous()?.apply_op3(
        &w_ih.contiguous()?,
        &whb,
        LstmLayer::new(t, b, d, stat, stat_cols, clusters),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    /// The same layer from candle's own ops (autograd through every gate).
    fn reference(xp: &Tensor, w_hh: &Tensor, bias: &Tensor, t: usize, d: usize) -> CResult<Tensor> {
        let whh_t = w_hh.t()?;
        let xp = xp.broadcast_add(bias)?;
        let mut hs = Vec::new();
        let mut h: Option<Tensor> = None;
        let mut c: Option<Tensor> = None;
        for step in 0..t {
            let x = xp.get(step)?;
            let g = match &h {
                Some(h) => (x + h.matmul(&whh_t)?)?,
                None => x,
            };
            let s = candle_nn::ops::sigmoid(&g)?;
            let i = s.narrow(1, 0, d)?;
            let f = s.narrow(1, d, d)?;
            let o = s.narrow(1, 3 * d, d)?;
            let gg = g.narrow(1, 2 * d, d)?.tanh()?;
            let c_new = match &c {
                Some(c) => ((f * c)? + (i * gg)?)?,
                None => (i * gg)?,
            };
            let h_new = (o * c_new.tanh()?)?;
            hs.push(h_new.clone());
            h = Some(h_new);
            c = Some(c_new);
        }
        Tensor::stack(&hs, 0)
    }

    #[test]
    fn fused_layer_matches_autograd_in_value_and_gradient() {
        let (t, b, d, is, ix) = (7usize, 3usize, 5usize, 4usize, 3usize);
        let rows = t * b;
        let dev = Device::Cpu;
        let vals = |n: usize, s: u64| -> Vec<f32> {
            (0..n)
                .map(|i| (((i as u64 * 2654435761 + s * 97) % 1000) as f32 / 500.0 - 1.0) * 0.8)
                .collect()
        };
        let k = 4usize;
        let ids: Vec<u32> = (0..rows as u32).map(|r| (r * 7 + 1) % k as u32).collect();
        for (stat_cols, with_table) in [(is, false), (0, false), (is, true), (0, true)] {
            let stat = vals(rows * stat_cols, 9);
            let table = Var::from_vec(vals(4 * d * k, 6), (4 * d, k), &dev).unwrap();
            let x = Var::from_vec(vals(rows * ix, 1), (rows, ix), &dev).unwrap();
            let w_ih = Var::from_vec(
                vals(4 * d * (stat_cols + ix), 5),
                (4 * d, stat_cols + ix),
                &dev,
            )
            .unwrap();
            let w = Var::from_vec(vals(4 * d * d, 2), (4 * d, d), &dev).unwrap();
            let bias = Var::from_vec(vals(4 * d, 4), 4 * d, &dev).unwrap();
            // a loss that weights every output differently
            let weights = Tensor::from_vec(vals(t * b * d, 3), (t, b, d), &dev).unwrap();
            let tab = with_table.then(|| (table.as_tensor(), Arc::new(ids.clone())));
            let ours = layer(
                x.as_tensor(),
                Arc::new(stat.clone()),
                stat_cols,
                w_ih.as_tensor(),
                w.as_tensor(),
                bias.as_tensor(),
                tab,
                t,
                b,
                d,
            )
            .unwrap();
            let input = if stat_cols > 0 {
                Tensor::cat(
                    &[
                        &Tensor::from_vec(stat.clone(), (rows, stat_cols), &dev).unwrap(),
                        x.as_tensor(),
                    ],
                    1,
                )
                .unwrap()
            } else {
                x.as_tensor().clone()
            };
            let mut xp = input.matmul(&w_ih.as_tensor().t().unwrap()).unwrap();
            if with_table {
                let idx = Tensor::from_vec(ids.clone(), rows, &dev).unwrap();
                xp = (xp
                    + table
                        .as_tensor()
                        .t()
                        .unwrap()
                        .contiguous()
                        .unwrap()
                        .index_select(&idx, 0)
                        .unwrap())
                .unwrap();
            }
            let xp = xp.reshape((t, b, 4 * d)).unwrap();
            let refr = reference(&xp, w.as_tensor(), bias.as_tensor(), t, d).unwrap();
            let diff = (&ours - &refr)
                .unwrap()
                .abs()
                .unwrap()
                .max_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap();
            assert!(diff < 1e-5, "forward differs by {diff}");
            let g1 = (&ours * &weights)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let g2 = (&refr * &weights)
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let mut checked = vec![("x", &x), ("w_ih", &w_ih), ("w_hh", &w), ("bias", &bias)];
            if with_table {
                checked.push(("table", &table));
            }
            for (name, v) in checked {
                let a = g1.get(v.as_tensor()).unwrap();
                let r = g2.get(v.as_tensor()).unwrap();
                let diff = (a - r)
                    .unwrap()
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                let scale = r
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(
                    diff < 1e-5 * scale.max(1.0),
                    "{name}: gradient differs by {diff} (scale {scale})"
                );
            }
        }
    }
}
