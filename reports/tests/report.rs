//! End-to-end tests of the report writer: hand-made metrics in, `report.md` and SVGs out.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use you2me_core::{Capture, JointSet, Pose};
use you2me_eval::{CaptureMetrics, GroupMetrics, Interval, Metrics, Provenance};
use you2me_reports::{
    load_extras, load_results, write_report, Extras, ReportError, ReportInput, SeriesData, Snapshot,
};

fn iv(lo: f64, hi: f64) -> Option<Interval> {
    Some(Interval { lo, hi })
}

fn group(u: f64, l: f64, a: f64, frames: u64) -> GroupMetrics {
    GroupMetrics {
        upper_cm: u,
        lower_cm: l,
        all_cm: a,
        frames,
        coverage: Some(1.0),
        upper_ci: None,
        lower_ci: None,
        all_ci: None,
        mpjpe_cm: None,
        pa_mpjpe_cm: None,
        accel_cm: None,
        excluded: 0,
        mpjpe_ci: None,
        pa_mpjpe_ci: None,
        accel_ci: None,
        sequences: None,
    }
}

fn with_ci(mut g: GroupMetrics, d: f64) -> GroupMetrics {
    g.upper_ci = iv(g.upper_cm - d, g.upper_cm + d);
    g.lower_ci = iv(g.lower_cm - d, g.lower_cm + d);
    g.all_ci = iv(g.all_cm - d, g.all_cm + d);
    g
}

/// One capture's metrics: three sequences in two activities, every joint, intervals on the
/// groups. `base` shifts every number, so two methods differ everywhere.
fn capture(set: JointSet, base: f64, prefix: &str) -> CaptureMetrics {
    let seqs = [
        ("convo1", "conversation", 0.0),
        ("convo2", "conversation", 1.0),
        ("sport1", "sports", 3.0),
    ];
    let mut cm = CaptureMetrics::default();
    for (s, a, d) in seqs {
        let name = format!("{prefix}{s}");
        cm.per_sequence.insert(
            name.clone(),
            group(base + d + 1.0, base + d, base + d + 0.5, 100),
        );
        cm.sequence_activity.insert(name, a.to_string());
    }
    cm.per_activity.insert(
        "conversation".into(),
        with_ci(group(base + 1.5, base + 0.5, base + 1.0, 200), 0.4),
    );
    cm.per_activity.insert(
        "sports".into(),
        with_ci(group(base + 4.0, base + 3.0, base + 3.5, 100), 0.6),
    );
    let mut overall = group(base + 2.34, base + 1.31, base + 1.88, 300);
    overall.upper_ci = iv(base + 1.14, base + 3.36);
    overall.lower_ci = iv(base + 0.5, base + 2.0);
    overall.all_ci = iv(base + 1.0, base + 2.5);
    overall.sequences = Some(3);
    cm.overall = Some(overall);
    for (i, n) in set.names().iter().enumerate() {
        cm.per_joint.insert(n.to_string(), base + i as f64 * 0.5);
    }
    cm
}

fn provenance(ot: Option<&str>) -> Provenance {
    Provenance {
        tool_version: "0.2.0".into(),
        data_hash: "abc123".into(),
        split: "unofficial-age".into(),
        bootstrap_seed: 7,
        bootstrap_resamples: 500,
        model: Some(
            serde_json::json!({"k_upper": 700, "k_lower": 100, "lstm": {"hidden": 512, "layers": 2}}),
        ),
        ot_source: ot.map(str::to_string),
    }
}

