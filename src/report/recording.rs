//! The time series of a run as CSV: written row by row as the run produces it
//! ([`CsvWriter`], a [`StepSink`]), or from snapshots held in memory ([`Recording`]).
//!
//! The time column is printed from the integer-microsecond clock (`0.05`, never
//! `0.049999999999999996`) and no value is printed as `-0`.

use std::io::Write;

use crate::control::observer::DIST_NAMES;
use crate::runner::batch::StepSink;
use crate::sim::Snapshot;

/// Value columns after `t`, in CSV order.
pub const N_VALUES: usize = 60;

/// The names of the value columns after `t` (documented in the README's output contract).
pub fn value_names() -> Vec<String> {
    let mut cols: Vec<String> =
        "x,y,z,vx,vy,vz,phi,theta,psi,p,q,r,U1,U2,U3,U4,wind_x,wind_y,wind_z"
            .split(',')
            .map(String::from)
            .collect();
    cols.extend(["Ubar1", "Ubar2", "Ubar3", "Ubar4"].map(String::from));
    cols.extend(["x_d", "y_d", "z_d", "psi_d"].map(String::from));
    cols.extend(
        [
            "wind_mean_x",
            "wind_mean_y",
            "wind_mean_z",
            "drag_x",
            "drag_y",
            "drag_z",
        ]
        .map(String::from),
    );
    cols.extend(DIST_NAMES.iter().map(|n| format!("d_{n}")));
    cols.extend(DIST_NAMES.iter().map(|n| format!("dhat_{n}")));
    cols.extend(["S_px", "S_py", "S_pz", "S_h"].map(String::from));
    cols.extend(["lambda1", "lambda2", "lambda3", "lambda4", "closed_loop"].map(String::from));
    debug_assert_eq!(cols.len(), N_VALUES);
    cols
}

/// The value columns of one snapshot, in [`value_names`] order.
pub fn values(s: &Snapshot, out: &mut [f64; N_VALUES]) {
    let st = &s.state;
    let mut i = 0;
    let mut put = |v: f64| {
        out[i] = v;
        i += 1;
    };
    st.pos_m.iter().for_each(|&v| put(v));
    st.vel_mps.iter().for_each(|&v| put(v));
    st.euler_rad.iter().for_each(|&v| put(v));
    st.rates_radps.iter().for_each(|&v| put(v));
    s.u_cmd.iter().for_each(|&v| put(v));
    s.wind_mps.iter().for_each(|&v| put(v));
    s.u_actual.iter().for_each(|&v| put(v));
    s.reference.pos_m.iter().for_each(|&v| put(v));
    put(s.reference.yaw_rad);
    s.wind_mean_mps.iter().for_each(|&v| put(v));
    s.drag_n.iter().for_each(|&v| put(v));
    s.d_true.iter().for_each(|&v| put(v));
    s.diag.d_hat.iter().for_each(|&v| put(v));
    s.diag.s_p.iter().for_each(|&v| put(v));
    put(s.diag.s_h);
    s.rotor_effectiveness.iter().for_each(|&v| put(v));
    put(if s.closed_loop { 1.0 } else { 0.0 });
}

/// Append `x` as the shortest text that reads back as the same `f64`, zero as `0` (never `-0`).
pub fn push_number(line: &mut String, x: f64) {
    use std::fmt::Write as _;
    if x == 0.0 {
        line.push('0');
    } else {
        let _ = write!(line, "{x}");
    }
}

/// Append a time given in microseconds as seconds, exactly: `12`, `0.05`, `3.000001`.
pub fn push_time_us(line: &mut String, us: u64) {
    use std::fmt::Write as _;
    let (secs, mut frac) = (us / 1_000_000, us % 1_000_000);
    let _ = write!(line, "{secs}");
    if frac != 0 {
        let mut width = 6;
        while frac % 10 == 0 {
            frac /= 10;
            width -= 1;
        }
        let _ = write!(line, ".{frac:0width$}");
    }
}

/// How `--rate` thins the 1 kHz steps into CSV rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Decimation {
    /// Every n-th step as it was (the state at the row's time).
    #[default]
    Sample,
    /// The mean of each column over the n steps from the row's time (`closed_loop` becomes the
    /// fraction of them the controller flew).
    Mean,
    /// The least and largest value of each column over the n steps from the row's time: two
    /// columns `NAME_min`, `NAME_max` per column.
    Minmax,
}

