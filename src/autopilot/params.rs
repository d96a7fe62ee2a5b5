//! The vehicle's parameter table: names (PX4 style), types, defaults, ranges, stable indices.
//!
//! Owns the typed values only. The wire encoding (PX4 bytewise INT32 in a float) belongs to the
//! link; applying a change to the simulation belongs to the vehicle. The table is declared once
//! with [`params!`]-style rows so that [`Param`] (O(1) typed access in the tick) and the row order
//! (`param_index` on the wire) cannot drift apart. Indices and the count never change at run time.

use thiserror::Error;

use crate::control::ControllerKind;

/// A parameter value with its MAVLink type.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// MAV_PARAM_TYPE_INT32.
    Int(i32),
    /// MAV_PARAM_TYPE_REAL32.
    Real(f32),
}

impl ParamValue {
    /// As f64 (for range checks and real-valued use).
    pub fn as_f64(self) -> f64 {
        match self {
            ParamValue::Int(v) => f64::from(v),
            ParamValue::Real(v) => f64::from(v),
        }
    }
}

/// The type of a parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// INT32.
    Int,
    /// REAL32.
    Real,
}

/// One row of the table.
#[derive(Debug, Clone, Copy)]
pub struct ParamDef {
    /// Wire name (at most 16 characters).
    pub name: &'static str,
    /// Type.
    pub kind: ParamKind,
    /// Default value (as f64; converted to the kind).
    pub default: f64,
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Unit ("" when none).
    pub unit: &'static str,
    /// Refused at run time (set on the command line instead).
    pub read_only: bool,
    /// One-line description, for the README table and the ground station's short text.
    pub description: &'static str,
    /// Parameter group shown by ground stations ("" = from the name's prefix, see
    /// [`ParamDef::group`]).
    pub group: &'static str,
    /// Longer explanation (options, what a value does); "" when the short one says it all.
    pub long_description: &'static str,
    /// Decimal places a ground station shows (`None` = from the default and minimum).
    pub decimals: Option<u8>,
    /// A change takes effect only after a restart (PX4's `@reboot_required`).
    pub reboot_required: bool,
    /// Kept for PX4 compatibility (clients set it and read it back) but the vehicle does not
    /// act on it yet.
    pub stored_only: bool,
}

impl ParamDef {
    /// The fields a row does not give.
    const ROW: ParamDef = ParamDef {
        name: "",
        kind: ParamKind::Real,
        default: 0.0,
        min: 0.0,
        max: 0.0,
        unit: "",
        read_only: false,
        description: "",
        group: "",
        long_description: "",
        decimals: None,
        reboot_required: false,
        stored_only: false,
    };

    /// The group: the row's own, else PX4's group for the name's prefix.
    pub fn group(&self) -> &'static str {
        if !self.group.is_empty() {
            return self.group;
        }
        GROUPS
            .iter()
            .find(|(prefix, _)| self.name.starts_with(prefix))
            .map(|(_, g)| *g)
            .unwrap_or("Miscellaneous")
    }

    /// Decimal places: the row's own, else 0 for an INT32 and, for a REAL32, the places its
    /// default and minimum need (at least 1, at most 6).
    pub fn decimals(&self) -> u8 {
        if let Some(d) = self.decimals {
            return d;
        }
        if self.kind == ParamKind::Int {
            return 0;
        }
        let places = |v: f64| {
            (0u8..=6)
                .find(|&d| {
                    let s = 10f64.powi(i32::from(d));
                    ((v * s).round() - v * s).abs() < 1e-6
                })
                .unwrap_or(6)
        };
        places(self.default).max(places(self.min)).max(1)
    }

    /// The long description with the "not acted on" note of a stored-only row.
    pub fn full_description(&self) -> String {
        let mut s = String::from(self.long_description);
        if self.stored_only {
            if !s.is_empty() {
                s.push(' ');
            }
            s.push_str(STORED_ONLY_NOTE);
        }
        s
    }
}

/// What a stored-only row says about itself.
pub const STORED_ONLY_NOTE: &str = "Stored for PX4 compatibility: clients can set and read it, but this vehicle does not act on it yet.";

/// PX4's parameter groups by name prefix (longest prefixes first where they overlap).
const GROUPS: &[(&str, &str)] = &[
    ("CTL_", "CHADC control"),
    ("DOFL_", "DOFL control"),
    ("SIM_GPS", "Simulator"),
    ("SIM_", "Simulator"),
    ("SIH_", "Simulation In Hardware"),
    ("MPC_", "Multicopter Position Control"),
    ("MC_ACRO", "Multicopter Rate Control"),
    ("MC_", "Multicopter Attitude Control"),
    ("MIS_", "Mission"),
    ("NAV_", "Mission"),
    ("RTL_", "Return Mode"),
    ("GF_", "Geofence"),
    ("FLW_TGT_", "Follow target"),
    ("COM_", "Commander"),
    ("SYS_", "System"),
    ("MAV_", "MAVLink"),
    ("BAT", "Battery Calibration"),
    ("MAN_", "Manual Control"),
    ("EKF2_", "EKF2"),
    ("SENS_", "Sensors"),
    ("PWM_MAIN", "Actuator Outputs"),
    ("CA_", "Geometry"),
];

/// Why a parameter write was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// No parameter with that name or index.
    #[error("no such parameter")]
    Unknown,
    /// Out of `[min, max]`, NaN, or not an integer for an INT32.
    #[error("{name}: {value} is out of range [{min}, {max}]")]
    OutOfRange {
        /// Name.
        name: &'static str,
        /// Refused value.
        value: f64,
        /// Minimum.
        min: f64,
        /// Maximum.
        max: f64,
    },
    /// The parameter cannot be changed while running.
    #[error("{0} is read-only")]
    ReadOnly(&'static str),
    /// The value is in range but the vehicle refused it (e.g. gains that are not Hurwitz).
    #[error("{name}: {reason}")]
    Rejected {
        /// Name.
        name: &'static str,
        /// Why.
        reason: String,
    },
}

