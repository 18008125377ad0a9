//! `tig bench clearance`: what the offset clearance model costs against the
//! paper's Eq. 1 (issue 13, item 7), on the maps of `tig bench suite`.
//!
//! Per family: maps S-TIG solves under each model, the median length and
//! plan time of offset over eq1 on the maps both solve (same map, same run,
//! planned one after the other), the smallest real clearance each model's
//! paths keep, and the corridors the offset model's planning shapes close:
//! pairs of obstacles whose covers meet although the real obstacles are more
//! than `2 r` apart (the offset region itself leaves a way between them), with
//! the widest such gap. A closure wider than `2 r + max(0.1 m, 5 % r)` is a
//! defect of the cover (issue 13); the count of those is printed as well.
//! Pair distances are sampled (720 boundary points, then the closest refined),
//! which is a measurement, not a check: the verifier decides every path.
//! Obstacles whose multi-shape cover did not fit within the overshoot (and
//! have the single cover, [`tig_core::geometry::offset::Cover::fitted`])
//! are counted as `unfitted`.

use crate::stats::{fixed, median};
use crate::Progress;
use std::fmt::Write as _;
use tig_core::geometry::{Ellipse, Point};
use tig_core::map::{Clearance, MapFile};
use tig_core::pipeline::plan_path;
use tig_core::planner::{Budget, STig};
use tig_core::scene::Scene;

/// One family's comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilyCost {
    pub family: String,
    pub maps: usize,
    pub solved_eq1: usize,
    pub solved_offset: usize,
    /// Medians over the maps both models solve.
    pub length_ratio: f64,
    pub time_ratio: f64,
    pub min_real_eq1_over_r: f64,
    pub min_real_offset_over_r: f64,
    /// Pairs whose covers meet with the real obstacles more than `2 r` apart.
    pub closed: usize,
    /// Of those, the ones wider than `2 r + max(0.1, 0.05 r)`.
    pub defects: usize,
    /// The widest closed gap beyond `2 r`, metres, and its map.
    pub widest_m: f64,
    pub widest_map: String,
    /// Obstacles planned around the single cover because no multi-shape
    /// cover fitted, and the most shapes one obstacle has.
    pub unfitted: usize,
    pub max_shapes: usize,
}

/// Smallest sampled distance from the boundary of `p` to `q` (negative when
/// they overlap, to within sampling).
fn gap(p: &Ellipse, q: &Ellipse) -> f64 {
    let n = 720;
    let f = |t: f64| q.signed_distance(&p.boundary_point(t));
    let step = std::f64::consts::TAU / n as f64;
    let k = (0..n).min_by(|&i, &j| f(i as f64 * step).total_cmp(&f(j as f64 * step))).unwrap_or(0);
    let (mut lo, mut hi) = ((k as f64 - 1.0) * step, (k as f64 + 1.0) * step);
    for _ in 0..60 {
        let (m1, m2) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
        if f(m1) <= f(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    let inside = q.contains(&p.center) || p.contains(&q.center);
    if inside {
        -1.0
    } else {
        f(0.5 * (lo + hi)).min(f(k as f64 * step))
    }
}

/// Closed corridors of one map: `(closed, defects, widest gap beyond 2 r)`,
/// and the scene's unfitted obstacles and most shapes per obstacle.
fn closures(file: &MapFile) -> (usize, usize, f64, usize, usize) {
    let r = file.map.safety_margin;
    let mut offset = file.map.clone();
    offset.clearance = Clearance::Offset;
    let scene = Scene::new(offset).expect("generated maps are valid");
    let n = scene.n_obstacles();
    let real: Vec<Ellipse> = file.map.obstacles.iter().map(|o| o.ellipse()).collect();
    let allowed = 2.0 * r + (0.05 * r).max(0.1);
    let (mut closed, mut defects, mut widest) = (0, 0, 0.0f64);
    let shape_box = |e: &Ellipse| e.bounding_box();
    let boxes: Vec<(Point, Point)> = (0..n)
        .map(|i| {
            let bs: Vec<(Point, Point)> = scene.obstacle_shapes(i).iter().map(shape_box).collect();
            let lo = bs.iter().fold(Point::new(f64::INFINITY, f64::INFINITY), |m, b| {
                Point::new(m.x.min(b.0.x), m.y.min(b.0.y))
            });
            let hi = bs.iter().fold(Point::new(f64::NEG_INFINITY, f64::NEG_INFINITY), |m, b| {
                Point::new(m.x.max(b.1.x), m.y.max(b.1.y))
            });
            (lo, hi)
        })
        .collect();
    let meet = |p: &Ellipse, q: &Ellipse| {
        let (a, b) = (p.bounding_box(), q.bounding_box());
        !(a.1.x < b.0.x || b.1.x < a.0.x || a.1.y < b.0.y || b.1.y < a.0.y) && gap(p, q) <= 0.0
    };
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (boxes[i], boxes[j]);
            if a.1.x < b.0.x || b.1.x < a.0.x || a.1.y < b.0.y || b.1.y < a.0.y {
                continue;
            }
            let touching =
                scene.obstacle_shapes(i).iter().any(|p| scene.obstacle_shapes(j).iter().any(|q| meet(p, q)));
            if !touching {
                continue;
            }
            let d = gap(&real[i], &real[j]);
            if d > 2.0 * r {
                closed += 1;
                widest = widest.max(d - 2.0 * r);
                if d > allowed {
                    defects += 1;
                }
            }
        }
    }
    let most = (0..n).map(|i| scene.obstacle_shapes(i).len()).max().unwrap_or(0);
    (closed, defects, widest, scene.unfitted_obstacles(), most)
}

