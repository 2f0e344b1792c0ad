//! Sequence-level bootstrap: percentile 95 % intervals of frame-weighted group means, and a
//! paired test between two methods scored on the same sequences.
//!
//! Frames within a sequence are strongly correlated, so the sequence, not the frame, is the
//! unit that is resampled. Every estimate is a ratio `sum(w_s v_s) / sum(w_s)` over a
//! resample, so only the per-sequence `(w_s v_s, w_s)` pairs are needed: a resample costs one
//! pass over the group's sequence count, whatever the frame count.
//!
//! Randomness is a ChaCha8 stream seeded from the user's seed and the group's name, so every
//! interval is reproducible and independent of evaluation order or thread count.

use crate::metrics::{Interval, Metrics};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Which number of a group a paired test compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Part {
    Upper,
    Lower,
    All,
}

impl Part {
    pub const ALL: [Part; 3] = [Part::Upper, Part::Lower, Part::All];
    pub fn name(self) -> &'static str {
        match self {
            Part::Upper => "upper",
            Part::Lower => "lower",
            Part::All => "all",
        }
    }
    pub fn parse(s: &str) -> Option<Part> {
        Part::ALL.into_iter().find(|p| p.name() == s)
    }
}

impl std::fmt::Display for Part {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Result of [`paired_test`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedTest {
    /// Frame-weighted mean of `a` minus that of `b`, in cm (negative: `a` is better).
    pub diff_cm: f64,
    /// Percentile 95 % interval of the difference.
    pub ci: Interval,
    /// Two-sided bootstrap p-value for "no difference".
    pub p_value: f64,
    /// Sequences both methods were scored on.
    pub sequences: usize,
}

/// A 64-bit FNV-1a hash: stable across platforms and Rust versions (std's hasher is not).
fn fnv1a(s: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// The seed of one group's stream.
pub(crate) fn group_seed(seed: u64, group: &str) -> u64 {
    // splitmix64 finaliser, so that nearby user seeds give unrelated streams.
    let mut z = seed ^ fnv1a(group);
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Type-7 (linear interpolation) quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * q;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo])
}

fn percentile_interval(mut est: Vec<f64>) -> Option<Interval> {
    if est.is_empty() {
        return None;
    }
    est.sort_by(|a, b| a.total_cmp(b));
    Some(Interval {
        lo: quantile(&est, 0.025),
        hi: quantile(&est, 0.975),
    })
}

/// Frame-weighted mean over sequences. With `skip_nonfinite` (the `clean` protocol) sequences
/// without a value are left out; otherwise a NaN poisons the mean, as in the original script.
pub(crate) fn weighted_mean(values: &[f64], weights: &[f64], skip_nonfinite: bool) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for (&v, &w) in values.iter().zip(weights) {
        if skip_nonfinite && (!v.is_finite() || w <= 0.0) {
            continue;
        }
        num += w * v;
        den += w;
    }
    if den > 0.0 {
        num / den
    } else {
        f64::NAN
    }
}

