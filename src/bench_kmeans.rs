//! `you2me-bench bench kmeans`: the k-means of the pose vocabularies on any float32/float64
//! `.npy` matrix, timed apart (k-means++ seeding, Lloyd's iterations), and where Python has
//! scikit-learn, its `KMeans(n_init=1, algorithm="lloyd")` from the same seeds with the same
//! thread count. The two sides run interleaved, A B A B ..., so that a minute of hypervisor
//! steal hits both alike; the ratio is the median over the pairs, with its spread and the
//! steal seen during the run.

use crate::cli::KmeansBenchArgs;
use crate::failure::{CmdResult, Failure};
use anyhow::{anyhow, Context};
use std::path::Path;
use std::time::Instant;
use you2me_core::bench::{median_spread, Steal};

/// The scikit-learn side, run by `python3` from a temporary file.
const SKLEARN_SCRIPT: &str = include_str!("../scripts/bench/kmeans_sklearn.py");

/// A float64 C-order `.npy` of a rows x cols matrix.
fn write_npy(path: &Path, data: &[f64], rows: usize, cols: usize) -> std::io::Result<()> {
    let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // the header (magic, version, length, dict, padding, newline) is a multiple of 64 bytes
    let unpadded = 10 + dict.len() + 1;
    let header = format!(
        "{dict}{}\n",
        " ".repeat(unpadded.div_ceil(64) * 64 - unpadded)
    );
    let mut bytes = Vec::with_capacity(10 + header.len() + data.len() * 8);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::write(path, bytes)
}

#[derive(serde::Serialize, serde::Deserialize)]
struct SideRun {
    seconds: f64,
    iterations: usize,
    inertia: f64,
}

#[derive(serde::Serialize)]
struct Report {
    data: String,
    rows: usize,
    dim: usize,
    k: usize,
    threads: usize,
    seeding_seconds: f64,
    lloyd_seconds: Vec<f64>,
    iterations: usize,
    inertia: f64,
    converged: bool,
    sklearn: Option<SklearnReport>,
    steal: Option<f64>,
}

#[derive(serde::Serialize)]
struct SklearnReport {
    seconds: Vec<f64>,
    iterations: usize,
    inertia: f64,
    /// scikit-learn's seconds / ours, per pair: above 1 means ours is faster.
    speedup_median: f64,
    speedup_min: f64,
    speedup_max: f64,
    /// The same per iteration, in case the two stop after different counts.
    per_iteration_speedup_median: f64,
    inertia_ratio: f64,
}

