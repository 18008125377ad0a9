//! The legend beside the map: the title, one entry per label with its
//! swatch, then the notes, in a column of fixed width. Long text wraps at
//! spaces (a word longer than a line is cut), so the picture is as wide
//! whatever the legend says; only its height grows.

use super::{escape, fmt_num, Svg, Swatch};
use std::fmt::Write as _;

/// The legend column's width, in font sizes.
pub(super) const LEGEND_EM: f64 = 21.0;

/// Text widths are estimated (no font metrics here): 0.6 em per character
/// is generous for sans-serif, so text stays in the box.
const CHAR_EM: f64 = 0.6;

/// `text` in lines of at most `max_chars` characters, broken at spaces; a
/// word longer than a line is cut. Never empty: empty text is one empty
/// line.
pub(super) fn wrap(text: &str, max_chars: usize) -> Vec<String> {
    let max_chars = max_chars.max(1);
    let mut lines = Vec::new();
    let mut line = String::new();
    let mut line_len = 0;
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        if line_len > 0 && line_len + 1 + word.len() <= max_chars {
            line.push(' ');
            line.extend(word.iter());
            line_len += 1 + word.len();
            continue;
        }
        if line_len > 0 {
            lines.push(std::mem::take(&mut line));
        }
        while word.len() > max_chars {
            let rest = word.split_off(max_chars);
            lines.push(word.into_iter().collect());
            word = rest;
        }
        line_len = word.len();
        line = word.into_iter().collect();
    }
    if line_len > 0 || lines.is_empty() {
        lines.push(line);
    }
    lines
}

/// The laid-out legend: its rows, top to bottom, and the box height.
pub(super) struct Legend {
    rows: Vec<Row>,
    pub(super) height: f64,
}

enum Row {
    Title(String),
    /// The first line of an entry carries the swatch.
    Entry(Option<Swatch>, String),
    Note(String),
}

impl Svg {
    pub(super) fn legend_width(&self) -> f64 {
        LEGEND_EM * self.font
    }

    fn line_h(&self) -> f64 {
        1.4 * self.font
    }

    fn swatch_w(&self) -> f64 {
        2.4 * self.font
    }

    fn title_size(&self) -> f64 {
        1.1 * self.font
    }

    pub(super) fn layout_legend(&self) -> Option<Legend> {
        let inner = self.legend_width() - 2.0 * self.font;
        let chars = |width: f64, size: f64| (width / (CHAR_EM * size)).floor() as usize;
        let mut rows = Vec::new();
        if let Some(t) = &self.title {
            rows.extend(wrap(t, chars(inner, self.title_size())).into_iter().map(Row::Title));
        }
        let entry_chars = chars(inner - self.swatch_w() - 0.6 * self.font, self.font);
        for (label, swatch) in &self.legend {
            for (i, line) in wrap(label, entry_chars).into_iter().enumerate() {
                rows.push(Row::Entry((i == 0).then_some(*swatch), line));
            }
        }
        for note in &self.notes {
            rows.extend(wrap(note, chars(inner, self.font)).into_iter().map(Row::Note));
        }
        if rows.is_empty() {
            return None;
        }
        let height = rows.len() as f64 * self.line_h() + 1.0 * self.font;
        Some(Legend { rows, height })
    }

    /// The legend's box with its top-left corner at `(x0, 0)`.
    pub(super) fn legend_svg(&self, legend: &Legend, x0: f64) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "<g class=\"legend\" font-size=\"{}\"><rect x=\"{}\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"white\" \
             stroke=\"#999999\" stroke-width=\"{}\" rx=\"{}\"/>",
            self.num(self.font),
            self.num(x0),
            self.num(self.legend_width()),
            self.num(legend.height),
            self.num(0.5 * self.unit),
            self.num(0.3 * self.font)
        );
        let left = x0 + self.font;
        let text_x = left + self.swatch_w() + 0.6 * self.font;
        // Baselines sit a bit below the middle of each row.
        let mut baseline = 0.5 * self.font + 0.5 * self.line_h() + 0.35 * self.font;
        for row in &legend.rows {
            match row {
                Row::Title(t) => {
                    let _ = writeln!(
                        out,
                        "<text x=\"{}\" y=\"{}\" font-size=\"{}\" font-weight=\"bold\">{}</text>",
                        self.num(left),
                        self.num(baseline),
                        self.num(self.title_size()),
                        escape(t)
                    );
                }
                Row::Entry(swatch, line) => {
                    if let Some(swatch) = swatch {
                        out.push_str(&self.swatch_svg(swatch, left, baseline - 0.35 * self.font));
                    }
                    let _ = writeln!(
                        out,
                        "<text x=\"{}\" y=\"{}\">{}</text>",
                        self.num(text_x),
                        self.num(baseline),
                        escape(line)
                    );
                }
                Row::Note(n) => {
                    let _ = writeln!(
                        out,
                        "<text class=\"note\" x=\"{}\" y=\"{}\" fill=\"#333333\">{}</text>",
                        self.num(left),
                        self.num(baseline),
                        escape(n)
                    );
                }
            }
            baseline += self.line_h();
        }
        out.push_str("</g>\n");
        out
    }

    fn swatch_svg(&self, swatch: &Swatch, x0: f64, mid: f64) -> String {
        let x1 = x0 + self.swatch_w();
        match swatch {
            Swatch::Line(style) => format!(
                "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" {}/>",
                self.num(x0),
                self.num(mid),
                self.num(x1),
                self.num(mid),
                self.style_attrs(style)
            ),
            Swatch::Dot(style) => format!(
                "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\" fill-opacity=\"{}\"/>",
                self.num(0.5 * (x0 + x1)),
                self.num(mid),
                self.num(self.dot_radius(style).max(0.2 * self.font)),
                escape(style.stroke),
                fmt_num(style.opacity, 3)
            ),
            Swatch::Ring(style) => format!(
                "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"none\" {}/>",
                self.num(0.5 * (x0 + x1)),
                self.num(mid),
                self.num(0.4 * self.font),
                self.style_attrs(style)
            ),
            Swatch::Area(style) => format!(
                "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" rx=\"{}\" {} {}/>",
                self.num(x0),
                self.num(mid - 0.4 * self.font),
                self.num(self.swatch_w()),
                self.num(0.8 * self.font),
                self.num(0.2 * self.font),
                self.fill_attrs(style),
                self.style_attrs(style)
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::wrap;

    #[test]
    fn wrapping_breaks_at_spaces_and_cuts_long_words() {
        assert_eq!(wrap("a bb ccc", 4), vec!["a bb", "ccc"]);
        assert_eq!(wrap("abcdefghij k", 4), vec!["abcd", "efgh", "ij k"]);
        assert_eq!(wrap("", 5), vec![""]);
        assert_eq!(wrap("  spaced   out  ", 20), vec!["spaced out"]);
        assert_eq!(wrap("naïve café", 5), vec!["naïve", "café"]);
        for line in wrap(&"word ".repeat(500), 17) {
            assert!(line.chars().count() <= 17);
        }
    }
}
