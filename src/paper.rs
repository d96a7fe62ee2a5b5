//! `chadc-sitl paper`: every experiment of the paper's section 4 in one command, with figures
//! overlaying the controllers as the paper does and a report beside the paper's numbers.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::config::{ConfigError, Scenario};
use crate::control::ControllerKind;
use crate::disturbance::SpeedReference;
use crate::report::figures::{self, Run};
use crate::report::plots::PlotError;
use crate::runner::batch::{self, BatchOptions, BatchResult};

/// The paper scenarios, compiled in so the command works from any directory.
pub const SCENARIO1: (&str, &str) = (
    "mission/paper/scenario1.toml",
    include_str!("../mission/paper/scenario1.toml"),
);
pub const SCENARIO1_DET: (&str, &str) = (
    "mission/paper/scenario1-no-turbulence.toml",
    include_str!("../mission/paper/scenario1-no-turbulence.toml"),
);
pub const SCENARIO2: (&str, &str) = (
    "mission/paper/scenario2.toml",
    include_str!("../mission/paper/scenario2.toml"),
);

/// The paper's reported maximum steady-state tracking error norms (section 4).
pub const PAPER_SCENARIO1: [(ControllerKind, f64); 3] = [
    (ControllerKind::Smc, 2.0294),
    (ControllerKind::ChadcSign, 0.1892),
    (ControllerKind::ChadcSat, 0.1955),
];

/// An independent implementation of exactly docs/design.md's conventions, scenario 1 without
/// turbulence (issue 2's acceptance numbers).
pub const REFERENCE_DETERMINISTIC: [(ControllerKind, f64); 3] = [
    (ControllerKind::Smc, 1.913),
    (ControllerKind::ChadcSign, 0.148),
    (ControllerKind::ChadcSat, 0.147),
];

/// Errors of the paper command.
#[derive(Debug, thiserror::Error)]
pub enum PaperError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// (The cause is in the message, not a `#[source]`, so a chain printer shows it once.)
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
}

/// Load a compiled-in scenario.
pub fn builtin(s: (&str, &str)) -> Result<Scenario, ConfigError> {
    Scenario::parse(s.1, Path::new(s.0))
}

/// Median, min and max.
fn stats(v: &[f64]) -> (f64, f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n == 0 {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let med = if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    };
    (med, s[0], s[n - 1])
}

/// Scenario 2's shape after the failure (what Figs. 11-12 describe).
#[derive(Debug, Clone, Copy)]
pub struct FailureResponse {
    /// Largest `|e_x|`, `|e_y|` after the failure (m).
    pub max_abs_ex_m: f64,
    pub max_abs_ey_m: f64,
    /// Lowest `e_z` after the failure (m): the dip.
    pub min_ez_m: f64,
    /// Largest `|e_h|` after the failure (rad).
    pub max_abs_eh_rad: f64,
}

/// Measure the failure response of a scenario-2 recording from `t_fail_s` on.
pub fn failure_response(r: &BatchResult, t_fail_s: f64) -> FailureResponse {
    let rows: Vec<_> = r
        .recording
        .rows
        .iter()
        .filter(|s| s.time.as_secs_f64() >= t_fail_s)
        .collect();
    let ex: Vec<f64> = rows
        .iter()
        .map(|s| s.state.pos_m.x - s.reference.pos_m.x)
        .collect();
    let ey: Vec<f64> = rows
        .iter()
        .map(|s| s.state.pos_m.y - s.reference.pos_m.y)
        .collect();
    let ez: Vec<f64> = rows
        .iter()
        .map(|s| s.state.pos_m.z - s.reference.pos_m.z)
        .collect();
    let eh: Vec<f64> = rows
        .iter()
        .map(|s| s.state.euler_rad.z - s.reference.yaw_rad)
        .collect();
    let amax = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    FailureResponse {
        max_abs_ex_m: amax(&ex),
        max_abs_ey_m: amax(&ey),
        min_ez_m: ez.iter().cloned().fold(0.0, f64::min),
        max_abs_eh_rad: amax(&eh),
    }
}