/// `ours` (both captures) and `motiongraph` (Kinect only: its Panoptic cells must be "–").
fn two_methods() -> Vec<Metrics> {
    let mut ours = BTreeMap::new();
    ours.insert("kinect".to_string(), capture(JointSet::Kinect25, 13.0, ""));
    ours.insert(
        "panoptic".to_string(),
        capture(JointSet::Panoptic19, 5.0, "p-"),
    );
    let mut mg = BTreeMap::new();
    mg.insert("kinect".to_string(), capture(JointSet::Kinect25, 20.0, ""));
    mg.insert("panoptic".to_string(), CaptureMetrics::default());
    vec![
        Metrics {
            method: "motiongraph".into(),
            protocol: "you2me".into(),
            captures: mg,
            provenance: provenance(None),
        },
        Metrics {
            method: "ours".into(),
            protocol: "you2me".into(),
            captures: ours,
            provenance: provenance(Some("openpose")),
        },
    ]
}

/// A plausible person-centric Kinect pose (shoulder widths; axis 1 forward, 2 left, 3 up).
fn kinect_pose(reach: f64) -> Pose {
    vec![
        [0.0, 0.0, -1.3],
        [0.0, 0.0, 0.0],
        [0.0, 0.0, 0.75],
        [0.0, 0.0, 1.1],
        [0.0, 0.5, 0.55],
        [0.1 + reach, 0.6, -0.3],
        [0.3 + 2.0 * reach, 0.6, -1.0],
        [0.35 + 2.0 * reach, 0.6, -1.2],
        [0.0, -0.5, 0.55],
        [0.1, -0.6, -0.3],
        [0.3, -0.6, -1.0],
        [0.35, -0.6, -1.2],
        [0.0, 0.3, -1.4],
        [0.05, 0.3, -2.6],
        [0.0, 0.3, -3.8],
        [0.25, 0.3, -3.9],
        [0.0, -0.3, -1.4],
        [0.05, -0.3, -2.6],
        [0.0, -0.3, -3.8],
        [0.25, -0.3, -3.9],
        [0.0, 0.0, 0.6],
        [0.4 + 2.0 * reach, 0.6, -1.35],
        [0.4 + 2.0 * reach, 0.55, -1.2],
        [0.4, -0.6, -1.35],
        [0.4, -0.55, -1.2],
    ]
}

fn extras() -> Extras {
    let mut pred = kinect_pose(0.3);
    pred[24] = [f64::NAN; 3]; // a missing joint must not break the drawing
    let snap = Snapshot {
        capture: Capture::Kinect,
        sequence: "convo1".into(),
        frame: 42,
        joint_set: JointSet::Kinect25,
        truth: kinect_pose(0.0),
        predictions: vec![
            ("ours".into(), pred),
            ("motiongraph".into(), kinect_pose(0.6)),
        ],
        label: "best frame of ours".into(),
    };
    let n = 120;
    let ours: Vec<f64> = (0..n)
        .map(|i| 12.0 + 3.0 * ((i as f64) / 9.0).sin())
        .collect();
    let mut mg: Vec<f64> = (0..n)
        .map(|i| 20.0 + 4.0 * ((i as f64) / 13.0).cos())
        .collect();
    mg[50] = f64::NAN;
    let vis: Vec<f64> = (0..n)
        .map(|i| if (40..60).contains(&i) { 0.0 } else { 0.8 })
        .collect();
    let series = SeriesData {
        capture: Capture::Kinect,
        sequence: "convo1".into(),
        per_method_error_cm: vec![("ours".into(), ours), ("motiongraph".into(), mg)],
        interactee_visible: vis,
    };
    Extras {
        snapshots: vec![snap],
        series: vec![series],
        notes: vec!["motiongraph: K = 500, lambda = 1".into()],
    }
}

fn report_dir() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let md = write_report(&two_methods(), &extras(), dir.path()).unwrap();
    // For looking at the output by hand: YOU2ME_REPORT_KEEP=DIR keeps a copy of it.
    if let Ok(keep) = std::env::var("YOU2ME_REPORT_KEEP") {
        std::fs::create_dir_all(&keep).unwrap();
        for e in std::fs::read_dir(dir.path()).unwrap().flatten() {
            std::fs::copy(e.path(), Path::new(&keep).join(e.file_name())).unwrap();
        }
    }
    (dir, md)
}

