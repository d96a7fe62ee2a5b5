//! Return as PX4 does it: where to return to (RTL_TYPE: home, rally points, the mission's
//! landing), at which altitude (RTL_RETURN_ALT with the RTL_CONE_ANG / RTL_MIN_DIST cone), along
//! which path (straight, around the geofence's exclusion zones, or along the mission), and how
//! to come down (RTL_DESCEND_ALT, RTL_LAND_DELAY). The flight itself (the phases) is
//! `commander/flight.rs`; this module decides, as pure functions of plain data.
//!
//! Points are the autopilot's local frame (NWU about home, m; z = height above home).

use nalgebra::{Vector2, Vector3};

use super::geofence::{Geofence, MAX_PATH_POINTS};
use crate::frames::{self, Geodetic};
use crate::plan::{MissionItem, cmd, frame};

/// How far a planned return keeps off the fence's exclusion zones (m).
pub const FENCE_MARGIN_M: f64 = 8.0;
/// PX4's NAV_ACC_RAD-based floor of the cone: outside this radius the return altitude is at
/// least twice it above the destination (m).
const ACC_RAD_M: f64 = 2.0;

/// A rally point with its approach (the first NAV_LOITER_TO_ALT item after it, if any).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RallyPoint {
    /// Position (m, NWU; z as uploaded, above home).
    pub pos_m: Vector3<f64>,
    /// Where to come down first (m, NWU; z = the loiter's altitude above home).
    pub approach: Option<Vector3<f64>>,
}

fn item_local(item: &MissionItem, home: &Geodetic) -> Vector3<f64> {
    let z = f64::from(item.z);
    let z = if z.is_finite() { z } else { 0.0 };
    let alt = match item.frame {
        frame::GLOBAL | frame::GLOBAL_INT => z,
        _ => home.alt_amsl_m + z,
    };
    let g = Geodetic {
        lat_deg: item.lat_deg(),
        lon_deg: item.lon_deg(),
        alt_amsl_m: alt,
    };
    frames::ned_to_nwu(frames::geodetic_to_ned(home, &g))
}

/// The rally points of the stored rally items (mission type 2): each NAV_RALLY_POINT, with the
/// NAV_LOITER_TO_ALT items that follow it as its approaches (the first is used).
pub fn rally_points(items: &[MissionItem], home: &Geodetic) -> Vec<RallyPoint> {
    let mut out: Vec<RallyPoint> = Vec::new();
    for it in items {
        match it.command {
            cmd::NAV_RALLY_POINT => out.push(RallyPoint {
                pos_m: item_local(it, home),
                approach: None,
            }),
            cmd::NAV_LOITER_TO_ALT => {
                if let Some(last) = out.last_mut()
                    && last.approach.is_none()
                {
                    last.approach = Some(item_local(it, home));
                }
            }
            _ => {}
        }
    }
    out
}

/// The mission's path for RTL_TYPE 2 / 4 and its landing for 1, 3, 4, 6: the positions of
/// its navigation items in order (with their sequence numbers) and the last NAV_LAND with a
/// position.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MissionRoute {
    /// `(seq, position)` of every waypoint-like item.
    pub waypoints: Vec<(u16, Vector3<f64>)>,
    /// The landing (m, NWU), if the mission ends with a NAV_LAND at a position.
    pub landing: Option<Vector3<f64>>,
}

impl MissionRoute {
    /// From the mission items.
    pub fn from_items(items: &[MissionItem], home: &Geodetic) -> Self {
        let mut r = MissionRoute::default();
        for (seq, it) in items.iter().enumerate() {
            let global = matches!(
                it.frame,
                frame::GLOBAL
                    | frame::GLOBAL_INT
                    | frame::GLOBAL_RELATIVE_ALT
                    | frame::GLOBAL_RELATIVE_ALT_INT
            );
            if !global || (it.x == 0 && it.y == 0) {
                continue;
            }
            match it.command {
                cmd::NAV_WAYPOINT
                | cmd::NAV_LOITER_UNLIM
                | cmd::NAV_LOITER_TIME
                | cmd::NAV_LOITER_TURNS
                | cmd::NAV_SPLINE_WAYPOINT
                | cmd::NAV_TAKEOFF => r.waypoints.push((seq as u16, item_local(it, home))),
                cmd::NAV_LAND => {
                    let p = item_local(it, home);
                    r.waypoints.push((seq as u16, p));
                    r.landing = Some(Vector3::new(p.x, p.y, 0.0));
                }
                _ => {}
            }
        }
        r
    }
}

