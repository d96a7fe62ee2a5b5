//! The `chadc-sitl` command line: a thin layer over the library.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

use chadc_sitl::config::Scenario;
use chadc_sitl::control::ControllerKind;
use chadc_sitl::report::{Summary, figures};
use chadc_sitl::runner::batch::{self, BatchOptions};

#[derive(Parser)]
#[command(
    name = "chadc-sitl",
    version,
    about = "A MAVLink SITL quadrotor flown by CHADC (disturbance observer + sliding mode control)"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Fly one scenario headless, as fast as possible; write summary.json, timeseries.csv and plots.
    Sim(SimArgs),
    /// Run every experiment of the paper's section 4 and write figures and report.md.
    Paper(PaperArgs),
    /// Benchmark: closed-loop steps/s and real-time factor for scenario 1, plant-only steps/s.
    Bench(BenchArgs),
    /// Fly the live vehicle over MAVLink (also the default with no subcommand).
    Run(Box<chadc_sitl::runner::RunArgs>),
}

#[derive(clap::Args)]
struct SimArgs {
    /// Scenario file (TOML), e.g. mission/paper/scenario1.toml.
    scenario: PathBuf,
    /// Controller (default: the scenario's).
    #[arg(long, value_parser = controller_arg())]
    controller: Option<ControllerKind>,
    /// Seed of every random source (default: the scenario's).
    #[arg(long)]
    seed: Option<u64>,
    /// Output directory.
    #[arg(long, default_value = "out/sim")]
    out: PathBuf,
    /// Rows per simulated second in timeseries.csv.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// Do not draw the PNG plots.
    #[arg(long)]
    no_plots: bool,
}

#[derive(clap::Args)]
struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "out/paper")]
    out: PathBuf,
    /// Turbulence seeds per controller in scenario 1.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Repetitions (the median is reported), 1 to 1000.
    #[arg(long, default_value_t = 7, value_parser = clap::value_parser!(u64).range(1..=1000))]
    runs: u64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// `--controller`: a law's name from the list of laws (`--help` shows them).
fn controller_arg() -> impl clap::builder::TypedValueParser<Value = ControllerKind> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(ControllerKind::NAMES)
        .try_map(|s| s.parse::<ControllerKind>())
}

fn progress_bar(len: u64, msg: &str) -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        let pb = indicatif::ProgressBar::new(len);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {percent}% ({elapsed})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb.set_message(msg.to_string());
        pb
    } else {
        indicatif::ProgressBar::hidden()
    }
}

