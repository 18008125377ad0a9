//! The frame around the map: axes in metres with ticks at round numbers
//! (1, 2 or 5 times a power of ten) on the left and bottom edges, and a
//! scale bar of a round length.

use super::{fmt_num, Svg};
use std::fmt::Write as _;

/// About this many ticks along the map's longer side.
const TARGET_TICKS: f64 = 6.0;

/// The smallest round step (1, 2 or 5 times a power of ten) at least `raw`.
pub(super) fn round_step_up(raw: f64) -> f64 {
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0].into_iter().map(|m| m * p).find(|s| *s >= raw * (1.0 - 1e-12)).unwrap_or(10.0 * p)
}

/// The largest round length (1, 2 or 5 times a power of ten) at most `raw`.
pub(super) fn round_length_down(raw: f64) -> f64 {
    let p = 10f64.powf(raw.log10().floor());
    [5.0, 2.0, 1.0].into_iter().map(|m| m * p).find(|s| *s <= raw * (1.0 + 1e-12)).unwrap_or(p)
}

/// The multiples of `step` in `[min, max]`.
pub(super) fn ticks(min: f64, max: f64, step: f64) -> Vec<f64> {
    let first = (min / step - 1e-9).ceil() as i64;
    let last = (max / step + 1e-9).floor() as i64;
    // A round step over a finite map gives a handful of ticks; the cap only
    // guards against a degenerate map.
    (first..=last).take(1000).map(|i| i as f64 * step).collect()
}

/// A tick value with as many decimals as the step needs.
pub(super) fn tick_label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    fmt_num(v, decimals)
}

impl Svg {
    /// The step between ticks, metres.
    pub(super) fn tick_step(&self) -> f64 {
        round_step_up(self.bounds.width().max(self.bounds.height()) / TARGET_TICKS)
    }

    fn tick_len(&self) -> f64 {
        0.4 * self.font
    }

    fn tick_font(&self) -> f64 {
        0.75 * self.font
    }

    /// The room the axes need left of and below the map, metres.
    pub(super) fn axes_margins(&self) -> (f64, f64) {
        let step = self.tick_step();
        let b = &self.bounds;
        let widest = ticks(b.min.y, b.max.y, step)
            .iter()
            .map(|v| tick_label(*v, step).chars().count())
            .max()
            .unwrap_or(1) as f64;
        let caption = 1.3 * self.font;
        let left = self.tick_len() + 0.3 * self.font + widest * 0.6 * self.tick_font() + caption;
        let bottom = self.tick_len() + 1.2 * self.tick_font() + caption;
        (left, bottom)
    }

    /// Ticks, tick labels and the axis captions, around the map rectangle
    /// `[0, w] x [0, h]` in user units.
    pub(super) fn axes_svg(&self) -> String {
        let (w, h) = (self.bounds.width(), self.bounds.height());
        let step = self.tick_step();
        let (len, size) = (self.tick_len(), self.tick_font());
        let (left, bottom) = self.axes_margins();
        let stroke = format!("stroke=\"#333333\" stroke-width=\"{}\"", self.num(0.6 * self.unit));
        let mut out = format!("<g class=\"axes\" font-size=\"{}\" fill=\"#333333\">\n", self.num(size));
        let b = &self.bounds;
        for x in ticks(b.min.x, b.max.x, step) {
            let sx = x - b.min.x;
            let _ = writeln!(
                out,
                "<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" {stroke}/>\
                 <text x=\"{0}\" y=\"{3}\" text-anchor=\"middle\">{4}</text>",
                self.num(sx),
                self.num(h),
                self.num(h + len),
                self.num(h + len + 1.0 * size),
                tick_label(x, step)
            );
        }
        for y in ticks(b.min.y, b.max.y, step) {
            let sy = b.max.y - y;
            let _ = writeln!(
                out,
                "<line x1=\"0\" y1=\"{0}\" x2=\"{1}\" y2=\"{0}\" {stroke}/>\
                 <text x=\"{2}\" y=\"{3}\" text-anchor=\"end\">{4}</text>",
                self.num(sy),
                self.num(-len),
                self.num(-len - 0.3 * self.font),
                self.num(sy + 0.35 * size),
                tick_label(y, step)
            );
        }
        let _ = writeln!(
            out,
            "<text class=\"caption\" x=\"{}\" y=\"{}\" text-anchor=\"middle\">x (m)</text>",
            self.num(0.5 * w),
            self.num(h + bottom - 0.3 * self.font)
        );
        let (cx, cy) = (-left + 0.9 * self.font, 0.5 * h);
        let _ = writeln!(
            out,
            "<text class=\"caption\" x=\"{0}\" y=\"{1}\" text-anchor=\"middle\" transform=\"rotate(-90 {0} {1})\">y (m)</text>",
            self.num(cx),
            self.num(cy)
        );
        out.push_str("</g>\n");
        out
    }