/// The table (header, separator and rows) that follows a heading line starting with `heading`.
fn table_after<'a>(text: &'a str, heading: &str) -> Vec<&'a str> {
    let start = text
        .find(heading)
        .unwrap_or_else(|| panic!("no heading {heading:?} in\n{text}"));
    text[start..]
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .collect()
}

fn row<'a>(table: &[&'a str], first: &str) -> &'a str {
    let prefix = format!("| {first} |");
    table
        .iter()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("no row {first:?} in {table:#?}"))
}

fn cells(row: &str) -> Vec<String> {
    row.trim()
        .trim_matches('|')
        .split(" | ")
        .map(|c| c.trim().to_string())
        .collect()
}

fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("](") {
        let tail = &rest[i + 2..];
        let end = tail.find(')').unwrap();
        out.push(tail[..end].to_string());
        rest = &tail[end..];
    }
    out
}

#[test]
fn report_has_table_1_with_intervals_paper_column_and_missing_dashes() {
    let (_dir, md) = report_dir();
    assert_eq!(md.file_name().unwrap(), "report.md");
    let text = std::fs::read_to_string(&md).unwrap();
    let t1 = table_after(&text, "### Table 1");
    let header = cells(t1[0]);
    assert_eq!(header[1], "Kinect Upp");
    assert_eq!(header[6], "Panoptic All");
    assert_eq!(header[7], "paper (other data): Kinect Upp");
    assert_eq!(header.len(), 13);
    // Table 1 order: motiongraph before ours.
    let mg_pos = t1
        .iter()
        .position(|l| l.starts_with("| motiongraph |"))
        .unwrap();
    let ours_pos = t1.iter().position(|l| l.starts_with("| ours |")).unwrap();
    assert!(mg_pos < ours_pos);

    let ours = cells(row(&t1, "ours"));
    assert_eq!(ours[1], "15.3 [14.1, 16.4]");
    assert_eq!(ours[2], "14.3 [13.5, 15.0]");
    assert_eq!(ours[3], "14.9 [14.0, 15.5]");
    assert_eq!(ours[4], "7.3 [6.1, 8.4]");
    assert_eq!(&ours[7..], ["15.3", "12.9", "14.3", "6.5", "12.0", "8.6"]);

    let mg = cells(row(&t1, "motiongraph"));
    assert_eq!(mg[1], "22.3 [21.1, 23.4]");
    assert_eq!(
        &mg[4..7],
        ["–", "–", "–"],
        "motiongraph has no Panoptic results"
    );
    assert_eq!(&mg[7..], ["24.4", "15.7", "21.2", "11.9", "20.7", "15.2"]);
    assert!(
        text.contains("Paper rows from: motiongraph, ours (Table 1)."),
        "{text}"
    );
}

