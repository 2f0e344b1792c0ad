//! Measurement helpers shared by the benchmarks (the CLI's `bench` and the crates' `cargo
//! bench` targets). Benchmarks that compare two sides (a stage and its floor, or two
//! implementations) run them interleaved, A B A B ..., so that a noisy minute on a shared
//! host (the hypervisor's "steal") hits both alike, and report the median ratio over the
//! pairs with its range and the steal seen during the run.

/// The CPU time the hypervisor took from this machine between two readings of /proc/stat.
pub struct Steal {
    start: Option<(u64, u64)>,
}

/// (steal, total) jiffies of the `cpu` line of /proc/stat.
fn cpu_jiffies() -> Option<(u64, u64)> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    let line = text.lines().find(|l| l.starts_with("cpu "))?;
    let v: Vec<u64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    // user nice system idle iowait irq softirq steal guest guest_nice (guest is in user)
    let total: u64 = v.iter().take(8).sum();
    Some((*v.get(7)?, total))
}

impl Steal {
    pub fn start() -> Steal {
        Steal {
            start: cpu_jiffies(),
        }
    }

    /// The share of CPU time stolen since [`Steal::start`] (`None` where /proc/stat is not).
    pub fn share(&self) -> Option<f64> {
        let ((s0, t0), (s1, t1)) = (self.start?, cpu_jiffies()?);
        (t1 > t0).then(|| (s1 - s0) as f64 / (t1 - t0) as f64)
    }
}

/// Median and (min, max) of some values (at least one).
pub fn median_spread(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    let median = if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    };
    (median, v[0], v[n - 1])
}

/// The ratios `floor / side` of `pairs` interleaved runs of each (seconds from each closure),
/// as (median, min, max).
pub fn interleaved<E>(
    pairs: usize,
    mut floor: impl FnMut() -> Result<f64, E>,
    mut side: impl FnMut() -> Result<f64, E>,
) -> Result<(f64, f64, f64), E> {
    let mut ratios = Vec::with_capacity(pairs);
    for _ in 0..pairs.max(1) {
        let f = floor()?.max(1e-12);
        let s = side()?.max(1e-12);
        ratios.push(f / s);
    }
    Ok(median_spread(ratios))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_and_spread() {
        assert_eq!(median_spread(vec![3.0, 1.0, 2.0]), (2.0, 1.0, 3.0));
        assert_eq!(median_spread(vec![4.0, 1.0, 2.0, 3.0]), (2.5, 1.0, 4.0));
    }

    #[test]
    fn interleaving_alternates_and_takes_the_median_ratio() {
        let order = std::cell::RefCell::new(String::new());
        let (m, lo, hi) = interleaved::<()>(
            3,
            || {
                order.borrow_mut().push('A');
                Ok(1.0)
            },
            || {
                order.borrow_mut().push('B');
                Ok(2.0)
            },
        )
        .unwrap();
        assert_eq!(order.into_inner(), "ABABAB");
        assert_eq!((m, lo, hi), (0.5, 0.5, 0.5));
        assert!(Steal::start()
            .share()
            .is_none_or(|s| (0.0..=1.0).contains(&s)));
    }
}