/// Where a return goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DestinationKind {
    /// Home.
    Home,
    /// Rally point number n (0-based, in upload order).
    Rally(usize),
    /// The mission's landing.
    MissionLanding,
}

/// A destination: where to land and how to get there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Destination {
    /// Which.
    pub kind: DestinationKind,
    /// Where to land (m, NWU; z = 0, the ground).
    pub pos_m: Vector3<f64>,
    /// The approach to come down on first, if the rally point has one.
    pub approach: Option<Vector3<f64>>,
}

/// What the destination choice needs.
#[derive(Debug, Clone, Copy)]
pub struct Choice<'a> {
    /// RTL_TYPE.
    pub rtl_type: i32,
    /// RTL_APPR_FORCE: only rally points with an approach.
    pub approach_forced: bool,
    /// The vehicle (m, NWU).
    pub pos_m: Vector3<f64>,
    /// Rally points.
    pub rally: &'a [RallyPoint],
    /// The mission's landing.
    pub mission_landing: Option<Vector3<f64>>,
    /// How far the battery still reaches (m), if known (RTL_TYPE 6).
    pub reach_m: Option<f64>,
}

fn home_dest() -> Destination {
    Destination {
        kind: DestinationKind::Home,
        pos_m: Vector3::zeros(),
        approach: None,
    }
}

/// The destination for `c`, as PX4 picks it:
/// - 0: the closest of home and the rally points;
/// - 1: the mission landing if there is one, else the closest rally point, else home;
/// - 2, 4: the mission landing if there is one (4: if closer than home), else home (the path
///   follows the mission, [`mission_path`]);
/// - 3: the closest of home, rally points and the mission landing;
/// - 5: the closest rally point, else home;
/// - 6: the closest of home and the rally points that the battery still reaches (all of them
///   when nothing is known, or when none is in reach).
///
/// With RTL_APPR_FORCE, rally points without an approach are left out (when at least one has
/// one).
pub fn destination(c: &Choice) -> Destination {
    let here = c.pos_m.xy();
    let forced = c.approach_forced && c.rally.iter().any(|r| r.approach.is_some());
    let rally = || {
        c.rally
            .iter()
            .enumerate()
            .filter(move |(_, r)| !forced || r.approach.is_some())
            .map(|(i, r)| Destination {
                kind: DestinationKind::Rally(i),
                pos_m: Vector3::new(r.pos_m.x, r.pos_m.y, 0.0),
                approach: r.approach,
            })
    };
    let landing = c.mission_landing.map(|p| Destination {
        kind: DestinationKind::MissionLanding,
        pos_m: Vector3::new(p.x, p.y, 0.0),
        approach: None,
    });
    let dist = |d: &Destination| (d.pos_m.xy() - here).norm();
    let closest =
        |it: &mut dyn Iterator<Item = Destination>| it.min_by(|a, b| dist(a).total_cmp(&dist(b)));
    match c.rtl_type {
        1 => landing
            .or_else(|| closest(&mut rally()))
            .unwrap_or_else(home_dest),
        2 => landing.unwrap_or_else(home_dest),
        3 => closest(&mut std::iter::once(home_dest()).chain(rally()).chain(landing))
            .unwrap_or_else(home_dest),
        4 => match landing {
            Some(l) if dist(&l) < here.norm() => l,
            _ => home_dest(),
        },
        5 => closest(&mut rally()).unwrap_or_else(home_dest),
        6 => {
            let reach = c.reach_m.unwrap_or(f64::INFINITY);
            closest(
                &mut std::iter::once(home_dest())
                    .chain(rally())
                    .filter(|d| dist(d) <= reach),
            )
            .or_else(|| closest(&mut std::iter::once(home_dest()).chain(rally())))
            .unwrap_or_else(home_dest)
        }
        _ => closest(&mut std::iter::once(home_dest()).chain(rally())).unwrap_or_else(home_dest),
    }
}

