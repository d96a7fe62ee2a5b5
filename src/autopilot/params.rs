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
    /// One-line description, for the README table.
    pub description: &'static str,
}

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
    #[error("{0} is read-only (set it on the command line)")]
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

macro_rules! param_table {
    ($( $variant:ident => $name:literal, $kind:ident, $default:expr, $min:expr, $max:expr, $unit:literal, $ro:literal, $desc:expr; )*) => {
        /// Typed handle of every parameter; the discriminant is the wire `param_index`.
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        #[repr(usize)]
        pub enum Param { $( #[doc = $desc] $variant ),* }

        /// Every parameter row, in `param_index` order.
        pub const PARAM_DEFS: &[ParamDef] = &[
            $( ParamDef { name: $name, kind: ParamKind::$kind, default: $default as f64, min: $min as f64, max: $max as f64, unit: $unit, read_only: $ro, description: $desc } ),*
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
    SimGpsNoiseH => "SIM_GPS_NOISE_H", Real, 0.5, 0.0, 100.0, "m", false, "GPS horizontal position white noise, 1 sigma per axis (ours)";
    SimGpsNoiseV => "SIM_GPS_NOISE_V", Real, 0.8, 0.0, 100.0, "m", false, "GPS vertical position white noise, 1 sigma (ours)";
    SimGpsNoiseS => "SIM_GPS_NOISE_S", Real, 0.05, 0.0, 10.0, "m/s", false, "GPS velocity white noise, 1 sigma per axis (ours)";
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

/// The live values; one slot per row, allocated once.
#[derive(Debug, Clone)]
pub struct ParamTable {
    values: Vec<ParamValue>,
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
        ParamTable { values }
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
    /// current one is accepted even for read-only rows). Returns the new value.
    pub fn set(&mut self, p: Param, value: f64) -> Result<ParamValue, ParamError> {
        let v = self.validate(p, value)?;
        if p.def().read_only && v != self.get(p) {
            return Err(ParamError::ReadOnly(p.def().name));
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
        let ro = if d.read_only { " (read-only)" } else { "" };
        s.push_str(&format!(
            "| `{}` | {} | {} | {} | {} | {}{} |\n",
            d.name, ty, d.default, range, d.unit, d.description, ro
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
