//! The written outputs: metrics.json, Parquet tables (read back by polars and pyarrow), streaming
//! equals batch.

use super::statistics::dataset;
use super::*;

// ---------------------------------------------------------------- outputs

#[test]
fn outputs_round_trip_and_parquet_reads_back() {
    use polars::prelude::*;
    let (g, p) = dataset(9, 1.0, 1.0);
    let frames: usize = g
        .iter()
        .map(|s| s.released.len() * s.capture.joint_set().len())
        .sum();
    for protocol in Protocol::ALL {
        let e = evaluate("ours", &g, &p, &opts(protocol)).unwrap();
        assert_eq!(e.table.rows(), frames);
        let dir = tempfile::tempdir().unwrap();
        e.write(dir.path()).unwrap();
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|d| d.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 2, "no temporary left behind: {names:?}");
        let back = load_metrics(dir.path().join("metrics.json")).unwrap();
        assert_eq!(back, e.metrics);
        let file = std::fs::File::open(dir.path().join("errors.parquet")).unwrap();
        let df = ParquetReader::new(file).finish().unwrap();
        assert_eq!(df.height(), frames);
        let cols: Vec<String> = df
            .get_column_names()
            .iter()
            .map(|c| c.to_string())
            .collect();
        assert_eq!(
            cols,
            [
                "method", "protocol", "capture", "sequence", "activity", "frame", "joint", "part",
                "error_cm"
            ]
        );
        assert_eq!(df.column("frame").unwrap().dtype(), &DataType::UInt32);
        assert_eq!(df.column("error_cm").unwrap().dtype(), &DataType::Float64);
        let nulls = df.column("error_cm").unwrap().null_count();
        // clean: the Kinect origin joint in every Kinect frame; you2me: nothing is NaN.
        let kinect_frames: usize = g
            .iter()
            .filter(|s| s.capture == Capture::Kinect)
            .map(|s| s.released.len())
            .sum();
        assert_eq!(
            nulls,
            if protocol == Protocol::Clean {
                kinect_frames
            } else {
                0
            }
        );
        let first = df.column("frame").unwrap().u32().unwrap().get(0);
        assert_eq!(first, Some(1));
        let m = df
            .column("method")
            .unwrap()
            .str()
            .unwrap()
            .get(0)
            .map(|s| s.to_string());
        assert_eq!(m.as_deref(), Some("ours"));
        let part = df
            .column("part")
            .unwrap()
            .str()
            .unwrap()
            .get(0)
            .map(|s| s.to_string());
        assert_eq!(part.as_deref(), Some("lower"), "SpineBase is a lower joint");
    }
    // A capture without sequences is written as {}.
    let only_kinect: Vec<GroundTruth> = g
        .iter()
        .filter(|s| s.capture == Capture::Kinect)
        .cloned()
        .collect();
    let pk: Vec<SequencePrediction> = p
        .iter()
        .filter(|s| s.capture == Capture::Kinect)
        .cloned()
        .collect();
    let e = evaluate("ours", &only_kinect, &pk, &opts(Protocol::You2Me)).unwrap();
    let json = serde_json::to_value(&e.metrics).unwrap();
    assert_eq!(json["captures"]["panoptic"], serde_json::json!({}));
}

