//! The geofence: the stored fence items (inclusion and exclusion polygons and circles) and PX4's
//! distance limits GF_MAX_HOR_DIST / GF_MAX_VER_DIST, as geometry in the local horizontal plane,
//! with the breach check the failsafe acts on and a shortest-path planner that routes a return
//! around exclusion zones inside the inclusion zones (docs/design.md, "Geofence and return").
//!
//! Owns plain geometry. Points are the autopilot's local frame (NWU about home, metres; only x
//! and y are used). Built once per fence upload (that allocates); the per-tick check and the
//! planner reuse buffers reserved at build time.
//!
//! PX4's rules (`Geofence.cpp`): a position is inside the fence when it is inside at least one
//! inclusion shape (if there are any) and outside every exclusion shape; the distance limits
//! are measured from home.

use nalgebra::{Vector2, Vector3};
use thiserror::Error;

use crate::frames::{self, Geodetic};
use crate::plan::{MissionItem, cmd};

/// Vertices a circle becomes for the planner.
const CIRCLE_SIDES: usize = 12;
/// Largest number of waypoints a planned path has (the start excluded).
pub const MAX_PATH_POINTS: usize = 32;

/// Why fence items do not make a fence.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FenceError {
    /// A polygon's vertex count (param 1) is below 3 or the run ended early.
    #[error("fence item {seq}: polygon needs {count} vertices (at least 3), got {got}")]
    Polygon {
        /// First item of the polygon.
        seq: usize,
        /// Declared count.
        count: usize,
        /// Vertices found.
        got: usize,
    },
    /// A circle radius is not positive.
    #[error("fence item {seq}: circle radius {radius} m is not positive")]
    Radius {
        /// The item.
        seq: usize,
        /// Param 1.
        radius: f64,
    },
}

/// A polygon of the fence.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    /// Vertices (m, local x/y), in the order uploaded.
    pub vertices: Vec<Vector2<f64>>,
    /// Inclusion (stay inside) or exclusion (stay outside).
    pub inclusion: bool,
}

/// A circle of the fence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    /// Centre (m, local x/y).
    pub center: Vector2<f64>,
    /// Radius (m).
    pub radius_m: f64,
    /// Inclusion or exclusion.
    pub inclusion: bool,
}

/// What is breached (FENCE_STATUS breach_type: 0 none, 2 max altitude, 3 boundary).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Breach {
    /// Higher above home than GF_MAX_VER_DIST.
    MaxAltitude,
    /// Farther from home than GF_MAX_HOR_DIST.
    MaxDistance,
    /// Outside the inclusion shapes or inside an exclusion shape.
    Boundary,
}

impl Breach {
    /// FENCE_BREACH value.
    pub fn fence_breach(self) -> u8 {
        match self {
            Breach::MaxAltitude => 2,
            Breach::MaxDistance | Breach::Boundary => 3,
        }
    }

    /// The STATUSTEXT PX4 sends on the breach.
    pub fn text(self) -> &'static str {
        match self {
            Breach::MaxAltitude => "Geofence: maximum altitude exceeded",
            Breach::MaxDistance => "Geofence: maximum distance from home exceeded",
            Breach::Boundary => "Geofence: fence breached",
        }
    }
}

/// The distance limits (GF_MAX_HOR_DIST, GF_MAX_VER_DIST; 0 = off).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Limits {
    /// Horizontal distance from home (m).
    pub max_hor_m: f64,
    /// Height above home (m).
    pub max_ver_m: f64,
}

/// The geofence's report (FENCE_STATUS).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FenceStatus {
    /// A fence is in force (shapes uploaded or a distance limit set).
    pub enabled: bool,
    /// Breached now.
    pub breached: bool,
    /// Breaches since boot.
    pub breach_count: u16,
    /// FENCE_BREACH of the last breach (0 none, 2 max altitude, 3 boundary).
    pub breach_type: u8,
    /// Vehicle time of the last breach (ms).
    pub breach_time_ms: u32,
    /// A failsafe action is in force.
    pub failsafe_engaged: bool,
}

/// The fence. See the module docs.
#[derive(Debug, Clone, Default)]
pub struct Geofence {
    polygons: Vec<Polygon>,
    circles: Vec<Circle>,
    // Planner buffers, sized at build time.
    nodes: Vec<Vector2<f64>>,
    dist: Vec<f64>,
    prev: Vec<usize>,
    done: Vec<bool>,
}