/// The return altitude parameters.
#[derive(Debug, Clone, Copy)]
pub struct AltitudeRule {
    /// RTL_RETURN_ALT (m above the destination).
    pub return_alt_m: f64,
    /// RTL_MIN_DIST (m).
    pub min_dist_m: f64,
    /// RTL_CONE_ANG (deg; 0 = always the return altitude).
    pub cone_deg: f64,
}

/// The altitude (m above home) to return at, PX4's cone rule: RTL_RETURN_ALT above the
/// destination; within RTL_MIN_DIST, only as high as the cone of half angle RTL_CONE_ANG over
/// the destination needs; never below twice the acceptance radius outside it, never lower than
/// the vehicle is now.
pub fn return_altitude(dist_xy_m: f64, dest_z_m: f64, current_z_m: f64, r: AltitudeRule) -> f64 {
    let mut alt = dest_z_m + r.return_alt_m;
    if dist_xy_m <= ACC_RAD_M {
        alt = dest_z_m + 2.0 * dist_xy_m;
    } else {
        if r.cone_deg > 0.0 && dist_xy_m <= r.min_dist_m {
            let half = r.cone_deg.clamp(1.0, 89.0).to_radians();
            alt = alt.min(dist_xy_m / half.tan() + dest_z_m);
        }
        alt = alt.max(dest_z_m + 2.0 * ACC_RAD_M);
    }
    alt.max(current_z_m)
}

/// The horizontal waypoints of a return, the destination last.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnPath {
    points: [Vector2<f64>; MAX_PATH_POINTS],
    len: usize,
    next: usize,
}

impl ReturnPath {
    /// Straight to `to`.
    pub fn direct(to: Vector2<f64>) -> Self {
        let mut points = [Vector2::zeros(); MAX_PATH_POINTS];
        points[0] = to;
        ReturnPath {
            points,
            len: 1,
            next: 0,
        }
    }

    /// From `from` to `to` around the fence's exclusion zones (straight when clear, or when
    /// no path keeps the margin).
    pub fn around_fence(fence: &mut Geofence, from: Vector2<f64>, to: Vector2<f64>) -> Self {
        let mut p = ReturnPath::direct(to);
        if let Some(n) = fence.plan(from, to, FENCE_MARGIN_M, &mut p.points) {
            p.len = n;
        } else {
            p.points[0] = to;
        }
        p
    }

    /// The waypoints.
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points[..self.len]
    }

    /// The waypoint being flown to, `None` once past the last.
    pub fn current(&self) -> Option<Vector2<f64>> {
        (self.next < self.len).then(|| self.points[self.next])
    }

    /// Go on to the next waypoint.
    pub fn advance(&mut self) {
        self.next = (self.next + 1).min(self.len);
    }
}

/// The mission path back for RTL_TYPE 2 and 4: forward from the current item to the mission's
/// landing if it has one, else backwards through the items already flown, then home.
pub fn mission_path(route: &MissionRoute, current_seq: u16, to: Vector2<f64>) -> ReturnPath {
    let mut p = ReturnPath::direct(to);
    let mut n = 0;
    let mut push = |pt: Vector2<f64>, n: &mut usize| {
        if *n < MAX_PATH_POINTS - 1 {
            p.points[*n] = pt;
            *n += 1;
        }
    };
    if route.landing.is_some() {
        for (_, wp) in route.waypoints.iter().filter(|(s, _)| *s >= current_seq) {
            push(wp.xy(), &mut n);
        }
    } else {
        for (_, wp) in route
            .waypoints
            .iter()
            .rev()
            .filter(|(s, _)| *s < current_seq)
        {
            push(wp.xy(), &mut n);
        }
    }
    p.points[n] = to;
    p.len = n + 1;
    p
}

