//! `you2me-bench bench`: throughput of the pipeline's stages, each as a ratio to a floor
//! measured in the same run on the same data (never a timed assertion), the stage and its
//! floor interleaved over `--pairs` runs (`bench_pairs`).

use crate::cli::BenchArgs;
use crate::commands::run_synth;
use crate::failure::CmdResult;
use std::time::Instant;
use you2me_core::bench::{interleaved, median_spread, Steal};
use you2me_core::MethodId;

fn read_all(dir: &std::path::Path) -> u64 {
    let mut bytes = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if let Ok(b) = std::fs::read(&p) {
                bytes += b.len() as u64;
            }
        }
    }
    bytes
}

pub fn bench(a: BenchArgs) -> CmdResult {
    if let Some(crate::cli::BenchCommand::Kmeans(k)) = a.what {
        return crate::bench_kmeans::bench_kmeans(k);
    }
    let tmp;
    let dir = match &a.dir {
        Some(d) => d.clone(),
        None => {
            tmp = std::env::temp_dir().join(format!("you2me-bench-{}", std::process::id()));
            tmp.clone()
        }
    };
    let release = dir.join("release");
    let data = dir.join("data");
    let cfg = you2me_synth::SynthConfig {
        frames: a.frames,
        ..Default::default()
    };
    let t = Instant::now();
    let s = run_synth(&release, &cfg)?;
    let synth_s = t.elapsed().as_secs_f64();
    let frames = s.frames_written as f64;
    println!(
        "synth:   {:>8.0} frames/s ({} frames, {:.2} s)",
        frames / synth_s,
        s.frames_written,
        synth_s
    );

    // ingest against reading every input byte, interleaved
    let pairs = a.pairs.max(1);
    let steal = Steal::start();
    let mut bytes = 0;
    let mut ingest_s = Vec::new();
    let (ratio, lo, hi) = interleaved::<anyhow::Error>(
        pairs,
        || {
            let t = Instant::now();
            bytes = read_all(&release);
            Ok(t.elapsed().as_secs_f64())
        },
        || {
            let t = Instant::now();
            let _ = std::fs::remove_dir_all(&data);
            crate::commands::ingest_tree(&release, &data, &you2me_ingest::IngestOptions::default())
                .map_err(|f| anyhow::anyhow!("{f}"))?;
            ingest_s.push(t.elapsed().as_secs_f64());
            Ok(ingest_s[ingest_s.len() - 1])
        },
    )?;
    println!(
        "ingest:  {:>8.0} frames/s (median of {pairs}); floor: read every input byte ({} MB); ratio {ratio:.2} median, {lo:.2}-{hi:.2} over {pairs} interleaved pairs",
        frames / median_spread(ingest_s).0,
        bytes / 1_000_000,
    );

    let manifest = you2me_core::manifest::Manifest::read(&data.join("manifest.json"))?;
    let t = Instant::now();
    let mut seqs = Vec::new();
    for e in &manifest.sequences {
        seqs.push(you2me_core::format::load_sequence(&data.join(&e.file))?);
    }
    let load_s = t.elapsed().as_secs_f64();
    println!(
        "load:    {:>8.0} frames/s (MCAP -> SequenceData)",
        frames / load_s
    );

    // eval: score the ground truth against itself shifted by one frame
    let gts: Vec<_> = seqs
        .iter()
        .map(you2me_eval::GroundTruth::from_sequence)
        .collect();
    let preds: Vec<_> = seqs
        .iter()
        .map(|d| {
            let mut poses = d.wearer_released.clone();
            poses.rotate_left(1);
            you2me_eval::SequencePrediction {
                sequence: d.meta.sequence.clone(),
                capture: d.meta.capture,
                poses: you2me_eval::PredictedPoses::Capture(poses),
            }
        })
        .collect();
    let joint_frames: f64 = seqs
        .iter()
        .map(|d| (d.frames() * d.joint_set().len()) as f64)
        .sum();
    let floor_pass = || {
        let t = Instant::now();
        let mut sum = 0.0;
        for d in &seqs {
            for p in &d.wearer_released {
                for j in p {
                    sum += j[0] + j[1] + j[2];
                }
            }
        }
        std::hint::black_box(sum);
        Ok(t.elapsed().as_secs_f64())
    };
    for protocol in [you2me_eval::Protocol::You2Me, you2me_eval::Protocol::Clean] {
        let opts = you2me_eval::EvalOptions {
            protocol,
            bootstrap_resamples: 0,
            ..Default::default()
        };
        let mut eval_s = Vec::new();
        let (ratio, lo, hi) = interleaved::<anyhow::Error>(pairs, floor_pass, || {
            let t = Instant::now();
            let _ = you2me_eval::evaluate("bench", &gts, &preds, &opts)?;
            eval_s.push(t.elapsed().as_secs_f64());
            Ok(eval_s[eval_s.len() - 1])
        })?;
        println!(
            "eval {:<6} {:>10.0} joint-frames/s (median of {pairs}); floor: sum the coordinates; ratio {ratio:.4} median, {lo:.4}-{hi:.4} over {pairs} interleaved pairs",
            protocol.name(),
            joint_frames / median_spread(eval_s).0,
        );
    }
    match steal.share() {
        Some(v) => println!("steal during the interleaved runs: {:.1} %", 100.0 * v),
        None => println!("steal during the interleaved runs: unknown (no /proc/stat)"),
    }
    if !a.memory.is_empty() {
        memory(&dir, &a.memory)?;
    }
    if a.dir.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    Ok(())
}

