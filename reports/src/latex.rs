//! The report's tables as booktabs LaTeX (`report --latex`), for pasting into a paper.
//!
//! The markdown sections fill [`LatexTable`]s beside their pipe tables, from the same numbers
//! (not from the printed text), so a LaTeX cell is always the markdown cell in other clothes:
//! one decimal, the 95 % interval in brackets, the best of our values (lowest error) of each
//! column, or of each row where rows compare methods, in bold. The paper's columns are a
//! reference, so their best is bold among themselves.

use crate::markdown::num;
use std::fmt::Write as _;
use you2me_eval::Interval;

/// One cell of a table.
#[derive(Debug, Clone, PartialEq)]
pub enum LatexCell {
    /// A name (method, activity, o_t source), escaped when written.
    Text(String),
    /// A number this benchmark measured, with its interval when there is one.
    Measured(f64, Option<Interval>),
    /// A number the paper reports.
    Paper(f64),
    /// No such number.
    Missing,
}

/// Along which the best value is marked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Best {
    /// Rows are methods: the lowest of each column.
    PerColumn,
    /// Columns are methods: the lowest of each row.
    PerRow,
}

/// One table: a caption, a header (with optional column groups above it) and rows.
#[derive(Debug, Clone, PartialEq)]
pub struct LatexTable {
    /// File-name stem of the fragment (`you2me-table1`).
    pub stem: String,
    pub caption: String,
    /// Groups over the header, `(title, columns)`, covering the columns after the first.
    pub groups: Vec<(String, usize)>,
    pub header: Vec<String>,
    pub rows: Vec<Vec<LatexCell>>,
    pub best: Best,
}

/// LaTeX-safe text: the ten special characters escaped, `–` (the report's missing mark) as
/// an en dash.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '\\' => out.push_str("\\textbackslash{}"),
            '&' | '%' | '$' | '#' | '_' | '{' | '}' => {
                out.push('\\');
                out.push(c);
            }
            '~' => out.push_str("\\textasciitilde{}"),
            '^' => out.push_str("\\textasciicircum{}"),
            '–' => out.push_str("--"),
            '\n' | '\r' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// A number as the markdown prints it, its minus sign typeset as one.
fn number(v: f64) -> String {
    let s = num(v);
    match s.strip_prefix('-') {
        Some(rest) => format!("$-${rest}"),
        None => s,
    }
}

impl LatexTable {
    fn columns(&self) -> usize {
        self.header.len()
    }

    /// The cells drawn in bold: per column or per row, the lowest finite value among the
    /// measured cells, and separately among the paper's (ties all bold).
    fn bold(&self) -> Vec<Vec<bool>> {
        let mut bold = vec![vec![false; self.columns()]; self.rows.len()];
        let value = |c: &LatexCell, paper: bool| match (c, paper) {
            (LatexCell::Measured(v, _), false) | (LatexCell::Paper(v), true) if v.is_finite() => {
                Some(*v)
            }
            _ => None,
        };
        let mark = |cells: Vec<(usize, usize)>, bold: &mut Vec<Vec<bool>>| {
            for paper in [false, true] {
                let vals: Vec<(usize, usize, f64)> = cells
                    .iter()
                    .filter_map(|&(r, c)| Some((r, c, value(self.rows[r].get(c)?, paper)?)))
                    .collect();
                let Some(best) = vals.iter().map(|v| v.2).reduce(f64::min) else {
                    continue;
                };
                // Equal at the printed precision is a tie.
                for (r, c, v) in vals {
                    if num(v) == num(best) {
                        bold[r][c] = true;
                    }
                }
            }
        };
        match self.best {
            Best::PerColumn => {
                for c in 0..self.columns() {
                    mark((0..self.rows.len()).map(|r| (r, c)).collect(), &mut bold);
                }
            }
            Best::PerRow => {
                for r in 0..self.rows.len() {
                    mark((0..self.columns()).map(|c| (r, c)).collect(), &mut bold);
                }
            }
        }
        bold
    }

