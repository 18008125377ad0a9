//! What a vehicle knows of its map, by mode and sensor range (paper section
//! 4.2): Algorithm 2 knows the map at take-off and learns pop-ups once they
//! are in range, Algorithm 3 knows only start and goal and learns every
//! obstacle once it is in range.
//!
//! One rule for the service's flights, the simulator ([`super::simulate()`])
//! and the dynamic baselines ([`super::baseline`]): an obstacle is in range
//! when the signed distance from the vehicle to its *inflated* boundary is at
//! most the sensor range (`<=`: an obstacle exactly at the range is seen).
//! What was sensed is remembered until the vehicle sees its place empty.

use super::flight::ObstacleChange;
use crate::geometry::{Ellipse, Point};
use crate::map::{Map, Obstacle, ObstacleId};
use crate::scene::Scene;
use std::collections::{HashMap, HashSet};

/// What the vehicle knows at take-off, and what it learns later.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// Every obstacle and every change at once, wherever it is (the
    /// service's KNOWN flights).
    Known,
    /// The map at take-off; pop-ups and later changes once they are in range
    /// (Algorithm 2).
    Partial,
    /// Only what came within range (Algorithm 3).
    Unknown,
}

/// A vehicle's knowledge rule: its mode and its sensor range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensor {
    pub mode: Mode,
    /// Sensor range R, metres (paper: 60); unused in [`Mode::Known`].
    pub range_m: f64,
}

impl Sensor {
    /// Whether an obstacle with this inflated boundary is in range of `at`.
    pub fn in_range_of_inflated(&self, inflated: &Ellipse, at: &Point) -> bool {
        inflated.signed_distance(at) <= self.range_m
    }

    /// Whether `obstacle`, inflated by `margin`, is in range of `at`.
    pub fn in_range(&self, obstacle: &Obstacle, margin: f64, at: &Point) -> bool {
        self.in_range_of_inflated(&obstacle.ellipse().inflated(margin), at)
    }

    /// What the vehicle knows before its sensor has looked: the whole map,
    /// or none of its obstacles when the map is unknown. The simulator and
    /// the baselines plan on this and sense at the start in their first step.
    pub fn known_before_sensing(&self, world: &Map) -> Map {
        match self.mode {
            Mode::Known | Mode::Partial => world.clone(),
            Mode::Unknown => Map { obstacles: Vec::new(), ..world.clone() },
        }
    }

    /// What the vehicle knows at take-off from `start` once its sensor has
    /// looked: [`Sensor::known_before_sensing`] plus, on an unknown map, every
    /// obstacle in range of `start` (the service's flights plan on this).
    pub fn known_at_start(&self, world: &Map, start: &Point) -> Map {
        match self.mode {
            Mode::Known | Mode::Partial => world.clone(),
            Mode::Unknown => Map {
                obstacles: world
                    .obstacles
                    .iter()
                    .filter(|o| self.in_range(o, world.safety_margin, start))
                    .cloned()
                    .collect(),
                ..world.clone()
            },
        }
    }

    /// The obstacles of `world` (indices, in map order) that the vehicle
    /// senses at `at` and that are not in `known` yet; they are added to
    /// `known`. In [`Mode::Known`] every obstacle is sensed; else those in
    /// range by [`Sensor::in_range`], whatever the clearance model (the
    /// obstacle's Eq. 1 ellipse, as the service's flights sense).
    pub fn sense_new(&self, world: &Scene, at: &Point, known: &mut HashSet<ObstacleId>) -> Vec<usize> {
        let candidates = match self.mode {
            Mode::Known => (0..world.n_obstacles()).collect(),
            // The Eq. 1 ellipse lies inside the obstacle's shapes, so their
            // boxes find every candidate.
            Mode::Partial | Mode::Unknown => world.near_obstacles(at, self.range_m),
        };
        let margin = world.map().safety_margin;
        let mut out = Vec::new();
        for idx in candidates {
            let id = world.obstacle_id(idx);
            if !known.contains(id)
                && (self.mode == Mode::Known || self.in_range(&world.map().obstacles[idx], margin, at))
            {
                known.insert(id.clone());
                out.push(idx);
            }
        }
        out
    }