/// Where a [`CsvWriter`] writes: a file (or a test's buffer) that can be cut back to a length,
/// so a failed write never leaves a torn row behind.
pub trait RowSink: Write {
    /// Cut the sink back to `len` bytes and continue writing there.
    fn cut_to(&mut self, len: u64) -> std::io::Result<()>;
}

impl RowSink for std::fs::File {
    fn cut_to(&mut self, len: u64) -> std::io::Result<()> {
        use std::io::Seek as _;
        self.set_len(len)?;
        self.seek(std::io::SeekFrom::Start(len)).map(|_| ())
    }
}

impl RowSink for std::io::Sink {
    fn cut_to(&mut self, _: u64) -> std::io::Result<()> {
        Ok(())
    }
}

impl RowSink for Vec<u8> {
    fn cut_to(&mut self, len: u64) -> std::io::Result<()> {
        self.truncate(usize::try_from(len).unwrap_or(usize::MAX));
        Ok(())
    }
}

/// Bytes of whole rows a [`CsvWriter`] holds before it writes them (about 1 000 rows).
pub const CSV_BUFFER_BYTES: usize = 1 << 20;

/// Writes the CSV as the run goes: one row every `every` steps.
///
/// Rows are written whole or not at all: the writer buffers whole rows ([`CSV_BUFFER_BYTES`]) and
/// remembers the file's length after its last complete write; when a write fails (a full disk,
/// an I/O error) it cuts the file back to that length, so the file stays readable to its last
/// whole row, and the error names the file, the rows it holds and the rows lost. Every later call
/// fails the same way without writing.
pub struct CsvWriter<W: RowSink> {
    w: W,
    /// Named in I/O error messages.
    label: String,
    every: u64,
    mode: Decimation,
    k: u64,
    n: u64,
    t_us: u64,
    vals: [f64; N_VALUES],
    sum: [f64; N_VALUES],
    min: [f64; N_VALUES],
    max: [f64; N_VALUES],
    line: String,
    /// Whole rows (the header first) not written yet.
    buf: Vec<u8>,
    /// Rows in `buf` (the header not counted).
    buf_rows: u64,
    /// The time of the last row in `buf`.
    buf_last_t_us: Option<u64>,
    /// Bytes of whole rows in the file.
    file_len: u64,
    /// Rows in the file (the header not counted).
    rows_written: u64,
    /// The time of the last row in the file, as written.
    last_t: Option<String>,
    /// Why writing stopped (repeated by every later call).
    failure: Option<(std::io::ErrorKind, String)>,
}

impl<W: RowSink> CsvWriter<W> {
    /// A writer of one row per `every` steps (at least 1) into `w`; the header is written now.
    /// `label` (the file name) is put in front of I/O error messages.
    pub fn new(w: W, label: &str, every: u64, mode: Decimation) -> std::io::Result<Self> {
        let names = value_names();
        let header = match mode {
            Decimation::Sample | Decimation::Mean => names.join(","),
            Decimation::Minmax => names
                .iter()
                .map(|n| format!("{n}_min,{n}_max"))
                .collect::<Vec<_>>()
                .join(","),
        };
        let mut buf = Vec::with_capacity(CSV_BUFFER_BYTES + 4096);
        buf.extend_from_slice(format!("t,{header}\n").as_bytes());
        let mut csv = CsvWriter {
            w,
            label: label.to_string(),
            every: every.max(1),
            mode,
            k: 0,
            n: 0,
            t_us: 0,
            vals: [0.0; N_VALUES],
            sum: [0.0; N_VALUES],
            min: [f64::INFINITY; N_VALUES],
            max: [f64::NEG_INFINITY; N_VALUES],
            line: String::with_capacity(2048),
            buf,
            buf_rows: 0,
            buf_last_t_us: None,
            file_len: 0,
            rows_written: 0,
            last_t: None,
            failure: None,
        };
        // The header goes out at once: a directory that cannot be written fails before the run.
        csv.write_buffer()?;
        Ok(csv)
    }

    /// Rows written to the file so far (the header not counted).
    pub fn rows_written(&self) -> u64 {
        self.rows_written
    }

    fn failed(&self) -> Option<std::io::Error> {
        self.failure
            .as_ref()
            .map(|(kind, m)| std::io::Error::new(*kind, m.clone()))
    }

