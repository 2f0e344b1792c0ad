//! Crash safety and determinism of the CLI, end to end on synthetic data.
//!
//! * `ingest`, `train --method motiongraph` and `train --method ours` are SIGKILLed at seeded
//!   random moments; after every kill each final-named output is either absent or complete
//!   (MCAPs load, JSON parses, safetensors are whole, a model folder with `model.json`
//!   evaluates); stale temporaries are only ever `<name>.<pid>.tmp`; a rerun without a kill
//!   finishes the job.
//! * Two full runs with the same seed give byte-identical MCAPs, model.json and metrics.json.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A tiny seeded generator (splitmix64): kill delays are random but reproducible.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

/// Start the CLI in `cwd`, wait `delay`, SIGKILL it (`Child::kill` sends SIGKILL on Unix).
/// Returns true when the process was still running at the kill.
fn run_and_kill(cwd: &Path, args: &[&str], delay: Duration) -> bool {
    let mut child = Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("the binary starts");
    let start = Instant::now();
    while start.elapsed() < delay {
        if let Ok(Some(_)) = child.try_wait() {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5).min(delay.saturating_sub(start.elapsed())));
    }
    let running = matches!(child.try_wait(), Ok(None));
    let _ = child.kill();
    let _ = child.wait();
    running
}

fn run_ok_in(cwd: &Path, args: &[&str]) -> String {
    let out = Command::new(bin())
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the binary runs");
    assert!(
        out.status.success(),
        "you2me-bench {:?} failed ({:?}):\n{}\n{}",
        args,
        out.status.code(),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn is_documented_temporary(name: &str) -> bool {
    // `<name>.<pid>.tmp` (core::atomic::temp_path) with a non-empty final name before it
    let Some(stem) = name.strip_suffix(".tmp") else {
        return false;
    };
    let Some((base, pid)) = stem.rsplit_once('.') else {
        return false;
    };
    !base.is_empty() && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
}

/// Every `.tmp` under `dir` is a documented temporary; returns the files that are not.
fn temporaries(dir: &Path) -> Vec<PathBuf> {
    tree(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().contains(".tmp"))
        .inspect(|p| {
            let name = p.file_name().unwrap().to_string_lossy().to_string();
            assert!(
                is_documented_temporary(&name),
                "{}: a temporary named like neither <name>.<pid>.tmp nor a final output",
                p.display()
            );
        })
        .collect()
}

/// A safetensors file is whole: 8-byte header length, JSON header, data exactly as long as
/// the largest offset.
fn check_safetensors(path: &Path) {
    let b = std::fs::read(path).unwrap();
    assert!(
        b.len() >= 8,
        "{}: truncated safetensors ({} bytes)",
        path.display(),
        b.len()
    );
    let n = u64::from_le_bytes(b[..8].try_into().unwrap()) as usize;
    assert!(
        8 + n <= b.len(),
        "{}: header runs past the end",
        path.display()
    );
    let header: serde_json::Value = serde_json::from_slice(&b[8..8 + n])
        .unwrap_or_else(|e| panic!("{}: header is not JSON: {e}", path.display()));
    let mut end = 0u64;
    for (k, v) in header.as_object().unwrap() {
        if k == "__metadata__" {
            continue;
        }
        end = end.max(v["data_offsets"][1].as_u64().unwrap());
    }
    assert_eq!(
        (b.len() - 8 - n) as u64,
        end,
        "{}: data section is incomplete",
        path.display()
    );
}

/// Every final-named file under `dir` is complete.
fn check_outputs(dir: &Path, what: &str) {
    for rel in tree(dir) {
        let name = rel.file_name().unwrap().to_string_lossy().to_string();
        if name.ends_with(".tmp") {
            continue;
        }
        let p = dir.join(&rel);
        if name.ends_with(".mcap") {
            if let Err(e) = you2me_core::format::load_sequence(&p) {
                panic!("{what}: {} exists but does not load: {e}", rel.display());
            }
        } else if name.ends_with(".json") {
            let text = std::fs::read(&p).unwrap();
            if let Err(e) = serde_json::from_slice::<serde_json::Value>(&text) {
                panic!(
                    "{what}: {} exists but is not valid JSON ({} bytes): {e}",
                    rel.display(),
                    text.len()
                );
            }
        } else if name.ends_with(".safetensors") {
            check_safetensors(&p);
        }
    }
    let _ = temporaries(dir);
}

fn manifest_files(data: &Path) -> Vec<String> {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap())
            .unwrap();
    m["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["file"].as_str().unwrap().to_string())
        .collect()
}

fn manifest_names(data: &Path) -> Vec<String> {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("manifest.json")).unwrap())
            .unwrap();
    m["sequences"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["sequence"].as_str().unwrap().to_string())
        .collect()
}

/// After a kill: every manifest entry (when there is a manifest) names a complete file.
fn check_data(data: &Path, what: &str) {
    check_outputs(data, what);
    if data.join("manifest.json").exists() {
        for f in manifest_files(data) {
            let p = data.join(&f);
            assert!(
                p.exists(),
                "{what}: manifest lists {f}, which does not exist"
            );
        }
    }
}