fn local(item: &MissionItem, home: &Geodetic) -> Vector2<f64> {
    let g = Geodetic {
        lat_deg: item.lat_deg(),
        lon_deg: item.lon_deg(),
        alt_amsl_m: home.alt_amsl_m,
    };
    frames::ned_to_nwu(frames::geodetic_to_ned(home, &g)).xy()
}

impl Geofence {
    /// No shapes (the distance limits still apply).
    pub fn new() -> Self {
        Self::default()
    }

    /// The fence of the stored fence items (mission type 1) about `home`. Polygons are runs of
    /// vertex items of one kind, param 1 the vertex count; circles one item each, param 1 the
    /// radius; return points (5000) are ignored.
    pub fn from_items(items: &[MissionItem], home: &Geodetic) -> Result<Self, FenceError> {
        let mut f = Geofence::new();
        let mut k = 0;
        while k < items.len() {
            let it = &items[k];
            match it.command {
                cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
                | cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION => {
                    let count = if it.params[0].is_finite() && it.params[0] >= 0.0 {
                        it.params[0] as usize
                    } else {
                        0
                    };
                    let run = items[k..]
                        .iter()
                        .take(count)
                        .take_while(|i| i.command == it.command)
                        .count();
                    if count < 3 || run < count {
                        return Err(FenceError::Polygon {
                            seq: k,
                            count,
                            got: run,
                        });
                    }
                    f.polygons.push(Polygon {
                        vertices: items[k..k + count].iter().map(|i| local(i, home)).collect(),
                        inclusion: it.command == cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                    });
                    k += count;
                }
                cmd::NAV_FENCE_CIRCLE_INCLUSION | cmd::NAV_FENCE_CIRCLE_EXCLUSION => {
                    let r = f64::from(it.params[0]);
                    if !(r.is_finite() && r > 0.0) {
                        return Err(FenceError::Radius { seq: k, radius: r });
                    }
                    f.circles.push(Circle {
                        center: local(it, home),
                        radius_m: r,
                        inclusion: it.command == cmd::NAV_FENCE_CIRCLE_INCLUSION,
                    });
                    k += 1;
                }
                _ => k += 1,
            }
        }
        let n = 2
            + f.polygons.iter().map(|p| p.vertices.len()).sum::<usize>()
            + CIRCLE_SIDES * f.circles.len();
        f.nodes.reserve(n);
        f.dist.reserve(n);
        f.prev.reserve(n);
        f.done.reserve(n);
        Ok(f)
    }

    /// The polygons.
    pub fn polygons(&self) -> &[Polygon] {
        &self.polygons
    }

    /// The circles.
    pub fn circles(&self) -> &[Circle] {
        &self.circles
    }

    /// No shapes.
    pub fn is_empty(&self) -> bool {
        self.polygons.is_empty() && self.circles.is_empty()
    }

    fn has_inclusion(&self) -> bool {
        self.polygons.iter().any(|p| p.inclusion) || self.circles.iter().any(|c| c.inclusion)
    }

    /// Whether `p` is inside the shapes: in at least one inclusion shape (when there is one) and
    /// in no exclusion shape.
    pub fn contains(&self, p: Vector2<f64>) -> bool {
        let in_exclusion = self
            .polygons
            .iter()
            .any(|g| !g.inclusion && point_in_polygon(p, &g.vertices))
            || self
                .circles
                .iter()
                .any(|c| !c.inclusion && (p - c.center).norm() < c.radius_m);
        if in_exclusion {
            return false;
        }
        !self.has_inclusion()
            || self
                .polygons
                .iter()
                .any(|g| g.inclusion && point_in_polygon(p, &g.vertices))
            || self
                .circles
                .iter()
                .any(|c| c.inclusion && (p - c.center).norm() <= c.radius_m)
    }

    /// The breach at `pos_m` (NWU about home, z = height above home), if any: the height limit
    /// first, then the distance limit, then the shapes.
    pub fn check(&self, pos_m: Vector3<f64>, limits: Limits) -> Option<Breach> {
        if limits.max_ver_m > 0.0 && pos_m.z > limits.max_ver_m {
            return Some(Breach::MaxAltitude);
        }
        if limits.max_hor_m > 0.0 && pos_m.xy().norm() > limits.max_hor_m {
            return Some(Breach::MaxDistance);
        }
        (!self.contains(pos_m.xy())).then_some(Breach::Boundary)
    }

    /// Whether a goto target is allowed: inside the shapes and the limits (PX4 refuses a
    /// reposition outside the fence).
    pub fn target_allowed(&self, target_m: Vector3<f64>, limits: Limits) -> bool {
        self.check(target_m, limits).is_none()
    }

