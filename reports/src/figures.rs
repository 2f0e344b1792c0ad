//! SVG figures drawn with plotters.
//!
//! Every figure is drawn into a string (plotters' SVG backend has no randomness and no clock,
//! so equal input gives equal bytes) and written by the caller. Legends are drawn in a strip
//! right of the plot rather than inside it, so they can never cover a bar or a line; category
//! names are drawn at positions computed from the chart's own coordinate map, so each sits
//! exactly at its group whatever the number of groups.

pub use crate::style::Palette;
use crate::style::{draw_marker, Style};
use crate::{ReportError, SeriesData, Snapshot};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use std::path::Path;
use you2me_eval::Interval;

/// A finished figure: its file name (relative to the report) and its text.
pub struct Svg {
    pub name: String,
    pub content: String,
}

const FONT: &str = "sans-serif";
const TITLE_SIZE: u32 = 26;
const LABEL_SIZE: u32 = 17;
const DESC_SIZE: u32 = 19;

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

fn plot_err(out: &Path, name: &str) -> impl Fn(String) -> ReportError {
    let path = out.join(name);
    move |message| ReportError::Plot {
        path: path.clone(),
        message,
    }
}

/// Draw into an SVG string; `draw` gets the root area of a `size` canvas filled white.
fn render_svg(
    size: (u32, u32),
    draw: impl FnOnce(&Area) -> Result<(), Box<dyn std::error::Error>>,
) -> Result<String, String> {
    let mut buf = String::new();
    {
        let root = SVGBackend::with_string(&mut buf, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())?;
    }
    Ok(buf)
}

fn text_style(size: u32, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle::from((FONT, size).into_font()).pos(Pos::new(h, v))
}

#[derive(Clone, Copy)]
enum Mark {
    Bar,
    Line,
}

/// One line of a legend: a method's (`style` set) or another mark's (a whisker, an area).
struct Entry {
    label: String,
    color: RGBColor,
    mark: Mark,
    style: Option<Style>,
}

impl Entry {
    fn method(label: &str, palette: &Palette, mark: Mark) -> Entry {
        let style = palette.style(label);
        Entry {
            label: label.to_string(),
            color: style.color,
            mark,
            style: Some(style),
        }
    }
    fn other(label: &str, color: RGBColor, mark: Mark) -> Entry {
        Entry {
            label: label.to_string(),
            color,
            mark,
            style: None,
        }
    }
}

/// Width of a legend strip for these labels (plotters estimates text without a font file, so
/// this is an estimate too, generous by design).
fn legend_width(labels: &[String]) -> u32 {
    let chars = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0) as u32;
    60 + chars * 9
}

fn legend(area: &Area, top: i32, entries: &[Entry]) -> Result<(), Box<dyn std::error::Error>> {
    for (i, e) in entries.iter().enumerate() {
        let y = top + 26 * i as i32;
        match e.mark {
            Mark::Bar => area.draw(&Rectangle::new([(8, y - 7), (32, y + 7)], e.color.filled()))?,
            Mark::Line => area.draw(&PathElement::new(
                vec![(6, y), (34, y)],
                e.color.stroke_width(3),
            ))?,
        }
        if let Some(style) = e.style {
            draw_marker(area, (20, y), style, 5)?;
        }
        area.draw(&Text::new(
            e.label.clone(),
            (40, y),
            text_style(LABEL_SIZE, HPos::Left, VPos::Center),
        ))?;
    }
    Ok(())
}

/// An upper bound with some head room; 1 when there is nothing finite to show.
fn top_of(values: impl IntoIterator<Item = f64>) -> f64 {
    let m = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(0.0_f64, f64::max);
    if m > 0.0 {
        m * 1.1
    } else {
        1.0
    }
}