fn cmd_sim(a: SimArgs) -> Result<()> {
    if !(a.rate.is_finite() && a.rate > 0.0) {
        anyhow::bail!(
            "--rate must be a positive number of rows per second, got {}",
            a.rate
        );
    }
    let scenario = Scenario::load(&a.scenario)?;
    let every = batch::record_every(a.rate, scenario.run.dt_s);
    let rate_hz = 1.0 / (every as f64 * scenario.run.dt_s);
    if (rate_hz - a.rate).abs() > 1e-9 * a.rate {
        eprintln!(
            "note: --rate {} Hz is not a whole number of {} s steps: recording every {every} step(s), {rate_hz:.6} Hz",
            a.rate, scenario.run.dt_s
        );
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create output directory {}", a.out.display()))?;
    let pb = progress_bar(1000, &format!("sim {}", a.scenario.display()));
    let opts = BatchOptions {
        controller: a.controller,
        seed: a.seed,
        record_rate_hz: a.rate,
    };
    let (r, mission) = if scenario.mission.is_some() {
        let (r, m) = chadc_sitl::runner::mission_batch::run(&scenario, &opts, |f| {
            pb.set_position((f * 1000.0) as u64)
        })?;
        (r, Some(m))
    } else {
        (
            batch::run(&scenario, &opts, |f| pb.set_position((f * 1000.0) as u64))?,
            None,
        )
    };
    pb.finish_and_clear();
    let csv_path = a.out.join("timeseries.csv");
    let f = std::fs::File::create(&csv_path)
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    r.recording
        .write_csv(std::io::BufWriter::new(f))
        .with_context(|| format!("cannot write {}", csv_path.display()))?;
    let mut summary = Summary::of(&r);
    summary.mission = mission.clone();
    let json_path = a.out.join("summary.json");
    std::fs::write(&json_path, serde_json::to_string_pretty(&summary)? + "\n")
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    if !a.no_plots {
        let runs = [figures::Run {
            label: r.controller.label().to_string(),
            recording: &r.recording,
        }];
        figures::draw_all(
            &a.out,
            "",
            &format!("{} ({})", r.scenario.run.name, r.controller.label()),
            &runs,
        )?;
    }
    println!(
        "{} with {}: max steady-state error norm {:.4} m (t >= {} s), {} steps in {:.3} s ({:.0}x real time) -> {}",
        r.scenario.run.name,
        r.controller,
        r.metrics.max_pos_error_norm_m,
        r.metrics.steady_state_from_s,
        r.steps,
        r.wall_s,
        r.realtime_factor(),
        a.out.display()
    );
    if let Some(m) = &mission {
        println!(
            "mission {}: {} items, {}",
            m.file,
            m.items,
            if m.completed {
                "completed"
            } else {
                "NOT completed"
            }
        );
        println!("  leg  to item  t start (s)  t end (s)  max |p - p_d| (m)  rms (m)  reached");
        for (i, l) in m.legs.iter().enumerate() {
            println!(
                "  {:>3}  {:>7}  {:>11.1}  {:>9.1}  {:>17.3}  {:>7.3}  {}",
                i + 1,
                l.to_seq,
                l.t_start_s,
                l.t_end_s,
                l.max_tracking_error_m,
                l.rms_tracking_error_m,
                if l.reached { "yes" } else { "no (stalled)" }
            );
        }
    }
    if !r.metrics.ok {
        let m = &r.metrics;
        let mut why = Vec::new();
        if m.control_errors > 0 {
            why.push(format!(
                "the control law was singular on {} of {} steps",
                m.control_errors, r.steps
            ));
        }
        if m.max_tilt_rad >= std::f64::consts::FRAC_PI_2 {
            why.push(format!("it tilted to {:.2} rad", m.max_tilt_rad));
        }
        if mission.as_ref().is_some_and(|m| !m.completed) {
            why.push("the mission did not complete".into());
        }
        if why.is_empty() {
            why.push("it diverged or crashed".into());
        }
        anyhow::bail!(
            "the run did not stay under control: {}; outputs are in {}",
            why.join(", "),
            a.out.display()
        );
    }
    Ok(())
}

fn cmd_paper(a: PaperArgs) -> Result<()> {
    if a.seeds == 0 {
        anyhow::bail!("--seeds must be at least 1");
    }
    let total = 3 + 3 * a.seeds * 2 + 2;
    let pb = progress_bar(total, "paper");
    let stderr_is_tty = std::io::stderr().is_terminal();
    let results = chadc_sitl::paper::run_all(&a.out, a.seeds, |msg| {
        if stderr_is_tty {
            pb.set_message(msg.to_string());
            pb.inc(1);
        } else {
            eprintln!("paper: {msg}");
        }
    })?;
    pb.finish_and_clear();
    for d in &results.deterministic {
        println!(
            "scenario 1 without turbulence, {:<10}: {:.4} m",
            d.controller.label(),
            d.metrics.max_pos_error_norm_m
        );
    }
    println!(
        "{} figures and report.md in {}",
        results.files.len(),
        a.out.display()
    );
    Ok(())
}

fn cmd_bench(a: BenchArgs) -> Result<()> {
    let r = chadc_sitl::bench::run(a.runs as usize)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        println!(
            "scenario 1 closed loop (RK4 + CHADC-sat + turbulence + drag, 1 kHz), median of {} runs:",
            r.runs
        );
        println!(
            "  {:.0} steps/s, {:.0} ns/step, real-time factor {:.0}x (min {:.0}x)",
            r.closed_loop_steps_per_s_median,
            r.closed_loop_ns_per_step_median,
            r.closed_loop_realtime_factor_median,
            r.closed_loop_realtime_factor_min
        );
        println!(
            "plant only (RK4 + drag): {:.0} steps/s, {:.0} ns/step",
            r.plant_only_steps_per_s_median, r.plant_only_ns_per_step_median
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Sim(a)) => cmd_sim(a),
        Some(Command::Paper(a)) => cmd_paper(a),
        Some(Command::Bench(a)) => cmd_bench(a),
        Some(Command::Run(a)) => chadc_sitl::runner::run(*a),
        None => chadc_sitl::runner::run(chadc_sitl::runner::RunArgs::default()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("chadc-sitl: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
