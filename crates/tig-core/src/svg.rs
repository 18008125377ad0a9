//! SVG pictures of maps, paths and the planner's state, drawn to be read at
//! a glance like the paper's figures (Figs. 11-14: paths of several planners
//! on one map; Figs. 19-21: initial and corrected paths, the sensor range and
//! pop-up obstacles).
//!
//! [`Svg`] is a builder: draw the map with [`Svg::obstacles`], add paths,
//! dots, circles, start/goal markers and legend lines, then
//! [`Svg::finish`] returns a standalone SVG document as a string (writing
//! it anywhere is the caller's business).
//!
//! # Conventions
//! - One SVG user unit is one metre. World `(x, y)` (y up) becomes
//!   `(x - xmin, ymax - y)` (SVG's y runs down), see [`Svg::project`]; the
//!   picture is rendered 1000 px across the map's longer side.
//! - Stroke widths, dot and marker sizes and fonts are fractions of the
//!   map's diagonal, so a 500 m map and a 10 km map look alike. A [`Style`]'s
//!   `width` multiplies the base stroke width, `diagonal / 700`.
//! - Layers do not depend on call order: obstacles at the bottom, then
//!   paths, circles and dots in the order they were added, then the start
//!   and goal markers, then the legend, which sits beside the map, not on it.
//! - Every drawn obstacle is a `<g class="obstacle">` with a `<title>`
//!   (shown as a tooltip by browsers) naming its id and size. All text is
//!   escaped for XML.

use crate::geometry::Point;
use crate::map::{Bounds, Map, Obstacle};
use std::fmt::Write as _;

/// How a line or shape is painted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Stroke colour, any SVG colour (`"#d62728"`, `"red"`).
    pub stroke: &'static str,
    /// Stroke width as a multiple of the picture's base width; 1-2 for paths.
    pub width: f64,
    pub dash: Dash,
    /// Opacity of the stroke, 0 (invisible) to 1.
    pub opacity: f64,
    /// Fill colour for closed shapes (circles, highlighted obstacles);
    /// `None` leaves them hollow. Lines ignore it.
    pub fill: Option<&'static str>,
    /// Opacity of the fill, 0 to 1.
    pub fill_opacity: f64,
}

/// Stroke pattern, scaled with the stroke width.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

impl Style {
    const fn line(stroke: &'static str, width: f64) -> Style {
        Style { stroke, width, dash: Dash::Solid, opacity: 1.0, fill: None, fill_opacity: 0.0 }
    }

    /// The planner's raw waypoint path (red).
    pub const RAW_PATH: Style = Style::line("#d62728", 1.6);
    /// The smoothed path (blue).
    pub const SMOOTHED: Style = Style::line("#1f77b4", 2.0);
    /// A flown or sampled trajectory (green).
    pub const TRAJECTORY: Style = Style::line("#2ca02c", 2.0);
    /// The initial path before replanning (grey, dashed).
    pub const INITIAL: Style = Style { dash: Dash::Dashed, ..Style::line("#616161", 1.6) };
    /// The path after replanning around new obstacles (purple).
    pub const CORRECTED: Style = Style::line("#9467bd", 2.0);
    /// A sensor range circle (teal, dotted, lightly filled).
    pub const SENSOR: Style = Style {
        dash: Dash::Dotted,
        fill: Some("#17becf"),
        fill_opacity: 0.08,
        ..Style::line("#0f8f9c", 1.2)
    };
    /// Pop-up obstacles that appear during a flight (orange).
    pub const POPUP: Style =
        Style { fill: Some("#ff7f0e"), fill_opacity: 0.55, ..Style::line("#d35400", 1.0) };

    /// Colour-blind-safe colours (Okabe and Ito) to tell several planners'
    /// paths apart on one map, repeating after eight. Meant to be used among
    /// themselves: some are close to the presets' colours.
    pub fn series(i: usize) -> Style {
        const PALETTE: [&str; 8] =
            ["#d55e00", "#0072b2", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#000000", "#f0e442"];
        Style::line(PALETTE[i % PALETTE.len()], 1.8)
    }

    pub fn with_width(self, width: f64) -> Style {
        Style { width, ..self }
    }

    pub fn with_dash(self, dash: Dash) -> Style {
        Style { dash, ..self }
    }

    pub fn with_opacity(self, opacity: f64) -> Style {
        Style { opacity, ..self }
    }
}

/// What a legend entry shows next to its label.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Swatch {
    Line(Style),
    Dot(Style),
    Area(Style),
}

