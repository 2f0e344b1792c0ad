//! The text of `report.md`: sections, pipe tables and links to the figures.

use crate::figures::{self, Palette, Svg};
use crate::paper::{self, PaperRow};
use crate::{method_rank, Extras, Metrics, ReportError};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;
use you2me_core::MethodId;
use you2me_core::{Activity, Capture};
use you2me_eval::{paired_test, GroupMetrics, Interval, Part};

/// The dash every missing number is printed as.
pub const MISSING: &str = "–";

/// The captures a table has columns for, in order.
const CAPTURES: [Capture; 2] = [Capture::Kinect, Capture::Panoptic];
const PARTS: [Part; 3] = [Part::Upper, Part::Lower, Part::All];

/// Resamples used for a paired test when the provenance does not say (it records 0 then).
const DEFAULT_RESAMPLES: u32 = 2000;

fn capture_title(c: Capture) -> &'static str {
    match c {
        Capture::Kinect => "Kinect",
        Capture::Panoptic => "Panoptic",
    }
}

fn part_title(p: Part) -> &'static str {
    match p {
        Part::Upper => "Upp",
        Part::Lower => "Bot",
        Part::All => "All",
    }
}

pub fn part_value(g: &GroupMetrics, p: Part) -> f64 {
    match p {
        Part::Upper => g.upper_cm,
        Part::Lower => g.lower_cm,
        Part::All => g.all_cm,
    }
}

pub fn part_ci(g: &GroupMetrics, p: Part) -> Option<Interval> {
    match p {
        Part::Upper => g.upper_ci,
        Part::Lower => g.lower_ci,
        Part::All => g.all_ci,
    }
}

/// One decimal, as the paper prints. A NaN is a real result of the `you2me` protocol (a NaN
/// joint poisons its totals), so it is shown as such rather than as missing.
pub fn num(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v.is_infinite() {
        if v > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        }
    } else {
        let s = format!("{v:.1}");
        // "-0.0" reads as a sign error; it is zero at the printed precision.
        if s == "-0.0" {
            "0.0".into()
        } else {
            s
        }
    }
}

pub fn cell(v: f64, ci: Option<Interval>) -> String {
    match ci {
        Some(i) => format!("{} [{}, {}]", num(v), num(i.lo), num(i.hi)),
        None => num(v),
    }
}

fn p_text(p: f64) -> String {
    if !p.is_finite() {
        MISSING.into()
    } else if p < 0.001 {
        "< 0.001".into()
    } else {
        format!("{p:.3}")
    }
}

/// Markdown-safe table cell text: a `|` would end the cell, a newline the row.
fn esc(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('|', "\\|")
        .replace(['\n', '\r'], " ")
}

/// A pipe table.
struct Table {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
    /// Columns before this one hold names and are left-aligned; the rest hold numbers.
    numbers_from: usize,
}

impl Table {
    fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Table {
        Table {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
            numbers_from: 1,
        }
    }
    fn text_columns(mut self, n: usize) -> Table {
        self.numbers_from = n;
        self
    }
    fn push(&mut self, row: Vec<String>) {
        self.rows.push(row);
    }
    fn render(&self, out: &mut String) {
        let line = |cells: &[String]| {
            let mut s = String::from("|");
            for c in cells {
                s.push(' ');
                s.push_str(&esc(c));
                s.push_str(" |");
            }
            s.push('\n');
            s
        };
        out.push_str(&line(&self.header));
        out.push('|');
        for i in 0..self.header.len() {
            out.push_str(if i < self.numbers_from {
                "---|"
            } else {
                "---:|"
            });
        }
        out.push('\n');
        for r in &self.rows {
            let mut r = r.clone();
            r.resize(self.header.len(), MISSING.into());
            out.push_str(&line(&r));
        }
        out.push('\n');
    }
}

/// One `metrics.json` with the name it goes by in the report.
pub struct Entry<'a> {
    pub m: &'a Metrics,
    pub label: String,
    /// Canonical o_t source key, when the provenance records one.
    pub ot: Option<String>,
}

impl Entry<'_> {
    /// Scored with the default o_t (or with no o_t at all): a row of Table 1.
    fn is_default(&self) -> bool {
        self.ot.as_deref().is_none_or(|s| s == "openpose")
    }
    fn capture(&self, c: Capture) -> Option<&you2me_eval::CaptureMetrics> {
        self.m.captures.get(c.name())
    }
    fn overall(&self, c: Capture) -> Option<&GroupMetrics> {
        self.capture(c).and_then(|cm| cm.overall.as_ref())
    }
}

fn ot_rank(key: Option<&str>) -> (usize, String) {
    match key {
        None => (0, String::new()),
        Some(k) => (
            1 + paper::OT_SOURCES
                .iter()
                .position(|s| *s == k)
                .unwrap_or(paper::OT_SOURCES.len()),
            k.to_string(),
        ),
    }
}