/// The comparison on `files` (one family), telling `progress` of each map.
pub fn family_cost(family: &str, files: &[MapFile], progress: &dyn Progress) -> FamilyCost {
    let stig = STig::default();
    let (mut lengths, mut times) = (Vec::new(), Vec::new());
    let (mut solved_eq1, mut solved_offset) = (0, 0);
    let (mut min_eq1, mut min_offset) = (f64::INFINITY, f64::INFINITY);
    let (mut closed, mut defects, mut widest, mut widest_map) = (0, 0, 0.0f64, String::new());
    let (mut unfitted, mut max_shapes) = (0, 0);
    for file in files {
        let r = file.map.safety_margin.max(f64::MIN_POSITIVE);
        let plan = |clearance| {
            let mut map = file.map.clone();
            map.clearance = clearance;
            let scene = Scene::new(map).expect("generated maps are valid");
            plan_path(&scene, &stig, file.start, file.goal, None, &Budget::default()).ok()
        };
        let (eq1, offset) = (plan(Clearance::Eq1), plan(Clearance::Offset));
        if let Some(p) = &eq1 {
            solved_eq1 += 1;
            min_eq1 = min_eq1.min(p.raw.min_clearance_real_m / r);
        }
        if let Some(p) = &offset {
            solved_offset += 1;
            min_offset = min_offset.min(p.raw.min_clearance_real_m / r);
        }
        if let (Some(e), Some(o)) = (&eq1, &offset) {
            lengths.push(o.raw.length_m / e.raw.length_m);
            times.push(o.plan_time.as_secs_f64() / e.plan_time.as_secs_f64().max(1e-9));
        }
        let (c, d, w, u, m) = closures(file);
        closed += c;
        defects += d;
        unfitted += u;
        max_shapes = max_shapes.max(m);
        if w > widest {
            (widest, widest_map) = (w, file.map.name.clone());
        }
        progress.done(&file.map.name);
    }
    FamilyCost {
        family: family.to_string(),
        maps: files.len(),
        solved_eq1,
        solved_offset,
        length_ratio: median(&mut lengths),
        time_ratio: median(&mut times),
        min_real_eq1_over_r: min_eq1,
        min_real_offset_over_r: min_offset,
        closed,
        defects,
        widest_m: widest,
        widest_map,
        unfitted,
        max_shapes,
    }
}

/// Every family of the suite with `maps` maps each, and its [`table`].
pub fn run(maps: u64, progress: &dyn Progress) -> (Vec<FamilyCost>, String) {
    let groups = crate::suite::groups(maps);
    progress.add_total(groups.iter().map(|g| g.1.len() as u64).sum());
    let rows: Vec<FamilyCost> =
        groups.iter().map(|(family, files)| family_cost(family, files, progress)).collect();
    let text = table(&rows);
    (rows, text)
}

/// The rows as a text table; a median or minimum over no map is N/A.
pub fn table(rows: &[FamilyCost]) -> String {
    let mut text = String::new();
    let _ = writeln!(
        text,
        "{:<14} {:>4} {:>7} {:>7} {:>8} {:>8} {:>9} {:>9} {:>6} {:>7} {:>9} {:>8} {:>6}  widest on",
        "family",
        "maps",
        "ok eq1",
        "ok offs",
        "len o/e",
        "time o/e",
        "real/r e",
        "real/r o",
        "closed",
        "defects",
        "widest m",
        "unfitted",
        "shapes"
    );
    for c in rows {
        let _ = writeln!(
            text,
            "{:<14} {:>4} {:>7} {:>7} {:>8} {:>8} {:>9} {:>9} {:>6} {:>7} {:>9.3} {:>8} {:>6}  {}",
            c.family,
            c.maps,
            c.solved_eq1,
            c.solved_offset,
            fixed(c.length_ratio, 4),
            fixed(c.time_ratio, 3),
            fixed(c.min_real_eq1_over_r, 4),
            fixed(c.min_real_offset_over_r, 4),
            c.closed,
            c.defects,
            c.widest_m,
            c.unfitted,
            c.max_shapes,
            c.widest_map
        );
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A family where neither model found a path has nothing to take a
    /// median or a minimum of: N/A, not NaN or inf.
    #[test]
    fn a_family_with_no_solved_map_prints_na() {
        let files = [tig_core::mapgen::generate(tig_core::mapgen::Family::Short, 1)];
        let solved = family_cost("short", &files, &());
        assert_eq!((solved.solved_eq1, solved.solved_offset), (1, 1));
        let none = FamilyCost {
            solved_eq1: 0,
            solved_offset: 0,
            length_ratio: f64::NAN,
            time_ratio: f64::NAN,
            min_real_eq1_over_r: f64::INFINITY,
            min_real_offset_over_r: f64::INFINITY,
            ..solved.clone()
        };
        let text = table(&[solved, none]);
        let rows: Vec<Vec<&str>> = text.lines().skip(1).map(|l| l.split_whitespace().collect()).collect();
        assert!(rows[0][4].parse::<f64>().unwrap() > 0.99, "{text}");
        assert_eq!(rows[1][4..8], ["N/A"; 4], "{text}");
        assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    }
}