/// Percentile bootstrap intervals of `K` frame-weighted means sharing one set of resamples.
///
/// `values[s][k]` is sequence `s`'s number `k`, `weights[s]` its frame count. An interval is
/// `None` when fewer than two sequences carry the number, when the point estimate is not
/// finite (a NaN-poisoned `you2me` number), or when `resamples` is 0.
pub(crate) fn bootstrap_means<const K: usize>(
    values: &[[f64; K]],
    weights: &[f64],
    skip_nonfinite: bool,
    resamples: u32,
    seed: u64,
) -> [Option<Interval>; K] {
    let m = values.len();
    let mut out = [None; K];
    if m < 2 || resamples == 0 || weights.len() != m {
        return out;
    }
    // Precomputed per-sequence terms; a left-out sequence contributes (0, 0).
    let mut num = vec![[0.0; K]; m];
    let mut den = vec![[0.0; K]; m];
    let mut enabled = [true; K];
    let mut carriers = [0usize; K];
    for s in 0..m {
        for k in 0..K {
            let (v, w) = (values[s][k], weights[s]);
            if v.is_finite() && w > 0.0 {
                num[s][k] = w * v;
                den[s][k] = w;
                carriers[k] += 1;
            } else if !skip_nonfinite {
                enabled[k] = false;
            }
        }
    }
    for k in 0..K {
        enabled[k] &= carriers[k] >= 2;
    }
    if !enabled.iter().any(|&e| e) {
        return out;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut est: Vec<Vec<f64>> = (0..K)
        .map(|_| Vec::with_capacity(resamples as usize))
        .collect();
    for _ in 0..resamples {
        let mut a = [0.0; K];
        let mut b = [0.0; K];
        for _ in 0..m {
            let s = rng.random_range(0..m);
            for k in 0..K {
                a[k] += num[s][k];
                b[k] += den[s][k];
            }
        }
        for k in 0..K {
            // A resample that drew only sequences without the number has no estimate.
            if enabled[k] && b[k] > 0.0 {
                est[k].push(a[k] / b[k]);
            }
        }
    }
    for k in 0..K {
        if enabled[k] {
            out[k] = percentile_interval(std::mem::take(&mut est[k]));
        }
    }
    out
}

fn part_value(g: &crate::metrics::GroupMetrics, part: Part) -> f64 {
    match part {
        Part::Upper => g.upper_cm,
        Part::Lower => g.lower_cm,
        Part::All => g.all_cm,
    }
}

/// Paired sequence-level bootstrap test of two methods on one capture.
///
/// Uses the sequences both `a` and `b` scored (by name, within `capture`) where both numbers
/// are finite and have frames. The difference is of frame-weighted means (each method with
/// its own frame counts, so it equals the difference of the overall numbers when the
/// sequences are the same). Resamples draw the same sequences for both methods, which is what
/// makes the test paired. The p-value is two-sided, from the bootstrap distribution shifted
/// to the null: `(1 + #{|d* - d| >= |d|}) / (B + 1)`.
///
/// `None` when the protocols differ, the capture is missing from either, no sequence is
/// shared, or `resamples` is 0.
pub fn paired_test(
    a: &Metrics,
    b: &Metrics,
    capture: &str,
    part: Part,
    resamples: u32,
    seed: u64,
) -> Option<PairedTest> {
    if a.protocol != b.protocol || resamples == 0 {
        return None;
    }
    let (ca, cb) = (a.captures.get(capture)?, b.captures.get(capture)?);
    let mut rows: Vec<[f64; 4]> = Vec::new();
    for (name, ga) in &ca.per_sequence {
        let Some(gb) = cb.per_sequence.get(name) else {
            continue;
        };
        let (va, vb) = (part_value(ga, part), part_value(gb, part));
        let (wa, wb) = (ga.frames as f64, gb.frames as f64);
        if va.is_finite() && vb.is_finite() && wa > 0.0 && wb > 0.0 {
            rows.push([wa * va, wa, wb * vb, wb]);
        }
    }
    if rows.is_empty() {
        return None;
    }
    let diff_of = |sum: &[f64; 4]| sum[0] / sum[1] - sum[2] / sum[3];
    let mut total = [0.0; 4];
    for r in &rows {
        for k in 0..4 {
            total[k] += r[k];
        }
    }
    let diff = diff_of(&total);
    let mut rng = ChaCha8Rng::seed_from_u64(group_seed(seed, &format!("paired/{capture}/{part}")));
    let m = rows.len();
    let mut est = Vec::with_capacity(resamples as usize);
    let mut extreme = 0u64;
    for _ in 0..resamples {
        let mut sum = [0.0; 4];
        for _ in 0..m {
            let r = &rows[rng.random_range(0..m)];
            for k in 0..4 {
                sum[k] += r[k];
            }
        }
        let d = diff_of(&sum);
        if (d - diff).abs() >= diff.abs() {
            extreme += 1;
        }
        est.push(d);
    }
    let ci = percentile_interval(est)?;
    Some(PairedTest {
        diff_cm: diff,
        ci,
        p_value: (1 + extreme) as f64 / (f64::from(resamples) + 1.0),
        sequences: m,
    })
}

/// Result of [`runs_test`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct RunsTest {
    /// Mean over `a`'s runs of the frame-weighted mean minus the same for `b`, in cm.
    pub diff_cm: f64,
    /// Percentile 95 % interval of the difference over resampled runs and sequences.
    pub ci: Interval,
    /// Two-sided bootstrap p-value for "no difference" (same rule as [`paired_test`]).
    pub p_value: f64,
    /// Sequences every run of both sides was scored on.
    pub sequences: usize,
    /// Each run's frame-weighted mean on those sequences: `a`'s, then `b`'s.
    pub runs_a: Vec<f64>,
    pub runs_b: Vec<f64>,
}

