//! Every documented input range is safe in memory and time: at each boundary the real scenario
//! loader and headless runner either run in bounded memory (measured by a byte-counting
//! allocator, and shown not to grow with the duration) or refuse with an error naming the field.
//! Long runs are stopped early by a sink that fails after a few thousand steps: what is measured
//! is the memory a run holds once it is going, which must not depend on how long it was asked to
//! run.

use std::alloc::{GlobalAlloc, Layout, System};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use chadc_sitl::config::Scenario;
use chadc_sitl::report::figures::FigureSink;
use chadc_sitl::report::recording::{CsvWriter, Decimation};
use chadc_sitl::runner::batch::{
    self, BatchOptions, MAX_RECORDED_ROWS, MAX_STEPS, RunError, StepSink,
};
use chadc_sitl::sim::Snapshot;
use chadc_sitl::sweep::Spec;
use chadc_sitl::sweep::spec::MAX_RUNS;

/// Counts the bytes held, and the most held since the last [`reset_peak`].
struct Bytes;

static HELD: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn note(held: usize) {
    PEAK.fetch_max(held, Ordering::Relaxed);
}

unsafe impl GlobalAlloc for Bytes {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        note(HELD.fetch_add(l.size(), Ordering::Relaxed) + l.size());
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        HELD.fetch_sub(l.size(), Ordering::Relaxed);
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        if new >= l.size() {
            note(HELD.fetch_add(new - l.size(), Ordering::Relaxed) + new - l.size());
        } else {
            HELD.fetch_sub(l.size() - new, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, new) }
    }
}

#[global_allocator]
static GLOBAL: Bytes = Bytes;

/// The tests measure one at a time (the allocator counts every thread).
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Bytes held at most while `f` runs, above what was held before.
fn peak_during<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = HELD.load(Ordering::SeqCst);
    PEAK.store(before, Ordering::SeqCst);
    let r = f();
    (r, PEAK.load(Ordering::SeqCst).saturating_sub(before))
}

const MB: usize = 1 << 20;

fn scenario1() -> Scenario {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml");
    Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"))
}

fn with(text: &str) -> Result<Scenario, String> {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"),
    )
    .unwrap();
    // The overrides as `--set` gives them.
    let sets: Vec<_> = text
        .split_whitespace()
        .map(|a| chadc_sitl::config::Override::parse_cli(a).unwrap())
        .collect();
    Scenario::parse_with(&base, Path::new("scenario1.toml"), &sets).map_err(|e| e.to_string())
}

/// A sink that stops the run after `n` steps (an I/O error the runner reports).
struct StopAfter(u64);

impl StepSink for StopAfter {
    fn step(&mut self, _: &Snapshot) -> std::io::Result<()> {
        if self.0 == 0 {
            return Err(std::io::Error::other("stopped by the test"));
        }
        self.0 -= 1;
        Ok(())
    }
}

fn no_recording() -> BatchOptions {
    BatchOptions {
        record_rate_hz: 0.0,
        ..BatchOptions::default()
    }
}

/// Run `s` with the CLI's sinks (the CSV, thrown away, and the figures' envelopes) for `steps`
/// steps: the bytes held at most.
fn streamed_peak(s: &Scenario, opts: &BatchOptions, steps: u64) -> usize {
    let dt_us = (s.run.dt_s * 1e6).round() as u64;
    let (r, peak) = peak_during(|| {
        let csv =
            CsvWriter::new(std::io::sink(), "timeseries.csv", 1, Decimation::Minmax).expect("csv");
        let sinks = (csv, (FigureSink::new(dt_us), StopAfter(steps)));
        batch::run_with(s, opts, sinks, |_| {})
    });
    match r {
        Err(RunError::Sink(e)) => assert!(e.to_string().contains("stopped by the test"), "{e}"),
        Err(e) => panic!("refused: {e}"),
        Ok(_) => {}
    }
    peak
}

#[test]
fn a_1e7_s_scenario_runs_in_memory_that_does_not_grow_with_its_duration() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let short = with("run.duration_s=20").unwrap();
    let long = with("run.duration_s=1e7").unwrap();
    // The same 5 000 steps: once warmed up, the 1e7 s run holds what the 20 s run holds.
    let _ = streamed_peak(&short, &no_recording(), 5_000);
    let p_short = streamed_peak(&short, &no_recording(), 5_000);
    let p_long = streamed_peak(&long, &no_recording(), 5_000);
    println!("peak bytes over 5 000 steps: 20 s run {p_short}, 1e7 s run {p_long}");
    assert!(p_long < 16 * MB, "{p_long} bytes");
    assert!(
        p_long <= p_short + 256 * 1024,
        "the 1e7 s run holds {p_long} bytes, the 20 s run {p_short}"
    );
}

