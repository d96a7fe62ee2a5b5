//! Min/max envelopes of full-rate signals, for figures that do not alias.
//!
//! A figure is about a thousand pixels wide and a run has 100 000 steps or more. Taking every
//! n-th step (as the CSV does) draws a sign law that alternates every step as a steady line at
//! one of its two values. Instead every step goes into a bin of fixed width in time, which keeps
//! the least, largest, first and last value and the sum: drawn as a vertical band per bin from
//! the least to the largest value (what an oscilloscope's peak-detect mode and LTTB-style
//! decimation do), a chattering signal shows as the band it is, and the mean as a line inside.
//!
//! The number of bins is bounded ([`MAX_BINS`]): when a run outlasts them, neighbouring bins
//! merge pairwise and the width doubles, so memory is fixed whatever the duration.

/// The most bins an envelope holds: about two per pixel column of a figure.
pub const MAX_BINS: usize = 2048;

/// One bin of one signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bin {
    /// Finite samples seen.
    pub n: u32,
    pub min: f64,
    pub max: f64,
    pub sum: f64,
    /// The first and last sample, in time order.
    pub first: f64,
    pub last: f64,
}

impl Bin {
    const EMPTY: Bin = Bin {
        n: 0,
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        sum: 0.0,
        first: f64::NAN,
        last: f64::NAN,
    };

    #[inline]
    fn add(&mut self, v: f64) {
        if !v.is_finite() {
            return;
        }
        if self.n == 0 {
            self.first = v;
        }
        self.n += 1;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.sum += v;
        self.last = v;
    }

    /// `a` followed by `b`.
    fn merged(a: &Bin, b: &Bin) -> Bin {
        match (a.n, b.n) {
            (0, _) => *b,
            (_, 0) => *a,
            _ => Bin {
                n: a.n + b.n,
                min: a.min.min(b.min),
                max: a.max.max(b.max),
                sum: a.sum + b.sum,
                first: a.first,
                last: b.last,
            },
        }
    }

    /// The mean of the samples (NaN for an empty bin).
    pub fn mean(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            self.sum / f64::from(self.n)
        }
    }
}

/// A drawable column: the time span and the band `[lo, hi]` with its middle line `mid`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column {
    pub t0_s: f64,
    pub t1_s: f64,
    pub lo: f64,
    pub hi: f64,
    pub mid: f64,
}

/// Envelopes of `channels` signals sampled together, sharing one set of bins.
#[derive(Debug, Clone)]
pub struct Envelope {
    channels: usize,
    t0_us: Option<u64>,
    bin_us: u64,
    used: usize,
    /// `MAX_BINS * channels`, bin-major.
    bins: Vec<Bin>,
}

impl Envelope {
    /// An envelope of `channels` signals starting with bins one step (`dt_us`) wide. Allocates
    /// all its memory now.
    pub fn new(channels: usize, dt_us: u64) -> Self {
        Envelope {
            channels,
            t0_us: None,
            bin_us: dt_us.max(1),
            used: 0,
            bins: vec![Bin::EMPTY; MAX_BINS * channels],
        }
    }

    /// Signals in it.
    pub fn channels(&self) -> usize {
        self.channels
    }

    /// Bins in use.
    pub fn len(&self) -> usize {
        self.used
    }

    /// Nothing pushed yet.
    pub fn is_empty(&self) -> bool {
        self.used == 0
    }

    /// Width of a bin (us).
    pub fn bin_us(&self) -> u64 {
        self.bin_us
    }

    /// Start of bin 0 (us).
    pub fn t0_us(&self) -> u64 {
        self.t0_us.unwrap_or(0)
    }

    /// The samples of every channel at time `t_us` (non-decreasing from call to call).
    pub fn push(&mut self, t_us: u64, values: &[f64]) {
        let t0 = *self.t0_us.get_or_insert(t_us);
        let mut b = (t_us.saturating_sub(t0) / self.bin_us) as usize;
        while b >= MAX_BINS {
            self.halve();
            b = (t_us.saturating_sub(t0) / self.bin_us) as usize;
        }
        self.used = self.used.max(b + 1);
        if self.bins.len() < self.used * self.channels {
            // Compacted earlier: take the full size back.
            self.bins.resize(MAX_BINS * self.channels, Bin::EMPTY);
        }
        let row = &mut self.bins[b * self.channels..(b + 1) * self.channels];
        for (bin, &v) in row.iter_mut().zip(values) {
            bin.add(v);
        }
    }