    /// Whether the straight segment `a`-`b` keeps clear of every exclusion shape (by
    /// `clearance_m` for circles) and inside one inclusion shape.
    pub fn segment_clear(&self, a: Vector2<f64>, b: Vector2<f64>, clearance_m: f64) -> bool {
        for g in self.polygons.iter().filter(|g| !g.inclusion) {
            if segment_hits_polygon(a, b, &g.vertices) {
                return false;
            }
        }
        for c in self.circles.iter().filter(|c| !c.inclusion) {
            if segment_point_distance(a, b, c.center) < c.radius_m + 0.5 * clearance_m {
                return false;
            }
        }
        if !self.has_inclusion() {
            return true;
        }
        self.polygons.iter().filter(|g| g.inclusion).any(|g| {
            point_in_polygon(a, &g.vertices)
                && point_in_polygon(b, &g.vertices)
                && !segment_crosses_edges(a, b, &g.vertices)
        }) || self
            .circles
            .iter()
            .filter(|c| c.inclusion)
            .any(|c| (a - c.center).norm() <= c.radius_m && (b - c.center).norm() <= c.radius_m)
    }

    /// The shortest path from `from` to `to` that keeps `margin_m` off the exclusion shapes and
    /// inside the inclusion shapes: a visibility graph over the shapes' vertices moved out of
    /// the exclusions (into the inclusions) by the margin, searched with Dijkstra. Writes the
    /// waypoints after `from` (ending with `to`) into `out` and returns their number; `None` if
    /// there is no such path (the caller then flies straight). A straight line that is clear
    /// gives `[to]`.
    pub fn plan(
        &mut self,
        from: Vector2<f64>,
        to: Vector2<f64>,
        margin_m: f64,
        out: &mut [Vector2<f64>; MAX_PATH_POINTS],
    ) -> Option<usize> {
        if self.segment_clear(from, to, margin_m) {
            out[0] = to;
            return Some(1);
        }
        let mut nodes = std::mem::take(&mut self.nodes);
        nodes.clear();
        nodes.push(from);
        nodes.push(to);
        for g in &self.polygons {
            let n = g.vertices.len();
            let ccw = signed_area(&g.vertices) > 0.0;
            for i in 0..n {
                let prev = g.vertices[(i + n - 1) % n];
                let v = g.vertices[i];
                let next = g.vertices[(i + 1) % n];
                // Outward normals of the two edges at v (outward = right of travel for ccw).
                let out_normal = |d: Vector2<f64>| {
                    let d = d.try_normalize(1e-9).unwrap_or_else(Vector2::zeros);
                    if ccw {
                        Vector2::new(d.y, -d.x)
                    } else {
                        Vector2::new(-d.y, d.x)
                    }
                };
                let n1 = out_normal(v - prev);
                let n2 = out_normal(next - v);
                let sum = n1 + n2;
                let denom = (1.0 + n1.dot(&n2)).max(0.25);
                let offset = sum * (margin_m / denom);
                // Out of an exclusion, into an inclusion.
                nodes.push(if g.inclusion { v - offset } else { v + offset });
            }
        }
        for c in &self.circles {
            let half = std::f64::consts::PI / CIRCLE_SIDES as f64;
            let r = if c.inclusion {
                (c.radius_m - margin_m).max(0.0)
            } else {
                (c.radius_m + margin_m) / half.cos()
            };
            for k in 0..CIRCLE_SIDES {
                let a = 2.0 * half * k as f64;
                nodes.push(c.center + r * Vector2::new(a.cos(), a.sin()));
            }
        }
        let n = nodes.len();
        self.dist.clear();
        self.dist.resize(n, f64::INFINITY);
        self.prev.clear();
        self.prev.resize(n, usize::MAX);
        self.done.clear();
        self.done.resize(n, false);
        self.dist[0] = 0.0;
        loop {
            let mut u = usize::MAX;
            let mut best = f64::INFINITY;
            for i in 0..n {
                if !self.done[i] && self.dist[i] < best {
                    best = self.dist[i];
                    u = i;
                }
            }
            if u == usize::MAX || u == 1 {
                break;
            }
            self.done[u] = true;
            for v in 0..n {
                if self.done[v] || v == u {
                    continue;
                }
                // Waypoints other than the ends must be inside the fence themselves.
                if v > 1 && !self.contains(nodes[v]) {
                    continue;
                }
                let d = best + (nodes[v] - nodes[u]).norm();
                if d < self.dist[v] && self.segment_clear(nodes[u], nodes[v], margin_m) {
                    self.dist[v] = d;
                    self.prev[v] = u;
                }
            }
        }
        let result = if self.dist[1].is_finite() {
            // Walk back from the goal, then reverse into `out`.
            let mut count = 0;
            let mut k = 1;
            while k != 0 && count < MAX_PATH_POINTS {
                out[count] = nodes[k];
                count += 1;
                k = self.prev[k];
            }
            if k == 0 {
                out[..count].reverse();
                Some(count)
            } else {
                None
            }
        } else {
            None
        };
        self.nodes = nodes;
        result
    }
}

