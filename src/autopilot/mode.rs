//! PX4 flight modes and their `custom_mode` encoding (docs/mavlink.md 3).
//!
//! Owns the mapping between our [`FlightMode`] and PX4's `(main_mode, sub_mode)` pair packed as
//! `custom_mode = main << 16 | sub << 24`. Never touches the wire or the vehicle state.

/// PX4 main mode MANUAL.
pub const PX4_MAIN_MANUAL: u8 = 1;
/// PX4 main mode ALTCTL.
pub const PX4_MAIN_ALTCTL: u8 = 2;
/// PX4 main modes used here (`px4_custom_mode.h`).
pub const PX4_MAIN_POSCTL: u8 = 3;
/// PX4 main mode ACRO.
pub const PX4_MAIN_ACRO: u8 = 5;
/// PX4 main mode STABILIZED.
pub const PX4_MAIN_STABILIZED: u8 = 7;
/// PX4 main mode AUTO.
pub const PX4_MAIN_AUTO: u8 = 4;
/// PX4 main mode OFFBOARD.
pub const PX4_MAIN_OFFBOARD: u8 = 6;
/// POSCTL sub-mode ORBIT.
pub const PX4_POSCTL_ORBIT: u8 = 1;
/// AUTO sub-modes.
pub const PX4_AUTO_TAKEOFF: u8 = 2;
/// AUTO.LOITER (Hold).
pub const PX4_AUTO_LOITER: u8 = 3;
/// AUTO.MISSION.
pub const PX4_AUTO_MISSION: u8 = 4;
/// AUTO.RTL.
pub const PX4_AUTO_RTL: u8 = 5;
/// AUTO.LAND.
pub const PX4_AUTO_LAND: u8 = 6;
/// AUTO.FOLLOW_TARGET.
pub const PX4_AUTO_FOLLOW_TARGET: u8 = 8;

/// A flight mode with PX4 semantics. The stick modes (Position, Altitude, Stabilized, Manual,
/// Acro) need manual control (MANUAL_CONTROL: `super::manual`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FlightMode {
    /// POSCTL: sticks command horizontal velocity, climb rate and yaw rate; centred, it holds.
    Position,
    /// ALTCTL: sticks command tilt, climb rate and yaw rate; centred throttle holds the altitude.
    Altitude,
    /// STABILIZED: sticks command tilt and yaw rate, the throttle the thrust.
    Stabilized,
    /// MANUAL: on a multicopter PX4 flies it as Stabilized.
    Manual,
    /// ACRO: sticks command body rates, the throttle the thrust.
    Acro,
    /// AUTO.LOITER: hold position.
    Hold,
    /// AUTO.TAKEOFF: climb to the takeoff altitude, then Hold.
    Takeoff,
    /// AUTO.LAND: descend, detect the ground, disarm.
    Land,
    /// AUTO.RTL: climb to RTL_RETURN_ALT, fly home, land.
    Return,
    /// AUTO.MISSION (executed by the mission engine).
    Mission,
    /// OFFBOARD: follow SET_POSITION_TARGET_* setpoints.
    Offboard,
    /// AUTO.FOLLOW_TARGET: follow the FOLLOW_TARGET reports (`super::follow`).
    FollowTarget,
    /// POSCTL.ORBIT: circle a point (MAV_CMD_DO_ORBIT, `super::orbit`).
    Orbit,
}