// The map's own colours: obstacles must read as the background of the
// picture, not compete with the paths.
const OBSTACLE_FILL: &str = "#b0b0b0";
const OBSTACLE_EDGE: &str = "#6e6e6e";
const INFLATED_EDGE: &str = "#6e6e6e";
const VIRTUAL_EDGE: &str = "#858585";
const START_COLOUR: &str = "#1b7f3b";
const GOAL_COLOUR: &str = "#b71c1c";

/// Rendered width of the map's longer side, pixels.
const MAP_PX: f64 = 1000.0;

/// A picture under construction; see the module docs.
#[derive(Debug, Clone)]
pub struct Svg {
    bounds: Bounds,
    /// Base stroke width, metres.
    unit: f64,
    /// Font size, metres.
    font: f64,
    /// Decimals written for coordinates: about 1e-4 of the diagonal.
    decimals: usize,
    title: Option<String>,
    obstacles: String,
    overlays: String,
    markers: String,
    legend: Vec<(String, Swatch)>,
    notes: Vec<String>,
}

impl Svg {
    /// An empty picture of the area `bounds`.
    pub fn new(bounds: Bounds) -> Svg {
        let diagonal = bounds.diagonal();
        let decimals = (4.0 - diagonal.log10().floor()).clamp(0.0, 9.0) as usize;
        Svg {
            bounds,
            unit: diagonal / 700.0,
            font: diagonal / 55.0,
            decimals,
            title: None,
            obstacles: String::new(),
            overlays: String::new(),
            markers: String::new(),
            legend: Vec::new(),
            notes: Vec::new(),
        }
    }

    /// Where a world point lands in SVG user units (y flipped: the top edge
    /// of the bounds is `y = 0`).
    pub fn project(&self, p: Point) -> (f64, f64) {
        (p.x - self.bounds.min.x, self.bounds.max.y - p.y)
    }

    /// The base stroke width, metres: `diagonal / 700`.
    pub fn base_width_m(&self) -> f64 {
        self.unit
    }

    /// A heading for the legend, also the document's `<title>`.
    pub fn title(&mut self, text: &str) {
        self.title = Some(text.to_string());
    }

    /// Every obstacle of the map: the real ellipse filled grey, the ellipse
    /// inflated by the safety margin (Eq. 1) dashed and, when
    /// `virtual_margin_m` is given, the virtual ellipse (Eq. 2, inflated by
    /// the margin plus that distance) dotted. Each obstacle is one group
    /// titled with its id and size.
    pub fn obstacles(&mut self, map: &Map, virtual_margin_m: Option<f64>) {
        let r = map.safety_margin;
        let edge =
            |colour, width, dash| format!("fill=\"none\" {}", self.stroke_attrs(colour, width, dash, 0.9));
        let real =
            format!("fill=\"{OBSTACLE_FILL}\" {}", self.stroke_attrs(OBSTACLE_EDGE, 0.5, Dash::Solid, 1.0));
        let mut outlines = Vec::new();
        if r > 0.0 {
            outlines.push((r, edge(INFLATED_EDGE, 0.6, Dash::Dashed)));
        }
        if let Some(d) = virtual_margin_m {
            outlines.push((r + d, edge(VIRTUAL_EDGE, 0.9, Dash::Dotted)));
        }
        let mut out = std::mem::take(&mut self.obstacles);
        for o in &map.obstacles {
            let title =
                format!("obstacle {}: a = {:.1} m, b = {:.1} m, theta = {:.3} rad", o.id, o.a, o.b, o.theta);
            let _ = write!(out, "<g class=\"obstacle\"><title>{}</title>", escape(&title));
            self.ellipse(&mut out, o, 0.0, &real);
            for (grow_m, attrs) in &outlines {
                self.ellipse(&mut out, o, *grow_m, attrs);
            }
            out.push_str("</g>\n");
        }
        self.obstacles = out;
        let obstacle =
            Style { fill: Some(OBSTACLE_FILL), fill_opacity: 1.0, ..Style::line(OBSTACLE_EDGE, 0.5) };
        self.add_legend("obstacle", Swatch::Area(obstacle));
        if r > 0.0 {
            let label = format!("safety margin {} m", fmt_num(r, 2));
            self.add_legend(
                &label,
                Swatch::Line(Style { dash: Dash::Dashed, ..Style::line(INFLATED_EDGE, 0.6) }),
            );
        }
        if let Some(d) = virtual_margin_m {
            let label = format!("virtual ellipse (+{} m)", fmt_num(d, 2));
            self.add_legend(
                &label,
                Swatch::Line(Style { dash: Dash::Dotted, ..Style::line(VIRTUAL_EDGE, 0.9) }),
            );
        }
    }