/// A model folder with model.json evaluates; one without is simply unfinished.
fn check_model(cwd: &Path, method: &str, eval_seqs: &str, config_out: &str, what: &str) {
    let model = cwd.join("data/models").join(method);
    check_outputs(&model, what);
    if model.join("model.json").exists() {
        let out = Command::new(bin())
            .args([
                "eval",
                "--data",
                "data",
                "--method",
                method,
                "--split",
                "alternating",
                "--sequences",
                eval_seqs,
                "--out",
                config_out,
                "--bootstrap",
                "20",
            ])
            .current_dir(cwd)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{what}: {} has model.json but eval fails: {}",
            model.display(),
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn killed_ingest_and_train_leave_only_complete_outputs_and_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let mut rng = Rng(0x5EED_2026);
    // 8 sequences (one per activity and capture) x 150 frames, with images
    run_ok_in(
        cwd,
        &[
            "synth",
            "--out",
            "release",
            "--captures",
            "kinect,panoptic",
            "--frames",
            "150",
            "--seed",
            "3",
        ],
    );
    let data = cwd.join("data");
    let ingest = ["ingest", "release", "--out", "data", "--jobs", "2"];
    // calibrate the kill window on the duration of an uninterrupted run in a scratch folder
    let t = Instant::now();
    run_ok_in(
        cwd,
        &["ingest", "release", "--out", "scratch-data", "--jobs", "2"],
    );
    let ingest_ms = (t.elapsed().as_millis() as u64).max(200);
    std::fs::remove_dir_all(cwd.join("scratch-data")).unwrap();
    let mut killed = 0;
    for round in 0..5 {
        let delay = rng.below(ingest_ms);
        killed += run_and_kill(cwd, &ingest, Duration::from_millis(delay)) as usize;
        check_data(
            &data,
            &format!("ingest killed after {delay} ms (round {round})"),
        );
    }
    eprintln!("ingest: {killed} of 5 runs killed mid-way (window {ingest_ms} ms)");
    let out = run_ok_in(cwd, &ingest);
    assert!(out.contains("ingested") || out.contains("skipped"), "{out}");
    let files = manifest_files(&data);
    assert_eq!(files.len(), 8, "{files:?}");
    for f in &files {
        you2me_core::format::load_sequence(&data.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    check_outputs(&data, "ingest rerun");
    for c in ["kinect", "panoptic"] {
        let left: Vec<_> = temporaries(&data.join(c));
        assert!(left.is_empty(), "the rerun sweeps {c}/: {left:?}");
    }
    let names = manifest_names(&data);
    let eval_seqs = format!("{},{}", names[0], names[names.len() - 1]);

    // train motiongraph
    let mg = [
        "train",
        "--data",
        "data",
        "--method",
        "motiongraph",
        "--split",
        "alternating",
    ];
    let t = Instant::now();
    run_ok_in(
        cwd,
        &[
            "train",
            "--data",
            "data",
            "--method",
            "motiongraph",
            "--split",
            "alternating",
            "--out",
            "scratch-mg",
        ],
    );
    let mg_ms = (t.elapsed().as_millis() as u64).max(200);
    std::fs::remove_dir_all(cwd.join("scratch-mg")).unwrap();
    let mut killed = 0;
    for round in 0..4 {
        // fresh folder each round but the last, whose state the rerun must cope with
        if round < 3 {
            let _ = std::fs::remove_dir_all(cwd.join("data/models/motiongraph"));
        }
        let delay = rng.below(mg_ms);
        killed += run_and_kill(cwd, &mg, Duration::from_millis(delay)) as usize;
        check_model(
            cwd,
            "motiongraph",
            &eval_seqs,
            "results-check",
            &format!("train motiongraph killed after {delay} ms (round {round})"),
        );
    }
    eprintln!("train motiongraph: {killed} of 4 runs killed mid-way (window {mg_ms} ms)");
    run_ok_in(cwd, &mg);
    run_ok_in(
        cwd,
        &[
            "eval",
            "--data",
            "data",
            "--method",
            "motiongraph",
            "--split",
            "alternating",
            "--sequences",
            &eval_seqs,
            "--out",
            "results",
            "--bootstrap",
            "50",
        ],
    );
    assert!(cwd.join("results/motiongraph/metrics.json").exists());

    // train ours (small preset, 3 epochs), killed mid-training, resumed from checkpoints
    std::fs::write(cwd.join("ours.json"), r#"{"preset":"small","epochs":3}"#).unwrap();
    let ours = [
        "train",
        "--data",
        "data",
        "--method",
        "ours",
        "--split",
        "alternating",
        "--config",
        "ours.json",
    ];
    let t = Instant::now();
    run_ok_in(
        cwd,
        &[
            "train",
            "--data",
            "data",
            "--method",
            "ours",
            "--split",
            "alternating",
            "--config",
            "ours.json",
            "--out",
            "scratch-ours",
        ],
    );
    let ours_ms = (t.elapsed().as_millis() as u64).max(200);
    std::fs::remove_dir_all(cwd.join("scratch-ours")).unwrap();
    let mut killed = 0;
    for round in 0..4 {
        // rounds 0 and 1 start from an empty folder; rounds 2 and 3 accumulate, each resuming
        // the previous one's checkpoints, and the rerun below resumes round 3's
        if round < 2 {
            let _ = std::fs::remove_dir_all(cwd.join("data/models/ours"));
        }
        // after the start-up (loading the data), inside the training
        let delay = ours_ms / 5 + rng.below(ours_ms * 3 / 5);
        killed += run_and_kill(cwd, &ours, Duration::from_millis(delay)) as usize;
        check_model(
            cwd,
            "ours",
            &eval_seqs,
            "results-check",
            &format!("train ours killed after {delay} ms (round {round})"),
        );
    }
    eprintln!("train ours: {killed} of 4 runs killed mid-way (window {ours_ms} ms)");
    run_ok_in(cwd, &ours);
    check_outputs(&cwd.join("data/models/ours"), "train ours rerun");
    let left: Vec<_> = temporaries(&cwd.join("data/models/ours"))
        .into_iter()
        .filter(|p| p.parent().is_some_and(|d| d.as_os_str().is_empty()))
        .collect();
    assert!(
        left.is_empty(),
        "the rerun sweeps the model folder: {left:?}"
    );
    run_ok_in(
        cwd,
        &[
            "eval",
            "--data",
            "data",
            "--method",
            "ours",
            "--split",
            "alternating",
            "--sequences",
            &eval_seqs,
            "--out",
            "results",
            "--bootstrap",
            "50",
        ],
    );
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(cwd.join("results/ours/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["method"], "ours", "{m}");
}

/// One full run in `cwd` with relative paths (so that no absolute path can enter an output).
fn full_run(cwd: &Path, seed: u64) {
    let s = seed.to_string();
    run_ok_in(
        cwd,
        &[
            "synth",
            "--out",
            "release",
            "--captures",
            "kinect,panoptic",
            "--frames",
            "60",
            "--seed",
            &s,
        ],
    );
    run_ok_in(cwd, &["ingest", "release", "--out", "data", "--jobs", "2"]);
    run_ok_in(
        cwd,
        &[
            "train",
            "--data",
            "data",
            "--method",
            "motiongraph",
            "--split",
            "alternating",
            "--seed",
            &s,
        ],
    );
    let names = manifest_names(&cwd.join("data"));
    let seqs = format!("{},{}", names[0], names[names.len() - 1]);
    run_ok_in(
        cwd,
        &[
            "eval",
            "--data",
            "data",
            "--method",
            "motiongraph",
            "--split",
            "alternating",
            "--sequences",
            &seqs,
            "--out",
            "results",
            "--bootstrap",
            "100",
            "--seed",
            &s,
        ],
    );
}

#[test]
fn same_seed_gives_byte_identical_outputs() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    full_run(a.path(), 9);
    full_run(b.path(), 9);
    let pick = |dir: &Path| -> Vec<PathBuf> {
        tree(dir)
            .into_iter()
            .filter(|p| {
                let n = p.file_name().unwrap().to_string_lossy().to_string();
                n.ends_with(".mcap") || n == "model.json" || n == "metrics.json"
            })
            .collect()
    };
    let fa = pick(a.path());
    let fb = pick(b.path());
    assert_eq!(fa, fb, "the same files");
    assert_eq!(
        fa.iter()
            .filter(|p| p.to_string_lossy().ends_with(".mcap"))
            .count(),
        8,
        "{fa:?}"
    );
    assert!(
        fa.iter()
            .any(|p| p.ends_with("data/models/motiongraph/model.json")),
        "{fa:?}"
    );
    assert!(
        fa.iter()
            .any(|p| p.ends_with("results/motiongraph/metrics.json")),
        "{fa:?}"
    );
    let mut differ = Vec::new();
    for rel in &fa {
        let (x, y) = (
            std::fs::read(a.path().join(rel)).unwrap(),
            std::fs::read(b.path().join(rel)).unwrap(),
        );
        if x != y {
            // name the first differing line of text files (JSON), the size otherwise
            let (tx, ty) = (String::from_utf8_lossy(&x), String::from_utf8_lossy(&y));
            let first = tx.lines().zip(ty.lines()).find(|(l, r)| l != r);
            differ.push(match first {
                Some((l, r)) if !rel.to_string_lossy().ends_with(".mcap") => {
                    format!("{}: {:?} vs {:?}", rel.display(), l.trim(), r.trim())
                }
                _ => format!("{} ({} vs {} bytes)", rel.display(), x.len(), y.len()),
            });
        }
    }
    assert!(
        differ.is_empty(),
        "differ between two runs with seed 9: {differ:?}"
    );
}
