//! Output functions (PX4's `PWM_MAIN_FUNCn`) and the actuator set that MAV_CMD_DO_SET_ACTUATOR
//! (187) drives, as a command or as a mission item.
//!
//! PX4 routes each PWM output to a *function*: 101..112 are motors 1..12, 301..306 are
//! "Peripheral via Actuator Set 1..6". DO_SET_ACTUATOR carries actuator set values in -1..1:
//! params 1..6 are actuators 1..6 (NaN leaves one unchanged), param 7 the set index (only set 0
//! exists, as on PX4). In COMMAND_INT and in a mission item params 5 and 6 travel in the int32
//! x / y fields scaled by 1e7 (`round(v * 1e7)`), and INT32_MAX there means "unchanged". An output
//! routed to an actuator reads `1000 + (v + 1) / 2 * 1000` us while armed; before the actuator
//! is first set, and whenever the vehicle is disarmed, it reads the disarmed value, 900 us (PX4
//! with COM_PREARM_MODE 0: outputs stay at their disarmed values until armed).
//!
//! Pure: no time, no wire. Values are kept as integers in 1e-7 units, exactly what COMMAND_INT
//! carries, so a command compares exactly and travels in the mission's event queue.

/// PWM outputs reported (SERVO_OUTPUT_RAW servo1..8, ACTUATOR_OUTPUT_STATUS `active`), one per
/// `PWM_MAIN_FUNCn` parameter.
pub const OUTPUTS: usize = 8;
/// The parameters PWM_MAIN_FUNC1..8, output by output.
pub const OUTPUT_FUNCTION_PARAMS: [super::params::Param; OUTPUTS] = {
    use super::params::Param as P;
    [
        P::PwmMainFunc1,
        P::PwmMainFunc2,
        P::PwmMainFunc3,
        P::PwmMainFunc4,
        P::PwmMainFunc5,
        P::PwmMainFunc6,
        P::PwmMainFunc7,
        P::PwmMainFunc8,
    ]
};
/// PX4 SITL's PWM_MAIN_FUNC1..8: motors 1..4 on outputs 1..4, the rest disabled.
pub const SITL_FUNCTIONS: [i32; OUTPUTS] = [101, 102, 103, 104, 0, 0, 0, 0];
/// Actuators in one DO_SET_ACTUATOR set.
pub const SET_SIZE: usize = 6;
/// Scale of an actuator value in COMMAND_INT / MISSION_ITEM_INT x and y.
pub const INT_SCALE: f64 = 1e7;
/// "Not given" in an int32 x / y field.
pub const INT_UNSET: i32 = i32::MAX;

/// Output function "Disabled": the output reads 0.
pub const FUNCTION_DISABLED: i32 = 0;
/// Output function "Constant Min".
pub const FUNCTION_CONSTANT_MIN: i32 = 1;
/// Output function "Constant Max".
pub const FUNCTION_CONSTANT_MAX: i32 = 2;
/// Output function "Motor 1" (101..112 = motors 1..12).
pub const FUNCTION_MOTOR1: i32 = 101;
/// Output function "Peripheral via Actuator Set 1" (301..306 = actuators 1..6).
pub const FUNCTION_ACTUATOR_SET1: i32 = 301;

/// PWM of a disarmed output (us).
pub const PWM_DISARMED_US: f64 = 900.0;
/// PWM at -1 (us).
pub const PWM_MIN_US: f64 = 1000.0;
/// PWM at +1 (us).
pub const PWM_MAX_US: f64 = 2000.0;

/// One DO_SET_ACTUATOR: the values it sets (1e-7 units, clamped to -1..1; `None` = leave
/// unchanged) and the set index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SetActuator {
    /// Actuators 1..6 of the set, in 1e-7 units.
    pub values_e7: [Option<i32>; SET_SIZE],
    /// Param 7, the actuator set (only 0 is driven).
    pub index: i32,
}

/// A float value in -1..1 as 1e-7 units; NaN (or infinite) = not given.
fn from_float(v: f32) -> Option<i32> {
    v.is_finite()
        .then(|| (f64::from(v).clamp(-1.0, 1.0) * INT_SCALE).round() as i32)
}

