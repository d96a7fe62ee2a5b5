//! `--keep-series`: a run's time series as a Snappy-compressed Parquet file, written row group
//! by row group as the run goes (bounded memory). Columns: `t_us` (INT64, the simulation's
//! microsecond clock), then the CSV's value columns (DOUBLE).

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use parquet::data_type::{DoubleType, Int64Type};
use parquet::file::writer::SerializedFileWriter;

use super::table::{ColType, ColumnSpec, parquet_schema, writer_properties};
use crate::report::recording::{N_VALUES, value_names, values};
use crate::runner::batch::StepSink;
use crate::sim::Snapshot;

/// Rows buffered per row group.
const ROW_GROUP: usize = 8192;

/// Writes every `every`-th step's values to a Parquet file.
pub struct SeriesWriter {
    w: Option<SerializedFileWriter<BufWriter<File>>>,
    label: String,
    every: u64,
    k: u64,
    t_us: Vec<i64>,
    cols: Vec<Vec<f64>>,
    vals: [f64; N_VALUES],
}

fn io_err(label: &str, e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(format!("{label}: {e}"))
}

impl SeriesWriter {
    /// A writer of one row per `every` steps into a new file at `path`.
    pub fn create(path: &Path, every: u64) -> std::io::Result<Self> {
        let label = path.display().to_string();
        let mut specs = vec![ColumnSpec::new("t_us", ColType::Int)];
        specs.extend(
            value_names()
                .iter()
                .map(|n| ColumnSpec::new(n, ColType::Float)),
        );
        let schema = parquet_schema(&specs).map_err(|e| io_err(&label, e))?;
        let file = File::create(path).map_err(|e| io_err(&label, e))?;
        let w = SerializedFileWriter::new(BufWriter::new(file), schema, writer_properties())
            .map_err(|e| io_err(&label, e))?;
        Ok(SeriesWriter {
            w: Some(w),
            label,
            every: every.max(1),
            k: 0,
            t_us: Vec::with_capacity(ROW_GROUP),
            cols: (0..N_VALUES)
                .map(|_| Vec::with_capacity(ROW_GROUP))
                .collect(),
            vals: [0.0; N_VALUES],
        })
    }

    fn flush_group(&mut self) -> std::io::Result<()> {
        if self.t_us.is_empty() {
            return Ok(());
        }
        let label = self.label.clone();
        let w = self
            .w
            .as_mut()
            .ok_or_else(|| io_err(&label, "already closed"))?;
        let mut rg = w.next_row_group().map_err(|e| io_err(&label, e))?;
        let mut i = 0;
        while let Some(mut col) = rg.next_column().map_err(|e| io_err(&label, e))? {
            let r = if i == 0 {
                col.typed::<Int64Type>().write_batch(&self.t_us, None, None)
            } else {
                col.typed::<DoubleType>()
                    .write_batch(&self.cols[i - 1], None, None)
            };
            r.map_err(|e| io_err(&label, e))?;
            col.close().map_err(|e| io_err(&label, e))?;
            i += 1;
        }
        rg.close().map_err(|e| io_err(&label, e))?;
        self.t_us.clear();
        self.cols.iter_mut().for_each(Vec::clear);
        Ok(())
    }
}

impl StepSink for SeriesWriter {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        let k = self.k;
        self.k += 1;
        if !k.is_multiple_of(self.every) {
            return Ok(());
        }
        self.t_us
            .push(i64::try_from(snap.time.as_micros()).unwrap_or(i64::MAX));
        values(snap, &mut self.vals);
        for (c, &v) in self.cols.iter_mut().zip(&self.vals) {
            c.push(v);
        }
        if self.t_us.len() >= ROW_GROUP {
            self.flush_group()?;
        }
        Ok(())
    }

    fn finish(&mut self) -> std::io::Result<()> {
        self.flush_group()?;
        if let Some(w) = self.w.take() {
            w.close().map_err(|e| io_err(&self.label, e))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::table::{Cell, read_parquet};

    #[test]
    fn a_series_spans_row_groups_and_reads_back() {
        let dir = std::env::temp_dir().join(format!("chadc-series-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.parquet");
        let mut w = SeriesWriter::create(&path, 10).unwrap();
        for k in 0..200_000u64 {
            let mut s = Snapshot {
                time: crate::time::SimTime(k * 1000),
                ..Snapshot::default()
            };
            s.state.pos_m.x = k as f64;
            w.step(&s).unwrap();
        }
        w.finish().unwrap();
        let (names, rows) = read_parquet(&path).unwrap();
        assert_eq!(names[0], "t_us");
        assert_eq!(names[1], "x");
        assert_eq!(rows.len(), 20_000);
        assert_eq!(rows[19_999][0], Cell::Int(199_990_000));
        assert_eq!(rows[19_999][1], Cell::Float(199_990.0));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