/// Sort the entries of one protocol and give each a unique label: the method name, with the
/// o_t source when it is not the default, and `#2`, `#3` ... for repeats (the same method
/// from several results folders; the provenance table tells them apart).
fn make_entries<'a>(ms: &[(usize, &'a Metrics)]) -> Vec<Entry<'a>> {
    let mut v: Vec<(usize, &Metrics, Option<String>)> = ms
        .iter()
        .map(|(i, m)| {
            (
                *i,
                *m,
                m.provenance.ot_source.as_deref().map(paper::ot_source_key),
            )
        })
        .collect();
    v.sort_by(|a, b| {
        (method_rank(&a.1.method), ot_rank(a.2.as_deref()), a.0).cmp(&(
            method_rank(&b.1.method),
            ot_rank(b.2.as_deref()),
            b.0,
        ))
    });
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    v.into_iter()
        .map(|(_, m, ot)| {
            let mut label = m.method.clone();
            if let Some(k) = ot.as_deref().filter(|k| *k != "openpose") {
                let _ = write!(label, " [o_t: {k}]");
            }
            let n = seen.entry(label.clone()).or_insert(0);
            *n += 1;
            if *n > 1 {
                let _ = write!(label, " #{n}");
            }
            Entry { m, label, ot }
        })
        .collect()
}

fn protocol_rank(p: &str) -> (usize, String) {
    let r = match p {
        "you2me" => 0,
        "clean" => 1,
        _ => 2,
    };
    (r, p.to_string())
}

/// File-name-safe form of a name.
pub fn slug(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    while out.contains("--") {
        out = out.replace("--", "-");
    }
    out.trim_matches('-').to_string()
}

/// A compact, sorted `key=value` summary of a model: for a model card, its `config` and its
/// training time (the full parameters go to the report's "Method parameters" section).
pub fn model_summary(v: &serde_json::Value) -> String {
    if let Some(config) = v.get("config") {
        let mut s = model_summary_all(config);
        if let Some(t) = v.get("training_seconds").and_then(|t| t.as_f64()) {
            if !s.is_empty() {
                s.push_str(", ");
            }
            s.push_str(&format!("trained in {t:.1} s"));
        }
        return s;
    }
    model_summary_all(v)
}

/// Every leaf of a JSON value as sorted `key=value` pairs.
pub fn model_summary_all(v: &serde_json::Value) -> String {
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut Vec<String>) {
        match v {
            serde_json::Value::Object(map) => {
                let mut keys: Vec<&String> = map.keys().collect();
                keys.sort();
                for k in keys {
                    let p = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&p, &map[k], out);
                }
            }
            serde_json::Value::Array(a) if a.len() > 8 => {
                out.push(format!("{prefix}=[{} values]", a.len()))
            }
            other => {
                let s = match other {
                    serde_json::Value::String(s) => s.clone(),
                    o => o.to_string(),
                };
                out.push(if prefix.is_empty() {
                    s
                } else {
                    format!("{prefix}={s}")
                });
            }
        }
    }
    let mut parts = Vec::new();
    walk("", v, &mut parts);
    parts.join(", ")
}

fn paper_cells(row: Option<PaperRow>) -> Vec<String> {
    match row {
        Some(r) => r
            .kinect
            .iter()
            .chain(r.panoptic.iter())
            .map(|v| num(*v))
            .collect(),
        None => vec![MISSING.into(); 6],
    }
}

fn summary_header(first: &str, paper: bool) -> Vec<String> {
    let mut h = vec![first.to_string()];
    for c in CAPTURES {
        for p in PARTS {
            h.push(format!("{} {}", capture_title(c), part_title(p)));
        }
    }
    if paper {
        let mut first_paper = true;
        for c in CAPTURES {
            for p in PARTS {
                let prefix = if first_paper {
                    "paper (other data):"
                } else {
                    "paper:"
                };
                first_paper = false;
                h.push(format!("{prefix} {} {}", capture_title(c), part_title(p)));
            }
        }
    }
    h
}

fn summary_cells(e: &Entry) -> Vec<String> {
    let mut row = Vec::new();
    for c in CAPTURES {
        for p in PARTS {
            row.push(match e.overall(c) {
                Some(g) => cell(part_value(g, p), part_ci(g, p)),
                None => MISSING.into(),
            });
        }
    }
    row
}

/// Everything the report is rendered from, kept together so sections can share it.
struct Ctx<'a> {
    out: &'a Path,
    palette: Palette,
    svgs: Vec<Svg>,
    has_nan: bool,
}

