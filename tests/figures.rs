//! The figures tell the truth about a chattering law: the envelope each figure is drawn from
//! holds, per column, exactly the least and largest value of the full-rate signal, so the
//! sign law's U4 shows as the band it is (the CSV's every-10th-step sampling showed a steady
//! +0.38 N m where the 1 kHz mean is zero).

use std::path::Path;

use chadc_sitl::config::Scenario;
use chadc_sitl::control::ControllerKind;
use chadc_sitl::report::figures::FigureSink;
use chadc_sitl::runner::batch::{self, BatchOptions};

#[test]
fn the_sign_law_figure_envelope_holds_the_full_rate_minimum_and_maximum_per_column() {
    let mut s = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1-no-turbulence.toml"),
    )
    .unwrap();
    s.run.duration_s = 30.0;
    let opts = BatchOptions {
        controller: Some(ControllerKind::ChadcSign),
        seed: None,
        // Every step kept in memory too, to check the envelope against.
        record_rate_hz: 1000.0,
    };
    let mut fig = FigureSink::new(1000);
    let r = batch::run_with(&s, &opts, &mut fig, |_| {}).unwrap();
    let rows = &r.recording.rows;
    assert_eq!(rows.len(), 30_000, "every 1 ms step");
    let env = fig.envelope();
    type Extract = fn(&chadc_sitl::sim::Snapshot) -> f64;
    let checks: [(&str, usize, Extract); 2] = [
        ("control_inputs.png", 3, |s: &chadc_sitl::sim::Snapshot| {
            s.u_cmd[3]
        }),
        (
            "observer_error_moments.png",
            1,
            |s: &chadc_sitl::sim::Snapshot| s.d_true[6] - s.diag.d_hat[6],
        ),
    ];
    let steps_per_bin = (env.bin_us() / 1000) as usize;
    assert!(
        env.len() > 900,
        "about two bins per pixel column: {}",
        env.len()
    );
    for (file, panel, f) in checks {
        let ch = FigureSink::channel_of(file, panel).expect("a panel");
        for i in 0..env.len() {
            let span = &rows[i * steps_per_bin..((i + 1) * steps_per_bin).min(rows.len())];
            let lo = span.iter().map(f).fold(f64::INFINITY, f64::min);
            let hi = span.iter().map(f).fold(f64::NEG_INFINITY, f64::max);
            let b = env.bin(i, ch);
            assert_eq!((b.min, b.max), (lo, hi), "{file} panel {panel} column {i}");
        }
    }
    // From 4 s on the sign law's U4 alternates: every column spans the chattering band, whose
    // middle (the 1 kHz mean) is near zero, while every-10th-step sampling sees one side only.
    let u4 = FigureSink::channel_of("control_inputs.png", 3).unwrap();
    let cols = env.columns(u4);
    let late: Vec<_> = cols.iter().filter(|c| c.t0_s >= 4.0).collect();
    assert!(late.iter().all(|c| c.hi - c.lo > 0.3), "band shown");
    let mean = late.iter().map(|c| c.mid).sum::<f64>() / late.len() as f64;
    assert!(mean.abs() < 0.02, "mean {mean}");
    let sampled: Vec<f64> = rows
        .iter()
        .step_by(10)
        .filter(|s| s.time.as_secs_f64() >= 4.0)
        .map(|s| s.u_cmd[3])
        .collect();
    let sampled_mean = sampled.iter().sum::<f64>() / sampled.len() as f64;
    assert!(
        sampled_mean.abs() > 10.0 * mean.abs().max(0.01),
        "sampling aliases: {sampled_mean} vs {mean}"
    );
}