    /// Obstacles drawn on top of the map in `style` (its fill, or else its
    /// stroke colour at the fill opacity, for the real ellipse; its stroke
    /// for the real and, dashed, the inflated one), e.g.
    /// pop-up obstacles with [`Style::POPUP`]. Each is a group titled
    /// `"{label} {id}"`; `label` is also the legend entry.
    pub fn highlight_obstacles(&mut self, obstacles: &[Obstacle], margin_m: f64, style: Style, label: &str) {
        let mut out = std::mem::take(&mut self.overlays);
        let fill = style.fill.unwrap_or(style.stroke);
        for o in obstacles {
            let title = format!("{label} {}: a = {:.1} m, b = {:.1} m", o.id, o.a, o.b);
            let _ = write!(out, "<g class=\"obstacle highlight\"><title>{}</title>", escape(&title));
            let real = format!(
                "fill=\"{}\" fill-opacity=\"{}\" {}",
                escape(fill),
                fmt_num(style.fill_opacity, 3),
                self.stroke_attrs(style.stroke, style.width, style.dash, style.opacity)
            );
            self.ellipse(&mut out, o, 0.0, &real);
            if margin_m > 0.0 {
                let inflated = format!(
                    "fill=\"none\" {}",
                    self.stroke_attrs(style.stroke, 0.8 * style.width, Dash::Dashed, style.opacity)
                );
                self.ellipse(&mut out, o, margin_m, &inflated);
            }
            out.push_str("</g>\n");
        }
        self.overlays = out;
        self.add_legend(label, Swatch::Area(Style { fill: Some(fill), ..style }));
    }

    /// A path through `pts`. Non-finite points are dropped (they cannot be
    /// drawn); fewer than two points draw nothing. `label` names the legend
    /// entry (one per label; empty means none).
    pub fn polyline(&mut self, pts: &[Point], style: Style, label: &str) {
        let coords = self.points_attr(pts);
        if coords.1 >= 2 {
            let _ = writeln!(
                self.overlays,
                "<polyline points=\"{}\" fill=\"none\" stroke-linejoin=\"round\" stroke-linecap=\"round\" {}/>",
                coords.0,
                self.style_attrs(&style)
            );
        }
        self.add_legend(label, Swatch::Line(style));
    }

    /// Small dots at `pts` (waypoints) in the style's stroke colour, sized
    /// with its width.
    pub fn waypoints(&mut self, pts: &[Point], style: Style, label: &str) {
        let r = self.dot_radius(&style);
        let mut out = std::mem::take(&mut self.overlays);
        let _ = write!(
            out,
            "<g class=\"waypoints\" fill=\"{}\" fill-opacity=\"{}\">",
            escape(style.stroke),
            fmt_num(style.opacity, 3)
        );
        for p in pts.iter().filter(|p| p.x.is_finite() && p.y.is_finite()) {
            let (x, y) = self.project(*p);
            let _ =
                write!(out, "<circle cx=\"{}\" cy=\"{}\" r=\"{}\"/>", self.num(x), self.num(y), self.num(r));
        }
        out.push_str("</g>\n");
        self.overlays = out;
        self.add_legend(label, Swatch::Dot(style));
    }

    /// A circle of radius `r_m` around `center`, e.g. the sensor range with
    /// [`Style::SENSOR`].
    pub fn circle(&mut self, center: Point, r_m: f64, style: Style, label: &str) {
        if center.x.is_finite() && center.y.is_finite() && r_m.is_finite() && r_m > 0.0 {
            let (x, y) = self.project(center);
            let _ = writeln!(
                self.overlays,
                "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" {} {}/>",
                self.num(x),
                self.num(y),
                self.num(r_m),
                self.fill_attrs(&style),
                self.style_attrs(&style)
            );
        }
        self.add_legend(label, Swatch::Area(style));
    }

