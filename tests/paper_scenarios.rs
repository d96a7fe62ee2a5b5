//! The paper's experiments, headless, with golden numbers.

use std::path::Path;

use chadc_sitl::config::Scenario;
use chadc_sitl::control::ControllerKind;
use chadc_sitl::paper::{self, REFERENCE_DETERMINISTIC};
use chadc_sitl::runner::batch::{self, BatchOptions};

fn load(name: &str) -> Scenario {
    Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("mission/paper")
            .join(name),
    )
    .expect("shipped scenario parses")
}

fn run(s: &Scenario, k: ControllerKind, hz: f64) -> batch::BatchResult {
    batch::run(
        s,
        &BatchOptions {
            controller: Some(k),
            seed: None,
            record_rate_hz: hz,
        },
        |_| {},
    )
    .expect("runs")
}

/// Issue 2's acceptance: an independent implementation of exactly docs/design.md's conventions gives
/// CHADC-sat 0.147 m, CHADC-sign 0.148 m, SMC 1.913 m on scenario 1 without turbulence. The
/// tolerance is 3 %: both implementations discretise the controller's internal integrators
/// (observer, dynamic extension) at 1 ms, and may differ in how, which moves the third digit.
#[test]
fn scenario1_without_turbulence_matches_the_independent_implementation() {
    let s = load("scenario1-no-turbulence.toml");
    for (k, golden) in REFERENCE_DETERMINISTIC {
        let r = run(&s, k, 0.0);
        let got = r.metrics.max_pos_error_norm_m;
        assert!(r.metrics.ok, "{k} run not ok");
        assert!(
            (got / golden - 1.0).abs() < 0.03,
            "{k}: {got:.4} m vs {golden} m"
        );
    }
}

/// Scenario 2 shows what the paper's Figs. 11-12 describe.
#[test]
fn scenario2_dofl_overshoots_in_x_and_heading_chadc_does_not() {
    let s = load("scenario2.toml");
    let chadc = paper::failure_response(&run(&s, ControllerKind::ChadcSat, 100.0), 50.0);
    let dofl = paper::failure_response(&run(&s, ControllerKind::Dofl, 100.0), 50.0);
    // DOFL is pushed off in x and heading by the matched failure moments; CHADC cancels them.
    assert!(dofl.max_abs_ex_m > 0.2, "DOFL x peak {}", dofl.max_abs_ex_m);
    assert!(
        chadc.max_abs_ex_m < 0.05 * dofl.max_abs_ex_m,
        "CHADC x peak {}",
        chadc.max_abs_ex_m
    );
    assert!(
        dofl.max_abs_eh_rad > 5e-3,
        "DOFL heading peak {}",
        dofl.max_abs_eh_rad
    );
    assert!(
        chadc.max_abs_eh_rad < 0.05 * dofl.max_abs_eh_rad,
        "CHADC heading peak {}",
        chadc.max_abs_eh_rad
    );
    // Both dip in z (the failure force is mismatched).
    assert!(
        chadc.min_ez_m < -0.02 && dofl.min_ez_m < -0.02,
        "z dips {} {}",
        chadc.min_ez_m,
        dofl.min_ez_m
    );
    // y essentially unaffected: far below the x excursion.
    assert!(dofl.max_abs_ey_m < 0.05 * dofl.max_abs_ex_m && chadc.max_abs_ey_m < 1e-3);
}

/// Before the failure at 50 s scenario 2 is an exact hover for both controllers.
#[test]
fn scenario2_is_quiet_before_the_failure() {
    let s = load("scenario2.toml");
    for k in [ControllerKind::ChadcSat, ControllerKind::Dofl] {
        let r = run(&s, k, 100.0);
        let max_before = r
            .recording
            .rows
            .iter()
            .filter(|s| s.time.as_secs_f64() < 50.0)
            .map(|s| (s.state.pos_m - s.reference.pos_m).norm())
            .fold(0.0, f64::max);
        assert!(max_before < 1e-9, "{k}: {max_before}");
    }
}

/// Turbulence makes every seed a different run, and the same seed the same run, bit for bit.
#[test]
fn turbulent_runs_are_reproducible_per_seed() {
    let mut s = load("scenario1.toml");
    s.run.duration_s = 20.0;
    let a = batch::run(
        &s,
        &BatchOptions {
            controller: None,
            seed: Some(3),
            record_rate_hz: 10.0,
        },
        |_| {},
    )
    .unwrap();
    let b = batch::run(
        &s,
        &BatchOptions {
            controller: None,
            seed: Some(3),
            record_rate_hz: 10.0,
        },
        |_| {},
    )
    .unwrap();
    let c = batch::run(
        &s,
        &BatchOptions {
            controller: None,
            seed: Some(4),
            record_rate_hz: 10.0,
        },
        |_| {},
    )
    .unwrap();
    assert_eq!(
        a.metrics.max_pos_error_norm_m.to_bits(),
        b.metrics.max_pos_error_norm_m.to_bits()
    );
    assert_eq!(a.recording.rows, b.recording.rows);
    assert_ne!(
        a.metrics.max_pos_error_norm_m,
        c.metrics.max_pos_error_norm_m
    );
}
