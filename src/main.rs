//! The `chadc-sitl` command line: a thin layer over the library (arguments in, progress and
//! messages out; what each command does lives in `report::sim`, `paper`, `sweep`, `bench` and
//! `runner`).

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Result;
use clap::{Parser, Subcommand};

use chadc_sitl::config::{Override, Scenario};
use chadc_sitl::control::ControllerKind;
use chadc_sitl::report::recording::Decimation;
use chadc_sitl::report::sim::{self, SimRequest};
use chadc_sitl::sweep::{self, Shard, Spec, SweepOptions};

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
    /// Fly one scenario headless, as fast as possible; write summary.json, timeseries.csv, the
    /// resolved scenario and plots.
    Sim(SimArgs),
    /// Run every experiment of the paper's section 4 and write figures, runs.csv and report.md.
    Paper(PaperArgs),
    /// Run a sweep (scenarios x controllers x seeds x any field) on every core; or merge shards.
    Sweep(SweepArgs),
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
    /// Set a scenario field, e.g. --set run.duration_s=20 (repeatable, applied in order).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = Override::parse_cli)]
    sets: Vec<Override>,
    /// Output directory.
    #[arg(long, default_value = "out/sim")]
    out: PathBuf,
    /// Rows per simulated second in timeseries.csv.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
    /// How the CSV thins the steps to --rate.
    #[arg(long, value_enum, default_value_t = Decimation::Sample)]
    decimate: Decimation,
    /// Do not draw the PNG plots.
    #[arg(long)]
    no_plots: bool,
    /// What the controller flies on: truth (the scenario's default) or estimated (the
    /// navigation estimator on the simulated sensors; docs/nav.md). Same as
    /// --set nav.source=estimated.
    #[arg(long, value_parser = ["truth", "estimated"])]
    nav: Option<String>,
}

#[derive(clap::Args)]
struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "out/paper")]
    out: PathBuf,
    /// Turbulence seeds per controller in scenario 1.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Directory of the paper's scenario files (default: mission/paper if it is here, else the
    /// copies compiled in).
    #[arg(long)]
    scenario_dir: Option<PathBuf>,
    /// Set a field of every scenario, e.g. --set run.duration_s=50 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = Override::parse_cli)]
    sets: Vec<Override>,
    /// Threads (default: every core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
}

#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SweepArgs {
    #[command(subcommand)]
    action: Option<SweepAction>,
    /// Sweep specification (TOML), e.g. mission/sweeps/paper-mc.toml.
    #[arg(required = true)]
    spec: Option<PathBuf>,
    /// Output directory (a sweep stopped part-way resumes there).
    #[arg(long, default_value = "out/sweep")]
    out: PathBuf,
    /// Threads (default: every core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Run only slice K of N (every N-th run from run K-1), for a cluster's job array.
    #[arg(long, value_name = "K/N", value_parser = Shard::parse)]
    shard: Option<Shard>,
    /// Set a field of every scenario, e.g. --set run.duration_s=50 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE", value_parser = Override::parse_cli)]
    sets: Vec<Override>,
    /// Keep each run's time series as Parquet (series/run-NNNNNN.parquet).
    #[arg(long)]
    keep_series: bool,
    /// Rows per simulated second of the kept series.
    #[arg(long, default_value_t = 100.0)]
    rate: f64,
}

#[derive(Subcommand)]
enum SweepAction {
    /// Join finished shard directories into the outputs of one unsharded run.
    Merge(MergeArgs),
}

#[derive(clap::Args)]
struct MergeArgs {
    /// Shard output directories.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output directory of the merged sweep.
    #[arg(long)]
    out: PathBuf,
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

fn progress_bar(len: u64, template: &str, msg: &str) -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        let pb = indicatif::ProgressBar::new(len);
        pb.set_style(
            indicatif::ProgressStyle::with_template(template)
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        pb.set_message(msg.to_string());
        pb
    } else {
        indicatif::ProgressBar::hidden()
    }
}

fn cmd_sim(a: SimArgs) -> Result<()> {
    let mut sets = a.sets.clone();
    if let Some(n) = &a.nav {
        sets.push(Override::parse_cli(&format!("nav.source={n}")).map_err(anyhow::Error::msg)?);
    }
    let a = SimArgs { sets, ..a };
    let scenario = Scenario::load_with(&a.scenario, &a.sets)?;
    if let Some(note) = sim::rate_note(a.rate, scenario.run.dt_s) {
        eprintln!("note: {note}");
    }
    let pb = progress_bar(
        1000,
        "{msg} [{bar:40}] {percent}% ({elapsed}, ETA {eta})",
        &format!("sim {}", a.scenario.display()),
    );
    let req = SimRequest {
        scenario: &scenario,
        overrides: a.sets.iter().map(|o| o.origin.clone()).collect(),
        controller: a.controller,
        seed: a.seed,
        out: &a.out,
        rate_hz: a.rate,
        decimation: a.decimate,
        plots: !a.no_plots,
    };
    let outcome = sim::run(&req, |f| pb.set_position((f * 1000.0) as u64))?;
    pb.finish_and_clear();
    print!("{}", outcome.render(&a.out));
    if let Some(why) = outcome.not_ok_reason() {
        anyhow::bail!(
            "the run did not stay under control: {why}; outputs are in {}",
            a.out.display()
        );
    }
    Ok(())
}

