//! Telemetry: what the vehicle looks like on the wire ([`VehicleStatus`], plain data in MAVLink
//! frames and units), a per-link stream scheduler at PX4 SITL rates, and the message builders.
//!
//! Owns stream intervals only; never sees sockets, the simulation or the autopilot. HIGHRES_IMU,
//! SCALED_IMU, SCALED_PRESSURE and GPS_RAW_INT carry the sensor model's samples
//! ([`crate::sensors`]); HIL_STATE_QUATERNION, ODOMETRY and the rest carry the true state. The
//! research streams (names fixed, documented in the README) are:
//!
//! - `WIND_COV`: true wind (mean + turbulence), m/s NED; `var_horiz` / `var_vert` = 0.
//! - `DEBUG_VECT` (paper frame NWU/FLU, Eq. 18 order): `D_F` / `D_F_HAT` = true / estimated
//!   `d1 = (d_x, d_y, d_z)` (N); `D_ANG` / `D_ANG_HAT` = `(d_phi, d_theta, d_psi)` (rad/s, `d2`, `d4`);
//!   `D_MOM` / `D_MOM_HAT` = `(d_p, d_q, d_r)` (N m, `d3`, `d5`); `S_P` = position sliding
//!   surfaces `S_p` (Eq. 47); `WIND_MEAN` = mean (gust) wind, m/s NED.
//! - `NAMED_VALUE_FLOAT`: `S_H` heading surface (Eq. 38), `ROT1_EFF`..`ROT4_EFF` rotor
//!   effectiveness actually applied (0 when failed), `CTL_TYPE` law in force.

use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use nalgebra::Vector3;

use crate::autopilot::LandedState;
use crate::autopilot::geofence::FenceStatus;
use crate::frames::{self, Geodetic};
use crate::sensors::{GpsFix, SensorOutputs};

/// MAVLink ids of the streams.
pub mod id {
    pub const HEARTBEAT: u32 = 0;
    pub const SYS_STATUS: u32 = 1;
    pub const GPS_RAW_INT: u32 = 24;
    pub const ATTITUDE: u32 = 30;
    pub const ATTITUDE_QUATERNION: u32 = 31;
    pub const LOCAL_POSITION_NED: u32 = 32;
    pub const GLOBAL_POSITION_INT: u32 = 33;
    pub const VFR_HUD: u32 = 74;
    pub const ALTITUDE: u32 = 141;
    pub const BATTERY_STATUS: u32 = 147;
    pub const FENCE_STATUS: u32 = 162;
    pub const AUTOPILOT_VERSION: u32 = 148;
    pub const WIND_COV: u32 = 231;
    pub const HOME_POSITION: u32 = 242;
    pub const MISSION_CURRENT: u32 = 42;
    pub const EXTENDED_SYS_STATE: u32 = 245;
    pub const DEBUG_VECT: u32 = 250;
    pub const NAMED_VALUE_FLOAT: u32 = 251;
    pub const SCALED_IMU: u32 = 26;
    pub const SCALED_PRESSURE: u32 = 29;
    pub const SERVO_OUTPUT_RAW: u32 = 36;
    pub const ATTITUDE_TARGET: u32 = 83;
    pub const POSITION_TARGET_LOCAL_NED: u32 = 85;
    pub const HIGHRES_IMU: u32 = 105;
    pub const HIL_STATE_QUATERNION: u32 = 115;
    pub const ESTIMATOR_STATUS: u32 = 230;
    pub const RC_CHANNELS: u32 = 65;
    pub const ODOMETRY: u32 = 331;
    pub const ACTUATOR_OUTPUT_STATUS: u32 = 375;
    pub const PROTOCOL_VERSION: u32 = 300;
    pub const SYSTEM_TIME: u32 = 2;
    pub const COMPONENT_INFORMATION: u32 = 395;
    pub const COMPONENT_METADATA: u32 = 397;
    pub const ORBIT_EXECUTION_STATUS: u32 = 360;
}

/// Messages sent only when asked for with REQUEST_MESSAGE (or a legacy request command), never
/// streamed.
pub fn on_request_only(msg_id: u32) -> bool {
    matches!(
        msg_id,
        id::AUTOPILOT_VERSION
            | id::PROTOCOL_VERSION
            | id::COMPONENT_INFORMATION
            | id::COMPONENT_METADATA
    )
}

/// Capabilities advertised in AUTOPILOT_VERSION (docs/mavlink.md 1), each one something the
/// vehicle takes:
/// MISSION_FLOAT (legacy MISSION_ITEM) 1, PARAM_FLOAT 2, MISSION_INT 4, COMMAND_INT 8,
/// PARAM_ENCODE_BYTEWISE 16, FTP 32 (`link::ftp`), SET_POSITION_TARGET_LOCAL_NED 128,
/// SET_POSITION_TARGET_GLOBAL_INT 256, SET_ATTITUDE_TARGET 64 (offboard attitude and body
/// rates), MAVLINK2 8192, MISSION_FENCE 16384 and MISSION_RALLY 32768 (the mission protocol
/// stores and returns fence and rally lists, so QGC's initial connect transfers them). Not
/// SET_ACTUATOR_TARGET or FLIGHT_TERMINATION.
pub const CAPABILITIES: u64 = 1 | 2 | 4 | 8 | 16 | 32 | 64 | 128 | 256 | 8192 | 16384 | 32768;
/// flight_sw_version: v1.15.0 "official" (QGC warns below 1.4.1).
pub const FLIGHT_SW_VERSION: u32 = 0x010F_00FF;

/// SYS_STATUS sensor bits reported present, enabled and healthy: gyro, accel, mag, baro, GPS,
/// motor outputs, AHRS, battery, PREARM_CHECK.
const SENSORS: u32 = 1 | 2 | 4 | 8 | 32 | 0x8000 | 0x20_0000 | 0x200_0000 | 0x1000_0000;
const SENSOR_MOTORS: u32 = 0x8000;
const SENSOR_PREARM: u32 = 0x1000_0000;

/// Which link a scheduler serves (their default rates differ, as PX4's Normal and Onboard modes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkKind {
    /// Towards a ground station (14550).
    Gcs,
    /// Towards an API / offboard program (14540).
    Api,
}

/// The vehicle as telemetry shows it: MAVLink frames (NED / FRD) and units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleStatus {
    /// Vehicle time (µs since start).
    pub time_us: u64,
    /// Unix time (µs) at vehicle time 0: SYSTEM_TIME says this plus vehicle time, so a client's
    /// clock sync sees vehicle time at any `--speed` (as PX4 in lockstep does). 0: unknown.
    pub unix_start_us: u64,
    /// Armed.
    pub armed: bool,
    /// PX4 custom_mode.
    pub custom_mode: u32,
    /// Landed state.
    pub landed_state: LandedState,
    /// Crashed (sticky).
    pub crashed: bool,
    /// Position (m, NED about home).
    pub pos_ned_m: Vector3<f64>,
    /// Velocity (m/s, NED).
    pub vel_ned_mps: Vector3<f64>,
    /// Roll, pitch, yaw (rad, NED / FRD).
    pub euler_ned_rad: Vector3<f64>,
    /// Body rates (rad/s, FRD).
    pub rates_frd_radps: Vector3<f64>,
    /// Home.
    pub home: Geodetic,
    /// Thrust as a fraction of the maximum (0..1).
    pub throttle: f64,
    /// Battery voltage (V), current (A), remaining (0..1), consumed (mAh).
    pub battery_v: f64,
    /// Battery current (A).
    pub battery_a: f64,
    /// Remaining charge (0..1).
    pub battery_remaining: f64,
    /// Consumed charge (mAh).
    pub battery_used_mah: f64,
    /// Cells in series (BAT1_N_CELLS, at most 14 reported).
    pub battery_cells: u8,
    /// MAV_BATTERY_CHARGE_STATE (1 OK, 2 low, 3 critical, 4 emergency).
    pub battery_charge_state: u8,
    /// Time until empty at the present draw (s; 0 unknown).
    pub battery_time_remaining_s: i32,
    /// The geofence's report (FENCE_STATUS).
    pub fence: FenceStatus,
    /// A failsafe action is in force (HEARTBEAT system_status CRITICAL).
    pub failsafe: bool,
    /// True wind, mean + turbulence (m/s, NED).
    pub wind_ned_mps: Vector3<f64>,
    /// Mean (gust) wind (m/s, NED).
    pub wind_mean_ned_mps: Vector3<f64>,
    /// True lumped disturbances (Eq. 18 order, paper frame).
    pub d_true: [f64; 9],
    /// Observer estimates (Eq. 18 order, paper frame).
    pub d_hat: [f64; 9],
    /// Position sliding surfaces S_p.
    pub s_p: Vector3<f64>,
    /// Heading sliding surface S_h.
    pub s_h: f64,
    /// Rotor effectiveness in force (0 when failed).
    pub rotor_effectiveness: [f64; 4],
    /// CTL_TYPE in force.
    pub ctl_type: i32,
    /// The sensor model's latest samples (HIGHRES_IMU, SCALED_IMU, SCALED_PRESSURE, GPS_RAW_INT).
    pub sensors: SensorOutputs,
    /// Actual rotor speeds (rad/s), rotors 1..4.
    pub rotor_speeds_radps: [f64; 4],
    /// Rotor speed at full output (rad/s): the speed limit, or sqrt(2) times the hover speed when
    /// the rotors are unlimited.
    pub rotor_max_radps: f64,
    /// The setpoint the controller follows (ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED).
    pub target: TargetStatus,
    /// The navigation estimate (ESTIMATOR_STATUS), meaningful when `nav_known`.
    pub nav: crate::nav::NavEstimate,
    /// An estimator runs (else ESTIMATOR_STATUS reports every solution good).
    pub nav_known: bool,
    /// Sensors whose SYS_STATUS health bit is cleared, in FAILURE_UNIT order (gyro, accel, mag,
    /// baro, GPS): a failure the sensor itself notices, or no sample within its timeout.
    pub sensor_unhealthy: [bool; 5],
    /// Manual control as RC (RC_CHANNELS).
    pub rc: RcStatus,
    /// Output functions PWM_MAIN_FUNC1..8 (`crate::autopilot::actuators`).
    pub output_functions: [i32; crate::autopilot::actuators::OUTPUTS],
    /// DO_SET_ACTUATOR's actuator set.
    pub actuator_set: crate::autopilot::actuators::ActuatorSet,
    /// The orbit flown, in Orbit (ORBIT_EXECUTION_STATUS).
    pub orbit: Option<crate::autopilot::orbit::OrbitStatus>,
}