    /// The start `S` and goal `T` markers with their letters.
    pub fn endpoints(&mut self, start: Point, goal: Point) {
        let r = 0.45 * self.font;
        let letter_size = 1.5 * self.font;
        let (w, h) = (self.bounds.width(), self.bounds.height());
        for (p, letter, colour, name) in
            [(start, "S", START_COLOUR, "start"), (goal, "T", GOAL_COLOUR, "goal")]
        {
            if !(p.x.is_finite() && p.y.is_finite()) {
                continue;
            }
            let (x, y) = self.project(p);
            // The letter goes on the side facing the map's middle, so that
            // markers in a corner keep it inside the picture.
            let (tx, anchor) = if x > 0.5 * w { (x - 1.3 * r, "end") } else { (x + 1.3 * r, "start") };
            let ty = if y < 0.5 * h { y + r + 0.9 * letter_size } else { y - r };
            let _ = writeln!(
                self.markers,
                "<g class=\"{name}\"><title>{name} ({}, {})</title>\
                 <circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{colour}\" stroke=\"white\" stroke-width=\"{}\"/>\
                 <text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\" font-size=\"{}\" font-weight=\"bold\" \
                 fill=\"{colour}\" stroke=\"white\" stroke-width=\"{}\" paint-order=\"stroke\">{letter}</text></g>",
                fmt_num(p.x, 2),
                fmt_num(p.y, 2),
                self.num(x),
                self.num(y),
                self.num(r),
                self.num(0.8 * self.unit),
                self.num(tx),
                self.num(ty),
                self.num(letter_size),
                self.num(0.25 * self.font),
            );
        }
    }

    /// A line of text under the legend entries, e.g. a metric.
    pub fn legend_line(&mut self, text: &str) {
        self.notes.push(text.to_string());
    }

    /// The finished standalone SVG document.
    pub fn finish(self) -> String {
        let (w, h) = (self.bounds.width(), self.bounds.height());
        let pad = 2.0 * self.font;
        let line_h = 1.5 * self.font;
        let swatch_w = 2.4 * self.font;
        // Text widths are estimated (no font metrics here): 0.6 em per
        // character is generous for sans-serif, so text stays in the box.
        let char_w = 0.6 * self.font;
        let text_w = |s: &str, size: f64| s.chars().count() as f64 * char_w * size / self.font;
        let title_size = 1.15 * self.font;
        let mut widest: f64 = 0.0;
        if let Some(t) = &self.title {
            widest = widest.max(text_w(t, title_size));
        }
        for (label, _) in &self.legend {
            widest = widest.max(swatch_w + 0.6 * self.font + text_w(label, self.font));
        }
        for note in &self.notes {
            widest = widest.max(text_w(note, self.font));
        }
        let rows = self.title.is_some() as usize + self.legend.len() + self.notes.len();
        let has_legend = rows > 0;
        let box_w = if has_legend { widest + 2.0 * self.font } else { 0.0 };
        let box_h = rows as f64 * line_h + 1.2 * self.font;
        let legend_x = w + pad;
        let canvas_w = if has_legend { w + 2.0 * pad + box_w } else { w + pad };
        let canvas_h = h.max(box_h) + pad;
        let (vx, vy) = (-pad / 2.0, -pad / 2.0);
        let px_per_m = MAP_PX / w.max(h);
        let mut out = String::new();
        let _ = writeln!(
            out,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"{} {} {} {}\" width=\"{}\" height=\"{}\" \
             font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\">",
            self.num(vx),
            self.num(vy),
            self.num(canvas_w),
            self.num(canvas_h),
            fmt_num(canvas_w * px_per_m, 0),
            fmt_num(canvas_h * px_per_m, 0),
        );
        if let Some(t) = &self.title {
            let _ = writeln!(out, "<title>{}</title>", escape(t));
        }
        let _ = writeln!(
            out,
            "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"white\"/>",
            self.num(vx),
            self.num(vy),
            self.num(canvas_w),
            self.num(canvas_h)
        );
        let _ = writeln!(
            out,
            "<rect class=\"bounds\" x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"#fbfbf8\" stroke=\"#333333\" stroke-width=\"{}\"/>",
            self.num(w),
            self.num(h),
            self.num(self.unit)
        );
        // Obstacles may stick out of the bounds; the picture shows the map.
        let _ = writeln!(
            out,
            "<clipPath id=\"map-area\"><rect x=\"0\" y=\"0\" width=\"{}\" height=\"{}\"/></clipPath>",
            self.num(w),
            self.num(h)
        );
        let _ = write!(out, "<g class=\"obstacles\" clip-path=\"url(#map-area)\">\n{}</g>\n", self.obstacles);
        let _ = write!(out, "<g class=\"overlays\">\n{}</g>\n", self.overlays);
        let _ = write!(out, "<g class=\"markers\">\n{}</g>\n", self.markers);
        if has_legend {
            out.push_str(&self.legend_svg(legend_x, box_w, box_h, line_h, swatch_w, title_size));
        }
        out.push_str("</svg>\n");
        out
    }