/// Horizontal grouped bars: one group per joint (top to bottom in joint-set order), one bar
/// per method. Horizontal, because 25 joint names side by side would have to be rotated.
pub fn per_joint(
    out: &Path,
    name: &str,
    title: &str,
    joints: &[String],
    series: &[(String, Vec<Option<f64>>)],
    palette: &Palette,
) -> Result<Svg, ReportError> {
    let n = joints.len().max(1);
    let k = series.len().max(1);
    let group_px = (k as u32 * 9 + 10).max(22);
    let labels: Vec<String> = series.iter().map(|(l, _)| l.clone()).collect();
    let legend_w = legend_width(&labels);
    let name_w = 40 + 9 * joints.iter().map(|j| j.chars().count()).max().unwrap_or(4) as u32;
    let chart_w = 900;
    let height = group_px * n as u32 + 150;
    let xmax = top_of(series.iter().flat_map(|(_, v)| v.iter().flatten().copied()));
    let content = render_svg((chart_w + legend_w, height), |root| {
        let (left, right) = root.split_horizontally(chart_w);
        let mut chart = ChartBuilder::on(&left)
            .caption(title, (FONT, TITLE_SIZE))
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(name_w)
            .build_cartesian_2d(0.0..xmax, 0.0..n as f64)?;
        chart
            .configure_mesh()
            .y_labels(0)
            .disable_y_mesh()
            .x_desc("error (cm)")
            .max_light_lines(1)
            .label_style((FONT, LABEL_SIZE))
            .axis_desc_style((FONT, DESC_SIZE))
            .draw()?;
        // Joint i fills y in [n-i-1, n-i]; its bars share the middle 80 %.
        let h = 0.8 / k as f64;
        for (j, (label, vals)) in series.iter().enumerate() {
            let style = palette.style(label);
            let bars: Vec<(f64, f64)> = vals
                .iter()
                .enumerate()
                .filter_map(|(i, v)| {
                    let v = v.filter(|v| v.is_finite())?;
                    Some(((n - i) as f64 - 0.1 - j as f64 * h, v.max(0.0)))
                })
                .collect();
            chart.draw_series(bars.iter().map(|&(top, v)| {
                Rectangle::new([(0.0, top - h * 0.9), (v, top)], style.color.filled())
            }))?;
            // The method's marker at the end of each bar.
            for &(top, v) in &bars {
                draw_marker(root, chart.backend_coord(&(v, top - h * 0.45)), style, 4)?;
            }
        }
        for (i, joint) in joints.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(0.0, (n - i) as f64 - 0.5));
            root.draw(&Text::new(
                joint.clone(),
                (x - 8, y),
                text_style(LABEL_SIZE, HPos::Right, VPos::Center),
            ))?;
        }
        let entries: Vec<Entry> = labels
            .iter()
            .map(|l| Entry::method(l, palette, Mark::Bar))
            .collect();
        legend(&right, 70, &entries)?;
        Ok(())
    })
    .map_err(plot_err(out, name))?;
    Ok(Svg {
        name: name.to_string(),
        content,
    })
}

/// One method's bars of the per-activity figure: its label and, per activity, the mean and
/// its interval (`None`: no frame of that activity).
pub type ActivitySeries = (String, Vec<Option<(f64, Option<Interval>)>>);

