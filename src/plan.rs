//! Mission plans: the [`MissionItem`] every mission module shares, and the loaders for
//! QGroundControl `.plan` (JSON) and `QGC WPL 110` `.waypoints` files.
//!
//! A [`MissionItem`] is exactly what travels in a MAVLink `MISSION_ITEM_INT` (command, frame,
//! param1..4, integer x/y, float z, autocontinue, current) as plain numbers, so the link can
//! store and return it verbatim and the executor can read it without knowing MAVLink. Items are
//! in the PX4 convention: there is **no home item at seq 0**; a file's home becomes
//! [`Plan::home`]. Both file formats count home as item 0 when they number a `DO_JUMP` target,
//! so the loaders subtract one from a jump's param1, as QGroundControl does when it uploads to
//! PX4.
//!
//! This module owns file parsing only. It never touches sockets or the `mavlink` crate, and it
//! never converts frames (positions stay geodetic; `crate::frames` does that).

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::frames::Geodetic;

/// MAVLink `MAV_CMD` ids used by the mission modules (numbers from the common dialect).
pub mod cmd {
    /// Fly to a position; p1 hold (s), p2 acceptance radius (m), p4 yaw (deg, NaN = auto).
    pub const NAV_WAYPOINT: u16 = 16;
    /// Loiter at a position until the mission is advanced by hand.
    pub const NAV_LOITER_UNLIM: u16 = 17;
    /// Loiter for a number of turns (fixed wing; a multicopter holds).
    pub const NAV_LOITER_TURNS: u16 = 18;
    /// Loiter at a position for p1 seconds.
    pub const NAV_LOITER_TIME: u16 = 19;
    /// Return to the launch position and land.
    pub const NAV_RETURN_TO_LAUNCH: u16 = 20;
    /// Land at a position (x = y = 0: here).
    pub const NAV_LAND: u16 = 21;
    /// Take off to z.
    pub const NAV_TAKEOFF: u16 = 22;
    /// Loiter until an altitude is reached.
    pub const NAV_LOITER_TO_ALT: u16 = 31;
    /// Spline waypoint (flown as a waypoint).
    pub const NAV_SPLINE_WAYPOINT: u16 = 82;
    /// VTOL take-off.
    pub const NAV_VTOL_TAKEOFF: u16 = 84;
    /// VTOL land.
    pub const NAV_VTOL_LAND: u16 = 85;
    /// Wait p1 seconds.
    pub const NAV_DELAY: u16 = 93;
    /// Turn to a heading: p1 deg, p2 deg/s, p3 direction, p4 relative.
    pub const CONDITION_YAW: u16 = 115;
    /// Jump to seq p1, p2 times.
    pub const DO_JUMP: u16 = 177;
    /// Set actuators: p1..p4 actuators 1..4, x / y actuators 5 / 6 (value * 1e7), z set index.
    pub const DO_SET_ACTUATOR: u16 = 187;
    /// Change speed: p1 speed type, p2 speed (m/s; -1 no change, -2 default).
    pub const DO_CHANGE_SPEED: u16 = 178;
    /// Camera trigger distance (surveys).
    pub const DO_SET_CAM_TRIGG_DIST: u16 = 206;
    /// Fence return point.
    pub const NAV_FENCE_RETURN_POINT: u16 = 5000;
    /// Inclusion polygon vertex; p1 vertex count.
    pub const NAV_FENCE_POLYGON_VERTEX_INCLUSION: u16 = 5001;
    /// Exclusion polygon vertex; p1 vertex count.
    pub const NAV_FENCE_POLYGON_VERTEX_EXCLUSION: u16 = 5002;
    /// Inclusion circle; p1 radius (m).
    pub const NAV_FENCE_CIRCLE_INCLUSION: u16 = 5003;
    /// Exclusion circle; p1 radius (m).
    pub const NAV_FENCE_CIRCLE_EXCLUSION: u16 = 5004;
    /// Rally point.
    pub const NAV_RALLY_POINT: u16 = 5100;
}

/// MAVLink `MAV_FRAME` ids that mission items use.
pub mod frame {
    /// Global, altitude AMSL (x/y are deg * 1e7 in MISSION_ITEM_INT).
    pub const GLOBAL: u8 = 0;
    /// No position: params 5-7 are not coordinates.
    pub const MISSION: u8 = 2;
    /// Global, altitude relative to home.
    pub const GLOBAL_RELATIVE_ALT: u8 = 3;
    /// Global, altitude AMSL (the `_INT` name).
    pub const GLOBAL_INT: u8 = 5;
    /// Global, altitude relative to home (the `_INT` name).
    pub const GLOBAL_RELATIVE_ALT_INT: u8 = 6;
    /// Global, altitude above terrain.
    pub const GLOBAL_TERRAIN_ALT: u8 = 10;
    /// Global, altitude above terrain (the `_INT` name).
    pub const GLOBAL_TERRAIN_ALT_INT: u8 = 11;

    /// Frames whose x/y are latitude/longitude (deg * 1e7 when stored in a [`super::MissionItem`]).
    pub fn is_global(frame: u8) -> bool {
        matches!(
            frame,
            GLOBAL
                | GLOBAL_RELATIVE_ALT
                | GLOBAL_INT
                | GLOBAL_RELATIVE_ALT_INT
                | GLOBAL_TERRAIN_ALT
                | GLOBAL_TERRAIN_ALT_INT
        )
    }

    /// Global frames whose z is relative to home rather than AMSL.
    pub fn is_relative_alt(frame: u8) -> bool {
        matches!(frame, GLOBAL_RELATIVE_ALT | GLOBAL_RELATIVE_ALT_INT)
    }
}

