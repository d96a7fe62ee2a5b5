//! PNG plots with plotters and an embedded font (no system fonts needed).
//!
//! Time series are drawn from envelopes ([`super::envelope`]): per pixel column a translucent
//! band from the least to the largest value and an opaque line through the mean, so a signal
//! that chatters faster than a pixel shows as the band it is. Legends sit in a strip under the
//! title, outside every chart; the y-label area is sized to the widest tick label.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::envelope::{Column, quantile};
use crate::control::ControllerKind;

/// One signal of a panel: drawn as its band and middle line.
pub struct Trace {
    pub label: String,
    pub color: RGBColor,
    pub cols: Vec<Column>,
}

/// One panel of a figure: a y-axis label and its traces, over the traces' whole time span or
/// `x_range_s`.
pub struct Panel {
    pub y_label: String,
    pub traces: Vec<Trace>,
    pub x_range_s: Option<(f64, f64)>,
}

/// A legend entry.
#[derive(Debug, Clone, PartialEq)]
pub struct LegendEntry {
    pub label: String,
    pub color: RGBColor,
}

static FONT: Once = Once::new();
const FONT_BYTES: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

fn register_font() {
    FONT.call_once(|| {
        // The font is compiled in; registering it can only fail if the bytes are not a font.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT_BYTES);
    });
}

/// Error while drawing.
#[derive(Debug, thiserror::Error)]
#[error("plot {path}: {message}")]
pub struct PlotError {
    pub path: String,
    pub message: String,
}

/// The palette: one colour per controller kind, in `ControllerKind::ALL` order.
const PALETTE: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// The colour of a controller in every figure and box plot.
pub fn controller_color(kind: ControllerKind) -> RGBColor {
    let i = ControllerKind::ALL
        .iter()
        .position(|k| *k == kind)
        .unwrap_or(0);
    PALETTE[i % PALETTE.len()]
}

/// A y tick label with as many decimals as a tenth of the axis span needs (the mesh draws about
/// ten ticks), in scientific notation below a millionth, and never "-0.0".
fn tick_label(v: f64, span_y: f64) -> String {
    // A tick the axis arithmetic put a hair off zero is zero.
    let v = if v.abs() <= span_y.abs() * 1e-9 {
        0.0
    } else {
        v
    };
    let step = span_y / 10.0;
    let decimals = if step.is_finite() && step > 0.0 {
        (-step.log10().floor()).max(0.0) as usize
    } else {
        1
    };
    let s = if decimals > 6 {
        format!("{v:.1e}")
    } else {
        format!("{v:.decimals$}")
    };
    match s.strip_prefix('-') {
        Some(rest) if !rest.bytes().any(|b| (b'1'..=b'9').contains(&b)) => rest.to_string(),
        _ => s,
    }
}

const WIDTH_PX: u32 = 1000;
const PANEL_PX: u32 = 250;
const TITLE_FONT: u32 = 22;
const LEGEND_PX: u32 = 30;
const LABEL_FONT: u32 = 14;
const DESC_FONT: u32 = 16;
/// The band's opacity: overlaid bands stay visible through each other.
const BAND_ALPHA: f64 = 0.3;

fn err_at(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> PlotError + '_ {
    move |e| PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The legend strip: entries side by side, wrapping to a second line if needed.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    entries: &[LegendEntry],
) -> Result<(), String> {
    let style = TextStyle::from(("sans-serif", LABEL_FONT).into_font());
    let (w, _) = area.dim_in_pixel();
    let (mut x, mut y) = (80i32, 6i32);
    for e in entries {
        let (tw, _) = area
            .estimate_text_size(&e.label, &style)
            .map_err(|e| e.to_string())?;
        let needed = 28 + tw as i32 + 24;
        if x + needed > w as i32 && x > 80 {
            x = 80;
            y += 18;
        }
        area.draw(&PathElement::new(
            vec![(x, y + 8), (x + 22, y + 8)],
            e.color.stroke_width(3),
        ))
        .map_err(|e| e.to_string())?;
        area.draw(&Text::new(e.label.clone(), (x + 28, y), style.clone()))
            .map_err(|e| e.to_string())?;
        x += needed;
    }
    Ok(())
}

/// The pixel width the y tick labels of a `lo..hi` axis need.
fn tick_width<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, lo: f64, hi: f64) -> u32 {
    let style = TextStyle::from(("sans-serif", LABEL_FONT).into_font());
    let span = hi - lo;
    (0..=10)
        .map(|i| tick_label(lo + span * f64::from(i) / 10.0, span))
        .filter_map(|s| area.estimate_text_size(&s, &style).ok())
        .map(|(w, _)| w)
        .max()
        .unwrap_or(40)
}