impl Ctx<'_> {
    fn figure(&mut self, mut svg: Svg, alt: &str, text: &mut String) {
        // Slugs can collide (`You2Me` and `you2me`); a later figure must not overwrite one.
        let stem = svg.name.trim_end_matches(".svg").to_string();
        let mut k = 1;
        while self.svgs.iter().any(|s| s.name == svg.name) {
            k += 1;
            svg.name = format!("{stem}-{k}.svg");
        }
        let alt = alt.replace('[', "(").replace(']', ")");
        let _ = writeln!(text, "![{}]({})\n", alt, svg.name);
        self.svgs.push(svg);
    }
}

/// The whole report: its text and the figures it links to.
pub fn render(
    metrics: &[Metrics],
    extras: &Extras,
    out: &Path,
) -> Result<(String, Vec<Svg>), ReportError> {
    // Group by protocol, keeping the input index so that repeats keep their order.
    let mut by_protocol: BTreeMap<(usize, String), Vec<(usize, &Metrics)>> = BTreeMap::new();
    for (i, m) in metrics.iter().enumerate() {
        by_protocol
            .entry(protocol_rank(&m.protocol))
            .or_default()
            .push((i, m));
    }
    let sections: Vec<(String, Vec<Entry>)> = by_protocol
        .into_iter()
        .map(|((_, p), ms)| (p, make_entries(&ms)))
        .collect();

    // Colours are keyed by the names figures show: entry labels and the methods of extras.
    let mut names: BTreeSet<String> = BTreeSet::new();
    for (_, es) in &sections {
        names.extend(es.iter().map(|e| e.label.clone()));
    }
    for s in &extras.series {
        names.extend(s.per_method_error_cm.iter().map(|(m, _)| m.clone()));
    }
    for s in &extras.snapshots {
        names.extend(s.predictions.iter().map(|(m, _)| m.clone()));
    }
    let mut ctx = Ctx {
        out,
        palette: Palette::new(names),
        svgs: Vec::new(),
        has_nan: false,
    };
    let mut text = String::new();
    text.push_str("# You2Me benchmark report\n\n");
    let _ = writeln!(
        text,
        "Written by you2me-reports {}. Errors are in cm. A cell reads `estimate [95 % interval]`, the \
         interval from the sequence-level bootstrap of the evaluation; `{MISSING}` means the input has no \
         such number. Columns headed \"paper\" are the numbers the You2Me paper (CVPR 2020) reports on \
         its own data, split and models: a reference point, not a result of this run.\n",
        you2me_core::TOOL_VERSION
    );

    provenance(&sections, extras, &mut text);
    if sections.is_empty() {
        text.push_str("No metrics were given, so there are no tables.\n\n");
    }
    for (protocol, es) in &sections {
        protocol_section(protocol, es, &mut ctx, &mut text)?;
    }
    extras_section(extras, &mut ctx, &mut text)?;
    if ctx.has_nan {
        text.push_str(
            "NaN: the `you2me` protocol reproduces the original script, in which one NaN joint \
             poisons the totals it enters; such a number is reported as it came out.\n",
        );
    }
    Ok((text, ctx.svgs))
}