/// One mission item as it travels in `MISSION_ITEM_INT`, stored verbatim.
///
/// `x`/`y` are latitude/longitude in degrees * 1e7 for the global frames, raw integers for
/// `frame::MISSION`. `PartialEq` is IEEE equality (a NaN param makes two items unequal); use
/// [`MissionItem::bitwise_eq`] to compare items that carry NaN.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    /// `MAV_CMD` id.
    pub command: u16,
    /// `MAV_FRAME` id.
    pub frame: u8,
    /// param1..param4, NaN kept.
    pub params: [f32; 4],
    /// param5: latitude (deg * 1e7) or an integer.
    pub x: i32,
    /// param6: longitude (deg * 1e7) or an integer.
    pub y: i32,
    /// param7: altitude (m) in `frame`, NaN kept.
    pub z: f32,
    /// Autocontinue flag as sent (0/1).
    pub autocontinue: u8,
    /// "Current" flag as sent (0/1).
    pub current: u8,
}

impl MissionItem {
    /// Equality that treats two NaNs with the same bits as equal (round-trip tests).
    pub fn bitwise_eq(&self, other: &MissionItem) -> bool {
        self.command == other.command
            && self.frame == other.frame
            && self
                .params
                .iter()
                .zip(other.params.iter())
                .all(|(a, b)| a.to_bits() == b.to_bits())
            && self.x == other.x
            && self.y == other.y
            && self.z.to_bits() == other.z.to_bits()
            && self.autocontinue == other.autocontinue
            && self.current == other.current
    }

    /// Latitude in degrees (meaningful for global frames).
    pub fn lat_deg(&self) -> f64 {
        f64::from(self.x) * 1e-7
    }

    /// Longitude in degrees (meaningful for global frames).
    pub fn lon_deg(&self) -> f64 {
        f64::from(self.y) * 1e-7
    }
}

/// Whether every item of `a` equals the matching item of `b` bit for bit (NaN-aware).
pub fn items_bitwise_eq(a: &[MissionItem], b: &[MissionItem]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.bitwise_eq(y))
}

/// A loaded plan: mission items (PX4 convention, no home), home, fence and rally items.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Mission items, seq 0 first.
    pub items: Vec<MissionItem>,
    /// Planned home (`.plan` `plannedHomePosition`, `.waypoints` row 0), altitude AMSL.
    pub home: Option<Geodetic>,
    /// Geofence as fence mission items (mission type 1).
    pub fence: Vec<MissionItem>,
    /// Rally points as rally mission items (mission type 2).
    pub rally: Vec<MissionItem>,
    /// `.plan` `cruiseSpeed` (fixed wing, m/s).
    pub cruise_speed_mps: Option<f64>,
    /// `.plan` `hoverSpeed` (multicopter default mission speed, m/s).
    pub hover_speed_mps: Option<f64>,
}

/// Why a plan file could not be loaded. Every variant names the file; item errors also name
/// the item's mission index (seq after flattening), where it is in the file, and the field.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    /// The file could not be read.
    #[error("{file}: cannot read: {cause}")]
    Io {
        /// File.
        file: PathBuf,
        /// Cause (in the message, not a `#[source]`, so a chain printer shows it once).
        cause: std::io::Error,
    },
    /// The `.plan` file is not JSON.
    #[error("{file}: not valid JSON: {cause}")]
    Json {
        /// File.
        file: PathBuf,
        /// Cause (in the message, not a `#[source]`).
        cause: serde_json::Error,
    },
    /// The file is neither a QGC plan nor a `QGC WPL 110` file, or a top-level field is wrong.
    #[error("{file}: {problem}")]
    Format {
        /// File.
        file: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// One mission item (or fence/rally entry) is wrong.
    #[error("{file}: item {index} ({location}): field `{field}`: {problem}")]
    Item {
        /// File.
        file: PathBuf,
        /// Mission index the item would have had (0-based, PX4 convention), or the entry index
        /// within `geoFence`/`rallyPoints`.
        index: usize,
        /// Where it is in the file (JSON path, or `line N`).
        location: String,
        /// The offending field.
        field: String,
        /// What is wrong.
        problem: String,
    },
}

/// Load a plan file. `QGC WPL 110` files are recognised by their first line, anything else is
/// parsed as a QGroundControl `.plan`.
pub fn load(path: &Path) -> Result<Plan, PlanError> {
    let text = std::fs::read_to_string(path).map_err(|source| PlanError::Io {
        file: path.to_path_buf(),
        cause: source,
    })?;
    parse(&text, path)
}

/// Parse plan text; `file` is only used in error messages.
pub fn parse(text: &str, file: &Path) -> Result<Plan, PlanError> {
    if text.trim_start().starts_with("QGC WPL") {
        parse_waypoints(text, file)
    } else {
        parse_qgc_plan(text, file)
    }
}

/// Helper that builds errors for one file.
struct Ctx<'a> {
    file: &'a Path,
}

impl Ctx<'_> {
    fn format(&self, problem: impl Into<String>) -> PlanError {
        PlanError::Format {
            file: self.file.to_path_buf(),
            problem: problem.into(),
        }
    }

    fn item(
        &self,
        index: usize,
        location: &str,
        field: &str,
        problem: impl Into<String>,
    ) -> PlanError {
        PlanError::Item {
            file: self.file.to_path_buf(),
            index,
            location: location.to_string(),
            field: field.to_string(),
            problem: problem.into(),
        }
    }
}

/// Convert a latitude/longitude pair in degrees to the 1e7 integers, checking ranges.
fn latlon_e7(lat_deg: f64, lon_deg: f64) -> Result<(i32, i32), (&'static str, String)> {
    if !lat_deg.is_finite() || lat_deg.abs() > 90.0 {
        return Err((
            "latitude",
            format!("{lat_deg} is not a latitude in [-90, 90] deg"),
        ));
    }
    if !lon_deg.is_finite() || lon_deg.abs() > 180.0 {
        return Err((
            "longitude",
            format!("{lon_deg} is not a longitude in [-180, 180] deg"),
        ));
    }
    // In range, so the rounded values fit in i32 (|lat| * 1e7 <= 9e8 < 2^31).
    Ok((
        (lat_deg * 1e7).round() as i32,
        (lon_deg * 1e7).round() as i32,
    ))
}

