//! SVG pictures of maps, paths and the planner's state, drawn to be read at
//! a glance like the paper's figures (Figs. 11-14: paths of several planners
//! on one map; Figs. 19-21: initial and corrected paths, the sensor range and
//! pop-up obstacles).
//!
//! [`Svg`] is a builder: draw the map with [`Svg::obstacles`], add paths,
//! dots, circles, turn marks, numbered obstacles, start/goal markers and
//! legend lines, then [`Svg::finish`] returns a standalone SVG document as a
//! string (writing it anywhere is the caller's business).
//!
//! # Conventions
//! - One SVG user unit is one metre. World `(x, y)` (y up) becomes
//!   `(x - xmin, ymax - y)` (SVG's y runs down), see [`Svg::project`]; the
//!   map is rendered 1000 px across its longer side.
//! - Every picture has axes in metres with ticks at round numbers and a
//!   scale bar (`axes.rs`), and a legend column of fixed width beside the
//!   map whose text wraps (`legend.rs`): the picture's width does not depend
//!   on what the legend says, at most about 1,800 px.
//! - Stroke widths, dot and marker sizes and fonts are fractions of the
//!   map's diagonal, so a 500 m map and a 10 km map look alike. A [`Style`]'s
//!   `width` multiplies the base stroke width, `diagonal / 700`. The colours
//!   are colour-blind-safe and each planner has its own ([`Style::planner`]).
//! - Layers do not depend on call order: obstacles at the bottom, then
//!   paths, circles and dots in the order they were added, then turn marks,
//!   then the start and goal markers, then the legend.
//! - A legend entry appears only for something drawn: a path of fewer than
//!   two drawable points, an empty set of obstacles or a circle that cannot
//!   be drawn adds none.
//! - Every drawn obstacle is a `<g class="obstacle">` with a `<title>`
//!   (shown as a tooltip by browsers) naming its id and size. All text is
//!   escaped for XML.

mod axes;
mod legend;
mod style;
#[cfg(test)]
mod tests;

pub use style::{Dash, Style};

use crate::geometry::Point;
use crate::map::{Bounds, Map, Obstacle};
use std::fmt::Write as _;

