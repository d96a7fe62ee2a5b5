//! Follow-me along a straight line, headless (`chadc_sitl::runner::follow_line`): the scenario
//! of PX4's straight-line follow test, on the truth and on the estimate, for a few seeds. Prints,
//! per run and follow angle, the largest error of the vehicle's offset to the target (north,
//! east) against the one the angle asks for, the largest follow-setpoint error and the largest
//! distance of the vehicle from its setpoint.
//!
//! `cargo run --release --example follow_straight -- [--velocity] [--noise FILE] [SEED ...]`
//! (default seeds 1..8). `--velocity` reports the target's velocity too. `--noise FILE` takes
//! the position noise of the target's k-th move from line k of FILE (three numbers, m), as a
//! client drawing it from a generator seeded with k would send it, and delays each report by up
//! to 60 ms more, as a client's loop does; the seed then picks the delays. PX4's test draws its
//! noise so; `python3 -c 'import random; [print(*(random.Random(k).gauss(0, 1) for _ in "xyz"))
//! for k in range(80)]'` writes that table.

use chadc_sitl::nav::NavSource;
use chadc_sitl::runner::follow_line::{FollowLineSpec, measure};

fn main() {
    let mut seeds: Vec<u64> = Vec::new();
    let mut with_velocity = false;
    let mut table: Option<Vec<[f64; 3]>> = None;
    let mut args = std::env::args().skip(1);
    let fail = |msg: String| -> ! {
        eprintln!("follow_straight: {msg}");
        std::process::exit(2)
    };
    while let Some(a) = args.next() {
        if a == "--velocity" {
            with_velocity = true;
        } else if a == "--noise" {
            let path = args
                .next()
                .unwrap_or_else(|| fail("--noise needs a file".into()));
            let text = std::fs::read_to_string(&path)
                .unwrap_or_else(|e| fail(format!("--noise {path:?}: {e}")));
            let mut rows = Vec::new();
            for (k, l) in text.lines().enumerate() {
                let v: Result<Vec<f64>, _> = l.split_whitespace().map(str::parse).collect();
                match v {
                    Ok(v) if v.len() == 3 => rows.push([v[0], v[1], v[2]]),
                    _ => fail(format!(
                        "--noise {path:?} line {}: want three numbers",
                        k + 1
                    )),
                }
            }
            if rows.is_empty() {
                fail(format!("--noise {path:?}: no rows"));
            }
            table = Some(rows);
        } else {
            match a.parse() {
                Ok(s) => seeds.push(s),
                Err(e) => fail(format!("{a:?} is not a seed: {e}")),
            }
        }
    }
    if seeds.is_empty() {
        seeds = (1..=8).collect();
    }
    println!(
        "source    seed  angle: worst |offset error| north east (m)  | setpoint, tracking error (m); FAIL: 11 m or more (PX4's tolerance)"
    );
    for (name, nav) in [
        ("truth", NavSource::Truth),
        ("estimate", NavSource::Estimated),
    ] {
        for &seed in &seeds {
            let spec = FollowLineSpec {
                with_velocity,
                jitter_ms: if table.is_some() { 60 } else { 0 },
                noise_table: table.clone(),
                ..FollowLineSpec::new(nav, seed)
            };
            let r = measure(&spec).unwrap_or_else(|e| fail(format!("seed {seed}: {e}")));
            let cells: Vec<String> = r
                .angles
                .iter()
                .map(|a| {
                    format!(
                        "{:>5.0}: {:5.1} {:5.1}",
                        a.angle_deg, a.worst_north_m, a.worst_east_m
                    )
                })
                .collect();
            println!(
                "{name:<9} {seed:>4}  {}  | {:4.1} {:4.1}{}",
                cells.join("  |"),
                r.setpoint_err_m,
                r.tracking_err_m,
                if r.worst_m() >= 11.0 { "  FAIL" } else { "" }
            );
        }
    }
}
