//! CHADC sat against the attitude sliding-mode law (`att-smc`) under the paper's disturbances:
//! the paper's metric, a heading step, and (att-smc only: CHADC has no attitude input) a roll
//! step flown as an attitude target. Prints the Markdown tables of
//! `docs/control/attitude-smc.md`.
//!
//! `cargo run --release --example attitude_smc_compare [-- --seeds N]` (default 10 seeds for the
//! turbulent metric; the steps use each scenario's own seed).

use std::path::Path;

use anyhow::{Context, Result};
use nalgebra::Vector3;

use chadc_sitl::config::Scenario;
use chadc_sitl::control::{AttitudeTarget, ControllerKind, Reference};
use chadc_sitl::paper;
use chadc_sitl::runner::batch::{self, BatchOptions};
use chadc_sitl::sim::{Drive, Sim};

const LAWS: [ControllerKind; 2] = [ControllerKind::ChadcSat, ControllerKind::AttSmc];
/// Heading step (rad) and roll step (rad).
const HEADING_STEP_RAD: f64 = std::f64::consts::FRAC_PI_6; // 30 deg
const ROLL_STEP_RAD: f64 = std::f64::consts::PI / 18.0; // 10 deg
/// Tolerance band of the settling time (fraction of the step): turbulence moves the heading
/// by about a percent, so 5 % rather than 2 %.
const SETTLE_BAND: f64 = 0.05;

struct Case {
    title: &'static str,
    file: &'static str,
    /// When the steps start (s): in the strongest part of the gust, or after the failure.
    step_at_s: f64,
    turbulent: bool,
}

const CASES: [Case; 3] = [
    Case {
        title: "scenario 1, no turbulence",
        file: "scenario1-no-turbulence.toml",
        step_at_s: 30.0,
        turbulent: false,
    },
    Case {
        title: "scenario 1, turbulence",
        file: "scenario1.toml",
        step_at_s: 30.0,
        turbulent: true,
    },
    Case {
        title: "scenario 2, 10 % rotor 1 failure at 50 s",
        file: "scenario2.toml",
        step_at_s: 60.0,
        turbulent: false,
    },
];

/// Rise time 10-90 %, settling time into the band, overshoot (fraction) of a step of `step`
/// in `y(t)` (t from the step, y relative to the value before it).
fn step_numbers(y: &[(f64, f64)], step: f64) -> (f64, f64, f64) {
    let t_at = |f: f64| {
        y.iter()
            .find(|(_, v)| v / step >= f)
            .map_or(f64::NAN, |(t, _)| *t)
    };
    let settle = y
        .iter()
        .rev()
        .find(|(_, v)| (v / step - 1.0).abs() > SETTLE_BAND)
        .map_or(0.0, |(t, _)| *t);
    let peak = y.iter().map(|(_, v)| v / step).fold(f64::MIN, f64::max);
    (t_at(0.9) - t_at(0.1), settle, (peak - 1.0).max(0.0))
}

fn load(file: &str) -> Result<Scenario> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("mission/paper")
        .join(file);
    Scenario::load(&path).with_context(|| format!("loading {}", path.display()))
}

fn sim_for(s: &Scenario, kind: ControllerKind) -> Result<Sim> {
    let mut s = s.clone();
    s.controller.kind = kind;
    Ok(Sim::new(&s)?)
}

/// Hold the scenario's reference to `t0`, step the heading by `HEADING_STEP_RAD`, fly 10 s.
/// Returns (rise, settle, overshoot, largest position error after the step).
fn heading_step(s: &Scenario, kind: ControllerKind, t0: f64) -> Result<(f64, f64, f64, f64)> {
    let mut sim = sim_for(s, kind)?;
    let hold = sim.snapshot().reference;
    let dt = sim.dt_s();
    let n = |t: f64| (t / dt).round() as usize;
    for _ in 0..n(t0) {
        sim.tick(Drive::Closed(&hold));
    }
    let psi0 = sim.state().euler_rad.z;
    let step = Reference {
        yaw_rad: hold.yaw_rad + HEADING_STEP_RAD,
        ..hold
    };
    let (mut y, mut max_e) = (Vec::new(), 0.0f64);
    for k in 0..n(10.0) {
        let snap = sim.tick(Drive::Closed(&step));
        y.push(((k + 1) as f64 * dt, snap.state.euler_rad.z - psi0));
        max_e = max_e.max((snap.state.pos_m - step.pos_m).norm());
    }
    let (rise, settle, over) = step_numbers(&y, HEADING_STEP_RAD);
    Ok((rise, settle, over, max_e))
}