    fn legend_svg(
        &self,
        x0: f64,
        box_w: f64,
        box_h: f64,
        line_h: f64,
        swatch_w: f64,
        title_size: f64,
    ) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "<g class=\"legend\" font-size=\"{}\"><rect x=\"{}\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"white\" \
             stroke=\"#999999\" stroke-width=\"{}\" rx=\"{}\"/>",
            self.num(self.font),
            self.num(x0),
            self.num(box_w),
            self.num(box_h),
            self.num(0.5 * self.unit),
            self.num(0.3 * self.font)
        );
        let left = x0 + self.font;
        // Baselines sit a bit below the middle of each row.
        let mut baseline = 0.6 * self.font + 0.5 * line_h + 0.35 * self.font;
        if let Some(t) = &self.title {
            let _ = writeln!(
                out,
                "<text x=\"{}\" y=\"{}\" font-size=\"{}\" font-weight=\"bold\">{}</text>",
                self.num(left),
                self.num(baseline),
                self.num(title_size),
                escape(t)
            );
            baseline += line_h;
        }
        for (label, swatch) in &self.legend {
            let mid = baseline - 0.35 * self.font;
            let (sx0, sx1) = (left, left + swatch_w);
            match swatch {
                Swatch::Line(style) => {
                    let _ = write!(
                        out,
                        "<line x1=\"{}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" {}/>",
                        self.num(sx0),
                        self.num(mid),
                        self.num(sx1),
                        self.num(mid),
                        self.style_attrs(style)
                    );
                }
                Swatch::Dot(style) => {
                    let _ = write!(
                        out,
                        "<circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{}\" fill-opacity=\"{}\"/>",
                        self.num(0.5 * (sx0 + sx1)),
                        self.num(mid),
                        self.num(self.dot_radius(style).max(0.2 * self.font)),
                        escape(style.stroke),
                        fmt_num(style.opacity, 3)
                    );
                }
                Swatch::Area(style) => {
                    let _ = write!(
                        out,
                        "<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" rx=\"{}\" {} {}/>",
                        self.num(sx0),
                        self.num(mid - 0.4 * self.font),
                        self.num(swatch_w),
                        self.num(0.8 * self.font),
                        self.num(0.2 * self.font),
                        self.fill_attrs(style),
                        self.style_attrs(style)
                    );
                }
            }
            let _ = writeln!(
                out,
                "<text x=\"{}\" y=\"{}\">{}</text>",
                self.num(sx1 + 0.6 * self.font),
                self.num(baseline),
                escape(label)
            );
            baseline += line_h;
        }
        for note in &self.notes {
            let _ = writeln!(
                out,
                "<text class=\"note\" x=\"{}\" y=\"{}\" fill=\"#333333\">{}</text>",
                self.num(left),
                self.num(baseline),
                escape(note)
            );
            baseline += line_h;
        }
        out.push_str("</g>\n");
        out
    }

    fn add_legend(&mut self, label: &str, swatch: Swatch) {
        if !label.is_empty() && !self.legend.iter().any(|(l, _)| l == label) {
            self.legend.push((label.to_string(), swatch));
        }
    }

    /// `<ellipse>` of the obstacle with both semi-axes grown by `grow_m`.
    fn ellipse(&self, out: &mut String, o: &Obstacle, grow_m: f64, attrs: &str) {
        let (cx, cy) = self.project(Point::new(o.x, o.y));
        // Counter-clockwise in the world is clockwise on the flipped canvas.
        let _ = write!(
            out,
            "<ellipse cx=\"{}\" cy=\"{}\" rx=\"{}\" ry=\"{}\" transform=\"rotate({} {} {})\" {attrs}/>",
            self.num(cx),
            self.num(cy),
            self.num(o.a + grow_m),
            self.num(o.b + grow_m),
            fmt_num(-o.theta.to_degrees(), 4),
            self.num(cx),
            self.num(cy),
        );
    }

    /// The `points` attribute value and how many points it holds.
    fn points_attr(&self, pts: &[Point]) -> (String, usize) {
        let mut s = String::new();
        let mut n = 0;
        for p in pts.iter().filter(|p| p.x.is_finite() && p.y.is_finite()) {
            let (x, y) = self.project(*p);
            if n > 0 {
                s.push(' ');
            }
            let _ = write!(s, "{},{}", self.num(x), self.num(y));
            n += 1;
        }
        (s, n)
    }

    fn dot_radius(&self, style: &Style) -> f64 {
        1.6 * self.unit * style.width.max(0.5)
    }

    fn stroke_attrs(&self, colour: &str, width: f64, dash: Dash, opacity: f64) -> String {
        let w = width * self.unit;
        let mut s = format!("stroke=\"{}\" stroke-width=\"{}\"", escape(colour), self.num(w));
        match dash {
            Dash::Solid => {}
            Dash::Dashed => {
                let _ = write!(s, " stroke-dasharray=\"{} {}\"", self.num(4.0 * w), self.num(3.0 * w));
            }
            Dash::Dotted => {
                let _ = write!(
                    s,
                    " stroke-dasharray=\"{} {}\" stroke-linecap=\"round\"",
                    self.num(0.1 * w),
                    self.num(2.2 * w)
                );
            }
        }
        if opacity < 1.0 {
            let _ = write!(s, " stroke-opacity=\"{}\"", fmt_num(opacity.max(0.0), 3));
        }
        s
    }

    fn style_attrs(&self, style: &Style) -> String {
        self.stroke_attrs(style.stroke, style.width, style.dash, style.opacity)
    }

    fn fill_attrs(&self, style: &Style) -> String {
        match style.fill {
            Some(fill) => {
                format!("fill=\"{}\" fill-opacity=\"{}\"", escape(fill), fmt_num(style.fill_opacity, 3))
            }
            None => "fill=\"none\"".to_string(),
        }
    }

    fn num(&self, v: f64) -> String {
        fmt_num(v, self.decimals)
    }
}

