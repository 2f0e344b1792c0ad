//! The LSTM cell's elementwise part, shared by training (forward and backward through time)
//! and frame-by-frame decoding, so both compute exactly the same activations.
//!
//! Why by hand: with libm's `expf` and `tanhf`, five transcendental calls per hidden unit and
//! frame took about 40 % of a paper-size training step. Here exp is a branch-free polynomial
//! (relative error below 3e-7, two units in the last place, tested) that the compiler vectorises;
//! the loops are compiled three times (AVX-512, AVX2, baseline) and chosen at run time. The
//! arithmetic is elementwise with no reductions and no fused multiply-adds (Rust does not
//! contract), so every variant gives bit-identical results: a seed reproduces its model on
//! any x86-64 machine.

const LOG2E: f32 = std::f32::consts::LOG2_E;
// ln 2 split in a part exact in f32 times any |k| < 2^9 and the rest (Cody-Waite).
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
// Adding and subtracting 1.5 * 2^23 rounds an f32 of magnitude below 2^22 to an integer.
const ROUND: f32 = 12_582_912.0;

/// e^x: x = k ln 2 + r with |r| <= ln2 / 2, e^r by its degree-6 Taylor polynomial (error
/// below 2e-8 on that interval), 2^k by building the exponent bits. The input is clamped so
/// that 2^k stays a normal number: e^x saturates at about 1.7e38 and at about 1.2e-38.
#[inline(always)]
pub fn exp(x: f32) -> f32 {
    // max/min rather than clamp, and k's integer read from the rounding sum's bits rather
    // than by a cast, so that the loops calling this vectorise.
    #[allow(clippy::manual_clamp)] // clamp keeps NaN and does not vectorise here
    let x = x.max(-87.0).min(88.0);
    let biased = x * LOG2E + ROUND;
    let k = biased - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let p = 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    // the low mantissa bits of `biased` hold k + 2^22
    let k_int = (biased.to_bits() as i32).wrapping_sub(ROUND.to_bits() as i32);
    let scale = f32::from_bits((k_int.wrapping_add(127) as u32) << 23);
    p * scale
}

#[inline(always)]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