    /// Write the buffered rows; on failure cut the file back to its last whole row.
    fn write_buffer(&mut self) -> std::io::Result<()> {
        if let Some(e) = self.failed() {
            return Err(e);
        }
        let mut off = 0;
        let mut result = Ok(());
        while off < self.buf.len() {
            match self.w.write(&self.buf[off..]) {
                Ok(0) => {
                    result = Err(std::io::Error::new(
                        std::io::ErrorKind::WriteZero,
                        "the file took no more bytes",
                    ));
                    break;
                }
                Ok(n) => off += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    result = Err(e);
                    break;
                }
            }
        }
        if let Err(e) = result {
            // Keep the whole rows that made it; cut the torn one.
            let keep = self.buf[..off]
                .iter()
                .rposition(|&b| b == b'\n')
                .map_or(0, |i| i + 1);
            let mut lines = self.buf[..keep].iter().filter(|&&b| b == b'\n').count() as u64;
            if self.file_len == 0 && lines > 0 {
                lines -= 1; // the header
            }
            let cut = if off > keep {
                match self.w.cut_to(self.file_len + keep as u64) {
                    Ok(()) => String::new(),
                    Err(c) => format!(" (and cutting its torn last row failed: {c})"),
                }
            } else {
                String::new()
            };
            if lines > 0 {
                let start = self.buf[..keep - 1]
                    .iter()
                    .rposition(|&b| b == b'\n')
                    .map_or(0, |i| i + 1);
                let row = &self.buf[start..keep];
                let t = row.split(|&b| b == b',').next().unwrap_or(b"");
                self.last_t = Some(String::from_utf8_lossy(t).into_owned());
            }
            let header_written = self.file_len > 0 || keep > 0;
            self.file_len += keep as u64;
            self.rows_written += lines;
            let lost = self.buf_rows - lines;
            let upto = self
                .last_t
                .as_ref()
                .map_or(String::new(), |t| format!(", to t = {t} s"));
            let holds = if header_written {
                format!("the header and {} whole rows{upto}", self.rows_written)
            } else {
                "nothing (not even the header)".to_string()
            };
            let msg = format!(
                "{}: writing failed: {e}; the file holds {holds}{cut}; {lost} rows were lost and no more are written",
                self.label
            );
            self.failure = Some((e.kind(), msg));
            self.buf.clear();
            self.buf_rows = 0;
            return Err(self
                .failed()
                .unwrap_or_else(|| std::io::Error::other("csv")));
        }
        self.file_len += self.buf.len() as u64;
        self.rows_written += self.buf_rows;
        if let Some(t) = self.buf_last_t_us {
            let mut s = String::new();
            push_time_us(&mut s, t);
            self.last_t = Some(s);
        }
        self.buf.clear();
        self.buf_rows = 0;
        Ok(())
    }

    fn write_row(&mut self) -> std::io::Result<()> {
        if let Some(e) = self.failed() {
            return Err(e);
        }
        self.line.clear();
        push_time_us(&mut self.line, self.t_us);
        match self.mode {
            Decimation::Sample => {
                for &v in &self.vals {
                    self.line.push(',');
                    push_number(&mut self.line, v);
                }
            }
            Decimation::Mean => {
                let n = self.n as f64;
                for &v in &self.sum {
                    self.line.push(',');
                    push_number(&mut self.line, v / n);
                }
            }
            Decimation::Minmax => {
                for (&lo, &hi) in self.min.iter().zip(&self.max) {
                    self.line.push(',');
                    push_number(&mut self.line, lo);
                    self.line.push(',');
                    push_number(&mut self.line, hi);
                }
            }
        }
        self.line.push('\n');
        self.buf.extend_from_slice(self.line.as_bytes());
        self.buf_rows += 1;
        self.buf_last_t_us = Some(self.t_us);
        if self.buf.len() >= CSV_BUFFER_BYTES {
            self.write_buffer()?;
        }
        Ok(())
    }

    /// The inner writer, everything written.
    pub fn into_inner(mut self) -> std::io::Result<W> {
        self.finish()?;
        Ok(self.w)
    }
}