impl FlightMode {
    /// PX4 `(main, sub)`.
    pub fn px4_modes(self) -> (u8, u8) {
        match self {
            FlightMode::Position => (PX4_MAIN_POSCTL, 0),
            FlightMode::Altitude => (PX4_MAIN_ALTCTL, 0),
            FlightMode::Stabilized => (PX4_MAIN_STABILIZED, 0),
            FlightMode::Manual => (PX4_MAIN_MANUAL, 0),
            FlightMode::Acro => (PX4_MAIN_ACRO, 0),
            FlightMode::Hold => (PX4_MAIN_AUTO, PX4_AUTO_LOITER),
            FlightMode::Takeoff => (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF),
            FlightMode::Land => (PX4_MAIN_AUTO, PX4_AUTO_LAND),
            FlightMode::Return => (PX4_MAIN_AUTO, PX4_AUTO_RTL),
            FlightMode::Mission => (PX4_MAIN_AUTO, PX4_AUTO_MISSION),
            FlightMode::Offboard => (PX4_MAIN_OFFBOARD, 0),
            FlightMode::FollowTarget => (PX4_MAIN_AUTO, PX4_AUTO_FOLLOW_TARGET),
            FlightMode::Orbit => (PX4_MAIN_POSCTL, PX4_POSCTL_ORBIT),
        }
    }

    /// The HEARTBEAT `custom_mode`: `main << 16 | sub << 24`, low 16 bits zero.
    pub fn custom_mode(self) -> u32 {
        let (main, sub) = self.px4_modes();
        (u32::from(main) << 16) | (u32::from(sub) << 24)
    }

    /// From PX4 `(main, sub)`; `None` for modes this vehicle does not have (manual modes, ...).
    /// POSCTL sub-modes other than 0 and 1 (orbit) are refused.
    pub fn from_px4(main: u8, sub: u8) -> Option<Self> {
        match (main, sub) {
            (PX4_MAIN_POSCTL, 0) => Some(FlightMode::Position),
            (PX4_MAIN_ALTCTL, 0) => Some(FlightMode::Altitude),
            (PX4_MAIN_STABILIZED, 0) => Some(FlightMode::Stabilized),
            (PX4_MAIN_MANUAL, 0) => Some(FlightMode::Manual),
            (PX4_MAIN_ACRO, 0) => Some(FlightMode::Acro),
            (PX4_MAIN_AUTO, PX4_AUTO_LOITER) => Some(FlightMode::Hold),
            (PX4_MAIN_AUTO, PX4_AUTO_TAKEOFF) => Some(FlightMode::Takeoff),
            (PX4_MAIN_AUTO, PX4_AUTO_LAND) => Some(FlightMode::Land),
            (PX4_MAIN_AUTO, PX4_AUTO_RTL) => Some(FlightMode::Return),
            (PX4_MAIN_AUTO, PX4_AUTO_MISSION) => Some(FlightMode::Mission),
            (PX4_MAIN_OFFBOARD, _) => Some(FlightMode::Offboard),
            (PX4_MAIN_AUTO, PX4_AUTO_FOLLOW_TARGET) => Some(FlightMode::FollowTarget),
            (PX4_MAIN_POSCTL, PX4_POSCTL_ORBIT) => Some(FlightMode::Orbit),
            _ => None,
        }
    }

    /// Why PX4 mode `(main, sub)` is refused here (when [`FlightMode::from_px4`] is `None`):
    /// some PX4 modes are not implemented, and anything else is not a PX4 mode at all
    /// (`px4_custom_mode.h`).
    pub fn refusal(main: u8, sub: u8) -> &'static str {
        match (main, sub) {
            // RATTITUDE (older PX4).
            (8, _) => "Mode denied: this PX4 mode is not implemented here",
            // POSCTL.SLOW; AUTO.READY, PRECLAND, VTOL_TAKEOFF; TERMINATION.
            (PX4_MAIN_POSCTL, 2) | (PX4_MAIN_AUTO, 1 | 9 | 10) | (10, _) => {
                "Mode denied: this PX4 mode is not implemented here"
            }
            _ => "Mode denied: not a PX4 mode (custom_mode main << 16 | sub << 24)",
        }
    }

    /// From a full 32-bit `custom_mode` as QGC's SET_MODE sends it (main = byte 2, sub = byte 3,
    /// exactly as PX4 decodes it).
    pub fn from_custom_mode(custom_mode: u32) -> Option<Self> {
        let main = ((custom_mode >> 16) & 0xff) as u8;
        let sub = ((custom_mode >> 24) & 0xff) as u8;
        Self::from_px4(main, sub)
    }

    /// A stick mode: entered only with manual control present (PX4's "manual control"
    /// mode requirement).
    pub fn needs_manual_control(self) -> bool {
        matches!(
            self,
            FlightMode::Position
                | FlightMode::Altitude
                | FlightMode::Stabilized
                | FlightMode::Manual
                | FlightMode::Acro
        )
    }

    /// The QGC / MAVSDK display name.
    pub fn name(self) -> &'static str {
        match self {
            FlightMode::Position => "Position",
            FlightMode::Altitude => "Altitude",
            FlightMode::Stabilized => "Stabilized",
            FlightMode::Manual => "Manual",
            FlightMode::Acro => "Acro",
            FlightMode::Hold => "Hold",
            FlightMode::Takeoff => "Takeoff",
            FlightMode::Land => "Land",
            FlightMode::Return => "Return",
            FlightMode::Mission => "Mission",
            FlightMode::Offboard => "Offboard",
            FlightMode::FollowTarget => "Follow Me",
            FlightMode::Orbit => "Orbit",
        }
    }
}