/// tanh(x) = 1 - 2 / (e^{2x} + 1): absolute error below 3e-7 (near 0 the relative error
/// grows, which no consumer of an activation notices).
#[inline(always)]
pub fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// One cell update for one batch item. `g` [4D] holds the gate pre-activations (i, f, g, o)
/// and is activated in place; `c` [D] is the previous cell state on entry (zeros at t = 0)
/// and the new one on return; `h` [D] receives the new hidden state.
pub fn forward(g: &mut [f32], c: &mut [f32], h: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above); the body is safe code.
            unsafe { forward_avx512(g, c, h) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above, for AVX2.
            unsafe { forward_avx2(g, c, h) };
            return;
        }
    }
    forward_body(g, c, h);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn forward_avx512(g: &mut [f32], c: &mut [f32], h: &mut [f32]) {
    forward_body(g, c, h)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn forward_avx2(g: &mut [f32], c: &mut [f32], h: &mut [f32]) {
    forward_body(g, c, h)
}

#[inline(always)]
fn forward_body(g: &mut [f32], c: &mut [f32], h: &mut [f32]) {
    let d = c.len();
    let (ifg, o) = g[..4 * d].split_at_mut(3 * d);
    let (i_f, gg) = ifg.split_at_mut(2 * d);
    for v in i_f.iter_mut() {
        *v = sigmoid(*v);
    }
    for v in o.iter_mut() {
        *v = sigmoid(*v);
    }
    for v in gg.iter_mut() {
        *v = tanh(*v);
    }
    let (i, f) = i_f.split_at(d);
    for ((((c, h), i), f), (gg, o)) in c
        .iter_mut()
        .zip(h.iter_mut())
        .zip(i)
        .zip(f)
        .zip(gg.iter().zip(o.iter()))
    {
        let cn = *f * *c + *i * *gg;
        *c = cn;
        *h = *o * tanh(cn);
    }
}

/// The cell's backward step for one batch item. `acts` [4D] are the activated gates
/// (i, f, g, o) of the forward pass, `c` [D] its new cell state and `c_prev` [D] the previous
/// one (zeros at t = 0); `dh` [D] is the total gradient of h. `dc` [D] holds the gradient
/// flowing into c from the next frame on entry and the one flowing into c_prev on return;
/// `dg` [4D] receives the gradient of the gate pre-activations.
pub fn backward(
    acts: &[f32],
    c: &[f32],
    c_prev: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    dg: &mut [f32],
) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            // SAFETY: the CPU has AVX-512F (checked just above); the body is safe code.
            unsafe { backward_avx512(acts, c, c_prev, dh, dc, dg) };
            return;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above, for AVX2.
            unsafe { backward_avx2(acts, c, c_prev, dh, dc, dg) };
            return;
        }
    }
    backward_body(acts, c, c_prev, dh, dc, dg);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn backward_avx512(
    acts: &[f32],
    c: &[f32],
    c_prev: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    dg: &mut [f32],
) {
    backward_body(acts, c, c_prev, dh, dc, dg)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn backward_avx2(
    acts: &[f32],
    c: &[f32],
    c_prev: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    dg: &mut [f32],
) {
    backward_body(acts, c, c_prev, dh, dc, dg)
}

#[inline(always)]
fn backward_body(
    acts: &[f32],
    c: &[f32],
    c_prev: &[f32],
    dh: &[f32],
    dc: &mut [f32],
    dg: &mut [f32],
) {
    let d = c.len();
    let (i, rest) = acts[..4 * d].split_at(d);
    let (f, rest) = rest.split_at(d);
    let (gg, o) = rest.split_at(d);
    let (dgi, rest) = dg[..4 * d].split_at_mut(d);
    let (dgf, rest) = rest.split_at_mut(d);
    let (dgg, dgo) = rest.split_at_mut(d);
    let (c_prev, dh, dc) = (&c_prev[..d], &dh[..d], &mut dc[..d]);
    for j in 0..d {
        let tc = tanh(c[j]);
        let dcj = dc[j] + dh[j] * o[j] * (1.0 - tc * tc);
        dgi[j] = dcj * gg[j] * i[j] * (1.0 - i[j]);
        dgf[j] = dcj * c_prev[j] * f[j] * (1.0 - f[j]);
        dgg[j] = dcj * i[j] * (1.0 - gg[j] * gg[j]);
        dgo[j] = dh[j] * tc * o[j] * (1.0 - o[j]);
        dc[j] = dcj * f[j];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_is_accurate_over_the_range_that_matters() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let want = (x as f64).exp();
            let rel = ((exp(x) as f64 - want) / want).abs();
            worst = worst.max(rel);
            x += 0.001_37;
        }
        assert!(worst < 3e-7, "relative error {worst}");
        // saturation instead of infinities or NaN
        assert!(exp(1000.0).is_finite() && exp(-1000.0) >= 0.0);
        assert!(sigmoid(-1000.0) >= 0.0 && sigmoid(1000.0) == 1.0);
        assert_eq!(tanh(50.0), 1.0);
        assert_eq!(tanh(-50.0), -1.0);
        for k in -400..400 {
            let x = k as f32 * 0.025;
            assert!(
                (tanh(x) as f64 - (x as f64).tanh()).abs() < 3e-7,
                "tanh({x})"
            );
            assert!(
                (sigmoid(x) as f64 - 1.0 / (1.0 + (-x as f64).exp())).abs() < 2e-7,
                "sigmoid({x})"
            );
        }
    }

    #[test]
    fn every_instruction_set_gives_the_same_bits() {
        let d = 37;
        let g0: Vec<f32> = (0..4 * d)
            .map(|i| ((i * 7919 % 211) as f32 - 105.0) / 17.0)
            .collect();
        let c0: Vec<f32> = (0..d)
            .map(|i| ((i * 31 % 23) as f32 - 11.0) / 7.0)
            .collect();
        type Fwd<'a> = &'a dyn Fn(&mut [f32], &mut [f32], &mut [f32]);
        type Bwd<'a> = &'a dyn Fn(&[f32], &[f32], &[f32], &[f32], &mut [f32], &mut [f32]);
        let run = |fwd: Fwd, bwd: Bwd| {
            let (mut g, mut c, mut h) = (g0.clone(), c0.clone(), vec![0.0; d]);
            fwd(&mut g, &mut c, &mut h);
            let mut dc = c0.clone();
            let mut dg = vec![0.0; 4 * d];
            bwd(&g, &c, &c0, &h, &mut dc, &mut dg);
            (g, c, h, dc, dg)
        };
        let want = run(&|g, c, h| forward_body(g, c, h), &|a, c, p, dh, dc, dg| {
            backward_body(a, c, p, dh, dc, dg)
        });
        assert_eq!(
            run(
                &|g, c, h| forward(g, c, h),
                &|a, c, p, dh, dc, dg| backward(a, c, p, dh, dc, dg)
            ),
            want
        );
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: AVX2 is present (checked).
            let got = run(
                &|g, c, h| unsafe { forward_avx2(g, c, h) },
                &|a, c, p, dh, dc, dg| unsafe { backward_avx2(a, c, p, dh, dc, dg) },
            );
            assert_eq!(got, want);
        }
    }
}
