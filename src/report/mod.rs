//! Reports: the time series (CSV, streamed as the run goes), the run summary (JSON), the
//! paper's figures (PNG, from full-rate envelopes), box plots, and the `sim` command's outputs.
//! Reads snapshots; never touches the simulation.

pub mod envelope;
pub mod figures;
pub mod plots;
pub mod recording;
pub mod sim;
pub mod summary;

pub use recording::Recording;
pub use summary::Summary;

/// `x` as the shortest text that reads back as the same `f64`, zero as `0` (never `-0`).
pub fn number(x: f64) -> String {
    let mut s = String::new();
    recording::push_number(&mut s, x);
    s
}