    /// Merge neighbouring bins pairwise; the width doubles.
    fn halve(&mut self) {
        let c = self.channels;
        let half = self.used.div_ceil(2);
        for j in 0..half {
            for ch in 0..c {
                let a = self.bins[2 * j * c + ch];
                let b = if 2 * j + 1 < self.used {
                    self.bins[(2 * j + 1) * c + ch]
                } else {
                    Bin::EMPTY
                };
                self.bins[j * c + ch] = Bin::merged(&a, &b);
            }
        }
        let end = (self.used.max(half) * c).min(self.bins.len());
        for bin in &mut self.bins[(half * c).min(end)..end] {
            *bin = Bin::EMPTY;
        }
        self.used = half;
        self.bin_us *= 2;
    }

    /// Bin `i` of channel `ch`.
    pub fn bin(&self, i: usize, ch: usize) -> &Bin {
        &self.bins[i * self.channels + ch]
    }

    /// The time span of bin `i` (s).
    pub fn span_s(&self, i: usize) -> (f64, f64) {
        let t0 = self.t0_us() + i as u64 * self.bin_us;
        (t0 as f64 * 1e-6, (t0 + self.bin_us) as f64 * 1e-6)
    }

    /// Merge bins until at most `max_bins` are used, and give back the memory of the rest (an
    /// envelope kept for a figure drawn later).
    pub fn compact(&mut self, max_bins: usize) {
        while self.used > max_bins.max(1) {
            self.halve();
        }
        self.bins.truncate(self.used * self.channels);
        self.bins.shrink_to_fit();
    }

    /// A copy with bins `bin_us` wide (a power-of-two multiple of this one's width).
    pub fn coarsened(&self, bin_us: u64) -> Envelope {
        let mut e = self.clone();
        while e.bin_us < bin_us && !e.is_empty() {
            e.halve();
        }
        e
    }

    /// Channel `ch` as drawable columns, empty bins left out. Each band also reaches the
    /// previous bin's last sample, so the step from one bin to the next is drawn, as a line
    /// through the full-rate samples would be.
    pub fn columns(&self, ch: usize) -> Vec<Column> {
        let mut out = Vec::with_capacity(self.used);
        let mut prev_last = f64::NAN;
        for i in 0..self.used {
            let b = self.bin(i, ch);
            if b.n == 0 {
                continue;
            }
            let (t0_s, t1_s) = self.span_s(i);
            let (lo, hi) = if prev_last.is_finite() {
                (b.min.min(prev_last), b.max.max(prev_last))
            } else {
                (b.min, b.max)
            };
            out.push(Column {
                t0_s,
                t1_s,
                lo,
                hi,
                mid: b.mean(),
            });
            prev_last = b.last;
        }
        out
    }

    /// Whether every sample of channel `ch` is zero (or there are none).
    pub fn all_zero(&self, ch: usize) -> bool {
        (0..self.used).all(|i| {
            let b = self.bin(i, ch);
            b.n == 0 || (b.min == 0.0 && b.max == 0.0)
        })
    }
}

/// The `q` quantile (0..1) of `v` by linear interpolation between order statistics; NaN when
/// `v` is empty. Sorts `v`.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (v.len() - 1) as f64;
    let (i, frac) = (pos.floor() as usize, pos - pos.floor());
    if i + 1 < v.len() {
        v[i] + frac * (v[i + 1] - v[i])
    } else {
        v[i]
    }
}

/// Over several runs of one signal (same bin width): per bin, the median of the runs' means
/// and the band from the 10 % quantile of their least values to the 90 % quantile of their
/// largest. Bins no run has are left out.
pub fn spread(runs: &[&Envelope], ch: usize) -> Vec<Column> {
    let Some(width) = runs.iter().map(|e| e.bin_us()).max() else {
        return Vec::new();
    };
    let runs: Vec<Envelope> = runs.iter().map(|e| e.coarsened(width)).collect();
    let n_bins = runs.iter().map(|e| e.len()).max().unwrap_or(0);
    let cols: Vec<Vec<Option<Column>>> = runs.iter().map(|e| columns_by_bin(e, ch)).collect();
    let mut out = Vec::with_capacity(n_bins);
    let (mut lo, mut hi, mut mid) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n_bins {
        lo.clear();
        hi.clear();
        mid.clear();
        let mut span = None;
        for c in cols.iter().filter_map(|c| c.get(i).copied().flatten()) {
            lo.push(c.lo);
            hi.push(c.hi);
            mid.push(c.mid);
            span = Some((c.t0_s, c.t1_s));
        }
        if let Some((t0_s, t1_s)) = span {
            out.push(Column {
                t0_s,
                t1_s,
                lo: quantile(&mut lo, 0.1),
                hi: quantile(&mut hi, 0.9),
                mid: quantile(&mut mid, 0.5),
            });
        }
    }
    out
}