/// Vertical grouped bars, one group per activity, with the 95 % interval as a whisker where
/// there is one (an activity of one test sequence has none); the legend names the interval
/// only when a whisker is drawn.
pub fn per_activity(
    out: &Path,
    name: &str,
    title: &str,
    activities: &[String],
    series: &[ActivitySeries],
    palette: &Palette,
) -> Result<Svg, ReportError> {
    let m = activities.len().max(1);
    let k = series.len().max(1);
    let labels: Vec<String> = series.iter().map(|(l, _)| l.clone()).collect();
    let legend_w = legend_width(&labels);
    let chart_w = (180 + m as u32 * (k as u32 * 30 + 50)).max(760);
    let ymax = top_of(series.iter().flat_map(|(_, v)| {
        v.iter()
            .flatten()
            .flat_map(|(x, ci)| [Some(*x), ci.map(|c| c.hi)])
            .flatten()
    }));
    let content = render_svg((chart_w + legend_w, 540), |root| {
        let (left, right) = root.split_horizontally(chart_w);
        let mut chart = ChartBuilder::on(&left)
            .caption(title, (FONT, TITLE_SIZE))
            .margin(15)
            .x_label_area_size(70)
            .y_label_area_size(70)
            .build_cartesian_2d(0.0..m as f64, 0.0..ymax)?;
        chart
            .configure_mesh()
            .x_labels(0)
            .disable_x_mesh()
            .y_desc("all-joint error (cm)")
            .x_desc("activity")
            .max_light_lines(1)
            .label_style((FONT, LABEL_SIZE))
            .axis_desc_style((FONT, DESC_SIZE))
            .draw()?;
        let w = 0.8 / k as f64;
        let mut whiskers = false;
        for (j, (label, vals)) in series.iter().enumerate() {
            let style = palette.style(label);
            let color = style.color;
            let bars: Vec<(f64, f64, Option<Interval>)> = vals
                .iter()
                .enumerate()
                .filter_map(|(i, v)| {
                    let (v, ci) = (*v)?;
                    v.is_finite()
                        .then_some((i as f64 + 0.1 + j as f64 * w, v, ci))
                })
                .collect();
            chart.draw_series(bars.iter().map(|(x0, v, _)| {
                Rectangle::new(
                    [(*x0 + w * 0.05, 0.0), (*x0 + w * 0.95, v.max(0.0))],
                    color.filled(),
                )
            }))?;
            // Whiskers: the interval, with caps a quarter of a bar wide.
            for (x0, _, ci) in &bars {
                let Some(ci) = ci.filter(|c| c.lo.is_finite() && c.hi.is_finite()) else {
                    continue;
                };
                whiskers = true;
                let xc = x0 + w / 2.0;
                let cap = w * 0.25;
                let style = BLACK.stroke_width(2);
                chart.draw_series([
                    PathElement::new(vec![(xc, ci.lo), (xc, ci.hi)], style),
                    PathElement::new(vec![(xc - cap, ci.lo), (xc + cap, ci.lo)], style),
                    PathElement::new(vec![(xc - cap, ci.hi), (xc + cap, ci.hi)], style),
                ])?;
            }
            // The method's marker on top of each bar, over its whisker.
            for (x0, v, _) in &bars {
                let at = chart.backend_coord(&(x0 + w / 2.0, v.max(0.0)));
                draw_marker(root, at, style, 5)?;
            }
        }
        for (i, a) in activities.iter().enumerate() {
            let (x, y) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
            root.draw(&Text::new(
                a.clone(),
                (x, y + 10),
                text_style(LABEL_SIZE, HPos::Center, VPos::Top),
            ))?;
        }
        let mut entries: Vec<Entry> = labels
            .iter()
            .map(|l| Entry::method(l, palette, Mark::Bar))
            .collect();
        if whiskers {
            entries.push(Entry::other("95 % interval", BLACK, Mark::Line));
        }
        legend(&right, 70, &entries)?;
        Ok(())
    })
    .map_err(plot_err(out, name))?;
    Ok(Svg {
        name: name.to_string(),
        content,
    })
}

/// Runs of consecutive finite values as (frame, value) polylines; frames are 1-based.
fn finite_runs(values: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = Vec::new();
    let mut cur = Vec::new();
    for (i, v) in values.iter().enumerate() {
        if v.is_finite() {
            cur.push(((i + 1) as f64, *v));
        } else if !cur.is_empty() {
            runs.push(std::mem::take(&mut cur));
        }
    }
    if !cur.is_empty() {
        runs.push(cur);
    }
    runs
}

