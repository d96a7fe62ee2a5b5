//! The paper's figures (Figs. 3-13) for one run or overlaid for several, drawn from the
//! full-rate signal: a [`FigureSink`] takes every step of a run into min/max envelopes
//! ([`super::envelope`]), so a sign law's chattering shows as a band, not as an aliased line.
//! Each controller keeps its colour in every figure; where one curve is four times or more
//! another over the steady-state window, a zoomed panel of the small ones follows.

use std::path::{Path, PathBuf};

use super::envelope::{Column, Envelope, spread};
use super::plots::{LegendEntry, Panel, PlotError, Trace, controller_color, draw};
use crate::control::ControllerKind;
use crate::runner::batch::StepSink;
use crate::sim::Snapshot;

type Extract = fn(&Snapshot) -> f64;

struct FigureSpec {
    /// Only for runs whose controller uses the observer (SMC's estimates are zero by design, so
    /// its "estimation error" would just be the disturbance).
    observer_only: bool,
    /// Add a zoomed panel where one curve dwarfs another.
    zoom: bool,
    file: &'static str,
    title: &'static str,
    panels: &'static [(&'static str, Extract)],
}

/// A zoomed panel is added when the largest curve's range over the window is this many times
/// a smaller one's or more (which then spans a quarter of the panel or less).
pub const ZOOM_RATIO: f64 = 4.0;

fn e_x(s: &Snapshot) -> f64 {
    s.state.pos_m.x - s.reference.pos_m.x
}
fn e_y(s: &Snapshot) -> f64 {
    s.state.pos_m.y - s.reference.pos_m.y
}
fn e_z(s: &Snapshot) -> f64 {
    s.state.pos_m.z - s.reference.pos_m.z
}

/// The figures drawn for every run, each panel one quantity (paper figure numbers in titles).
const FIGURES: &[FigureSpec] = &[
    FigureSpec {
        observer_only: false,
        zoom: true,
        file: "position_error.png",
        title: "Position error (paper Figs. 5, 11)",
        panels: &[("e_x (m)", e_x), ("e_y (m)", e_y), ("e_z (m)", e_z)],
    },
    FigureSpec {
        observer_only: false,
        zoom: true,
        file: "euler_angles.png",
        title: "Roll, pitch and heading error (paper Figs. 6, 12)",
        panels: &[
            ("phi (rad)", |s| s.state.euler_rad.x),
            ("theta (rad)", |s| s.state.euler_rad.y),
            ("e_h (rad)", |s| s.state.euler_rad.z - s.reference.yaw_rad),
        ],
    },
    FigureSpec {
        observer_only: false,
        zoom: false,
        file: "control_inputs.png",
        title: "Control inputs U (paper Figs. 7, 13)",
        panels: &[
            ("U1 (N)", |s| s.u_cmd[0]),
            ("U2 (N m)", |s| s.u_cmd[1]),
            ("U3 (N m)", |s| s.u_cmd[2]),
            ("U4 (N m)", |s| s.u_cmd[3]),
        ],
    },
    FigureSpec {
        observer_only: true,
        zoom: false,
        file: "observer_error_forces.png",
        title: "Observer estimation error e_d1 (paper Fig. 8)",
        panels: &[
            ("e_dx (N)", |s| s.d_true[0] - s.diag.d_hat[0]),
            ("e_dy (N)", |s| s.d_true[1] - s.diag.d_hat[1]),
            ("e_dz (N)", |s| s.d_true[2] - s.diag.d_hat[2]),
        ],
    },
    FigureSpec {
        observer_only: true,
        zoom: false,
        file: "observer_error_kinematics.png",
        title: "Observer estimation error e_d2, e_d4 (paper Fig. 9)",
        panels: &[
            ("e_dphi (rad/s)", |s| s.d_true[3] - s.diag.d_hat[3]),
            ("e_dtheta (rad/s)", |s| s.d_true[4] - s.diag.d_hat[4]),
            ("e_dpsi (rad/s)", |s| s.d_true[7] - s.diag.d_hat[7]),
        ],
    },
    FigureSpec {
        observer_only: true,
        zoom: false,
        file: "observer_error_moments.png",
        title: "Observer estimation error e_d3, e_d5 (paper Fig. 10)",
        panels: &[
            ("e_dp (N m)", |s| s.d_true[5] - s.diag.d_hat[5]),
            ("e_dq (N m)", |s| s.d_true[6] - s.diag.d_hat[6]),
            ("e_dr (N m)", |s| s.d_true[8] - s.diag.d_hat[8]),
        ],
    },
    FigureSpec {
        observer_only: false,
        zoom: false,
        file: "drag_disturbance.png",
        title: "Drag force disturbances (paper Fig. 3)",
        panels: &[
            ("d_wx (N)", |s| s.drag_n.x),
            ("d_wy (N)", |s| s.drag_n.y),
            ("d_wz (N)", |s| s.drag_n.z),
        ],
    },
    FigureSpec {
        observer_only: false,
        zoom: false,
        file: "failure_disturbance.png",
        title: "Rotor failure disturbances (paper Fig. 4)",
        panels: &[
            ("d_u1 (N)", |s| s.u_actual[0] - s.u_cmd[0]),
            ("d_uq (N m)", |s| s.u_actual[2] - s.u_cmd[2]),
            ("d_ur (N m)", |s| s.u_actual[3] - s.u_cmd[3]),
        ],
    },
];