/// Rows are `Variant => "NAME", Kind, default, min, max, "unit", read_only, "description"`,
/// optionally followed by `, field = value` pairs for the metadata fields of [`ParamDef`]
/// (`group`, `long_description`, `decimals`, `reboot_required`, `stored_only`).
macro_rules! param_table {
    ($( $variant:ident => $name:literal, $kind:ident, $default:expr, $min:expr, $max:expr, $unit:literal, $ro:literal, $desc:expr $(, $field:ident = $value:expr)* ; )*) => {
        /// Typed handle of every parameter; the discriminant is the wire `param_index`.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        #[repr(usize)]
        pub enum Param { $( #[doc = $desc] $variant ),* }

        /// Every parameter row, in `param_index` order.
        pub const PARAM_DEFS: &[ParamDef] = &[
            $( ParamDef { name: $name, kind: ParamKind::$kind, default: $default as f64, min: $min as f64, max: $max as f64, unit: $unit, read_only: $ro, description: $desc, $( $field: $value, )* ..ParamDef::ROW } ),*
        ];

        impl Param {
            /// Every handle, in index order.
            pub const ALL: &[Param] = &[ $( Param::$variant ),* ];
        }
    };
}

param_table! {
    CtlType => "CTL_TYPE", Int, 0, 0, ControllerKind::CTL_TYPE_MAX, "", false, crate::control::ctl_type_description!();
    CtlCH => "CTL_C_H", Real, 40.0, 0.0, 1000.0, "1/s", false, "Heading sliding surface slope c_h (Eq. 38); CTL_C_H..CTL_LD5 set the CHADC/SMC gains, DOFL_* the DOFL ones; a change to the law in force re-engages it with a fresh observer";
    CtlKH => "CTL_K_H", Real, 2.0, 0.0, 1000.0, "1/s", false, "Heading reaching gain k_h (Eq. 43)";
    CtlKHs => "CTL_K_HS", Real, 5.0, 0.0, 1000.0, "", false, "Heading switching gain k_hs (Eq. 43)";
    CtlC1 => "CTL_C1", Real, 8.0, 0.0, 1000.0, "", false, "Position sliding surface coefficient c1 (Eq. 47)";
    CtlC2 => "CTL_C2", Real, 12.0, 0.0, 1000.0, "", false, "Position sliding surface coefficient c2 (Eq. 47)";
    CtlC3 => "CTL_C3", Real, 6.0, 0.0, 1000.0, "", false, "Position sliding surface coefficient c3 (Eq. 47)";
    CtlKP => "CTL_K_P", Real, 5.0, 0.0, 1000.0, "1/s", false, "Position reaching gain k_p (Eq. 53)";
    CtlKPs => "CTL_K_PS", Real, 80.0, 0.0, 10000.0, "", false, "Position switching gain k_ps (Eq. 53)";
    CtlPhi => "CTL_PHI", Real, 0.1, 0.0001, 10.0, "", false, "Boundary layer phi of sat(S/phi)";
    CtlLd1 => "CTL_LD1", Real, 1.0, 0.01, 1000.0, "1/s", false, "Observer gain l_d1 (forces d1)";
    CtlLd2 => "CTL_LD2", Real, 1.0, 0.01, 1000.0, "1/s", false, "Observer gain l_d2 (d_phi, d_theta)";
    CtlLd3 => "CTL_LD3", Real, 10.0, 0.01, 1000.0, "1/s", false, "Observer gain l_d3 (moments d_p, d_q)";
    CtlLd4 => "CTL_LD4", Real, 1.0, 0.01, 1000.0, "1/s", false, "Observer gain l_d4 (d_psi)";
    CtlLd5 => "CTL_LD5", Real, 10.0, 0.01, 1000.0, "1/s", false, "Observer gain l_d5 (moment d_r)";
    DoflCH => "DOFL_C_H", Real, 2.0, 0.0, 1000.0, "1/s", false, "DOFL heading surface slope c_h (docs/design.md 2.7; DOFL has no switching term, so no k_hs / k_ps)";
    DoflKH => "DOFL_K_H", Real, 2.0, 0.0, 1000.0, "1/s", false, "DOFL heading reaching gain k_h";
    DoflC1 => "DOFL_C1", Real, 8.0, 0.0, 1000.0, "", false, "DOFL position surface coefficient c1";
    DoflC2 => "DOFL_C2", Real, 12.0, 0.0, 1000.0, "", false, "DOFL position surface coefficient c2";
    DoflC3 => "DOFL_C3", Real, 6.0, 0.0, 1000.0, "", false, "DOFL position surface coefficient c3";
    DoflKP => "DOFL_K_P", Real, 2.0, 0.0, 1000.0, "1/s", false, "DOFL position reaching gain k_p";
    DoflLd1 => "DOFL_LD1", Real, 1.0, 0.01, 1000.0, "1/s", false, "DOFL observer gain l_d1";
    DoflLd2 => "DOFL_LD2", Real, 1.0, 0.01, 1000.0, "1/s", false, "DOFL observer gain l_d2";
    DoflLd3 => "DOFL_LD3", Real, 1.0, 0.01, 1000.0, "1/s", false, "DOFL observer gain l_d3";
    DoflLd4 => "DOFL_LD4", Real, 1.0, 0.01, 1000.0, "1/s", false, "DOFL observer gain l_d4";
    DoflLd5 => "DOFL_LD5", Real, 1.0, 0.01, 1000.0, "1/s", false, "DOFL observer gain l_d5";
    AsmcCRp => "ASMC_C_RP", Real, 8.0, 0.01, 1000.0, "1/s", false, "Att-SMC roll/pitch surface slope c (on S = 0 the angle error decays as exp(-c t)); ASMC_* set the gains of att-smc and of attitude targets flown directly (docs/control/attitude-smc.md)";
    AsmcKRp => "ASMC_K_RP", Real, 12.0, 0.01, 1000.0, "1/s", false, "Att-SMC roll/pitch reaching gain k";
    AsmcKsRp => "ASMC_KS_RP", Real, 2.0, 0.0, 1000.0, "rad/s^2", false, "Att-SMC roll/pitch switching gain k_s";
    AsmcCY => "ASMC_C_Y", Real, 3.0, 0.01, 1000.0, "1/s", false, "Att-SMC yaw surface slope c";
    AsmcKY => "ASMC_K_Y", Real, 6.0, 0.01, 1000.0, "1/s", false, "Att-SMC yaw reaching gain k";
    AsmcKsY => "ASMC_KS_Y", Real, 1.0, 0.0, 1000.0, "rad/s^2", false, "Att-SMC yaw switching gain k_s";
    AsmcPhi => "ASMC_PHI", Real, 0.2, 0.0001, 100.0, "rad/s", false, "Att-SMC boundary layer phi of sat(S/phi), all three surfaces";
    AsmcKPos => "ASMC_K_POS", Real, 4.0, 0.01, 100.0, "1/s^2", false, "Att-SMC outer loop position gain";
    AsmcKVel => "ASMC_K_VEL", Real, 4.0, 0.01, 100.0, "1/s", false, "Att-SMC outer loop velocity gain";
    AsmcTiltMax => "ASMC_TILT_MAX", Real, 45.0, 1.0, 89.0, "deg", false, "Att-SMC largest tilt the outer loop commands";
    AsmcLd1 => "ASMC_LD1", Real, 1.0, 0.01, 1000.0, "1/s", false, "Att-SMC observer gain l_d1 (forces d1)";
    AsmcLd2 => "ASMC_LD2", Real, 1.0, 0.01, 1000.0, "1/s", false, "Att-SMC observer gain l_d2 (d_phi, d_theta)";
    AsmcLd3 => "ASMC_LD3", Real, 10.0, 0.01, 1000.0, "1/s", false, "Att-SMC observer gain l_d3 (moments d_p, d_q)";
    AsmcLd4 => "ASMC_LD4", Real, 1.0, 0.01, 1000.0, "1/s", false, "Att-SMC observer gain l_d4 (d_psi)";
    AsmcLd5 => "ASMC_LD5", Real, 10.0, 0.01, 1000.0, "1/s", false, "Att-SMC observer gain l_d5 (moment d_r)";
    MpcXyVelMax => "MPC_XY_VEL_MAX", Real, 12.0, 0.5, 20.0, "m/s", false, "Horizontal speed limit of the reference";
    MpcXyCruise => "MPC_XY_CRUISE", Real, 5.0, 0.5, 20.0, "m/s", false, "Horizontal speed in Hold, Return, reposition (capped by MPC_XY_VEL_MAX)";
    MpcZVelMaxUp => "MPC_Z_VEL_MAX_UP", Real, 3.0, 0.5, 8.0, "m/s", false, "Climb speed limit";
    MpcZVelMaxDn => "MPC_Z_VEL_MAX_DN", Real, 1.5, 0.5, 4.0, "m/s", false, "Descent speed limit";
    MpcAccHor => "MPC_ACC_HOR", Real, 3.0, 0.5, 15.0, "m/s^2", false, "Horizontal acceleration limit of the reference";
    MpcAccUpMax => "MPC_ACC_UP_MAX", Real, 4.0, 0.5, 15.0, "m/s^2", false, "Upward acceleration limit";
    MpcAccDownMax => "MPC_ACC_DOWN_MAX", Real, 3.0, 0.5, 15.0, "m/s^2", false, "Downward acceleration limit";
    MpcJerkAuto => "MPC_JERK_AUTO", Real, 4.0, 0.5, 80.0, "m/s^3", false, "Jerk limit of the reference (sets its smoothing bandwidth)";
    MpcTkoSpeed => "MPC_TKO_SPEED", Real, 1.5, 0.3, 5.0, "m/s", false, "Takeoff climb speed";
    MpcLandSpeed => "MPC_LAND_SPEED", Real, 0.7, 0.2, 3.0, "m/s", false, "Final landing descent speed";
    MpcYawrautoMax => "MPC_YAWRAUTO_MAX", Real, 45.0, 5.0, 360.0, "deg/s", false, "Yaw rate limit of the reference";
    MisTakeoffAlt => "MIS_TAKEOFF_ALT", Real, 2.5, 0.5, 200.0, "m", false, "Takeoff altitude above home when the command gives none";
    RtlReturnAlt => "RTL_RETURN_ALT", Real, 30.0, 0.0, 300.0, "m", false, "Return altitude above home";
    ComOfLossT => "COM_OF_LOSS_T", Real, 1.0, 0.05, 60.0, "s", false, "Offboard: setpoint stream timeout (then Hold)";
    ComDisarmLand => "COM_DISARM_LAND", Real, 2.0, 0.0, 20.0, "s", false, "Auto-disarm this long after landing";
    ComDisarmPrflt => "COM_DISARM_PRFLT", Real, 10.0, -1.0, 60.0, "s", false, "Auto-disarm when armed on the ground without takeoff (<= 0: never)";
    ComSpoolupTime => "COM_SPOOLUP_TIME", Real, 1.0, 0.1, 5.0, "s", false, "Open-loop thrust spool-up before the controller engages";
    SysFailureEn => "SYS_FAILURE_EN", Int, 1, 0, 1, "", false, "Failure injection enabled (1 by default here: it is this tool's purpose)";
    SysAutostart => "SYS_AUTOSTART", Int, 10016, 0, 9_999_999, "", false, "PX4 airframe id (reported for ground stations; no effect)";
    MavSysId => "MAV_SYS_ID", Int, 1, 1, 254, "", true, "MAVLink system id (1 + --instance)";
    MavType => "MAV_TYPE", Int, 2, 2, 2, "", true, "MAV_TYPE_QUADROTOR";
    SimWindN => "SIM_WIND_N", Real, 0.0, -40.0, 40.0, "m/s", false, "Mean wind, north component (NED; a change starts an Eq. 19 gust)";
    SimWindE => "SIM_WIND_E", Real, 0.0, -40.0, 40.0, "m/s", false, "Mean wind, east component (NED)";
    SimWindD => "SIM_WIND_D", Real, 0.0, -40.0, 40.0, "m/s", false, "Mean wind, down component (NED)";
    SimWindRamp => "SIM_WIND_RAMP", Real, 5.0, 0.0, 600.0, "s", false, "Gust ramp time of a mean wind change (Eq. 19; 0 = step)";
    SimTurbEn => "SIM_TURB_EN", Int, 0, 0, 1, "", false, "Von Karman turbulence on (Eq. 20-22)";
    SimTurbW20 => "SIM_TURB_W20", Real, 15.0, 0.0, 40.0, "m/s", false, "Turbulence: wind speed at 20 ft (W20)";
    SimTurbSeed => "SIM_TURB_SEED", Int, 1, i32::MIN, i32::MAX, "", false, "Turbulence noise seed";
    SimDragEn => "SIM_DRAG_EN", Int, 1, 0, 1, "", false, "Aerodynamic drag on (Eq. 23-25)";
    SimMot1Eff => "SIM_MOT1_EFF", Real, 1.0, 0.0, 1.0, "", false, "Rotor 1 (front) effectiveness lambda_1";
    SimMot2Eff => "SIM_MOT2_EFF", Real, 1.0, 0.0, 1.0, "", false, "Rotor 2 (right) effectiveness lambda_2";
    SimMot3Eff => "SIM_MOT3_EFF", Real, 1.0, 0.0, 1.0, "", false, "Rotor 3 (rear) effectiveness lambda_3";
    SimMot4Eff => "SIM_MOT4_EFF", Real, 1.0, 0.0, 1.0, "", false, "Rotor 4 (left) effectiveness lambda_4";
    SimSensSeed => "SIM_SENS_SEED", Int, 1, i32::MIN, i32::MAX, "", false, "Sensor noise seed (ours; a change restarts every sensor's noise stream)";
    SimAccNoise => "SIM_ACC_NOISE", Real, 0.1, 0.0, 10.0, "m/s^2", false, "Accelerometer white noise, 1 sigma per axis (ours; PX4 SIH's level)";
    SimAccBiasX => "SIM_ACC_BIAS_X", Real, 0.0, -5.0, 5.0, "m/s^2", false, "Accelerometer bias, body x (FRD) (ours)";
    SimAccBiasY => "SIM_ACC_BIAS_Y", Real, 0.0, -5.0, 5.0, "m/s^2", false, "Accelerometer bias, body y (ours)";
    SimAccBiasZ => "SIM_ACC_BIAS_Z", Real, 0.0, -5.0, 5.0, "m/s^2", false, "Accelerometer bias, body z (ours)";
    SimGyroNoise => "SIM_GYRO_NOISE", Real, 0.01, 0.0, 1.0, "rad/s", false, "Gyroscope white noise, 1 sigma per axis (ours; PX4 SIH's level)";
    SimGyroBiasX => "SIM_GYRO_BIAS_X", Real, 0.0, -1.0, 1.0, "rad/s", false, "Gyroscope bias, body x (FRD) (ours)";
    SimGyroBiasY => "SIM_GYRO_BIAS_Y", Real, 0.0, -1.0, 1.0, "rad/s", false, "Gyroscope bias, body y (ours)";
    SimGyroBiasZ => "SIM_GYRO_BIAS_Z", Real, 0.0, -1.0, 1.0, "rad/s", false, "Gyroscope bias, body z (ours)";
    SimMagNoise => "SIM_MAG_NOISE", Real, 0.02, 0.0, 1.0, "gauss", false, "Magnetometer white noise, 1 sigma per axis (ours; PX4's simulated magnetometer level)";
    SimMagOffsetX => "SIM_MAG_OFFSET_X", Real, 0.0, -2.0, 2.0, "gauss", false, "Magnetometer offset, body x (FRD) (PX4 name)";
    SimMagOffsetY => "SIM_MAG_OFFSET_Y", Real, 0.0, -2.0, 2.0, "gauss", false, "Magnetometer offset, body y (PX4 name)";
    SimMagOffsetZ => "SIM_MAG_OFFSET_Z", Real, 0.0, -2.0, 2.0, "gauss", false, "Magnetometer offset, body z (PX4 name)";
    SimMagRate => "SIM_MAG_RATE", Real, 50.0, 1.0, 1000.0, "Hz", false, "Magnetometer sample rate (ours; PX4 samples at 50 Hz)";
    SimBaroNoise => "SIM_BARO_NOISE", Real, 1.0, 0.0, 1000.0, "Pa", false, "Barometer white noise, 1 sigma (ours; PX4's simulated barometer level)";
    SimBaroOffP => "SIM_BARO_OFF_P", Real, 0.0, -10000.0, 10000.0, "Pa", false, "Barometer pressure offset (PX4 name)";
    SimBaroOffT => "SIM_BARO_OFF_T", Real, 0.0, -50.0, 50.0, "degC", false, "Barometer temperature offset (PX4 name)";
    SimBaroRate => "SIM_BARO_RATE", Real, 20.0, 1.0, 1000.0, "Hz", false, "Barometer sample rate (ours; PX4 samples at 20 Hz)";
    SimGpsUsed => "SIM_GPS_USED", Int, 10, 0, 50, "", false, "GPS satellites reported; fewer than 4 give no fix (PX4 name)";
    SimGpsRate => "SIM_GPS_RATE", Real, 8.0, 1.0, 20.0, "Hz", false, "GPS sample rate (ours; PX4's simulated GPS gives 8 Hz)";
    SimGpsDelay => "SIM_GPS_DELAY", Real, 0.0, 0.0, 500.0, "ms", false, "Age of the state a GPS sample reports (ours; PX4's SIH has none)";
    SimGpsNoiseH => "SIM_GPS_NOISE_H", Real, 0.025, 0.0, 100.0, "m", false, "GPS horizontal position noise, stationary 1 sigma per axis of a Gauss-Markov process (ours; PX4's simulated GPS level)";
    SimGpsNoiseV => "SIM_GPS_NOISE_V", Real, 0.037, 0.0, 100.0, "m", false, "GPS vertical position noise, stationary 1 sigma (ours; PX4's simulated GPS level)";
    SimGpsNoiseS => "SIM_GPS_NOISE_S", Real, 0.024, 0.0, 10.0, "m/s", false, "GPS velocity noise, stationary 1 sigma per axis (ours; PX4's simulated GPS level)";
    SimGpsNoiseTp => "SIM_GPS_NOISE_TP", Real, 0.46, 0.0, 100.0, "s", false, "GPS position noise correlation time, 0 white (ours; PX4's simulated GPS: 0.46 s)";
    SimGpsNoiseTv => "SIM_GPS_NOISE_TV", Real, 0.2, 0.0, 100.0, "s", false, "GPS velocity noise correlation time, 0 white (ours; PX4's simulated GPS: 0.20 s)";
    // PX4 names that MAVSDK, QGroundControl and PX4's own test suite set or read, with PX4's
    // types and defaults (PX4 SITL's start-up values where they differ).
    ComRcLossT => "COM_RC_LOSS_T", Real, 0.5, 0.0, 35.0, "s", false, "Manual control loss timeout";
    ComRcInMode => "COM_RC_IN_MODE", Int, 1, 0, 8, "", false, "Manual control input source (PX4 SITL starts with 1)", long_description = "0 RC only, 1 MAVLink only, 2 RC or MAVLink with fallback, 3 RC or MAVLink (keep the first), 4 disabled; 5-8 priority variants.";
    NavRclAct => "NAV_RCL_ACT", Int, 2, 1, 7, "", false, "Failsafe action on manual control loss", long_description = "1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm, 7 Hold without a failsafe.";
    ComRclExcept => "COM_RCL_EXCEPT", Int, 0, 0, 31, "", false, "Modes in which manual control loss is ignored (bitmask)", long_description = "Bit 0 Mission, bit 1 Hold and the other auto modes, bit 2 Offboard, bit 3 external modes, bit 4 Altitude Cruise.";
    ComDlLossT => "COM_DL_LOSS_T", Int, 10, 5, 300, "s", false, "Data link loss timeout (no GCS heartbeat for this long)";
    NavDllAct => "NAV_DLL_ACT", Int, 0, 0, 6, "", false, "Failsafe action on data link loss", long_description = "0 Disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm.";
    ComDllExcept => "COM_DLL_EXCEPT", Int, 0, 0, 31, "", false, "Modes in which data link loss is ignored (bitmask, bits as COM_RCL_EXCEPT)";
    ComOblRcAct => "COM_OBL_RC_ACT", Int, 0, 0, 7, "", false, "Failsafe action on offboard loss with manual control", long_description = "0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm. 0-2 are manual modes: taken when manual control (MANUAL_CONTROL) is present, else the vehicle holds.";
    ComFailActT => "COM_FAIL_ACT_T", Real, 5.0, 0.0, 25.0, "s", false, "Delay in Hold before a failsafe action";
    ComPosFsEph => "COM_POS_FS_EPH", Real, 5.0, -1.0, 400.0, "m", false, "Horizontal position accuracy above which the position is invalid (-1: never)";
    ComVelFsEvh => "COM_VEL_FS_EVH", Real, 1.0, 0.0, 100.0, "m/s", false, "Horizontal velocity accuracy above which the velocity is invalid", stored_only = true;
    ComLowBatAct => "COM_LOW_BAT_ACT", Int, 3, 0, 3, "", false, "Battery failsafe action (PX4 SITL starts with 3)", long_description = "0 Warning, 2 Land, 3 Return at the critical level and land at the emergency level.";
    ComArmWoGps => "COM_ARM_WO_GPS", Int, 1, 0, 2, "", false, "Arming without a global position", long_description = "0 deny, 1 warn, 2 allow.", stored_only = true;
    BatLowThr => "BAT_LOW_THR", Real, 0.15, 0.12, 0.5, "norm", false, "Battery level that counts as low";
    BatCritThr => "BAT_CRIT_THR", Real, 0.07, 0.05, 0.25, "norm", false, "Battery level that counts as critical";
    BatEmergenThr => "BAT_EMERGEN_THR", Real, 0.05, 0.03, 0.1, "norm", false, "Battery level that counts as an emergency";
    RtlDescendAlt => "RTL_DESCEND_ALT", Real, 10.0, 2.0, 100.0, "m", false, "Return: altitude above home to descend to before landing (PX4 SITL starts with 10)";
    RtlLandDelay => "RTL_LAND_DELAY", Real, 0.0, -1.0, 300.0, "s", false, "Return: hover time at RTL_DESCEND_ALT before landing (-1: forever)";
    RtlMinDist => "RTL_MIN_DIST", Real, 10.0, 0.5, 100.0, "m", false, "Return: closer to home than this, return at the current altitude";
    RtlConeAng => "RTL_CONE_ANG", Int, 45, 0, 90, "deg", false, "Return: half angle of the return altitude cone (0: always RTL_RETURN_ALT)";
    RtlType => "RTL_TYPE", Int, 0, 0, 6, "", false, "Return: destination and path", long_description = "0 closest of home and rally points, 1 mission landing or rally point, 2 along the mission path, 3 closest safe point, 4 mission path to the closest of mission landing and home, 5 rally points only, 6 home if the battery allows, else the closest rally point.";
    RtlApprForce => "RTL_APPR_FORCE", Int, 0, 0, 1, "", false, "Return: land only at rally points with a defined approach";
    GfAction => "GF_ACTION", Int, 2, 0, 5, "", false, "Geofence breach action", long_description = "0 None, 1 Warning, 2 Hold, 3 Return, 4 Terminate, 5 Land.";
    GfSource => "GF_SOURCE", Int, 0, 0, 1, "", false, "Geofence position source: 0 estimate, 1 raw GPS", stored_only = true;
    GfMaxHorDist => "GF_MAX_HOR_DIST", Real, 0.0, 0.0, 10000.0, "m", false, "Geofence: largest horizontal distance from home (0: off)";
    GfMaxVerDist => "GF_MAX_VER_DIST", Real, 0.0, 0.0, 10000.0, "m", false, "Geofence: largest height above home (0: off)";
    GfPredict => "GF_PREDICT", Int, 1, 0, 1, "", false, "Geofence: predict a breach from the braking distance", stored_only = true;
    RtlTimeFactor => "RTL_TIME_FACTOR", Real, 1.1, 1.0, 2.0, "", false, "Return: safety factor on the flight time to a destination (RTL_TYPE 6: which destinations the battery reaches)";
    RtlTimeMargin => "RTL_TIME_MARGIN", Real, 100.0, 0.0, 3600.0, "s", false, "Return: flight time kept in reserve (RTL_TYPE 6)";
    Bat1Capacity => "BAT1_CAPACITY", Real, 5000.0, 100.0, 100000.0, "mAh", false, "Battery capacity (the simulated pack's)";
    Bat1NCells => "BAT1_N_CELLS", Int, 4, 1, 16, "", false, "Battery cells in series";
    Bat1VCharged => "BAT1_V_CHARGED", Real, 4.05, 3.0, 5.0, "V", false, "Cell voltage when full (open circuit); must be above BAT1_V_EMPTY";
    Bat1VEmpty => "BAT1_V_EMPTY", Real, 3.6, 2.5, 4.5, "V", false, "Cell voltage when empty (open circuit)";
    Bat1RInternal => "BAT1_R_INTERNAL", Real, 0.005, 0.0, 0.5, "Ohm", false, "Internal resistance of the pack (the voltage sags by I R under load)";
    SimBatMinPct => "SIM_BAT_MIN_PCT", Real, 50.0, 0.0, 100.0, "%", false, "Simulated battery stops draining at this charge (PX4 name; 0 lets the battery failsafes trigger)";
    SimBatDrainF => "SIM_BAT_DRAIN_F", Real, 1.0, 0.0, 1000.0, "", false, "Simulated battery drains this many times faster than its current (ours; for tests)";
    FlwTgtHt => "FLW_TGT_HT", Real, 8.0, 8.0, 100.0, "m", false, "Follow target: height above home (FLW_TGT_ALT_M 0, 1) or above the target (2); the throttle stick adjusts it in flight (up to 100 m)";
    FlwTgtDst => "FLW_TGT_DST", Real, 8.0, 1.0, 100.0, "m", false, "Follow target: horizontal distance to the target; the pitch stick adjusts it in flight (up to 100 m)";
    FlwTgtFa => "FLW_TGT_FA", Real, 180.0, -180.0, 180.0, "deg", false, "Follow target: where to follow from, clockwise from the target's course (0 in front, 90 right, 180 behind); the roll stick adjusts it in flight";
    FlwTgtRs => "FLW_TGT_RS", Real, 0.1, 0.0, 1.0, "", false, "Follow target: responsiveness of the target estimator (lower follows changes faster but passes more noise; taken as 0.1 below it, 1 never updates)";
    FlwTgtAltM => "FLW_TGT_ALT_M", Int, 0, 0, 2, "", false, "Follow target: altitude mode", long_description = "0 2D tracking at FLW_TGT_HT above home, 1 2D tracking at FLW_TGT_HT above the terrain (the same as 0 over this simulator's flat ground), 2 3D tracking at FLW_TGT_HT above the target's altitude.";
    FlwTgtMaxVel => "FLW_TGT_MAX_VEL", Real, 5.0, 0.0, 20.0, "m/s", false, "Follow target: largest tangential speed round the target when the follow angle changes";
    MpcXyP => "MPC_XY_P", Real, 0.95, 0.0, 2.0, "1/s", false, "Horizontal position proportional gain (this vehicle's position loop is CHADC's: CTL_*)", stored_only = true;
    MpcXyTrajP => "MPC_XY_TRAJ_P", Real, 0.5, 0.1, 1.0, "", false, "Share of MPC_ACC_HOR used for the speed limit at pass-through waypoint corners (read when a mission is loaded)";
    MpcXyErrMax => "MPC_XY_ERR_MAX", Real, 2.0, 0.1, 10.0, "m", false, "Tracking error above which the trajectory slows down", stored_only = true;
    MpcZVAutoUp => "MPC_Z_V_AUTO_UP", Real, 3.0, 0.5, 8.0, "m/s", false, "Climb speed in auto modes", stored_only = true;
    MpcZVAutoDn => "MPC_Z_V_AUTO_DN", Real, 1.5, 0.5, 4.0, "m/s", false, "Descent speed in auto modes", stored_only = true;
    MpcYawMode => "MPC_YAW_MODE", Int, 0, 0, 4, "", false, "Heading on mission legs (read when a mission is loaded)", long_description = "0 towards the waypoint, 1 towards home, 2 away from home, 3 along the trajectory, 4 towards the waypoint, yaw first.";
    MpcPosMode => "MPC_POS_MODE", Int, 4, 0, 4, "", false, "Position mode stick mapping: 0 direct velocity, 3 smoothed velocity, 4 acceleration based", stored_only = true;
    MpcVelManual => "MPC_VEL_MANUAL", Real, 10.0, 3.0, 20.0, "m/s", false, "Largest horizontal speed in Position mode";
    MpcAccHorMax => "MPC_ACC_HOR_MAX", Real, 5.0, 2.0, 15.0, "m/s^2", false, "Largest horizontal acceleration in Position mode";
    MpcJerkMax => "MPC_JERK_MAX", Real, 8.0, 0.5, 500.0, "m/s^3", false, "Largest jerk in Position mode";
    MpcHoldMaxXy => "MPC_HOLD_MAX_XY", Real, 0.8, 0.0, 3.0, "m/s", false, "Below this stick speed the position is held", stored_only = true;
    MpcManTiltMax => "MPC_MAN_TILT_MAX", Real, 35.0, 1.0, 70.0, "deg", false, "Tilt at full stick in Stabilized and Altitude";
    MpcManYMax => "MPC_MAN_Y_MAX", Real, 150.0, 0.0, 400.0, "deg/s", false, "Yaw rate at full stick";
    MpcManYTau => "MPC_MAN_Y_TAU", Real, 0.08, 0.0, 5.0, "s", false, "Yaw stick filter time constant", stored_only = true;
    MpcManthrMin => "MPC_MANTHR_MIN", Real, 0.08, 0.0, 1.0, "norm", false, "Smallest collective thrust in Stabilized";
    MpcThrHover => "MPC_THR_HOVER", Real, 0.5, 0.1, 0.8, "norm", false, "Hover thrust (stick centre in Stabilized)";
    MpcThrCurve => "MPC_THR_CURVE", Int, 0, 0, 1, "", false, "Stabilized throttle curve: 0 rescaled to hover thrust, 1 linear";
    MpcThrMin => "MPC_THR_MIN", Real, 0.12, 0.05, 1.0, "norm", false, "Smallest thrust in controlled flight", stored_only = true;
    MpcTiltmaxAir => "MPC_TILTMAX_AIR", Real, 45.0, 20.0, 89.0, "deg", false, "Largest tilt in position-controlled modes", stored_only = true;
    MpcHoldDz => "MPC_HOLD_DZ", Real, 0.1, 0.0, 1.0, "", false, "Stick deadzone in Position and Altitude (PX4 up to 1.14; inside it the position, altitude or heading is held)";
    MpcXyManExpo => "MPC_XY_MAN_EXPO", Real, 0.6, 0.0, 1.0, "", false, "Expo of the roll and pitch sticks in Position and Altitude (0 linear, 1 cubic)";
    MpcZManExpo => "MPC_Z_MAN_EXPO", Real, 0.6, 0.0, 1.0, "", false, "Expo of the throttle stick (climb rate) in Position and Altitude";
    MpcYawExpo => "MPC_YAW_EXPO", Real, 0.6, 0.0, 1.0, "", false, "Expo of the yaw stick in Position and Altitude";
    MpcThrMax => "MPC_THR_MAX", Real, 1.0, 0.0, 1.0, "norm", false, "Largest collective thrust (full throttle in Stabilized and Acro)";
    McYawrateMax => "MC_YAWRATE_MAX", Real, 60.0, 5.0, 1800.0, "deg/s", false, "Largest heading rate of the attitude-level modes (offboard attitude, Altitude, Stabilized): PX4's default is 200; the att-smc law tumbles above about 100 deg/s with 15 deg of roll (measured), so 60 here";
    McOrbitRadMax => "MC_ORBIT_RAD_MAX", Real, 1000.0, 1.0, 10000.0, "m", false, "Largest orbit radius (MAV_CMD_DO_ORBIT's radius is clamped to 1 m .. this)";
    McAcroExpo => "MC_ACRO_EXPO", Real, 0.69, 0.0, 1.0, "", false, "Acro: expo of the roll and pitch sticks";
    McAcroExpoY => "MC_ACRO_EXPO_Y", Real, 0.69, 0.0, 1.0, "", false, "Acro: expo of the yaw stick";
    ManDeadzone => "MAN_DEADZONE", Real, 0.1, 0.0, 1.0, "", false, "Stick deadzone in Altitude and Position (PX4 1.15 and later; this vehicle acts on MPC_HOLD_DZ)", stored_only = true;
    ManArmGesture => "MAN_ARM_GESTURE", Int, 1, 0, 1, "", false, "Arm and disarm with a stick gesture", stored_only = true;
    ManKillGestT => "MAN_KILL_GEST_T", Real, -1.0, -1.0, 15.0, "s", false, "Kill gesture hold time (-1: off)", stored_only = true;
    McManTiltTau => "MC_MAN_TILT_TAU", Real, 0.0, 0.0, 2.0, "s", false, "Tilt setpoint filter in manual modes", stored_only = true;
    McAirmode => "MC_AIRMODE", Int, 0, 0, 2, "", false, "Airmode: 0 off, 1 roll and pitch, 2 roll, pitch and yaw", stored_only = true;
    McAcroRMax => "MC_ACRO_R_MAX", Real, 100.0, 0.0, 1800.0, "deg/s", false, "Acro: largest roll rate";
    McAcroPMax => "MC_ACRO_P_MAX", Real, 100.0, 0.0, 1800.0, "deg/s", false, "Acro: largest pitch rate";
    McAcroYMax => "MC_ACRO_Y_MAX", Real, 100.0, 0.0, 1800.0, "deg/s", false, "Acro: largest yaw rate";
    NavAccRad => "NAV_ACC_RAD", Real, 2.0, 0.05, 200.0, "m", false, "Default waypoint acceptance radius (PX4 SITL starts with 2; read when a mission is loaded)";
    NavMcAltRad => "NAV_MC_ALT_RAD", Real, 0.8, 0.05, 200.0, "m", false, "Vertical waypoint acceptance radius (read when a mission is loaded)";
    MisYawErr => "MIS_YAW_ERR", Real, 12.0, 0.0, 90.0, "deg", false, "Heading error accepted at a waypoint", stored_only = true;
    MisDist1wp => "MIS_DIST_1WP", Real, 900.0, -1.0, 10000.0, "m", false, "Largest distance from home to the first waypoint (-1: no limit)", stored_only = true;
    Ekf2HgtRef => "EKF2_HGT_REF", Int, 1, 0, 3, "", false, "Estimator height reference: 0 barometer, 1 GNSS (2 range sensor, 3 vision: not simulated, the barometer)", long_description = "The other of barometer and GNSS takes over when the reference fails (docs/nav.md).";
    Ekf2GpsDelay => "EKF2_GPS_DELAY", Real, 110.0, 0.0, 300.0, "ms", false, "GPS measurement delay the estimator compensates", stored_only = true;
    Ekf2NoaidTout => "EKF2_NOAID_TOUT", Int, 5_000_000, 500_000, 10_000_000, "us", false, "Estimator: dead reckoning without aiding this long, then the position is invalid";
    ComPosFsDelay => "COM_POS_FS_DELAY", Int, 1, 1, 100, "s", false, "Position loss failsafe: the position invalid this long before the mode falls back (Land, Descend)";
    SimNavSrc => "SIM_NAV_SRC", Int, 1, 0, 1, "", false, "What the flight code flies on: 0 the true state, 1 the estimator (ours; docs/nav.md; headless scenario runs take [nav] source, truth by default)";
    SensBarAutocal => "SENS_BAR_AUTOCAL", Int, 1, 0, 1, "", false, "Calibrate the barometer offset to GNSS altitude", stored_only = true;
    SensEnGpssim => "SENS_EN_GPSSIM", Int, 1, 0, 1, "", false, "Simulated GPS on", reboot_required = true, stored_only = true;
    SensEnBarosim => "SENS_EN_BAROSIM", Int, 1, 0, 1, "", false, "Simulated barometer on", reboot_required = true, stored_only = true;
    SensEnMagsim => "SENS_EN_MAGSIM", Int, 1, 0, 1, "", false, "Simulated magnetometer on", reboot_required = true, stored_only = true;
    PwmMainFunc1 => "PWM_MAIN_FUNC1", Int, 101, 0, 2000, "", false, "Output 1 function (0 disabled, 1 constant min, 2 constant max, 101..104 motor 1..4, 301..306 actuator set 1..6; others read 900 us)";
    PwmMainFunc2 => "PWM_MAIN_FUNC2", Int, 102, 0, 2000, "", false, "Output 2 function";
    PwmMainFunc3 => "PWM_MAIN_FUNC3", Int, 103, 0, 2000, "", false, "Output 3 function";
    PwmMainFunc4 => "PWM_MAIN_FUNC4", Int, 104, 0, 2000, "", false, "Output 4 function";
    PwmMainFunc5 => "PWM_MAIN_FUNC5", Int, 0, 0, 2000, "", false, "Output 5 function (0: disabled)";
    PwmMainFunc6 => "PWM_MAIN_FUNC6", Int, 0, 0, 2000, "", false, "Output 6 function";
    PwmMainFunc7 => "PWM_MAIN_FUNC7", Int, 0, 0, 2000, "", false, "Output 7 function";
    PwmMainFunc8 => "PWM_MAIN_FUNC8", Int, 0, 0, 2000, "", false, "Output 8 function";
    CaFailureMode => "CA_FAILURE_MODE", Int, 0, 0, 1, "", false, "Control allocation on a motor failure: 0 ignore, 1 remove the failed motor", stored_only = true;
    SihTMax => "SIH_T_MAX", Real, 5.0, 0.0, 100.0, "N", false, "PX4 SIH's thrust per rotor (this plant's rotors are in the scenario)", stored_only = true;
}

impl Param {
    /// The wire index.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The row.
    pub fn def(self) -> &'static ParamDef {
        &PARAM_DEFS[self.index()]
    }

    /// From a wire index.
    pub fn from_index(index: usize) -> Option<Param> {
        Param::ALL.get(index).copied()
    }

    /// From a wire name (exact, case-sensitive as PX4).
    pub fn from_name(name: &str) -> Option<Param> {
        PARAM_DEFS
            .iter()
            .position(|d| d.name == name)
            .and_then(Param::from_index)
    }

    /// `SIM_MOTn_EFF` for rotor `n` in 1..=4.
    pub fn motor_eff(rotor: usize) -> Option<Param> {
        match rotor {
            1 => Some(Param::SimMot1Eff),
            2 => Some(Param::SimMot2Eff),
            3 => Some(Param::SimMot3Eff),
            4 => Some(Param::SimMot4Eff),
            _ => None,
        }
    }
}

/// The live values; one slot per row, allocated once. Every change made with [`ParamTable::set`]
/// bumps a generation counter and stamps the row with it, so the links can broadcast what changed
/// since they last looked (PX4 sends changed parameters on every link shortly after a change).
#[derive(Debug, Clone)]
pub struct ParamTable {
    values: Vec<ParamValue>,
    changed_gen: Vec<u64>,
    generation: u64,
}

impl Default for ParamTable {
    fn default() -> Self {
        Self::new()
    }
}

impl ParamTable {
    /// Every parameter at its default.
    pub fn new() -> Self {
        let values = PARAM_DEFS
            .iter()
            .map(|d| to_kind(d.kind, d.default))
            .collect();
        ParamTable {
            values,
            changed_gen: vec![0; PARAM_DEFS.len()],
            generation: 0,
        }
    }

    /// The change counter: it grows by one with every value [`ParamTable::set`] changes.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The parameters changed after generation `since`, in index order.
    pub fn changed_since(&self, since: u64) -> impl Iterator<Item = Param> + '_ {
        self.changed_gen
            .iter()
            .zip(Param::ALL)
            .filter(move |(g, _)| **g > since)
            .map(|(_, p)| *p)
    }

    /// Number of parameters (constant).
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Never true (the table has rows); for clippy's `len_without_is_empty`.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The value of `p`.
    pub fn get(&self, p: Param) -> ParamValue {
        self.values[p.index()]
    }

    /// As f64.
    pub fn f(&self, p: Param) -> f64 {
        self.get(p).as_f64()
    }

    /// As i32 (a REAL32 is truncated).
    pub fn i(&self, p: Param) -> i32 {
        match self.get(p) {
            ParamValue::Int(v) => v,
            ParamValue::Real(v) => v as i32,
        }
    }

    /// Check `value` against the row of `p`, converted to its kind, without writing.
    pub fn validate(&self, p: Param, value: f64) -> Result<ParamValue, ParamError> {
        let d = p.def();
        let integral_ok = d.kind == ParamKind::Real || value.fract() == 0.0;
        if !value.is_finite() || value < d.min || value > d.max || !integral_ok {
            return Err(ParamError::OutOfRange {
                name: d.name,
                value,
                min: d.min,
                max: d.max,
            });
        }
        Ok(to_kind(d.kind, value))
    }

    /// Write `value` (checked against the row, converted to its kind; a value equal to the
    /// current one is accepted even for read-only rows, any other is refused as read-only before
    /// its range is looked at). Returns the new value.
    pub fn set(&mut self, p: Param, value: f64) -> Result<ParamValue, ParamError> {
        let d = p.def();
        if d.read_only {
            return match self.validate(p, value) {
                Ok(v) if v == self.get(p) => Ok(v),
                _ => Err(ParamError::ReadOnly(d.name)),
            };
        }
        let v = self.validate(p, value)?;
        if v != self.get(p) {
            self.generation += 1;
            self.changed_gen[p.index()] = self.generation;
        }
        self.values[p.index()] = v;
        Ok(v)
    }

    /// Write without the read-only check (start-up configuration: `--instance`).
    pub fn set_initial(&mut self, p: Param, value: f64) -> Result<ParamValue, ParamError> {
        let v = self.validate(p, value)?;
        self.values[p.index()] = v;
        Ok(v)
    }
}