/// Draw the figures of these runs overlaid, labelled by controller.
fn draw<'a>(
    out: &Path,
    prefix: &str,
    subtitle: &str,
    results: impl Iterator<Item = &'a BatchResult>,
) -> Result<Vec<PathBuf>, PlotError> {
    let runs: Vec<Run<'_>> = results
        .map(|r| Run {
            label: r.controller.label().into(),
            recording: &r.recording,
        })
        .collect();
    figures::draw_all(out, prefix, subtitle, &runs)
}

/// Everything the paper command computed.
pub struct PaperResults {
    pub deterministic: Vec<BatchResult>,
    pub turbulent: Vec<(ControllerKind, Vec<f64>)>,
    pub ground_speed: Vec<(ControllerKind, Vec<f64>)>,
    pub scenario2: Vec<(BatchResult, FailureResponse)>,
    pub files: Vec<PathBuf>,
}

/// Run every experiment, write figures and `report.md` into `out`. `progress(message)` is told
/// what is running.
pub fn run_all(
    out: &Path,
    seeds: u64,
    mut progress: impl FnMut(&str),
) -> Result<PaperResults, PaperError> {
    std::fs::create_dir_all(out).map_err(|cause| PaperError::Io {
        path: out.to_path_buf(),
        cause,
    })?;
    let s1 = builtin(SCENARIO1)?;
    let s1_det = builtin(SCENARIO1_DET)?;
    let s2 = builtin(SCENARIO2)?;
    let trio = [
        ControllerKind::Smc,
        ControllerKind::ChadcSign,
        ControllerKind::ChadcSat,
    ];
    let mut files = Vec::new();
    let rec = |k: ControllerKind, seed: Option<u64>, hz: f64| BatchOptions {
        controller: Some(k),
        seed,
        record_rate_hz: hz,
    };

    // 1. Scenario 1 without turbulence: deterministic.
    progress("scenario 1 without turbulence: SMC, CHADC sign, CHADC sat");
    let mut deterministic = Vec::new();
    for k in trio {
        deterministic.push(batch::run(&s1_det, &rec(k, None, 100.0), |_| {})?);
    }
    files.extend(draw(
        out,
        "s1_no_turbulence_",
        "scenario 1, no turbulence",
        deterministic.iter(),
    )?);

    // 2. Scenario 1 with turbulence, over seeds; figures for the first seed.
    let mut turbulent = Vec::new();
    let mut first_seed_runs = Vec::new();
    for k in trio {
        let mut metrics = Vec::new();
        for seed in 1..=seeds {
            progress(&format!(
                "scenario 1 with turbulence: {} seed {seed}/{seeds}",
                k.label()
            ));
            let hz = if seed == 1 { 100.0 } else { 0.0 };
            let r = batch::run(&s1, &rec(k, Some(seed), hz), |_| {})?;
            metrics.push(r.metrics.max_pos_error_norm_m);
            if seed == 1 {
                first_seed_runs.push(r);
            }
        }
        turbulent.push((k, metrics));
    }
    files.extend(draw(
        out,
        "s1_turbulence_seed1_",
        "scenario 1, turbulence seed 1",
        first_seed_runs.iter(),
    )?);

    // 3. Sensitivity: the paper's literal V (ground speed) in the turbulence filters.
    let mut s1_gs = s1.clone();
    s1_gs.turbulence.speed_reference = SpeedReference::GroundSpeed;
    let mut ground_speed = Vec::new();
    for k in trio {
        progress(&format!(
            "scenario 1, turbulence driven by ground speed: {}",
            k.label()
        ));
        let mut metrics = Vec::new();
        for seed in 1..=seeds {
            metrics.push(
                batch::run(&s1_gs, &rec(k, Some(seed), 0.0), |_| {})?
                    .metrics
                    .max_pos_error_norm_m,
            );
        }
        ground_speed.push((k, metrics));
    }

    // 4. Scenario 2: CHADC against DOFL under a 10 % front-rotor failure.
    progress("scenario 2: CHADC sat and DOFL, 10 % front rotor failure");
    let t_fail = s2.failure.first().map(|f| f.t_s).unwrap_or(50.0);
    let mut scenario2 = Vec::new();
    for k in [ControllerKind::ChadcSat, ControllerKind::Dofl] {
        let r = batch::run(&s2, &rec(k, None, 100.0), |_| {})?;
        let fr = failure_response(&r, t_fail);
        scenario2.push((r, fr));
    }
    files.extend(draw(
        out,
        "s2_",
        "scenario 2, 10 % front rotor failure at 50 s",
        scenario2.iter().map(|(r, _)| r),
    )?);

    let results = PaperResults {
        deterministic,
        turbulent,
        ground_speed,
        scenario2,
        files,
    };
    let report = render_report(&results, seeds, t_fail);
    let path = out.join("report.md");
    std::fs::write(&path, report).map_err(|cause| PaperError::Io {
        path: path.clone(),
        cause,
    })?;
    Ok(results)
}