/// An int32 x / y (value * 1e7); INT32_MAX = not given.
fn from_int(v: i32) -> Option<i32> {
    (v != INT_UNSET).then(|| v.clamp(-(INT_SCALE as i32), INT_SCALE as i32))
}

/// Param 7 as a set index: rounded, NaN = 0.
fn index_of(p7: f32) -> i32 {
    if p7.is_finite() {
        f64::from(p7).round().clamp(-1e6, 1e6) as i32
    } else {
        0
    }
}

impl SetActuator {
    /// From COMMAND_LONG: params 1..6 are the values, param 7 the index.
    pub fn from_long(p: [f32; 7]) -> Self {
        let mut values_e7 = [None; SET_SIZE];
        for (v, x) in values_e7.iter_mut().zip(p) {
            *v = from_float(x);
        }
        SetActuator {
            values_e7,
            index: index_of(p[6]),
        }
    }

    /// From COMMAND_INT or a MISSION_ITEM_INT: params 1..4 as floats, actuators 5 and 6 in x / y
    /// scaled by 1e7, z the index.
    pub fn from_int(p: [f32; 4], x: i32, y: i32, z: f32) -> Self {
        let mut values_e7 = [None; SET_SIZE];
        for (v, a) in values_e7.iter_mut().zip(p) {
            *v = from_float(a);
        }
        values_e7[4] = from_int(x);
        values_e7[5] = from_int(y);
        SetActuator {
            values_e7,
            index: index_of(z),
        }
    }

    /// Why this command cannot be applied, if it cannot.
    pub fn refusal(&self) -> Option<&'static str> {
        (self.index != 0).then_some("DO_SET_ACTUATOR denied: only actuator set index 0 exists")
    }
}

/// The actuator set's values (-1..1), `None` until first set.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorSet {
    values: [Option<f64>; SET_SIZE],
}

impl ActuatorSet {
    /// Apply a command: the values it gives replace the stored ones, the others stay. Returns
    /// the refusal (and changes nothing) for a set other than 0.
    pub fn apply(&mut self, cmd: &SetActuator) -> Result<(), &'static str> {
        if let Some(why) = cmd.refusal() {
            return Err(why);
        }
        for (v, c) in self.values.iter_mut().zip(cmd.values_e7) {
            if let Some(e7) = c {
                *v = Some(f64::from(e7) / INT_SCALE);
            }
        }
        Ok(())
    }

    /// Actuator `i` (0-based) of the set, if ever set.
    pub fn value(&self, i: usize) -> Option<f64> {
        self.values.get(i).copied().flatten()
    }
}

/// PWM of an actuator value in -1..1 (us).
pub fn pwm_of(value: f64) -> f64 {
    PWM_MIN_US + (value.clamp(-1.0, 1.0) + 1.0) / 2.0 * (PWM_MAX_US - PWM_MIN_US)
}

/// The PWM (us) of an output with `function`, given the motors' PWM (motors 1..4, already
/// disarmed-aware), whether the vehicle is armed and the actuator set. Functions this vehicle
/// has nothing behind (motors 5..12, servos, landing gear, ...) read the disarmed value.
pub fn output_us(function: i32, motors_us: &[f64; 4], armed: bool, set: &ActuatorSet) -> f64 {
    let motor = function - FUNCTION_MOTOR1;
    let actuator = function - FUNCTION_ACTUATOR_SET1;
    match function {
        FUNCTION_DISABLED => 0.0,
        FUNCTION_CONSTANT_MIN if armed => PWM_MIN_US,
        FUNCTION_CONSTANT_MAX if armed => PWM_MAX_US,
        _ if (0..4).contains(&motor) => motors_us[motor as usize],
        _ if armed && (0..SET_SIZE as i32).contains(&actuator) => {
            set.value(actuator as usize).map_or(PWM_DISARMED_US, pwm_of)
        }
        _ => PWM_DISARMED_US,
    }
}