    /// The length the scale bar shows, metres: a round number near a fifth
    /// of the map's width.
    pub(super) fn scale_length_m(&self) -> f64 {
        round_length_down(0.25 * self.bounds.width())
    }

    /// The height of the scale bar with its label, metres.
    pub(super) fn scale_bar_height(&self) -> f64 {
        2.2 * self.font
    }

    /// A scale bar whose top-left corner is `(x0, y0)`: a black and white
    /// bar in two halves, labelled with its length.
    pub(super) fn scale_bar_svg(&self, x0: f64, y0: f64) -> String {
        let len = self.scale_length_m();
        let bar_h = 0.35 * self.font;
        let label_y = y0 + 0.9 * self.font;
        let bar_y = label_y + 0.4 * self.font;
        let edge = format!("stroke=\"#000000\" stroke-width=\"{}\"", self.num(0.5 * self.unit));
        format!(
            "<g class=\"scale-bar\"><title>scale bar: {len_m} m</title>\
             <text x=\"{xm}\" y=\"{ly}\" text-anchor=\"middle\" font-size=\"{fs}\">{len_m} m</text>\
             <rect x=\"{x0}\" y=\"{by}\" width=\"{half}\" height=\"{bh}\" fill=\"#000000\" {edge}/>\
             <rect x=\"{xm}\" y=\"{by}\" width=\"{half}\" height=\"{bh}\" fill=\"#ffffff\" {edge}/></g>\n",
            len_m = fmt_num(len, 6),
            xm = self.num(x0 + 0.5 * len),
            x0 = self.num(x0),
            ly = self.num(label_y),
            fs = self.num(0.85 * self.font),
            by = self.num(bar_y),
            half = self.num(0.5 * len),
            bh = self.num(bar_h),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_lengths_are_round() {
        assert_eq!(round_step_up(83.3), 100.0);
        assert_eq!(round_step_up(16.0), 20.0);
        assert_eq!(round_step_up(2.0), 2.0);
        assert_eq!(round_step_up(0.03), 0.05);
        assert_eq!(round_step_up(1700.0), 2000.0);
        assert_eq!(round_length_down(125.0), 100.0);
        assert_eq!(round_length_down(499.0), 200.0);
        assert_eq!(round_length_down(5000.0), 5000.0);
        assert_eq!(round_length_down(0.07), 0.05);
    }

    #[test]
    fn ticks_are_the_multiples_inside() {
        assert_eq!(ticks(0.0, 500.0, 100.0), vec![0.0, 100.0, 200.0, 300.0, 400.0, 500.0]);
        assert_eq!(ticks(-130.0, 90.0, 50.0), vec![-100.0, -50.0, 0.0, 50.0]);
        assert_eq!(ticks(1.0, 1.5, 2.0), Vec::<f64>::new());
        assert_eq!(tick_label(0.15, 0.05), "0.15");
        assert_eq!(tick_label(2000.0, 500.0), "2000");
        assert_eq!(tick_label(-0.0, 1.0), "0");
    }
}