/// Two-level paired bootstrap of two methods that were each trained several times (different
/// training seeds), scored on the same test sequences.
///
/// [`paired_test`] resamples test sequences only, so it answers "is this one trained model
/// better than that one"; when the spread between trainings of one method is as large as the
/// gap, that is not the question. Here a resample draws the test sequences (the same draw for
/// every run, which keeps the comparison paired), then draws `a`'s runs and `b`'s runs with
/// replacement, each side on its own (a training seed of one method has no partner in the
/// other). The statistic is the mean over the drawn runs of each run's frame-weighted mean.
/// With few runs the run level is resampled from a small set, which narrows the interval by
/// about `sqrt((n - 1) / n)`; three or more runs per side are advisable.
///
/// Sequences are those scored (finite value, frames > 0) by every run of both sides, and, with
/// `activity`, of that activity only. `None` when a side has no run, the protocols differ, the
/// capture is missing from a run, no sequence is shared, or `resamples` is 0.
pub fn runs_test(
    a: &[&Metrics],
    b: &[&Metrics],
    capture: &str,
    activity: Option<&str>,
    part: Part,
    resamples: u32,
    seed: u64,
) -> Option<RunsTest> {
    let data = RunsData::new(a, b, capture, activity, part)?;
    if resamples == 0 {
        return None;
    }
    let (diff, runs_a, runs_b) = data.point();
    let mut rng = ChaCha8Rng::seed_from_u64(group_seed(
        seed,
        &runs_group("runs", capture, activity, part),
    ));
    let mut est = Vec::with_capacity(resamples as usize);
    let mut extreme = 0u64;
    for _ in 0..resamples {
        let d = data.resample(&mut rng);
        if (d - diff).abs() >= diff.abs() {
            extreme += 1;
        }
        est.push(d);
    }
    let ci = percentile_interval(est)?;
    Some(RunsTest {
        diff_cm: diff,
        ci,
        p_value: (1 + extreme) as f64 / (f64::from(resamples) + 1.0),
        sequences: data.m,
        runs_a,
        runs_b,
    })
}

fn runs_group(kind: &str, capture: &str, activity: Option<&str>, part: Part) -> String {
    match activity {
        Some(a) => format!("{kind}/{capture}/{a}/{part}"),
        None => format!("{kind}/{capture}/{part}"),
    }
}

/// The per-run, per-sequence terms of a [`runs_test`].
struct RunsData {
    /// terms[run][sequence] = (w v, w): `a`'s runs, then `b`'s.
    terms: Vec<Vec<[f64; 2]>>,
    na: usize,
    nb: usize,
    /// Shared sequences.
    m: usize,
}

impl RunsData {
    fn new(
        a: &[&Metrics],
        b: &[&Metrics],
        capture: &str,
        activity: Option<&str>,
        part: Part,
    ) -> Option<RunsData> {
        let first = a.first().or(b.first())?;
        if a.is_empty() || b.is_empty() || a.iter().chain(b).any(|m| m.protocol != first.protocol) {
            return None;
        }
        let caps: Vec<&crate::metrics::CaptureMetrics> = a
            .iter()
            .chain(b)
            .map(|m| m.captures.get(capture))
            .collect::<Option<_>>()?;
        // sequences scored by every run, in name order (per_sequence is a sorted map)
        let names: Vec<&String> = caps[0]
            .per_sequence
            .iter()
            .filter(|(name, _)| {
                activity.is_none_or(|want| {
                    caps[0]
                        .sequence_activity
                        .get(*name)
                        .is_some_and(|a| a == want)
                })
            })
            .filter(|(name, _)| {
                caps.iter().all(|c| {
                    c.per_sequence
                        .get(*name)
                        .is_some_and(|g| part_value(g, part).is_finite() && g.frames > 0)
                })
            })
            .map(|(name, _)| name)
            .collect();
        if names.is_empty() {
            return None;
        }
        let terms = caps
            .iter()
            .map(|c| {
                names
                    .iter()
                    .map(|n| {
                        let g = &c.per_sequence[*n];
                        let w = g.frames as f64;
                        [w * part_value(g, part), w]
                    })
                    .collect()
            })
            .collect();
        Some(RunsData {
            terms,
            na: a.len(),
            nb: b.len(),
            m: names.len(),
        })
    }