    /// The changes that bring `known` (the vehicle's obstacles by id) to what
    /// it can know of `world` at `at`. `in_world` says whether an id is one
    /// of `world`'s obstacles (the caller's index, so no set is rebuilt
    /// here); `own_sensed` are ids the vehicle itself reports, always learnt
    /// as they are now.
    ///
    /// Per id: in [`Mode::Known`], or when sensed by the vehicle, the world's
    /// obstacle; else the world's obstacle when it is in range; else, when
    /// the remembered obstacle's place is in range and it is not there, gone;
    /// else the memory stands.
    pub fn diff(
        &self,
        known: &HashMap<ObstacleId, Obstacle>,
        world: &Map,
        in_world: impl Fn(&ObstacleId) -> bool,
        at: &Point,
        own_sensed: &[ObstacleId],
    ) -> Vec<ObstacleChange> {
        let margin = world.safety_margin;
        let mut out = Vec::new();
        // What the vehicle should believe about one id, given the world's
        // obstacle `now` and its memory `was`.
        let target = |id: &ObstacleId, now: Option<&Obstacle>, was: Option<&Obstacle>| -> Option<Obstacle> {
            if self.mode == Mode::Known || own_sensed.contains(id) {
                return now.cloned();
            }
            if now.is_some_and(|o| self.in_range(o, margin, at)) {
                return now.cloned();
            }
            // Where it was remembered is in view and it is not there: gone.
            if was.is_some_and(|o| self.in_range(o, margin, at)) {
                return None;
            }
            was.cloned()
        };
        for o in &world.obstacles {
            let was = known.get(&o.id);
            if was == Some(o) {
                continue;
            }
            match target(&o.id, Some(o), was) {
                Some(t) if was != Some(&t) => out.push(ObstacleChange::Upsert(t)),
                Some(_) => {}
                None if was.is_some() => out.push(ObstacleChange::Remove(o.id.clone())),
                None => {}
            }
        }
        for (id, was) in known {
            if in_world(id) {
                continue;
            }
            if target(id, None, Some(was)).is_none() {
                out.push(ObstacleChange::Remove(id.clone()));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{Bounds, Clearance};

    fn circle(name: &str, x: f64, r: f64) -> Obstacle {
        Obstacle { id: ObstacleId::Str(name.into()), x, y: 0.0, a: r, b: r, theta: 0.0 }
    }

    fn world(obstacles: Vec<Obstacle>) -> Map {
        Map {
            name: "t".into(),
            bounds: Bounds::from([-200.0, -200.0, 200.0, 200.0]),
            safety_margin: 1.0,
            clearance: Clearance::Eq1,
            obstacles,
        }
    }

    fn by_id(obstacles: &[Obstacle]) -> HashMap<ObstacleId, Obstacle> {
        obstacles.iter().map(|o| (o.id.clone(), o.clone())).collect()
    }

    fn at() -> Point {
        Point::new(0.0, 0.0)
    }

    #[test]
    fn an_obstacle_whose_inflated_boundary_is_exactly_at_the_range_is_in_range() {
        let sensor = Sensor { mode: Mode::Unknown, range_m: 10.0 };
        // Radius 4, margin 1: the inflated boundary is 5 m from the centre.
        assert!(sensor.in_range(&circle("at", 15.0, 4.0), 1.0, &at()));
        assert!(!sensor.in_range(&circle("beyond", 15.5, 4.0), 1.0, &at()));
    }

    #[test]
    fn take_off_knowledge_is_the_map_or_what_the_start_sees() {
        let map = world(vec![circle("near", 10.0, 2.0), circle("far", 100.0, 2.0)]);
        for mode in [Mode::Known, Mode::Partial] {
            let sensor = Sensor { mode, range_m: 20.0 };
            assert_eq!(sensor.known_before_sensing(&map), map);
            assert_eq!(sensor.known_at_start(&map, &at()), map);
        }
        let sensor = Sensor { mode: Mode::Unknown, range_m: 20.0 };
        assert!(sensor.known_before_sensing(&map).obstacles.is_empty());
        assert_eq!(sensor.known_at_start(&map, &at()).obstacles, vec![circle("near", 10.0, 2.0)]);
    }

    #[test]
    fn sense_new_reports_each_obstacle_once_and_only_in_range() {
        let scene = Scene::new(world(vec![circle("near", 10.0, 2.0), circle("far", 100.0, 2.0)])).unwrap();
        let sensor = Sensor { mode: Mode::Unknown, range_m: 20.0 };
        let mut known = HashSet::new();
        assert_eq!(sensor.sense_new(&scene, &at(), &mut known), vec![0]);
        assert!(sensor.sense_new(&scene, &at(), &mut known).is_empty());
        assert_eq!(sensor.sense_new(&scene, &Point::new(90.0, 0.0), &mut known), vec![1]);
        let mut known = HashSet::new();
        let all = Sensor { mode: Mode::Known, range_m: 20.0 };
        assert_eq!(all.sense_new(&scene, &at(), &mut known), vec![0, 1]);
    }

    #[test]
    fn partial_knowledge_learns_changes_in_range_and_keeps_memories_out_of_view() {
        let sensor = Sensor { mode: Mode::Partial, range_m: 20.0 };
        let known = by_id(&[circle("near", 10.0, 2.0), circle("far", 100.0, 2.0), circle("gone", 12.0, 1.0)]);
        // "near" moved in view, "far" moved out of view, "gone" removed in
        // view, "far-gone" removed out of view, "new" added in view.
        let mut now = vec![circle("near", 11.0, 2.0), circle("far", 101.0, 2.0), circle("new", 5.0, 1.0)];
        let mut known = known;
        known.insert(ObstacleId::Str("far-gone".into()), circle("far-gone", 150.0, 1.0));
        let map = world(now.clone());
        let in_world = |id: &ObstacleId| map.obstacles.iter().any(|o| &o.id == id);
        let mut changes = sensor.diff(&known, &map, in_world, &at(), &[]);
        changes.sort_by_key(|c| format!("{c:?}"));
        let mut expected = vec![
            ObstacleChange::Upsert(now.remove(0)),
            ObstacleChange::Upsert(now.remove(1)),
            ObstacleChange::Remove(ObstacleId::Str("gone".into())),
        ];
        expected.sort_by_key(|c| format!("{c:?}"));
        assert_eq!(changes, expected);
        // What the vehicle reports sensing itself is learnt wherever it is.
        let own = [ObstacleId::Str("far".into())];
        let changes = sensor.diff(&known, &map, in_world, &at(), &own);
        assert!(changes.contains(&ObstacleChange::Upsert(circle("far", 101.0, 2.0))));
    }

    #[test]
    fn known_mode_learns_every_change_wherever_it_is() {
        let sensor = Sensor { mode: Mode::Known, range_m: 20.0 };
        let known = by_id(&[circle("far", 100.0, 2.0), circle("far-gone", 150.0, 1.0)]);
        let map = world(vec![circle("far", 101.0, 2.0)]);
        let in_world = |id: &ObstacleId| map.obstacles.iter().any(|o| &o.id == id);
        let changes = sensor.diff(&known, &map, in_world, &at(), &[]);
        assert_eq!(changes.len(), 2);
        assert!(changes.contains(&ObstacleChange::Upsert(circle("far", 101.0, 2.0))));
        assert!(changes.contains(&ObstacleChange::Remove(ObstacleId::Str("far-gone".into()))));
    }
}
