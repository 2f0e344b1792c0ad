//! The provenance section: where the data, the models and the numbers came from.

use super::*;

pub(crate) fn provenance(sections: &[(String, Vec<Entry>)], extras: &Extras, text: &mut String) {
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

pub(crate) fn note_nan(ctx: &mut Ctx, row: &[String]) {
    if row.iter().any(|c| c.contains("NaN")) {
        ctx.has_nan = true;
    }
}