/// All [`OUTPUTS`] outputs for the functions `functions` (PWM_MAIN_FUNC1..8).
pub fn outputs_us(
    functions: &[i32; OUTPUTS],
    motors_us: &[f64; 4],
    armed: bool,
    set: &ActuatorSet,
) -> [f64; OUTPUTS] {
    functions.map(|f| output_us(f, motors_us, armed, set))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SITL: [i32; OUTPUTS] = SITL_FUNCTIONS;
    const MOTORS: [f64; 4] = [1500.0, 1510.0, 1520.0, 1530.0];

    #[test]
    fn the_parameter_defaults_are_px4_sitls() {
        let t = super::super::params::ParamTable::new();
        assert_eq!(OUTPUT_FUNCTION_PARAMS.map(|p| t.i(p)), SITL_FUNCTIONS);
    }

    #[test]
    fn sitl_defaults_show_the_motors_and_disabled_outputs() {
        let out = outputs_us(&SITL, &MOTORS, true, &ActuatorSet::default());
        assert_eq!(out, [1500.0, 1510.0, 1520.0, 1530.0, 0.0, 0.0, 0.0, 0.0]);
    }

    #[test]
    fn command_int_scales_x_and_leaves_an_unset_y_alone() {
        let mut set = ActuatorSet::default();
        // Actuator 6 set first, then a COMMAND_INT that only sets actuator 5.
        set.apply(&SetActuator::from_long([
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            f32::NAN,
            -0.5,
            0.0,
        ]))
        .expect("set 0");
        let c = SetActuator::from_int([f32::NAN; 4], 5_000_000, INT_UNSET, 0.0);
        assert_eq!(c.values_e7, [None, None, None, None, Some(5_000_000), None]);
        set.apply(&c).expect("set 0");
        assert_eq!(set.value(4), Some(0.5));
        assert_eq!(set.value(5), Some(-0.5));
        assert_eq!(set.value(0), None);
        let mut f = SITL;
        f[4] = 305;
        f[5] = 306;
        f[6] = 301;
        let out = outputs_us(&f, &MOTORS, true, &set);
        assert_eq!(out[4], 1750.0);
        assert_eq!(out[5], 1250.0);
        // Actuator 1 never set: the disarmed value.
        assert_eq!(out[6], PWM_DISARMED_US);
    }

    #[test]
    fn values_are_clamped_and_disarmed_outputs_read_900() {
        let mut set = ActuatorSet::default();
        set.apply(&SetActuator::from_long([
            3.0, -7.0, 0.0, 1.0, 0.25, 0.0, 0.0,
        ]))
        .expect("set 0");
        assert_eq!(set.value(0), Some(1.0));
        assert_eq!(set.value(1), Some(-1.0));
        let f = [301, 302, 303, 304, 305, 1, 2, 0];
        let armed = outputs_us(&f, &MOTORS, true, &set);
        assert_eq!(
            armed,
            [2000.0, 1000.0, 1500.0, 2000.0, 1625.0, 1000.0, 2000.0, 0.0]
        );
        let disarmed = outputs_us(&f, &[900.0; 4], false, &set);
        assert_eq!(
            disarmed,
            [900.0, 900.0, 900.0, 900.0, 900.0, 900.0, 900.0, 0.0]
        );
        // x beyond 1e7 (an unscaled client) is clamped, not wrapped.
        let c = SetActuator::from_int([f32::NAN; 4], 2_000_000_000, -2_000_000_000, 0.0);
        assert_eq!(c.values_e7[4], Some(10_000_000));
        assert_eq!(c.values_e7[5], Some(-10_000_000));
    }

    #[test]
    fn a_set_other_than_zero_is_refused_and_changes_nothing() {
        let mut set = ActuatorSet::default();
        let c = SetActuator::from_long([0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 1.0]);
        assert!(set.apply(&c).unwrap_err().contains("index 0"));
        assert_eq!(set, ActuatorSet::default());
        // NaN index = set 0.
        let c = SetActuator::from_long([0.5, f32::NAN, 0.0, 0.0, 0.0, 0.0, f32::NAN]);
        assert!(set.apply(&c).is_ok());
        assert_eq!(set.value(0), Some(0.5));
        assert_eq!(set.value(1), None);
    }

    #[test]
    fn motors_can_be_moved_to_other_outputs() {
        let f = [0, 0, 0, 0, 101, 102, 103, 104];
        let out = outputs_us(&f, &MOTORS, true, &ActuatorSet::default());
        assert_eq!(&out[4..], &MOTORS);
        assert_eq!(&out[..4], &[0.0; 4]);
        // Motor 5 does not exist on a quad: disarmed value.
        assert_eq!(
            output_us(105, &MOTORS, true, &ActuatorSet::default()),
            900.0
        );
    }
}