/// Build an item from the seven float params the files carry. `p[4]`/`p[5]` are degrees for
/// global frames; for other frames they are integers stored as-is (NaN -> 0).
#[allow(clippy::too_many_arguments)]
fn item_from_params(
    command: u16,
    frame_id: u8,
    p: [f64; 7],
    autocontinue: bool,
    current: bool,
) -> Result<MissionItem, (&'static str, String)> {
    let (x, y) = if frame::is_global(frame_id) {
        latlon_e7(p[4], p[5])?
    } else {
        let int = |v: f64| {
            if v.is_finite() {
                v.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
            } else {
                0
            }
        };
        (int(p[4]), int(p[5]))
    };
    Ok(MissionItem {
        command,
        frame: frame_id,
        params: [p[0] as f32, p[1] as f32, p[2] as f32, p[3] as f32],
        x,
        y,
        z: p[6] as f32,
        autocontinue: u8::from(autocontinue),
        current: u8::from(current),
    })
}

/// Number or null (-> NaN) from a JSON value.
fn num_or_nan(v: &Value) -> Option<f64> {
    match v {
        Value::Null => Some(f64::NAN),
        Value::Number(n) => n.as_f64(),
        _ => None,
    }
}

/// QGroundControl `AltitudeMode` value for "calculated above terrain": the saved frame is AMSL
/// and the saved altitude is `AMSLAltAboveTerrain`, which must have been computed.
const QGC_ALT_MODE_CALC_ABOVE_TERRAIN: i64 = 3;

/// Parse one QGC SimpleItem object into a mission item (DO_JUMP target not yet shifted).
fn parse_simple_item(
    ctx: &Ctx<'_>,
    v: &Value,
    index: usize,
    location: &str,
) -> Result<MissionItem, PlanError> {
    let obj = v
        .as_object()
        .ok_or_else(|| ctx.item(index, location, "", "not a JSON object"))?;
    let command = obj.get("command").and_then(Value::as_u64).ok_or_else(|| {
        ctx.item(
            index,
            location,
            "command",
            "missing or not a non-negative integer",
        )
    })?;
    let command = u16::try_from(command).map_err(|_| {
        ctx.item(
            index,
            location,
            "command",
            format!("{command} does not fit a MAV_CMD (u16)"),
        )
    })?;
    let frame_id = obj.get("frame").and_then(Value::as_u64).ok_or_else(|| {
        ctx.item(
            index,
            location,
            "frame",
            "missing or not a non-negative integer",
        )
    })?;
    let frame_id = u8::try_from(frame_id).map_err(|_| {
        ctx.item(
            index,
            location,
            "frame",
            format!("{frame_id} does not fit a MAV_FRAME (u8)"),
        )
    })?;
    let params = obj
        .get("params")
        .and_then(Value::as_array)
        .ok_or_else(|| ctx.item(index, location, "params", "missing or not an array"))?;
    if params.len() != 7 {
        return Err(ctx.item(
            index,
            location,
            "params",
            format!("has {} entries, expected 7", params.len()),
        ));
    }
    let mut p = [0.0f64; 7];
    for (i, (slot, value)) in p.iter_mut().zip(params).enumerate() {
        *slot = num_or_nan(value).ok_or_else(|| {
            ctx.item(
                index,
                location,
                &format!("params[{i}]"),
                "not a number or null",
            )
        })?;
    }
    let autocontinue = match obj.get("autoContinue") {
        None => true,
        Some(Value::Bool(b)) => *b,
        Some(_) => return Err(ctx.item(index, location, "autoContinue", "not a boolean")),
    };
    if let Some(mode) = obj.get("AltitudeMode") {
        let mode = mode
            .as_i64()
            .ok_or_else(|| ctx.item(index, location, "AltitudeMode", "not an integer"))?;
        if mode == QGC_ALT_MODE_CALC_ABOVE_TERRAIN {
            match obj.get("AMSLAltAboveTerrain") {
                Some(Value::Number(_)) => {}
                _ => {
                    return Err(ctx.item(
                        index,
                        location,
                        "AMSLAltAboveTerrain",
                        "AltitudeMode 3 (calculated above terrain) needs the AMSL altitude QGroundControl computes from terrain data; it is null",
                    ));
                }
            }
        }
    }
    if let Some(alt) = obj.get("Altitude")
        && num_or_nan(alt).is_none()
    {
        return Err(ctx.item(index, location, "Altitude", "not a number or null"));
    }
    item_from_params(command, frame_id, p, autocontinue, false).map_err(|(field, problem)| {
        let field = if field == "latitude" {
            "params[4] (latitude)"
        } else {
            "params[5] (longitude)"
        };
        ctx.item(index, location, field, problem)
    })
}

/// Shift DO_JUMP targets from the files' numbering (home = 0) to PX4 seq, checking range.
fn fix_jumps(
    ctx: &Ctx<'_>,
    items: &mut [MissionItem],
    locations: &[String],
) -> Result<(), PlanError> {
    let count = items.len();
    for (seq, item) in items.iter_mut().enumerate() {
        if item.command != cmd::DO_JUMP {
            continue;
        }
        let target = f64::from(item.params[0]);
        let location = locations.get(seq).map(String::as_str).unwrap_or("");
        if !target.is_finite()
            || target.fract() != 0.0
            || target < 1.0
            || target - 1.0 >= count as f64
        {
            return Err(ctx.item(
                seq,
                location,
                "params[0] (jump target)",
                format!(
                    "{target} is not an item number in 1..={count} (the file counts home as 0)"
                ),
            ));
        }
        item.params[0] = (target - 1.0) as f32;
    }
    Ok(())
}