#[test]
fn the_in_memory_recording_is_capped_and_refused_past_it_naming_record_rate_hz() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let long = with("run.duration_s=1e7").unwrap();
    // The library's default keeps 100 rows/s in memory: 1e9 rows for 1e7 s (this aborted with
    // "memory allocation of 624000000624 bytes failed").
    let (r, peak) = peak_during(|| batch::run(&long, &BatchOptions::default(), |_| {}));
    let e = r.err().expect("refused").to_string();
    assert!(
        e.contains("record_rate_hz") && e.contains("run.duration_s"),
        "{e}"
    );
    assert!(peak < 4 * MB, "refusing held {peak} bytes");
    // At the boundary: MAX_RECORDED_ROWS rows at 100 Hz (every 10th step) is accepted, one more
    // refused.
    let opts = BatchOptions::default();
    let at = (MAX_RECORDED_ROWS - 1) as f64 * 0.01;
    let ok = with(&format!("run.duration_s={at}")).unwrap();
    assert_eq!(batch::check_bounds(&ok, &opts), Ok(()));
    let over = with(&format!("run.duration_s={}", at + 0.01)).unwrap();
    let e = batch::check_bounds(&over, &opts).unwrap_err();
    assert!(e.contains("record_rate_hz"), "{e}");
    // Accepted at the boundary, the recording grows with the rows kept, not by the rows it
    // may keep: a run stopped after 5 000 steps holds little.
    let p = streamed_peak(&ok, &opts, 5_000);
    assert!(p < 16 * MB, "{p} bytes");
    // Any rate: infinite records every step (refused for a long run), NaN, negative and tiny
    // keep (nearly) nothing.
    for rate in [f64::INFINITY, f64::MAX] {
        let o = BatchOptions {
            record_rate_hz: rate,
            ..BatchOptions::default()
        };
        let e = batch::check_bounds(&long, &o).unwrap_err();
        assert!(e.contains("record_rate_hz"), "{e}");
    }
    for rate in [f64::NAN, -1.0, 0.0, f64::MIN_POSITIVE, 1e-300] {
        let o = BatchOptions {
            record_rate_hz: rate,
            ..BatchOptions::default()
        };
        assert_eq!(batch::check_bounds(&long, &o), Ok(()), "rate {rate}");
        let p = streamed_peak(&long, &o, 2_000);
        assert!(p < 16 * MB, "rate {rate}: {p} bytes");
    }
}

#[test]
fn duration_and_step_boundaries_run_bounded_or_are_refused_naming_the_field() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // The loader's range: (0, 1e7] s.
    for bad in [
        "run.duration_s=0",
        "run.duration_s=-1",
        "run.duration_s=1.0000001e7",
    ] {
        let e = with(bad).unwrap_err();
        assert!(e.contains("run.duration_s"), "{bad}: {e}");
    }
    for bad in ["run.dt_s=0", "run.dt_s=0.1000001", "run.dt_s=0.0000005"] {
        let e = with(bad).unwrap_err();
        assert!(e.contains("run.dt_s"), "{bad}: {e}");
    }
    // Inside it, a duration shorter than one step is refused by the runner.
    let tiny = with("run.duration_s=1e-9 run.steady_state_from_s=0").unwrap();
    let e = batch::run(&tiny, &no_recording(), |_| {})
        .err()
        .expect("refused")
        .to_string();
    assert!(
        e.contains("run.duration_s") && e.contains("run.dt_s"),
        "{e}"
    );
    // The finest step over the longest duration is 1e13 steps (months): refused.
    let fine = with("run.dt_s=0.000001 run.duration_s=1e7").unwrap();
    let e = batch::check_bounds(&fine, &no_recording()).unwrap_err();
    assert!(
        e.contains("run.duration_s")
            && e.contains("run.dt_s")
            && e.contains(&MAX_STEPS.to_string()),
        "{e}"
    );
    // The longest accepted: 1e7 s at 1 ms (MAX_STEPS steps) and at the coarsest step; both
    // bounded once going.
    let longest = with("run.duration_s=1e7").unwrap();
    assert_eq!(batch::steps_of(&longest), MAX_STEPS);
    assert_eq!(batch::check_bounds(&longest, &no_recording()), Ok(()));
    let coarse = with("run.dt_s=0.1 run.duration_s=1e7").unwrap();
    let p = streamed_peak(&coarse, &no_recording(), 2_000);
    assert!(p < 16 * MB, "{p} bytes");
    // The finest step over a duration within the step bound runs bounded too.
    let fine_short = with("run.dt_s=0.000001 run.duration_s=100").unwrap();
    assert_eq!(batch::check_bounds(&fine_short, &no_recording()), Ok(()));
    let p = streamed_peak(&fine_short, &no_recording(), 2_000);
    assert!(p < 16 * MB, "{p} bytes");
}