/// MAV_LANDED_STATE values (EXTENDED_SYS_STATE).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LandedState {
    /// On the ground (1).
    OnGround,
    /// Flying (2).
    InAir,
    /// Taking off (3).
    Takeoff,
    /// Landing (4).
    Landing,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn custom_modes_match_the_px4_table() {
        assert_eq!(FlightMode::Position.custom_mode(), 0x0003_0000);
        assert_eq!(FlightMode::Hold.custom_mode(), 0x0304_0000);
        assert_eq!(FlightMode::Mission.custom_mode(), 0x0404_0000);
        assert_eq!(FlightMode::Takeoff.custom_mode(), 0x0204_0000);
        assert_eq!(FlightMode::Land.custom_mode(), 0x0604_0000);
        assert_eq!(FlightMode::Return.custom_mode(), 0x0504_0000);
        assert_eq!(FlightMode::Offboard.custom_mode(), 0x0006_0000);
        assert_eq!(FlightMode::Altitude.custom_mode(), 0x0002_0000);
        assert_eq!(FlightMode::Stabilized.custom_mode(), 0x0007_0000);
        assert_eq!(FlightMode::Manual.custom_mode(), 0x0001_0000);
        assert_eq!(FlightMode::Acro.custom_mode(), 0x0005_0000);
        assert_eq!(FlightMode::FollowTarget.custom_mode(), 0x0804_0000);
        assert_eq!(FlightMode::Orbit.custom_mode(), 0x0103_0000);
    }

    #[test]
    fn custom_mode_round_trips_and_rejects_unknown_modes() {
        for m in [
            FlightMode::Position,
            FlightMode::Hold,
            FlightMode::Takeoff,
            FlightMode::Land,
            FlightMode::Return,
            FlightMode::Mission,
            FlightMode::Offboard,
            FlightMode::Altitude,
            FlightMode::Stabilized,
            FlightMode::Manual,
            FlightMode::Acro,
            FlightMode::FollowTarget,
            FlightMode::Orbit,
        ] {
            assert_eq!(FlightMode::from_custom_mode(m.custom_mode()), Some(m));
            let (a, b) = m.px4_modes();
            assert_eq!(FlightMode::from_px4(a, b), Some(m));
        }
        assert_eq!(FlightMode::from_px4(8, 0), None); // RATTITUDE
        assert_eq!(FlightMode::from_px4(4, 1), None); // AUTO.READY
        assert_eq!(FlightMode::from_custom_mode(0x0008_0000), None);
        assert!(FlightMode::refusal(8, 0).contains("not implemented"));
        assert!(FlightMode::Altitude.needs_manual_control());
        assert!(!FlightMode::Hold.needs_manual_control());
        assert!(FlightMode::refusal(PX4_MAIN_AUTO, 9).contains("not implemented"));
        assert!(FlightMode::refusal(0x7f, 0).contains("not a PX4 mode"));
        assert!(FlightMode::refusal(PX4_MAIN_AUTO, 0).contains("not a PX4 mode"));
    }
}