#[test]
fn a_table_larger_than_a_row_group_is_written_in_blocks_and_reads_back_whole() {
    use polars::prelude::*;
    // 3 sequences whose rows straddle the row-group boundary at unaligned places
    let sequences: Vec<SequenceErrors> = (0..3)
        .map(|k| SequenceErrors {
            capture: if k == 1 {
                Capture::Panoptic
            } else {
                Capture::Kinect
            },
            sequence: format!("1-convo{k}"),
            activity: Activity::Conversation,
            joints: if k == 1 { 19 } else { 25 },
            errors_cm: (0..(if k == 1 { 19 } else { 25 }) * (1000 + 7 * k))
                .map(|i| {
                    if i % 97 == 5 {
                        f64::NAN
                    } else {
                        (i * 31 % 1009) as f64 / 10.0
                    }
                })
                .collect::<Vec<f64>>()
                .into(),
        })
        .collect();
    let table = FrameErrors {
        method: "ours".into(),
        protocol: Protocol::Clean,
        sequences,
    };
    assert!(
        table.rows() > crate::table::ROW_GROUP_ROWS,
        "the test needs two row groups"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("errors.parquet");
    table.write_parquet(&path).unwrap();
    let back = ParquetReader::new(std::fs::File::open(&path).unwrap())
        .finish()
        .unwrap();
    let whole = table.to_dataframe().unwrap();
    assert_eq!(back.height(), table.rows());
    assert!(
        back.equals_missing(&whole),
        "the blocks read back as the whole table, in order"
    );
    // a block is exactly the corresponding slice of the whole table
    let (a, b) = (
        crate::table::ROW_GROUP_ROWS - 3,
        crate::table::ROW_GROUP_ROWS + 40_000,
    );
    assert!(table
        .rows_dataframe(a, b)
        .unwrap()
        .equals_missing(&whole.slice(a as i64, b - a)));
}

#[test]
fn pyarrow_reads_the_parquet_file() {
    let python = std::process::Command::new("python3")
        .arg("-c")
        .arg("import pyarrow.parquet")
        .output();
    match python {
        Err(e) => {
            println!("skipped: python3 is not available ({e})");
            return;
        }
        Ok(out) if !out.status.success() => {
            println!(
                "skipped: pyarrow is not importable: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            );
            return;
        }
        Ok(_) => {}
    }
    let (g, p) = dataset(10, 1.0, 1.0);
    let e = evaluate("ours", &g, &p, &opts(Protocol::Clean)).unwrap();
    let dir = tempfile::tempdir().unwrap();
    e.write(dir.path()).unwrap();
    let file = dir.path().join("errors.parquet");
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg("import sys, pyarrow.parquet as pq; t = pq.read_table(sys.argv[1]); print(t.num_rows, t.column('error_cm').null_count)")
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pyarrow failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let got: Vec<usize> = text
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    let nulls: usize = e
        .table
        .sequences
        .iter()
        .flat_map(|s| s.errors_cm.to_vec().unwrap())
        .filter(|v| !v.is_finite())
        .count();
    assert_eq!(got, vec![e.table.rows(), nulls]);
}

// ---------------------------------------------------------------- one sequence at a time

#[test]
fn sequences_scored_one_by_one_summarise_to_the_batch_result() {
    let (g, p) = dataset(5, 1.5, 0.5);
    for protocol in Protocol::ALL {
        let batch = evaluate("ours", &g, &p, &opts(protocol)).unwrap();
        // in reverse order, as a caller streaming through the manifest might
        let scored: Vec<ScoredSequence> = g
            .iter()
            .zip(&p)
            .rev()
            .map(|(g, p)| score_sequence(g, p, &opts(protocol)).unwrap())
            .collect();
        let one_by_one = summarise("ours", scored, &opts(protocol)).unwrap();
        assert_eq!(one_by_one.metrics, batch.metrics, "{protocol}");
        // the tables hold NaN for excluded joint-frames: compare bit patterns
        let bits = |e: &Evaluation| -> Vec<(String, Vec<u64>)> {
            e.table
                .sequences
                .iter()
                .map(|s| {
                    (
                        s.sequence.clone(),
                        s.errors_cm
                            .to_vec()
                            .unwrap()
                            .iter()
                            .map(|v| v.to_bits())
                            .collect(),
                    )
                })
                .collect()
        };
        assert_eq!(bits(&one_by_one), bits(&batch), "{protocol}");
        // block by block, with the errors parked in a spill: the same numbers, the same bits,
        // the same errors.parquet
        for block in [1usize, 7, 1000] {
            let spill = crate::ErrorSpill::new().unwrap();
            let scored: Vec<ScoredSequence> = g
                .iter()
                .zip(&p)
                .map(|(g, p)| {
                    let mut widths = crate::ShoulderWidths::default();
                    widths.push(g.capture, &g.released, g.confidence.as_deref());
                    let mut s = crate::SequenceScorer::new(
                        g.capture,
                        &g.sequence,
                        g.activity,
                        protocol,
                        &widths,
                        None,
                        Some(spill.clone()),
                    )
                    .unwrap();
                    for start in (0..g.released.len()).step_by(block) {
                        let end = (start + block).min(g.released.len());
                        s.push(
                            &g.released[start..end],
                            g.confidence.as_ref().map(|c| &c[start..end]),
                            &p.poses.slice(start, end),
                        )
                        .unwrap();
                    }
                    s.finish().unwrap()
                })
                .collect();
            let streamed = summarise("ours", scored, &opts(protocol)).unwrap();
            assert_eq!(streamed.metrics, batch.metrics, "{protocol}, block {block}");
            assert_eq!(bits(&streamed), bits(&batch), "{protocol}, block {block}");
            let dir = tempfile::tempdir().unwrap();
            streamed.write(&dir.path().join("a")).unwrap();
            batch.write(&dir.path().join("b")).unwrap();
            let read = |d: &str| std::fs::read(dir.path().join(d).join("errors.parquet")).unwrap();
            assert_eq!(read("a"), read("b"), "{protocol}, block {block}");
        }
    }
    // the same sequence twice, a prediction of another sequence, a protocol mix: errors
    let twice = vec![
        score_sequence(&g[0], &p[0], &opts(Protocol::Clean)).unwrap(),
        score_sequence(&g[0], &p[0], &opts(Protocol::Clean)).unwrap(),
    ];
    let e = summarise("ours", twice, &opts(Protocol::Clean)).unwrap_err();
    assert!(e.to_string().contains(&g[0].sequence), "{e}");
    let other = p.iter().find(|x| x.sequence != g[0].sequence).unwrap();
    assert!(score_sequence(&g[0], other, &opts(Protocol::Clean)).is_err());
    let mixed = vec![
        score_sequence(&g[0], &p[0], &opts(Protocol::You2Me)).unwrap(),
        score_sequence(&g[1], &p[1], &opts(Protocol::Clean)).unwrap(),
    ];
    assert!(summarise("ours", mixed, &opts(Protocol::Clean)).is_err());
    assert!(matches!(
        summarise("ours", Vec::new(), &opts(Protocol::Clean)),
        Err(EvalError::NoSequences)
    ));
}