impl<W: RowSink> StepSink for CsvWriter<W> {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        let k = self.k;
        self.k += 1;
        match self.mode {
            Decimation::Sample => {
                if k.is_multiple_of(self.every) {
                    self.t_us = snap.time.as_micros();
                    values(snap, &mut self.vals);
                    self.write_row()?;
                }
            }
            Decimation::Mean | Decimation::Minmax => {
                if self.n == 0 {
                    self.t_us = snap.time.as_micros();
                }
                values(snap, &mut self.vals);
                for i in 0..N_VALUES {
                    let v = self.vals[i];
                    self.sum[i] += v;
                    self.min[i] = self.min[i].min(v);
                    self.max[i] = self.max[i].max(v);
                }
                self.n += 1;
                if self.n == self.every {
                    self.write_row()?;
                    self.n = 0;
                    self.sum = [0.0; N_VALUES];
                    self.min = [f64::INFINITY; N_VALUES];
                    self.max = [f64::NEG_INFINITY; N_VALUES];
                }
            }
        }
        Ok(())
    }

    /// A last, shorter interval of a mean or min/max CSV is written with the steps it has.
    fn finish(&mut self) -> std::io::Result<()> {
        if self.n > 0 {
            self.write_row()?;
            self.n = 0;
        }
        self.write_buffer()?;
        let label = &self.label;
        self.w
            .flush()
            .map_err(|e| std::io::Error::new(e.kind(), format!("{label}: {e}")))
    }
}

/// Snapshots in time order, held in memory (tests and short runs; the CLI streams instead).
#[derive(Debug, Clone, Default)]
pub struct Recording {
    pub rows: Vec<Snapshot>,
}

impl Recording {
    /// An empty recording with room for `n` rows.
    pub fn with_capacity(n: usize) -> Self {
        Recording {
            rows: Vec::with_capacity(n),
        }
    }

    /// Append a row.
    pub fn push(&mut self, s: &Snapshot) {
        self.rows.push(*s);
    }

    /// The CSV header (documented in the README's output contract).
    pub fn csv_header() -> String {
        format!("t,{}", value_names().join(","))
    }

    /// Write the CSV: a header row, then one row per snapshot, SI units and radians, paper frame.
    pub fn write_csv<W: RowSink>(&self, w: W) -> std::io::Result<()> {
        let mut csv = CsvWriter::new(w, "timeseries.csv", 1, Decimation::Sample)?;
        for s in &self.rows {
            csv.step(s)?;
        }
        csv.finish()
    }

    /// A column of the recording by extractor.
    pub fn column(&self, f: impl Fn(&Snapshot) -> f64) -> Vec<f64> {
        self.rows.iter().map(f).collect()
    }

