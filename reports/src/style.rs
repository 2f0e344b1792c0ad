//! How a method looks in every figure of a report: a colour from a colour-blind-safe palette
//! and a marker shape of its own, so that methods stay apart for readers with any colour
//! vision, in greyscale print, and past the palette's size.

use crate::method_rank;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::collections::{BTreeMap, BTreeSet};

/// Paul Tol's "muted" qualitative scheme: nine colours told apart under the common colour
/// vision deficiencies, and readable on white (<https://personal.sron.nl/~pault/>).
pub const COLORS: [RGBColor; 9] = [
    RGBColor(0x33, 0x22, 0x88), // indigo
    RGBColor(0x88, 0xCC, 0xEE), // cyan
    RGBColor(0x44, 0xAA, 0x99), // teal
    RGBColor(0x11, 0x77, 0x33), // green
    RGBColor(0x99, 0x99, 0x33), // olive
    RGBColor(0xDD, 0xCC, 0x77), // sand
    RGBColor(0xCC, 0x66, 0x77), // rose
    RGBColor(0x88, 0x22, 0x55), // wine
    RGBColor(0xAA, 0x44, 0x99), // purple
];

/// Marker shapes, filled then hollow, then two line marks: twelve a reader tells apart
/// without colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Marker {
    Circle,
    Square,
    TriangleUp,
    Diamond,
    TriangleDown,
    HollowCircle,
    HollowSquare,
    HollowTriangleUp,
    HollowDiamond,
    HollowTriangleDown,
    Cross,
    Plus,
}

pub const MARKERS: [Marker; 12] = [
    Marker::Circle,
    Marker::Square,
    Marker::TriangleUp,
    Marker::Diamond,
    Marker::TriangleDown,
    Marker::HollowCircle,
    Marker::HollowSquare,
    Marker::HollowTriangleUp,
    Marker::HollowDiamond,
    Marker::HollowTriangleDown,
    Marker::Cross,
    Marker::Plus,
];

/// One method's colour and marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    pub color: RGBColor,
    pub marker: Marker,
}

/// One style per method for the whole report, so a method looks the same in every figure.
/// Methods in report order take colour `i % 9` and marker `i % 12`: the first nine have
/// colours of their own, the first twelve markers of their own, and no two of the first 36
/// share both.
pub struct Palette {
    styles: BTreeMap<String, Style>,
}

fn style_at(i: usize) -> Style {
    Style {
        color: COLORS[i % COLORS.len()],
        marker: MARKERS[i % MARKERS.len()],
    }
}

impl Palette {
    pub fn new(names: BTreeSet<String>) -> Palette {
        let mut names: Vec<String> = names.into_iter().collect();
        names.sort_by_key(|n| method_rank(n));
        let styles = names
            .into_iter()
            .enumerate()
            .map(|(i, n)| (n, style_at(i)))
            .collect();
        Palette { styles }
    }

    pub fn style(&self, name: &str) -> Style {
        if let Some(s) = self.styles.get(name) {
            return *s;
        }
        // A name drawn but not registered still gets a stable style.
        let h = name
            .bytes()
            .fold(0u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)));
        style_at(h as usize)
    }
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Draw `marker` centred on pixel `at`, `r` pixels from centre to edge. Filled marks get a
/// white rim and hollow ones a white inside, so either shows on a bar of its own colour.
pub fn draw_marker(
    area: &Area,
    at: (i32, i32),
    style: Style,
    r: i32,
) -> Result<(), Box<dyn std::error::Error>> {
    let (x, y) = at;
    let color = style.color;
    let outline = |points: Vec<(i32, i32)>, fill: RGBColor, edge: RGBColor| {
        let mut closed = points.clone();
        closed.push(points[0]);
        area.draw(&Polygon::new(points, fill.filled()))?;
        area.draw(&PathElement::new(closed, edge.stroke_width(2)))
    };
    let square = vec![
        (x - r, y - r),
        (x + r, y - r),
        (x + r, y + r),
        (x - r, y + r),
    ];
    let up = vec![(x, y - r - 1), (x + r + 1, y + r), (x - r - 1, y + r)];
    let diamond = vec![
        (x, y - r - 1),
        (x + r + 1, y),
        (x, y + r + 1),
        (x - r - 1, y),
    ];
    let down = vec![(x, y + r + 1), (x + r + 1, y - r), (x - r - 1, y - r)];
    match style.marker {
        Marker::Circle => {
            area.draw(&Circle::new(at, r + 1, WHITE.filled()))?;
            area.draw(&Circle::new(at, r, color.filled()))?;
        }
        Marker::HollowCircle => {
            area.draw(&Circle::new(at, r, WHITE.filled()))?;
            area.draw(&Circle::new(at, r, color.stroke_width(2)))?;
        }
        Marker::Square => outline(square, color, WHITE)?,
        Marker::HollowSquare => outline(square, WHITE, color)?,
        Marker::TriangleUp => outline(up, color, WHITE)?,
        Marker::HollowTriangleUp => outline(up, WHITE, color)?,
        Marker::Diamond => outline(diamond, color, WHITE)?,
        Marker::HollowDiamond => outline(diamond, WHITE, color)?,
        Marker::TriangleDown => outline(down, color, WHITE)?,
        Marker::HollowTriangleDown => outline(down, WHITE, color)?,
        Marker::Cross | Marker::Plus => {
            let arms = if style.marker == Marker::Cross {
                [
                    ((x - r, y - r), (x + r, y + r)),
                    ((x - r, y + r), (x + r, y - r)),
                ]
            } else {
                [((x - r, y), (x + r, y)), ((x, y - r), (x, y + r))]
            };
            for (a, b) in arms {
                area.draw(&PathElement::new(vec![a, b], WHITE.stroke_width(5)))?;
            }
            for (a, b) in arms {
                area.draw(&PathElement::new(vec![a, b], color.stroke_width(3)))?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_nine_methods_differ_in_colour_and_the_first_36_in_colour_or_marker() {
        let names: BTreeSet<String> = (0..36).map(|i| format!("m{i:02}")).collect();
        let p = Palette::new(names.clone());
        let styles: Vec<Style> = names.iter().map(|n| p.style(n)).collect();
        for i in 0..styles.len() {
            for j in 0..i {
                assert!(
                    styles[i].color != styles[j].color || styles[i].marker != styles[j].marker,
                    "{i} and {j} look the same"
                );
                if i < 9 {
                    assert_ne!(styles[i].color, styles[j].color, "{i}, {j}");
                }
                if i < 12 {
                    assert_ne!(styles[i].marker, styles[j].marker, "{i}, {j}");
                }
            }
        }
        assert_eq!(p.style("not registered"), p.style("not registered"));
    }

    #[test]
    fn the_demo_methods_each_get_a_marker_of_their_own() {
        let demo = [
            "ours",
            "ours-no-ot",
            "ours-no-xt",
            "ours-no-both",
            "ours-single",
            "ours-regression",
            "motiongraph",
            "motiongraph2",
            "deconvnet",
            "stand",
            "sit",
        ];
        let p = Palette::new(demo.iter().map(|s| s.to_string()).collect());
        let markers: BTreeSet<Marker> = demo.iter().map(|m| p.style(m).marker).collect();
        assert_eq!(markers.len(), demo.len());
    }
}