fn cmd_paper(a: PaperArgs) -> Result<()> {
    if !(1..=chadc_sitl::paper::MAX_SEEDS).contains(&a.seeds) {
        anyhow::bail!(
            "--seeds must be in 1..={} (6 runs of 100 s per seed), got {}",
            chadc_sitl::paper::MAX_SEEDS,
            a.seeds
        );
    }
    let total = 3 + 3 * a.seeds * 2 + 2;
    let pb = progress_bar(
        total,
        "{msg} [{bar:40}] {pos}/{len} runs ({elapsed}, ETA {eta})",
        "paper",
    );
    let tty = std::io::stderr().is_terminal();
    let opts = chadc_sitl::paper::PaperOptions {
        out: a.out.clone(),
        seeds: a.seeds,
        scenario_dir: a.scenario_dir,
        sets: a.sets,
        jobs: a.jobs,
    };
    let results = chadc_sitl::paper::run_all(&opts, |msg| {
        if tty {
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
        "{} files (figures, runs.csv, report.md) and runs/ in {}; scenarios from {}",
        results.files.len(),
        a.out.display(),
        results.provenance.source
    );
    Ok(())
}

/// Non-terminal progress: a line at every tenth of the runs, with the time left at this pace.
struct TextProgress {
    start: Instant,
    next_tenth: usize,
}

impl TextProgress {
    fn report(&mut self, done: usize, pending: usize) {
        if pending == 0 || done * 10 < self.next_tenth * pending {
            return;
        }
        self.next_tenth = done * 10 / pending + 1;
        let elapsed = self.start.elapsed().as_secs_f64();
        let eta = elapsed / done as f64 * (pending - done) as f64;
        eprintln!(
            "sweep: {done}/{pending} runs ({}%), {elapsed:.0} s elapsed, ETA {eta:.0} s",
            done * 100 / pending
        );
    }
}

fn cmd_sweep(a: SweepArgs) -> Result<()> {
    if let Some(SweepAction::Merge(m)) = a.action {
        let r = sweep::merge(&m.dirs, &m.out)?;
        println!(
            "merged {} directories: {} runs ({} not ok) -> {}",
            m.dirs.len(),
            r.runs_in_dir,
            r.not_ok,
            m.out.display()
        );
        return Ok(());
    }
    let Some(spec_path) = a.spec else {
        anyhow::bail!("name a sweep specification, or `sweep merge DIR... --out DIR`");
    };
    if !(a.rate.is_finite() && a.rate > 0.0) {
        anyhow::bail!(
            "--rate must be a positive number of rows per second, got {}",
            a.rate
        );
    }
    let spec = Spec::load(&spec_path, &a.sets)?;
    let opts = SweepOptions {
        out: a.out.clone(),
        jobs: a.jobs,
        shard: a.shard,
        keep_series: a.keep_series,
        series_rate_hz: a.rate,
    };
    let tty = std::io::stderr().is_terminal();
    let pb = progress_bar(
        0,
        "{msg} [{bar:40}] {pos}/{len} runs ({elapsed}, ETA {eta})",
        &format!("sweep {}", spec.name),
    );
    let mut text = TextProgress {
        start: Instant::now(),
        next_tenth: 1,
    };
    let threads = sweep::pool::threads(a.jobs);
    let r = sweep::run(&spec, &opts, |p| match p {
        sweep::Progress::Started { pending, done } => {
            pb.set_length(pending as u64);
            if done > 0 {
                eprintln!(
                    "sweep: resuming in {}: {done} runs done, {pending} to go",
                    a.out.display()
                );
            } else if !tty {
                eprintln!("sweep: {pending} runs on {threads} threads");
            }
        }
        sweep::Progress::Finished { done, pending } => {
            pb.set_position(done as u64);
            if !tty {
                text.report(done, pending);
            }
        }
    })?;
    pb.finish_and_clear();
    println!(
        "sweep {}: {} runs{} ({} run now, {} done before; {} not ok) -> {}",
        spec.name,
        r.runs_in_dir,
        a.shard
            .map(|s| format!(" of {} (shard {s})", r.total_runs))
            .unwrap_or_default(),
        r.ran,
        r.skipped,
        r.not_ok,
        r.dir.display()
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
        Some(Command::Sweep(a)) => cmd_sweep(a),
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
