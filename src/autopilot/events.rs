//! What the autopilot tells the world: one event type ([`AutopilotEvent`]) in one bounded,
//! allocation-free queue ([`EventQueue`]), and the one [`Severity`] its texts carry.
//!
//! Owns plain data only. The runner's vehicle drains the autopilot's queue after every step and
//! command (acting on what is its own business, a rotor change) and hands the rest on; the link
//! turns [`Severity`] into MAV_SEVERITY at the wire.

use super::mission_exec::ExecEvent;
use super::mode::FlightMode;

/// How serious a text is: the syslog levels MAVLink's MAV_SEVERITY uses (0 most severe).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Severity {
    /// 0: the system is unusable.
    Emergency,
    /// 1: act now.
    Alert,
    /// 2: a critical condition (a crash).
    Critical,
    /// 3: an error.
    Error,
    /// 4: a warning (a refusal, a failure, a fallback).
    Warning,
    /// 5: normal but significant.
    Notice,
    /// 6: information (armed, landed).
    Info,
    /// 7: debugging.
    Debug,
}

impl Severity {
    /// The syslog / MAV_SEVERITY number, 0 (Emergency) to 7 (Debug).
    pub fn level(self) -> u8 {
        self as u8
    }
}

/// One thing the autopilot did that someone outside may need to act on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AutopilotEvent {
    /// Say this (STATUSTEXT).
    Text {
        /// How serious.
        severity: Severity,
        /// What (static: no allocation).
        text: &'static str,
    },
    /// The flight mode changed (the heartbeat's custom_mode).
    ModeChanged {
        /// The mode left.
        from: FlightMode,
        /// The mode entered.
        to: FlightMode,
    },
    /// Armed or disarmed (the heartbeat's base_mode).
    ArmedChanged {
        /// The new state.
        armed: bool,
    },
    /// The land detector declared the vehicle landed (rotors idle from now).
    Landed,
    /// Mission execution: an item reached, skipped, the current item changed, completion.
    Mission(ExecEvent),
    /// A failure injection changed which rotors work ([`super::Autopilot::motor_failed`]).
    RotorsChanged,
    /// A failure injection changed a sensor's failure (the vehicle hands it to the sensor model).
    SensorFailure {
        /// The sensor.
        unit: crate::sensors::failure::SensorUnit,
        /// Its failure now (OK: cleared).
        failure: crate::sensors::failure::FailureType,
    },
}

impl AutopilotEvent {
    /// Whether a ground station should get a HEARTBEAT now rather than at the next 1 Hz one:
    /// the mode or arm state changed, or the vehicle landed.
    pub fn wants_heartbeat(&self) -> bool {
        matches!(
            self,
            AutopilotEvent::ModeChanged { .. }
                | AutopilotEvent::ArmedChanged { .. }
                | AutopilotEvent::Landed
        )
    }
}

/// Events a queue holds. A tick produces a handful; a mission that skips a run of DO items in
/// one tick produces one per item, so the bound leaves room for that between two drains.
pub const EVENT_QUEUE_CAPACITY: usize = 64;

/// A bounded FIFO of events in a fixed array (no allocation). When full, the oldest event is
/// dropped (and counted): the newest state matters most, and the 1 Hz heartbeat and the
/// mission telemetry still carry the state an event announced.
#[derive(Debug, Clone)]
pub struct EventQueue {
    buf: [AutopilotEvent; EVENT_QUEUE_CAPACITY],
    head: usize,
    len: usize,
    dropped: u64,
}

impl Default for EventQueue {
    fn default() -> Self {
        Self::new()
    }
}

impl EventQueue {
    /// Empty.
    pub const fn new() -> Self {
        EventQueue {
            // A filler; slots past `len` are never read.
            buf: [AutopilotEvent::RotorsChanged; EVENT_QUEUE_CAPACITY],
            head: 0,
            len: 0,
            dropped: 0,
        }
    }

    /// Append `e`, dropping the oldest event when full.
    pub fn push(&mut self, e: AutopilotEvent) {
        if self.len == EVENT_QUEUE_CAPACITY {
            self.head = (self.head + 1) % EVENT_QUEUE_CAPACITY;
            self.len -= 1;
            self.dropped += 1;
        }
        self.buf[(self.head + self.len) % EVENT_QUEUE_CAPACITY] = e;
        self.len += 1;
    }

    /// Remove and return the oldest event.
    pub fn pop(&mut self) -> Option<AutopilotEvent> {
        if self.len == 0 {
            return None;
        }
        let e = self.buf[self.head];
        self.head = (self.head + 1) % EVENT_QUEUE_CAPACITY;
        self.len -= 1;
        Some(e)
    }

    /// Take every event out, leaving the queue empty (the drop count stays with `self`).
    pub fn take(&mut self) -> EventQueue {
        let mut taken = EventQueue::new();
        std::mem::swap(&mut taken.buf, &mut self.buf);
        taken.head = std::mem::take(&mut self.head);
        taken.len = std::mem::take(&mut self.len);
        taken
    }