/// Set by `bench --memory` for its children: the file where a child writes its own peak
/// resident set when it finishes.
pub const PEAK_FILE_ENV: &str = "YOU2ME_BENCH_PEAK_FILE";

/// When [`PEAK_FILE_ENV`] names a file, write this process's peak resident set (KiB, `VmHWM`
/// of /proc/self/status) into it. Why not `wait4`'s `ru_maxrss`: Linux folds the parent's
/// peak into a child's at `exec` (the child starts from the parent's address space), so
/// every child measured at least as much as the bench process itself; `VmHWM` counts only
/// the address space the child's own program built.
pub fn write_own_peak_memory() {
    let Some(file) = std::env::var_os(PEAK_FILE_ENV) else {
        return;
    };
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kib = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<u64>().ok());
    if let Some(kib) = kib {
        let _ = std::fs::write(file, kib.to_string());
    }
}

/// Run the binary with `args` as a child process and return its own peak resident set (KiB,
/// as the child reports it through [`PEAK_FILE_ENV`]). Its stderr goes to `log`, which a
/// failure quotes.
fn run_measured(
    exe: &std::path::Path,
    args: &[&str],
    log: &std::path::Path,
) -> anyhow::Result<u64> {
    let err = std::fs::File::create(log)?;
    let peak_file = log.with_extension("peak");
    let _ = std::fs::remove_file(&peak_file);
    let status = std::process::Command::new(exe)
        .args(args)
        .env(PEAK_FILE_ENV, &peak_file)
        .stdout(std::process::Stdio::null())
        .stderr(err)
        .status()?;
    if !status.success() {
        anyhow::bail!(
            "{args:?} failed: {}",
            std::fs::read_to_string(log).unwrap_or_default().trim()
        );
    }
    let kib = std::fs::read_to_string(&peak_file)
        .ok()
        .and_then(|s| s.trim().parse::<u64>().ok())
        .ok_or_else(|| {
            anyhow::anyhow!("{args:?}: the child reported no peak memory (no /proc/self/status?)")
        })?;
    Ok(kib)
}

