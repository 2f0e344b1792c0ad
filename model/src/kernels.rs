//! Matrix-vector kernels for the frame-by-frame inference step.
//!
//! Test-time decoding feeds each frame's argmax back into the next frame, so it cannot be
//! batched over time: each frame is a handful of matrix-vector products whose weights stream
//! from cache. The default x86-64 target only has SSE2, so the AVX2 + FMA version is chosen at
//! run time when the CPU has it; both give deterministic results on a given machine. Large
//! networks keep their decoding weights in half precision ([`matvec_add_f16`]): the loop is
//! bound by how fast weights stream from cache, and half the bytes is nearly twice the speed.

/// y += W x, W row-major `rows x cols`.
pub fn matvec_add(w: &[f32], rows: usize, cols: usize, x: &[f32], y: &mut [f32]) {
    debug_assert!(w.len() >= rows * cols && x.len() >= cols && y.len() >= rows);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            // SAFETY: the CPU supports AVX2 and FMA (checked just above), and the slices are
            // at least as long as the loops read (asserted in the callee).
            unsafe { avx2::matvec_add(w, rows, cols, x, y) };
            return;
        }
    }
    matvec_add_portable(w, rows, cols, x, y);
}

/// Eight partial sums per row, so the compiler can keep them in vector registers.
pub fn matvec_add_portable(w: &[f32], rows: usize, cols: usize, x: &[f32], y: &mut [f32]) {
    let x = &x[..cols];
    for (r, out) in y.iter_mut().enumerate().take(rows) {
        let row = &w[r * cols..(r + 1) * cols];
        let mut acc = [0.0f32; 8];
        let rc = row.chunks_exact(8);
        let xc = x.chunks_exact(8);
        let (rr, xr) = (rc.remainder(), xc.remainder());
        for (a, b) in rc.zip(xc) {
            for k in 0..8 {
                acc[k] += a[k] * b[k];
            }
        }
        let mut s =
            ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        for (a, b) in rr.iter().zip(xr) {
            s += a * b;
        }
        *out += s;
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn hsum(v: __m256) -> f32 {
        let lo = _mm256_castps256_ps128(v);
        let hi = _mm256_extractf128_ps(v, 1);
        let s = _mm_add_ps(lo, hi);
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        let s = _mm_add_ss(s, _mm_shuffle_ps(s, s, 1));
        _mm_cvtss_f32(s)
    }

    /// Four rows at a time share each load of x; two accumulators per row hide the FMA
    /// latency.
    #[target_feature(enable = "avx2,fma")]
    pub unsafe fn matvec_add(w: &[f32], rows: usize, cols: usize, x: &[f32], y: &mut [f32]) {
        assert!(w.len() >= rows * cols && x.len() >= cols && y.len() >= rows);
        let main = cols / 16 * 16;
        let wp = w.as_ptr();
        let xp = x.as_ptr();
        let mut r = 0;
        while r + 4 <= rows {
            let p0 = wp.add(r * cols);
            let p1 = wp.add((r + 1) * cols);
            let p2 = wp.add((r + 2) * cols);
            let p3 = wp.add((r + 3) * cols);
            let mut a0 = _mm256_setzero_ps();
            let mut a1 = _mm256_setzero_ps();
            let mut a2 = _mm256_setzero_ps();
            let mut a3 = _mm256_setzero_ps();
            let mut b0 = _mm256_setzero_ps();
            let mut b1 = _mm256_setzero_ps();
            let mut b2 = _mm256_setzero_ps();
            let mut b3 = _mm256_setzero_ps();
            let mut c = 0;
            while c < main {
                let xa = _mm256_loadu_ps(xp.add(c));
                let xb = _mm256_loadu_ps(xp.add(c + 8));
                a0 = _mm256_fmadd_ps(_mm256_loadu_ps(p0.add(c)), xa, a0);
                a1 = _mm256_fmadd_ps(_mm256_loadu_ps(p1.add(c)), xa, a1);
                a2 = _mm256_fmadd_ps(_mm256_loadu_ps(p2.add(c)), xa, a2);
                a3 = _mm256_fmadd_ps(_mm256_loadu_ps(p3.add(c)), xa, a3);
                b0 = _mm256_fmadd_ps(_mm256_loadu_ps(p0.add(c + 8)), xb, b0);
                b1 = _mm256_fmadd_ps(_mm256_loadu_ps(p1.add(c + 8)), xb, b1);
                b2 = _mm256_fmadd_ps(_mm256_loadu_ps(p2.add(c + 8)), xb, b2);
                b3 = _mm256_fmadd_ps(_mm256_loadu_ps(p3.add(c + 8)), xb, b3);
                c += 16;
            }
            let mut s = [
                hsum(_mm256_add_ps(a0, b0)),
                hsum(_mm256_add_ps(a1, b1)),
                hsum(_mm256_add_ps(a2, b2)),
                hsum(_mm256_add_ps(a3, b3)),
            ];
            for k in main..cols {
                let xv = *xp.add(k);
                s[0] += *p0.add(k) * xv;
                s[1] += *p1.add(k) * xv;
                s[2] += *p2.add(k) * xv;
                s[3] += *p3.add(k) * xv;
            }
            for (i, v) in s.iter().enumerate() {
                y[r + i] += v;
            }
            r += 4;
        }
        while r < rows {
            let p = wp.add(r * cols);
            let mut a = _mm256_setzero_ps();
            let mut b = _mm256_setzero_ps();
            let mut c = 0;
            while c < main {
                a = _mm256_fmadd_ps(_mm256_loadu_ps(p.add(c)), _mm256_loadu_ps(xp.add(c)), a);
                b = _mm256_fmadd_ps(
                    _mm256_loadu_ps(p.add(c + 8)),
                    _mm256_loadu_ps(xp.add(c + 8)),
                    b,
                );
                c += 16;
            }
            let mut s = hsum(_mm256_add_ps(a, b));
            for k in main..cols {
                s += *p.add(k) * *xp.add(k);
            }
            y[r] += s;
            r += 1;
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma,f16c")]
    unsafe fn load_h(p: *const u16) -> __m256 {
        _mm256_cvtph_ps(_mm_loadu_si128(p as *const __m128i))
    }

    /// As [`matvec_add`], the weights converted from half precision as they are loaded.
    #[target_feature(enable = "avx2,fma,f16c")]
    pub unsafe fn matvec_add_f16(w: &[u16], rows: usize, cols: usize, x: &[f32], y: &mut [f32]) {
        assert!(w.len() >= rows * cols && x.len() >= cols && y.len() >= rows);
        let main = cols / 16 * 16;
        let wp = w.as_ptr();
        let xp = x.as_ptr();
        let tail = |p: *const u16, k: usize| half::f16::from_bits(*p.add(k)).to_f32();
        let mut r = 0;
        while r + 4 <= rows {
            let p0 = wp.add(r * cols);
            let p1 = wp.add((r + 1) * cols);
            let p2 = wp.add((r + 2) * cols);
            let p3 = wp.add((r + 3) * cols);
            let mut a0 = _mm256_setzero_ps();
            let mut a1 = _mm256_setzero_ps();
            let mut a2 = _mm256_setzero_ps();
            let mut a3 = _mm256_setzero_ps();
            let mut b0 = _mm256_setzero_ps();
            let mut b1 = _mm256_setzero_ps();
            let mut b2 = _mm256_setzero_ps();
            let mut b3 = _mm256_setzero_ps();
            let mut c = 0;
            while c < main {
                let xa = _mm256_loadu_ps(xp.add(c));
                let xb = _mm256_loadu_ps(xp.add(c + 8));
                a0 = _mm256_fmadd_ps(load_h(p0.add(c)), xa, a0);
                a1 = _mm256_fmadd_ps(load_h(p1.add(c)), xa, a1);
                a2 = _mm256_fmadd_ps(load_h(p2.add(c)), xa, a2);
                a3 = _mm256_fmadd_ps(load_h(p3.add(c)), xa, a3);
                b0 = _mm256_fmadd_ps(load_h(p0.add(c + 8)), xb, b0);
                b1 = _mm256_fmadd_ps(load_h(p1.add(c + 8)), xb, b1);
                b2 = _mm256_fmadd_ps(load_h(p2.add(c + 8)), xb, b2);
                b3 = _mm256_fmadd_ps(load_h(p3.add(c + 8)), xb, b3);
                c += 16;
            }
            let mut s = [
                hsum(_mm256_add_ps(a0, b0)),
                hsum(_mm256_add_ps(a1, b1)),
                hsum(_mm256_add_ps(a2, b2)),
                hsum(_mm256_add_ps(a3, b3)),
            ];
            for k in main..cols {
                let xv = *xp.add(k);
                s[0] += tail(p0, k) * xv;
                s[1] += tail(p1, k) * xv;
                s[2] += tail(p2, k) * xv;
                s[3] += tail(p3, k) * xv;
            }
            for (i, v) in s.iter().enumerate() {
                y[r + i] += v;
            }
            r += 4;
        }
        while r < rows {
            let p = wp.add(r * cols);
            let mut a = _mm256_setzero_ps();
            let mut c = 0;
            while c < main {
                a = _mm256_fmadd_ps(load_h(p.add(c)), _mm256_loadu_ps(xp.add(c)), a);
                a = _mm256_fmadd_ps(load_h(p.add(c + 8)), _mm256_loadu_ps(xp.add(c + 8)), a);
                c += 16;
            }
            let mut s = hsum(a);
            for k in main..cols {
                s += tail(p, k) * *xp.add(k);
            }
            y[r] += s;
            r += 1;
        }
    }
}

/// y += W x with W stored as IEEE half-precision bits (row-major `rows x cols`): half the
/// bytes to stream per frame for large networks. Products and sums are in f32.
pub fn matvec_add_f16(w: &[u16], rows: usize, cols: usize, x: &[f32], y: &mut [f32]) {
    debug_assert!(w.len() >= rows * cols && x.len() >= cols && y.len() >= rows);
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("f16c")
        {
            // SAFETY: the CPU supports AVX2, FMA and F16C (checked just above); lengths are
            // asserted in the callee.
            unsafe { avx2::matvec_add_f16(w, rows, cols, x, y) };
            return;
        }
    }
    for (r, out) in y.iter_mut().enumerate().take(rows) {
        let row = &w[r * cols..(r + 1) * cols];
        let mut s = 0.0f32;
        for (a, b) in row.iter().zip(&x[..cols]) {
            s += half::f16::from_bits(*a).to_f32() * b;
        }
        *out += s;
    }
}

/// f32 -> half-precision bits (round to nearest even).
pub fn to_f16(v: &[f32]) -> Vec<u16> {
    v.iter()
        .map(|&x| half::f16::from_f32(x).to_bits())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_agree_with_a_plain_product() {
        for (rows, cols) in [(1usize, 1usize), (5, 3), (8, 16), (13, 37), (64, 130)] {
            let w: Vec<f32> = (0..rows * cols)
                .map(|i| ((i * 7919 % 101) as f32 - 50.0) / 37.0)
                .collect();
            let x: Vec<f32> = (0..cols)
                .map(|i| ((i * 31 % 17) as f32 - 8.0) / 5.0)
                .collect();
            let want: Vec<f64> = (0..rows)
                .map(|r| {
                    1.0 + (0..cols)
                        .map(|c| w[r * cols + c] as f64 * x[c] as f64)
                        .sum::<f64>()
                })
                .collect();
            let mut a = vec![1.0f32; rows];
            matvec_add(&w, rows, cols, &x, &mut a);
            let mut b = vec![1.0f32; rows];
            matvec_add_portable(&w, rows, cols, &x, &mut b);
            let mut h = vec![1.0f32; rows];
            matvec_add_f16(&to_f16(&w), rows, cols, &x, &mut h);
            for r in 0..rows {
                assert!(
                    (a[r] as f64 - want[r]).abs() < 1e-3,
                    "{rows}x{cols} row {r}: {} vs {}",
                    a[r],
                    want[r]
                );
                assert!((b[r] as f64 - want[r]).abs() < 1e-3);
                // half precision: relative error 2^-11 per weight
                let bound = 1e-3
                    * (1.0
                        + (0..cols)
                            .map(|c| (w[r * cols + c] * x[c]).abs() as f64)
                            .sum::<f64>());
                assert!(
                    (h[r] as f64 - want[r]).abs() < bound,
                    "f16 {rows}x{cols} row {r}: {} vs {}",
                    h[r],
                    want[r]
                );
            }
        }
    }
}