/// What a legend entry shows next to its label.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Swatch {
    Line(Style),
    Dot(Style),
    Ring(Style),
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
    marks: String,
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
            marks: String::new(),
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
    /// titled with its id and size; the legend calls them "obstacle".
    pub fn obstacles(&mut self, map: &Map, virtual_margin_m: Option<f64>) {
        self.obstacles_labelled(map, virtual_margin_m, "obstacle");
    }

    /// [`Svg::obstacles`] with the legend entry `label` for the grey
    /// obstacles (e.g. "obstacle never sensed").
    pub fn obstacles_labelled(&mut self, map: &Map, virtual_margin_m: Option<f64>, label: &str) {
        if map.obstacles.is_empty() {
            return;
        }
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
            let _ = write!(
                out,
                "<g class=\"obstacle\"><title>{}</title>",
                escape(&obstacle_title("obstacle", o))
            );
            self.ellipse(&mut out, o, 0.0, &real);
            for (grow_m, attrs) in &outlines {
                self.ellipse(&mut out, o, *grow_m, attrs);
            }
            out.push_str("</g>\n");
        }
        self.obstacles = out;
        let obstacle =
            Style { fill: Some(OBSTACLE_FILL), fill_opacity: 1.0, ..Style::line(OBSTACLE_EDGE, 0.5) };
        self.add_legend(label, Swatch::Area(obstacle));
        self.margin_legend(r);
        if let Some(d) = virtual_margin_m {
            let label = format!("virtual ellipse (+{} m)", fmt_num(d, 2));
            self.add_legend(
                &label,
                Swatch::Line(Style { dash: Dash::Dotted, ..Style::line(VIRTUAL_EDGE, 0.9) }),
            );
        }
    }

    fn margin_legend(&mut self, r: f64) {
        if r > 0.0 {
            let label = format!("safety margin {} m", fmt_num(r, 2));
            self.add_legend(
                &label,
                Swatch::Line(Style { dash: Dash::Dashed, ..Style::line(INFLATED_EDGE, 0.6) }),
            );
        }
    }

    /// Obstacles drawn on top of the map in `style` (its fill, or else its
    /// stroke colour at the fill opacity, for the real ellipse; its stroke
    /// for the real and, dashed, the inflated one), e.g.
    /// pop-up obstacles with [`Style::POPUP`]. Each is a group titled
    /// `"{label} {id}"`; `label` is also the legend entry (none for an empty
    /// slice).
    pub fn highlight_obstacles(&mut self, obstacles: &[Obstacle], margin_m: f64, style: Style, label: &str) {
        if obstacles.is_empty() {
            return;
        }
        let fill = style.fill.unwrap_or(style.stroke);
        for o in obstacles {
            self.overlay_obstacle(
                o,
                margin_m,
                Style { fill: Some(fill), ..style },
                &obstacle_title(label, o),
            );
        }
        self.add_legend(label, Swatch::Area(Style { fill: Some(fill), ..style }));
    }

    /// Obstacles numbered by the step of a sequence they belong to, e.g. the
    /// sensing event that found them: `(obstacle, step)` with steps counted
    /// from 0 of `n_steps`, each filled with [`Style::sequence`] and labelled
    /// with `step + 1`. The legend shows the first and the last colour with
    /// `first_label` and `last_label`.
    pub fn numbered_obstacles(
        &mut self,
        obstacles: &[(&Obstacle, usize)],
        n_steps: usize,
        margin_m: f64,
        first_label: &str,
        last_label: &str,
    ) {
        if obstacles.is_empty() {
            return;
        }
        for (o, step) in obstacles {
            let title = format!("{} (step {})", obstacle_title("obstacle", o), step + 1);
            self.overlay_obstacle(o, margin_m, Style::sequence(*step, n_steps), &title);
        }
        let size = 0.7 * self.font;
        let mut out = std::mem::take(&mut self.marks);
        for (o, step) in obstacles {
            let (x, y) = self.project(Point::new(o.x, o.y));
            let _ = writeln!(
                out,
                "{}",
                self.halo_text(x, y + 0.35 * size, size, "middle", &(step + 1).to_string())
            );
        }
        self.marks = out;
        self.margin_legend(margin_m);
        self.add_legend(first_label, Swatch::Area(Style::sequence(0, n_steps)));
        if n_steps > 1 {
            self.add_legend(last_label, Swatch::Area(Style::sequence(n_steps - 1, n_steps)));
        }
    }

    /// Numbered dots, e.g. where each sensing event happened: `(point,
    /// step)`, coloured like [`Svg::numbered_obstacles`]. `label` names the
    /// legend entry.
    pub fn numbered_dots(&mut self, dots: &[(Point, usize)], n_steps: usize, label: &str) {
        let r = 0.32 * self.font;
        let size = 0.6 * self.font;
        let mut out = std::mem::take(&mut self.marks);
        let mut drawn = false;
        // A number that would overprint the last one shown is left out (its
        // dot stays; the tooltip names it).
        let mut last_label: Option<(f64, f64)> = None;
        for (p, step) in dots.iter().filter(|(p, _)| p.x.is_finite() && p.y.is_finite()) {
            let (x, y) = self.project(*p);
            let fill = Style::sequence(*step, n_steps).fill.unwrap_or("#000000");
            let room = last_label.is_none_or(|(lx, ly)| (x - lx).hypot(y - ly) >= 2.0 * size);
            let text = match room {
                true => {
                    last_label = Some((x, y));
                    self.halo_text(x + 1.2 * r, y - 1.0 * r, size, "start", &(step + 1).to_string())
                }
                false => String::new(),
            };
            let _ = writeln!(
                out,
                "<g class=\"dot\"><title>{}</title><circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"{fill}\" \
                 stroke=\"white\" stroke-width=\"{}\"/>{text}</g>",
                step + 1,
                self.num(x),
                self.num(y),
                self.num(r),
                self.num(0.8 * self.unit),
            );
            drawn = true;
        }
        self.marks = out;
        if drawn {
            let first = Style::sequence(0, n_steps).fill.unwrap_or("#000000");
            self.add_legend(label, Swatch::Dot(Style::line(first, 2.0)));
        }
    }

    /// A ring around `at` with `note` beside it, e.g. a turn tighter than the
    /// minimum turning radius with [`Style::TURN_MARK`]. `label` names the
    /// legend entry.
    pub fn mark(&mut self, at: Point, note: &str, style: Style, label: &str) {
        self.ring_at(at, note, true, style, label);
    }

    /// [`Svg::mark`] without the text on the map (`note` is only the
    /// tooltip), for pictures with many marks.
    pub fn ring(&mut self, at: Point, note: &str, style: Style, label: &str) {
        self.ring_at(at, note, false, style, label);
    }

    fn ring_at(&mut self, at: Point, note: &str, show_note: bool, style: Style, label: &str) {
        if !(at.x.is_finite() && at.y.is_finite()) {
            return;
        }
        let (x, y) = self.project(at);
        let r = 0.6 * self.font;
        let text = match show_note {
            true => {
                let (tx, anchor) =
                    if x > 0.5 * self.bounds.width() { (x - 1.2 * r, "end") } else { (x + 1.2 * r, "start") };
                self.halo_text(tx, y - 1.1 * r, 0.7 * self.font, anchor, note)
            }
            false => String::new(),
        };
        let _ = writeln!(
            self.marks,
            "<g class=\"mark\"><title>{}</title><circle cx=\"{}\" cy=\"{}\" r=\"{}\" fill=\"none\" {}/>{text}</g>",
            escape(note),
            self.num(x),
            self.num(y),
            self.num(r),
            self.style_attrs(&style),
        );
        self.add_legend(label, Swatch::Ring(style));
    }

    /// A path through `pts`. Non-finite points are dropped (they cannot be
    /// drawn); fewer than two points draw nothing. `label` names the legend
    /// entry (one per label; empty means none).
    pub fn polyline(&mut self, pts: &[Point], style: Style, label: &str) {
        let coords = self.points_attr(pts);
        if coords.1 < 2 {
            return;
        }
        let _ = writeln!(
            self.overlays,
            "<polyline points=\"{}\" fill=\"none\" stroke-linejoin=\"round\" stroke-linecap=\"round\" {}/>",
            coords.0,
            self.style_attrs(&style)
        );
        self.add_legend(label, Swatch::Line(style));
    }

    /// Small dots at `pts` (waypoints) in the style's stroke colour, sized
    /// with its width.
    pub fn waypoints(&mut self, pts: &[Point], style: Style, label: &str) {
        let r = self.dot_radius(&style);
        let finite: Vec<&Point> = pts.iter().filter(|p| p.x.is_finite() && p.y.is_finite()).collect();
        if finite.is_empty() {
            return;
        }
        let mut out = std::mem::take(&mut self.overlays);
        let _ = write!(
            out,
            "<g class=\"waypoints\" fill=\"{}\" fill-opacity=\"{}\">",
            escape(style.stroke),
            fmt_num(style.opacity, 3)
        );
        for p in finite {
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
        if !(center.x.is_finite() && center.y.is_finite() && r_m.is_finite() && r_m > 0.0) {
            return;
        }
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
        let pad = 1.0 * self.font;
        let gap = 1.5 * self.font;
        let (left, bottom) = self.axes_margins();
        let legend = self.layout_legend();
        let legend_x = w + gap;
        let legend_h = legend.as_ref().map_or(0.0, |l| l.height);
        let scale_y = if legend.is_some() { legend_h + 1.0 * self.font } else { 0.0 };
        let column_h = scale_y + self.scale_bar_height();
        let (vx, vy) = (-left - pad, -pad);
        let canvas_w = left + pad + legend_x + self.legend_width() + pad;
        let canvas_h = pad + (h + bottom).max(column_h) + pad;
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
        let _ = write!(out, "<g class=\"overlays\" clip-path=\"url(#map-area)\">\n{}</g>\n", self.overlays);
        let _ = write!(out, "<g class=\"marks\">\n{}</g>\n", self.marks);
        let _ = write!(out, "<g class=\"markers\">\n{}</g>\n", self.markers);
        out.push_str(&self.axes_svg());
        if let Some(legend) = &legend {
            out.push_str(&self.legend_svg(legend, legend_x));
        }
        out.push_str(&self.scale_bar_svg(legend_x, scale_y));
        out.push_str("</svg>\n");
        out
    }

    fn add_legend(&mut self, label: &str, swatch: Swatch) {
        if !label.is_empty() && !self.legend.iter().any(|(l, _)| l == label) {
            self.legend.push((label.to_string(), swatch));
        }
    }

    /// An obstacle drawn over the map: the real ellipse in `style`'s fill and
    /// stroke, the inflated one dashed in its stroke.
    fn overlay_obstacle(&mut self, o: &Obstacle, margin_m: f64, style: Style, title: &str) {
        let mut out = std::mem::take(&mut self.overlays);
        let _ = write!(out, "<g class=\"obstacle highlight\"><title>{}</title>", escape(title));
        let real = format!("{} {}", self.fill_attrs(&style), self.style_attrs(&style));
        self.ellipse(&mut out, o, 0.0, &real);
        if margin_m > 0.0 {
            let inflated = format!(
                "fill=\"none\" {}",
                self.stroke_attrs(style.stroke, 0.8 * style.width, Dash::Dashed, style.opacity)
            );
            self.ellipse(&mut out, o, margin_m, &inflated);
        }
        out.push_str("</g>\n");
        self.overlays = out;
    }

    /// Text with a white halo, readable on any fill.
    fn halo_text(&self, x: f64, y: f64, size: f64, anchor: &str, text: &str) -> String {
        format!(
            "<text x=\"{}\" y=\"{}\" text-anchor=\"{anchor}\" font-size=\"{}\" font-weight=\"bold\" fill=\"#111111\" \
             stroke=\"white\" stroke-width=\"{}\" paint-order=\"stroke\">{}</text>",
            self.num(x),
            self.num(y),
            self.num(size),
            self.num(0.2 * size),
            escape(text)
        )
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

/// An obstacle's tooltip: `"{kind} {id}: a = .., b = .., theta = .."`.
fn obstacle_title(kind: &str, o: &Obstacle) -> String {
    format!("{kind} {}: a = {:.1} m, b = {:.1} m, theta = {:.3} rad", o.id, o.a, o.b, o.theta)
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