fn paper_value(k: ControllerKind) -> f64 {
    PAPER_SCENARIO1
        .iter()
        .find(|(c, _)| *c == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

fn reference_value(k: ControllerKind) -> f64 {
    REFERENCE_DETERMINISTIC
        .iter()
        .find(|(c, _)| *c == k)
        .map(|(_, v)| *v)
        .unwrap_or(f64::NAN)
}

/// The Markdown report.
pub fn render_report(r: &PaperResults, seeds: u64, t_fail_s: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# chadc-sitl: reproduction of the paper's section 4\n");
    let _ = writeln!(
        md,
        "Generated by `chadc-sitl paper --seeds {seeds}` (chadc-sitl {}). All numbers are the paper's metric, the maximum \
         position tracking error norm at steady state, `max_(t >= 10 s) ||p - p_d||_2`, sampled every 1 ms step \
         (docs/design.md 2.12).\n",
        env!("CARGO_PKG_VERSION")
    );
    let _ = writeln!(
        md,
        "## Scenario 1: gusts, drag, 5 % loss of rotor 1 at 50 s\n"
    );
    let _ = writeln!(
        md,
        "| controller | paper | no turbulence (ours) | independent implementation, no turbulence | with turbulence, median [min, max] over {seeds} seeds | turbulence driven by ground speed, median [min, max] |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for det in &r.deterministic {
        let k = det.controller;
        let turb = r
            .turbulent
            .iter()
            .find(|(c, _)| *c == k)
            .map(|(_, v)| stats(v))
            .unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        let gs = r
            .ground_speed
            .iter()
            .find(|(c, _)| *c == k)
            .map(|(_, v)| stats(v))
            .unwrap_or((f64::NAN, f64::NAN, f64::NAN));
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.4} | {:.3} | {:.4} [{:.4}, {:.4}] | {:.4} [{:.4}, {:.4}] |",
            k.label(),
            paper_value(k),
            det.metrics.max_pos_error_norm_m,
            reference_value(k),
            turb.0,
            turb.1,
            turb.2,
            gs.0,
            gs.1,
            gs.2
        );
    }
    let smc = r
        .deterministic
        .iter()
        .find(|d| d.controller == ControllerKind::Smc)
        .map(|d| d.metrics.max_pos_error_norm_m);
    let sat = r
        .deterministic
        .iter()
        .find(|d| d.controller == ControllerKind::ChadcSat)
        .map(|d| d.metrics.max_pos_error_norm_m);
    if let (Some(smc), Some(sat)) = (smc, sat) {
        let _ = writeln!(
            md,
            "\nSMC / CHADC sat error ratio without turbulence: **{:.1}x** (paper, with its turbulence: {:.1}x).",
            smc / sat,
            2.0294 / 0.1955
        );
    }
    let _ = writeln!(
        md,
        "\nFigures (SMC, CHADC sign and CHADC sat overlaid, as the paper's Figs. 3-10):"
    );
    let _ = writeln!(
        md,
        "`s1_no_turbulence_*.png` (deterministic) and `s1_turbulence_seed1_*.png` (turbulence seed 1).\n"
    );

    let _ = writeln!(
        md,
        "## Scenario 2: CHADC against DOFL, 10 % loss of rotor 1 at {t_fail_s} s\n"
    );
    let _ = writeln!(
        md,
        "Measured from the failure on (figures `s2_*.png`, the paper's Figs. 11-13):\n"
    );
    let _ = writeln!(
        md,
        "| controller | peak abs e_x (m) | peak abs e_y (m) | lowest e_z (m) | peak abs e_h (rad) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|");
    for (res, f) in &r.scenario2 {
        let _ = writeln!(
            md,
            "| {} | {:.4} | {:.2e} | {:.4} | {:.2e} |",
            res.controller.label(),
            f.max_abs_ex_m,
            f.max_abs_ey_m,
            f.min_ez_m,
            f.max_abs_eh_rad
        );
    }
    let _ = writeln!(
        md,
        "\nThe paper (Figs. 11-12): after the failure DOFL overshoots in x and in heading (the peaks above) and CHADC \
         does not, because the failure's moments are matched disturbances that CHADC cancels; both dip in z (the \
         failure's force is mismatched); y is essentially unaffected (`d_up = 0`).\n"
    );
    md.push_str(&why_text(r));
    md
}