/// Peak memory of `ingest` (release layout and raw recordings) and `eval`, each measured as
/// its own child process, on ever longer sequences.
fn memory(dir: &std::path::Path, lengths: &[usize]) -> CmdResult {
    let exe = std::env::current_exe()
        .map_err(|e| anyhow::anyhow!("cannot find the running binary: {e}"))?;
    let mut lengths = lengths.to_vec();
    lengths.sort_unstable();
    println!("memory (peak resident set of the child process; 4 Kinect sequences each):");
    let graph_model = dir.join("mem-graph-model");
    let _ = std::fs::remove_dir_all(&graph_model);
    let graph = graph_model.to_string_lossy().to_string();
    let deconv_model = dir.join("mem-deconv-model");
    let _ = std::fs::remove_dir_all(&deconv_model);
    let deconv = deconv_model.to_string_lossy().to_string();
    for n in lengths {
        let base = dir.join(format!("mem{n}"));
        let release = base.join("release");
        let data = base.join("data");
        // with the raw recordings (video and skeleton stream) beside the release layout
        let cfg = you2me_synth::SynthConfig {
            frames: n,
            captures: vec![you2me_core::Capture::Kinect],
            unprocessed: true,
            ..Default::default()
        };
        run_synth(&release, &cfg)?;
        let r = release.to_string_lossy().to_string();
        let log = base.join("child.log");
        let raw_out = base.join("data-raw").to_string_lossy().to_string();
        let raw_kib = run_measured(
            &exe,
            &[
                "ingest",
                &r,
                "--raw",
                "--no-images",
                "--keep-going",
                "--jobs",
                "1",
                "--out",
                &raw_out,
            ],
            &log,
        )?;
        // ingest, train `stand`, eval: (ingest peak, eval peak) in KiB and the MCAP MiB
        let measure =
            |data: &std::path::Path, images: bool| -> anyhow::Result<(u64, u64, f64, u64, u64)> {
                let d = data.to_string_lossy().to_string();
                let mut ingest = vec!["ingest", r.as_str(), "--out", d.as_str(), "--jobs", "1"];
                if !images {
                    ingest.push("--no-images");
                }
                let ingest_kib = run_measured(&exe, &ingest, &log)?;
                run_measured(
                    &exe,
                    &[
                        "train",
                        "--data",
                        &d,
                        "--method",
                        MethodId::Stand.name(),
                        "--split",
                        "all",
                    ],
                    &log,
                )?;
                let results = data.with_extension("results").to_string_lossy().to_string();
                let eval_kib = run_measured(
                    &exe,
                    &[
                        "eval",
                        "--data",
                        &d,
                        "--method",
                        MethodId::Stand.name(),
                        "--split",
                        "all",
                        "--protocol",
                        "clean",
                        "--bootstrap",
                        "200",
                        "--out",
                        &results,
                    ],
                    &log,
                )?;
                let bytes: u64 = std::fs::read_dir(data.join("kinect"))
                    .into_iter()
                    .flatten()
                    .flatten()
                    .filter_map(|e| e.metadata().ok())
                    .map(|m| m.len())
                    .sum();
                // the You2Me model (small preset, one epoch: the weights' values do not matter
                // here) decodes frame by frame with its LSTM state carried from block to block (on
                // the files without images only)
                let ours_kib = if images {
                    0
                } else {
                    let model = data.with_extension("ours").to_string_lossy().to_string();
                    let cfg = data.with_extension("ours.json");
                    std::fs::write(&cfg, r#"{"preset": "small", "epochs": 1}"#)?;
                    let cfg = cfg.to_string_lossy().to_string();
                    run_measured(
                        &exe,
                        &[
                            "train",
                            "--data",
                            &d,
                            "--method",
                            MethodId::Ours.name(),
                            "--split",
                            "all",
                            "--config",
                            &cfg,
                            "--out",
                            &model,
                        ],
                        &log,
                    )?;
                    run_measured(
                        &exe,
                        &[
                            "eval",
                            "--data",
                            &d,
                            "--method",
                            MethodId::Ours.name(),
                            "--model",
                            &model,
                            "--split",
                            "all",
                            "--protocol",
                            "clean",
                            "--bootstrap",
                            "200",
                            "--out",
                            &results,
                        ],
                        &log,
                    )?
                };
                // MotionGraph looks ahead and answers late. Its graph holds every training frame,
                // so one graph, trained on the shortest sequences, is scored on every length:
                // what grows with the length is the decoding's, not the model's.
                let mg_kib = if images {
                    0
                } else {
                    if !graph_model.join("model.json").exists() {
                        run_measured(
                            &exe,
                            &[
                                "train",
                                "--data",
                                &d,
                                "--method",
                                MethodId::MotionGraph.name(),
                                "--split",
                                "all",
                                "--out",
                                &graph,
                            ],
                            &log,
                        )?;
                    }
                    run_measured(
                        &exe,
                        &[
                            "eval",
                            "--data",
                            &d,
                            "--method",
                            MethodId::MotionGraph.name(),
                            "--model",
                            &graph,
                            "--split",
                            "all",
                            "--protocol",
                            "clean",
                            "--bootstrap",
                            "200",
                            "--out",
                            &results,
                        ],
                        &log,
                    )?
                };
                // DeconvNet reads the frames as it predicts (on the files with images), one network
                // (small preset, one epoch) trained on the shortest sequences
                let deconv_kib = if images {
                    if !deconv_model.join("model.json").exists() {
                        let cfg = data.with_extension("deconv.json");
                        std::fs::write(&cfg, r#"{"preset": "small", "epochs": 1}"#)?;
                        let cfg = cfg.to_string_lossy().to_string();
                        run_measured(
                            &exe,
                            &[
                                "train",
                                "--data",
                                &d,
                                "--method",
                                MethodId::DeconvNet.name(),
                                "--split",
                                "all",
                                "--config",
                                &cfg,
                                "--out",
                                &deconv,
                            ],
                            &log,
                        )?;
                    }
                    run_measured(
                        &exe,
                        &[
                            "eval",
                            "--data",
                            &d,
                            "--method",
                            MethodId::DeconvNet.name(),
                            "--model",
                            &deconv,
                            "--split",
                            "all",
                            "--protocol",
                            "clean",
                            "--bootstrap",
                            "200",
                            "--out",
                            &results,
                        ],
                        &log,
                    )?
                } else {
                    0
                };
                Ok((
                    ingest_kib,
                    eval_kib,
                    bytes as f64 / 1048576.0,
                    ours_kib,
                    mg_kib.max(deconv_kib),
                ))
            };
        let (ingest_kib, eval_kib, mcap_mib, ours_kib, mg_kib) = measure(&data, false)?;
        // The same sequences with the frames' JPEGs passed through: eval streams the file and
        // skips the images unread, so its peak should not follow the file size.
        let (_, eval_img_kib, mcap_img_mib, _, deconv_kib) =
            measure(&base.join("data-images"), true)?;
        println!(
            "  {n:>7} frames/sequence: ingest peak {:>7.1} MiB (raw recordings {:>7.1} MiB), eval peak {:>7.1} MiB (stand), {:>7.1} MiB (ours), {:>7.1} MiB (motiongraph) (MCAP files {:.1} MiB); with images: eval peak {:>7.1} MiB (stand), {:>7.1} MiB (deconvnet) (MCAP files {:.1} MiB)",
            ingest_kib as f64 / 1024.0,
            raw_kib as f64 / 1024.0,
            eval_kib as f64 / 1024.0,
            ours_kib as f64 / 1024.0,
            mg_kib as f64 / 1024.0,
            mcap_mib,
            eval_img_kib as f64 / 1024.0,
            deconv_kib as f64 / 1024.0,
            mcap_img_mib
        );
        let _ = std::fs::remove_dir_all(&base);
    }
    let _ = std::fs::remove_dir_all(&graph_model);
    let _ = std::fs::remove_dir_all(&deconv_model);
    Ok(())
}