    /// Number of events held.
    pub fn len(&self) -> usize {
        self.len
    }

    /// No events held.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Events dropped because the queue was full, since it was made.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// The events, oldest first.
    pub fn iter(&self) -> impl Iterator<Item = &AutopilotEvent> + '_ {
        (0..self.len).map(move |k| &self.buf[(self.head + k) % EVENT_QUEUE_CAPACITY])
    }

    /// The texts, oldest first.
    pub fn texts(&self) -> impl Iterator<Item = (Severity, &'static str)> + '_ {
        self.iter().filter_map(|e| match *e {
            AutopilotEvent::Text { severity, text } => Some((severity, text)),
            _ => None,
        })
    }

    /// The mission execution events, oldest first.
    pub fn mission(&self) -> impl Iterator<Item = ExecEvent> + '_ {
        self.iter().filter_map(|e| match *e {
            AutopilotEvent::Mission(m) => Some(m),
            _ => None,
        })
    }

    /// Whether any event wants a HEARTBEAT sent now ([`AutopilotEvent::wants_heartbeat`]).
    pub fn heartbeat_due(&self) -> bool {
        self.iter().any(AutopilotEvent::wants_heartbeat)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn text(k: usize) -> AutopilotEvent {
        const T: [&str; 3] = ["a", "b", "c"];
        AutopilotEvent::Text {
            severity: Severity::Info,
            text: T[k % 3],
        }
    }

    #[test]
    fn severity_levels_are_the_mav_severity_numbers() {
        assert_eq!(Severity::Emergency.level(), 0);
        assert_eq!(Severity::Critical.level(), 2);
        assert_eq!(Severity::Warning.level(), 4);
        assert_eq!(Severity::Notice.level(), 5);
        assert_eq!(Severity::Info.level(), 6);
        assert_eq!(Severity::Debug.level(), 7);
    }

    #[test]
    fn the_queue_is_fifo_and_bounded_dropping_the_oldest() {
        let mut q = EventQueue::new();
        assert!(q.pop().is_none());
        q.push(AutopilotEvent::Landed);
        q.push(text(0));
        assert_eq!(q.pop(), Some(AutopilotEvent::Landed));
        assert_eq!(q.pop(), Some(text(0)));
        assert!(q.is_empty());
        // Fill past the bound, wrapping around the array: the oldest go, the count says how many.
        let n = EVENT_QUEUE_CAPACITY + 10;
        for k in 0..n {
            q.push(AutopilotEvent::Mission(ExecEvent::Reached(k as u16)));
        }
        assert_eq!(q.len(), EVENT_QUEUE_CAPACITY);
        assert_eq!(q.dropped(), 10);
        let seqs: Vec<u16> = q
            .mission()
            .map(|e| match e {
                ExecEvent::Reached(s) => s,
                other => panic!("{other:?}"),
            })
            .collect();
        let want: Vec<u16> = (10..n as u16).collect();
        assert_eq!(
            seqs, want,
            "the newest {EVENT_QUEUE_CAPACITY} kept, in order"
        );
        assert_eq!(
            q.pop(),
            Some(AutopilotEvent::Mission(ExecEvent::Reached(10)))
        );
        assert_eq!(q.len(), EVENT_QUEUE_CAPACITY - 1);
    }

    #[test]
    fn take_empties_the_queue_and_the_views_filter_by_kind() {
        let mut q = EventQueue::new();
        q.push(text(1));
        q.push(AutopilotEvent::Mission(ExecEvent::Reached(3)));
        q.push(AutopilotEvent::RotorsChanged);
        assert!(!q.heartbeat_due());
        q.push(AutopilotEvent::ArmedChanged { armed: true });
        let taken = q.take();
        assert!(q.is_empty() && q.pop().is_none());
        assert_eq!(taken.len(), 4);
        assert!(taken.heartbeat_due());
        assert_eq!(taken.texts().collect::<Vec<_>>(), [(Severity::Info, "b")]);
        assert_eq!(taken.mission().collect::<Vec<_>>(), [ExecEvent::Reached(3)]);
        // The taken queue works on its own.
        let mut taken = taken;
        taken.push(AutopilotEvent::Landed);
        assert_eq!(taken.iter().last(), Some(&AutopilotEvent::Landed));
    }

    #[test]
    fn mode_arm_and_landing_events_want_a_heartbeat_and_nothing_else_does() {
        let hb = [
            AutopilotEvent::ModeChanged {
                from: FlightMode::Hold,
                to: FlightMode::Land,
            },
            AutopilotEvent::ArmedChanged { armed: false },
            AutopilotEvent::Landed,
        ];
        assert!(hb.iter().all(AutopilotEvent::wants_heartbeat));
        let quiet = [
            text(0),
            AutopilotEvent::Mission(ExecEvent::CurrentChanged(1)),
            AutopilotEvent::RotorsChanged,
        ];
        assert!(!quiet.iter().any(AutopilotEvent::wants_heartbeat));
    }
}