/// `v` with at most `decimals` decimals, trailing zeros dropped, never `-0`.
fn fmt_num(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    let s = if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s };
    if s == "-0" {
        "0".to_string()
    } else {
        s
    }
}

/// Text escaped for XML content and attribute values.
fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Clearance, ObstacleId};

    /// A minimal well-formedness check: tags nest and close, attribute
    /// quotes pair up, and text holds no raw `<`, `>` or stray `&`. Returns
    /// the element names in document order.
    fn check_xml(doc: &str) -> Result<Vec<String>, String> {
        let mut stack: Vec<String> = Vec::new();
        let mut names = Vec::new();
        let mut rest = doc;
        let check_text = |text: &str| -> Result<(), String> {
            if text.contains('>') {
                return Err(format!("raw '>' in text {text:?}"));
            }
            let mut parts = text.split('&');
            parts.next();
            for part in parts {
                if !["amp;", "lt;", "gt;", "quot;", "apos;"].iter().any(|e| part.starts_with(e)) {
                    return Err(format!("stray '&' in text {text:?}"));
                }
            }
            Ok(())
        };
        while let Some(open) = rest.find('<') {
            check_text(&rest[..open])?;
            let close = rest[open..].find('>').ok_or("unclosed tag")? + open;
            let tag = &rest[open + 1..close];
            rest = &rest[close + 1..];
            if tag.contains('<') {
                return Err(format!("'<' inside tag {tag:?}"));
            }
            if !tag.matches('"').count().is_multiple_of(2) {
                return Err(format!("unbalanced quotes in {tag:?}"));
            }
            if let Some(name) = tag.strip_prefix('/') {
                match stack.pop() {
                    Some(open) if open == name => {}
                    other => return Err(format!("</{name}> closes {other:?}")),
                }
            } else {
                let name =
                    tag.split_whitespace().next().ok_or("empty tag")?.trim_end_matches('/').to_string();
                names.push(name.clone());
                if !tag.ends_with('/') {
                    stack.push(name);
                }
            }
            for value in tag.split('"').skip(1).step_by(2) {
                check_text(value)?;
            }
        }
        check_text(rest)?;
        if let Some(open) = stack.pop() {
            return Err(format!("<{open}> never closed"));
        }
        Ok(names)
    }

    fn map(obstacles: Vec<Obstacle>) -> Map {
        Map {
            name: "t".into(),
            bounds: Bounds::from([0.0, 0.0, 200.0, 100.0]),
            safety_margin: 3.0,
            clearance: Clearance::Eq1,
            obstacles,
        }
    }

    fn obstacle(id: ObstacleId, x: f64, y: f64) -> Obstacle {
        Obstacle { id, x, y, a: 12.0, b: 5.0, theta: 0.4 }
    }

    fn full_picture() -> String {
        let m = map(vec![
            obstacle(ObstacleId::Int(0), 50.0, 50.0),
            obstacle(ObstacleId::Str("tower <7> & co".into()), 120.0, 40.0),
            obstacle(ObstacleId::Int(2), 160.0, 70.0),
        ]);
        let mut svg = Svg::new(m.bounds);
        svg.title("S-TIG on \"t\"");
        svg.obstacles(&m, Some(4.0));
        svg.highlight_obstacles(&[obstacle(ObstacleId::Int(9), 90.0, 80.0)], 3.0, Style::POPUP, "pop-up");
        let path = [Point::new(5.0, 5.0), Point::new(90.0, 30.0), Point::new(195.0, 95.0)];
        svg.polyline(&path, Style::RAW_PATH, "A* & <PRM>");
        svg.waypoints(&path, Style::RAW_PATH, "");
        svg.circle(Point::new(90.0, 30.0), 25.0, Style::SENSOR, "sensor range");
        svg.endpoints(path[0], path[2]);
        svg.legend_line("length 213.4 m, turning 0.81 rad");
        svg.finish()
    }

    #[test]
    fn the_xml_check_catches_what_it_is_for() {
        assert_eq!(check_xml("<a><b/>x &amp; y</a>"), Ok(vec!["a".to_string(), "b".to_string()]));
        assert!(check_xml("<a><b></a>").is_err());
        assert!(check_xml("<a>").is_err());
        assert!(check_xml("<a>x & y</a>").is_err());
        assert!(check_xml("<a t=\"1>x</a>").is_err());
        assert!(check_xml("<a>1 < 2</a>").is_err());
    }

    #[test]
    fn a_full_picture_is_well_formed_standalone_svg() {
        let doc = full_picture();
        let names = check_xml(&doc).unwrap_or_else(|e| panic!("{e}\n{doc}"));
        assert_eq!(names[0], "svg");
        assert!(doc.starts_with("<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox="));
        for element in ["polyline", "ellipse", "circle", "text", "title", "clipPath"] {
            assert!(names.iter().any(|n| n == element), "no <{element}>");
        }
        assert!(!doc.contains("NaN") && !doc.contains("inf"));
    }

    #[test]
    fn each_obstacle_is_one_titled_group() {
        let doc = full_picture();
        assert_eq!(doc.matches("<g class=\"obstacle\">").count(), 3);
        assert_eq!(doc.matches("<g class=\"obstacle highlight\">").count(), 1);
        // Real, inflated and virtual ellipse per map obstacle; real and
        // inflated per highlighted one.
        assert_eq!(doc.matches("<ellipse").count(), 3 * 3 + 2);
        assert!(doc.contains("<title>obstacle 0: a = 12.0 m, b = 5.0 m, theta = 0.400 rad</title>"));
        assert!(doc.contains("<title>pop-up 9: a = 12.0 m"));
    }

    #[test]
    fn text_is_escaped() {
        let doc = full_picture();
        assert!(doc.contains(">A* &amp; &lt;PRM&gt;</text>"));
        assert!(doc.contains("<title>obstacle &quot;tower &lt;7&gt; &amp; co&quot;: a = 12.0 m"));
        assert!(doc.contains("<title>S-TIG on &quot;t&quot;</title>"));
        assert!(!doc.contains("<PRM>") && !doc.contains("<7>"));
        assert_eq!(escape("a<b>&\"'"), "a&lt;b&gt;&amp;&quot;&apos;");
    }

    #[test]
    fn y_is_flipped_and_x_shifted() {
        let svg = Svg::new(Bounds::from([100.0, -50.0, 300.0, 50.0]));
        assert_eq!(svg.project(Point::new(100.0, 50.0)), (0.0, 0.0), "top-left corner");
        assert_eq!(svg.project(Point::new(300.0, -50.0)), (200.0, 100.0), "bottom-right corner");
        let mut svg = svg;
        svg.polyline(&[Point::new(150.0, 50.0), Point::new(150.0, -50.0)], Style::SMOOTHED, "");
        let doc = svg.finish();
        assert!(doc.contains("points=\"50,0 50,100\""), "{doc}");
        // A world rotation counter-clockwise is clockwise on screen.
        let m = Map {
            name: String::new(),
            bounds: Bounds::from([0.0, 0.0, 100.0, 100.0]),
            safety_margin: 0.0,
            clearance: Clearance::Eq1,
            obstacles: vec![Obstacle {
                id: ObstacleId::Int(1),
                x: 10.0,
                y: 20.0,
                a: 5.0,
                b: 2.0,
                theta: 0.5,
            }],
        };
        let mut svg = Svg::new(m.bounds);
        svg.obstacles(&m, None);
        let doc = svg.finish();
        assert!(
            doc.contains("cx=\"10\" cy=\"80\" rx=\"5\" ry=\"2\" transform=\"rotate(-28.6479 10 80)\""),
            "{doc}"
        );
    }

    #[test]
    fn legend_has_one_entry_per_label_and_the_metric_lines() {
        let mut svg = Svg::new(Bounds::from([0.0, 0.0, 100.0, 100.0]));
        for i in 0..3 {
            let pts = [Point::new(i as f64, 0.0), Point::new(50.0, 50.0)];
            svg.polyline(&pts, Style::series(0), "RRT*");
        }
        svg.polyline(&[Point::new(0.0, 0.0), Point::new(9.0, 9.0)], Style::series(1), "TG");
        svg.legend_line("3 runs");
        let doc = svg.finish();
        assert_eq!(doc.matches("<polyline").count(), 4);
        assert_eq!(doc.matches(">RRT*</text>").count(), 1);
        assert_eq!(doc.matches(">TG</text>").count(), 1);
        assert!(doc.contains(">3 runs</text>"));
        check_xml(&doc).unwrap();
    }

    #[test]
    fn sizes_follow_the_map_diagonal() {
        let small = Svg::new(Bounds::from([0.0, 0.0, 300.0, 400.0]));
        let big = Svg::new(Bounds::from([0.0, 0.0, 3000.0, 4000.0]));
        assert!((small.base_width_m() - 500.0 / 700.0).abs() < 1e-12);
        assert!((big.base_width_m() / small.base_width_m() - 10.0).abs() < 1e-12);
        let doc = Svg::new(Bounds::from([0.0, 0.0, 300.0, 400.0])).finish();
        assert!(doc.contains(&format!("stroke-width=\"{}\"", fmt_num(500.0 / 700.0, 2))), "{doc}");
    }

    #[test]
    fn degenerate_input_draws_nothing_rather_than_garbage() {
        let mut svg = Svg::new(Bounds::from([0.0, 0.0, 10.0, 10.0]));
        svg.polyline(&[Point::new(1.0, 1.0)], Style::RAW_PATH, "one point");
        svg.polyline(
            &[Point::new(f64::NAN, 1.0), Point::new(2.0, 2.0), Point::new(3.0, 3.0)],
            Style::SMOOTHED,
            "",
        );
        svg.circle(Point::new(5.0, 5.0), f64::INFINITY, Style::SENSOR, "");
        let doc = svg.finish();
        check_xml(&doc).unwrap();
        assert_eq!(doc.matches("<polyline").count(), 1);
        assert!(doc.contains("points=\"2,8 3,7\""));
        assert!(!doc.contains("NaN") && !doc.contains("inf"));
    }

    #[test]
    fn numbers_are_short_and_never_negative_zero() {
        assert_eq!(fmt_num(1.5000, 3), "1.5");
        assert_eq!(fmt_num(-0.0001, 2), "0");
        assert_eq!(fmt_num(12.0, 0), "12");
        assert_eq!(fmt_num(-1.23456, 2), "-1.23");
    }
}