    fn cell(cell: &LatexCell, bold: bool) -> String {
        let strong = |s: String| if bold { format!("\\textbf{{{s}}}") } else { s };
        match cell {
            LatexCell::Text(t) => escape(t),
            LatexCell::Missing => "--".into(),
            LatexCell::Paper(v) => strong(number(*v)),
            LatexCell::Measured(v, None) => strong(number(*v)),
            LatexCell::Measured(v, Some(ci)) => format!(
                "{} {{\\scriptsize [{}, {}]}}",
                strong(number(*v)),
                number(ci.lo),
                number(ci.hi)
            ),
        }
    }

    /// The `table` environment, ready to `\input` into a document that loads `booktabs` and
    /// `graphicx`. It is scaled to the text width, since a row of 12 numbers with intervals
    /// is wider than any column.
    pub fn render(&self) -> String {
        let n = self.columns();
        let mut s = String::new();
        s.push_str("\\begin{table}[t]\n\\centering\n");
        let along = match self.best {
            Best::PerColumn => "column",
            Best::PerRow => "row",
        };
        let caption = format!(
            "{}. Errors in cm, the 95 % interval in brackets; bold: the lowest of each {along} \
             (this benchmark's and the paper's apart).",
            self.caption
        );
        let _ = writeln!(s, "\\caption{{{}}}", escape(&caption));
        let _ = writeln!(s, "\\label{{tab:{}}}", self.stem);
        s.push_str("\\resizebox{\\textwidth}{!}{%\n");
        let _ = writeln!(
            s,
            "\\begin{{tabular}}{{l{}}}",
            "r".repeat(n.saturating_sub(1))
        );
        s.push_str("\\toprule\n");
        if !self.groups.is_empty() {
            let mut line = String::new();
            let mut rules = String::new();
            let mut at = 2;
            for (title, span) in &self.groups {
                let _ = write!(line, " & \\multicolumn{{{span}}}{{c}}{{{}}}", escape(title));
                let _ = write!(rules, "\\cmidrule(lr){{{at}-{}}}", at + span - 1);
                at += span;
            }
            let _ = writeln!(s, "{line} \\\\");
            let _ = writeln!(s, "{rules}");
        }
        let header: Vec<String> = self.header.iter().map(|h| escape(h)).collect();
        let _ = writeln!(s, "{} \\\\", header.join(" & "));
        s.push_str("\\midrule\n");
        let bold = self.bold();
        for (r, row) in self.rows.iter().enumerate() {
            let cells: Vec<String> = (0..n)
                .map(|c| match row.get(c) {
                    Some(cell) => Self::cell(cell, bold[r][c]),
                    None => "--".into(),
                })
                .collect();
            let _ = writeln!(s, "{} \\\\", cells.join(" & "));
        }
        s.push_str("\\bottomrule\n\\end{tabular}%\n}\n\\end{table}\n");
        s
    }
}