/// Error per frame for each method (upper panel) over the fraction of the interactee's
/// keypoints OpenPose found (lower panel), on one frame axis, so that error bursts can be read
/// against the interactee leaving the view.
pub fn series(
    out: &Path,
    name: &str,
    title: &str,
    s: &SeriesData,
    palette: &Palette,
) -> Result<Svg, ReportError> {
    let frames = s
        .per_method_error_cm
        .iter()
        .map(|(_, v)| v.len())
        .chain([s.interactee_visible.len()])
        .max()
        .unwrap_or(0);
    let xmax = frames.max(2) as f64;
    let labels: Vec<String> = s
        .per_method_error_cm
        .iter()
        .map(|(m, _)| m.clone())
        .collect();
    let legend_w = legend_width(&labels).max(legend_width(&["interactee visible".to_string()]));
    let chart_w = 1000;
    let ymax = top_of(
        s.per_method_error_cm
            .iter()
            .flat_map(|(_, v)| v.iter().copied()),
    );
    let content = render_svg((chart_w + legend_w, 660), |root| {
        let (left, right) = root.split_horizontally(chart_w);
        let body = left.titled(title, (FONT, TITLE_SIZE))?;
        let (upper, lower) = body.split_vertically(390);
        let mut top = ChartBuilder::on(&upper)
            .margin(15)
            .x_label_area_size(40)
            .y_label_area_size(70)
            .build_cartesian_2d(1.0..xmax, 0.0..ymax)?;
        top.configure_mesh()
            .y_desc("all-joint error (cm)")
            .max_light_lines(1)
            .label_style((FONT, LABEL_SIZE))
            .axis_desc_style((FONT, DESC_SIZE))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .draw()?;
        // Markers every `step` frames, each method's shifted so that they do not stack.
        let k = s.per_method_error_cm.len().max(1);
        let step = (frames / 10).max(1);
        for (j, (m, v)) in s.per_method_error_cm.iter().enumerate() {
            let style = palette.style(m);
            for run in finite_runs(v) {
                top.draw_series(LineSeries::new(run, style.color.stroke_width(2)))?;
            }
            for f in (j * step / k..v.len()).step_by(step) {
                if v[f].is_finite() {
                    let at = top.backend_coord(&((f + 1) as f64, v[f]));
                    draw_marker(root, at, style, 4)?;
                }
            }
        }
        let mut bottom = ChartBuilder::on(&lower)
            .margin(15)
            .x_label_area_size(55)
            .y_label_area_size(70)
            .build_cartesian_2d(1.0..xmax, 0.0..1.0)?;
        bottom
            .configure_mesh()
            .y_desc("visible (fraction)")
            .x_desc("frame")
            .y_labels(3)
            .max_light_lines(1)
            .label_style((FONT, LABEL_SIZE))
            .axis_desc_style((FONT, DESC_SIZE))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.1}"))
            .draw()?;
        let vis_color = RGBColor(60, 60, 60);
        if s.interactee_visible.is_empty() {
            let (x, y) = bottom.backend_coord(&((1.0 + xmax) / 2.0, 0.5));
            root.draw(&Text::new(
                "no interactee visibility data".to_string(),
                (x, y),
                text_style(LABEL_SIZE, HPos::Center, VPos::Center),
            ))?;
        } else {
            // A filled area reads as "how much of the interactee is there" at a glance.
            let mut poly: Vec<(f64, f64)> = vec![(1.0, 0.0)];
            poly.extend(
                s.interactee_visible
                    .iter()
                    .enumerate()
                    .map(|(i, v)| ((i + 1) as f64, if v.is_finite() { *v } else { 0.0 })),
            );
            poly.push((s.interactee_visible.len() as f64, 0.0));
            bottom.draw_series([Polygon::new(poly, vis_color.mix(0.25).filled())])?;
            for run in finite_runs(&s.interactee_visible) {
                bottom.draw_series(LineSeries::new(run, vis_color.stroke_width(1)))?;
            }
        }
        let mut entries: Vec<Entry> = labels
            .iter()
            .map(|l| Entry::method(l, palette, Mark::Line))
            .collect();
        // The legend shows the area's colour as it appears: the dark line over a light fill.
        entries.push(Entry::other(
            "interactee visible",
            RGBColor(206, 206, 206),
            Mark::Bar,
        ));
        legend(&right, 80, &entries)?;
        Ok(())
    })
    .map_err(plot_err(out, name))?;
    Ok(Svg {
        name: name.to_string(),
        content,
    })
}

/// Ranges for one view with equal units per pixel on both axes, so bodies are not squashed.
fn equal_aspect(
    points: &[(f64, f64)],
    px: (f64, f64),
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut h0, mut h1, mut v0, mut v1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (h, v) in points {
        h0 = h0.min(*h);
        h1 = h1.max(*h);
        v0 = v0.min(*v);
        v1 = v1.max(*v);
    }
    if !(h0.is_finite() && h1.is_finite() && v0.is_finite() && v1.is_finite()) {
        return (-1.0..1.0, -1.0..1.0);
    }
    let (hc, vc) = ((h0 + h1) / 2.0, (v0 + v1) / 2.0);
    let scale = ((h1 - h0) / px.0).max((v1 - v0) / px.1).max(1e-6) * 1.15;
    let (hw, vw) = (scale * px.0 / 2.0, scale * px.1 / 2.0);
    (hc - hw..hc + hw, vc - vw..vc + vw)
}

