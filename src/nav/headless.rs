//! The navigation layer for a headless run: the sensor model and the estimator on a [`Sim`]'s
//! true state, step by step, with a scenario's sensor-failure schedule; with
//! [`NavSource::Estimated`] the controller flies on the estimate.

use super::{Estimator, HeightSource, NavConfig, NavEstimate, NavSource};
use crate::frames::{self, Geodetic};
use crate::plant::PlantState;
use crate::sensors::failure::SensorFailureConfig;
use crate::sensors::{SensorConfig, Sensors, Truth};
use crate::sim::Sim;

/// A scenario's navigation (`[nav]`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavScenario {
    /// What the controller flies on: `truth` (the default, the paper's runs) or `estimated`.
    pub source: NavSource,
    /// `EKF2_HGT_REF`: 0 barometer, 1 GNSS.
    pub hgt_ref: i32,
    /// Seed of the sensor noise (default: the run's seed).
    pub sensor_seed: Option<u64>,
}

impl Default for NavScenario {
    fn default() -> Self {
        NavScenario {
            source: NavSource::Truth,
            hgt_ref: 1,
            sensor_seed: None,
        }
    }
}

impl NavScenario {
    /// True for the defaults (the section is then left out of the resolved scenario, so the
    /// paper's scenarios keep their hashes).
    pub fn is_default(&self) -> bool {
        *self == NavScenario::default()
    }

    /// Range checks; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        if !(0..=1).contains(&self.hgt_ref) {
            return Err(format!(
                "nav.hgt_ref (EKF2_HGT_REF) must be 0 (barometer) or 1 (GNSS), got {}",
                self.hgt_ref
            ));
        }
        Ok(())
    }
}

/// Sensors and estimator riding along a [`Sim`].
pub struct NavRig {
    source: NavSource,
    sensors: Sensors,
    nav: Estimator,
    home: Geodetic,
    schedule: Vec<SensorFailureConfig>,
    next: usize,
}

fn truth_of(sim: &Sim, home: Geodetic) -> Truth {
    let st = sim.state();
    Truth {
        time_us: sim.time().as_micros(),
        pos_ned_m: frames::nwu_to_ned(st.pos_m),
        vel_ned_mps: frames::nwu_to_ned(st.vel_mps),
        euler_ned_rad: frames::euler_paper_to_ned(st.euler_rad),
        rates_frd_radps: frames::rates_flu_to_frd(st.rates_radps),
        home,
    }
}

impl NavRig {
    /// For `sim` at its initial state: the estimator starts converged on it.
    pub fn new(
        nav: &NavScenario,
        schedule: &[SensorFailureConfig],
        run_seed: u64,
        sim: &Sim,
    ) -> Self {
        let gravity = sim.params().gravity_mps2;
        let config = SensorConfig {
            seed: nav.sensor_seed.unwrap_or(run_seed),
            gravity_mps2: gravity,
            ..SensorConfig::default()
        };
        let home = Geodetic::default();
        let mut est = Estimator::new(NavConfig {
            hgt_ref: HeightSource::from_hgt_ref(nav.hgt_ref),
            gravity_mps2: gravity,
            ..NavConfig::default()
        });
        let t = truth_of(sim, home);
        est.reset_to(t.time_us, t.pos_ned_m, t.vel_ned_mps, t.euler_ned_rad);
        let mut schedule = schedule.to_vec();
        schedule.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        let mut rig = NavRig {
            source: nav.source,
            sensors: Sensors::new(config),
            nav: est,
            home,
            schedule,
            next: 0,
        };
        rig.sensors.feed(&t);
        rig
    }

    /// What the controller flies on.
    pub fn source(&self) -> NavSource {
        self.source
    }

    /// The estimate in the paper frame.
    pub fn estimate_paper(&self) -> PlantState {
        let e = self.nav.estimate();
        PlantState {
            pos_m: frames::ned_to_nwu(e.pos_ned_m),
            vel_mps: frames::ned_to_nwu(e.vel_ned_mps),
            euler_rad: frames::euler_ned_to_paper(e.euler_ned_rad),
            rates_radps: frames::rates_frd_to_flu(e.rates_frd_radps),
        }
    }

    /// The estimate (NED).
    pub fn estimate(&self) -> &NavEstimate {
        self.nav.estimate()
    }

    /// Before a tick: with `estimated`, the controller sees the estimate on it.
    pub fn before_tick(&self, sim: &mut Sim) {
        if self.source == NavSource::Estimated {
            sim.set_measured_state(self.estimate_paper());
        }
    }

    /// After a tick: the failures due, the sensors on the new true state, the estimator.
    pub fn after_tick(&mut self, sim: &Sim) {
        let t = truth_of(sim, self.home);
        let now_s = t.time_us as f64 * 1e-6;
        while let Some(e) = self.schedule.get(self.next).filter(|e| e.t_s <= now_s) {
            self.sensors.set_failure(e.sensor, e.failure, t.time_us);
            self.next += 1;
        }
        self.sensors.feed(&t);
        self.nav
            .update(t.time_us, self.sensors.outputs(), &self.home);
    }

    /// The estimate's position error against the true state (m).
    pub fn position_error_m(&self, sim: &Sim) -> f64 {
        let truth = frames::nwu_to_ned(sim.state().pos_m);
        (self.nav.estimate().pos_ned_m - truth).norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Scenario;
    use crate::sensors::failure::{FailureType, SensorUnit};
    use crate::sim::Drive;
    use nalgebra::Vector3;

    #[test]
    fn a_hover_rides_along_and_the_schedule_fires() {
        let scenario = Scenario {
            initial: crate::config::InitialState {
                pos_m: [0.0, 0.0, 10.0],
                ..Default::default()
            },
            reference: crate::config::ReferenceConfig {
                pos_m: [0.0, 0.0, 10.0],
                yaw_rad: 0.0,
            },
            ..Scenario::default()
        };
        let mut sim = Sim::new(&scenario).expect("scenario");
        let schedule = [SensorFailureConfig {
            t_s: 2.0,
            sensor: SensorUnit::Gps,
            failure: FailureType::Off,
        }];
        let nav = NavScenario {
            source: NavSource::Estimated,
            ..NavScenario::default()
        };
        let mut rig = NavRig::new(&nav, &schedule, 3, &sim);
        let r = *sim.snapshot();
        let reference = r.reference;
        let mut worst = 0.0f64;
        for _ in 0..4000 {
            rig.before_tick(&mut sim);
            sim.tick(Drive::Closed(&reference));
            rig.after_tick(&sim);
            worst = worst.max(rig.position_error_m(&sim));
        }
        assert!(worst < 1.0, "estimate error up to {worst} m");
        assert!(
            !rig.sensors.failures().healthy(SensorUnit::Gps),
            "GPS off at 2 s"
        );
        assert_eq!(rig.estimate().height_source, HeightSource::Baro);
        assert!((sim.state().pos_m - Vector3::new(0.0, 0.0, 10.0)).norm() < 1.0);
        let t = NavScenario {
            hgt_ref: 2,
            ..NavScenario::default()
        };
        assert!(t.validate().unwrap_err().contains("nav.hgt_ref"));
    }
}
