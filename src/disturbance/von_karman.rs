//! Von Karman turbulence, Eq. 20-22, as docs/design.md 2.9 makes it precise.
//!
//! Each filter `G(s) = K H(tau s)` with `tau = L / V` is realised in controllable canonical form
//! in *normalised* time `t' = t / tau` (`dx/dt = (A x + B w) / tau`, `y = C x`), so the
//! realisation stays well conditioned however `V` and `L` change. Each filter is driven by its
//! own band-limited white noise: a zero-order hold of `N(0, P / Ts)` samples with sample time
//! `Ts` and noise power `P = pi`, which makes the output RMS equal to sigma. The outputs `u, v, w`
//! are added to the inertial x, y, z wind.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// What `V` in Eq. 20 is measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum SpeedReference {
    /// Airspeed relative to the mean wind, floored at 1 m/s (our default).
    #[default]
    Airspeed,
    /// The paper's literal "quadrotor speed" (ground speed), floored at 0.1 m/s.
    GroundSpeed,
}

impl SpeedReference {
    /// The floor applied to `V` (m/s).
    pub fn floor_mps(self) -> f64 {
        match self {
            SpeedReference::Airspeed => 1.0,
            SpeedReference::GroundSpeed => 0.1,
        }
    }
}

/// Turbulence settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TurbulenceConfig {
    /// Whether turbulence is added to the mean wind.
    pub enabled: bool,
    /// `W20`, wind speed at 6 m (m/s); docs/design.md 2.9 uses the standard 15 m/s.
    pub w20_mps: f64,
    /// What `V` is.
    pub speed_reference: SpeedReference,
    /// Noise sample (hold) time `Ts` (s).
    pub sample_time_s: f64,
    /// Noise power `P`; the sample variance is `P / Ts`.
    pub noise_power: f64,
    /// `z` is clamped to at least this altitude in Eq. 21-22 (m).
    pub min_altitude_m: f64,
    /// Seed of the noise; absent: the scenario's seed.
    pub seed: Option<u64>,
}

impl Default for TurbulenceConfig {
    fn default() -> Self {
        TurbulenceConfig {
            enabled: false,
            w20_mps: 15.0,
            speed_reference: SpeedReference::Airspeed,
            sample_time_s: 0.1,
            noise_power: std::f64::consts::PI,
            min_altitude_m: 1.0,
            seed: None,
        }
    }
}

impl TurbulenceConfig {
    /// Check the values; the message names the field.
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("turbulence.w20_mps", self.w20_mps, self.w20_mps >= 0.0),
            (
                "turbulence.sample_time_s",
                self.sample_time_s,
                self.sample_time_s > 0.0,
            ),
            (
                "turbulence.noise_power",
                self.noise_power,
                self.noise_power >= 0.0,
            ),
            (
                "turbulence.min_altitude_m",
                self.min_altitude_m,
                self.min_altitude_m > 0.0,
            ),
        ];
        for (name, v, ok) in checks {
            if !(v.is_finite() && ok) {
                return Err(format!("{name} is out of range: {v}"));
            }
        }
        Ok(())
    }
}

/// Turbulence scale lengths `(L_u, L_v, L_w)` (m) and intensities `(sigma_u, sigma_v, sigma_w)`
/// (m/s) at altitude `z_m` (already clamped), Eq. 21-22.
#[inline]
pub fn scales(z_m: f64, w20_mps: f64) -> ([f64; 3], [f64; 3]) {
    let base = 0.177 + 0.000823 * z_m;
    let l_uv = z_m / base.powf(1.2);
    let sigma_w = 0.1 * w20_mps;
    let sigma_uv = sigma_w / base.powf(0.4);
    ([l_uv, l_uv, z_m], [sigma_uv, sigma_uv, sigma_w])
}