fn provenance(sections: &[(String, Vec<Entry>)], extras: &Extras, text: &mut String) {
    text.push_str("## Provenance\n\n");
    if sections.is_empty() {
        text.push_str("No results.\n\n");
    }
    let mut t = Table::new([
        "method",
        "protocol",
        "tool version",
        "data hash",
        "split",
        "bootstrap seed",
        "resamples",
        "o_t source",
        "model",
    ])
    .text_columns(9);
    for (protocol, es) in sections {
        for e in es {
            let p = &e.m.provenance;
            let or_dash = |s: &str| {
                if s.is_empty() {
                    MISSING.to_string()
                } else {
                    format!("`{s}`")
                }
            };
            t.push(vec![
                e.label.clone(),
                protocol.clone(),
                or_dash(&p.tool_version),
                or_dash(&p.data_hash),
                or_dash(&p.split),
                p.bootstrap_seed.to_string(),
                p.bootstrap_resamples.to_string(),
                p.ot_source.clone().unwrap_or_else(|| MISSING.into()),
                p.model
                    .as_ref()
                    .map(model_summary)
                    .filter(|s| !s.is_empty())
                    .unwrap_or_else(|| MISSING.into()),
            ]);
        }
    }
    if !t.rows.is_empty() {
        t.render(text);
    }
    // Every parameter a method chose (the baselines' reconstructions depend on them), once per
    // method, collapsed so that the tables stay readable.
    let mut seen = std::collections::BTreeSet::new();
    let mut details = String::new();
    for (_, es) in sections {
        for e in es {
            if let Some(params) =
                e.m.provenance
                    .model
                    .as_ref()
                    .and_then(|m| m.get("parameters"))
            {
                if seen.insert(e.m.method.clone()) {
                    let pretty = serde_json::to_string_pretty(params).unwrap_or_default();
                    let _ = writeln!(details, "<details><summary><code>{}</code></summary>\n\n```json\n{pretty}\n```\n\n</details>\n", e.m.method);
                }
            }
        }
    }
    if !details.is_empty() {
        text.push_str("### Method parameters\n\n");
        text.push_str(&details);
    }
    // Results sets: numbers from different data or splits are not comparable, so say so.
    for (protocol, es) in sections {
        let mut sets: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
        for e in es {
            sets.entry((
                e.m.provenance.data_hash.clone(),
                e.m.provenance.split.clone(),
            ))
            .or_default()
            .push(e.label.clone());
        }
        if sets.len() > 1 {
            let _ = writeln!(
                text,
                "**Warning:** protocol `{protocol}` mixes {} results sets (data hash, split); their rows are not \
                 comparable with each other:\n",
                sets.len()
            );
            for ((hash, split), labels) in &sets {
                let _ = writeln!(
                    text,
                    "- data `{}`, split `{}`: {}",
                    if hash.is_empty() { MISSING } else { hash },
                    if split.is_empty() { MISSING } else { split },
                    labels.join(", ")
                );
            }
            text.push('\n');
        }
        let mut unknown: BTreeSet<&str> = BTreeSet::new();
        for e in es {
            for c in e.m.captures.keys() {
                if Capture::parse(c).is_none() {
                    unknown.insert(c);
                }
            }
        }
        if !unknown.is_empty() {
            let _ = writeln!(
                text,
                "Captures not shown (not `kinect` or `panoptic`) in protocol `{protocol}`: {}.\n",
                unknown.into_iter().collect::<Vec<_>>().join(", ")
            );
        }
    }
    if !extras.notes.is_empty() {
        text.push_str("Notes:\n\n");
        for n in &extras.notes {
            let _ = writeln!(text, "- {}", n.replace('\n', " "));
        }
        text.push('\n');
    }
}

fn note_nan(ctx: &mut Ctx, row: &[String]) {
    if row.iter().any(|c| c.contains("NaN")) {
        ctx.has_nan = true;
    }
}

