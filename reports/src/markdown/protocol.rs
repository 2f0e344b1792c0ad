//! One protocol's section: the summary table, the clean protocol's extra metrics and coverage.

use super::*;

pub(crate) fn protocol_section(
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
    let mut latex = Vec::new();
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
        latex.push(summary_latex(&e.label, e, paper_row));
    }
    if main.is_empty() {
        text.push_str("No method was scored with the default o_t source in this protocol.\n\n");
    } else {
        t.render(text);
        ctx.latex.push(summary_latex_table(
            format!("{}-table1", slug(protocol)),
            format!("Methods (the paper's Table 1), {protocol} protocol"),
            "method",
            latex,
        ));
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
        let mut latex = Vec::new();
        for e in sorted {
            let mut row = vec![e.label.clone()];
            row.extend(summary_cells(e));
            row.extend(paper_cells(paper::summary_row(&e.m.method)));
            t.push(row);
            latex.push(summary_latex(&e.label, e, paper::summary_row(&e.m.method)));
        }
        t.render(text);
        ctx.latex.push(summary_latex_table(
            format!("{}-table2", slug(protocol)),
            format!("Ablations (the paper's Table 2), {protocol} protocol"),
            "method",
            latex,
        ));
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
        let mut latex = Vec::new();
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
            latex.push(summary_latex(&row[0].replace('`', ""), e, paper_row));
            t.push(row);
        }
        t.render(text);
        ctx.latex.push(summary_latex_table(
            format!("{}-table3", slug(protocol)),
            format!(
                "Source of the second-person pose o_t (the paper's Table 3), {protocol} protocol"
            ),
            "o_t source",
            latex,
        ));
        text.push_str("Paper rows: Table 3 (the `ours` model with each source).\n\n");
    }

    clean_extras(&main, text);
    coverage(&main, text);
    per_joint(protocol, &main, ctx, text)?;
    per_activity(protocol, &main, ctx, text)?;
    paired(es, text);
    Ok(())
}

pub(crate) fn opt_cell(v: Option<f64>, ci: Option<Interval>) -> String {
    v.map(|v| cell(v, ci)).unwrap_or_else(|| MISSING.into())
}

/// MPJPE, PA-MPJPE and acceleration error, which only the `clean` protocol writes.
pub(crate) fn clean_extras(main: &[&Entry], text: &mut String) {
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
pub(crate) fn coverage(main: &[&Entry], text: &mut String) {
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