/// Monic denominators and numerators of Eq. 20's shaping filters in `s' = tau s`.
/// u: (1 + 0.25 s') / (1 + 1.357 s' + 0.1987 s'^2).
const U_DEN: [f64; 2] = [1.0 / 0.1987, 1.357 / 0.1987]; // a0, a1
const U_NUM: [f64; 2] = [1.0 / 0.1987, 0.25 / 0.1987]; // n0, n1
/// v, w: (1 + 2.7478 s' + 0.3398 s'^2) / (1 + 2.9958 s' + 1.9754 s'^2 + 0.1539 s'^3).
const VW_DEN: [f64; 3] = [1.0 / 0.1539, 2.9958 / 0.1539, 1.9754 / 0.1539];
const VW_NUM: [f64; 3] = [1.0 / 0.1539, 2.7478 / 0.1539, 0.3398 / 0.1539];

/// A strictly proper filter of order `N` in controllable canonical form, normalised time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Canonical<const N: usize> {
    den: [f64; N],
    num: [f64; N],
    x: [f64; N],
}

impl<const N: usize> Canonical<N> {
    fn new(den: [f64; N], num: [f64; N]) -> Self {
        Canonical {
            den,
            num,
            x: [0.0; N],
        }
    }

    #[inline]
    fn deriv(&self, x: &[f64; N], w: f64) -> [f64; N] {
        let mut d = [0.0; N];
        d[..(N - 1)].copy_from_slice(&x[1..]);
        let mut last = w;
        for i in 0..N {
            last -= self.den[i] * x[i];
        }
        d[N - 1] = last;
        d
    }