#[test]
fn report_has_provenance_supplementary_tables_and_paired_tests() {
    let (_dir, md) = report_dir();
    let text = std::fs::read_to_string(&md).unwrap();
    let prov = table_after(&text, "## Provenance");
    let ours = cells(row(&prov, "ours"));
    assert_eq!(ours[1], "you2me");
    assert_eq!(ours[3], "`abc123`");
    assert_eq!(ours[5], "7");
    assert_eq!(ours[6], "500");
    assert_eq!(ours[7], "openpose");
    assert_eq!(
        ours[8],
        "k_lower=100, k_upper=700, lstm.hidden=512, lstm.layers=2"
    );
    assert!(text.contains("- motiongraph: K = 500, lambda = 1"));

    // Per-activity, Kinect: our interval and the paper's Ours column.
    let act = table_after(&text, "### Supplementary: per-activity");
    let conv = cells(row(&act, "conversation"));
    assert_eq!(
        cells(act[0]),
        [
            "activity",
            "motiongraph",
            "ours",
            "paper (other data): ours"
        ]
    );
    assert_eq!(conv[1], "21.0 [20.6, 21.4]");
    assert_eq!(conv[2], "14.0 [13.6, 14.4]");
    assert_eq!(conv[3], "14.4");
    let sports = cells(row(&act, "sports"));
    assert_eq!(sports[3], "15.7");

    // Per-joint, Kinect: joint-set order and numbers.
    let pj = table_after(&text, "### Supplementary: per-joint");
    assert_eq!(cells(pj[2])[0], "SpineBase");
    assert_eq!(
        cells(row(&pj, "HandTipRight")),
        ["HandTipRight", "31.5", "24.5"]
    );
    // The joint groups with the paper's numbers beside.
    let start = text.find("| method | shoulders |").unwrap();
    let gt: Vec<&str> = text[start..]
        .lines()
        .take_while(|l| l.starts_with('|'))
        .collect();
    let g = cells(row(&gt, "ours"));
    // shoulders = mean(ShoulderLeft #4, ShoulderRight #8) = 13 + 0.5 * 6 = 16.0
    assert_eq!(g[1], "16.0");
    assert_eq!(g[7], "4.1");

    // Paired tests: ours vs motiongraph on Kinect, every part; ours is 7 cm better everywhere.
    let pt = table_after(&text, "### Paired tests");
    let all = pt
        .iter()
        .find(|l| l.starts_with("| motiongraph | kinect | All |"))
        .expect("paired row");
    let c = cells(all);
    assert_eq!(c[3], "-7.0");
    assert_eq!(c[4], "[-7.0, -7.0]");
    assert_eq!(c[6], "3");
    assert!(
        !pt.iter().any(|l| l.contains("| panoptic |")),
        "motiongraph has no Panoptic sequences"
    );
}

#[test]
fn every_link_points_to_a_written_svg() {
    let (dir, md) = report_dir();
    let text = std::fs::read_to_string(&md).unwrap();
    let links = links(&text);
    for expected in [
        "fig-you2me-per-joint-kinect.svg",
        "fig-you2me-per-joint-panoptic.svg",
        "fig-you2me-per-activity-kinect.svg",
        "fig-series-kinect-convo1.svg",
        "fig-snapshot-kinect-convo1-000042.svg",
    ] {
        assert!(
            links.iter().any(|l| l == expected),
            "no link to {expected} in {links:?}"
        );
    }
    for l in &links {
        assert!(
            !l.starts_with('/') && !l.contains(".."),
            "links must be relative: {l}"
        );
        assert!(
            dir.path().join(l).is_file(),
            "{l} is linked but not written"
        );
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

/// Decode a PNG to RGBA8.
fn decode_png(path: &Path) -> (u32, u32, Vec<[u8; 4]>) {
    let mut dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    dec.set_transformations(png::Transformations::normalize_to_color8());
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let data = &buf[..info.buffer_size()];
    let px: Vec<[u8; 4]> = match info.color_type {
        png::ColorType::Rgba => data
            .chunks_exact(4)
            .map(|c| [c[0], c[1], c[2], c[3]])
            .collect(),
        png::ColorType::Rgb => data
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2], 255])
            .collect(),
        png::ColorType::GrayscaleAlpha => data
            .chunks_exact(2)
            .map(|c| [c[0], c[0], c[0], c[1]])
            .collect(),
        png::ColorType::Grayscale => data.iter().map(|g| [*g, *g, *g, 255]).collect(),
        other => panic!("unexpected PNG colour type {other:?}"),
    };
    (info.width, info.height, px)
}

fn near(p: [u8; 4], c: [u8; 3]) -> bool {
    p[3] > 200 && (0..3).all(|k| (i32::from(p[k]) - i32::from(c[k])).abs() <= 12)
}