/// The wearer's truth and predictions as stick figures, from the front (axis 2 to the right,
/// which is the wearer's left as seen by someone facing them) and from the side (axis 1,
/// forward, to the right); axis 3 up in both.
pub fn snapshot(
    out: &Path,
    name: &str,
    title: &str,
    s: &Snapshot,
    palette: &Palette,
) -> Result<Svg, ReportError> {
    let bones = s.joint_set.bones();
    let truth_color = RGBColor(0, 0, 0);
    // (label, colour, the method's style (none for the truth), joints)
    type Drawn<'p> = (String, RGBColor, Option<Style>, &'p [[f64; 3]]);
    let mut poses: Vec<Drawn> = vec![("truth".into(), truth_color, None, &s.truth[..])];
    poses.extend(s.predictions.iter().map(|(m, p)| {
        let style = palette.style(m);
        (m.clone(), style.color, Some(style), &p[..])
    }));
    let labels: Vec<String> = poses.iter().map(|(l, _, _, _)| l.clone()).collect();
    let legend_w = legend_width(&labels);
    let (panel_w, panel_h) = (520u32, 620u32);
    // Plot area inside a panel: less the margins, the label areas and the caption.
    let plot_px = ((panel_w - 30 - 70) as f64, (panel_h - 30 - 55 - 40) as f64);
    let views: [(&str, usize, &str); 2] = [
        (
            "front view (axis 2 horizontal, axis 3 up)",
            1,
            "axis 2, left (shoulder widths)",
        ),
        (
            "side view (axis 1 horizontal, axis 3 up)",
            0,
            "axis 1, forward (shoulder widths)",
        ),
    ];
    let content = render_svg((2 * panel_w + legend_w, panel_h + 50), |root| {
        let (left, right) = root.split_horizontally(2 * panel_w);
        let body = left.titled(title, (FONT, TITLE_SIZE))?;
        let panels = body.split_evenly((1, 2));
        for ((caption, hax, hdesc), panel) in views.iter().zip(panels.iter()) {
            let pts: Vec<(f64, f64)> = poses
                .iter()
                .flat_map(|(_, _, _, p)| p.iter())
                .filter(|q| q[*hax].is_finite() && q[2].is_finite())
                .map(|q| (q[*hax], q[2]))
                .collect();
            let (hr, vr) = equal_aspect(&pts, plot_px);
            let mut chart = ChartBuilder::on(panel)
                .caption(*caption, (FONT, DESC_SIZE))
                .margin(15)
                .x_label_area_size(55)
                .y_label_area_size(70)
                .build_cartesian_2d(hr, vr)?;
            chart
                .configure_mesh()
                .x_desc(*hdesc)
                .y_desc("axis 3, up (shoulder widths)")
                .max_light_lines(1)
                .label_style((FONT, LABEL_SIZE))
                .axis_desc_style((FONT, LABEL_SIZE))
                .x_label_formatter(&|x| format!("{x:.1}"))
                .y_label_formatter(&|y| format!("{y:.1}"))
                .draw()?;
            for (i, (_, color, style, pose)) in poses.iter().enumerate() {
                // The truth is drawn thick underneath, each prediction thinner on top of it.
                let width = if i == 0 { 5 } else { 2 };
                let at = |j: usize| {
                    pose.get(j)
                        .filter(|q| q[*hax].is_finite() && q[2].is_finite())
                        .map(|q| (q[*hax], q[2]))
                };
                chart.draw_series(bones.iter().filter_map(|(a, b)| {
                    Some(PathElement::new(
                        vec![at(*a)?, at(*b)?],
                        color.stroke_width(width),
                    ))
                }))?;
                match style {
                    // A prediction's joints carry its marker.
                    Some(style) => {
                        for p in (0..pose.len()).filter_map(at) {
                            draw_marker(root, chart.backend_coord(&p), *style, 3)?;
                        }
                    }
                    None => {
                        chart.draw_series(
                            (0..pose.len())
                                .filter_map(at)
                                .map(|p| Circle::new(p, 3, color.filled())),
                        )?;
                    }
                }
            }
        }
        let entries: Vec<Entry> = poses
            .iter()
            .map(|(l, c, style, _)| Entry {
                label: l.clone(),
                color: *c,
                mark: Mark::Line,
                style: *style,
            })
            .collect();
        legend(&right, 90, &entries)?;
        Ok(())
    })
    .map_err(plot_err(out, name))?;
    Ok(Svg {
        name: name.to_string(),
        content,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figure(with_interval: bool) -> String {
        let acts = vec!["conversation".to_string(), "sports".to_string()];
        let ci = with_interval.then_some(Interval { lo: 9.0, hi: 12.0 });
        let series = vec![
            (
                "ours".to_string(),
                vec![Some((10.0, ci)), Some((11.0, None))],
            ),
            ("stand".to_string(), vec![Some((14.0, None)), None]),
        ];
        let names = ["ours", "stand"].map(String::from).into_iter().collect();
        let svg = per_activity(
            Path::new("x"),
            "fig",
            "Per-activity error",
            &acts,
            &series,
            &Palette::new(names),
        )
        .unwrap();
        svg.content
    }

    #[test]
    fn the_legend_names_the_interval_only_when_one_is_drawn() {
        assert!(figure(true).contains("95 % interval"));
        let without = figure(false);
        assert!(!without.contains("95 % interval"), "no whisker, no promise");
        assert!(without.contains("ours") && without.contains("stand"));
    }
}