/// Every panel's quantity, in figure order: the channels of a run's envelope.
fn extracts() -> impl Iterator<Item = Extract> {
    FIGURES
        .iter()
        .flat_map(|f| f.panels.iter().map(|(_, e)| *e))
}

/// The channel index of panel `p` of figure `f`.
fn channel(f: usize, p: usize) -> usize {
    FIGURES[..f].iter().map(|f| f.panels.len()).sum::<usize>() + p
}

/// A run's figure data, taken step by step at full rate (bounded memory at any duration).
#[derive(Debug, Clone)]
pub struct FigureSink {
    env: Envelope,
    extracts: Vec<Extract>,
    values: Vec<f64>,
    uses_observer: bool,
}

impl FigureSink {
    /// For a run of step `dt_us`.
    pub fn new(dt_us: u64) -> Self {
        let extracts: Vec<Extract> = extracts().collect();
        FigureSink {
            env: Envelope::new(extracts.len(), dt_us),
            values: vec![0.0; extracts.len()],
            extracts,
            uses_observer: false,
        }
    }

    /// The envelope: one channel per panel of every figure.
    pub fn envelope(&self) -> &Envelope {
        &self.env
    }

    /// Keep at most `max_bins` bins (see [`Envelope::compact`]).
    pub fn compact(&mut self, max_bins: usize) {
        self.env.compact(max_bins);
    }

    /// The channel of a figure's panel, by file name and panel index (for tests and callers
    /// that check a figure's data).
    pub fn channel_of(file: &str, panel: usize) -> Option<usize> {
        let f = FIGURES.iter().position(|f| f.file == file)?;
        (panel < FIGURES[f].panels.len()).then(|| channel(f, panel))
    }
}

impl StepSink for FigureSink {
    fn step(&mut self, snap: &Snapshot) -> std::io::Result<()> {
        for (v, f) in self.values.iter_mut().zip(&self.extracts) {
            *v = f(snap);
        }
        self.uses_observer |= snap.diag.d_hat != [0.0; 9];
        self.env.push(snap.time.as_micros(), &self.values);
        Ok(())
    }
}

/// One labelled run to draw.
pub struct Run<'a> {
    pub label: String,
    pub kind: ControllerKind,
    pub figures: &'a FigureSink,
}

/// Several runs of one controller (seeds) drawn as their spread: the median over the runs and
/// a band from the 10 % to the 90 % quantile (of each bin's least and largest values, so a
/// chattering signal's band is kept).
pub struct SpreadRun<'a> {
    pub label: String,
    pub kind: ControllerKind,
    pub runs: Vec<&'a FigureSink>,
}

/// What one trace of a figure is drawn from.
struct Source<'a> {
    label: String,
    kind: ControllerKind,
    uses_observer: bool,
    columns: Box<dyn Fn(usize) -> Vec<Column> + 'a>,
    all_zero: Box<dyn Fn(usize) -> bool + 'a>,
}

/// The range (max hi - min lo) of `cols` from `from_s` on.
fn range_from(cols: &[Column], from_s: f64) -> f64 {
    let (lo, hi) = cols
        .iter()
        .filter(|c| c.t0_s >= from_s)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), c| {
            (l.min(c.lo), h.max(c.hi))
        });
    if hi >= lo { hi - lo } else { 0.0 }
}