#[test]
fn svgs_are_well_formed_labelled_and_render_to_non_blank_pictures() {
    let (dir, _md) = report_dir();
    let expect: [(&str, &[&str]); 5] = [
        (
            "fig-you2me-per-joint-kinect.svg",
            &[
                "Per-joint error, Kinect",
                "SpineBase",
                "HandTipRight",
                "error (cm)",
                "ours",
                "motiongraph",
            ],
        ),
        (
            "fig-you2me-per-activity-kinect.svg",
            &[
                "Per-activity error, Kinect",
                "conversation",
                "sports",
                "all-joint error (cm)",
                "95 % interval",
                "ours",
            ],
        ),
        (
            "fig-you2me-per-activity-panoptic.svg",
            &["Panoptic", "conversation", "ours"],
        ),
        (
            "fig-series-kinect-convo1.svg",
            &[
                "Error over time",
                "frame",
                "visible",
                "interactee visible",
                "ours",
                "motiongraph",
            ],
        ),
        (
            "fig-snapshot-kinect-convo1-000042.svg",
            &[
                "front view",
                "side view",
                "truth",
                "ours",
                "best frame of ours",
                "axis 3, up",
            ],
        ),
    ];
    let rsvg = Command::new("rsvg-convert")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !rsvg {
        println!("skipping the rasterisation checks: rsvg-convert is not on PATH (apt-get install librsvg2-bin)");
    }
    // ours is the second name in method order here, so it gets the second palette colour
    // (Paul Tol's muted cyan, #88CCEE).
    let ours_color = [136, 204, 238];
    for (name, labels) in expect {
        let path = dir.path().join(name);
        let svg = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(
            svg.trim_start().starts_with("<svg"),
            "{name} does not start with <svg"
        );
        assert!(
            svg.trim_end().ends_with("</svg>"),
            "{name} does not end with </svg>"
        );
        assert_eq!(
            svg.matches("<text").count(),
            svg.matches("</text>").count(),
            "{name}: unbalanced text tags"
        );
        for l in labels {
            assert!(
                svg.contains(&format!(">{l}")) || svg.contains(l),
                "{name} lacks the label {l:?}"
            );
        }
        if rsvg {
            let png_path = dir.path().join(format!("{name}.png"));
            let out = Command::new("rsvg-convert")
                .arg("-b")
                .arg("white")
                .arg("-o")
                .arg(&png_path)
                .arg(&path)
                .output()
                .unwrap();
            assert!(
                out.status.success(),
                "rsvg-convert failed on {name}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            let (w, h, px) = decode_png(&png_path);
            assert!(w > 300 && h > 300, "{name}: {w}x{h}");
            let inked = px.iter().filter(|p| !near(**p, [255, 255, 255])).count();
            let frac = inked as f64 / px.len() as f64;
            assert!(
                frac > 0.01,
                "{name}: only {:.3} % of the pixels are not white",
                100.0 * frac
            );
            let ours_px = px.iter().filter(|p| near(**p, ours_color)).count();
            // More than the legend's swatch (16 x 14 px) alone could give: the data must be drawn.
            assert!(
                ours_px > 1000,
                "{name}: ours' colour appears on only {ours_px} pixels"
            );
        }
    }
}

#[test]
fn two_writes_are_byte_identical() {
    let (a, _) = report_dir();
    let (b, _) = report_dir();
    let list = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let names = list(a.path());
    assert_eq!(names, list(b.path()));
    assert!(names.len() >= 6, "{names:?}");
    for n in &names {
        let x = std::fs::read(a.path().join(n)).unwrap();
        let y = std::fs::read(b.path().join(n)).unwrap();
        assert!(x == y, "{n} differs between two writes");
    }
    // Input order must not matter either.
    let c = tempfile::tempdir().unwrap();
    let mut ms = two_methods();
    ms.reverse();
    let mut ex = extras();
    ex.snapshots[0].predictions.reverse();
    ex.series[0].per_method_error_cm.reverse();
    write_report(&ms, &ex, c.path()).unwrap();
    for n in &names {
        assert!(
            std::fs::read(a.path().join(n)).unwrap() == std::fs::read(c.path().join(n)).unwrap(),
            "{n} depends on input order"
        );
    }
}

#[test]
fn ablations_ot_sources_and_protocols_get_their_tables() {
    let mut ms = two_methods();
    let mut no_ot = ms[1].clone();
    no_ot.method = "ours-no-ot".into();
    no_ot.provenance.ot_source = None;
    let mut zero = ms[1].clone();
    zero.provenance.ot_source = Some("zero".into());
    let mut clean = ms[1].clone();
    clean.protocol = "clean".into();
    if let Some(o) = clean
        .captures
        .get_mut("kinect")
        .and_then(|c| c.overall.as_mut())
    {
        o.mpjpe_cm = Some(9.87);
        o.mpjpe_ci = iv(9.0, 10.5);
    }
    // A NaN is a result (the you2me protocol's poisoning), shown as NaN, not as missing.
    if let Some(o) = clean
        .captures
        .get_mut("panoptic")
        .and_then(|c| c.overall.as_mut())
    {
        o.upper_cm = f64::NAN;
        o.upper_ci = None;
    }
    ms.extend([no_ot, zero, clean]);
    let dir = tempfile::tempdir().unwrap();
    let md = write_report(&ms, &Extras::default(), dir.path()).unwrap();
    let text = std::fs::read_to_string(md).unwrap();

    let you2me = text.find("## Protocol `you2me`").unwrap();
    let clean_at = text.find("## Protocol `clean`").unwrap();
    assert!(you2me < clean_at, "you2me comes first");
    let (first, second) = text.split_at(clean_at);

    let t2 = table_after(first, "### Table 2");
    let r = cells(row(&t2, "ours-no-ot"));
    assert_eq!(&r[7..], ["19.4", "15.6", "18.0", "11.2", "15.4", "12.8"]);
    let t3 = table_after(first, "### Table 3");
    let z = cells(row(&t3, "Zero (`zero`)"));
    assert_eq!(z[1], "15.3 [14.1, 16.4]");
    assert_eq!(&z[7..], ["21.0", "16.1", "19.1", "11.5", "16.8", "13.3"]);
    let o = cells(row(&t3, "OpenPose 2D (default o_t) (`openpose`)"));
    assert_eq!(o[7], "15.3");
    // The zero-o_t run is not a Table 1 row, but it is tested against ours.
    let t1 = table_after(first, "### Table 1");
    assert!(!t1.iter().any(|l| l.contains("zero")));
    assert!(first.contains("| ours [o_t: zero] | kinect | All |"));

    let clean_t1 = table_after(second, "### Table 1");
    assert_eq!(cells(row(&clean_t1, "ours"))[4], "NaN");
    assert!(text.contains("NaN: the `you2me` protocol reproduces"));
    let ex = table_after(second, "### MPJPE");
    assert_eq!(cells(row(&ex, "ours"))[1], "9.9 [9.0, 10.5]");
    assert!(second.contains("No ablation results"));
    assert!(text.contains("No per-frame error series were given"));
}

#[test]
fn results_and_extras_round_trip_through_files() {
    let dir = tempfile::tempdir().unwrap();
    let ms = two_methods();
    for m in &ms {
        let sub = dir.path().join(&m.method);
        std::fs::create_dir_all(&sub).unwrap();
        std::fs::write(
            sub.join("metrics.json"),
            serde_json::to_vec_pretty(m).unwrap(),
        )
        .unwrap();
    }
    // Each method stores its own share of the extras; loading merges them.
    let ex = extras();
    let mut a = ex.clone();
    a.snapshots[0].predictions.truncate(1);
    a.series[0].per_method_error_cm.truncate(1);
    let mut b = ex.clone();
    b.snapshots[0].predictions.remove(0);
    b.series[0].per_method_error_cm.remove(0);
    b.notes.clear();
    std::fs::write(
        dir.path().join("ours/extras.json"),
        serde_json::to_vec(&a).unwrap(),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("motiongraph/extras.json"),
        serde_json::to_vec(&b).unwrap(),
    )
    .unwrap();
    std::fs::create_dir_all(dir.path().join("models")).unwrap();

    let dirs = vec![dir.path().to_path_buf()];
    let loaded = load_results(&dirs).unwrap();
    assert_eq!(loaded.len(), 2);
    assert_eq!(loaded[0].method, "motiongraph");
    assert_eq!(loaded[1], ms[1]);
    let merged = load_extras(&dirs).unwrap();
    assert_eq!(merged.snapshots.len(), 1);
    let names: Vec<&str> = merged.snapshots[0]
        .predictions
        .iter()
        .map(|(m, _)| m.as_str())
        .collect();
    assert_eq!(names, ["motiongraph", "ours"]);
    let ours_pose = &merged.snapshots[0].predictions[1].1;
    assert!(
        ours_pose[24][0].is_nan(),
        "a NaN joint survives the JSON round trip"
    );
    assert_eq!(ours_pose[0], [0.0, 0.0, -1.3]);
    assert_eq!(merged.series.len(), 1);
    assert_eq!(merged.series[0].per_method_error_cm.len(), 2);
    assert!(merged.series[0].per_method_error_cm[0].1[50].is_nan());
    assert_eq!(merged.notes, ex.notes);
    let out = tempfile::tempdir().unwrap();
    let md = you2me_reports::report(
        &ReportInput {
            results_dirs: dirs.clone(),
        },
        out.path(),
    )
    .unwrap();
    let text = std::fs::read_to_string(md).unwrap();
    assert!(text.contains("](fig-snapshot-kinect-convo1-000042.svg)"));
    assert!(text.contains("| ours | 15.3 [14.1, 16.4] |"));

    // Missing extras are simply empty.
    let empty = tempfile::tempdir().unwrap();
    assert_eq!(
        load_extras(&[empty.path().to_path_buf()]).unwrap(),
        Extras::default()
    );

    // Errors name the file.
    std::fs::write(dir.path().join("ours/metrics.json"), b"{\"method\": 3").unwrap();
    let err = load_results(&dirs).unwrap_err();
    assert!(matches!(err, ReportError::Json { .. }));
    assert!(err.to_string().contains("ours/metrics.json"), "{err}");
    let err = load_results(&[empty.path().to_path_buf()]).unwrap_err();
    assert!(matches!(err, ReportError::NoResults { .. }), "{err}");
    assert!(err
        .to_string()
        .contains(&empty.path().display().to_string()));
    let missing = dir.path().join("nope");
    let err = load_results(std::slice::from_ref(&missing)).unwrap_err();
    assert!(err.to_string().contains("nope"), "{err}");
    std::fs::write(dir.path().join("ours/extras.json"), b"[").unwrap();
    let err = load_extras(&dirs).unwrap_err();
    assert!(err.to_string().contains("ours/extras.json"), "{err}");
}

/// A lead (an experiment's claims) goes after the opening paragraph and before the
/// provenance, and changes nothing else of the report.
#[test]
fn a_lead_section_opens_the_report_and_leaves_the_rest_alone() {
    let (plain_dir, plain) = report_dir();
    let lead_dir = tempfile::tempdir().unwrap();
    let options = you2me_reports::ReportOptions {
        latex: false,
        lead: Some("## Experiment `x`\n\n| claim |\n|---|\n| a |\n".into()),
    };
    let md = you2me_reports::write_report_with(&two_methods(), &extras(), lead_dir.path(), options)
        .unwrap();
    let (plain, md) = (
        std::fs::read_to_string(plain).unwrap(),
        std::fs::read_to_string(md).unwrap(),
    );
    let at = md.find("## Experiment `x`").unwrap();
    assert!(at < md.find("## Provenance").unwrap());
    assert!(at > md.find("Written by you2me-reports").unwrap());
    let without = md.replacen("## Experiment `x`\n\n| claim |\n|---|\n| a |\n\n", "", 1);
    assert_eq!(without, plain);
    drop(plain_dir);
}
