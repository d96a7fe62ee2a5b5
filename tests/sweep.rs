//! `chadc-sitl sweep` as a cluster runs it: shards as separate processes, merged, equal to the
//! unsharded sweep row for row; a sweep stopped part-way resumes; bad specs are refused.

use std::path::{Path, PathBuf};
use std::process::Command;

use chadc_sitl::sweep::table::{Cell, read_parquet};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_chadc-sitl"))
}

fn tmpdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("chadc-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small sweep of the paper's scenario 1 (20 s, turbulence on): 2 cases x 2 wind scales x 4
/// seeds = 16 runs, with a list axis, a product axis and seeds.
fn spec(dir: &Path) -> PathBuf {
    let scn = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml");
    let text = format!(
        "name = \"small\"\nscenarios = [{scn:?}]\nseeds = {{ first = 1, last = 4 }}\n\
         [set]\n\"run.duration_s\" = 20.0\n\
         [grid]\n\"wind.scale\" = [0.5, 1.0]\n\
         [[case]]\ncontroller = \"smc\"\n\
         [[case]]\nname = \"sat k_ps/2\"\ncontroller = \"chadc-sat\"\n\"controller.chadc.k_ps\" = 40.0\n"
    );
    let p = dir.join("small.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn run(args: &[&str]) -> std::process::Output {
    let o = bin().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// runs.csv without the wall_s column (the only one that measures the machine, not the run).
fn rows_without_wall(dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(dir.join("runs.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let wall = header.iter().position(|c| *c == "wall_s").unwrap();
    std::iter::once(header.join(","))
        .chain(lines.map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(wall);
            f.join(",")
        }))
        .collect()
}

#[test]
fn four_shards_in_separate_processes_merge_into_the_unsharded_sweep() {
    let d = tmpdir("shards");
    let spec = spec(&d);
    let s = spec.to_str().unwrap();
    let whole = d.join("whole");
    run(&["sweep", s, "--out", whole.to_str().unwrap(), "--jobs", "2"]);
    let mut shard_dirs = Vec::new();
    for k in 1..=4 {
        let out = d.join(format!("shard{k}"));
        // One thread each, as on a cluster node slot: the rows must not depend on --jobs.
        run(&[
            "sweep",
            s,
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "1",
            "--shard",
            &format!("{k}/4"),
        ]);
        shard_dirs.push(out);
    }
    let shard_rows: usize = shard_dirs
        .iter()
        .map(|d| rows_without_wall(d).len() - 1)
        .sum();
    assert_eq!(shard_rows, 16);
    let merged = d.join("merged");
    // Merging an incomplete set names what is missing.
    let o = bin()
        .args(["sweep", "merge"])
        .args(&shard_dirs[..3])
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("missing") && err.contains("4/4"), "{err}");
    let mut merge = bin();
    merge
        .args(["sweep", "merge"])
        .args(&shard_dirs)
        .arg("--out")
        .arg(&merged);
    let o = merge.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let a = rows_without_wall(&whole);
    let b = rows_without_wall(&merged);
    assert_eq!(a.len(), 17, "header + 16 runs");
    assert_eq!(a, b, "merged shards differ from the unsharded sweep");
    // The header names every swept field and the contract's columns.
    for col in [
        "run",
        "scenario",
        "case",
        "controller",
        "seed",
        "wind.scale",
        "controller.chadc.k_ps",
        "max_pos_error_norm_m",
        "rms_pos_error_norm_m",
        "ok",
        "wall_s",
    ] {
        assert!(
            std::fs::read_to_string(whole.join("runs.csv"))
                .unwrap()
                .lines()
                .next()
                .unwrap()
                .split(',')
                .any(|c| c == col),
            "{col}"
        );
    }
    // Parquet holds the same rows, typed.
    let (names, pq_whole) = read_parquet(&whole.join("runs.parquet")).unwrap();
    let (_, pq_merged) = read_parquet(&merged.join("runs.parquet")).unwrap();
    let wall = names.iter().position(|n| n == "wall_s").unwrap();
    let strip = |rows: Vec<Vec<Cell>>| -> Vec<Vec<Cell>> {
        rows.into_iter()
            .map(|mut r| {
                r.remove(wall);
                r
            })
            .collect()
    };
    assert_eq!(strip(pq_whole.clone()), strip(pq_merged));
    let csv = std::fs::read_to_string(whole.join("runs.csv")).unwrap();
    let metric = names
        .iter()
        .position(|n| n == "max_pos_error_norm_m")
        .unwrap();
    for (row, line) in pq_whole.iter().zip(csv.lines().skip(1)) {
        let text_value: f64 = line.split(',').nth(metric).unwrap().parse().unwrap();
        assert_eq!(row[metric], Cell::Float(text_value));
    }
    // The cases and the grid are what ran: SMC's errors are larger, stronger wind worse.
    let by = |case: &str, scale: f64| -> Vec<f64> {
        let (case_col, scale_col) = (
            names.iter().position(|n| n == "case").unwrap(),
            names.iter().position(|n| n == "wind.scale").unwrap(),
        );
        pq_whole
            .iter()
            .filter(|r| r[case_col] == Cell::Str(case.into()) && r[scale_col] == Cell::Float(scale))
            .map(|r| r[metric].as_f64().unwrap())
            .collect()
    };
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len() as f64;
    assert!(mean(by("smc", 1.0)) > 1.5 * mean(by("sat k_ps/2", 1.0)));
    assert!(mean(by("smc", 1.0)) > mean(by("smc", 0.5)));
    for f in [
        "summary.md",
        "box_max_pos_error_norm_m.png",
        "box_rms_pos_error_norm_m.png",
    ] {
        assert!(merged.join(f).exists() && whole.join(f).exists(), "{f}");
    }
    let summary = std::fs::read_to_string(merged.join("summary.md")).unwrap();
    assert!(
        summary.contains("| smc, wind.scale=0.5 | 4 |")
            && summary.contains("| sat k_ps/2, wind.scale=1 | 4 |"),
        "{summary}"
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_sweep_stopped_part_way_resumes_with_the_runs_it_lacks() {
    let d = tmpdir("resume");
    let spec = spec(&d);
    let s = spec.to_str().unwrap();
    let out = d.join("out");
    let o = run(&["sweep", s, "--out", out.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("16 run now"));
    let full = rows_without_wall(&out);
    // As if stopped after 6 runs, in the middle of writing the 7th row.
    let journal = out.join("journal.csv");
    let text = std::fs::read_to_string(&journal).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let cut = format!("{}\n{}", lines[..7].join("\n"), &lines[7][..20]);
    std::fs::write(&journal, cut).unwrap();
    std::fs::remove_file(out.join("runs.csv")).unwrap();
    let o = run(&["sweep", s, "--out", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("10 run now, 6 done before"), "{stdout}");
    assert!(String::from_utf8_lossy(&o.stderr).contains("resuming"));
    assert_eq!(rows_without_wall(&out), full);
    // Another sweep in the same directory is refused, not mixed in.
    let other = d.join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&spec)
            .unwrap()
            .replace("last = 4", "last = 5"),
    )
    .unwrap();
    let o = bin()
        .args([
            "sweep",
            other.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("another sweep"));
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_bad_spec_or_override_names_the_file_line_and_field() {
    let d = tmpdir("bad");
    let spec = spec(&d);
    let bad = d.join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&spec)
            .unwrap()
            .replace("[0.5, 1.0]", "[0.5, -1.0]"),
    )
    .unwrap();
    let o = bin()
        .args(["sweep", bad.to_str().unwrap(), "--out"])
        .arg(d.join("o"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml: line 7, [grid]") && err.contains("wind.scale"),
        "{err}"
    );
    let o = bin()
        .args([
            "sweep",
            spec.to_str().unwrap(),
            "--set",
            "controller.chadc.k_pss=3",
            "--out",
        ])
        .arg(d.join("o2"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--set controller.chadc.k_pss=3") && err.contains("k_ps"),
        "{err}"
    );
    let o = bin()
        .args(["sweep", spec.to_str().unwrap(), "--shard", "5/4"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("K/N"));
    let _ = std::fs::remove_dir_all(&d);
}

/// The shell command of a Job manifest's container: the folded `args` block after `- >-`.
fn job_command(manifest: &str) -> String {
    let lines: Vec<&str> = manifest.lines().collect();
    let start = lines.iter().position(|l| l.trim() == "- >-").unwrap() + 1;
    let indent = lines[start].len() - lines[start].trim_start().len();
    lines[start..]
        .iter()
        .take_while(|l| l.len() - l.trim_start().len() >= indent && !l.trim().is_empty())
        .map(|l| l.trim())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The shipped cluster files run the shards as their schedulers would start them (the
/// environment each sets), and their outputs merge into the whole sweep.
#[test]
fn the_slurm_array_and_the_kubernetes_indexed_job_run_shards_that_merge() {
    let d = tmpdir("deploy");
    let spec = spec(&d);
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let exe = env!("CARGO_BIN_EXE_chadc-sitl");
    // Slurm: array task K of 1-2.
    let slurm_out = d.join("slurm");
    for k in 1..=2 {
        let o = Command::new("bash")
            .arg(root.join("tools/deploy/slurm/sweep.sbatch"))
            .arg(&spec)
            .arg(&slurm_out)
            .env("CHADC_SITL", exe)
            .env("SLURM_ARRAY_TASK_ID", k.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .env("SLURM_ARRAY_TASK_MIN", "1")
            .env("SLURM_ARRAY_TASK_MAX", "2")
            .env("SLURM_CPUS_PER_TASK", "1")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let o = Command::new("bash")
        .arg(root.join("tools/deploy/slurm/sweep.sbatch"))
        .arg(&spec)
        .arg(&slurm_out)
        .env("CHADC_SITL", exe)
        .env("SLURM_ARRAY_TASK_ID", "3")
        .env("SLURM_ARRAY_TASK_COUNT", "2")
        .env("SLURM_ARRAY_TASK_MIN", "3")
        .env("SLURM_ARRAY_TASK_MAX", "4")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2), "an array not 1-N is refused");
    // Kubernetes: pods of index 0 and 1 with SHARDS = 2, then the merge Job.
    let k8s = d.join("k8s");
    std::fs::create_dir_all(&k8s).unwrap();
    let shell = |manifest: &str, index: Option<usize>| {
        let text = std::fs::read_to_string(root.join("tools/deploy/k8s").join(manifest)).unwrap();
        assert!(text.contains("completionMode: Indexed") || index.is_none());
        let cmd = job_command(&text)
            .replace("chadc-sitl", exe)
            .replace("/results", k8s.to_str().unwrap());
        let mut c = Command::new("sh");
        c.args(["-c", &cmd]).env("SHARDS", "2").env("SPEC", &spec);
        if let Some(i) = index {
            c.env("JOB_COMPLETION_INDEX", i.to_string());
        }
        let o = c.output().unwrap();
        assert!(
            o.status.success(),
            "{cmd}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    shell("sweep-job.yaml", Some(0));
    shell("sweep-job.yaml", Some(1));
    shell("sweep-merge-job.yaml", None);
    let mut merge = bin();
    merge
        .args(["sweep", "merge"])
        .arg(slurm_out.join("shard-1-of-2"))
        .arg(slurm_out.join("shard-2-of-2"))
        .arg("--out")
        .arg(d.join("slurm-merged"));
    assert!(merge.output().unwrap().status.success());
    let a = rows_without_wall(&d.join("slurm-merged"));
    assert_eq!(a.len(), 17);
    assert_eq!(a, rows_without_wall(&k8s.join("merged")));
    let _ = std::fs::remove_dir_all(&d);
}

/// `--keep-series` writes each run's time series as Parquet, as the run goes.
#[test]
fn keep_series_writes_one_parquet_time_series_per_run() {
    let d = tmpdir("series");
    let spec = spec(&d);
    let out = d.join("out");
    run(&[
        "sweep",
        spec.to_str().unwrap(),
        "--shard",
        "3/8",
        "--keep-series",
        "--rate",
        "10",
        "--out",
        out.to_str().unwrap(),
    ]);
    let mut files: Vec<String> = std::fs::read_dir(out.join("series"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(files, ["run-000002.parquet", "run-000010.parquet"]);
    let (names, rows) = read_parquet(&out.join("series/run-000010.parquet")).unwrap();
    assert_eq!(&names[..4], ["t_us", "x", "y", "z"]);
    assert_eq!(rows.len(), 200, "20 s at 10 rows/s");
    assert_eq!(rows[1][0], Cell::Int(100_000));
    let _ = std::fs::remove_dir_all(&d);
}
