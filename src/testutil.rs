//! Test support shared by the unit tests of several modules: the deterministic RNG of the fuzz
//! tests, mission item fixtures, and a kinematic vehicle that flies a [`MissionExecutor`].
//! MAVLink-level scripts (uploads and downloads through the mission protocol) live beside the
//! protocol, in `link::mission::testutil`, since only `src/link/` imports `mavlink`.

use nalgebra::Vector3;

use crate::autopilot::mission_exec::item::wrap_pi;
use crate::autopilot::mission_exec::{ExecEvent, MissionExecutor, SetpointKind, VehicleSnapshot};
use crate::frames::{self, Geodetic};
use crate::plan::{MissionItem, cmd, frame};

/// Deterministic pseudo-random numbers for the fuzz tests (no external crates): a 64-bit LCG
/// (Knuth's MMIX constants) whose state is the public field, so a test can seed it.
pub(crate) struct Lcg(pub(crate) u64);

impl Lcg {
    /// The next 31 bits (the state's high bits).
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }

    /// True with probability 1/n.
    pub(crate) fn one_in(&mut self, n: u64) -> bool {
        self.next().is_multiple_of(n)
    }

    pub(crate) fn pick<T: Copy>(&mut self, v: &[T]) -> T {
        v[(self.next() as usize) % v.len()]
    }

    /// A float that is often hostile: NaN, infinities, huge, negative, small.
    pub(crate) fn float(&mut self) -> f32 {
        let r = self.next();
        match r % 8 {
            0 => f32::NAN,
            1 => f32::INFINITY,
            2 => f32::NEG_INFINITY,
            3 => f32::MAX,
            4 => -((r % 1000) as f32),
            _ => (r % 2000) as f32 * 0.05,
        }
    }
}

/// NaN as an item param ("default").
pub(crate) const NAN: f32 = f32::NAN;

/// A global-relative (frame 6) item `north_m`/`east_m` from the default home, `alt_m` up.
pub(crate) fn item_at(
    command: u16,
    north_m: f64,
    east_m: f64,
    alt_m: f32,
    params: [f32; 4],
) -> MissionItem {
    let g = frames::ned_to_geodetic(&Geodetic::default(), Vector3::new(north_m, east_m, 0.0));
    MissionItem {
        command,
        frame: frame::GLOBAL_RELATIVE_ALT_INT,
        params,
        x: (g.lat_deg * 1e7).round() as i32,
        y: (g.lon_deg * 1e7).round() as i32,
        z: alt_m,
        autocontinue: 1,
        current: 0,
    }
}

/// An item without a position (frame 2, MISSION).
pub(crate) fn item_misc(command: u16, params: [f32; 4]) -> MissionItem {
    MissionItem {
        command,
        frame: frame::MISSION,
        params,
        x: 0,
        y: 0,
        z: 0.0,
        autocontinue: 1,
        current: 0,
    }
}

/// A waypoint at raw lat/lon (deg * 1e7), frame 3, acceptance 1 m, yaw along the leg.
pub(crate) fn waypoint_e7(lat_e7: i32, lon_e7: i32, alt_m: f32) -> MissionItem {
    MissionItem {
        command: cmd::NAV_WAYPOINT,
        frame: frame::GLOBAL_RELATIVE_ALT,
        params: [0.0, 1.0, 0.0, NAN],
        x: lat_e7,
        y: lon_e7,
        z: alt_m,
        autocontinue: 1,
        current: 0,
    }
}

/// What MAVSDK uploads for `n` waypoints: each followed by a DO_CHANGE_SPEED (frame 2, z NaN),
/// `current` set on item 0.
pub(crate) fn mavsdk_mission(n: usize) -> Vec<MissionItem> {
    let mut v = Vec::new();
    for i in 0..n {
        v.push(waypoint_e7(
            473_977_420 + 3_600 * i as i32,
            85_455_940,
            10.0,
        ));
        v.push(MissionItem {
            z: NAN,
            ..item_misc(cmd::DO_CHANGE_SPEED, [1.0, 5.0, -1.0, 0.0])
        });
    }
    v[0].current = 1;
    v
}

/// A kinematic vehicle that flies a [`MissionExecutor`]'s setpoints: moves toward the setpoint
/// at its speed, climbs/descends at 2 m/s, turns at 90 deg/s, lands when it reaches the ground
/// while landing.
pub(crate) struct KinematicVehicle {
    pub(crate) v: VehicleSnapshot,
    pub(crate) t_us: u64,
    /// Every position flown.
    pub(crate) track: Vec<Vector3<f64>>,
    /// Every executor event.
    pub(crate) log: Vec<ExecEvent>,
}

impl KinematicVehicle {
    /// On the ground at home.
    pub(crate) fn new() -> KinematicVehicle {
        KinematicVehicle {
            v: VehicleSnapshot {
                pos_ned_m: Vector3::zeros(),
                yaw_ned_rad: 0.0,
                landed: true,
            },
            t_us: 0,
            track: Vec::new(),
            log: Vec::new(),
        }
    }

    /// Run until COMPLETE or `max_s`; dt = 50 ms; records the track.
    pub(crate) fn run(&mut self, ex: &mut MissionExecutor, max_s: f64) {
        let dt = 0.05;
        let steps = (max_s / dt) as usize;
        for _ in 0..steps {
            let sp = ex.update(self.t_us, &self.v);
            self.log.extend(ex.take_events());
            let Some(sp) = sp else { break };
            let mut p = self.v.pos_ned_m;
            let dh = sp.pos_ned_m.xy() - p.xy();
            let step_h = sp.speed_mps * dt;
            let moved = if dh.norm() > step_h {
                dh * (step_h / dh.norm())
            } else {
                dh
            };
            p.x += moved.x;
            p.y += moved.y;
            match sp.kind {
                SetpointKind::Land => {
                    p.z = (p.z + 2.0 * dt).min(sp.pos_ned_m.z);
                    if p.z >= sp.pos_ned_m.z - 1e-9 {
                        self.v.landed = true;
                    }
                }
                _ => {
                    let dz = sp.pos_ned_m.z - p.z;
                    p.z += dz.clamp(-2.0 * dt, 2.0 * dt);
                    if p.z < -0.1 {
                        self.v.landed = false;
                    }
                }
            }
            self.v.pos_ned_m = p;
            self.track.push(p);
            let dy = wrap_pi(sp.yaw_ned_rad - self.v.yaw_ned_rad);
            let max_turn = std::f64::consts::FRAC_PI_2 * dt;
            self.v.yaw_ned_rad = wrap_pi(self.v.yaw_ned_rad + dy.clamp(-max_turn, max_turn));
            self.t_us += (dt * 1e6) as u64;
        }
        self.log.extend(ex.take_events());
    }

    /// The seqs of the MISSION_ITEM_REACHED events so far, in order.
    pub(crate) fn reached(&self) -> Vec<u16> {
        self.log
            .iter()
            .filter_map(|e| match e {
                ExecEvent::Reached(s) => Some(*s),
                _ => None,
            })
            .collect()
    }
}
