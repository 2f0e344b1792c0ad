//! The per-joint and per-activity tables and their figures.

use super::*;

/// Joint names of a capture: the joint set's order, then any other names in the input.
pub(crate) fn joint_names(c: Capture, main: &[&Entry]) -> Vec<String> {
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

pub(crate) fn per_joint(
    protocol: &str,
    main: &[&Entry],
    ctx: &mut Ctx,
    text: &mut String,
) -> Result<(), ReportError> {
    text.push_str("### Supplementary: per-joint error\n\n");
    let mut any = false;
    for c in CAPTURES {
        // each entry with per-joint numbers for the capture, beside those numbers
        let with: Vec<(&Entry, &you2me_eval::CaptureMetrics)> = main
            .iter()
            .filter_map(|e| Some((*e, e.capture(c)?)))
            .filter(|(_, cm)| !cm.per_joint.is_empty())
            .collect();
        if with.is_empty() {
            continue;
        }
        any = true;
        let _ = writeln!(text, "#### {}\n", capture_title(c));
        let names: Vec<String> = joint_names(c, main)
            .into_iter()
            .filter(|n| with.iter().any(|(_, cm)| cm.per_joint.contains_key(n)))
            .collect();
        let mut h = vec!["joint".to_string()];
        h.extend(with.iter().map(|(e, _)| e.label.clone()));
        let mut t = Table::new(h);
        for n in &names {
            let mut row = vec![n.clone()];
            for (_, cm) in &with {
                row.push(
                    cm.per_joint
                        .get(n)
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
        for (e, cm) in &with {
            let pj = &cm.per_joint;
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
            .map(|(e, cm)| {
                let pj = &cm.per_joint;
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
pub(crate) fn activity_keys(c: Capture, main: &[&Entry]) -> Vec<String> {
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

pub(crate) fn per_activity(
    protocol: &str,
    main: &[&Entry],
    ctx: &mut Ctx,
    text: &mut String,
) -> Result<(), ReportError> {
    text.push_str("### Supplementary: per-activity error (all joints)\n\n");
    let mut any = false;
    for c in CAPTURES {
        // each entry with per-activity numbers for the capture, beside those numbers
        let with: Vec<(&Entry, &you2me_eval::CaptureMetrics)> = main
            .iter()
            .filter_map(|e| Some((*e, e.capture(c)?)))
            .filter(|(_, cm)| !cm.per_activity.is_empty())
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
            .filter(|m| with.iter().any(|(e, _)| e.m.method == *m))
            .collect();
        let mut h = vec!["activity".to_string()];
        h.extend(with.iter().map(|(e, _)| e.label.clone()));
        h.extend(paper_methods.iter().enumerate().map(|(i, m)| {
            if i == 0 {
                format!("paper (other data): {m}")
            } else {
                format!("paper: {m}")
            }
        }));
        let mut t = Table::new(h);
        let mut latex = Vec::new();
        for a in &acts {
            let mut row = vec![a.clone()];
            let mut cells = vec![LatexCell::Text(a.clone())];
            for (_, cm) in &with {
                let g = cm.per_activity.get(a);
                row.push(g.map_or(MISSING.into(), |g| cell(g.all_cm, g.all_ci)));
                cells.push(g.map_or(LatexCell::Missing, |g| {
                    LatexCell::Measured(g.all_cm, g.all_ci)
                }));
            }
            note_nan(ctx, &row);
            for m in &paper_methods {
                let v = paper::activity_row(m, a).map(|r| match c {
                    Capture::Kinect => r.kinect[2],
                    Capture::Panoptic => r.panoptic[2],
                });
                row.push(v.map_or(MISSING.into(), num));
                cells.push(v.map_or(LatexCell::Missing, LatexCell::Paper));
            }
            t.push(row);
            latex.push(cells);
        }
        t.render(text);
        let mut groups = vec![("this benchmark".to_string(), with.len())];
        if !paper_methods.is_empty() {
            groups.push(("paper (other data)".to_string(), paper_methods.len()));
        }
        let mut header = vec!["activity".to_string()];
        header.extend(with.iter().map(|(e, _)| e.label.clone()));
        header.extend(paper_methods.iter().map(|m| m.to_string()));
        ctx.latex.push(LatexTable {
            stem: format!("{}-per-activity-{}", slug(protocol), c.name()),
            caption: format!(
                "Per-activity error (all joints), {}, {protocol} protocol",
                capture_title(c)
            ),
            groups,
            header,
            rows: latex,
            best: Best::PerRow,
        });
        if !paper_methods.is_empty() {
            text.push_str("Paper: supplementary per-activity table (all joints).\n\n");
        }
        let series: Vec<crate::figures::ActivitySeries> = with
            .iter()
            .map(|(e, cm)| {
                let pa = &cm.per_activity;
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