/// Parse a QGroundControl `.plan` (fileType "Plan", mission version 2).
pub fn parse_qgc_plan(text: &str, file: &Path) -> Result<Plan, PlanError> {
    let ctx = Ctx { file };
    let root: Value = serde_json::from_str(text).map_err(|source| PlanError::Json {
        file: file.to_path_buf(),
        cause: source,
    })?;
    match root.get("fileType").and_then(Value::as_str) {
        Some("Plan") => {}
        Some(other) => {
            return Err(ctx.format(format!("fileType is \"{other}\", expected \"Plan\"")));
        }
        None => return Err(ctx.format("no \"fileType\": \"Plan\"; not a QGroundControl plan")),
    }
    let mission = root
        .get("mission")
        .and_then(Value::as_object)
        .ok_or_else(|| ctx.format("no \"mission\" object"))?;
    if let Some(v) = mission.get("version").and_then(Value::as_i64)
        && v != 2
    {
        return Err(ctx.format(format!(
            "mission.version is {v}; only version 2 (QGroundControl 3.3 and later) is supported"
        )));
    }
    let home = match mission.get("plannedHomePosition") {
        None | Some(Value::Null) => None,
        Some(Value::Array(a)) if a.len() == 3 => {
            let get = |i: usize| a.get(i).and_then(Value::as_f64);
            match (get(0), get(1), get(2)) {
                (Some(lat), Some(lon), Some(alt))
                    if latlon_e7(lat, lon).is_ok() && alt.is_finite() =>
                {
                    Some(Geodetic {
                        lat_deg: lat,
                        lon_deg: lon,
                        alt_amsl_m: alt,
                    })
                }
                _ => {
                    return Err(ctx.format(
                        "mission.plannedHomePosition is not [lat deg, lon deg, alt AMSL m]",
                    ));
                }
            }
        }
        Some(_) => {
            return Err(
                ctx.format("mission.plannedHomePosition is not [lat deg, lon deg, alt AMSL m]")
            );
        }
    };
    let speed = |name: &str| -> Result<Option<f64>, PlanError> {
        match mission.get(name) {
            None | Some(Value::Null) => Ok(None),
            Some(v) => v
                .as_f64()
                .filter(|s| s.is_finite() && *s >= 0.0)
                .map(Some)
                .ok_or_else(|| ctx.format(format!("mission.{name} is not a speed in m/s"))),
        }
    };
    let cruise_speed_mps = speed("cruiseSpeed")?;
    let hover_speed_mps = speed("hoverSpeed")?;

    let list = mission
        .get("items")
        .and_then(Value::as_array)
        .ok_or_else(|| ctx.format("mission.items is missing or not an array"))?;
    let mut items = Vec::new();
    let mut locations = Vec::new();
    for (i, entry) in list.iter().enumerate() {
        let location = format!("mission.items[{i}]");
        let kind = entry.get("type").and_then(Value::as_str);
        match kind {
            Some("SimpleItem") => {
                items.push(parse_simple_item(&ctx, entry, items.len(), &location)?);
                locations.push(location);
            }
            Some("ComplexItem") => {
                let complex = entry
                    .get("complexItemType")
                    .and_then(Value::as_str)
                    .unwrap_or("?");
                let inner = entry
                    .get("TransectStyleComplexItem")
                    .and_then(|t| t.get("Items"))
                    .or_else(|| entry.get("Items"))
                    .and_then(Value::as_array);
                let Some(inner) = inner else {
                    return Err(ctx.item(
                        items.len(),
                        &location,
                        "TransectStyleComplexItem.Items",
                        format!(
                            "complex item \"{complex}\" stores only its parameters (QGroundControl regenerates its items when it \
                             loads the plan, e.g. StructureScan and landing patterns); chadc-sitl does not generate them: \
                             replace it with waypoints, a survey or a corridor scan"
                        ),
                    ));
                };
                for (k, sub) in inner.iter().enumerate() {
                    let sub_location = format!("{location}.TransectStyleComplexItem.Items[{k}]");
                    items.push(parse_simple_item(&ctx, sub, items.len(), &sub_location)?);
                    locations.push(sub_location);
                }
            }
            Some(other) => {
                return Err(ctx.item(
                    items.len(),
                    &location,
                    "type",
                    format!("\"{other}\" is neither SimpleItem nor ComplexItem"),
                ));
            }
            None => return Err(ctx.item(items.len(), &location, "type", "missing")),
        }
    }
    if let Some(first) = items.first_mut() {
        first.current = 1;
    }
    fix_jumps(&ctx, &mut items, &locations)?;

    let fence = match root.get("geoFence") {
        None | Some(Value::Null) => Vec::new(),
        Some(g) => parse_geofence(&ctx, g)?,
    };
    let rally = match root.get("rallyPoints") {
        None | Some(Value::Null) => Vec::new(),
        Some(r) => parse_rally(&ctx, r)?,
    };
    Ok(Plan {
        items,
        home,
        fence,
        rally,
        cruise_speed_mps,
        hover_speed_mps,
    })
}

/// Fence item with a global position (MAVSDK and QGC send fence vertices in GLOBAL).
fn fence_item(
    command: u16,
    p1: f32,
    lat_deg: f64,
    lon_deg: f64,
) -> Result<MissionItem, (&'static str, String)> {
    let (x, y) = latlon_e7(lat_deg, lon_deg)?;
    Ok(MissionItem {
        command,
        frame: frame::GLOBAL,
        params: [p1, 0.0, 0.0, 0.0],
        x,
        y,
        z: 0.0,
        autocontinue: 1,
        current: 0,
    })
}

/// `[lat, lon]` pair from JSON.
fn latlon_pair(v: &Value) -> Option<(f64, f64)> {
    let a = v.as_array()?;
    Some((a.first()?.as_f64()?, a.get(1)?.as_f64()?))
}

