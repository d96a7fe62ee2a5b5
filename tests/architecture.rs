//! The module boundaries of docs/ARCHITECTURE.md, checked by reading the sources: the simulation
//! core (plant, disturbances, control, autopilot, the tick) never sees sockets, tokio, the wall
//! clock or the MAVLink wire format, so it stays a set of pure functions that tests and benchmarks
//! drive directly; and every document the code points readers to is inside the repository.

use std::fs;
use std::path::{Path, PathBuf};

const REPO: &str = env!("CARGO_MANIFEST_DIR");

/// Folders and files of the pure core.
const CORE: &[&str] = &[
    "src/plant",
    "src/control",
    "src/disturbance",
    "src/autopilot",
    "src/sim.rs",
    "src/nav",
    "src/sensors",
];

/// What the core must never name (in code; comments may explain why).
const FORBIDDEN: &[&str] = &["tokio", "std::net", "Instant", "mavlink", "SystemTime"];

fn rust_files(path: &Path, out: &mut Vec<PathBuf>) {
    if path.is_dir() {
        let mut entries: Vec<PathBuf> = fs::read_dir(path)
            .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for p in entries {
            rust_files(&p, out);
        }
    } else if path.extension().is_some_and(|x| x == "rs") {
        out.push(path.to_path_buf());
    }
}

/// The code of one line: everything before a `//` that is not inside a string literal.
fn code_of(line: &str) -> &str {
    let mut in_str = false;
    let mut prev = '\0';
    for (i, c) in line.char_indices() {
        match c {
            '"' if prev != '\\' => in_str = !in_str,
            '/' if !in_str && prev == '/' => return &line[..i - 1],
            _ => {}
        }
        prev = c;
    }
    line
}

/// True if `word` occurs in `code` as a whole identifier path segment.
fn names(code: &str, word: &str) -> bool {
    let ident = |c: char| c.is_alphanumeric() || c == '_';
    code.match_indices(word).any(|(i, _)| {
        let before = code[..i].chars().next_back();
        let after = code[i + word.len()..].chars().next();
        !before.is_some_and(ident) && !after.is_some_and(ident)
    })
}

#[test]
fn the_core_imports_no_io_no_clock_and_no_wire_format() {
    let mut files = Vec::new();
    for c in CORE {
        rust_files(&Path::new(REPO).join(c), &mut files);
    }
    assert!(files.len() > 20, "found only {} core files", files.len());
    let mut hits = Vec::new();
    for f in &files {
        let text = fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for (n, line) in text.lines().enumerate() {
            let code = code_of(line);
            for w in FORBIDDEN {
                if names(code, w) {
                    let rel = f.strip_prefix(REPO).unwrap_or(f);
                    hits.push(format!(
                        "{}:{}: `{w}` in `{}`",
                        rel.display(),
                        n + 1,
                        line.trim()
                    ));
                }
            }
        }
    }
    assert!(
        hits.is_empty(),
        "the core must stay free of I/O, clocks and MAVLink:\n{}",
        hits.join("\n")
    );
}

#[test]
fn the_checker_sees_code_and_skips_comments() {
    assert!(names(code_of("use tokio::net::UdpSocket;"), "tokio"));
    assert!(names(
        code_of("let t = std::time::Instant::now();"),
        "Instant"
    ));
    assert!(!names(code_of("// tokio is not used here"), "tokio"));
    assert!(!names(code_of("let s = \"a // b\"; // Instant"), "Instant"));
    assert!(names(
        code_of("let s = \"a // b\"; Instant::now()"),
        "Instant"
    ));
    assert!(!names("InstantRate", "Instant"));
    assert!(!names("mavlink_like", "mavlink"));
}

#[test]
fn every_document_the_sources_cite_is_in_the_repository() {
    let mut files = Vec::new();
    rust_files(&Path::new(REPO).join("src"), &mut files);
    rust_files(&Path::new(REPO).join("tests"), &mut files);
    files.push(Path::new(REPO).join("README.md"));
    let mut bad = Vec::new();
    for f in &files {
        let text = fs::read_to_string(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        for (n, line) in text.lines().enumerate() {
            // The team's desk outside the repository, by any of its old names.
            for stale in ["shared/", "DESIGN.md", "MAVLINK-NOTES", "PX4-PARITY-NOTES"] {
                if line.contains(stale) && !f.ends_with("tests/architecture.rs") {
                    let rel = f.strip_prefix(REPO).unwrap_or(f);
                    bad.push(format!("{}:{}: {}", rel.display(), n + 1, line.trim()));
                }
            }
            // Every docs/ path named exists.
            let mut rest = line;
            while let Some(i) = rest.find("docs/") {
                let tail = &rest[i..];
                let end = tail
                    .find(|c: char| !(c.is_alphanumeric() || "/._-".contains(c)))
                    .unwrap_or(tail.len());
                let path = tail[..end].trim_end_matches(['.', ',']);
                if path.ends_with(".md") && !Path::new(REPO).join(path).is_file() {
                    let rel = f.strip_prefix(REPO).unwrap_or(f);
                    bad.push(format!("{}:{}: missing {path}", rel.display(), n + 1));
                }
                rest = &tail[end.max(5)..];
            }
        }
    }
    assert!(
        bad.is_empty(),
        "references must point inside the repository:\n{}",
        bad.join("\n")
    );
}
