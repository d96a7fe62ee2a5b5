//! The hover check of the navigation layer (docs/nav.md, "Hover on the estimate"): the live
//! vehicle held at 10 m for 30 s after settling, on the truth and on the estimate, with the same
//! sensor seeds; golden numbers (the check is deterministic) with small tolerances, so a change of
//! the estimator, the controller or the sensor model that moves them shows here.
//!
//! `cargo run --release --example nav_hover` prints the same table.

use chadc_sitl::nav::NavSource;
use chadc_sitl::runner::nav_hover::{HoverDeviation, HoverSpec, measure};

/// Golden numbers are reproduced to this (m): the check is bit-for-bit deterministic on one
/// machine; the slack is for another libm.
const TOL_M: f64 = 0.003;

fn flown(nav: NavSource, hgt_ref: i32, seed: i32) -> HoverDeviation {
    measure(&HoverSpec::standard(nav, hgt_ref, seed)).expect("flown")
}

fn close(name: &str, got: f64, want: f64) {
    assert!(
        (got - want).abs() <= TOL_M,
        "{name}: measured {got:.4} m, golden {want:.4} m"
    );
}

#[test]
fn on_the_truth_the_hover_holds_still() {
    for seed in [1, 2, 3] {
        let d = flown(NavSource::Truth, 1, seed);
        assert!(d.horiz_max_m < 0.002 && d.vert_max_m < 0.002, "{d:?}");
    }
}

/// `(seed, [horizontal max, rms, vertical max, rms])` flying on the estimate, GNSS height.
const GOLDEN_ESTIMATED: [(i32, [f64; 4]); 3] = [
    (1, [0.060, 0.037, 0.073, 0.031]),
    (2, [0.065, 0.034, 0.072, 0.027]),
    (3, [0.075, 0.026, 0.066, 0.025]),
];

/// What makes the estimate the live vehicle's default (`SIM_NAV_SRC` = 1): the hover on it holds
/// within this of the setpoint, horizontally and vertically, as the hover on the truth does.
const DEFAULT_SOURCE_BOUND_M: f64 = 0.10;

#[test]
fn on_the_estimate_the_hover_deviation_is_the_golden_one() {
    for (seed, [hm, hr, vm, vr]) in GOLDEN_ESTIMATED {
        let d = flown(NavSource::Estimated, 1, seed);
        println!("seed {seed}: {d:?}");
        close("horizontal max", d.horiz_max_m, hm);
        close("horizontal rms", d.horiz_rms_m, hr);
        close("vertical max", d.vert_max_m, vm);
        close("vertical rms", d.vert_rms_m, vr);
        // The vehicle flies the estimate: the true deviation is the estimation error, give or
        // take the control error.
        assert!((d.horiz_rms_m - d.est_horiz_rms_m).abs() < 0.02, "{d:?}");
        assert!(
            d.horiz_max_m < DEFAULT_SOURCE_BOUND_M && d.vert_max_m < DEFAULT_SOURCE_BOUND_M,
            "seed {seed}: the estimate no longer holds the hover within 10 cm: {d:?}"
        );
    }
}