/// A whole `article` holding every table, which compiles as it is (`pdflatex tables.tex`).
pub fn document(tables: &[LatexTable]) -> String {
    let mut s = String::from(
        "\\documentclass{article}\n\\usepackage[T1]{fontenc}\n\\usepackage[utf8]{inputenc}\n\
         \\usepackage{booktabs}\n\\usepackage{graphicx}\n\\usepackage[margin=2cm]{geometry}\n\
         \\begin{document}\n",
    );
    if tables.is_empty() {
        s.push_str("No tables: the report was given no metrics.\n");
    }
    for t in tables {
        s.push_str(&t.render());
        s.push_str("\\clearpage\n");
    }
    s.push_str("\\end{document}\n");
    s
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn sample() -> LatexTable {
        LatexTable {
            stem: "you2me-table1".into(),
            caption: "Table 1: methods (you2me protocol), o_t & 100% #2".into(),
            groups: vec![("Kinect".into(), 2), ("paper: Kinect".into(), 1)],
            header: vec!["method".into(), "Upp".into(), "All".into(), "All".into()],
            rows: vec![
                vec![
                    LatexCell::Text("ours [o_t: zero]".into()),
                    LatexCell::Measured(15.34, Some(Interval { lo: 14.0, hi: 16.9 })),
                    LatexCell::Measured(-0.04, None),
                    LatexCell::Paper(14.3),
                ],
                vec![
                    LatexCell::Text("stand".into()),
                    LatexCell::Measured(17.0, None),
                    LatexCell::Missing,
                    LatexCell::Paper(25.4),
                ],
            ],
            best: Best::PerColumn,
        }
    }

    #[test]
    fn specials_are_escaped_and_minus_signs_typeset() {
        assert_eq!(
            escape("o_t & 100% #2 {x} ~^\\"),
            "o\\_t \\& 100\\% \\#2 \\{x\\} \\textasciitilde{}\\textasciicircum{}\\textbackslash{}"
        );
        assert_eq!(number(-1.25), "$-$1.2");
        assert_eq!(number(-0.04), "0.0", "no sign on a printed zero");
    }

    #[test]
    fn the_lowest_of_each_column_is_bold_and_intervals_are_bracketed() {
        let tex = sample().render();
        assert!(tex.contains("ours [o\\_t: zero] & \\textbf{15.3} {\\scriptsize [14.0, 16.9]} & \\textbf{0.0} & \\textbf{14.3} \\\\"), "{tex}");
        assert!(tex.contains("stand & 17.0 & -- & 25.4 \\\\"), "{tex}");
        assert!(tex.contains("\\multicolumn{2}{c}{Kinect} & \\multicolumn{1}{c}{paper: Kinect}"));
        assert!(tex.contains("\\cmidrule(lr){2-3}\\cmidrule(lr){4-4}"));
        assert!(tex.contains("\\begin{tabular}{lrrr}"));
        check_syntax(&document(&[sample()]));
    }

    #[test]
    fn per_row_marks_the_best_method_of_each_row() {
        let mut t = sample();
        t.best = Best::PerRow;
        let tex = t.render();
        assert!(tex.contains("ours [o\\_t: zero] & 15.3 {\\scriptsize [14.0, 16.9]} & \\textbf{0.0} & \\textbf{14.3}"), "{tex}");
        assert!(
            tex.contains("stand & \\textbf{17.0} & -- & \\textbf{25.4}"),
            "{tex}"
        );
    }

    /// What a LaTeX run would reject first, checked without one: braces and environments
    /// balanced, every row of a tabular as wide as its column spec, no bare special character.
    pub(crate) fn check_syntax(tex: &str) {
        let mut depth = 0i32;
        let mut envs: Vec<String> = Vec::new();
        let mut columns: Option<usize> = None;
        let mut escaped = false;
        for (i, c) in tex.char_indices() {
            if escaped {
                escaped = false;
                continue;
            }
            match c {
                '\\' => escaped = true,
                '{' => depth += 1,
                '}' => depth -= 1,
                '#' | '_' | '^' | '~' => panic!("bare {c:?} at byte {i}"),
                _ => {}
            }
            assert!(
                depth >= 0,
                "a closing brace without an opening one at byte {i}"
            );
        }
        assert_eq!(depth, 0, "unbalanced braces");
        for line in tex.lines() {
            if let Some(rest) = line.strip_prefix("\\begin{") {
                let name = &rest[..rest.find('}').unwrap()];
                envs.push(name.to_string());
                if name == "tabular" {
                    let spec = &rest[name.len() + 2..rest.rfind('}').unwrap()];
                    columns = Some(spec.chars().filter(|c| "lrc".contains(*c)).count());
                }
            } else if let Some(rest) = line.strip_prefix("\\end{") {
                let name = &rest[..rest.find('}').unwrap()];
                assert_eq!(
                    envs.pop().as_deref(),
                    Some(name),
                    "\\end{{{name}}} closes another"
                );
                if name == "tabular" {
                    columns = None;
                }
            } else if let (Some(n), true) = (columns, line.ends_with("\\\\")) {
                let mut width = 0;
                for cell in line.trim_end_matches("\\\\").split(" & ") {
                    width += match cell.trim().strip_prefix("\\multicolumn{") {
                        Some(r) => r[..r.find('}').unwrap()].parse::<usize>().unwrap(),
                        None => 1,
                    };
                }
                assert_eq!(width, n, "row {line:?} is not {n} columns wide");
            }
        }
        assert!(envs.is_empty(), "unclosed environments {envs:?}");
    }
}