/// The conventions and the discussion, with the numbers it quotes taken from this run.
fn why_text(r: &PaperResults) -> String {
    let dev = r
        .deterministic
        .iter()
        .map(|d| (d.metrics.max_pos_error_norm_m / reference_value(d.controller) - 1.0).abs())
        .fold(0.0, f64::max);
    let refs: Vec<String> = REFERENCE_DETERMINISTIC
        .iter()
        .map(|(k, v)| format!("{} {v}", k.label()))
        .collect();
    let gs: Vec<String> = r
        .ground_speed
        .iter()
        .map(|(k, v)| {
            let (med, lo, hi) = stats(v);
            format!(
                "{} median {med:.3} m [{lo:.3}, {hi:.3}] against the paper's {:.3} m",
                k.label(),
                paper_value(*k)
            )
        })
        .collect();
    CONVENTIONS
        .replace("{reference_values}", &refs.join(", "))
        .replace("{reference_deviation}", &format!("{:.2} %", 100.0 * dev))
        .replace("{ground_speed_result}", &gs.join("; "))
}

const CONVENTIONS: &str = r#"## Conventions used

- Frames: the paper's inertial frame is NWU (x north, y west, z up) with a FLU body frame; Eq. 1 is the
  ZYX rotation (its printed bottom row has `+s_theta` where the ZYX product has `-s_theta`; only R's third
  column and |R| enter the model, so this typo has no effect).