    fn run_mean(run: &[[f64; 2]], counts: &[u32]) -> f64 {
        let (mut num, mut den) = (0.0, 0.0);
        for (t, &c) in run.iter().zip(counts) {
            num += f64::from(c) * t[0];
            den += f64::from(c) * t[1];
        }
        num / den
    }

    /// The difference of the mean runs, and each run's number.
    fn point(&self) -> (f64, Vec<f64>, Vec<f64>) {
        let all_once = vec![1u32; self.m];
        let per_run: Vec<f64> = self
            .terms
            .iter()
            .map(|t| Self::run_mean(t, &all_once))
            .collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let (runs_a, runs_b) = (per_run[..self.na].to_vec(), per_run[self.na..].to_vec());
        (mean(&runs_a) - mean(&runs_b), runs_a, runs_b)
    }

    /// One resample's difference: the sequences drawn, then `a`'s runs, then `b`'s.
    fn resample(&self, rng: &mut ChaCha8Rng) -> f64 {
        let mut counts = vec![0u32; self.m];
        for _ in 0..self.m {
            counts[rng.random_range(0..self.m)] += 1;
        }
        let mut side = |lo: usize, n: usize| -> f64 {
            let mut s = 0.0;
            for _ in 0..n {
                s += Self::run_mean(&self.terms[lo + rng.random_range(0..n)], &counts);
            }
            s / n as f64
        };
        side(0, self.na) - side(self.na, self.nb)
    }
}

/// Result of [`interaction_test`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct InteractionTest {
    /// The gap on the main data minus the gap on the control data, cm.
    pub diff_cm: f64,
    pub ci: Interval,
    pub p_value: f64,
    /// a - b on the main data and on the control data (means over runs).
    pub gap_main_cm: f64,
    pub gap_control_cm: f64,
    pub sequences_main: usize,
    pub sequences_control: usize,
}

/// Whether a gap between two methods is larger on one data set than on a control data set:
/// `(a - b) on main` minus `(a - b) on control`, each side's runs and each data set's
/// sequences resampled independently (the data sets share no sequence). The o_t ablation
/// needs it: an input can help at coupling 0 too (when it also shows the wearer's own pose),
/// and only the part of the gap that the coupling adds is the interaction.
#[allow(clippy::too_many_arguments)]
pub fn interaction_test(
    main: (&[&Metrics], &[&Metrics]),
    control: (&[&Metrics], &[&Metrics]),
    capture: &str,
    activity: Option<&str>,
    part: Part,
    resamples: u32,
    seed: u64,
) -> Option<InteractionTest> {
    let dm = RunsData::new(main.0, main.1, capture, activity, part)?;
    let dc = RunsData::new(control.0, control.1, capture, activity, part)?;
    if resamples == 0 || main.0[0].protocol != control.0[0].protocol {
        return None;
    }
    let (gm, gc) = (dm.point().0, dc.point().0);
    let diff = gm - gc;
    let mut rng = ChaCha8Rng::seed_from_u64(group_seed(
        seed,
        &runs_group("interaction", capture, activity, part),
    ));
    let mut est = Vec::with_capacity(resamples as usize);
    let mut extreme = 0u64;
    for _ in 0..resamples {
        let d = dm.resample(&mut rng) - dc.resample(&mut rng);
        if (d - diff).abs() >= diff.abs() {
            extreme += 1;
        }
        est.push(d);
    }
    let ci = percentile_interval(est)?;
    Some(InteractionTest {
        diff_cm: diff,
        ci,
        p_value: (1 + extreme) as f64 / (f64::from(resamples) + 1.0),
        gap_main_cm: gm,
        gap_control_cm: gc,
        sequences_main: dm.m,
        sequences_control: dc.m,
    })
}
