//! The text of `report.md`: sections, pipe tables and links to the figures.

use crate::figures::{self, Palette, Svg};
use crate::latex::{Best, LatexCell, LatexTable};
use crate::paper::{self, PaperRow};
use crate::{method_rank, Extras, Metrics, ReportError};
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;
use you2me_core::MethodId;
use you2me_core::{Activity, Capture};
use you2me_eval::{paired_test, GroupMetrics, Interval, Part};

mod breakdown;
mod comparisons;
mod protocol;
mod provenance;
pub(crate) use breakdown::*;
pub(crate) use comparisons::*;
pub(crate) use protocol::*;
pub(crate) use provenance::*;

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

/// A summary row (Tables 1-3) for LaTeX: the label, our six numbers, the paper's six.
fn summary_latex(label: &str, e: &Entry, paper_row: Option<PaperRow>) -> Vec<LatexCell> {
    let mut row = vec![LatexCell::Text(label.to_string())];
    for c in CAPTURES {
        for p in PARTS {
            row.push(match e.overall(c) {
                Some(g) => LatexCell::Measured(part_value(g, p), part_ci(g, p)),
                None => LatexCell::Missing,
            });
        }
    }
    match paper_row {
        Some(r) => row.extend(
            r.kinect
                .iter()
                .chain(&r.panoptic)
                .map(|v| LatexCell::Paper(*v)),
        ),
        None => row.extend(std::iter::repeat_n(LatexCell::Missing, 6)),
    }
    row
}

/// A summary table (Tables 1-3) for LaTeX, its columns grouped by capture.
fn summary_latex_table(
    stem: String,
    caption: String,
    first: &str,
    rows: Vec<Vec<LatexCell>>,
) -> LatexTable {
    let mut header = vec![first.to_string()];
    let mut groups = Vec::new();
    for source in ["", "paper (other data): "] {
        for c in CAPTURES {
            groups.push((format!("{source}{}", capture_title(c)), PARTS.len()));
            header.extend(PARTS.iter().map(|p| part_title(*p).to_string()));
        }
    }
    LatexTable {
        stem,
        caption,
        groups,
        header,
        rows,
        best: Best::PerColumn,
    }
}

/// Everything the report is rendered from, kept together so sections can share it.
pub(crate) struct Ctx<'a> {
    out: &'a Path,
    palette: Palette,
    svgs: Vec<Svg>,
    has_nan: bool,
    /// The tables again, for `report --latex`.
    latex: Vec<LatexTable>,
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

/// The whole report: its text, the figures it links to and its tables as LaTeX.
pub fn render(
    metrics: &[Metrics],
    extras: &Extras,
    out: &Path,
    lead: Option<&str>,
) -> Result<(String, Vec<Svg>, Vec<LatexTable>), ReportError> {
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
        latex: Vec::new(),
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

    if let Some(lead) = lead {
        text.push_str(lead.trim_end());
        text.push_str("\n\n");
    }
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
    Ok((text, ctx.svgs, ctx.latex))
}

#[cfg(test)]
mod tests;