/// The panels of figure `f` for `sources`, or `None` when the figure has nothing to show: an
/// observer figure shows only the runs whose law uses the observer, and a figure whose every
/// line is zero is left out.
fn panels_of(
    f: usize,
    sources: &[Source<'_>],
    zoom_from_s: f64,
) -> Option<(Vec<Panel>, Vec<usize>)> {
    let fig = &FIGURES[f];
    let shown: Vec<usize> = (0..sources.len())
        .filter(|&i| !fig.observer_only || sources[i].uses_observer)
        .collect();
    if shown.is_empty() {
        return None;
    }
    // A figure of a disturbance the scenario does not have (no drag in scenario 2) would be
    // a flat line at zero: leave it out.
    if (0..fig.panels.len()).all(|p| shown.iter().all(|&i| (sources[i].all_zero)(channel(f, p)))) {
        return None;
    }
    let mut panels = Vec::new();
    for (p, (label, _)) in fig.panels.iter().enumerate() {
        let traces: Vec<Trace> = shown
            .iter()
            .map(|&i| Trace {
                label: sources[i].label.clone(),
                color: controller_color(sources[i].kind),
                cols: (sources[i].columns)(channel(f, p)),
            })
            .collect();
        let zoom = if fig.zoom && traces.len() > 1 {
            let ranges: Vec<f64> = traces
                .iter()
                .map(|t| range_from(&t.cols, zoom_from_s))
                .collect();
            let big = ranges.iter().cloned().fold(0.0, f64::max);
            let small: Vec<usize> = (0..traces.len())
                .filter(|&i| ranges[i] * ZOOM_RATIO <= big)
                .collect();
            let t_end = traces
                .iter()
                .flat_map(|t| t.cols.last())
                .map(|c| c.t1_s)
                .fold(f64::NEG_INFINITY, f64::max);
            (!small.is_empty() && big > 0.0 && t_end > zoom_from_s).then(|| Panel {
                y_label: format!("{label}, zoom"),
                traces: small
                    .iter()
                    .map(|&i| Trace {
                        label: traces[i].label.clone(),
                        color: traces[i].color,
                        cols: traces[i].cols.clone(),
                    })
                    .collect(),
                x_range_s: Some((zoom_from_s, t_end)),
            })
        } else {
            None
        };
        panels.push(Panel {
            y_label: (*label).to_string(),
            traces,
            x_range_s: None,
        });
        panels.extend(zoom);
    }
    Some((panels, shown))
}

fn draw_sources(
    dir: &Path,
    prefix: &str,
    subtitle: &str,
    sources: &[Source<'_>],
    zoom_from_s: f64,
) -> Result<Vec<PathBuf>, PlotError> {
    let mut written = Vec::new();
    for (f, fig) in FIGURES.iter().enumerate() {
        let Some((panels, shown)) = panels_of(f, sources, zoom_from_s) else {
            continue;
        };
        let legend: Vec<LegendEntry> = shown
            .iter()
            .map(|&i| LegendEntry {
                label: sources[i].label.clone(),
                color: controller_color(sources[i].kind),
            })
            .collect();
        let path = dir.join(format!("{prefix}{}", fig.file));
        draw(
            &path,
            &format!("{} - {subtitle}", fig.title),
            &legend,
            &panels,
        )?;
        written.push(path);
    }
    Ok(written)
}

/// Draw every figure for `runs` (overlaid) into `dir`, file names prefixed by `prefix`; zoomed
/// panels cover `zoom_from_s` (the steady-state window) to the end. Returns the files written.
pub fn draw_all(
    dir: &Path,
    prefix: &str,
    subtitle: &str,
    runs: &[Run<'_>],
    zoom_from_s: f64,
) -> Result<Vec<PathBuf>, PlotError> {
    let sources: Vec<Source<'_>> = runs
        .iter()
        .map(|r| Source {
            label: r.label.clone(),
            kind: r.kind,
            uses_observer: r.figures.uses_observer,
            columns: Box::new(move |ch| r.figures.env.columns(ch)),
            all_zero: Box::new(move |ch| r.figures.env.all_zero(ch)),
        })
        .collect();
    draw_sources(dir, prefix, subtitle, &sources, zoom_from_s)
}

/// Draw every figure for `groups`, each the spread of its runs (median line, 10-90 % band).
pub fn draw_spread(
    dir: &Path,
    prefix: &str,
    subtitle: &str,
    groups: &[SpreadRun<'_>],
    zoom_from_s: f64,
) -> Result<Vec<PathBuf>, PlotError> {
    let sources: Vec<Source<'_>> = groups
        .iter()
        .map(|g| {
            let envs: Vec<&Envelope> = g.runs.iter().map(|r| &r.env).collect();
            let envs2 = envs.clone();
            Source {
                label: g.label.clone(),
                kind: g.kind,
                uses_observer: g.runs.iter().any(|r| r.uses_observer),
                columns: Box::new(move |ch| spread(&envs, ch)),
                all_zero: Box::new(move |ch| envs2.iter().all(|e| e.all_zero(ch))),
            }
        })
        .collect();
    draw_sources(dir, prefix, subtitle, &sources, zoom_from_s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sink(f: impl Fn(u64, &mut Snapshot)) -> FigureSink {
        let mut s = FigureSink::new(10_000);
        for k in 0..100 {
            let mut snap = Snapshot {
                time: crate::time::SimTime(k * 10_000),
                ..Snapshot::default()
            };
            f(k, &mut snap);
            s.step(&snap).unwrap();
        }
        s
    }

    fn source<'a>(label: &str, kind: ControllerKind, s: &'a FigureSink) -> Source<'a> {
        Source {
            label: label.into(),
            kind,
            uses_observer: s.uses_observer,
            columns: Box::new(move |ch| s.env.columns(ch)),
            all_zero: Box::new(move |ch| s.env.all_zero(ch)),
        }
    }

    fn fig(file: &str) -> usize {
        FIGURES
            .iter()
            .position(|f| f.file == file)
            .expect("a figure")
    }

    #[test]
    fn observer_figures_leave_out_laws_without_an_observer_and_colours_follow_the_controller() {
        // "smc" never estimates (d_hat 0) and has no drag; "chadc" estimates and has drag.
        let smc = sink(|_, _| {});
        let chadc = sink(|_, s| {
            s.diag.d_hat[0] = 0.5;
            s.drag_n.x = -1.0;
        });
        let sources = [
            source("SMC", ControllerKind::Smc, &smc),
            source("CHADC sat", ControllerKind::ChadcSat, &chadc),
        ];
        let (p, shown) = panels_of(fig("observer_error_forces.png"), &sources, 0.0).expect("drawn");
        assert_eq!(shown, [1]);
        assert_eq!(p[0].traces.len(), 1);
        assert_eq!(
            p[0].traces[0].color,
            controller_color(ControllerKind::ChadcSat)
        );
        assert!(
            panels_of(fig("position_error.png"), &sources, 0.0).is_none(),
            "all zero"
        );
        let (p, _) = panels_of(fig("drag_disturbance.png"), &sources, 0.0).expect("drawn");
        assert_eq!(p[0].traces.len(), 2, "both runs, one with zero drag");
        assert!(panels_of(fig("drag_disturbance.png"), &sources[..1], 0.0).is_none());
        assert!(panels_of(fig("observer_error_forces.png"), &sources[..1], 0.0).is_none());
    }

    #[test]
    fn a_curve_a_hundred_times_smaller_gets_a_zoomed_panel_of_the_window() {
        let big = sink(|k, s| s.state.pos_m.x = if k > 50 { 0.5 } else { 0.0 });
        let small = sink(|k, s| s.state.pos_m.x = if k > 50 { 0.001 } else { 0.0 });
        let sources = [
            source("DOFL", ControllerKind::Dofl, &big),
            source("CHADC sat", ControllerKind::ChadcSat, &small),
        ];
        let (p, _) = panels_of(fig("position_error.png"), &sources, 0.3).expect("drawn");
        // e_x, its zoom (CHADC only, from 0.3 s), then e_y and e_z (all zero: no zoom).
        assert_eq!(
            p.len(),
            4,
            "{:?}",
            p.iter().map(|p| &p.y_label).collect::<Vec<_>>()
        );
        assert_eq!(p[1].y_label, "e_x (m), zoom");
        assert_eq!(p[1].traces.len(), 1);
        assert_eq!(p[1].traces[0].label, "CHADC sat");
        assert_eq!(p[1].x_range_s.map(|r| r.0), Some(0.3));
    }
}
