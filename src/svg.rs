// TEMPORARY local stand-in until the real module lands (not committed).
use crate::geometry::Point;
use crate::map::{Bounds, Map, Obstacle};
pub struct Style;
impl Style {
    pub const RAW_PATH: Style = Style;
    pub const SMOOTHED: Style = Style;
    pub const INITIAL: Style = Style;
    pub const CORRECTED: Style = Style;
    pub const SENSOR: Style = Style;
    pub const TRAJECTORY: Style = Style;
}
pub struct Svg;
impl Svg {
    pub fn new(_: Bounds) -> Svg {
        Svg
    }
    pub fn obstacles(&mut self, _: &Map, _: Option<f64>) {}
    pub fn highlight_obstacles(&mut self, _: &[Obstacle], _: f64, _: &str) {}
    pub fn polyline(&mut self, _: &[Point], _: Style, _: &str) {}
    pub fn waypoints(&mut self, _: &[Point]) {}
    pub fn circle(&mut self, _: Point, _: f64, _: Style, _: &str) {}
    pub fn endpoints(&mut self, _: Point, _: Point) {}
    pub fn legend_line(&mut self, _: &str) {}
    pub fn finish(self) -> String {
        String::new()
    }
}