/// The parameter table as Markdown (for the README): index order.
pub fn markdown_table() -> String {
    let mut s = String::from(
        "| Name | Type | Default | Range | Unit | Meaning |\n|---|---|---|---|---|---|\n",
    );
    for d in PARAM_DEFS {
        let ty = match d.kind {
            ParamKind::Int => "INT32",
            ParamKind::Real => "REAL32",
        };
        let range = if d.kind == ParamKind::Int && d.min <= f64::from(i32::MIN) {
            String::from("any")
        } else {
            format!("{} .. {}", d.min, d.max)
        };
        let mut notes = String::new();
        for (on, note) in [
            (d.read_only, " (read-only)"),
            (d.reboot_required, " (reboot required)"),
            (d.stored_only, " (stored only)"),
        ] {
            if on {
                notes.push_str(note);
            }
        }
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {}{} |\n",
            d.name, ty, d.default, range, d.unit, d.description, notes
        ));
    }
    s
}

fn to_kind(kind: ParamKind, v: f64) -> ParamValue {
    match kind {
        ParamKind::Int => ParamValue::Int(v as i32),
        ParamKind::Real => ParamValue::Real(v as f32),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_and_handles_agree_and_names_fit_the_wire() {
        assert_eq!(Param::ALL.len(), PARAM_DEFS.len());
        for (i, p) in Param::ALL.iter().enumerate() {
            assert_eq!(p.index(), i);
            assert!(p.def().name.len() <= 16, "{}", p.def().name);
            assert_eq!(Param::from_name(p.def().name), Some(*p));
        }
        let mut names: Vec<_> = PARAM_DEFS.iter().map(|d| d.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), PARAM_DEFS.len(), "duplicate names");
    }

    #[test]
    fn the_issue_fixes_these_names_and_types() {
        let expect = [
            ("SIM_WIND_N", ParamKind::Real),
            ("SIM_WIND_E", ParamKind::Real),
            ("SIM_WIND_D", ParamKind::Real),
            ("SIM_WIND_RAMP", ParamKind::Real),
            ("SIM_TURB_EN", ParamKind::Int),
            ("SIM_TURB_W20", ParamKind::Real),
            ("SIM_TURB_SEED", ParamKind::Int),
            ("SIM_DRAG_EN", ParamKind::Int),
            ("SIM_MOT1_EFF", ParamKind::Real),
            ("SIM_MOT2_EFF", ParamKind::Real),
            ("SIM_MOT3_EFF", ParamKind::Real),
            ("SIM_MOT4_EFF", ParamKind::Real),
            ("CTL_TYPE", ParamKind::Int),
            ("SYS_FAILURE_EN", ParamKind::Int),
            ("MIS_TAKEOFF_ALT", ParamKind::Real),
            ("RTL_RETURN_ALT", ParamKind::Real),
            ("COM_OF_LOSS_T", ParamKind::Real),
            ("MAV_SYS_ID", ParamKind::Int),
        ];
        for (name, kind) in expect {
            let p = Param::from_name(name).unwrap_or_else(|| panic!("missing {name}"));
            assert_eq!(p.def().kind, kind, "{name}");
        }
        let t = ParamTable::new();
        assert_eq!(t.get(Param::SysFailureEn), ParamValue::Int(1));
        assert_eq!(t.get(Param::CtlType), ParamValue::Int(0));
        assert_eq!(t.get(Param::SimMot1Eff), ParamValue::Real(1.0));
    }

    #[test]
    fn invalid_writes_are_refused_and_leave_the_old_value() {
        let mut t = ParamTable::new();
        // One past the last law in the list of laws.
        assert!(
            t.set(Param::CtlType, f64::from(ControllerKind::CTL_TYPE_MAX + 1))
                .is_err()
        );
        assert!(t.set(Param::CtlType, 1.5).is_err());
        assert!(t.set(Param::SimMot1Eff, f64::NAN).is_err());
        assert!(t.set(Param::SimMot1Eff, 1.01).is_err());
        assert_eq!(t.get(Param::CtlType), ParamValue::Int(0));
        assert_eq!(t.set(Param::CtlType, 2.0), Ok(ParamValue::Int(2)));
        assert_eq!(t.set(Param::SimMot1Eff, 0.95), Ok(ParamValue::Real(0.95)));
        assert_eq!(
            t.set(Param::MavSysId, 7.0),
            Err(ParamError::ReadOnly("MAV_SYS_ID"))
        );
        assert!(t.set(Param::MavSysId, 1.0).is_ok());
        assert!(t.set_initial(Param::MavSysId, 3.0).is_ok());
        assert_eq!(t.i(Param::MavSysId), 3);
    }
}
