//! `chadc-sitl sim` on a full disk: its CSV recording fails with an error naming the file and the
//! rows lost, the file stays readable to its last whole row, nothing panics. The disk is a 64 kB
//! tmpfs mounted in a user and mount namespace of the test's own (`unshare -rm`); where those are
//! not allowed the test says so and passes without checking.

use std::path::Path;
use std::process::Command;

fn can_unshare() -> bool {
    Command::new("unshare")
        .args(["-rm", "true"])
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn sim_on_a_full_disk_names_the_csv_and_the_rows_lost_and_leaves_whole_rows() {
    if !can_unshare() {
        eprintln!(
            "skipped: no user+mount namespaces here (unshare -rm): cannot make a 64 kB filesystem"
        );
        return;
    }
    let dir = std::env::temp_dir().join(format!("chadc-bounds-csv-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mnt = dir.join("small");
    std::fs::create_dir_all(&mnt).unwrap();
    let copy = dir.join("copy.csv");
    let scn = Path::new(env!("CARGO_MANIFEST_DIR")).join("mission/paper/scenario1.toml");
    // 20 s at 100 rows/s: about 2 MB of CSV for a 64 kB disk. The shell copies the file out when
    // sim has exited (the mount ends with the namespace).
    let script = format!(
        "mount -t tmpfs -o size=64k tmpfs '{m}' || exit 9; \"$0\" \"$@\"; code=$?; cp '{m}/timeseries.csv' '{c}'; exit $code",
        m = mnt.display(),
        c = copy.display()
    );
    let o = Command::new("unshare")
        .args([
            "-rm",
            "sh",
            "-c",
            &script,
            env!("CARGO_BIN_EXE_chadc-sitl"),
            "sim",
        ])
        .arg(&scn)
        .args(["--no-plots", "--set", "run.duration_s=20", "--out"])
        .arg(&mnt)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(9), "mount failed: {err}");
    assert_eq!(o.status.code(), Some(2), "exit code; stderr: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        err.contains("timeseries.csv: writing failed") && err.contains("rows were lost"),
        "{err}"
    );
    let text = std::fs::read_to_string(&copy).unwrap();
    assert!(!text.is_empty() && text.len() <= 64 * 1024);
    assert!(text.ends_with('\n'), "ends with a whole row");
    let lines: Vec<&str> = text.lines().collect();
    let cols = lines[0].split(',').count();
    assert!(lines.len() > 1, "some rows were written");
    assert!(
        lines.iter().all(|l| l.split(',').count() == cols),
        "every line has the header's {cols} fields"
    );
    // The error counts the rows the file holds.
    let kept = lines.len() - 1;
    assert!(
        err.contains(&format!("the header and {kept} whole rows")),
        "{kept} rows in the file; {err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
