//! The command line as a user meets it: the real binary, its files and its errors.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chadc-sitl"))
}

/// `chadc-sitl sim SCENARIO --no-plots --out OUT`, run to its end.
fn sim_no_plots(scenario: &Path, out: &Path) -> std::process::Output {
    bin()
        .arg("sim")
        .arg(scenario)
        .args(["--no-plots", "--out"])
        .arg(out)
        .output()
        .unwrap()
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("chadc-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn sim_writes_the_documented_output_contract() {
    let out = tmpdir("sim");
    let dir = tmpdir("scn");
    let scn = dir.join("short.toml");
    // The paper's scenario 1, shortened to 12 s.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml"),
    )
    .unwrap();
    std::fs::write(
        &scn,
        text.replace("duration_s = 100.0", "duration_s = 12.0"),
    )
    .unwrap();
    let o = bin()
        .args(["sim"])
        .arg(&scn)
        .args([
            "--controller",
            "smc",
            "--seed",
            "5",
            "--rate",
            "50",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"], "paper-scenario-1");
    assert_eq!(summary["controller"], "smc");
    assert_eq!(summary["seed"], 5);
    assert_eq!(summary["dt_s"], 0.001);
    assert_eq!(summary["duration_s"], 12.0);
    assert_eq!(summary["steps"], 12_000);
    assert!(summary["wall_s"].as_f64().unwrap() > 0.0);
    assert!(summary["realtime_factor"].as_f64().unwrap() > 1.0);
    let metric = summary["metrics"]["max_pos_error_norm_m"].as_f64().unwrap();
    assert!(metric > 0.1 && metric < 10.0, "{metric}");
    assert_eq!(summary["metrics"]["steady_state_from_s"], 10.0);
    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let required = "t,x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,U1,U2,U3,U4,wind_x,wind_y,wind_z";
    assert_eq!(header[..20].join(","), required);
    for col in ["d_x", "dhat_x", "d_r", "dhat_r", "S_px", "S_h"] {
        assert!(header.contains(&col), "{col}");
    }
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 600, "12 s at 50 Hz from t = 0");
    assert_eq!(rows[0][0], 0.0);
    assert!((rows[1][0] - 0.02).abs() < 1e-12);
    assert!(rows.iter().all(|r| r.len() == header.len()));
    // Initial state from the scenario, paper frame.
    assert_eq!(&rows[0][1..4], &[1.0, 1.0, 11.0]);
    for png in [
        "position_error.png",
        "euler_angles.png",
        "control_inputs.png",
        "drag_disturbance.png",
        "failure_disturbance.png",
    ] {
        let bytes = std::fs::read(out.join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
    // SMC has no observer: its "estimation error" would be the disturbance itself, so no such figure.
    assert!(!out.join("observer_error_forces.png").exists());
}

#[test]
fn a_misspelt_field_is_named_with_the_file_and_exit_code_2() {
    let dir = tmpdir("bad");
    let scn = dir.join("bad.toml");
    std::fs::write(&scn, "[run]\nduration_s = 1.0\n\n[drag]\nenabeld = true\n").unwrap();
    let o = sim_no_plots(&scn, &dir.join("o"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("enabeld") && err.contains("enabled"),
        "{err}"
    );
    let o = bin().args(["sim", "/nonexistent/x.toml"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("/nonexistent/x.toml"));
    let o = bin()
        .args(["sim", "x.toml", "--controller", "pid"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("chadc-sat"));
}

#[test]
fn a_run_that_loses_control_writes_its_outputs_exits_nonzero_and_says_why() {
    let dir = tmpdir("lost");
    let scn = dir.join("coarse.toml");
    // Scenario 1 at a 50 ms step: allowed, but far too coarse for the law, which goes singular
    // and flips the vehicle.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1-no-turbulence.toml"),
    )
    .unwrap();
    assert!(text.contains("dt_s = 0.001") && text.contains("duration_s = 100.0"));
    let text = text
        .replace("dt_s = 0.001", "dt_s = 0.05")
        .replace("duration_s = 100.0", "duration_s = 30.0");
    std::fs::write(&scn, text).unwrap();
    let out = dir.join("o");
    let o = sim_no_plots(&scn, &out);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("did not stay under control") && err.contains("singular on"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["metrics"]["ok"], false);
    assert!(summary["metrics"]["control_errors"].as_u64().unwrap() > 0);
}

#[test]
fn a_metric_window_after_the_end_of_the_run_is_refused() {
    let dir = tmpdir("window");
    let scn = dir.join("late.toml");
    std::fs::write(
        &scn,
        "[run]\nduration_s = 5.0\nsteady_state_from_s = 10.0\n",
    )
    .unwrap();
    let o = sim_no_plots(&scn, &dir.join("o"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("late.toml") && err.contains("steady_state_from_s"),
        "{err}"
    );
}

/// The README's parameter table is `run --print-params`, so it cannot drift from the binary.
#[test]
fn the_readme_parameter_table_is_the_binary_s() {
    let o = bin().args(["run", "--print-params"]).output().unwrap();
    assert!(o.status.success());
    let table = String::from_utf8(o.stdout).unwrap();
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    assert!(table.lines().count() > 40, "{table}");
    assert!(
        readme.contains(table.trim()),
        "README.md's parameter table differs from `chadc-sitl run --print-params`; paste the new one"
    );
}

/// The CSV time column is the microsecond clock printed exactly, no cell is `-0`, and the
/// resolved scenario beside the outputs is what ran: its SHA-256 is in summary.json, and running
/// it again gives the same metric, bit for bit.
#[test]
fn sim_records_exact_times_and_a_resolved_scenario_that_reruns_identically() {
    let out = tmpdir("resolved");
    let scn = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml");
    let o = bin()
        .arg("sim")
        .arg(&scn)
        .args([
            "--set",
            "run.duration_s=12",
            "--set",
            "controller.kind=smc",
            "--set",
            "controller.chadc.k_ps=60",
            "--rate",
            "20",
            "--no-plots",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["controller"], "smc");
    assert_eq!(summary["duration_s"], 12.0);
    assert_eq!(summary["overrides"][2], "--set controller.chadc.k_ps=60");
    let resolved = out.join(summary["scenario_resolved"].as_str().unwrap());
    let text = std::fs::read_to_string(&resolved).unwrap();
    assert!(text.contains("k_ps = 60.0"), "{text}");
    assert_eq!(
        summary["scenario_sha256"].as_str().unwrap(),
        chadc_sitl::config::sha256_hex(text.as_bytes())
    );
    assert_eq!(summary["crate_version"], env!("CARGO_PKG_VERSION"));

    let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
    let times: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap())
        .collect();
    assert_eq!(times.len(), 240);
    for (k, t) in times.iter().enumerate() {
        // k / 20 s written as its shortest decimal: 0, 0.05, 0.1, ...
        assert_eq!(t.parse::<f64>().unwrap(), k as f64 / 20.0, "{t}");
        assert!(t.len() <= 5, "float noise in the time column: {t}");
    }
    assert!(
        !csv.lines().any(|l| l.split(',').any(|c| c == "-0")),
        "a -0 cell"
    );

    let again = tmpdir("resolved-again");
    let o = bin()
        .arg("sim")
        .arg(&resolved)
        .args(["--no-plots", "--out"])
        .arg(&again)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(again.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(s2["scenario_sha256"], summary["scenario_sha256"]);
    assert_eq!(
        s2["metrics"]["max_pos_error_norm_m"],
        summary["metrics"]["max_pos_error_norm_m"]
    );
}

/// Every shipped scenario runs far past its written duration with `--set` and a slow rate
/// (the recording is streamed, so nothing grows with the duration).
#[test]
fn every_shipped_scenario_runs_long_with_set_and_rate_1() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission");
    let mut files: Vec<PathBuf> = ["", "paper"]
        .iter()
        .flat_map(|d| std::fs::read_dir(root.join(d)).unwrap())
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 4, "{files:?}");
    for f in files {
        let out = tmpdir(&format!(
            "long-{}",
            f.file_stem().unwrap().to_string_lossy()
        ));
        let o = bin()
            .arg("sim")
            .arg(&f)
            .args([
                "--set",
                "run.duration_s=300",
                "--rate",
                "1",
                "--no-plots",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        // A run may end not ok (exit 2 with outputs), but it runs and writes its rows.
        assert!(
            o.status.success() || String::from_utf8_lossy(&o.stderr).contains("outputs are in"),
            "{}: {}",
            f.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let csv = std::fs::read_to_string(out.join("timeseries.csv")).unwrap();
        let rows = csv.lines().count() - 1;
        let mission = f.to_string_lossy().contains("square");
        assert!(
            if mission { rows > 10 } else { rows == 300 },
            "{}: {rows} rows",
            f.display()
        );
        let last = csv.lines().last().unwrap().split(',').next().unwrap();
        assert!(!last.contains('.'), "whole seconds at 1 Hz: {last}");
    }
}

#[test]
fn an_empty_scenario_file_and_out_of_range_values_are_refused_with_their_place() {
    let dir = tmpdir("empty");
    let scn = dir.join("empty.toml");
    std::fs::write(&scn, "# a comment and nothing else\n").unwrap();
    let o = sim_no_plots(&scn, &dir.join("o"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("empty.toml") && err.contains("sets nothing"),
        "{err}"
    );
    assert!(!dir.join("o").join("summary.json").exists());
    let scn = dir.join("range.toml");
    std::fs::write(
        &scn,
        "[run]\nname = \"r\"\n\n[[failure]]\nt_s = 1.0\nrotors = [1]\neffectiveness = 1.5\n",
    )
    .unwrap();
    let o = sim_no_plots(&scn, &dir.join("o"));
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("range.toml: in [failure], line 7: failure[0].effectiveness"),
        "{err}"
    );
    let o = bin()
        .args(["sim"])
        .arg(&scn)
        .args([
            "--set",
            "failure[0].effectiveness=0.5",
            "--set",
            "plant.mass_kg=-2",
        ])
        .arg("--no-plots")
        .arg("--out")
        .arg(dir.join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("in [plant], set by --set plant.mass_kg=-2: plant.mass_kg"),
        "{err}"
    );
}

/// `paper` reads its scenarios when it runs (an edited copy in --scenario-dir is what runs),
/// applies --set to each, and leaves every run's summary.json, resolved scenario and a runs.csv
/// row with its SHA-256.
#[test]
fn paper_reads_its_scenarios_at_run_time_and_leaves_every_run_auditable() {
    let dir = tmpdir("paper-scn");
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper");
    for f in [
        "scenario1.toml",
        "scenario1-no-turbulence.toml",
        "scenario2.toml",
    ] {
        let text = std::fs::read_to_string(src.join(f)).unwrap();
        let text = text.replace(
            "name = \"paper-scenario-1-no-turbulence\"",
            "name = \"edited-s1\"",
        );
        std::fs::write(dir.join(f), text).unwrap();
    }
    let out = tmpdir("paper-out");
    let o = bin()
        .args(["paper", "--seeds", "2", "--scenario-dir"])
        .arg(&dir)
        .args(["--set", "run.duration_s=15", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = std::fs::read_to_string(out.join("runs.csv")).unwrap();
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|c| *c == n).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 3 + 3 * 2 * 2 + 2);
    assert!(rows.iter().any(|r| r[col("scenario")] == "edited-s1"));
    for r in &rows {
        let summary_path = out.join(r[col("summary")]);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary_path).unwrap()).unwrap();
        assert_eq!(summary["duration_s"], 15.0);
        assert_eq!(summary["controller"], r[col("controller")]);
        let resolved = std::fs::read(
            summary_path
                .parent()
                .unwrap()
                .join(summary["scenario_resolved"].as_str().unwrap()),
        )
        .unwrap();
        assert_eq!(
            chadc_sitl::config::sha256_hex(&resolved),
            r[col("scenario_sha256")]
        );
        assert_eq!(summary["scenario_sha256"], r[col("scenario_sha256")]);
    }
    let seeds: Vec<&str> = rows
        .iter()
        .filter(|r| r[col("experiment")] == "s1-turbulence" && r[col("controller")] == "smc")
        .map(|r| r[col("seed")])
        .collect();
    assert_eq!(seeds, ["1", "2"]);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains(&dir.display().to_string()) && report.contains("--set run.duration_s=15"),
        "{report}"
    );
    assert!(out.join("s1_turbulence_position_error.png").exists());
}

/// `run` flies on the estimate by default (SIM_NAV_SRC 1) and `--nav truth` on the true state,
/// as its start-up line says; a bad `--nav` is refused naming the values.
#[test]
fn run_flies_on_the_estimate_unless_told_truth() {
    let started = |nav: Option<&str>| {
        let mut c = bin();
        c.args(["run", "--no-tlog", "--duration", "0.2", "--speed", "10"])
            .args(["--gcs-local", "127.0.0.1:0", "--api-local", "127.0.0.1:0"])
            .args(["--gcs-remote", "127.0.0.1:9", "--api-remote", "127.0.0.1:9"]);
        if let Some(n) = nav {
            c.args(["--nav", n]);
        }
        let out = c.output().expect("run");
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        (out.status.success(), err)
    };
    let (ok, err) = started(None);
    assert!(ok && err.contains("flies on the estimated state"), "{err}");
    let (ok, err) = started(Some("truth"));
    assert!(ok && err.contains("flies on the truth state"), "{err}");
    let (ok, err) = started(Some("kalman"));
    assert!(
        !ok && err.contains("truth") && err.contains("estimated"),
        "{err}"
    );
}