/// Twice the signed area (positive when counter-clockwise in x/y).
fn signed_area(v: &[Vector2<f64>]) -> f64 {
    let n = v.len();
    (0..n)
        .map(|i| {
            let a = v[i];
            let b = v[(i + 1) % n];
            a.x * b.y - b.x * a.y
        })
        .sum()
}

/// Even-odd point in polygon.
pub fn point_in_polygon(p: Vector2<f64>, v: &[Vector2<f64>]) -> bool {
    let n = v.len();
    if n < 3 {
        return false;
    }
    let mut inside = false;
    let mut j = n - 1;
    for i in 0..n {
        let (a, b) = (v[i], v[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            inside = !inside;
        }
        j = i;
    }
    inside
}

fn cross(a: Vector2<f64>, b: Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Whether segments `p1`-`p2` and `q1`-`q2` cross at a point interior to both.
fn segments_cross(p1: Vector2<f64>, p2: Vector2<f64>, q1: Vector2<f64>, q2: Vector2<f64>) -> bool {
    let r = p2 - p1;
    let s = q2 - q1;
    let denom = cross(r, s);
    if denom.abs() < 1e-12 {
        return false;
    }
    let t = cross(q1 - p1, s) / denom;
    let u = cross(q1 - p1, r) / denom;
    let eps = 1e-9;
    t > eps && t < 1.0 - eps && u > eps && u < 1.0 - eps
}

fn segment_crosses_edges(a: Vector2<f64>, b: Vector2<f64>, v: &[Vector2<f64>]) -> bool {
    let n = v.len();
    (0..n).any(|i| segments_cross(a, b, v[i], v[(i + 1) % n]))
}

/// Whether the segment enters the polygon: it crosses an edge, or a point along it is inside.
fn segment_hits_polygon(a: Vector2<f64>, b: Vector2<f64>, v: &[Vector2<f64>]) -> bool {
    if segment_crosses_edges(a, b, v) {
        return true;
    }
    [0.0, 0.5, 1.0]
        .iter()
        .any(|&t| point_in_polygon(a + (b - a) * t, v))
}

/// Distance from `p` to the segment `a`-`b`.
pub fn segment_point_distance(a: Vector2<f64>, b: Vector2<f64>, p: Vector2<f64>) -> f64 {
    let d = b - a;
    let len2 = d.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (a + d * t - p).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    fn item(command: u16, home: &Geodetic, x_m: f64, y_m: f64, p1: f32) -> MissionItem {
        let g = frames::ned_to_geodetic(home, frames::nwu_to_ned(Vector3::new(x_m, y_m, 0.0)));
        MissionItem {
            command,
            frame: 0,
            params: [p1, 0.0, 0.0, 0.0],
            x: (g.lat_deg * 1e7).round() as i32,
            y: (g.lon_deg * 1e7).round() as i32,
            z: 0.0,
            autocontinue: 1,
            current: 0,
        }
    }

    fn square(command: u16, home: &Geodetic, c: (f64, f64), half: f64) -> Vec<MissionItem> {
        [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
            .iter()
            .map(|(sx, sy)| item(command, home, c.0 + sx * half, c.1 + sy * half, 4.0))
            .collect()
    }

    #[test]
    fn items_make_polygons_and_circles_and_the_containment_is_px4_s() {
        let home = Geodetic::default();
        let mut items = square(
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            &home,
            (0.0, 0.0),
            100.0,
        );
        items.extend(square(
            cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            &home,
            (50.0, 0.0),
            10.0,
        ));
        items.push(item(
            cmd::NAV_FENCE_CIRCLE_EXCLUSION,
            &home,
            -50.0,
            0.0,
            5.0,
        ));
        let f = Geofence::from_items(&items, &home).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(f.polygons().len(), 2);
        assert_eq!(f.circles().len(), 1);
        assert!((f.circles()[0].center - v(-50.0, 0.0)).norm() < 0.05);
        assert!(f.contains(v(0.0, 0.0)));
        assert!(!f.contains(v(50.0, 0.0)), "inside the exclusion square");
        assert!(!f.contains(v(-52.0, 1.0)), "inside the exclusion circle");
        assert!(!f.contains(v(150.0, 0.0)), "outside the inclusion square");
        let lim = Limits {
            max_hor_m: 80.0,
            max_ver_m: 40.0,
        };
        assert_eq!(
            f.check(Vector3::new(0.0, 0.0, 41.0), lim),
            Some(Breach::MaxAltitude)
        );
        assert_eq!(
            f.check(Vector3::new(0.0, 85.0, 10.0), lim),
            Some(Breach::MaxDistance)
        );
        assert_eq!(
            f.check(Vector3::new(50.0, 0.0, 10.0), lim),
            Some(Breach::Boundary)
        );
        assert_eq!(f.check(Vector3::new(20.0, 20.0, 10.0), lim), None);
        assert!(!f.target_allowed(Vector3::new(150.0, 0.0, 10.0), Limits::default()));
    }

    #[test]
    fn bad_fence_items_are_refused_with_the_item() {
        let home = Geodetic::default();
        let mut items = square(
            cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            &home,
            (0.0, 0.0),
            100.0,
        );
        items.pop();
        assert!(matches!(
            Geofence::from_items(&items, &home),
            Err(FenceError::Polygon {
                seq: 0,
                count: 4,
                got: 3
            })
        ));
        let c = [item(cmd::NAV_FENCE_CIRCLE_INCLUSION, &home, 0.0, 0.0, 0.0)];
        assert!(matches!(
            Geofence::from_items(&c, &home),
            Err(FenceError::Radius { seq: 0, .. })
        ));
    }

    #[test]
    fn a_clear_line_is_one_waypoint_and_an_exclusion_in_the_way_is_flown_around() {
        let home = Geodetic::default();
        let mut items = square(
            cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            &home,
            (50.0, 0.0),
            10.0,
        );
        items.push(item(
            cmd::NAV_FENCE_CIRCLE_EXCLUSION,
            &home,
            150.0,
            0.0,
            10.0,
        ));
        let mut f = Geofence::from_items(&items, &home).unwrap_or_else(|e| panic!("{e}"));
        let mut out = [Vector2::zeros(); MAX_PATH_POINTS];
        assert_eq!(f.plan(v(0.0, 50.0), v(100.0, 50.0), 5.0, &mut out), Some(1));
        let n = f
            .plan(v(0.0, 0.0), v(200.0, 0.0), 5.0, &mut out)
            .unwrap_or_else(|| panic!("no path"));
        assert!(n >= 3, "{:?}", &out[..n]);
        assert_eq!(out[n - 1], v(200.0, 0.0));
        // Every leg is clear and every waypoint keeps the margin off the square.
        let mut a = v(0.0, 0.0);
        let mut length = 0.0;
        for &b in &out[..n] {
            assert!(f.segment_clear(a, b, 5.0), "{a:?} -> {b:?}");
            length += (b - a).norm();
            a = b;
        }
        // Near the straight 200 m: the detours are small.
        assert!(length < 215.0, "{length}");
    }

    #[test]
    fn a_path_stays_inside_a_concave_inclusion() {
        // A U-shaped inclusion: from one arm's tip to the other's, around the notch.
        let home = Geodetic::default();
        let u = [
            (0.0, 0.0),
            (100.0, 0.0),
            (100.0, 100.0),
            (0.0, 100.0),
            (0.0, 70.0),
            (80.0, 70.0),
            (80.0, 30.0),
            (0.0, 30.0),
        ];
        let items: Vec<MissionItem> = u
            .iter()
            .map(|(x, y)| item(cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION, &home, *x, *y, 8.0))
            .collect();
        let mut f = Geofence::from_items(&items, &home).unwrap_or_else(|e| panic!("{e}"));
        let mut out = [Vector2::zeros(); MAX_PATH_POINTS];
        let (from, to) = (v(10.0, 15.0), v(10.0, 85.0));
        assert!(!f.segment_clear(from, to, 2.0));
        let n = f
            .plan(from, to, 2.0, &mut out)
            .unwrap_or_else(|| panic!("no path"));
        let mut a = from;
        for &b in &out[..n] {
            assert!(f.segment_clear(a, b, 2.0), "{a:?} -> {b:?}");
            a = b;
        }
        assert!(out[..n].iter().any(|p| p.x > 80.0), "{:?}", &out[..n]);
    }
}