    /// Advance by `h = dt / tau` in normalised time (RK4, input held; sub-stepped so each
    /// sub-step stays well inside RK4's stability region).
    #[inline]
    fn step(&mut self, h: f64, w: f64) {
        let n_sub = (h / 0.1).ceil().max(1.0) as usize;
        let h = h / n_sub as f64;
        for _ in 0..n_sub {
            let x0 = self.x;
            let k1 = self.deriv(&x0, w);
            let mut xt = [0.0; N];
            for i in 0..N {
                xt[i] = x0[i] + 0.5 * h * k1[i];
            }
            let k2 = self.deriv(&xt, w);
            for i in 0..N {
                xt[i] = x0[i] + 0.5 * h * k2[i];
            }
            let k3 = self.deriv(&xt, w);
            for i in 0..N {
                xt[i] = x0[i] + h * k3[i];
            }
            let k4 = self.deriv(&xt, w);
            for i in 0..N {
                self.x[i] = x0[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }

    #[inline]
    fn output(&self) -> f64 {
        let mut y = 0.0;
        for i in 0..N {
            y += self.num[i] * self.x[i];
        }
        y
    }
}

/// The three turbulence filters, their noise and its generator.
#[derive(Debug)]
pub struct VonKarman {
    cfg: TurbulenceConfig,
    u: Canonical<2>,
    v: Canonical<3>,
    w: Canonical<3>,
    rng: [StdRng; 3],
    normal: Normal<f64>,
    noise: [f64; 3],
    sample_us: u64,
    next_sample_us: u64,
    output_mps: [f64; 3],
}

impl VonKarman {
    /// Filters at rest, noise seeded with `seed`.
    pub fn new(cfg: &TurbulenceConfig, seed: u64) -> Self {
        let var = cfg.noise_power / cfg.sample_time_s;
        // A zero standard deviation is valid; only a negative/NaN one fails, which validate() refuses.
        let normal = Normal::new(0.0, var.max(0.0).sqrt())
            .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("zero sd is valid"));
        // One independent stream per filter.
        let stream =
            |i: u64| StdRng::seed_from_u64(seed ^ 0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i + 1));
        VonKarman {
            cfg: *cfg,
            u: Canonical::new(U_DEN, U_NUM),
            v: Canonical::new(VW_DEN, VW_NUM),
            w: Canonical::new(VW_DEN, VW_NUM),
            rng: [stream(0), stream(1), stream(2)],
            normal,
            noise: [0.0; 3],
            sample_us: ((cfg.sample_time_s * 1e6).round() as u64).max(1),
            next_sample_us: 0,
            output_mps: [0.0; 3],
        }
    }

    /// The configuration in force.
    pub fn config(&self) -> &TurbulenceConfig {
        &self.cfg
    }

    /// The last output `(u, v, w)` (m/s), added to the inertial x, y, z wind.
    pub fn output(&self) -> [f64; 3] {
        self.output_mps
    }

    /// Output at `t_us`, then advance the filters by `dt_s` at altitude `z_m` and speed `speed_mps`
    /// (before the floor). The output is held over the step.
    pub fn step(&mut self, t_us: u64, dt_s: f64, z_m: f64, speed_mps: f64) -> [f64; 3] {
        if t_us >= self.next_sample_us {
            for i in 0..3 {
                self.noise[i] = self.normal.sample(&mut self.rng[i]);
            }
            self.next_sample_us = t_us + self.sample_us;
        }
        let z = if z_m.is_finite() {
            z_m.max(self.cfg.min_altitude_m)
        } else {
            self.cfg.min_altitude_m
        };
        let v = if speed_mps.is_finite() {
            speed_mps.max(self.cfg.speed_reference.floor_mps())
        } else {
            1.0
        };
        let (l, sigma) = scales(z, self.cfg.w20_mps);
        let gain = |k: f64, li: f64, si: f64| si * (k * li / (std::f64::consts::PI * v)).sqrt();
        self.output_mps = [
            gain(2.0, l[0], sigma[0]) * self.u.output(),
            gain(1.0, l[1], sigma[1]) * self.v.output(),
            gain(1.0, l[2], sigma[2]) * self.w.output(),
        ];
        self.u.step(dt_s * v / l[0], self.noise[0]);
        self.v.step(dt_s * v / l[1], self.noise[1]);
        self.w.step(dt_s * v / l[2], self.noise[2]);
        self.output_mps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(seed: u64, n: usize, dt: f64) -> Vec<[f64; 3]> {
        let cfg = TurbulenceConfig {
            enabled: true,
            ..Default::default()
        };
        let mut vk = VonKarman::new(&cfg, seed);
        let dt_us = (dt * 1e6) as u64;
        (0..n)
            .map(|k| vk.step(k as u64 * dt_us, dt, 10.0, 10.0))
            .collect()
    }

    /// Long-run RMS within 10 % of sigma_u, sigma_v, sigma_w at fixed altitude and airspeed.
    #[test]
    fn long_run_rms_matches_sigma() {
        let dt = 0.01;
        let n = 4_000_000; // 40 000 s: thousands of correlation times of the slowest filter
        let series = run(7, n, dt);
        let (_, sigma) = scales(10.0, 15.0);
        for axis in 0..3 {
            let ms: f64 = series.iter().map(|s| s[axis] * s[axis]).sum::<f64>() / n as f64;
            let rms = ms.sqrt();
            assert!(
                (rms / sigma[axis] - 1.0).abs() < 0.10,
                "axis {axis}: rms {rms} sigma {}",
                sigma[axis]
            );
        }
    }

    #[test]
    fn same_seed_same_series_other_seed_other() {
        let a = run(42, 5000, 0.001);
        let b = run(42, 5000, 0.001);
        let c = run(43, 5000, 0.001);
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().any(|s| s[0] != 0.0));
    }

    #[test]
    fn scales_follow_eq21_eq22() {
        let (l, s) = scales(10.0, 15.0);
        let base: f64 = 0.177 + 0.00823;
        assert!((l[0] - 10.0 / base.powf(1.2)).abs() < 1e-12 && l[2] == 10.0);
        assert!((s[2] - 1.5).abs() < 1e-12 && (s[0] - 1.5 / base.powf(0.4)).abs() < 1e-12);
    }
}