/// [`Envelope::columns`] indexed by bin (None for empty bins).
fn columns_by_bin(e: &Envelope, ch: usize) -> Vec<Option<Column>> {
    let mut out = vec![None; e.len()];
    let t0 = e.t0_us() as f64 * 1e-6;
    let w = e.bin_us() as f64 * 1e-6;
    for c in e.columns(ch) {
        let i = ((c.t0_s - t0) / w).round() as usize;
        if let Some(slot) = out.get_mut(i) {
            *slot = Some(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A chattering signal: a slow ramp plus a sign law alternating every step, and a jump.
    fn signal(k: u64) -> f64 {
        let chatter = if k.is_multiple_of(2) { 0.38 } else { -0.38 };
        let jump = if k >= 60_000 { 2.0 } else { 0.0 };
        1e-5 * k as f64 + chatter + jump
    }

    #[test]
    fn each_bin_holds_the_least_and_largest_sample_of_the_full_rate_signal() {
        let steps = 100_000u64;
        let dt_us = 1000;
        let mut e = Envelope::new(2, dt_us);
        for k in 0..steps {
            e.push(k * dt_us, &[signal(k), 1.0]);
        }
        assert!(e.len() <= MAX_BINS && e.len() > MAX_BINS / 2, "{}", e.len());
        let per_bin = e.bin_us() / dt_us;
        assert_eq!(
            per_bin, 64,
            "widths double from one step: 100 000 steps in 2048 bins"
        );
        for i in 0..e.len() {
            let ks = (i as u64 * per_bin)..((i as u64 + 1) * per_bin).min(steps);
            let want_min = ks.clone().map(signal).fold(f64::INFINITY, f64::min);
            let want_max = ks.clone().map(signal).fold(f64::NEG_INFINITY, f64::max);
            let want_mean = ks.clone().map(signal).sum::<f64>() / ks.clone().count() as f64;
            let b = e.bin(i, 0);
            assert_eq!((b.min, b.max), (want_min, want_max), "bin {i}");
            assert!((b.mean() - want_mean).abs() < 1e-12, "bin {i}");
            assert_eq!(b.first, signal(ks.start));
            assert_eq!(b.last, signal(ks.end - 1));
            assert_eq!(e.bin(i, 1).min, 1.0);
        }
        // Drawn: the band spans the chatter everywhere, and the bin after the jump reaches
        // back to the sample before it.
        let cols = e.columns(0);
        assert!(cols.iter().all(|c| c.hi - c.lo >= 0.76 - 1e-9));
        let jump = cols
            .iter()
            .position(|c| c.t1_s > 60.0)
            .expect("bins after the jump");
        assert!(
            cols[jump].lo < 1.0 && cols[jump].hi > 2.0,
            "{:?}",
            cols[jump]
        );
    }

    #[test]
    fn coarsening_and_spread_over_runs() {
        let mut a = Envelope::new(1, 1000);
        let mut b = Envelope::new(1, 1000);
        for k in 0..4096u64 {
            a.push(k * 1000, &[1.0]);
        }
        for k in 0..2000u64 {
            b.push(k * 1000, &[3.0]);
        }
        assert_eq!((a.bin_us(), b.bin_us()), (2000, 1000));
        let c = b.coarsened(2000);
        assert_eq!((c.bin_us(), c.len()), (2000, 1000));
        assert_eq!(c.bin(0, 0).n, 2);
        let s = spread(&[&a, &b], 0);
        assert_eq!(s.len(), 2048);
        assert!((s[0].mid - 2.0).abs() < 1e-12 && s[0].lo < 1.3 && s[0].hi > 2.7);
        assert_eq!(s[1500].mid, 1.0, "only run a is that long");
        let mut v = vec![3.0, 1.0, 2.0, 4.0];
        assert_eq!(quantile(&mut v, 0.5), 2.5);
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert!(quantile(&mut [], 0.5).is_nan());
    }
}