/// Draw `panels` stacked vertically into a PNG at `path`, with `legend` in a strip under the
/// title.
pub fn draw(
    path: &Path,
    title: &str,
    legend: &[LegendEntry],
    panels: &[Panel],
) -> Result<(), PlotError> {
    register_font();
    let err = err_at(path);
    let height = TITLE_FONT + 20 + LEGEND_PX + PANEL_PX * panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (WIDTH_PX, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", TITLE_FONT))
        .map_err(|e| err(&e))?;
    let (legend_area, body) = root.split_vertically(LEGEND_PX);
    draw_legend(&legend_area, legend).map_err(|e| err(&e))?;
    let areas = body.split_evenly((panels.len().max(1), 1));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        draw_panel(area, panel).map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> Result<(), String> {
    let (mut t_min, mut t_max) = (f64::MAX, f64::MIN);
    for c in panel.traces.iter().flat_map(|t| &t.cols) {
        t_min = t_min.min(c.t0_s);
        t_max = t_max.max(c.t1_s);
    }
    if let Some((a, b)) = panel.x_range_s {
        (t_min, t_max) = (a, b);
    }
    if t_min.partial_cmp(&t_max) != Some(std::cmp::Ordering::Less) {
        (t_min, t_max) = (0.0, 1.0);
    }
    let in_x = |c: &Column| c.t1_s > t_min && c.t0_s < t_max;
    let (mut y_min, mut y_max) = (f64::MAX, f64::MIN);
    for c in panel
        .traces
        .iter()
        .flat_map(|t| &t.cols)
        .filter(|c| in_x(c))
    {
        for v in [c.lo, c.hi, c.mid] {
            if v.is_finite() {
                y_min = y_min.min(v);
                y_max = y_max.max(v);
            }
        }
    }
    if y_min > y_max {
        (y_min, y_max) = (-1.0, 1.0);
    }
    let pad = ((y_max - y_min) * 0.05).max(1e-9 * y_max.abs().max(1.0));
    let (lo, hi) = (y_min - pad, y_max + pad);
    let y_span = hi - lo;
    let label_area = tick_width(area, lo, hi) + 12 + DESC_FONT + 10;
    let mut chart = ChartBuilder::on(area)
        .margin(10)
        .margin_right(30)
        .x_label_area_size(35)
        .y_label_area_size(label_area)
        .build_cartesian_2d(t_min..t_max, lo..hi)
        .map_err(|e| e.to_string())?;
    let y_tick = |v: &f64| tick_label(*v, y_span);
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(panel.y_label.as_str())
        .y_label_formatter(&y_tick)
        .label_style(("sans-serif", LABEL_FONT))
        .axis_desc_style(("sans-serif", DESC_FONT))
        .draw()
        .map_err(|e| e.to_string())?;
    // Per pixel column, the union of the bins that fall in it: one band segment and one point
    // of the middle line (the mean of the bins' means). Each column's band fills the pixels up
    // to the next column's (bins coarser than pixels leave no gaps), but not past its own end.
    struct Px {
        px: i32,
        px_end: i32,
        t0: f64,
        t1: f64,
        x: f64,
        lo: f64,
        hi: f64,
        mid: f64,
        n: u32,
    }
    let per_pixel = |t: &Trace| -> Vec<Px> {
        let mut out: Vec<Px> = Vec::new();
        for c in t.cols.iter().filter(|c| in_x(c)) {
            let x = 0.5 * (c.t0_s + c.t1_s);
            let px = chart.backend_coord(&(x, lo)).0;
            let px_end = chart.backend_coord(&(c.t1_s.min(t_max), lo)).0;
            match out.last_mut() {
                Some(o) if o.px == px => {
                    o.lo = o.lo.min(c.lo);
                    o.hi = o.hi.max(c.hi);
                    o.mid += c.mid;
                    o.n += 1;
                    o.px_end = px_end;
                    o.t1 = c.t1_s;
                }
                _ => out.push(Px {
                    px,
                    px_end,
                    t0: c.t0_s,
                    t1: c.t1_s,
                    x,
                    lo: c.lo,
                    hi: c.hi,
                    mid: c.mid,
                    n: 1,
                }),
            }
        }
        for o in &mut out {
            o.mid /= f64::from(o.n);
        }
        out
    };
    let clamp = |v: f64| v.clamp(lo, hi);
    let pixels: Vec<Vec<Px>> = panel.traces.iter().map(per_pixel).collect();
    let plot = chart.plotting_area().strip_coord_spec();
    let base = chart.plotting_area().get_base_pixel();
    for (t, px) in panel.traces.iter().zip(&pixels) {
        let band = t.color.mix(BAND_ALPHA).stroke_width(1);
        for (j, p) in px.iter().enumerate() {
            if !(p.hi > p.lo && p.hi >= lo && p.lo <= hi) {
                continue;
            }
            let y_top = chart.backend_coord(&(p.x, clamp(p.hi))).1 - base.1;
            let y_bot = chart.backend_coord(&(p.x, clamp(p.lo))).1 - base.1;
            // Up to the next column when it follows without a gap in time, else to this one's end.
            let stop = match px.get(j + 1) {
                Some(n) if (n.t0 - p.t1).abs() <= 1e-9 * p.t1.abs().max(1.0) => n.px,
                Some(n) => n.px.min(p.px_end + 1),
                None => p.px_end + 1,
            };
            for x in p.px..stop.max(p.px + 1) {
                plot.draw(&PathElement::new(
                    vec![(x - base.0, y_top), (x - base.0, y_bot)],
                    band,
                ))
                .map_err(|e| e.to_string())?;
            }
        }
    }
    for (t, px) in panel.traces.iter().zip(&pixels) {
        // The middle line, broken where it leaves the y range (a zoomed panel).
        let line = t.color.stroke_width(1);
        let mut run: Vec<(f64, f64)> = Vec::new();
        let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
        for p in px {
            let (x, m) = (p.x, p.mid);
            if m.is_finite() && m >= lo && m <= hi {
                run.push((x, m));
            } else if !run.is_empty() {
                runs.push(std::mem::take(&mut run));
            }
        }
        runs.push(run);
        for r in runs.into_iter().filter(|r| !r.is_empty()) {
            chart
                .draw_series(LineSeries::new(r, line))
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

/// One box of a box plot: a group's values (non-finite ones are left out and counted).
pub struct BoxSpec {
    pub label: String,
    pub color: RGBColor,
    pub values: Vec<f64>,
}

/// Tukey box statistics: quartiles, whiskers at the most extreme values within 1.5 IQR, and
/// the values beyond them.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    pub whisker_lo: f64,
    pub whisker_hi: f64,
    pub outliers: Vec<f64>,
}

impl BoxStats {
    /// Of the finite values in `v`, if any.
    pub fn of(v: &[f64]) -> Option<BoxStats> {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return None;
        }
        let (q1, median, q3) = (
            quantile(&mut s, 0.25),
            quantile(&mut s, 0.5),
            quantile(&mut s, 0.75),
        );
        let iqr = q3 - q1;
        let (fence_lo, fence_hi) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
        let inside = s
            .iter()
            .copied()
            .filter(|x| (fence_lo..=fence_hi).contains(x));
        let whisker_lo = inside.clone().fold(f64::INFINITY, f64::min);
        let whisker_hi = inside.fold(f64::NEG_INFINITY, f64::max);
        let outliers = s
            .iter()
            .copied()
            .filter(|x| !(fence_lo..=fence_hi).contains(x))
            .collect();
        Some(BoxStats {
            q1,
            median,
            q3,
            whisker_lo,
            whisker_hi,
            outliers,
        })
    }
}

/// A box plot of `boxes` side by side, labels under each (split at ", " onto lines).
pub fn draw_boxes(
    path: &Path,
    title: &str,
    y_label: &str,
    boxes: &[BoxSpec],
) -> Result<(), PlotError> {
    register_font();
    let err = err_at(path);
    let n = boxes.len().max(1);
    let width = (140 + 110 * n as u32).max(700);
    let label_lines = boxes
        .iter()
        .map(|b| b.label.split(", ").count() + 1)
        .max()
        .unwrap_or(1) as u32;
    let height = 560 + 18 * label_lines;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", TITLE_FONT))
        .map_err(|e| err(&e))?;
    let stats: Vec<Option<BoxStats>> = boxes.iter().map(|b| BoxStats::of(&b.values)).collect();
    let (mut y_min, mut y_max) = (f64::MAX, f64::MIN);
    for s in stats.iter().flatten() {
        for v in s.outliers.iter().chain([&s.whisker_lo, &s.whisker_hi]) {
            y_min = y_min.min(*v);
            y_max = y_max.max(*v);
        }
    }
    if y_min > y_max {
        (y_min, y_max) = (0.0, 1.0);
    }
    let pad = ((y_max - y_min) * 0.05).max(1e-9 * y_max.abs().max(1.0));
    let (lo, hi) = (y_min - pad, y_max + pad);
    let span = hi - lo;
    let label_area = tick_width(&root, lo, hi) + 12 + DESC_FONT + 10;
    let mut chart = ChartBuilder::on(&root)
        .margin(15)
        .margin_right(25)
        .x_label_area_size(18 * label_lines + 12)
        .y_label_area_size(label_area)
        .build_cartesian_2d(-0.5..(n as f64 - 0.5), lo..hi)
        .map_err(|e| err(&e))?;
    let y_tick = |v: &f64| tick_label(*v, span);
    let no_x = |_: &f64| String::new();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n + 1)
        .x_label_formatter(&no_x)
        .y_desc(y_label)
        .y_label_formatter(&y_tick)
        .label_style(("sans-serif", LABEL_FONT))
        .axis_desc_style(("sans-serif", DESC_FONT))
        .draw()
        .map_err(|e| err(&e))?;
    let half = 0.3;
    for (i, (b, s)) in boxes.iter().zip(&stats).enumerate() {
        let x = i as f64;
        if let Some(s) = s {
            let c = b.color;
            chart
                .draw_series([
                    Rectangle::new([(x - half, s.q1), (x + half, s.q3)], c.mix(0.25).filled()),
                    Rectangle::new([(x - half, s.q1), (x + half, s.q3)], c.stroke_width(2)),
                ])
                .map_err(|e| err(&e))?;
            let segs = [
                vec![(x - half, s.median), (x + half, s.median)],
                vec![(x, s.q3), (x, s.whisker_hi)],
                vec![(x, s.q1), (x, s.whisker_lo)],
                vec![
                    (x - half / 2.0, s.whisker_hi),
                    (x + half / 2.0, s.whisker_hi),
                ],
                vec![
                    (x - half / 2.0, s.whisker_lo),
                    (x + half / 2.0, s.whisker_lo),
                ],
            ];
            for (k, seg) in segs.into_iter().enumerate() {
                let w = if k == 0 { 3 } else { 1 };
                chart
                    .draw_series([PathElement::new(seg, c.stroke_width(w))])
                    .map_err(|e| err(&e))?;
            }
            chart
                .draw_series(
                    s.outliers
                        .iter()
                        .map(|&v| Circle::new((x, v), 3, c.stroke_width(1))),
                )
                .map_err(|e| err(&e))?;
        }
        // The label under the box, one line per ", " part, then the count.
        let finite = b.values.iter().filter(|v| v.is_finite()).count();
        let mut lines: Vec<String> = b.label.split(", ").map(String::from).collect();
        lines.push(if finite == b.values.len() {
            format!("n = {finite}")
        } else {
            format!("n = {finite} (+{} not finite)", b.values.len() - finite)
        });
        let (px, py) = chart.backend_coord(&(x, lo));
        let style = TextStyle::from(("sans-serif", LABEL_FONT).into_font()).pos(
            plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ),
        );
        for (k, l) in lines.iter().enumerate() {
            root.draw(&Text::new(
                l.clone(),
                (px, py + 8 + 18 * k as i32),
                style.clone(),
            ))
            .map_err(|e| err(&e))?;
        }
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_carry_the_decimals_of_the_step_and_no_negative_zero() {
        assert_eq!(tick_label(-0.0, 1.4), "0.0");
        assert_eq!(tick_label(-0.00001, 1.4), "0.0");
        assert_eq!(tick_label(-0.2, 1.4), "-0.2");
        assert_eq!(tick_label(0.25, 0.05), "0.250");
        assert_eq!(tick_label(40.0, 120.0), "40");
        assert_eq!(tick_label(-3.0e-8, 1.0e-7), "-3.0e-8");
        assert_eq!(tick_label(-0.0, 1.0e-7), "0.0e0");
        assert_eq!(tick_label(-1.7e-24, 2.0e-8), "0.0e0");
    }

    #[test]
    fn every_controller_has_its_own_colour() {
        let colours: Vec<RGBColor> = ControllerKind::ALL
            .iter()
            .map(|k| controller_color(*k))
            .collect();
        for (i, a) in colours.iter().enumerate() {
            assert!(!colours[..i].contains(a), "{i}");
        }
    }

    #[test]
    fn box_statistics_are_tukey_s() {
        let mut v: Vec<f64> = (1..=9).map(f64::from).collect();
        v.push(100.0);
        v.push(f64::NAN);
        let s = BoxStats::of(&v).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (3.25, 5.5, 7.75));
        assert_eq!((s.whisker_lo, s.whisker_hi), (1.0, 9.0));
        assert_eq!(s.outliers, vec![100.0]);
        assert!(BoxStats::of(&[f64::NAN]).is_none());
    }
}