/// A return in flight: where to, along which path, at which altitudes, and how far the
/// coming down has got.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnPlan {
    /// Where to land.
    pub destination: Destination,
    /// The horizontal waypoints (the destination, or its approach, last).
    pub path: ReturnPath,
    /// Altitude of the cruise (m above home).
    pub return_alt_m: f64,
    /// Altitude to come down to before landing (m above home): RTL_DESCEND_ALT, or the
    /// approach's.
    pub loiter_alt_m: f64,
    /// The approach is done: over the destination itself.
    pub over_destination: bool,
    /// Since when the vehicle waits at the loiter altitude (RTL_LAND_DELAY).
    pub loiter_since_us: Option<u64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rally(x: f64, y: f64) -> RallyPoint {
        RallyPoint {
            pos_m: Vector3::new(x, y, 0.0),
            approach: None,
        }
    }

    fn choice<'a>(rtl_type: i32, pos: (f64, f64), rally: &'a [RallyPoint]) -> Choice<'a> {
        Choice {
            rtl_type,
            approach_forced: false,
            pos_m: Vector3::new(pos.0, pos.1, 20.0),
            rally,
            mission_landing: None,
            reach_m: None,
        }
    }

    #[test]
    fn type_6_goes_to_the_closest_of_home_and_the_rally_points_as_px4_s_tests_expect() {
        // The suite's three cases: no rally point; a rally point farther than home; a rally
        // point between the vehicle (400 m north) and home.
        assert_eq!(
            destination(&choice(6, (0.0, 0.0), &[])).kind,
            DestinationKind::Home
        );
        let far = [rally(100.0, 100.0)];
        assert_eq!(
            destination(&choice(6, (0.0, 0.0), &far)).kind,
            DestinationKind::Home
        );
        let between = [rally(300.0, 0.0)];
        let d = destination(&choice(6, (400.0, 0.0), &between));
        assert_eq!(d.kind, DestinationKind::Rally(0));
        assert_eq!(d.pos_m, Vector3::new(300.0, 0.0, 0.0));
        // Out of the battery's reach, the closer rally point is not taken... unless nothing is
        // in reach.
        let two = [rally(300.0, 0.0), rally(-500.0, 0.0)];
        let mut c = choice(6, (400.0, 0.0), &two);
        c.reach_m = Some(50.0);
        assert_eq!(destination(&c).kind, DestinationKind::Rally(0));
        c.pos_m = Vector3::new(-100.0, 0.0, 20.0);
        c.reach_m = Some(150.0);
        assert_eq!(destination(&c).kind, DestinationKind::Home);
    }

    #[test]
    fn the_other_types_pick_as_px4_documents() {
        let r = [rally(50.0, 0.0), rally(-200.0, 0.0)];
        let mut c = choice(0, (60.0, 0.0), &r);
        assert_eq!(destination(&c).kind, DestinationKind::Rally(0));
        c.rtl_type = 5;
        c.pos_m = Vector3::new(-10.0, 0.0, 5.0);
        assert_eq!(
            destination(&c).kind,
            DestinationKind::Rally(0),
            "rally only"
        );
        c.rtl_type = 0;
        assert_eq!(destination(&c).kind, DestinationKind::Home);
        c.mission_landing = Some(Vector3::new(-30.0, 0.0, 0.0));
        c.rtl_type = 1;
        assert_eq!(destination(&c).kind, DestinationKind::MissionLanding);
        c.rtl_type = 3;
        assert_eq!(
            destination(&c).kind,
            DestinationKind::Home,
            "home is 10 m off"
        );
        c.pos_m = Vector3::new(-25.0, 0.0, 5.0);
        assert_eq!(destination(&c).kind, DestinationKind::MissionLanding);
        c.rtl_type = 4;
        assert_eq!(destination(&c).kind, DestinationKind::MissionLanding);
        c.pos_m = Vector3::new(10.0, 0.0, 5.0);
        assert_eq!(destination(&c).kind, DestinationKind::Home);
        // RTL_APPR_FORCE: only the rally point with an approach.
        let with = [
            rally(5.0, 0.0),
            RallyPoint {
                pos_m: Vector3::new(100.0, 0.0, 0.0),
                approach: Some(Vector3::new(300.0, 0.0, 15.0)),
            },
        ];
        let mut c = choice(5, (0.0, 0.0), &with);
        assert_eq!(destination(&c).kind, DestinationKind::Rally(0));
        c.approach_forced = true;
        let d = destination(&c);
        assert_eq!(d.kind, DestinationKind::Rally(1));
        assert!(d.approach.is_some());
    }

    #[test]
    fn the_return_altitude_follows_the_cone() {
        let r = AltitudeRule {
            return_alt_m: 30.0,
            min_dist_m: 10.0,
            cone_deg: 45.0,
        };
        assert_eq!(return_altitude(100.0, 0.0, 10.0, r), 30.0);
        assert_eq!(return_altitude(100.0, 0.0, 50.0, r), 50.0, "never lower");
        // 8 m away at 45 deg: 8 m high is enough.
        assert!((return_altitude(8.0, 0.0, 2.0, r) - 8.0).abs() < 1e-9);
        // Within the acceptance radius: twice the distance (and not below where it is).
        assert!((return_altitude(1.0, 0.0, 0.5, r) - 2.0).abs() < 1e-9);
        let flat = AltitudeRule { cone_deg: 0.0, ..r };
        assert_eq!(return_altitude(8.0, 0.0, 2.0, flat), 30.0);
    }

    #[test]
    fn rally_items_and_their_approaches_and_the_mission_route() {
        let home = Geodetic::default();
        let at = |command: u16, n: f64, e: f64, z: f32| {
            let g = frames::ned_to_geodetic(&home, Vector3::new(n, e, 0.0));
            MissionItem {
                command,
                frame: frame::GLOBAL_RELATIVE_ALT,
                params: [0.0; 4],
                x: (g.lat_deg * 1e7).round() as i32,
                y: (g.lon_deg * 1e7).round() as i32,
                z,
                autocontinue: 1,
                current: 0,
            }
        };
        let items = [
            at(cmd::NAV_RALLY_POINT, 100.0, 0.0, 0.0),
            at(cmd::NAV_LOITER_TO_ALT, 300.0, 0.0, 15.0),
            at(cmd::NAV_LOITER_TO_ALT, 100.0, 200.0, 15.0),
            at(cmd::NAV_RALLY_POINT, 0.0, 50.0, 0.0),
        ];
        let r = rally_points(&items, &home);
        assert_eq!(r.len(), 2);
        assert!((r[0].pos_m - Vector3::new(100.0, 0.0, 0.0)).norm() < 0.05);
        let a = r[0].approach.unwrap_or_else(|| panic!("approach"));
        assert!((a - Vector3::new(300.0, 0.0, 15.0)).norm() < 0.05, "{a:?}");
        // East 50 m is NWU y = -50.
        assert!((r[1].pos_m - Vector3::new(0.0, -50.0, 0.0)).norm() < 0.05);
        assert!(r[1].approach.is_none());

        let mission = [
            at(cmd::NAV_TAKEOFF, 0.0, 0.0, 10.0),
            at(cmd::NAV_WAYPOINT, 50.0, 0.0, 10.0),
            at(cmd::NAV_WAYPOINT, 50.0, 50.0, 10.0),
        ];
        let route = MissionRoute::from_items(&mission, &home);
        assert_eq!(route.waypoints.len(), 3);
        assert!(route.landing.is_none());
        // Reverse from item 2 (heading there): item 1, item 0, then home.
        let p = mission_path(&route, 2, Vector2::zeros());
        assert_eq!(p.points().len(), 3);
        assert!((p.points()[0] - Vector2::new(50.0, 0.0)).norm() < 0.05);
        let mut with_land = mission.to_vec();
        with_land.push(at(cmd::NAV_LAND, 0.0, 50.0, 0.0));
        let route = MissionRoute::from_items(&with_land, &home);
        let l = route.landing.unwrap_or_else(|| panic!("landing"));
        let p = mission_path(&route, 2, l.xy());
        // Forward: item 2, the landing, then the destination (the landing) again.
        assert_eq!(p.points().len(), 3);
        let mut p = p;
        p.advance();
        p.advance();
        p.advance();
        assert_eq!(p.current(), None);
    }
}