/// Manual control (MANUAL_CONTROL taken as RC) for RC_CHANNELS.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RcStatus {
    /// Present (a MANUAL_CONTROL within COM_RC_LOSS_T).
    pub present: bool,
    /// The last sticks: pitch, roll, yaw (-1..1), throttle (0..1); `None` before the first.
    pub sticks: Option<RcSticks>,
}

/// The sticks as RC_CHANNELS reports them.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RcSticks {
    /// Roll (-1..1, right +).
    pub roll: f64,
    /// Pitch (-1..1, forward +).
    pub pitch: f64,
    /// Throttle (0..1).
    pub throttle: f64,
    /// Yaw (-1..1, clockwise +).
    pub yaw: f64,
    /// MANUAL_CONTROL buttons.
    pub buttons: u16,
}

/// The controller's setpoint, in MAVLink frames: the reference it tracks (position, velocity,
/// acceleration, heading) and the thrust it commands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TargetStatus {
    /// Reference position (m, NED).
    pub pos_ned_m: Vector3<f64>,
    /// Reference velocity (m/s, NED).
    pub vel_ned_mps: Vector3<f64>,
    /// Reference acceleration (m/s^2, NED).
    pub acc_ned_mps2: Vector3<f64>,
    /// Reference yaw (rad, NED).
    pub yaw_ned_rad: f64,
    /// Reference yaw rate (rad/s, NED).
    pub yaw_rate_ned_radps: f64,
    /// Commanded thrust U1 as a fraction of the maximum (0..1).
    pub thrust: f64,
    /// Gravity of the plant (m/s^2), for the attitude the reference acceleration implies.
    pub gravity_mps2: f64,
    /// Flying an attitude-level setpoint (offboard attitude): the position reference above is
    /// the last one and not tracked.
    pub attitude_level: bool,
    /// The attitude setpoint (w, x, y, z; FRD in NED) when one is flown.
    pub attitude_q_ned: Option<[f64; 4]>,
    /// The body-rate setpoints (rad/s, FRD) when flown, per axis.
    pub body_rates_frd_radps: [Option<f64>; 3],
}

impl Default for VehicleStatus {
    fn default() -> Self {
        VehicleStatus {
            time_us: 0,
            unix_start_us: 0,
            armed: false,
            custom_mode: 0,
            landed_state: LandedState::OnGround,
            crashed: false,
            pos_ned_m: Vector3::zeros(),
            vel_ned_mps: Vector3::zeros(),
            euler_ned_rad: Vector3::zeros(),
            rates_frd_radps: Vector3::zeros(),
            home: Geodetic::default(),
            throttle: 0.0,
            battery_v: 16.8,
            battery_a: 0.0,
            battery_remaining: 1.0,
            battery_used_mah: 0.0,
            battery_cells: 4,
            battery_charge_state: 1,
            battery_time_remaining_s: 0,
            fence: FenceStatus::default(),
            failsafe: false,
            wind_ned_mps: Vector3::zeros(),
            wind_mean_ned_mps: Vector3::zeros(),
            d_true: [0.0; 9],
            d_hat: [0.0; 9],
            s_p: Vector3::zeros(),
            s_h: 0.0,
            rotor_effectiveness: [1.0; 4],
            ctl_type: 0,
            sensors: SensorOutputs::default(),
            rotor_speeds_radps: [0.0; 4],
            rotor_max_radps: 1.0,
            target: TargetStatus::default(),
            nav: crate::nav::NavEstimate::default(),
            nav_known: false,
            sensor_unhealthy: [false; 5],
            rc: RcStatus::default(),
            output_functions: crate::autopilot::actuators::SITL_FUNCTIONS,
            actuator_set: crate::autopilot::actuators::ActuatorSet::default(),
            orbit: None,
        }
    }
}

impl VehicleStatus {
    fn time_boot_ms(&self) -> u32 {
        (self.time_us / 1000) as u32
    }

    /// Geodetic position.
    pub fn global(&self) -> Geodetic {
        frames::ned_to_geodetic(&self.home, self.pos_ned_m)
    }
}

#[derive(Debug, Clone, Copy)]
struct Stream {
    msg_id: u32,
    default_interval_us: Option<u64>,
    interval_us: Option<u64>,
    next_due_us: u64,
}

/// Why a SET_MESSAGE_INTERVAL was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IntervalRefused {
    /// Not a message this link streams (UNSUPPORTED).
    NotStreamed,
    /// An interval the spec does not define: negative but not -1 (DENIED).
    Invalid,
    /// HEARTBEAT stays at 1 Hz: ground stations judge the link by it (DENIED).
    Heartbeat,
}

impl IntervalRefused {
    /// The STATUSTEXT for a refusal that needs one.
    pub fn reason(self) -> Option<&'static str> {
        match self {
            IntervalRefused::NotStreamed => None,
            IntervalRefused::Invalid => {
                Some("SET_MESSAGE_INTERVAL: interval must be -1 (stop), 0 (default) or > 0 us")
            }
            IntervalRefused::Heartbeat => {
                Some("SET_MESSAGE_INTERVAL: HEARTBEAT stays at 1 Hz (ground stations watch it)")
            }
        }
    }
}

/// Per-link stream intervals (µs) and due times.
#[derive(Debug, Clone)]
pub struct Scheduler {
    streams: Vec<Stream>,
}

/// The interval of a rate; 0 Hz is off (PX4 does not stream it by default).
fn hz(rate: f64) -> Option<u64> {
    (rate > 0.0).then(|| (1e6 / rate).round() as u64)
}

impl Scheduler {
    /// PX4 SITL's default rates for `kind` (docs/mavlink.md 2); research streams at 5-10 Hz.
    pub fn new(kind: LinkKind) -> Self {
        let table: &[(u32, f64, f64)] = &[
            // (id, GCS Hz, API Hz)
            (id::HEARTBEAT, 1.0, 1.0),
            (id::SYS_STATUS, 1.0, 5.0),
            (id::EXTENDED_SYS_STATE, 1.0, 5.0),
            (id::HOME_POSITION, 0.5, 0.5),
            (id::GPS_RAW_INT, 1.0, 10.0),
            (id::GLOBAL_POSITION_INT, 50.0, 50.0),
            (id::LOCAL_POSITION_NED, 50.0, 30.0),
            (id::ATTITUDE, 50.0, 100.0),
            (id::ATTITUDE_QUATERNION, 50.0, 50.0),
            (id::VFR_HUD, 4.0, 10.0),
            (id::ALTITUDE, 1.0, 10.0),
            (id::BATTERY_STATUS, 0.5, 0.5),
            // Sent only while a fence is in force (PX4 streams it at 1 Hz on both profiles).
            (id::FENCE_STATUS, 1.0, 1.0),
            (id::WIND_COV, 5.0, 5.0),
            (id::DEBUG_VECT, 10.0, 10.0),
            (id::NAMED_VALUE_FLOAT, 10.0, 10.0),
            (id::MISSION_CURRENT, 1.0, 1.0),
            // Sensors, ground truth, setpoints and outputs (PX4 mavlink_main.cpp's Normal and
            // Onboard tables; SITL's px4-rc.mavlink raises the GCS link's ATTITUDE_TARGET,
            // POSITION_TARGET_LOCAL_NED and SERVO_OUTPUT_RAW to 50 Hz). 0 = off until requested.
            (id::HIGHRES_IMU, 0.0, 50.0),
            (id::SCALED_IMU, 0.0, 0.0),
            (id::SCALED_PRESSURE, 1.0, 1.0),
            (id::HIL_STATE_QUATERNION, 0.0, 0.0),
            (id::ODOMETRY, 0.0, 30.0),
            (id::ATTITUDE_TARGET, 50.0, 10.0),
            (id::POSITION_TARGET_LOCAL_NED, 50.0, 10.0),
            (id::SERVO_OUTPUT_RAW, 50.0, 10.0),
            (id::ACTUATOR_OUTPUT_STATUS, 0.0, 0.0),
            // Sent only in Orbit (PX4 streams it at 5 Hz on both profiles).
            (id::ORBIT_EXECUTION_STATUS, 5.0, 5.0),
            (id::ESTIMATOR_STATUS, 0.5, 1.0),
            // PX4's Normal and Onboard tables: 5 Hz.
            (id::RC_CHANNELS, 5.0, 5.0),
            // PX4 streams SYSTEM_TIME at 1 Hz on both (vehicle time: see VehicleStatus).
            (id::SYSTEM_TIME, 1.0, 1.0),
        ];
        let streams = table
            .iter()
            .map(|&(msg_id, g, a)| {
                let iv = hz(if kind == LinkKind::Gcs { g } else { a });
                Stream {
                    msg_id,
                    default_interval_us: iv,
                    interval_us: iv,
                    next_due_us: 0,
                }
            })
            .collect();
        Scheduler { streams }
    }