#[test]
fn csv_rates_at_their_extremes_stream_in_bounded_memory() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let s = scenario1();
    for rate in [1e300, 1e6, 1e-300, f64::MIN_POSITIVE] {
        let every = batch::record_every(rate, s.run.dt_s);
        assert!(every >= 1, "{rate}");
        let (rows, peak) = peak_during(|| {
            let mut csv =
                CsvWriter::new(Vec::new(), "t.csv", every, Decimation::Sample).expect("csv");
            let snap = Snapshot::default();
            for _ in 0..3_000 {
                csv.step(&snap).unwrap();
            }
            let bytes = csv.into_inner().unwrap();
            bytes.iter().filter(|&&b| b == b'\n').count()
        });
        let want = 1 + 3_000u64.div_ceil(every) as usize;
        assert_eq!(rows, want, "rate {rate}");
        assert!(peak < 8 * MB, "rate {rate}: {peak} bytes");
    }
}

fn spec_text(seeds_last: usize, extra: &str) -> String {
    let scn = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml");
    format!(
        "name = \"bounds\"\nscenarios = [{scn:?}]\nseeds = {{ first = 1, last = {seeds_last} }}\n{extra}"
    )
}

#[test]
fn sweep_sizes_past_the_bound_are_refused_naming_the_axes_and_plans_cost_bounded_memory() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let path = PathBuf::from("bounds.toml");
    // At the bound: accepted (counted, not planned here: planning resolves every run).
    let at = Spec::parse(&spec_text(MAX_RUNS, ""), &path, &[]).unwrap();
    assert_eq!(at.len(), MAX_RUNS);
    // One more: refused before anything is planned, naming the axes and their sizes.
    let over = Spec::parse(
        &spec_text(MAX_RUNS / 2 + 1, "controllers = [\"smc\", \"chadc-sat\"]\n"),
        &path,
        &[],
    );
    let over = match over {
        Ok(s) => s,
        Err(e) => panic!("{e}"),
    };
    assert_eq!(over.len(), MAX_RUNS + 2);
    let e = over.plan().expect_err("refused").to_string();
    assert!(
        e.contains("seeds (50001)") && e.contains("controllers (2)") && e.contains("100002 runs"),
        "{e}"
    );
    // A seeds range longer than the bound is refused by itself.
    let e = Spec::parse(&spec_text(MAX_RUNS + 1, ""), &path, &[])
        .expect_err("refused")
        .to_string();
    assert!(e.contains("seeds"), "{e}");
    // A product that overflows a machine word is refused, not wrapped.
    let values: Vec<String> = (0..1000).map(|i| format!("{}.5", i)).collect();
    let axis = |k: &str| format!("\"{k}\" = [{}]\n", values.join(", "));
    let mut grid = String::from("[grid]\n");
    for k in [
        "controller.chadc.k_ps",
        "controller.chadc.k_h",
        "controller.chadc.k_hs",
        "controller.chadc.k_p",
        "wind.scale",
        "plant.mass_kg",
        "plant.iz_kgm2",
    ] {
        grid.push_str(&axis(k));
    }
    match Spec::parse(&spec_text(1, &grid), &path, &[]) {
        Ok(s) => {
            assert_eq!(s.len(), usize::MAX, "saturated");
            let e = s.plan().expect_err("refused").to_string();
            assert!(e.contains("more than 2^64") && e.contains("grid."), "{e}");
        }
        // A key the scenario lacks is refused by name, before any product is taken.
        Err(e) => panic!("{e}"),
    }
    // Planning costs a bounded amount per run: 2 000 runs measured, extrapolated to the bound.
    let small = Spec::parse(&spec_text(2_000, ""), &path, &[]).unwrap();
    let (plan, peak) = peak_during(|| small.plan().map(|p| p.len()));
    assert_eq!(plan.ok(), Some(2_000));
    let per_run = peak / 2_000;
    println!(
        "sweep plan: {per_run} bytes per run, {} MB at MAX_RUNS",
        per_run * MAX_RUNS / MB
    );
    assert!(
        per_run * MAX_RUNS < 1536 * MB,
        "{per_run} bytes per run: {} MB at {MAX_RUNS} runs",
        per_run * MAX_RUNS / MB
    );
}

#[test]
fn paper_seeds_past_the_bound_are_refused_naming_the_flag() {
    for (seeds, ok) in [
        ("0", false),
        ("10001", false),
        ("18446744073709551615", false),
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_chadc-sitl"))
            .args(["paper", "--seeds", seeds, "--out"])
            .arg(std::env::temp_dir().join(format!("chadc-bounds-paper-{}", std::process::id())))
            .output()
            .unwrap();
        assert_eq!(o.status.success(), ok, "{seeds}");
        assert_eq!(o.status.code(), Some(2), "--seeds {seeds}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains("--seeds") && err.contains("10000"), "{err}");
    }
}