fn protocol_section(
    protocol: &str,
    es: &[Entry],
    ctx: &mut Ctx,
    text: &mut String,
) -> Result<(), ReportError> {
    let _ = writeln!(text, "## Protocol `{protocol}`\n");
    let main: Vec<&Entry> = es.iter().filter(|e| e.is_default()).collect();

    // Table 1.
    let _ = writeln!(text, "### Table 1: methods\n");
    let mut t = Table::new(summary_header("method", true));
    let mut sources: BTreeMap<&str, Vec<String>> = BTreeMap::new();
    for e in &main {
        let paper_row = paper::summary_row(&e.m.method);
        if let Some(r) = paper_row {
            sources
                .entry(r.source)
                .or_default()
                .push(e.m.method.clone());
        }
        let mut row = vec![e.label.clone()];
        row.extend(summary_cells(e));
        note_nan(ctx, &row);
        row.extend(paper_cells(paper_row));
        t.push(row);
    }
    if main.is_empty() {
        text.push_str("No method was scored with the default o_t source in this protocol.\n\n");
    } else {
        t.render(text);
        if !sources.is_empty() {
            let list: Vec<String> = sources
                .iter()
                .map(|(s, ms)| {
                    let mut ms = ms.clone();
                    ms.dedup();
                    format!("{} ({s})", ms.join(", "))
                })
                .collect();
            let _ = writeln!(text, "Paper rows from: {}.\n", list.join("; "));
        }
    }

    // Table 2.
    let _ = writeln!(text, "### Table 2: ablations\n");
    let ablations: Vec<&&Entry> = main
        .iter()
        .filter(|e| paper::ABLATIONS.contains(&e.m.method.as_str()))
        .collect();
    if ablations
        .iter()
        .all(|e| e.m.method == MethodId::Ours.name())
    {
        let _ = writeln!(
            text,
            "No ablation results ({}) in this protocol.\n",
            paper::ABLATIONS[1..]
                .iter()
                .map(|m| format!("`{m}`"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    } else {
        let mut sorted = ablations.clone();
        sorted.sort_by_key(|e| paper::ABLATIONS.iter().position(|m| *m == e.m.method));
        let mut t = Table::new(summary_header("method", true));
        for e in sorted {
            let mut row = vec![e.label.clone()];
            row.extend(summary_cells(e));
            row.extend(paper_cells(paper::summary_row(&e.m.method)));
            t.push(row);
        }
        t.render(text);
        text.push_str(
            "Paper rows: Table 2 (`ours-no-xt` = w/o x_t, `ours-no-ot` = w/o o_t, `ours-no-both` = w/o both) and \
             the supplementary quantisation table (`ours-single` = Single).\n\n",
        );
    }

    // Table 3.
    let _ = writeln!(text, "### Table 3: source of the second-person pose o_t\n");
    let mut with_ot: Vec<&Entry> = es.iter().filter(|e| e.ot.is_some()).collect();
    with_ot.sort_by_key(|e| (ot_rank(e.ot.as_deref()), method_rank(&e.m.method)));
    if with_ot.is_empty() {
        text.push_str(
            "No results record an o_t source (`provenance.ot_source`) in this protocol.\n\n",
        );
    } else {
        let mut t = Table::new(summary_header("o_t source", true));
        for e in with_ot {
            let key = e.ot.clone().unwrap_or_default();
            let mut label = match paper::ot_source_title(&key) {
                Some(title) => format!("{title} (`{key}`)"),
                None => format!("`{key}`"),
            };
            if e.m.method != MethodId::Ours.name() {
                let _ = write!(label, ", {}", e.m.method);
            }
            if let Some(n) = e.label.rfind(" #") {
                label.push_str(&e.label[n..]);
            }
            let mut row = vec![label];
            row.extend(summary_cells(e));
            // The paper's Table 3 is of the `ours` model only.
            let paper_row = if e.m.method == MethodId::Ours.name() {
                paper::ot_source_row(&key)
            } else {
                None
            };
            row.extend(paper_cells(paper_row));
            t.push(row);
        }
        t.render(text);
        text.push_str("Paper rows: Table 3 (the `ours` model with each source).\n\n");
    }

    clean_extras(&main, text);
    coverage(&main, text);
    per_joint(protocol, &main, ctx, text)?;
    per_activity(protocol, &main, ctx, text)?;
    paired(es, text);
    Ok(())
}

fn opt_cell(v: Option<f64>, ci: Option<Interval>) -> String {
    v.map(|v| cell(v, ci)).unwrap_or_else(|| MISSING.into())
}

/// MPJPE, PA-MPJPE and acceleration error, which only the `clean` protocol writes.
fn clean_extras(main: &[&Entry], text: &mut String) {
    let any = main.iter().any(|e| {
        CAPTURES.iter().any(|c| {
            e.overall(*c)
                .is_some_and(|g| g.mpjpe_cm.is_some() || g.pa_mpjpe_cm.is_some())
        })
    });
    if !any {
        return;
    }
    text.push_str("### MPJPE, PA-MPJPE and acceleration error\n\n");
    let mut h = vec!["method".to_string()];
    for c in CAPTURES {
        for what in ["MPJPE", "PA-MPJPE", "accel (cm/frame²)"] {
            h.push(format!("{} {what}", capture_title(c)));
        }
    }
    let mut t = Table::new(h);
    for e in main {
        let mut row = vec![e.label.clone()];
        for c in CAPTURES {
            match e.overall(c) {
                Some(g) => {
                    row.push(opt_cell(g.mpjpe_cm, g.mpjpe_ci));
                    row.push(opt_cell(g.pa_mpjpe_cm, g.pa_mpjpe_ci));
                    row.push(opt_cell(g.accel_cm, g.accel_ci));
                }
                None => row.extend(std::iter::repeat_n(MISSING.to_string(), 3)),
            }
        }
        t.push(row);
    }
    t.render(text);
}

/// How much each number rests on: sequences, frames, and what was left out.
fn coverage(main: &[&Entry], text: &mut String) {
    if main.is_empty() {
        return;
    }
    text.push_str("### Coverage\n\n");
    let mut h = vec!["method".to_string()];
    for c in CAPTURES {
        for what in ["sequences", "frames", "predicted", "excluded"] {
            h.push(format!("{} {what}", capture_title(c)));
        }
    }
    let mut t = Table::new(h);
    for e in main {
        let mut row = vec![e.label.clone()];
        for c in CAPTURES {
            match (e.capture(c), e.overall(c)) {
                (Some(cm), Some(g)) => {
                    let seqs = g.sequences.unwrap_or(cm.per_sequence.len() as u64);
                    row.push(seqs.to_string());
                    row.push(g.frames.to_string());
                    row.push(
                        g.coverage
                            .map_or(MISSING.to_string(), |v| format!("{:.1} %", 100.0 * v)),
                    );
                    row.push(g.excluded.to_string());
                }
                _ => row.extend(std::iter::repeat_n(MISSING.to_string(), 4)),
            }
        }
        t.push(row);
    }
    t.render(text);
    text.push_str(
        "Predicted: the share of the scored frames the method predicted (every joint a number); \
         `clean` scores the others as the training split's mean pose, `you2me` lets them poison \
         its totals as the original script does. Excluded: joint-frames left out as invalid \
         ground truth (`clean`) or frames whose sum was NaN (`you2me`).\n\n",
    );
}

/// Joint names of a capture: the joint set's order, then any other names in the input.
fn joint_names(c: Capture, main: &[&Entry]) -> Vec<String> {
    let set = c.joint_set();
    let mut names: Vec<String> = set.names().iter().map(|s| s.to_string()).collect();
    let mut extra: BTreeSet<String> = BTreeSet::new();
    for e in main {
        if let Some(cm) = e.capture(c) {
            for k in cm.per_joint.keys() {
                if set.index_of(k).is_none() {
                    extra.insert(k.clone());
                }
            }
        }
    }
    names.extend(extra);
    names
}

fn per_joint(
    protocol: &str,
    main: &[&Entry],
    ctx: &mut Ctx,
    text: &mut String,
) -> Result<(), ReportError> {
    text.push_str("### Supplementary: per-joint error\n\n");
    let mut any = false;
    for c in CAPTURES {
        let with: Vec<&&Entry> = main
            .iter()
            .filter(|e| e.capture(c).is_some_and(|cm| !cm.per_joint.is_empty()))
            .collect();
        if with.is_empty() {
            continue;
        }
        any = true;
        let _ = writeln!(text, "#### {}\n", capture_title(c));
        let names: Vec<String> = joint_names(c, main)
            .into_iter()
            .filter(|n| {
                with.iter()
                    .any(|e| e.capture(c).is_some_and(|cm| cm.per_joint.contains_key(n)))
            })
            .collect();
        let mut h = vec!["joint".to_string()];
        h.extend(with.iter().map(|e| e.label.clone()));
        let mut t = Table::new(h);
        for n in &names {
            let mut row = vec![n.clone()];
            for e in &with {
                row.push(
                    e.capture(c)
                        .and_then(|cm| cm.per_joint.get(n))
                        .map(|v| num(*v))
                        .unwrap_or_else(|| MISSING.into()),
                );
            }
            note_nan(ctx, &row);
            t.push(row);
        }
        t.render(text);

        // The paper's joint groups, with its numbers beside.
        let mut h = vec!["method".to_string()];
        h.extend(paper::JOINT_GROUPS.iter().map(|g| g.name.to_string()));
        h.extend(paper::JOINT_GROUPS.iter().enumerate().map(|(i, g)| {
            if i == 0 {
                format!("paper (other data): {}", g.name)
            } else {
                format!("paper: {}", g.name)
            }
        }));
        let mut t = Table::new(h);
        for e in &with {
            let pj = &e.capture(c).expect("filtered above").per_joint;
            let mut row = vec![e.label.clone()];
            for g in &paper::JOINT_GROUPS {
                let members = if c == Capture::Kinect {
                    g.kinect
                } else {
                    g.panoptic
                };
                let vals: Option<Vec<f64>> = members.iter().map(|j| pj.get(*j).copied()).collect();
                row.push(match vals {
                    Some(v) => num(v.iter().sum::<f64>() / v.len() as f64),
                    None => MISSING.into(),
                });
            }
            match paper::joint_group_row(&e.m.method) {
                Some(p) => row.extend(
                    p.iter()
                        .map(|(k, pa)| num(if c == Capture::Kinect { *k } else { *pa })),
                ),
                None => row.extend(std::iter::repeat_n(
                    MISSING.to_string(),
                    paper::JOINT_GROUPS.len(),
                )),
            }
            t.push(row);
        }
        t.render(text);
        let _ = writeln!(
            text,
            "Groups are means of left and right: {}. Paper: supplementary per-joint table.\n",
            paper::JOINT_GROUPS
                .iter()
                .map(|g| format!(
                    "{} = {}",
                    g.name,
                    if c == Capture::Kinect {
                        g.kinect
                    } else {
                        g.panoptic
                    }
                    .join(" + ")
                ))
                .collect::<Vec<_>>()
                .join("; ")
        );

        let series: Vec<(String, Vec<Option<f64>>)> = with
            .iter()
            .map(|e| {
                let pj = &e.capture(c).expect("filtered above").per_joint;
                (
                    e.label.clone(),
                    names.iter().map(|n| pj.get(n).copied()).collect(),
                )
            })
            .collect();
        let name = format!("fig-{}-per-joint-{}.svg", slug(protocol), c.name());
        let title = format!(
            "Per-joint error, {} ({protocol} protocol)",
            capture_title(c)
        );
        let svg = figures::per_joint(ctx.out, &name, &title, &names, &series, &ctx.palette)?;
        ctx.figure(svg, &title, text);
    }
    if !any {
        text.push_str("No per-joint numbers in this protocol.\n\n");
    }
    Ok(())
}

/// Activities of a capture: the four of the release in their order, then any other keys.
fn activity_keys(c: Capture, main: &[&Entry]) -> Vec<String> {
    let mut present: BTreeSet<String> = BTreeSet::new();
    for e in main {
        if let Some(cm) = e.capture(c) {
            present.extend(cm.per_activity.keys().cloned());
        }
    }
    let mut out: Vec<String> = Activity::ALL
        .iter()
        .map(|a| a.key().to_string())
        .filter(|k| present.contains(k))
        .collect();
    for k in present {
        if !out.contains(&k) {
            out.push(k);
        }
    }
    out
}

fn per_activity(
    protocol: &str,
    main: &[&Entry],
    ctx: &mut Ctx,
    text: &mut String,
) -> Result<(), ReportError> {
    text.push_str("### Supplementary: per-activity error (all joints)\n\n");
    let mut any = false;
    for c in CAPTURES {
        let with: Vec<&&Entry> = main
            .iter()
            .filter(|e| e.capture(c).is_some_and(|cm| !cm.per_activity.is_empty()))
            .collect();
        if with.is_empty() {
            continue;
        }
        any = true;
        let _ = writeln!(text, "#### {}\n", capture_title(c));
        let acts = activity_keys(c, main);
        let paper_methods: Vec<&str> = paper::ACTIVITY_METHODS
            .iter()
            .copied()
            .filter(|m| with.iter().any(|e| e.m.method == *m))
            .collect();
        let mut h = vec!["activity".to_string()];
        h.extend(with.iter().map(|e| e.label.clone()));
        h.extend(paper_methods.iter().enumerate().map(|(i, m)| {
            if i == 0 {
                format!("paper (other data): {m}")
            } else {
                format!("paper: {m}")
            }
        }));
        let mut t = Table::new(h);
        for a in &acts {
            let mut row = vec![a.clone()];
            for e in &with {
                row.push(match e.capture(c).and_then(|cm| cm.per_activity.get(a)) {
                    Some(g) => cell(g.all_cm, g.all_ci),
                    None => MISSING.into(),
                });
            }
            note_nan(ctx, &row);
            for m in &paper_methods {
                row.push(match paper::activity_row(m, a) {
                    Some(r) => num(if c == Capture::Kinect {
                        r.kinect[2]
                    } else {
                        r.panoptic[2]
                    }),
                    None => MISSING.into(),
                });
            }
            t.push(row);
        }
        t.render(text);
        if !paper_methods.is_empty() {
            text.push_str("Paper: supplementary per-activity table (all joints).\n\n");
        }
        let series: Vec<crate::figures::ActivitySeries> = with
            .iter()
            .map(|e| {
                let pa = &e.capture(c).expect("filtered above").per_activity;
                (
                    e.label.clone(),
                    acts.iter()
                        .map(|a| pa.get(a).map(|g| (g.all_cm, g.all_ci)))
                        .collect(),
                )
            })
            .collect();
        let name = format!("fig-{}-per-activity-{}.svg", slug(protocol), c.name());
        let title = format!(
            "Per-activity error, {} ({protocol} protocol)",
            capture_title(c)
        );
        let svg = figures::per_activity(ctx.out, &name, &title, &acts, &series, &ctx.palette)?;
        ctx.figure(svg, &title, text);
    }
    if !any {
        text.push_str("No per-activity numbers in this protocol.\n\n");
    }
    Ok(())
}

/// Paired bootstrap tests of `ours` (default o_t) against every other entry of the protocol.
fn paired(es: &[Entry], text: &mut String) {
    text.push_str("### Paired tests: `ours` against each method\n\n");
    let Some(ours) = es
        .iter()
        .find(|e| e.m.method == MethodId::Ours.name() && e.is_default())
    else {
        text.push_str(
            "No `ours` results with the default o_t in this protocol, so no paired tests.\n\n",
        );
        return;
    };
    let others: Vec<&Entry> = es.iter().filter(|e| !std::ptr::eq(*e, ours)).collect();
    if others.is_empty() {
        text.push_str("No other method to compare with.\n\n");
        return;
    }
    let prov = &ours.m.provenance;
    let resamples = if prov.bootstrap_resamples > 0 {
        prov.bootstrap_resamples
    } else {
        DEFAULT_RESAMPLES
    };
    let seed = prov.bootstrap_seed;
    let mut t = Table::new([
        "method",
        "capture",
        "part",
        "ours − method (cm)",
        "95 % interval",
        "p",
        "sequences",
    ])
    .text_columns(3);
    for e in &others {
        for c in CAPTURES {
            if ours.capture(c).is_none_or(|cm| cm.per_sequence.is_empty())
                || e.capture(c).is_none_or(|cm| cm.per_sequence.is_empty())
            {
                continue;
            }
            for p in PARTS {
                let r = paired_test(ours.m, e.m, c.name(), p, resamples, seed);
                let mut row = vec![
                    e.label.clone(),
                    c.name().to_string(),
                    part_title(p).to_string(),
                ];
                match r {
                    Some(r) => {
                        row.push(num(r.diff_cm));
                        row.push(format!("[{}, {}]", num(r.ci.lo), num(r.ci.hi)));
                        row.push(p_text(r.p_value));
                        row.push(r.sequences.to_string());
                    }
                    None => row.extend(
                        std::iter::repeat_n(MISSING.to_string(), 3).chain(["0".to_string()]),
                    ),
                }
                t.push(row);
            }
        }
    }
    if t.rows.is_empty() {
        text.push_str(
            "No capture has per-sequence numbers for both `ours` and another method.\n\n",
        );
        return;
    }
    t.render(text);
    let _ = writeln!(
        text,
        "Difference of frame-weighted means over the sequences both methods scored (negative: `ours` is \
         better); percentile interval and two-sided p from {resamples} paired resamples of those sequences \
         (seed {seed}).{}\n",
        if prov.bootstrap_resamples == 0 { " The provenance of `ours` records no resample count, so the default was used." } else { "" }
    );
}

fn extras_section(extras: &Extras, ctx: &mut Ctx, text: &mut String) -> Result<(), ReportError> {
    text.push_str("## Per-frame views\n\n");
    text.push_str("### Error over time\n\n");
    if extras.series.is_empty() {
        text.push_str("No per-frame error series were given (`<method>/extras.json`).\n\n");
    }
    for s in &extras.series {
        let name = format!("fig-series-{}-{}.svg", s.capture.name(), slug(&s.sequence));
        let title = format!("Error over time, {} {}", s.capture.name(), s.sequence);
        let svg = figures::series(ctx.out, &name, &title, s, &ctx.palette)?;
        ctx.figure(svg, &title, text);
        // Means of the finite frames, so the figure can be read against the tables.
        let mut t = Table::new(["method", "frames", "mean error (cm)"]);
        for (m, v) in &s.per_method_error_cm {
            let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            let mean = if finite.is_empty() {
                MISSING.into()
            } else {
                num(finite.iter().sum::<f64>() / finite.len() as f64)
            };
            t.push(vec![m.clone(), v.len().to_string(), mean]);
        }
        t.render(text);
    }
    text.push_str("### Snapshots of the wearer\n\n");
    if extras.snapshots.is_empty() {
        text.push_str("No snapshots were given (`<method>/extras.json`).\n\n");
    }
    for s in &extras.snapshots {
        let name = format!(
            "fig-snapshot-{}-{}-{:06}.svg",
            s.capture.name(),
            slug(&s.sequence),
            s.frame
        );
        let mut title = format!("{} {} frame {}", s.capture.name(), s.sequence, s.frame);
        if !s.label.is_empty() {
            let _ = write!(title, ": {}", s.label);
        }
        let svg = figures::snapshot(ctx.out, &name, &title, s, &ctx.palette)?;
        ctx.figure(svg, &title, text);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_cells_and_names_are_formatted_as_documented() {
        assert_eq!(num(15.34), "15.3");
        assert_eq!(num(15.35000001), "15.4");
        assert_eq!(num(-0.04), "0.0");
        assert_eq!(num(f64::NAN), "NaN");
        assert_eq!(
            cell(
                15.3,
                Some(Interval {
                    lo: 14.06,
                    hi: 16.44
                })
            ),
            "15.3 [14.1, 16.4]"
        );
        assert_eq!(cell(2.0, None), "2.0");
        assert_eq!(p_text(0.0004), "< 0.001");
        assert_eq!(p_text(0.0123), "0.012");
        assert_eq!(esc("a|b\nc"), "a\\|b c");
        assert_eq!(slug("Convo 43/B"), "convo-43-b");
        let v = serde_json::json!({"b": {"y": 2, "x": "s"}, "a": [1, 2], "long": [0, 1, 2, 3, 4, 5, 6, 7, 8]});
        assert_eq!(model_summary(&v), "a=[1,2], b.x=s, b.y=2, long=[9 values]");
    }

    #[test]
    fn tables_pad_short_rows_with_dashes_and_align_numbers_right() {
        let mut t = Table::new(["m", "x", "y"]);
        t.push(vec!["a".into(), "1.0".into()]);
        let mut s = String::new();
        t.render(&mut s);
        assert_eq!(s, "| m | x | y |\n|---|---:|---:|\n| a | 1.0 | – |\n\n");
    }
}