pub fn bench_kmeans(a: KmeansBenchArgs) -> CmdResult {
    if a.k == 0 || a.pairs == 0 {
        return Err(Failure::Usage(
            "bench kmeans: --k and --pairs must be at least 1".into(),
        ));
    }
    let npy = you2me_features::NpyRows::open(&a.data).map_err(|e| Failure::Run(e.into()))?;
    let (rows, dim) = (npy.rows(), npy.cols());
    let data = npy.matrix_f64().map_err(|e| Failure::Run(e.into()))?;
    you2me_baselines::kmeans::check_input(&data, dim, a.k)
        .map_err(|e| Failure::Run(anyhow!("{}: {e}", a.data.display())))?;
    let threads = rayon::current_num_threads();
    let steal = Steal::start();
    let t = Instant::now();
    let seeds = you2me_baselines::kmeans::kmeans_pp(&data, dim, a.k, a.seed);
    let seeding_seconds = t.elapsed().as_secs_f64();
    let sklearn_dir = match a.no_sklearn {
        true => None,
        false => sklearn_setup(&seeds, dim)?,
    };
    let mut lloyd_seconds = Vec::new();
    let mut sk_runs: Vec<SideRun> = Vec::new();
    let mut last = None;
    for pair in 0..a.pairs {
        let t = Instant::now();
        let km = you2me_baselines::kmeans::lloyd(&data, dim, seeds.clone(), a.max_iter);
        lloyd_seconds.push(t.elapsed().as_secs_f64());
        last = Some(km);
        if let Some(dir) = &sklearn_dir {
            let run = sklearn_run(dir.path(), &a.data, a.max_iter, threads)
                .with_context(|| format!("scikit-learn, pair {}", pair + 1))?;
            sk_runs.push(run);
        }
        eprintln!("pair {}/{} done", pair + 1, a.pairs);
    }
    let km = last.ok_or_else(|| anyhow!("no run"))?;
    let sklearn = (!sk_runs.is_empty()).then(|| {
        let ratios: Vec<f64> = sk_runs
            .iter()
            .zip(&lloyd_seconds)
            .map(|(s, o)| s.seconds / o)
            .collect();
        let per_iter: Vec<f64> = sk_runs
            .iter()
            .zip(&lloyd_seconds)
            .map(|(s, o)| {
                (s.seconds / s.iterations.max(1) as f64) / (o / km.iterations.max(1) as f64)
            })
            .collect();
        let (speedup_median, speedup_min, speedup_max) = median_spread(ratios);
        let last = &sk_runs[sk_runs.len() - 1];
        SklearnReport {
            seconds: sk_runs.iter().map(|r| r.seconds).collect(),
            iterations: last.iterations,
            inertia: last.inertia,
            speedup_median,
            speedup_min,
            speedup_max,
            per_iteration_speedup_median: median_spread(per_iter).0,
            inertia_ratio: km.inertia / last.inertia,
        }
    });
    let report = Report {
        data: a.data.display().to_string(),
        rows,
        dim,
        k: km.k(),
        threads,
        seeding_seconds,
        lloyd_seconds,
        iterations: km.iterations,
        inertia: km.inertia,
        converged: km.converged,
        sklearn,
        steal: steal.share(),
    };
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| Failure::Run(e.into()))?
        );
        return Ok(());
    }
    let (med, lo, hi) = median_spread(report.lloyd_seconds.clone());
    println!(
        "kmeans {} x {}, k {}, {} threads",
        rows, dim, report.k, threads
    );
    println!("  seeding (k-means++): {:.3} s", seeding_seconds);
    println!(
        "  lloyd: {:.3} s median of {} (range {:.3}-{:.3}), {} iterations{}, inertia {:.6e}",
        med,
        a.pairs,
        lo,
        hi,
        km.iterations,
        if km.converged { " (converged)" } else { "" },
        km.inertia
    );
    match &report.sklearn {
        Some(s) => {
            let (m, l, h) = median_spread(s.seconds.clone());
            println!("  scikit-learn lloyd: {:.3} s median (range {:.3}-{:.3}), {} iterations, inertia {:.6e}", m, l, h, s.iterations, s.inertia);
            println!(
                "  speedup over scikit-learn: {:.2} median (range {:.2}-{:.2}) over {} interleaved pairs; per iteration {:.2}; inertia ratio {:.6}",
                s.speedup_median, s.speedup_min, s.speedup_max, a.pairs, s.per_iteration_speedup_median, s.inertia_ratio
            );
        }
        None if a.no_sklearn => {}
        None => println!("  scikit-learn: not installed (python3 -m pip install scikit-learn threadpoolctl), no comparison"),
    }
    match report.steal {
        Some(s) => println!("  steal during the run: {:.1} %", 100.0 * s),
        None => println!("  steal during the run: unknown (no /proc/stat)"),
    }
    Ok(())
}

/// A folder with the seeds and the script, or `None` when Python has no scikit-learn.
fn sklearn_setup(seeds: &[f64], dim: usize) -> anyhow::Result<Option<tempfile::TempDir>> {
    let has = std::process::Command::new("python3")
        .args(["-c", "import sklearn, threadpoolctl, numpy"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if !has {
        return Ok(None);
    }
    let dir = tempfile::tempdir().context("a temporary folder for the scikit-learn side")?;
    write_npy(&dir.path().join("init.npy"), seeds, seeds.len() / dim, dim)?;
    std::fs::write(dir.path().join("kmeans_sklearn.py"), SKLEARN_SCRIPT)?;
    Ok(Some(dir))
}

fn sklearn_run(
    dir: &Path,
    data: &Path,
    max_iter: usize,
    threads: usize,
) -> anyhow::Result<SideRun> {
    let o = std::process::Command::new("python3")
        .arg(dir.join("kmeans_sklearn.py"))
        .arg(data)
        .arg(dir.join("init.npy"))
        .args([max_iter.to_string(), threads.to_string()])
        .env("OMP_NUM_THREADS", threads.to_string())
        .output()?;
    if !o.status.success() {
        anyhow::bail!("{}", String::from_utf8_lossy(&o.stderr));
    }
    Ok(serde_json::from_slice(&o.stdout)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_npy_reads_back_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("m.npy");
        let data: Vec<f64> = (0..35).map(|i| i as f64 * 0.1 - 1.0).collect();
        write_npy(&p, &data, 7, 5).unwrap();
        let npy = you2me_features::NpyRows::open(&p).unwrap();
        assert_eq!((npy.rows(), npy.cols()), (7, 5));
        assert_eq!(npy.matrix_f64().unwrap(), data);
        assert_eq!(std::fs::read(&p).unwrap().len() % 64, (35 * 8) % 64);
    }
}
