//! A flight plan flown headless through the paper's wind and a rotor failure (issue 4): the
//! per-leg tracking error separates CHADC from SMC as the paper's hover experiment does.

use std::path::Path;

use chadc_sitl::config::Scenario;
use chadc_sitl::control::ControllerKind;
use chadc_sitl::runner::batch::BatchOptions;
use chadc_sitl::runner::mission_batch;

fn fly(k: ControllerKind) -> mission_batch::MissionReport {
    let s =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/square-gusts.toml"))
            .unwrap();
    let opts = BatchOptions {
        controller: Some(k),
        seed: None,
        record_rate_hz: 0.0,
    };
    let (r, m) = mission_batch::run(&s, &opts, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    assert!(r.metrics.ok, "{k}: {:?}", r.metrics);
    // The mission's heading is tracked and measured too (it once stayed 0 here).
    let h = r.metrics.max_heading_error_rad;
    assert!(h > 1e-4 && h < 0.05, "{k}: heading error {h} rad");
    m
}

#[test]
fn square_through_gusts_chadc_tracks_within_a_metre_smc_does_not() {
    let chadc = fly(ControllerKind::ChadcSat);
    let smc = fly(ControllerKind::Smc);
    for m in [&chadc, &smc] {
        assert!(m.completed && m.landed, "{m:?}");
        // Takeoff, four corners, RTL: one leg per item, each reached, in order.
        let seqs: Vec<u16> = m.legs.iter().map(|l| l.to_seq).collect();
        assert_eq!(seqs, vec![0, 1, 2, 3, 4, 5]);
        assert!(m.legs.iter().all(|l| l.reached && l.t_end_s > l.t_start_s));
    }
    let worst = |m: &mission_batch::MissionReport| {
        m.legs
            .iter()
            .map(|l| l.max_tracking_error_m)
            .fold(0.0, f64::max)
    };
    // Golden bounds with margin: CHADC-sat's worst leg is 1.00 m (the leg flown into the failure
    // and the returning gust), SMC's 3.73 m. Since the reference generator flies through corners
    // at PX4's corner speed (issue 9) the gust and the failure meet the vehicle at speed: 0.77 m
    // before it. 1.2 m leaves 20 % for integrator changes; SMC must stay more than 2x worse.
    assert!(worst(&chadc) < 1.2, "CHADC worst leg {}", worst(&chadc));
    assert!(
        worst(&smc) > 2.0 * worst(&chadc),
        "SMC {} vs CHADC {}",
        worst(&smc),
        worst(&chadc)
    );
    // On the corner legs (in the gust and the failure) SMC is worse on every one.
    for (c, s) in chadc.legs[1..5].iter().zip(&smc.legs[1..5]) {
        assert!(
            s.rms_tracking_error_m > 2.0 * c.rms_tracking_error_m,
            "leg to {}: {} vs {}",
            c.to_seq,
            s.rms_tracking_error_m,
            c.rms_tracking_error_m
        );
    }
}

#[test]
fn a_missing_plan_file_is_an_error_naming_it() {
    let mut s =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/square-gusts.toml"))
            .unwrap();
    s.mission.as_mut().unwrap().file = "plans/nope.plan".into();
    let e = mission_batch::run(&s, &BatchOptions::default(), |_| {})
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("nope.plan"), "{e}");
}