    /// True if `msg_id` is a stream this vehicle can send.
    pub fn knows(&self, msg_id: u32) -> bool {
        self.streams.iter().any(|s| s.msg_id == msg_id)
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` -1 stops, 0 restores the default, > 0 sets it.
    /// Returns false for a message this vehicle cannot stream.
    pub fn set_interval(
        &mut self,
        msg_id: u32,
        interval_us: f64,
        now_us: u64,
    ) -> Result<(), IntervalRefused> {
        let Some(s) = self.streams.iter_mut().find(|s| s.msg_id == msg_id) else {
            return Err(IntervalRefused::NotStreamed);
        };
        // SET_MESSAGE_INTERVAL param 2: -1 stops the stream, 0 restores its default, > 0 is the
        // interval in microseconds; any other negative value is not in the spec.
        let interval = if (interval_us + 1.0).abs() < 1e-3 {
            None
        } else if interval_us.abs() < 0.5 {
            s.default_interval_us
        } else if interval_us > 0.0 {
            // At most once per tick; at least once per hour.
            Some((interval_us as u64).clamp(1000, 3_600_000_000))
        } else {
            return Err(IntervalRefused::Invalid);
        };
        if msg_id == id::HEARTBEAT && interval != s.default_interval_us {
            return Err(IntervalRefused::Heartbeat);
        }
        s.interval_us = interval;
        s.next_due_us = now_us;
        Ok(())
    }

    /// The interval in force (µs), `None` when stopped.
    pub fn interval_us(&self, msg_id: u32) -> Option<u64> {
        self.streams
            .iter()
            .find(|s| s.msg_id == msg_id)
            .and_then(|s| s.interval_us)
    }

    /// Call `each(msg_id, interval_us)` for every stream due at `now_us`, and schedule its next
    /// time.
    pub fn due(&mut self, now_us: u64, mut each: impl FnMut(u32, u64)) {
        for s in self.streams.iter_mut() {
            let Some(iv) = s.interval_us else { continue };
            if now_us >= s.next_due_us {
                each(s.msg_id, iv);
                s.next_due_us += iv;
                if s.next_due_us <= now_us {
                    s.next_due_us = now_us + iv;
                }
            }
        }
    }
}

/// SYSTEM_TIME: Unix time on vehicle time (the start's wall clock plus vehicle time; 0 when
/// the start's is unknown, as PX4 says before its clock is set) and time since boot.
fn system_time(st: &VehicleStatus) -> MavMessage {
    MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: if st.unix_start_us == 0 {
            0
        } else {
            st.unix_start_us + st.time_us
        },
        time_boot_ms: st.time_boot_ms(),
    })
}

/// Messages for stream `msg_id` (one, or several for the research streams), passed to `each`.
pub fn build(msg_id: u32, st: &VehicleStatus, each: &mut dyn FnMut(&MavMessage)) {
    match msg_id {
        id::HEARTBEAT => each(&heartbeat(st)),
        id::SYS_STATUS => each(&sys_status(st)),
        id::EXTENDED_SYS_STATE => each(&extended_sys_state(st)),
        id::HOME_POSITION => each(&home_position(st)),
        id::GPS_RAW_INT => each(&gps_raw_int(st)),
        id::GLOBAL_POSITION_INT => each(&global_position_int(st)),
        id::LOCAL_POSITION_NED => each(&local_position_ned(st)),
        id::ATTITUDE => each(&attitude(st)),
        id::ATTITUDE_QUATERNION => each(&attitude_quaternion(st)),
        id::VFR_HUD => each(&vfr_hud(st)),
        id::ALTITUDE => each(&altitude(st)),
        id::BATTERY_STATUS => each(&battery_status(st)),
        id::FENCE_STATUS if st.fence.enabled => each(&fence_status(st)),
        id::WIND_COV => each(&wind_cov(st)),
        id::AUTOPILOT_VERSION => each(&autopilot_version(st)),
        id::HIGHRES_IMU => each(&highres_imu(st)),
        id::SCALED_IMU => each(&scaled_imu(st)),
        id::SCALED_PRESSURE => each(&scaled_pressure(st)),
        id::HIL_STATE_QUATERNION => each(&hil_state_quaternion(st)),
        id::ODOMETRY => each(&odometry(st)),
        id::ATTITUDE_TARGET => each(&attitude_target(st)),
        id::RC_CHANNELS => each(&rc_channels(st)),
        id::POSITION_TARGET_LOCAL_NED => each(&position_target_local_ned(st)),
        id::SERVO_OUTPUT_RAW => each(&servo_output_raw(st)),
        id::ACTUATOR_OUTPUT_STATUS => each(&actuator_output_status(st)),
        id::ORBIT_EXECUTION_STATUS => {
            if let Some(o) = &st.orbit {
                each(&orbit_execution_status(st.time_us, o));
            }
        }
        id::ESTIMATOR_STATUS => each(&estimator_status(st)),
        id::PROTOCOL_VERSION => each(&protocol_version()),
        id::SYSTEM_TIME => each(&system_time(st)),
        id::COMPONENT_METADATA => each(&component_metadata(st)),
        id::COMPONENT_INFORMATION => each(&component_information(st)),
        id::DEBUG_VECT => {
            let d = &st.d_true;
            let h = &st.d_hat;
            let wm = st.wind_mean_ned_mps;
            let vecs: [(&str, [f64; 3]); 8] = [
                ("D_F", [d[0], d[1], d[2]]),
                ("D_F_HAT", [h[0], h[1], h[2]]),
                ("D_ANG", [d[3], d[4], d[7]]),
                ("D_ANG_HAT", [h[3], h[4], h[7]]),
                ("D_MOM", [d[5], d[6], d[8]]),
                ("D_MOM_HAT", [h[5], h[6], h[8]]),
                ("S_P", [st.s_p.x, st.s_p.y, st.s_p.z]),
                ("WIND_MEAN", [wm.x, wm.y, wm.z]),
            ];
            for (name, v) in vecs {
                each(&MavMessage::DEBUG_VECT(DEBUG_VECT_DATA {
                    time_usec: st.time_us,
                    x: v[0] as f32,
                    y: v[1] as f32,
                    z: v[2] as f32,
                    name: CharArray::from(name),
                }));
            }
        }
        id::NAMED_VALUE_FLOAT => {
            let e = st.rotor_effectiveness;
            let vals: [(&str, f64); 6] = [
                ("S_H", st.s_h),
                ("ROT1_EFF", e[0]),
                ("ROT2_EFF", e[1]),
                ("ROT3_EFF", e[2]),
                ("ROT4_EFF", e[3]),
                ("CTL_TYPE", f64::from(st.ctl_type)),
            ];
            for (name, v) in vals {
                each(&MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: st.time_boot_ms(),
                    value: v as f32,
                    name: CharArray::from(name),
                }));
            }
        }
        _ => {}
    }
}

/// PX4 main modes and sub modes the base mode depends on (`px4_custom_mode.h`).
const PX4_MAIN_MANUAL: u32 = 1;
const PX4_MAIN_ALTCTL: u32 = 2;
const PX4_MAIN_POSCTL: u32 = 3;
const PX4_MAIN_AUTO: u32 = 4;
const PX4_MAIN_ACRO: u32 = 5;
const PX4_MAIN_OFFBOARD: u32 = 6;
const PX4_MAIN_STABILIZED: u32 = 7;
const PX4_AUTO_FOLLOW_TARGET: u32 = 8;

/// HEARTBEAT `base_mode` for `custom_mode`, as PX4 builds it from its control-mode flags:
/// always CUSTOM_MODE_ENABLED; STABILIZE when attitude is controlled; MANUAL_INPUT in the
/// stick modes; GUIDED and AUTO (and STABILIZE) in the auto modes, except Follow Target;
/// SAFETY_ARMED when armed (PX4 `streams/HEARTBEAT.hpp` from `vehicle_control_mode`).
pub fn base_mode(custom_mode: u32, armed: bool) -> MavModeFlag {
    use MavModeFlag as F;
    let main = (custom_mode >> 16) & 0xff;
    let sub = (custom_mode >> 24) & 0xff;
    let mut base = F::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    base |= match main {
        PX4_MAIN_MANUAL | PX4_MAIN_ALTCTL | PX4_MAIN_STABILIZED => {
            F::MAV_MODE_FLAG_STABILIZE_ENABLED | F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        }
        // Position, but Orbit (sub mode 1) is flown without the sticks.
        PX4_MAIN_POSCTL if sub == 0 => {
            F::MAV_MODE_FLAG_STABILIZE_ENABLED | F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        }
        PX4_MAIN_POSCTL => F::MAV_MODE_FLAG_STABILIZE_ENABLED,
        PX4_MAIN_ACRO => F::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
        PX4_MAIN_AUTO if sub == PX4_AUTO_FOLLOW_TARGET => F::MAV_MODE_FLAG_STABILIZE_ENABLED,
        PX4_MAIN_AUTO => {
            F::MAV_MODE_FLAG_AUTO_ENABLED
                | F::MAV_MODE_FLAG_GUIDED_ENABLED
                | F::MAV_MODE_FLAG_STABILIZE_ENABLED
        }
        // Position and velocity setpoints (the only offboard kinds taken here).
        PX4_MAIN_OFFBOARD => F::MAV_MODE_FLAG_STABILIZE_ENABLED,
        _ => F::empty(),
    };
    if armed {
        base |= F::MAV_MODE_FLAG_SAFETY_ARMED;
    }
    base
}

/// HEARTBEAT with base_mode set explicitly (never from the crate's DEFAULT, which says armed).
pub fn heartbeat(st: &VehicleStatus) -> MavMessage {
    let base = base_mode(st.custom_mode, st.armed);
    let status = if st.crashed || (st.armed && st.failsafe) {
        MavState::MAV_STATE_CRITICAL
    } else if st.armed {
        MavState::MAV_STATE_ACTIVE
    } else {
        MavState::MAV_STATE_STANDBY
    };
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: st.custom_mode,
        mavtype: MavType::MAV_TYPE_QUADROTOR,
        autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
        base_mode: base,
        system_status: status,
        mavlink_version: 3,
    })
}

/// SYS_STATUS bits of the gyro, accel, mag, baro and GPS (FAILURE_UNIT order).
const SENSOR_BITS: [u32; 5] = [1, 2, 4, 8, 32];
/// SYS_STATUS AHRS bit (the estimator's attitude).
const SENSOR_AHRS: u32 = 0x20_0000;

fn sys_status(st: &VehicleStatus) -> MavMessage {
    let mut health = SENSORS;
    for (bit, unhealthy) in SENSOR_BITS.iter().zip(st.sensor_unhealthy) {
        if unhealthy {
            health &= !bit;
        }
    }
    if st.nav_known && !st.nav.flags.attitude {
        health &= !SENSOR_AHRS;
    }
    if st.rotor_effectiveness.iter().any(|e| *e < 0.999) {
        health &= !SENSOR_MOTORS;
    }
    if st.crashed {
        health &= !SENSOR_PREARM;
    }
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: MavSysStatusSensor::from_bits_retain(SENSORS),
        onboard_control_sensors_enabled: MavSysStatusSensor::from_bits_retain(SENSORS),
        onboard_control_sensors_health: MavSysStatusSensor::from_bits_retain(health),
        load: 100,
        voltage_battery: (st.battery_v * 1000.0).clamp(0.0, 65534.0) as u16,
        current_battery: (st.battery_a * 100.0).clamp(0.0, 32767.0) as i16,
        battery_remaining: (st.battery_remaining * 100.0).round().clamp(0.0, 100.0) as i8,
        drop_rate_comm: 0,
        errors_comm: 0,
        errors_count1: 0,
        errors_count2: 0,
        errors_count3: 0,
        errors_count4: 0,
        onboard_control_sensors_present_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_enabled_extended: MavSysStatusSensorExtended::empty(),
        onboard_control_sensors_health_extended: MavSysStatusSensorExtended::empty(),
    })
}

fn extended_sys_state(st: &VehicleStatus) -> MavMessage {
    let landed = match st.landed_state {
        LandedState::OnGround => MavLandedState::MAV_LANDED_STATE_ON_GROUND,
        LandedState::InAir => MavLandedState::MAV_LANDED_STATE_IN_AIR,
        LandedState::Takeoff => MavLandedState::MAV_LANDED_STATE_TAKEOFF,
        LandedState::Landing => MavLandedState::MAV_LANDED_STATE_LANDING,
    };
    MavMessage::EXTENDED_SYS_STATE(EXTENDED_SYS_STATE_DATA {
        vtol_state: MavVtolState::MAV_VTOL_STATE_UNDEFINED,
        landed_state: landed,
    })
}

fn lat_lon_e7(deg: f64) -> i32 {
    (deg * 1e7)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

fn mm(m: f64) -> i32 {
    (m * 1000.0)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

fn home_position(st: &VehicleStatus) -> MavMessage {
    MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: lat_lon_e7(st.home.lat_deg),
        longitude: lat_lon_e7(st.home.lon_deg),
        altitude: mm(st.home.alt_amsl_m),
        x: 0.0,
        y: 0.0,
        z: 0.0,
        q: [1.0, 0.0, 0.0, 0.0],
        approach_x: 0.0,
        approach_y: 0.0,
        approach_z: 0.0,
        time_usec: st.time_us,
    })
}

fn heading_cdeg(yaw_ned_rad: f64) -> u16 {
    let deg = yaw_ned_rad.to_degrees().rem_euclid(360.0);
    ((deg * 100.0).round() as u32 % 36000) as u16
}

/// GPS_RAW_INT from the sensor model's GPS (PX4's GPS_RAW_INT stream: `eph`/`epv` carry
/// HDOP/VDOP x 100, `h_acc`/`v_acc`/`vel_acc` the accuracies in mm and mm/s).
fn gps_raw_int(st: &VehicleStatus) -> MavMessage {
    let g = &st.sensors.gps;
    let v = g.vel_ned_mps;
    let ground = v.xy().norm();
    let cog = if ground > 0.2 {
        heading_cdeg(v.y.atan2(v.x))
    } else {
        u16::MAX
    };
    let fix_type = match g.fix {
        GpsFix::Fix3d => GpsFixType::GPS_FIX_TYPE_3D_FIX,
        GpsFix::NoFix => GpsFixType::GPS_FIX_TYPE_NO_GPS,
    };
    let u16_of = |x: f64| x.round().clamp(0.0, 65534.0) as u16;
    let u32_of = |x: f64| x.round().clamp(0.0, f64::from(u32::MAX)) as u32;
    MavMessage::GPS_RAW_INT(GPS_RAW_INT_DATA {
        time_usec: g.time_us,
        lat: lat_lon_e7(g.lat_deg),
        lon: lat_lon_e7(g.lon_deg),
        alt: mm(g.alt_amsl_m),
        eph: u16_of(g.hdop * 100.0),
        epv: u16_of(g.vdop * 100.0),
        vel: u16_of(ground * 100.0),
        cog,
        fix_type,
        satellites_visible: g.satellites,
        alt_ellipsoid: mm(g.alt_amsl_m),
        h_acc: u32_of(g.eph_m * 1000.0),
        v_acc: u32_of(g.epv_m * 1000.0),
        vel_acc: u32_of(g.speed_accuracy_mps * 1000.0),
        hdg_acc: 0,
        yaw: 0,
    })
}

fn cm_s(v: f64) -> i16 {
    (v * 100.0).round().clamp(-32767.0, 32767.0) as i16
}

fn global_position_int(st: &VehicleStatus) -> MavMessage {
    let g = st.global();
    let v = st.vel_ned_mps;
    MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: st.time_boot_ms(),
        lat: lat_lon_e7(g.lat_deg),
        lon: lat_lon_e7(g.lon_deg),
        alt: mm(g.alt_amsl_m),
        relative_alt: mm(-st.pos_ned_m.z),
        vx: cm_s(v.x),
        vy: cm_s(v.y),
        vz: cm_s(v.z),
        hdg: heading_cdeg(st.euler_ned_rad.z),
    })
}

fn local_position_ned(st: &VehicleStatus) -> MavMessage {
    let (p, v) = (st.pos_ned_m, st.vel_ned_mps);
    MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms: st.time_boot_ms(),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
    })
}

fn attitude(st: &VehicleStatus) -> MavMessage {
    let (e, r) = (st.euler_ned_rad, st.rates_frd_radps);
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: st.time_boot_ms(),
        roll: e.x as f32,
        pitch: e.y as f32,
        yaw: crate::control::reference::wrap_pi(e.z) as f32,
        rollspeed: r.x as f32,
        pitchspeed: r.y as f32,
        yawspeed: r.z as f32,
    })
}

fn attitude_quaternion(st: &VehicleStatus) -> MavMessage {
    let (e, r) = (st.euler_ned_rad, st.rates_frd_radps);
    let q = frames::quaternion_from_euler_ned(e.x, e.y, e.z);
    MavMessage::ATTITUDE_QUATERNION(ATTITUDE_QUATERNION_DATA {
        time_boot_ms: st.time_boot_ms(),
        q1: q[0] as f32,
        q2: q[1] as f32,
        q3: q[2] as f32,
        q4: q[3] as f32,
        rollspeed: r.x as f32,
        pitchspeed: r.y as f32,
        yawspeed: r.z as f32,
        repr_offset_q: [0.0; 4],
    })
}

fn vfr_hud(st: &VehicleStatus) -> MavMessage {
    let g = st.global();
    let v = st.vel_ned_mps;
    let air = (v - st.wind_ned_mps).norm();
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: air as f32,
        groundspeed: v.xy().norm() as f32,
        alt: g.alt_amsl_m as f32,
        climb: (-v.z) as f32,
        heading: (heading_cdeg(st.euler_ned_rad.z) / 100) as i16,
        throttle: (st.throttle * 100.0).round().clamp(0.0, 100.0) as u16,
    })
}

fn altitude(st: &VehicleStatus) -> MavMessage {
    let g = st.global();
    let rel = -st.pos_ned_m.z;
    MavMessage::ALTITUDE(ALTITUDE_DATA {
        time_usec: st.time_us,
        altitude_monotonic: g.alt_amsl_m as f32,
        altitude_amsl: g.alt_amsl_m as f32,
        altitude_local: rel as f32,
        altitude_relative: rel as f32,
        altitude_terrain: rel as f32,
        bottom_clearance: rel as f32,
    })
}

/// One standard gravity (m/s^2): the mG of SCALED_IMU and HIL_STATE_QUATERNION.
const STANDARD_GRAVITY_MPS2: f64 = crate::sensors::atmosphere::G0_MPS2;
/// SCALED_IMU carries milli-units: mG, mrad/s, mgauss.
const MILLI: f64 = 1000.0;
/// SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS PWM: disarmed, zero thrust, full thrust (us).
const PWM_DISARMED_US: f64 = 900.0;
const PWM_MIN_US: f64 = 1000.0;
const PWM_MAX_US: f64 = 2000.0;
/// HIGHRES_IMU fields this vehicle fills: accel, gyro, mag (bits 0-8), absolute pressure (9),
/// pressure altitude (11), temperature (12); not the differential pressure (10).
const HIGHRES_IMU_FIELDS: u16 = 0x1BFF;
/// ESTIMATOR_STATUS flags: attitude, horizontal and vertical velocity, relative and absolute
/// horizontal position, absolute and above-ground vertical position, and both predicted
/// horizontal positions: the vehicle flies on its true state, so all are good all the time.
const ESTIMATOR_FLAGS: u16 = 1 | 2 | 4 | 8 | 16 | 32 | 64 | 256 | 512;

/// HIGHRES_IMU `fields_updated` without the fields of unhealthy sensors (accel bits 0-2, gyro
/// 3-5, mag 6-8, baro 9, 11, 12).
fn highres_fields(st: &VehicleStatus) -> u16 {
    const BITS: [u16; 5] = [0x0038, 0x0007, 0x01C0, 0x1A00, 0];
    let mut f = HIGHRES_IMU_FIELDS;
    for (b, unhealthy) in BITS.iter().zip(st.sensor_unhealthy) {
        if unhealthy {
            f &= !b;
        }
    }
    f
}

fn i16_of(x: f64) -> i16 {
    x.round().clamp(-32767.0, 32767.0) as i16
}

fn quaternion_f32(euler_ned_rad: Vector3<f64>) -> [f32; 4] {
    frames::quaternion_from_euler_ned(euler_ned_rad.x, euler_ned_rad.y, euler_ned_rad.z)
        .map(|c| c as f32)
}

/// HIGHRES_IMU (105) from the sensor model: SI units, the IMU's time.
fn highres_imu(st: &VehicleStatus) -> MavMessage {
    let s = &st.sensors;
    let (a, g, m) = (
        s.imu.accel_frd_mps2,
        s.imu.gyro_frd_radps,
        s.mag.field_frd_gauss,
    );
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec: s.imu.time_us,
        xacc: a.x as f32,
        yacc: a.y as f32,
        zacc: a.z as f32,
        xgyro: g.x as f32,
        ygyro: g.y as f32,
        zgyro: g.z as f32,
        xmag: m.x as f32,
        ymag: m.y as f32,
        zmag: m.z as f32,
        abs_pressure: (s.baro.pressure_pa / 100.0) as f32,
        diff_pressure: 0.0,
        pressure_alt: s.baro.pressure_alt_m as f32,
        temperature: s.baro.temperature_degc as f32,
        fields_updated: HighresImuUpdatedFlags::from_bits_retain(highres_fields(st)),
        id: 0,
    })
}

/// SCALED_IMU (26): the same samples in mG, mrad/s, mgauss and cdegC.
fn scaled_imu(st: &VehicleStatus) -> MavMessage {
    let s = &st.sensors;
    let a = s.imu.accel_frd_mps2 * (MILLI / STANDARD_GRAVITY_MPS2);
    let g = s.imu.gyro_frd_radps * MILLI;
    let m = s.mag.field_frd_gauss * MILLI;
    MavMessage::SCALED_IMU(SCALED_IMU_DATA {
        time_boot_ms: (s.imu.time_us / 1000) as u32,
        xacc: i16_of(a.x),
        yacc: i16_of(a.y),
        zacc: i16_of(a.z),
        xgyro: i16_of(g.x),
        ygyro: i16_of(g.y),
        zgyro: i16_of(g.z),
        xmag: i16_of(m.x),
        ymag: i16_of(m.y),
        zmag: i16_of(m.z),
        temperature: i16_of(s.imu.temperature_degc * 100.0),
    })
}

/// SCALED_PRESSURE (29): the barometer (hPa, cdegC); no differential pressure sensor.
fn scaled_pressure(st: &VehicleStatus) -> MavMessage {
    let b = &st.sensors.baro;
    MavMessage::SCALED_PRESSURE(SCALED_PRESSURE_DATA {
        time_boot_ms: (b.time_us / 1000) as u32,
        press_abs: (b.pressure_pa / 100.0) as f32,
        press_diff: 0.0,
        temperature: i16_of(b.temperature_degc * 100.0),
        temperature_press_diff: 0,
    })
}

/// HIL_STATE_QUATERNION (115), the ground truth as PX4 fills it (true attitude, body rates,
/// position, NED velocity), with two differences: `xacc..zacc` carry the true NED acceleration
/// in mG as the message defines it (PX4 writes m/s^2 truncated to an integer, which reads 0 in
/// most flight), and the airspeeds carry the true airspeed against the simulated wind (PX4
/// sends 0 for a multicopter).
fn hil_state_quaternion(st: &VehicleStatus) -> MavMessage {
    let g = st.global();
    let (v, r) = (st.vel_ned_mps, st.rates_frd_radps);
    let acc_mg = st.sensors.accel_ned_mps2 * (MILLI / STANDARD_GRAVITY_MPS2);
    let airspeed_cms = ((v - st.wind_ned_mps).norm() * 100.0)
        .round()
        .clamp(0.0, 65534.0) as u16;
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: st.time_us,
        attitude_quaternion: quaternion_f32(st.euler_ned_rad),
        rollspeed: r.x as f32,
        pitchspeed: r.y as f32,
        yawspeed: r.z as f32,
        lat: lat_lon_e7(g.lat_deg),
        lon: lat_lon_e7(g.lon_deg),
        alt: mm(g.alt_amsl_m),
        vx: cm_s(v.x),
        vy: cm_s(v.y),
        vz: cm_s(v.z),
        ind_airspeed: airspeed_cms,
        true_airspeed: airspeed_cms,
        xacc: i16_of(acc_mg.x),
        yacc: i16_of(acc_mg.y),
        zacc: i16_of(acc_mg.z),
    })
}

/// ODOMETRY (331) as PX4 sends its estimate: pose in LOCAL_NED, velocity and rates in BODY_FRD.
/// The state the vehicle flies on is exact, so the covariances are zero and the quality 100.
fn odometry(st: &VehicleStatus) -> MavMessage {
    let p = st.pos_ned_m;
    let v_body = frames::rotation_frd_to_ned(st.euler_ned_rad).inverse() * st.vel_ned_mps;
    let r = st.rates_frd_radps;
    MavMessage::ODOMETRY(ODOMETRY_DATA {
        time_usec: st.time_us,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: quaternion_f32(st.euler_ned_rad),
        vx: v_body.x as f32,
        vy: v_body.y as f32,
        vz: v_body.z as f32,
        rollspeed: r.x as f32,
        pitchspeed: r.y as f32,
        yawspeed: r.z as f32,
        pose_covariance: [0.0; 21],
        velocity_covariance: [0.0; 21],
        frame_id: MavFrame::MAV_FRAME_LOCAL_NED,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: 0,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_AUTOPILOT,
        quality: 100,
    })
}

/// The attitude a multicopter needs to follow an acceleration `acc_ned` with heading `yaw`:
/// body z (down) against the required specific force, body x in the vertical plane of the
/// heading, so the attitude's yaw is `yaw` (the usual differential-flatness construction).
/// Level at that heading when the force vanishes.
fn attitude_for_acceleration(acc_ned: Vector3<f64>, yaw_rad: f64, g_mps2: f64) -> [f64; 4] {
    let force = acc_ned - Vector3::new(0.0, 0.0, g_mps2);
    let level = frames::quaternion_from_euler_ned(0.0, 0.0, yaw_rad);
    let Some(z_b) = (-force).try_normalize(1e-6) else {
        return level;
    };
    // The horizontal axis perpendicular to the heading.
    let side = Vector3::new(-yaw_rad.sin(), yaw_rad.cos(), 0.0);
    let Some(x_b) = side.cross(&z_b).try_normalize(1e-6) else {
        return level;
    };
    let y_b = z_b.cross(&x_b);
    let m = nalgebra::Matrix3::from_columns(&[x_b, y_b, z_b]);
    let q = nalgebra::UnitQuaternion::from_rotation_matrix(
        &nalgebra::Rotation3::from_matrix_unchecked(m),
    );
    [q.w, q.i, q.j, q.k]
}

/// RC_CHANNELS (65) from manual control: channels 1-4 are roll, pitch, throttle, yaw (PX4's
/// default RC_MAP_ROLL/PITCH/THROTTLE/YAW = 1/2/3/4) in microseconds, 1000..2000 with 1500 at
/// centre (throttle 1000 at 0, 2000 at full); channels 5-16 carry the 12 low buttons as 1000
/// (released) / 2000 (pressed). Before the first MANUAL_CONTROL, `chancount` 0; `rssi` 255
/// (unknown) while present, 0 once lost; unused channels UINT16_MAX.
fn rc_channels(st: &VehicleStatus) -> MavMessage {
    let mut ch = [u16::MAX; 18];
    let (count, rssi) = match st.rc.sticks {
        None => (0, 0),
        Some(s) => {
            let pwm = |v: f64| (1500.0 + 500.0 * v.clamp(-1.0, 1.0)).round() as u16;
            ch[0] = pwm(s.roll);
            ch[1] = pwm(s.pitch);
            ch[2] = (1000.0 + 1000.0 * s.throttle.clamp(0.0, 1.0)).round() as u16;
            ch[3] = pwm(s.yaw);
            for (i, c) in ch[4..16].iter_mut().enumerate() {
                *c = if s.buttons & (1 << i) != 0 {
                    2000
                } else {
                    1000
                };
            }
            (16, if st.rc.present { 255 } else { 0 })
        }
    };
    MavMessage::RC_CHANNELS(RC_CHANNELS_DATA {
        time_boot_ms: st.time_boot_ms(),
        chan1_raw: ch[0],
        chan2_raw: ch[1],
        chan3_raw: ch[2],
        chan4_raw: ch[3],
        chan5_raw: ch[4],
        chan6_raw: ch[5],
        chan7_raw: ch[6],
        chan8_raw: ch[7],
        chan9_raw: ch[8],
        chan10_raw: ch[9],
        chan11_raw: ch[10],
        chan12_raw: ch[11],
        chan13_raw: ch[12],
        chan14_raw: ch[13],
        chan15_raw: ch[14],
        chan16_raw: ch[15],
        chan17_raw: ch[16],
        chan18_raw: ch[17],
        chancount: count,
        rssi,
    })
}

/// ATTITUDE_TARGET (83). Flying an attitude-level setpoint (offboard attitude), that setpoint:
/// its attitude and body rates, an ignore bit for each field it leaves free. Flying a position
/// reference, CHADC commands thrust and moments directly, with no attitude loop, so the attitude
/// given is the one the reference acceleration and heading imply, with no body-rate setpoint.
/// The thrust is the commanded U1 as a fraction of the maximum.
fn attitude_target(st: &VehicleStatus) -> MavMessage {
    let t = &st.target;
    let implied = attitude_for_acceleration(t.acc_ned_mps2, t.yaw_ned_rad, t.gravity_mps2);
    let (q, rates) = if t.attitude_level {
        (t.attitude_q_ned.unwrap_or(implied), t.body_rates_frd_radps)
    } else {
        (implied, [None; 3])
    };
    // Bits 0-2: body roll / pitch / yaw rate ignored; bit 7: attitude ignored.
    let mut mask = 0u8;
    for (k, r) in rates.iter().enumerate() {
        if r.is_none() {
            mask |= 1 << k;
        }
    }
    if t.attitude_level && t.attitude_q_ned.is_none() {
        mask |= 128;
    }
    let rate = |k: usize| rates[k].unwrap_or(0.0) as f32;
    MavMessage::ATTITUDE_TARGET(ATTITUDE_TARGET_DATA {
        time_boot_ms: st.time_boot_ms(),
        q: q.map(|c| c as f32),
        body_roll_rate: rate(0),
        body_pitch_rate: rate(1),
        body_yaw_rate: rate(2),
        thrust: t.thrust as f32,
        type_mask: AttitudeTargetTypemask::from_bits_retain(mask),
    })
}

/// POSITION_TARGET_LOCAL_NED (85): the reference the controller tracks, every field set; every
/// field marked ignored while an attitude-level setpoint is flown instead.
fn position_target_local_ned(st: &VehicleStatus) -> MavMessage {
    let t = &st.target;
    // x y z, vx vy vz, ax ay az, yaw, yaw rate (bit 9, force, stays clear).
    let ignore_all = 0b1101_1111_1111;
    let (p, v, a) = (t.pos_ned_m, t.vel_ned_mps, t.acc_ned_mps2);
    MavMessage::POSITION_TARGET_LOCAL_NED(POSITION_TARGET_LOCAL_NED_DATA {
        time_boot_ms: st.time_boot_ms(),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        vx: v.x as f32,
        vy: v.y as f32,
        vz: v.z as f32,
        afx: a.x as f32,
        afy: a.y as f32,
        afz: a.z as f32,
        yaw: crate::control::reference::wrap_pi(t.yaw_ned_rad) as f32,
        yaw_rate: t.yaw_rate_ned_radps as f32,
        type_mask: PositionTargetTypemask::from_bits_retain(if t.attitude_level {
            ignore_all
        } else {
            0
        }),
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
    })
}

/// Motor outputs (us) of rotors 1..4 from their speeds: thrust goes as speed squared and PWM
/// linearly with thrust, 1000 us at rest to 2000 us at full speed; 900 us disarmed.
fn motor_pwm_us(st: &VehicleStatus) -> [f64; 4] {
    let w_max = st.rotor_max_radps.max(1e-9);
    st.rotor_speeds_radps.map(|w| {
        if st.armed {
            let frac = (w / w_max).clamp(0.0, 1.0);
            PWM_MIN_US + (PWM_MAX_US - PWM_MIN_US) * frac * frac
        } else {
            PWM_DISARMED_US
        }
    })
}

/// The PWM outputs 1..8 (us): each shows what its PWM_MAIN_FUNCn routes to it (SITL: rotors 1..4
/// (front, right, rear, left) on outputs 1..4, 5..8 disabled).
fn outputs_us(st: &VehicleStatus) -> [f64; crate::autopilot::actuators::OUTPUTS] {
    crate::autopilot::actuators::outputs_us(
        &st.output_functions,
        &motor_pwm_us(st),
        st.armed,
        &st.actuator_set,
    )
}

/// SERVO_OUTPUT_RAW (36): outputs 1..8.
fn servo_output_raw(st: &VehicleStatus) -> MavMessage {
    let pwm = outputs_us(st).map(|u| u.round().clamp(0.0, 65535.0) as u16);
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: st.time_us as u32,
        servo1_raw: pwm[0],
        servo2_raw: pwm[1],
        servo3_raw: pwm[2],
        servo4_raw: pwm[3],
        servo5_raw: pwm[4],
        servo6_raw: pwm[5],
        servo7_raw: pwm[6],
        servo8_raw: pwm[7],
        port: 0,
        servo9_raw: 0,
        servo10_raw: 0,
        servo11_raw: 0,
        servo12_raw: 0,
        servo13_raw: 0,
        servo14_raw: 0,
        servo15_raw: 0,
        servo16_raw: 0,
    })
}

/// ACTUATOR_OUTPUT_STATUS (375): the same outputs; `active` is their count (PWM_MAIN_FUNC1..8),
/// as PX4 sends the count of its outputs (MAVSDK lists that many).
fn actuator_output_status(st: &VehicleStatus) -> MavMessage {
    let mut actuator = [0.0f32; 32];
    for (a, u) in actuator.iter_mut().zip(outputs_us(st)) {
        *a = u as f32;
    }
    MavMessage::ACTUATOR_OUTPUT_STATUS(ACTUATOR_OUTPUT_STATUS_DATA {
        time_usec: st.time_us,
        active: crate::autopilot::actuators::OUTPUTS as u32,
        actuator,
    })
}

/// ORBIT_EXECUTION_STATUS (360): signed radius, centre as latitude / longitude 1e7 and the
/// altitude AMSL, frame MAV_FRAME_GLOBAL, as PX4 fills it.
fn orbit_execution_status(time_us: u64, o: &crate::autopilot::orbit::OrbitStatus) -> MavMessage {
    MavMessage::ORBIT_EXECUTION_STATUS(ORBIT_EXECUTION_STATUS_DATA {
        time_usec: time_us,
        radius: o.radius_m as f32,
        x: (o.lat_deg * 1e7).round() as i32,
        y: (o.lon_deg * 1e7).round() as i32,
        z: o.alt_amsl_m as f32,
        frame: MavFrame::MAV_FRAME_GLOBAL,
    })
}

/// ESTIMATOR_STATUS flags of an estimate: attitude (1), horizontal (2) and vertical (4)
/// velocity, relative and absolute horizontal position and both predicted ones (8, 16, 256,
/// 512), absolute and above-ground height (32, 64), constant position mode without horizontal
/// aiding (128), GPS glitch (1024).
pub fn estimator_flags(f: &crate::nav::NavFlags) -> u16 {
    let mut bits = 0u16;
    for (on, b) in [
        (f.attitude, 1),
        (f.velocity_horiz, 2),
        (f.velocity_vert, 4),
        (f.pos_horiz, 8 | 16 | 256 | 512),
        (f.pos_vert, 32 | 64),
        (!f.pos_horiz, 128),
        (f.gps_glitch, 1024),
    ] {
        if on {
            bits |= b;
        }
    }
    bits
}

/// ESTIMATOR_STATUS (230): the estimator's flags, test ratios and accuracies; without an
/// estimator (no sensor model behind the status) every solution flag is good and the accuracies
/// exact.
fn estimator_status(st: &VehicleStatus) -> MavMessage {
    let (flags, r, eph, epv) = if st.nav_known {
        let n = &st.nav;
        (estimator_flags(&n.flags), n.ratios, n.eph_m, n.epv_m)
    } else {
        (ESTIMATOR_FLAGS, crate::nav::TestRatios::default(), 0.0, 0.0)
    };
    MavMessage::ESTIMATOR_STATUS(ESTIMATOR_STATUS_DATA {
        time_usec: st.time_us,
        vel_ratio: r.vel as f32,
        pos_horiz_ratio: r.pos_horiz as f32,
        pos_vert_ratio: r.pos_vert as f32,
        mag_ratio: r.mag as f32,
        hagl_ratio: 0.0,
        tas_ratio: 0.0,
        pos_horiz_accuracy: eph as f32,
        pos_vert_accuracy: epv as f32,
        flags: EstimatorStatusFlags::from_bits_retain(flags),
    })
}

fn battery_status(st: &VehicleStatus) -> MavMessage {
    // BAT1_N_CELLS equal cells (the first ten in `voltages`, the rest in `voltages_ext`), the
    // others unused (65535 / 0).
    let cells = usize::from(st.battery_cells.clamp(1, 14));
    let cell_mv = (st.battery_v * 1000.0 / cells as f64)
        .round()
        .clamp(0.0, 65534.0) as u16;
    let mut voltages = [u16::MAX; 10];
    voltages[..cells.min(10)].fill(cell_mv);
    let mut voltages_ext = [0u16; 4];
    if cells > 10 {
        voltages_ext[..cells - 10].fill(cell_mv);
    }
    let charge_state = match st.battery_charge_state {
        2 => MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_LOW,
        3 => MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_CRITICAL,
        4 => MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_EMERGENCY,
        _ => MavBatteryChargeState::MAV_BATTERY_CHARGE_STATE_OK,
    };
    MavMessage::BATTERY_STATUS(BATTERY_STATUS_DATA {
        current_consumed: st.battery_used_mah.round() as i32,
        energy_consumed: -1,
        temperature: i16::MAX,
        voltages,
        current_battery: (st.battery_a * 100.0).round().clamp(0.0, 32767.0) as i16,
        id: 0,
        battery_function: MavBatteryFunction::MAV_BATTERY_FUNCTION_ALL,
        mavtype: MavBatteryType::MAV_BATTERY_TYPE_LIPO,
        battery_remaining: (st.battery_remaining * 100.0).round().clamp(0.0, 100.0) as i8,
        time_remaining: st.battery_time_remaining_s.max(0),
        charge_state,
        voltages_ext,
        mode: MavBatteryMode::MAV_BATTERY_MODE_UNKNOWN,
        fault_bitmask: MavBatteryFault::empty(),
    })
}

/// FENCE_STATUS: breached now, breaches since boot, the last one's type and time; the
/// mitigation is the failsafe in force (MAV_FENCE_MITIGATE 2 VEL_LIMIT is not flown here: 1
/// NONE or 0 UNKNOWN).
fn fence_status(st: &VehicleStatus) -> MavMessage {
    let f = &st.fence;
    MavMessage::FENCE_STATUS(FENCE_STATUS_DATA {
        breach_time: f.breach_time_ms,
        breach_count: f.breach_count,
        breach_status: u8::from(f.breached),
        breach_type: match f.breach_type {
            1 => FenceBreach::FENCE_BREACH_MINALT,
            2 => FenceBreach::FENCE_BREACH_MAXALT,
            3 => FenceBreach::FENCE_BREACH_BOUNDARY,
            _ => FenceBreach::FENCE_BREACH_NONE,
        },
        breach_mitigation: if f.failsafe_engaged {
            FenceMitigate::FENCE_MITIGATE_UNKNOWN
        } else {
            FenceMitigate::FENCE_MITIGATE_NONE
        },
    })
}

fn wind_cov(st: &VehicleStatus) -> MavMessage {
    let w = st.wind_ned_mps;
    MavMessage::WIND_COV(WIND_COV_DATA {
        time_usec: st.time_us,
        wind_x: w.x as f32,
        wind_y: w.y as f32,
        wind_z: w.z as f32,
        var_horiz: 0.0,
        var_vert: 0.0,
        wind_alt: st.global().alt_amsl_m as f32,
        horiz_accuracy: 0.0,
        vert_accuracy: 0.0,
    })
}

/// PROTOCOL_VERSION (answer to REQUEST_MESSAGE 300 and MAV_CMD_REQUEST_PROTOCOL_VERSION): MAVLink
/// 2 (200), supporting 1 and 2; the definition hashes are not known (zeros, which PX4 also
/// accepts). Every frame of this vehicle is MAVLink 2, this one too. (Deprecated in common.xml
/// since 2025-11, but MAVSDK and QGroundControl still ask for it on connect.)
#[allow(deprecated)]
pub fn protocol_version() -> MavMessage {
    MavMessage::PROTOCOL_VERSION(PROTOCOL_VERSION_DATA {
        version: 200,
        min_version: 100,
        max_version: 200,
        spec_version_hash: [0; 8],
        library_version_hash: [0; 8],
    })
}

fn general_uri() -> CharArray<100> {
    let mut uri = [0u8; 100];
    let s = crate::link::ftp::files::GENERAL_URI.as_bytes();
    uri[..s.len()].copy_from_slice(s);
    CharArray::new(uri)
}

/// COMPONENT_METADATA: where the general metadata file is (served by this vehicle's FTP) and its
/// CRC.
pub fn component_metadata(st: &VehicleStatus) -> MavMessage {
    MavMessage::COMPONENT_METADATA(COMPONENT_METADATA_DATA {
        time_boot_ms: st.time_boot_ms(),
        file_crc: crate::link::ftp::files::metadata().general_crc,
        uri: general_uri(),
    })
}

/// COMPONENT_INFORMATION (deprecated form of COMPONENT_METADATA; QGC asks when 397 fails).
#[allow(deprecated)]
pub fn component_information(st: &VehicleStatus) -> MavMessage {
    MavMessage::COMPONENT_INFORMATION(COMPONENT_INFORMATION_DATA {
        time_boot_ms: st.time_boot_ms(),
        general_metadata_file_crc: crate::link::ftp::files::metadata().general_crc,
        peripherals_metadata_file_crc: 0,
        general_metadata_uri: general_uri(),
        peripherals_metadata_uri: CharArray::new([0u8; 100]),
    })
}

/// AUTOPILOT_VERSION (answer to REQUEST_MESSAGE 148 and the legacy 520).
pub fn autopilot_version(_st: &VehicleStatus) -> MavMessage {
    let mut custom = [0u8; 8];
    custom.copy_from_slice(b"chadcsit");
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities: MavProtocolCapability::from_bits_retain(CAPABILITIES),
        uid: 0x4348_4144_4300_0001,
        flight_sw_version: FLIGHT_SW_VERSION,
        middleware_sw_version: 0,
        os_sw_version: 0,
        board_version: 0,
        vendor_id: 0,
        product_id: 0,
        flight_custom_version: custom,
        middleware_custom_version: [0; 8],
        os_custom_version: [0; 8],
        uid2: [0; 18],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heartbeat_says_disarmed_px4_quadrotor_with_custom_mode_flag() {
        let st = VehicleStatus {
            custom_mode: 0x0304_0000,
            ..Default::default()
        };
        let MavMessage::HEARTBEAT(h) = heartbeat(&st) else {
            panic!()
        };
        // Hold (AUTO / LOITER): CUSTOM_MODE | AUTO | GUIDED | STABILIZE, as PX4.
        assert_eq!(h.base_mode.bits(), 29);
        assert_eq!(h.custom_mode, 0x0304_0000);
        assert_eq!(h.mavtype, MavType::MAV_TYPE_QUADROTOR);
        assert_eq!(h.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
        assert_eq!(h.system_status, MavState::MAV_STATE_STANDBY);
        let MavMessage::HEARTBEAT(h) = heartbeat(&VehicleStatus { armed: true, ..st }) else {
            panic!()
        };
        assert_eq!(h.base_mode.bits(), 157);
    }

    #[test]
    fn base_mode_follows_px4_per_mode() {
        let cases = [
            (0x0001_0000, 81), // Manual
            (0x0007_0000, 81), // Stabilized
            (0x0002_0000, 81), // Altitude
            (0x0003_0000, 81), // Position
            (0x0103_0000, 17), // Orbit (POSCTL / ORBIT)
            (0x0005_0000, 65), // Acro
            (0x0404_0000, 29), // Mission
            (0x0304_0000, 29), // Hold
            (0x0504_0000, 29), // Return
            (0x0604_0000, 29), // Land
            (0x0204_0000, 29), // Takeoff
            (0x0804_0000, 17), // Follow target
            (0x0006_0000, 17), // Offboard
        ];
        for (mode, want) in cases {
            assert_eq!(base_mode(mode, false).bits(), want, "{mode:#x}");
            assert_eq!(base_mode(mode, true).bits(), want | 128, "{mode:#x} armed");
        }
    }

    #[test]
    fn capabilities_are_what_the_vehicle_takes() {
        use MavProtocolCapability as C;
        let c = C::from_bits_retain(CAPABILITIES);
        for bit in [
            C::MAV_PROTOCOL_CAPABILITY_MISSION_INT,
            C::MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
            C::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
            C::MAV_PROTOCOL_CAPABILITY_FTP,
            C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED,
            C::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT,
            C::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        ] {
            assert!(c.contains(bit), "{bit:?}");
        }
        assert!(c.contains(C::MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET));
        assert!(!c.contains(C::MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION));
    }

    #[test]
    fn sys_status_has_the_bits_mavsdk_health_reads() {
        let MavMessage::SYS_STATUS(s) = sys_status(&VehicleStatus::default()) else {
            panic!()
        };
        let (p, h) = (
            s.onboard_control_sensors_present.bits(),
            s.onboard_control_sensors_health.bits(),
        );
        for bit in [1u32, 2, 4, 32, 0x1000_0000] {
            assert!(p & bit != 0 && h & bit != 0, "bit {bit:#x}");
        }
    }

    #[test]
    fn scheduler_follows_rates_and_set_message_interval() {
        let mut s = Scheduler::new(LinkKind::Gcs);
        let mut count = std::collections::HashMap::new();
        for t in 0..10_000u64 {
            s.due(t * 1000, |id, _| *count.entry(id).or_insert(0) += 1);
        }
        assert_eq!(count[&id::HEARTBEAT], 10);
        assert_eq!(count[&id::ATTITUDE], 500);
        assert_eq!(count[&id::HOME_POSITION], 5);
        assert!(s.set_interval(id::ATTITUDE, -1.0, 10_000_000).is_ok());
        assert!(
            s.set_interval(id::HOME_POSITION, 100_000.0, 10_000_000)
                .is_ok()
        );
        assert_eq!(
            s.set_interval(9999, 1000.0, 0),
            Err(IntervalRefused::NotStreamed)
        );
        assert_eq!(
            s.set_interval(id::GPS_RAW_INT, -0.6, 0),
            Err(IntervalRefused::Invalid)
        );
        for us in [-1.0, 2_000_000.0, 3.6e9] {
            assert_eq!(
                s.set_interval(id::HEARTBEAT, us, 0),
                Err(IntervalRefused::Heartbeat),
                "{us}"
            );
        }
        assert!(s.set_interval(id::HEARTBEAT, 0.0, 0).is_ok());
        assert!(s.set_interval(id::HEARTBEAT, 1_000_000.0, 0).is_ok());
        let mut count = std::collections::HashMap::new();
        for t in 10_000..11_000u64 {
            s.due(t * 1000, |id, _| *count.entry(id).or_insert(0) += 1);
        }
        assert_eq!(count.get(&id::ATTITUDE), None);
        assert_eq!(count[&id::HOME_POSITION], 10);
        assert!(s.set_interval(id::ATTITUDE, 0.0, 0).is_ok());
        assert_eq!(s.interval_us(id::ATTITUDE), Some(20_000));
    }

    #[test]
    fn global_position_is_home_plus_local_and_heading_wraps() {
        let st = VehicleStatus {
            pos_ned_m: Vector3::new(0.0, 0.0, -10.0),
            euler_ned_rad: Vector3::new(0.0, 0.0, -0.01),
            ..Default::default()
        };
        let MavMessage::GLOBAL_POSITION_INT(g) = global_position_int(&st) else {
            panic!()
        };
        assert_eq!(g.relative_alt, 10_000);
        assert_eq!(g.alt, 498_000);
        assert_eq!(g.lat, 473_977_420);
        assert_eq!(g.hdg, 35943);
    }

    #[test]
    fn attitude_target_is_the_flown_setpoint_or_the_one_the_reference_implies() {
        // A position reference accelerating 2 m/s^2 north: the nose pitches down (negative
        // pitch, FRD) by atan(2 / g), wings level, heading kept.
        let mut st = VehicleStatus::default();
        st.target.acc_ned_mps2 = Vector3::new(2.0, 0.0, 0.0);
        st.target.yaw_ned_rad = 0.5;
        st.target.gravity_mps2 = 9.81;
        st.target.thrust = 0.55;
        let MavMessage::ATTITUDE_TARGET(a) = attitude_target(&st) else {
            panic!()
        };
        let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(a.q[0]),
            f64::from(a.q[1]),
            f64::from(a.q[2]),
            f64::from(a.q[3]),
        ));
        let nose = q * Vector3::x();
        let down = q * Vector3::z();
        // Body z against the specific force (2, 0, -g): tilted towards north.
        let want_down = Vector3::new(-2.0, 0.0, 9.81).normalize();
        assert!((down - want_down).norm() < 1e-6, "{down:?}");
        assert!((nose.y.atan2(nose.x) - 0.5).abs() < 1e-6, "heading kept");
        assert_eq!((a.type_mask.bits(), a.thrust), (7, 0.55));
        let MavMessage::POSITION_TARGET_LOCAL_NED(p) = position_target_local_ned(&st) else {
            panic!()
        };
        assert_eq!(p.type_mask.bits(), 0);

        // Flying an attitude setpoint with a yaw-rate feed-forward: that setpoint.
        st.target.attitude_level = true;
        st.target.attitude_q_ned = Some(frames::quaternion_from_euler_ned(0.1, 0.0, 0.0));
        st.target.body_rates_frd_radps = [None, None, Some(0.3)];
        let MavMessage::ATTITUDE_TARGET(a) = attitude_target(&st) else {
            panic!()
        };
        assert_eq!(a.type_mask.bits(), 1 | 2);
        assert_eq!(a.body_yaw_rate, 0.3);
        assert!((f64::from(a.q[1]) - (0.05f64).sin()).abs() < 1e-6);
        // Rates only: the attitude is marked ignored; the position target is not tracked.
        st.target.attitude_q_ned = None;
        st.target.body_rates_frd_radps = [Some(0.1), Some(0.0), Some(0.0)];
        let MavMessage::ATTITUDE_TARGET(a) = attitude_target(&st) else {
            panic!()
        };
        assert_eq!((a.type_mask.bits(), a.body_roll_rate), (128, 0.1));
        let MavMessage::POSITION_TARGET_LOCAL_NED(p) = position_target_local_ned(&st) else {
            panic!()
        };
        assert_eq!(p.type_mask.bits(), 0b1101_1111_1111);
    }

    #[test]
    fn rc_channels_reflect_the_sticks_and_the_rc_state() {
        let MavMessage::RC_CHANNELS(r) = rc_channels(&VehicleStatus::default()) else {
            panic!("not RC_CHANNELS");
        };
        assert_eq!(
            (r.chancount, r.chan1_raw),
            (0, u16::MAX),
            "nothing received yet"
        );
        let st = VehicleStatus {
            rc: RcStatus {
                present: true,
                sticks: Some(RcSticks {
                    roll: -1.0,
                    pitch: 0.5,
                    throttle: 0.25,
                    yaw: 0.2,
                    buttons: 0b10,
                }),
            },
            ..Default::default()
        };
        let MavMessage::RC_CHANNELS(r) = rc_channels(&st) else {
            panic!("not RC_CHANNELS");
        };
        assert_eq!(
            (r.chan1_raw, r.chan2_raw, r.chan3_raw, r.chan4_raw),
            (1000, 1750, 1250, 1600)
        );
        assert_eq!(
            (r.chan5_raw, r.chan6_raw, r.chan17_raw),
            (1000, 2000, u16::MAX)
        );
        assert_eq!((r.chancount, r.rssi), (16, 255));
        let lost = VehicleStatus {
            rc: RcStatus {
                present: false,
                ..st.rc
            },
            ..st
        };
        let MavMessage::RC_CHANNELS(r) = rc_channels(&lost) else {
            panic!("not RC_CHANNELS");
        };
        assert_eq!(r.rssi, 0, "lost");
    }
}