/// `geoFence` (version 2): inclusion/exclusion polygons and circles, as fence mission items.
fn parse_geofence(ctx: &Ctx<'_>, g: &Value) -> Result<Vec<MissionItem>, PlanError> {
    let mut out = Vec::new();
    if let Some(polygons) = g.get("polygons").and_then(Value::as_array) {
        for (i, poly) in polygons.iter().enumerate() {
            let location = format!("geoFence.polygons[{i}]");
            let inclusion = poly
                .get("inclusion")
                .and_then(Value::as_bool)
                .unwrap_or(true);
            let vertices = poly
                .get("polygon")
                .and_then(Value::as_array)
                .ok_or_else(|| ctx.item(i, &location, "polygon", "missing or not an array"))?;
            if vertices.len() < 3 || vertices.len() > usize::from(u16::MAX) {
                return Err(ctx.item(
                    i,
                    &location,
                    "polygon",
                    format!(
                        "has {} vertices, a polygon needs at least 3",
                        vertices.len()
                    ),
                ));
            }
            let command = if inclusion {
                cmd::NAV_FENCE_POLYGON_VERTEX_INCLUSION
            } else {
                cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION
            };
            for (k, vertex) in vertices.iter().enumerate() {
                let (lat, lon) = latlon_pair(vertex).ok_or_else(|| {
                    ctx.item(i, &location, &format!("polygon[{k}]"), "not [lat, lon]")
                })?;
                let item = fence_item(command, vertices.len() as f32, lat, lon).map_err(
                    |(_, problem)| ctx.item(i, &location, &format!("polygon[{k}]"), problem),
                )?;
                out.push(item);
            }
        }
    }
    if let Some(circles) = g.get("circles").and_then(Value::as_array) {
        for (i, c) in circles.iter().enumerate() {
            let location = format!("geoFence.circles[{i}]");
            let inclusion = c.get("inclusion").and_then(Value::as_bool).unwrap_or(true);
            let circle = c
                .get("circle")
                .ok_or_else(|| ctx.item(i, &location, "circle", "missing"))?;
            let (lat, lon) = circle.get("center").and_then(latlon_pair).ok_or_else(|| {
                ctx.item(i, &location, "circle.center", "missing or not [lat, lon]")
            })?;
            let radius = circle
                .get("radius")
                .and_then(Value::as_f64)
                .filter(|r| r.is_finite() && *r > 0.0)
                .ok_or_else(|| {
                    ctx.item(
                        i,
                        &location,
                        "circle.radius",
                        "missing or not a positive radius in m",
                    )
                })?;
            let command = if inclusion {
                cmd::NAV_FENCE_CIRCLE_INCLUSION
            } else {
                cmd::NAV_FENCE_CIRCLE_EXCLUSION
            };
            out.push(
                fence_item(command, radius as f32, lat, lon)
                    .map_err(|(_, problem)| ctx.item(i, &location, "circle.center", problem))?,
            );
        }
    }
    Ok(out)
}

/// `rallyPoints` (version 2): `points` of `[lat, lon, alt relative]`, as rally mission items.
fn parse_rally(ctx: &Ctx<'_>, r: &Value) -> Result<Vec<MissionItem>, PlanError> {
    let mut out = Vec::new();
    if let Some(points) = r.get("points").and_then(Value::as_array) {
        for (i, p) in points.iter().enumerate() {
            let location = format!("rallyPoints.points[{i}]");
            let a = p
                .as_array()
                .filter(|a| a.len() == 3)
                .ok_or_else(|| ctx.item(i, &location, "", "not [lat, lon, alt]"))?;
            let get = |k: usize| a.get(k).and_then(Value::as_f64);
            let (Some(lat), Some(lon), Some(alt)) = (get(0), get(1), get(2)) else {
                return Err(ctx.item(i, &location, "", "not [lat, lon, alt]"));
            };
            let (x, y) = latlon_e7(lat, lon)
                .map_err(|(field, problem)| ctx.item(i, &location, field, problem))?;
            out.push(MissionItem {
                command: cmd::NAV_RALLY_POINT,
                frame: frame::GLOBAL_RELATIVE_ALT,
                params: [0.0; 4],
                x,
                y,
                z: alt as f32,
                autocontinue: 1,
                current: 0,
            });
        }
    }
    Ok(out)
}