/// att-smc holds position to `t0`, then flies attitude targets: 1 s holding the attitude and
/// thrust it had (the observer restarts on engaging and converges), then a roll step of
/// `ROLL_STEP_RAD`, 1.5 s. Returns (rise, settle, overshoot, largest pitch/yaw excursion).
fn roll_step(s: &Scenario, t0: f64) -> Result<(f64, f64, f64, f64)> {
    let mut sim = sim_for(s, ControllerKind::AttSmc)?;
    let hold = sim.snapshot().reference;
    let dt = sim.dt_s();
    let n = |t: f64| (t / dt).round() as usize;
    for _ in 0..n(t0) {
        sim.tick(Drive::Closed(&hold));
    }
    let e0: Vector3<f64> = sim.state().euler_rad;
    let u1 = sim.snapshot().u_cmd[0];
    let level = AttitudeTarget::euler(e0.x, e0.y, e0.z, u1);
    for _ in 0..n(1.0) {
        sim.tick(Drive::Attitude(&level));
    }
    let before = sim.state().euler_rad;
    let target = AttitudeTarget::euler(e0.x + ROLL_STEP_RAD, e0.y, e0.z, u1);
    let (mut y, mut off) = (Vec::new(), 0.0f64);
    for k in 0..n(1.5) {
        let snap = sim.tick(Drive::Attitude(&target));
        let e = snap.state.euler_rad - before;
        y.push(((k + 1) as f64 * dt, snap.state.euler_rad.x - before.x));
        off = off.max(e.y.abs()).max(e.z.abs());
    }
    let (rise, settle, over) = step_numbers(&y, e0.x + ROLL_STEP_RAD - before.x);
    Ok((rise, settle, over, off))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = match args.iter().position(|a| a == "--seeds") {
        Some(i) => args
            .get(i + 1)
            .context("--seeds needs a number")?
            .parse()
            .context("--seeds needs a whole number >= 1")?,
        None => 10,
    };
    anyhow::ensure!(seeds >= 1, "--seeds needs a whole number >= 1");

    println!("### The paper's metric (max ||p - p_d|| over t >= 10 s, m; RMS in brackets)\n");
    println!("| law | {} |", CASES.map(|c| c.title).join(" | "));
    println!("|---|---|---|---|");
    let scenarios: Vec<Scenario> = CASES.iter().map(|c| load(c.file)).collect::<Result<_>>()?;
    let mut s2 = Vec::new();
    for k in LAWS {
        let mut cells = Vec::new();
        for (c, s) in CASES.iter().zip(&scenarios) {
            let opts = |seed: Option<u64>| BatchOptions {
                controller: Some(k),
                seed,
                record_rate_hz: if c.file == "scenario2.toml" {
                    100.0
                } else {
                    0.0
                },
            };
            if c.turbulent {
                let mut m = Vec::new();
                for seed in 1..=seeds {
                    m.push(
                        batch::run(s, &opts(Some(seed)), |_| {})?
                            .metrics
                            .max_pos_error_norm_m,
                    );
                }
                cells.push(format!("{:.3} (median of {seeds} seeds)", median(m)));
            } else {
                let r = batch::run(s, &opts(None), |_| {})?;
                cells.push(format!(
                    "{:.4} ({:.4})",
                    r.metrics.max_pos_error_norm_m, r.metrics.rms_pos_error_norm_m
                ));
                if c.file == "scenario2.toml" {
                    s2.push((k, paper::failure_response(&r, 50.0)));
                }
            }
        }
        println!("| {} | {} |", k.label(), cells.join(" | "));
    }

    println!("\n### Scenario 2 after the failure (Figs. 11-12's quantities)\n");
    println!("| law | max abs e_x (m) | max abs e_y (m) | min e_z (m) | max abs e_h (rad) |");
    println!("|---|---|---|---|---|");
    for (k, f) in &s2 {
        println!(
            "| {} | {:.4} | {:.2e} | {:.4} | {:.2e} |",
            k.label(),
            f.max_abs_ex_m,
            f.max_abs_ey_m,
            f.min_ez_m,
            f.max_abs_eh_rad
        );
    }

    println!(
        "\n### Heading step of {:.0} deg while holding position (rise 10-90 %, settling into {:.0} %, overshoot, largest position error in the 10 s after)\n",
        HEADING_STEP_RAD.to_degrees(),
        SETTLE_BAND * 100.0
    );
    println!("| case | law | rise (s) | settle (s) | overshoot | max position error (m) |");
    println!("|---|---|---|---|---|---|");
    for (c, s) in CASES.iter().zip(&scenarios) {
        for k in LAWS {
            let (rise, settle, over, e) = heading_step(s, k, c.step_at_s)?;
            println!(
                "| {} (step at {} s) | {} | {rise:.3} | {settle:.3} | {:.1} % | {e:.3} |",
                c.title,
                c.step_at_s,
                k.label(),
                over * 100.0
            );
        }
    }

    println!(
        "\n### Roll step of {:.0} deg flown as an attitude target (Att-SMC; CHADC has no attitude input)\n",
        ROLL_STEP_RAD.to_degrees()
    );
    println!("| case | rise (s) | settle (s) | overshoot | largest pitch/yaw excursion (rad) |");
    println!("|---|---|---|---|---|");
    for (c, s) in CASES.iter().zip(&scenarios) {
        let (rise, settle, over, off) = roll_step(s, c.step_at_s)?;
        println!(
            "| {} (step at {} s) | {rise:.3} | {settle:.3} | {:.1} % | {off:.2e} |",
            c.title,
            c.step_at_s + 1.0,
            over * 100.0
        );
    }
    Ok(())
}
