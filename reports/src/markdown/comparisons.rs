//! Paired tests of `ours` against every method, and the figures of the extras.

use super::*;

/// Paired bootstrap tests of `ours` (default o_t) against every other entry of the protocol.
pub(crate) fn paired(es: &[Entry], text: &mut String) {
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

pub(crate) fn extras_section(
    extras: &Extras,
    ctx: &mut Ctx,
    text: &mut String,
) -> Result<(), ReportError> {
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
