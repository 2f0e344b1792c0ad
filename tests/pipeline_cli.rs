//! End-to-end: synth -> ingest -> train -> eval -> report through the CLI, external
//! predictions, and the user-facing errors of train/eval.

mod common;
use common::*;
use std::path::Path;

#[test]
fn baselines_train_eval_and_report() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path());
    let d = data.to_str().unwrap();
    let results = tmp.path().join("results");
    let r = results.to_str().unwrap();
    // eval before train names the train command
    let out = run(&[
        "eval",
        "--data",
        d,
        "--method",
        "stand",
        "--split",
        "alternating",
        "--out",
        r,
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        stderr(&out).contains("you2me-bench train --data"),
        "{}",
        stderr(&out)
    );
    for m in ["stand", "sit", "motiongraph"] {
        run_ok(&[
            "train",
            "--data",
            d,
            "--method",
            m,
            "--split",
            "alternating",
        ]);
        let card = read_json(&data.join("models").join(m).join("model.json"));
        assert_eq!(card["method"], m);
        assert!(!card["train_sequences"].as_array().unwrap().is_empty());
        for protocol in ["you2me", "clean"] {
            let rp = results.join(protocol);
            run_ok(&[
                "eval",
                "--data",
                d,
                "--method",
                m,
                "--split",
                "alternating",
                "--protocol",
                protocol,
                "--out",
                rp.to_str().unwrap(),
                "--bootstrap",
                "200",
            ]);
            let metrics = read_json(&rp.join(m).join("metrics.json"));
            assert_eq!(metrics["protocol"], protocol);
            for cap in ["kinect", "panoptic"] {
                let o = &metrics["captures"][cap]["overall"];
                let all = o["all_cm"].as_f64().unwrap();
                assert!(all > 0.5 && all < 60.0, "{m} {cap} {protocol}: {all}");
                assert_eq!(
                    metrics["captures"][cap]["per_activity"]
                        .as_object()
                        .unwrap()
                        .len(),
                    4
                );
            }
            assert!(rp.join(m).join("errors.parquet").exists());
        }
    }
    // a seed gives byte-identical metrics
    let again = tmp.path().join("again");
    run_ok(&[
        "eval",
        "--data",
        d,
        "--method",
        "motiongraph",
        "--split",
        "alternating",
        "--protocol",
        "clean",
        "--out",
        again.to_str().unwrap(),
        "--bootstrap",
        "200",
    ]);
    assert_eq!(
        std::fs::read(again.join("motiongraph/metrics.json")).unwrap(),
        std::fs::read(results.join("clean/motiongraph/metrics.json")).unwrap()
    );
    // pyarrow reads the per-frame table
    if python_with("pyarrow").is_ok() {
        let p = results.join("clean/stand/errors.parquet");
        let o = std::process::Command::new("python3")
            .args(["-c", "import sys, pyarrow.parquet as pq; t = pq.read_table(sys.argv[1]); print(t.num_rows, ','.join(t.column_names))", p.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8_lossy(&o.stdout);
        let rows: usize = text.split_whitespace().next().unwrap().parse().unwrap();
        assert_eq!(rows, 4 * 150 * 25 + 4 * 150 * 19, "{text}");
        assert!(text.contains("error_cm"));
    } else {
        eprintln!(
            "SKIPPED the pyarrow check: {}",
            python_with("pyarrow").unwrap_err()
        );
    }
    // compare: two runs of motiongraph against stand, as a table and as JSON
    let clean = results.join("clean");
    let (mg, st) = (clean.join("motiongraph"), clean.join("stand"));
    let (mg, st, mg2) = (
        mg.to_str().unwrap(),
        st.to_str().unwrap(),
        again.join("motiongraph"),
    );
    let table = run_ok(&[
        "compare",
        "--a",
        mg,
        mg2.to_str().unwrap(),
        "--b",
        st,
        "--bootstrap",
        "300",
    ]);
    assert!(
        table.contains("| kinect | all | upper | 4 |")
            && table.contains("| panoptic | all | all | 4 |"),
        "{table}"
    );
    let by = run_ok(&[
        "compare",
        "--a",
        mg,
        "--b",
        st,
        "--bootstrap",
        "300",
        "--by-activity",
    ]);
    assert!(
        by.contains("| kinect | conversation | upper | 1 |")
            && by.contains("| panoptic | sports | lower | 1 |"),
        "{by}"
    );
    let json: serde_json::Value = serde_json::from_str(&run_ok(&[
        "compare",
        "--a",
        mg,
        "--b",
        st,
        "--json",
        "--bootstrap",
        "300",
    ]))
    .unwrap();
    let rows = json["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    let m = read_json(&clean.join("motiongraph/metrics.json"));
    let s = read_json(&clean.join("stand/metrics.json"));
    let diff = m["captures"]["kinect"]["overall"]["upper_cm"]
        .as_f64()
        .unwrap()
        - s["captures"]["kinect"]["overall"]["upper_cm"]
            .as_f64()
            .unwrap();
    let row = rows
        .iter()
        .find(|r| r["capture"] == "kinect" && r["part"] == "upper")
        .unwrap();
    assert!(
        (row["diff_cm"].as_f64().unwrap() - diff).abs() < 1e-9,
        "{row} vs {diff}"
    );
    // with control runs (here the same runs again) the interaction is exactly 0
    let inter: serde_json::Value = serde_json::from_str(&run_ok(&[
        "compare",
        "--a",
        mg,
        "--b",
        st,
        "--control-a",
        mg,
        "--control-b",
        st,
        "--json",
        "--bootstrap",
        "300",
    ]))
    .unwrap();
    let rows = inter["interaction"].as_array().unwrap();
    assert_eq!(rows.len(), 6);
    assert!(
        rows.iter().all(|r| r["diff_cm"].as_f64() == Some(0.0)),
        "{rows:?}"
    );
    let half = run(&["compare", "--a", mg, "--b", st, "--control-a", mg]);
    assert_eq!(half.status.code(), Some(1), "control runs on one side only");
    // runs of two protocols do not mix
    let mixed = run(&[
        "compare",
        "--a",
        mg,
        "--b",
        results.join("you2me/stand").to_str().unwrap(),
    ]);
    assert_eq!(mixed.status.code(), Some(1));
    assert!(stderr(&mixed).contains("protocol"), "{}", stderr(&mixed));
    // report, with and without --latex
    let report_to = |name: &str, extra: &[&str]| {
        let out = tmp.path().join(name);
        let (you2me, clean) = (results.join("you2me"), results.join("clean"));
        let mut args = vec!["report", "--results", you2me.to_str().unwrap()];
        args.extend([clean.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        args.extend(extra);
        run_ok(&args);
        out
    };
    let report = report_to("report", &["--latex"]);
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    assert!(md.contains("motiongraph") && md.contains("stand"), "{md}");
    latex_tables_compile(&report.join("latex"));
    // --latex adds files and changes none
    let plain = report_to("report-plain", &[]);
    assert!(!plain.join("latex").exists());
    for f in tree(&plain) {
        assert_eq!(
            std::fs::read(plain.join(&f)).unwrap(),
            std::fs::read(report.join(&f)).unwrap(),
            "{f:?}"
        );
    }
    let svgs: Vec<_> = tree(&report)
        .into_iter()
        .filter(|p| p.extension().is_some_and(|e| e == "svg"))
        .collect();
    assert!(svgs.len() >= 3, "{svgs:?}");
    for s in &svgs {
        assert!(
            md.contains(&s.display().to_string()),
            "report.md links {s:?}"
        );
    }
}

/// The LaTeX tables of a report: one fragment per table, and `tables.tex` compiles with
/// pdflatex. `YOU2ME_BENCH_REQUIRE_LATEX=1` (the README's test command sets it) makes a
/// missing pdflatex a failure instead of a skipped compile.
fn latex_tables_compile(dir: &Path) {
    let doc = std::fs::read_to_string(dir.join("tables.tex")).unwrap();
    for stem in ["you2me-table1", "clean-table1", "clean-per-activity-kinect"] {
        let fragment = std::fs::read_to_string(dir.join(format!("{stem}.tex"))).unwrap();
        assert!(doc.contains(&fragment), "{stem} is in tables.tex");
        assert!(
            fragment.contains("\\toprule") && fragment.contains("\\textbf{"),
            "{fragment}"
        );
    }
    let out = std::process::Command::new("pdflatex")
        .args(["-interaction=nonstopmode", "-halt-on-error", "tables.tex"])
        .current_dir(dir)
        .output();
    match out {
        Ok(o) => assert!(
            o.status.success() && dir.join("tables.pdf").is_file(),
            "pdflatex failed:\n{}",
            String::from_utf8_lossy(&o.stdout)
        ),
        Err(e) if std::env::var("YOU2ME_BENCH_REQUIRE_LATEX").is_ok_and(|v| v == "1") => {
            panic!("pdflatex is required here and cannot run: {e}")
        }
        Err(e) => eprintln!("pdflatex not run ({e}); the LaTeX is checked by the unit tests"),
    }
}

#[test]
fn external_predictions_equal_to_the_truth_score_zero() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path());
    let preds = tmp.path().join("preds");
    let manifest = read_json(&data.join("manifest.json"));
    let mut names = Vec::new();
    for e in manifest["sequences"].as_array().unwrap() {
        let seq =
            you2me_core::format::load_sequence(&data.join(e["file"].as_str().unwrap())).unwrap();
        let dir = preds.join(seq.meta.capture.name()).join(&seq.meta.sequence);
        std::fs::create_dir_all(&dir).unwrap();
        for (i, pose) in seq.wearer_released.iter().enumerate() {
            let line: Vec<String> = pose
                .iter()
                .flat_map(|p| p.iter())
                .map(|v| format!("{v}"))
                .collect();
            // commas for Kinect (as sample.py writes), spaces for Panoptic
            let sep = if seq.meta.capture == you2me_core::Capture::Kinect {
                ","
            } else {
                " "
            };
            std::fs::write(dir.join(format!("r{}.txt", i + 1)), line.join(sep) + "\r\n").unwrap();
        }
        names.push(seq.meta.sequence.clone());
    }
    let d = data.to_str().unwrap();
    let out = tmp.path().join("results");
    run_ok(&[
        "eval",
        "--data",
        d,
        "--method",
        "external",
        "--predictions",
        preds.to_str().unwrap(),
        "--sequences",
        &names.join(","),
        "--out",
        out.to_str().unwrap(),
        "--bootstrap",
        "100",
    ]);
    let m = read_json(&out.join("external/metrics.json"));
    for cap in ["kinect", "panoptic"] {
        let o = &m["captures"][cap]["overall"];
        assert!(o["all_cm"].as_f64().unwrap().abs() < 1e-9, "{cap}: {o}");
    }
    // read block by block: blocks of 7 frames give the same bytes
    let out7 = tmp.path().join("results7");
    let o = std::process::Command::new(bin())
        .args([
            "eval",
            "--data",
            d,
            "--method",
            "external",
            "--predictions",
            preds.to_str().unwrap(),
            "--sequences",
            &names.join(","),
            "--out",
            out7.to_str().unwrap(),
            "--bootstrap",
            "100",
        ])
        .env("YOU2ME_BENCH_BLOCK_FRAMES", "7")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    for f in ["metrics.json", "errors.parquet", "extras.json"] {
        assert_eq!(
            std::fs::read(out7.join("external").join(f)).unwrap(),
            std::fs::read(out.join("external").join(f)).unwrap(),
            "{f}"
        );
    }
    // a prediction beyond the last frame names the file
    let seq_dir = preds.join("kinect").join(&names[0]);
    let frames = std::fs::read_dir(&seq_dir).unwrap().count();
    let extra = seq_dir.join(format!("r{}.txt", frames + 1));
    std::fs::copy(seq_dir.join("r1.txt"), &extra).unwrap();
    let o = run(&[
        "eval",
        "--data",
        d,
        "--method",
        "external",
        "--predictions",
        preds.to_str().unwrap(),
        "--sequences",
        &names[0],
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(
        stderr(&o).contains(&format!("r{}.txt", frames + 1)),
        "{}",
        stderr(&o)
    );
    std::fs::remove_file(&extra).unwrap();
    // a wrong number count names the file
    let bad = preds.join("kinect").join(&names[0]).join("r3.txt");
    std::fs::write(&bad, "1,2,3").unwrap();
    let o = run(&[
        "eval",
        "--data",
        d,
        "--method",
        "external",
        "--predictions",
        preds.to_str().unwrap(),
        "--sequences",
        &names[0],
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("r3.txt"), "{}", stderr(&o));
}

#[test]
fn usage_errors_exit_2() {
    for args in [
        vec!["train", "--method", "nonsense"],
        vec!["eval", "--method", "stand", "--protocol", "matlab"],
        vec!["synth", "--out", "x", "--captures", "vicon"],
        vec!["synth", "--out", "x", "--kinect-roll", "60"],
        vec!["synth", "--out", "x", "--sequences-per-session", "0"],
        vec!["frobnicate"],
    ] {
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(!stderr(&o).contains("panicked"));
    }
}

/// `eval` streams a sequence block by block (stand, sit, MotionGraph, which answers late, and
/// the You2Me models): the block size changes no byte of any output, under either protocol,
/// with OpenPose or random o_t.
#[test]
fn eval_outputs_do_not_depend_on_the_block_size() {
    let tmp = tempfile::tempdir().unwrap();
    let data = dataset(tmp.path());
    let d = data.to_str().unwrap();
    let cfg = tmp.path().join("small.json");
    std::fs::write(&cfg, r#"{"preset": "small", "epochs": 2}"#).unwrap();
    run_ok(&[
        "train",
        "--data",
        d,
        "--method",
        "stand",
        "--split",
        "alternating",
    ]);
    run_ok(&[
        "train",
        "--data",
        d,
        "--method",
        "ours",
        "--split",
        "alternating",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    let graph_cfg = tmp.path().join("graph.json");
    std::fs::write(&graph_cfg, r#"{"k_upper": 80, "k_lower": 20}"#).unwrap();
    run_ok(&[
        "train",
        "--data",
        d,
        "--method",
        "motiongraph2",
        "--split",
        "alternating",
        "--config",
        graph_cfg.to_str().unwrap(),
    ]);
    let eval = |block: &str, out: &Path, method: &str, protocol: &str, ot: &str| {
        let o = std::process::Command::new(bin())
            .env("YOU2ME_BENCH_BLOCK_FRAMES", block)
            .args([
                "eval",
                "--data",
                d,
                "--method",
                method,
                "--split",
                "alternating",
                "--protocol",
                protocol,
                "--ot-source",
                ot,
                "--bootstrap",
                "100",
            ])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    for (method, ot) in [
        ("stand", "openpose"),
        ("motiongraph2", "openpose"),
        ("ours", "openpose"),
        ("ours", "random"),
    ] {
        for protocol in ["you2me", "clean"] {
            let mut outputs = Vec::new();
            for block in ["1", "7", "100000"] {
                let out = tmp.path().join(format!("r-{block}"));
                eval(block, &out, method, protocol, ot);
                let dir = out.join(if ot == "openpose" {
                    method.to_string()
                } else {
                    format!("{method}@ot-{ot}")
                });
                let files: Vec<Vec<u8>> = ["metrics.json", "errors.parquet", "extras.json"]
                    .iter()
                    .map(|f| std::fs::read(dir.join(f)).unwrap())
                    .collect();
                outputs.push(files);
                std::fs::remove_dir_all(&out).unwrap();
            }
            assert!(
                outputs.windows(2).all(|w| w[0] == w[1]),
                "{method} {protocol} {ot}: outputs differ between block sizes"
            );
        }
    }
}

/// DeconvNet reads each sequence's frames from a second reader of the file as it predicts,
/// in fixed chunks of frames: the block size changes no byte of its outputs, and a dataset
/// ingested without images is refused naming the file.
#[test]
fn deconvnet_streams_its_frames_whatever_the_block_size() {
    let tmp = tempfile::tempdir().unwrap();
    let release = tmp.path().join("release");
    run_ok(&[
        "synth",
        "--out",
        release.to_str().unwrap(),
        "--frames",
        "150",
        "--captures",
        "kinect",
        "--sequences-per-activity",
        "2",
        "--seed",
        "3",
    ]);
    let data = tmp.path().join("data");
    run_ok(&[
        "ingest",
        release.to_str().unwrap(),
        "--out",
        data.to_str().unwrap(),
    ]);
    let d = data.to_str().unwrap();
    let cfg = tmp.path().join("deconv.json");
    std::fs::write(&cfg, r#"{"preset": "small", "epochs": 1}"#).unwrap();
    run_ok(&[
        "train",
        "--data",
        d,
        "--method",
        "deconvnet",
        "--split",
        "alternating",
        "--config",
        cfg.to_str().unwrap(),
    ]);
    let mut outputs = Vec::new();
    // 150 frames: chunks of 64, 64 and 22, cut across blocks of 1, 7 and 100 frames
    for block in ["1", "7", "100", "100000"] {
        let out = tmp.path().join(format!("r-{block}"));
        let o = std::process::Command::new(bin())
            .env("YOU2ME_BENCH_BLOCK_FRAMES", block)
            .args([
                "eval",
                "--data",
                d,
                "--method",
                "deconvnet",
                "--split",
                "alternating",
                "--bootstrap",
                "100",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let dir = out.join("deconvnet");
        outputs.push(
            ["metrics.json", "errors.parquet", "extras.json"]
                .map(|f| std::fs::read(dir.join(f)).unwrap()),
        );
    }
    assert!(
        outputs.windows(2).all(|w| w[0] == w[1]),
        "deconvnet outputs differ between block sizes"
    );
    let bare = tmp.path().join("bare");
    run_ok(&[
        "ingest",
        release.to_str().unwrap(),
        "--out",
        bare.to_str().unwrap(),
        "--no-images",
    ]);
    let model = data.join("models/deconvnet");
    let o = run(&[
        "eval",
        "--data",
        bare.to_str().unwrap(),
        "--method",
        "deconvnet",
        "--model",
        model.to_str().unwrap(),
        "--split",
        "alternating",
        "--out",
        tmp.path().join("r-bare").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(
        e.contains(".mcap") && e.contains("--no-images") && !e.contains("panicked"),
        "{e}"
    );
    assert!(
        !tmp.path().join("r-bare/deconvnet").exists(),
        "a failed eval left results"
    );
}

/// The README's first command: `demo` runs the committed `experiments/demo.toml` (the
/// embedded default) end to end, reports its claims, and a rerun resumes (models kept) and
/// gives the same report and summary, byte for byte.
#[test]
fn demo_runs_the_committed_experiment_and_reruns_identically() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("demo");
    let printed = run_ok(&["demo", "--out", out.to_str().unwrap()]);
    let report = std::path::PathBuf::from(printed.trim());
    assert_eq!(report, out.join("report.md"));
    let committed = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/demo.toml"),
    )
    .unwrap();
    assert_eq!(
        std::fs::read_to_string(out.join("demo.toml")).unwrap(),
        committed,
        "the demo ran something else than the committed file"
    );
    let md = std::fs::read_to_string(&report).unwrap();
    let exp: toml::Value = toml::from_str(&committed).unwrap();
    for run in exp["run"].as_array().unwrap() {
        let name = run["name"].as_str().unwrap();
        assert!(
            md.contains(&format!("| {name} ")) || md.contains(&format!("`{name}`")),
            "report.md lacks {name}"
        );
    }
    // the claims: one row each in the report's opening section, all in summary.json
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let claims = exp["claim"].as_array().unwrap();
    assert_eq!(summary["claims"].as_array().unwrap().len(), claims.len());
    assert!(md.starts_with("# You2Me benchmark report"));
    let section = md.find("## Experiment `demo`").expect("the claims section");
    assert!(section < md.find("## Provenance").unwrap());
    for c in claims {
        let name = c["name"].as_str().unwrap();
        assert!(
            md.contains(&format!("| {name} |")),
            "the report lacks claim {name}"
        );
    }
    for c in summary["claims"].as_array().unwrap() {
        assert!(c["p"].as_f64().unwrap() >= 0.0 && c["p"].as_f64().unwrap() <= 1.0);
        assert!(c["diff_cm"].as_f64().unwrap().is_finite());
    }
    assert!(
        md.contains("experiments/orderings.toml"),
        "the report says where to go next"
    );
    let svgs: Vec<_> = tree(&out)
        .into_iter()
        .filter(|p| {
            p.extension().is_some_and(|e| e == "svg")
                && p.parent().is_some_and(|d| d.as_os_str().is_empty())
        })
        .collect();
    assert!(svgs.len() >= 3, "{svgs:?}");
    for svg in svgs {
        let text = std::fs::read_to_string(out.join(&svg)).unwrap();
        assert!(
            text.starts_with("<svg") || text.starts_with("<?xml"),
            "{}",
            svg.display()
        );
    }
    let model = out.join("models/main/ours/t0/model.json");
    let trained = std::fs::metadata(&model).unwrap().modified().unwrap();
    let summary_bytes = std::fs::read(out.join("summary.json")).unwrap();
    let again = run_ok(&["demo", "--out", out.to_str().unwrap()]);
    assert_eq!(again, printed);
    assert_eq!(
        std::fs::metadata(&model).unwrap().modified().unwrap(),
        trained,
        "the rerun retrained ours"
    );
    assert_eq!(
        std::fs::read_to_string(&report).unwrap(),
        md,
        "the rerun changed report.md"
    );
    assert_eq!(
        std::fs::read(out.join("summary.json")).unwrap(),
        summary_bytes,
        "the rerun changed summary.json"
    );
}