/// Parse a `QGC WPL 110` file. Row 0 is home (kept as [`Plan::home`], not a mission item);
/// rows 1.. become items 0... Columns (tab- or space-separated): index, current, frame,
/// command, p1, p2, p3, p4, lat/x, lon/y, alt/z, autocontinue.
pub fn parse_waypoints(text: &str, file: &Path) -> Result<Plan, PlanError> {
    let ctx = Ctx { file };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    match lines.next() {
        Some((_, header))
            if header.split_whitespace().collect::<Vec<_>>() == ["QGC", "WPL", "110"] => {}
        Some((_, header)) => {
            return Err(ctx.format(format!(
                "first line is \"{}\", expected \"QGC WPL 110\"",
                header.trim()
            )));
        }
        None => return Err(ctx.format("empty file")),
    }
    const COLUMNS: [&str; 12] = [
        "index",
        "current",
        "frame",
        "command",
        "param1",
        "param2",
        "param3",
        "param4",
        "x/latitude",
        "y/longitude",
        "z/altitude",
        "autocontinue",
    ];
    let mut home = None;
    let mut items = Vec::new();
    let mut locations = Vec::new();
    for (row, (line_no, line)) in lines.enumerate() {
        let location = format!("line {}", line_no + 1);
        // Row r is home for r == 0, mission item r - 1 otherwise.
        let index = row.saturating_sub(1);
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != COLUMNS.len() {
            return Err(ctx.item(
                index,
                &location,
                "",
                format!("has {} columns, expected 12", fields.len()),
            ));
        }
        let mut v = [0.0f64; 12];
        for (k, (slot, text)) in v.iter_mut().zip(&fields).enumerate() {
            *slot = match text.to_ascii_lowercase().as_str() {
                "nan" => f64::NAN,
                t => t.parse::<f64>().map_err(|_| {
                    ctx.item(
                        index,
                        &location,
                        COLUMNS[k],
                        format!("\"{text}\" is not a number"),
                    )
                })?,
            };
        }
        let int_col = |k: usize, max: f64| -> Result<f64, PlanError> {
            let x = v[k];
            if x.is_finite() && x.fract() == 0.0 && (0.0..=max).contains(&x) {
                Ok(x)
            } else {
                Err(ctx.item(
                    index,
                    &location,
                    COLUMNS[k],
                    format!("{x} is not an integer in 0..={max}"),
                ))
            }
        };
        if int_col(0, f64::from(u32::MAX))? as usize != row {
            return Err(ctx.item(
                index,
                &location,
                "index",
                format!(
                    "is {}, expected {row} (rows must be numbered 0, 1, 2, ...)",
                    v[0]
                ),
            ));
        }
        let current = int_col(1, 1.0)? != 0.0;
        let frame_id = int_col(2, f64::from(u8::MAX))? as u8;
        let command = int_col(3, f64::from(u16::MAX))? as u16;
        let autocontinue = int_col(11, 1.0)? != 0.0;
        if row == 0 {
            latlon_e7(v[8], v[9]).map_err(|(field, problem)| {
                ctx.item(0, &location, field, format!("home: {problem}"))
            })?;
            if !v[10].is_finite() {
                return Err(ctx.item(0, &location, "z/altitude", "home altitude is not a number"));
            }
            home = Some(Geodetic {
                lat_deg: v[8],
                lon_deg: v[9],
                alt_amsl_m: v[10],
            });
            continue;
        }
        let p = [v[4], v[5], v[6], v[7], v[8], v[9], v[10]];
        let item = item_from_params(command, frame_id, p, autocontinue, current).map_err(
            |(field, problem)| {
                ctx.item(
                    index,
                    &location,
                    if field == "latitude" {
                        "x/latitude"
                    } else {
                        "y/longitude"
                    },
                    problem,
                )
            },
        )?;
        items.push(item);
        locations.push(location);
    }
    if !items.is_empty() && items.iter().all(|i| i.current == 0) {
        items[0].current = 1;
    }
    fix_jumps(&ctx, &mut items, &locations)?;
    Ok(Plan {
        items,
        home,
        fence: Vec::new(),
        rally: Vec::new(),
        cruise_speed_mps: None,
        hover_speed_mps: None,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    fn p(name: &str) -> PathBuf {
        PathBuf::from(name)
    }

    const SMALL_PLAN: &str = r#"{
        "fileType": "Plan",
        "geoFence": {"circles": [{"circle": {"center": [47.3977, 8.5456], "radius": 150}, "inclusion": true, "version": 1}],
                     "polygons": [{"inclusion": false, "polygon": [[47.398, 8.546], [47.398, 8.547], [47.399, 8.547]], "version": 1}],
                     "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": 15, "firmwareType": 12, "globalPlanAltitudeMode": 1, "hoverSpeed": 5,
            "items": [
                {"AMSLAltAboveTerrain": null, "Altitude": 10, "AltitudeMode": 1, "autoContinue": true, "command": 22,
                 "doJumpId": 1, "frame": 3, "params": [0, 0, 0, null, 47.397742, 8.545594, 10], "type": "SimpleItem"},
                {"AMSLAltAboveTerrain": null, "Altitude": 10, "AltitudeMode": 1, "autoContinue": true, "command": 16,
                 "doJumpId": 2, "frame": 3, "params": [2, 0.5, 0, null, 47.3981, 8.545594, 10], "type": "SimpleItem"},
                {"autoContinue": true, "command": 177, "doJumpId": 3, "frame": 2, "params": [2, 3, 0, 0, 0, 0, 0], "type": "SimpleItem"},
                {"autoContinue": true, "command": 20, "doJumpId": 4, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"}
            ],
            "plannedHomePosition": [47.397742, 8.545594, 488], "vehicleType": 2, "version": 2
        },
        "rallyPoints": {"points": [[47.3985, 8.5460, 20]], "version": 2},
        "version": 1
    }"#;

    #[test]
    fn qgc_plan_items_home_fence_rally_and_jump_target() {
        let plan = parse(SMALL_PLAN, &p("small.plan")).unwrap();
        assert_eq!(plan.items.len(), 4);
        let t = plan.items[0];
        assert_eq!(
            (t.command, t.frame, t.x, t.y, t.z, t.current),
            (22, 3, 473_977_420, 85_455_940, 10.0, 1)
        );
        assert!(t.params[3].is_nan(), "null param stays NaN");
        assert_eq!(plan.items[1].params[..2], [2.0, 0.5]);
        assert_eq!(plan.items[1].current, 0);
        // DO_JUMP to the file's item 2 (home = 0) is PX4 seq 1; repeat count untouched.
        assert_eq!(
            (plan.items[2].params[0], plan.items[2].params[1]),
            (1.0, 3.0)
        );
        assert_eq!(plan.items[3].command, cmd::NAV_RETURN_TO_LAUNCH);
        assert_eq!(
            plan.home,
            Some(Geodetic {
                lat_deg: 47.397742,
                lon_deg: 8.545594,
                alt_amsl_m: 488.0
            })
        );
        assert_eq!(
            (plan.hover_speed_mps, plan.cruise_speed_mps),
            (Some(5.0), Some(15.0))
        );
        assert_eq!(plan.fence.len(), 4);
        assert!(plan.fence[..3].iter().all(|f| f.command == cmd::NAV_FENCE_POLYGON_VERTEX_EXCLUSION && f.params[0] == 3.0));
        assert_eq!(
            (plan.fence[3].command, plan.fence[3].params[0]),
            (cmd::NAV_FENCE_CIRCLE_INCLUSION, 150.0)
        );
        assert_eq!(plan.rally.len(), 1);
        assert_eq!(
            (plan.rally[0].command, plan.rally[0].z, plan.rally[0].x),
            (cmd::NAV_RALLY_POINT, 20.0, 473_985_000)
        );
    }

    #[test]
    fn plan_errors_name_file_index_and_field() {
        let bad = SMALL_PLAN.replace(
            "[2, 0.5, 0, null, 47.3981, 8.545594, 10]",
            "[2, 0.5, 0, null, 97.3981, 8.545594, 10]",
        );
        let err = parse(&bad, &p("bad.plan")).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, PlanError::Item { index: 1, .. }), "{msg}");
        assert!(
            msg.contains("bad.plan")
                && msg.contains("mission.items[1]")
                && msg.contains("params[4] (latitude)"),
            "{msg}"
        );

        let bad = SMALL_PLAN.replace(
            "\"params\": [0, 0, 0, 0, 0, 0, 0]",
            "\"params\": [0, 0, 0, 0, 0, 0]",
        );
        let msg = parse(&bad, &p("short.plan")).unwrap_err().to_string();
        assert!(
            msg.contains("item 3") && msg.contains("`params`") && msg.contains("expected 7"),
            "{msg}"
        );

        let bad = SMALL_PLAN.replace("[2, 3, 0, 0, 0, 0, 0]", "[9, 3, 0, 0, 0, 0, 0]");
        let msg = parse(&bad, &p("jump.plan")).unwrap_err().to_string();
        assert!(
            msg.contains("item 2") && msg.contains("jump target"),
            "{msg}"
        );

        let bad = SMALL_PLAN.replace(
            "\"AltitudeMode\": 1, \"autoContinue\": true, \"command\": 16",
            "\"AltitudeMode\": 3, \"autoContinue\": true, \"command\": 16",
        );
        let msg = parse(&bad, &p("terrain.plan")).unwrap_err().to_string();
        assert!(msg.contains("AMSLAltAboveTerrain"), "{msg}");

        let msg = parse("{\"fileType\": \"GeoFence\"}", &p("f.plan"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("expected \"Plan\""), "{msg}");
        assert!(matches!(
            parse("{not json", &p("j.plan")),
            Err(PlanError::Json { .. })
        ));
        assert!(matches!(
            load(Path::new("/nonexistent/x.plan")),
            Err(PlanError::Io { .. })
        ));
    }

    #[test]
    fn corridor_scan_items_are_flattened_in_order() {
        let text = r#"{"fileType": "Plan", "version": 1, "groundStation": "QGroundControl", "mission": {"version": 2, "items": [
            {"type": "SimpleItem", "command": 22, "frame": 3, "autoContinue": true, "params": [0, 0, 0, null, 47.3977, 8.5456, 12]},
            {"type": "ComplexItem", "complexItemType": "CorridorScan", "version": 3, "CorridorWidth": 20, "EntryPoint": 0,
             "polyline": [[47.3978, 8.5456], [47.3982, 8.5456]],
             "TransectStyleComplexItem": {"version": 2, "TurnAroundDistance": 0, "Items": [
                {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "doJumpId": 2, "params": [0, 0, 0, null, 47.3978, 8.5455, 12]},
                {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "doJumpId": 3, "params": [0, 0, 0, null, 47.3982, 8.5455, 12]},
                {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": true, "doJumpId": 4, "params": [0, 0, 0, null, 47.3982, 8.5457, 12]}]}},
            {"type": "SimpleItem", "command": 177, "frame": 2, "autoContinue": true, "params": [3, 1, 0, 0, 0, 0, 0]},
            {"type": "SimpleItem", "command": 20, "frame": 2, "autoContinue": true, "params": [0, 0, 0, 0, 0, 0, 0]}]}}"#;
        let plan = parse(text, &p("corridor.plan")).unwrap();
        assert_eq!(
            plan.items.iter().map(|i| i.command).collect::<Vec<_>>(),
            [22, 16, 16, 16, 177, 20]
        );
        assert_eq!(
            (plan.items[2].x, plan.items[2].y),
            (473_982_000, 85_455_000)
        );
        assert_eq!(
            plan.items[4].params[0], 2.0,
            "jump to the corridor's second waypoint (file item 3)"
        );
        assert_eq!(plan.home, None);
    }

    #[test]
    fn complex_item_without_stored_items_is_an_error() {
        let text = r#"{"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": [
            {"type": "ComplexItem", "complexItemType": "StructureScan", "version": 3}]}}"#;
        let msg = parse(text, &p("s.plan")).unwrap_err().to_string();
        assert!(
            msg.contains("StructureScan") && msg.contains("TransectStyleComplexItem.Items"),
            "{msg}"
        );
    }

    const WAYPOINTS: &str = "QGC WPL 110\n\
        0\t1\t0\t16\t0\t0\t0\t0\t47.397742\t8.545594\t488.000000\t1\n\
        1\t0\t3\t22\t0\t0\t0\tnan\t47.397742\t8.545594\t10.000000\t1\n\
        2\t0\t3\t16\t0\t0\t0\t0\t47.398102\t8.545594\t10.000000\t1\n\
        3\t0\t2\t177\t2\t1\t0\t0\t0\t0\t0\t1\n\
        4\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1\n";

    #[test]
    fn waypoints_skip_home_row_and_keep_it_as_home() {
        let plan = parse(WAYPOINTS, &p("sq.waypoints")).unwrap();
        assert_eq!(plan.items.len(), 4);
        assert_eq!(
            plan.home,
            Some(Geodetic {
                lat_deg: 47.397742,
                lon_deg: 8.545594,
                alt_amsl_m: 488.0
            })
        );
        assert_eq!(
            (plan.items[0].command, plan.items[0].current),
            (22, 1),
            "no current row: item 0 made current"
        );
        assert!(plan.items[0].params[3].is_nan());
        assert_eq!(plan.items[1].x, 473_981_020);
        assert_eq!(plan.items[2].params[0], 1.0, "jump to file row 2 is seq 1");
        assert_eq!(plan.items[3].command, cmd::NAV_LAND);
    }

    #[test]
    fn waypoints_errors_name_line_and_column() {
        let bad = WAYPOINTS.replace("2\t0\t3\t16\t0", "2\t0\t3\tx16\t0");
        let msg = parse(&bad, &p("w.waypoints")).unwrap_err().to_string();
        assert!(
            msg.contains("w.waypoints")
                && msg.contains("item 1")
                && msg.contains("line 4")
                && msg.contains("`command`"),
            "{msg}"
        );
        let bad = WAYPOINTS.replace("3\t0\t2\t177", "7\t0\t2\t177");
        let msg = parse(&bad, &p("w.waypoints")).unwrap_err().to_string();
        assert!(msg.contains("`index`"), "{msg}");
        let msg = parse("QGC WPL 120\n", &p("v.waypoints"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("QGC WPL 110"), "{msg}");
    }

    /// The plans shipped in `mission/plans/`.
    pub(crate) fn shipped(name: &str) -> Plan {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("mission/plans")
            .join(name);
        load(&path).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn every_shipped_plan_parses_to_the_expected_items() {
        let home = Geodetic {
            lat_deg: 47.397742,
            lon_deg: 8.545594,
            alt_amsl_m: 488.0,
        };
        let square = shipped("square.plan");
        let cmds = |p: &Plan| p.items.iter().map(|i| i.command).collect::<Vec<_>>();
        assert_eq!(cmds(&square), [22, 16, 16, 16, 16, 20]);
        assert_eq!(square.home, Some(home));
        let wpl = shipped("square.waypoints");
        assert_eq!(cmds(&wpl), cmds(&square));
        assert_eq!(wpl.home, Some(home));
        for (a, b) in square.items.iter().zip(&wpl.items) {
            assert_eq!(
                (a.x, a.y, a.z, a.frame),
                (b.x, b.y, b.z, b.frame),
                "the .waypoints square is the .plan square"
            );
        }
        // Corner 2 is 40 m north and 40 m east of home.
        let c = crate::frames::geodetic_to_ned(
            &home,
            &Geodetic {
                lat_deg: square.items[2].lat_deg(),
                lon_deg: square.items[2].lon_deg(),
                alt_amsl_m: 488.0,
            },
        );
        assert!(
            (c.x - 40.0).abs() < 0.05 && (c.y - 40.0).abs() < 0.05,
            "{c:?}"
        );

        let jump = shipped("do_jump.plan");
        assert_eq!(cmds(&jump), [22, 178, 16, 16, 177, 19, 115, 21]);
        assert_eq!(
            jump.items[4].params[..2],
            [2.0, 2.0],
            "jump to seq 2 (waypoint A), repeat 2"
        );

        let survey = shipped("survey.plan");
        assert_eq!(survey.items.len(), 12);
        assert_eq!(
            survey
                .items
                .iter()
                .filter(|i| i.command == cmd::NAV_WAYPOINT)
                .count(),
            8
        );
        assert_eq!(
            survey
                .items
                .iter()
                .filter(|i| i.command == cmd::DO_SET_CAM_TRIGG_DIST)
                .count(),
            2
        );
        assert_eq!((survey.fence.len(), survey.rally.len()), (4, 1));
        for plan in [&square, &wpl, &jump, &survey] {
            assert_eq!(
                plan.items.iter().filter(|i| i.current == 1).count(),
                1,
                "exactly one current item"
            );
        }
    }

    #[test]
    fn mangled_plan_files_error_instead_of_panicking() {
        let mut rng = crate::testutil::Lcg(3);
        let sources = [
            std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/plans/survey.plan"),
            )
            .unwrap(),
            std::fs::read_to_string(
                Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/plans/square.waypoints"),
            )
            .unwrap(),
        ];
        let junk = [
            "null",
            "-1",
            "1e308",
            "\"x\"",
            "[]",
            "{}",
            "99999999999",
            "0.5",
            "\t",
            "\n",
            "nan",
            "-0",
        ];
        let mut errors = 0;
        for _ in 0..400 {
            let src = rng.pick(&[0usize, 1]);
            let mut text = sources[src].clone();
            for _ in 0..1 + rng.next() % 3 {
                // Replace a short span with junk, or truncate.
                let len = text.len();
                if len == 0 {
                    break;
                }
                let at = (rng.next() as usize) % len;
                let at = (0..=at)
                    .rev()
                    .find(|i| text.is_char_boundary(*i))
                    .unwrap_or(0);
                if rng.one_in(5) {
                    text.truncate(at);
                } else {
                    let end = (at + 1 + (rng.next() as usize) % 6).min(text.len());
                    let end = (end..=text.len())
                        .find(|i| text.is_char_boundary(*i))
                        .unwrap_or(text.len());
                    text.replace_range(at..end, rng.pick(&junk));
                }
            }
            match parse(&text, &p("fuzz")) {
                Ok(plan) => {
                    for item in &plan.items {
                        if frame::is_global(item.frame) {
                            assert!(
                                item.x.unsigned_abs() <= 900_000_000
                                    && item.y.unsigned_abs() <= 1_800_000_000
                            );
                        }
                    }
                }
                Err(e) => {
                    errors += 1;
                    assert!(
                        e.to_string().starts_with("fuzz"),
                        "errors name the file: {e}"
                    );
                }
            }
        }
        assert!(errors > 100, "most mangled files are rejected ({errors})");
    }

    #[test]
    fn bitwise_eq_handles_nan() {
        let a = MissionItem {
            command: 16,
            frame: 6,
            params: [0.0, 0.0, 0.0, f32::NAN],
            x: 1,
            y: 2,
            z: 3.0,
            autocontinue: 1,
            current: 0,
        };
        assert_ne!(a, a, "IEEE equality: NaN != NaN");
        assert!(a.bitwise_eq(&a));
        let mut b = a;
        b.z = 3.5;
        assert!(!a.bitwise_eq(&b));
    }
}