    /// Times (s).
    pub fn times(&self) -> Vec<f64> {
        self.column(|s| s.time.as_secs_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::SimTime;

    fn text(f: impl FnOnce(&mut String)) -> String {
        let mut s = String::new();
        f(&mut s);
        s
    }

    #[test]
    fn times_are_exact_decimals_of_the_microsecond_clock_and_zero_is_never_negative() {
        assert_eq!(text(|s| push_time_us(s, 0)), "0");
        assert_eq!(text(|s| push_time_us(s, 50_000)), "0.05");
        assert_eq!(text(|s| push_time_us(s, 12_000_000)), "12");
        assert_eq!(text(|s| push_time_us(s, 3_000_001)), "3.000001");
        assert_eq!(text(|s| push_time_us(s, 100_000_000_000)), "100000");
        assert_eq!(text(|s| push_number(s, -0.0)), "0");
        assert_eq!(text(|s| push_number(s, 0.1 + 0.2)), "0.30000000000000004");
        // Every 10 ms for 100 s: each reads back as the decimal it means.
        for k in 0..10_000u64 {
            let t = text(|s| push_time_us(s, k * 10_000));
            assert_eq!(t.parse::<f64>().unwrap(), (k as f64) / 100.0, "{t}");
            assert!(t.len() <= 8, "{t}");
        }
    }

    fn snaps(n: u64) -> Vec<Snapshot> {
        (0..n)
            .map(|k| {
                let mut s = Snapshot {
                    time: SimTime(k * 1000),
                    ..Snapshot::default()
                };
                // U4 alternates sign every step, as the sign law's does.
                s.u_cmd[3] = if k % 2 == 0 { 0.4 } else { -0.4 };
                s.state.pos_m.x = k as f64;
                s.closed_loop = k % 4 != 0;
                s
            })
            .collect()
    }

    fn csv(mode: Decimation, every: u64, n: u64) -> Vec<Vec<String>> {
        let mut w = CsvWriter::new(Vec::new(), "t.csv", every, mode).unwrap();
        for s in &snaps(n) {
            w.step(s).unwrap();
        }
        let bytes = w.into_inner().unwrap();
        String::from_utf8(bytes)
            .unwrap()
            .lines()
            .map(|l| l.split(',').map(String::from).collect())
            .collect()
    }

    #[test]
    fn sampling_keeps_every_nth_step_and_aliases_a_chattering_column() {
        let rows = csv(Decimation::Sample, 10, 100);
        let h = &rows[0];
        let u4 = h.iter().position(|c| c == "U4").unwrap();
        assert_eq!(rows.len(), 11);
        assert_eq!(rows[1][0], "0");
        assert_eq!(rows[2][0], "0.01");
        // Every 10th step lands on the same phase: +0.4 throughout.
        assert!(rows[1..].iter().all(|r| r[u4] == "0.4"));
    }

    #[test]
    fn the_mean_and_min_max_modes_summarise_each_interval() {
        let rows = csv(Decimation::Mean, 10, 95);
        let h = &rows[0];
        let (u4, x, cl) = (
            h.iter().position(|c| c == "U4").unwrap(),
            h.iter().position(|c| c == "x").unwrap(),
            h.iter().position(|c| c == "closed_loop").unwrap(),
        );
        assert_eq!(rows.len(), 1 + 10, "9 full intervals and the last 5 steps");
        assert_eq!(rows[1][u4], "0");
        assert_eq!(rows[1][x], "4.5");
        assert_eq!(rows[10][x], "92", "the last interval has steps 90..94");
        assert_eq!(rows[10][0], "0.09");
        assert_eq!(rows[2][cl], "0.8");
        let rows = csv(Decimation::Minmax, 10, 20);
        let h = &rows[0];
        assert_eq!(h.len(), 1 + 2 * N_VALUES);
        let lo = h.iter().position(|c| c == "U4_min").unwrap();
        assert_eq!(h[lo + 1], "U4_max");
        assert_eq!(
            (rows[1][lo].as_str(), rows[1][lo + 1].as_str()),
            ("-0.4", "0.4")
        );
    }

    /// A disk that takes `room` bytes, then writes part of the next chunk and fails (ENOSPC).
    struct SmallDisk {
        data: Vec<u8>,
        room: usize,
    }

    impl Write for SmallDisk {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            let left = self.room.saturating_sub(self.data.len());
            if left == 0 {
                return Err(std::io::Error::from_raw_os_error(28));
            }
            let n = b.len().min(left);
            self.data.extend_from_slice(&b[..n]);
            Ok(n)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl RowSink for SmallDisk {
        fn cut_to(&mut self, len: u64) -> std::io::Result<()> {
            self.data.truncate(len as usize);
            Ok(())
        }
    }

    #[test]
    fn a_full_disk_leaves_whole_rows_and_the_error_names_the_file_and_the_rows_lost() {
        // Room for about two and a half buffers of rows.
        let room = CSV_BUFFER_BYTES * 5 / 2;
        let mut w = CsvWriter::new(
            SmallDisk {
                data: Vec::new(),
                room,
            },
            "out/timeseries.csv",
            1,
            Decimation::Sample,
        )
        .unwrap();
        let mut err = None;
        let mut steps = 0u64;
        for s in &snaps(200_000) {
            steps += 1;
            if let Err(e) = w.step(s) {
                err = Some(e);
                break;
            }
        }
        let e = err.expect("the disk filled");
        let msg = e.to_string();
        assert_eq!(e.kind(), std::io::ErrorKind::StorageFull, "{msg}");
        let kept = w.rows_written();
        assert!(kept > 0 && kept < steps, "{kept} of {steps}");
        assert!(
            msg.starts_with("out/timeseries.csv: writing failed"),
            "{msg}"
        );
        assert!(
            msg.contains(&format!("the header and {kept} whole rows")),
            "{msg}"
        );
        let lost = steps - kept;
        assert!(msg.contains(&format!("{lost} rows were lost")), "{msg}");
        // Later calls fail the same way and write nothing.
        assert!(w.step(&snaps(1)[0]).is_err());
        assert!(w.finish().is_err());
        let text = String::from_utf8(w.w.data.clone()).unwrap();
        assert!(text.len() <= room && text.ends_with('\n'));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len() as u64, 1 + kept, "header + whole rows only");
        assert!(
            lines.iter().all(|l| l.split(',').count() == 1 + N_VALUES),
            "every line is a whole row"
        );
        assert!(
            msg.contains(&format!(
                "to t = {} s",
                lines[lines.len() - 1].split(',').next().unwrap()
            )),
            "{msg}"
        );
    }

    #[test]
    fn a_disk_full_before_the_header_fails_at_once() {
        let e = CsvWriter::new(
            SmallDisk {
                data: Vec::new(),
                room: 0,
            },
            "t.csv",
            1,
            Decimation::Sample,
        )
        .err()
        .expect("refused");
        assert!(e.to_string().contains("holds nothing"), "{e}");
    }
}