- Plant: the full nonlinear model (Eq. 2 Euler-rate kinematics, Eq. 8, Eq. 9 with the gyroscopic cross
  terms), RK4 at 1 ms; the controller runs once per step and its output is held over the step. The dynamic
  extension (U1, U1' as states, u1 = [U1'', U2, U3]) lives in the controller.
- Rotors: plus layout, rotor 1 front; `U_bar = M diag(lambda) M^-1 U` (Eq. 26-27); no speed limits or lag.
- Observer: Eq. 30-32 with `L = L_d pinv(B_d)`, `d_hat(0) = 0`, forward Euler at 1 ms.
- CHADC: Eq. 43 and Eq. 53 with `sat(S/0.1)` or `sign(S)` on both surfaces; the J-dot term of Eq. 50 is
  evaluated with the estimates (`p + d_hat_phi`, ...), and `[x4 + B_d2 d_hat2; x6 + d_hat4]` is a stacked
  4-vector; Eq. 44's `J_2` is `J_b`.
- SMC: the same laws with every estimate zero and `sign`. DOFL (the paper's ref. [16] is not given):
  the CHADC law with c = (8, 12, 6), k_p = 2, c_h = 2, k_h = 2, no switching term, observer poles at -1.
- Wind: mean (-6, -6, -2) m/s from t = 0, 1-cos gusts to (-12, -12, -4) over 20-40 s and back over 60-80 s
  (Eq. 19). Turbulence: Eq. 20-22 with z in metres (clamped >= 1 m), W20 = 15 m/s, each filter driven by
  its own zero-order-held white noise (Ts = 0.1 s, variance pi/Ts, so the output RMS is sigma);
  V = airspeed relative to the mean wind, floored at 1 m/s. Drag: Eq. 23-25, rho = 1.2, Cd = (0.3, 0.3, 0.5),
  A_b = (0.1, 0.1, 0.2) m^2.
- Scenario 2: the vehicle starts at rest at 10 m with U1 = m g (all-zero initial states are singular, Eq. 55);
  drag and turbulence off; observer gains all 1 in both controllers.

## Where and why the results differ from the paper

- **Without turbulence the numbers agree with an independent implementation of these conventions**
  ({reference_values} m: values given with the project's acceptance criteria, not computed here) to within
  {reference_deviation}; the ordering and the roughly tenfold gap between SMC and CHADC are the paper's.
- **With turbulence our CHADC errors are several times the paper's 0.19 m.** The paper's turbulence cannot
  be pinned down from its text: the sentence giving W20 is garbled, it does not state the noise power or
  sample time of its band-limited white noise, and its V is "the quadrotor speed". With the standard
  W20 = 15 m/s and V = airspeed (about 9-17 m/s in this wind), sigma_u = 2.9 m/s turbulence with
  a bandwidth of about V/L_u = 0.1-0.2 rad/s at 10 m reaches the vehicle, and the observer (l_d1 = 1 rad/s)
  only partly follows it. Reading V literally as the ground speed of a hovering vehicle (floored at 0.1 m/s)
  makes the turbulence almost frozen (time constant L/V of minutes), which the observer cancels: the last
  column of the table shows what this reading gives: {ground_speed_result}. We keep
  the airspeed reading as the default because it is the physical one (docs/design.md 2.9); `speed_reference =
  "ground_speed"` in a scenario file selects the other.
- The paper's numbers are from single runs of one unstated noise realisation; ours are medians over seeds.
"#;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::Recording;
    use crate::runner::batch::{BatchResult, Metrics};

    fn det(k: ControllerKind, max_m: f64) -> BatchResult {
        BatchResult {
            scenario: Scenario::default(),
            controller: k,
            seed: 1,
            steps: 1,
            wall_s: 1.0,
            metrics: Metrics {
                max_pos_error_norm_m: max_m,
                ok: true,
                ..Metrics::default()
            },
            recording: Recording::default(),
        }
    }

    /// The discussion quotes this run's numbers, not fixed prose: a worse run says so.
    #[test]
    fn the_discussion_quotes_the_run_s_own_deviation_and_ground_speed_medians() {
        let r = PaperResults {
            deterministic: vec![
                det(ControllerKind::Smc, 1.913),
                det(ControllerKind::ChadcSign, 0.148),
                det(ControllerKind::ChadcSat, 0.147 * 1.1),
            ],
            turbulent: vec![],
            ground_speed: vec![(ControllerKind::ChadcSat, vec![0.3, 0.1, 0.2])],
            scenario2: vec![],
            files: vec![],
        };
        let t = why_text(&r);
        assert!(
            t.contains("to within\n  10.00 %") || t.contains("to within 10.00 %"),
            "{t}"
        );
        assert!(
            t.contains("CHADC sat median 0.200 m [0.100, 0.300] against the paper's 0.196 m"),
            "{t}"
        );
        assert!(!t.contains('{'), "every placeholder filled: {t}");
    }
}
