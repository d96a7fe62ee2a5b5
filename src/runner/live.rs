//! `chadc-sitl run`: the command line of the live vehicle (or fleet), the vehicles' identities,
//! homes and tlog files. The tick threads, sockets and pacing are [`super::fleet`]'s; one vehicle
//! is a fleet of one.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};

use super::config::VehicleConfig;
use super::fleet::{self, FleetOptions, Member};
use super::station::Station;
use super::tlog_writer::TlogThread;
use super::vehicle::Vehicle;
use crate::autopilot::Param;
use crate::config::Scenario;
use crate::frames::Geodetic;
use crate::link::VehicleApi as _;
use crate::link::signing::{SigningKey, timestamp_from_unix_us};

/// `--speed`: a factor in (0, 1000], or `max` (as fast as the CPU allows; infinite here).
fn parse_speed(s: &str) -> Result<f64, String> {
    if s.eq_ignore_ascii_case("max") {
        return Ok(f64::INFINITY);
    }
    let v: f64 = s
        .parse()
        .map_err(|_| format!("`{s}` is neither a number nor `max`"))?;
    if v.is_finite() && v > 0.0 && v <= 1000.0 {
        Ok(v)
    } else {
        Err("--speed must be in (0, 1000], or max".to_owned())
    }
}

/// `chadc-sitl run`: the live vehicle, or `--vehicles N` of them.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// PX4-style instance I: system id 1+I, local ports 18570+I (GCS) and 14580+I (API), API
    /// remote port 14540+I up to 14549 (PX4's rule: every instance from 9 on sends to 14549).
    /// With --vehicles N, the first vehicle's instance (vehicle i is instance I+i).
    #[arg(long, default_value_t = 0)]
    pub instance: u8,
    /// Run N vehicles in this process: vehicle i is instance I+i (system id 1+I+i, its own
    /// ports, parameters, mission, tlog and failures), homes on a grid from --home-* (see
    /// --spacing) or from --positions.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=254))]
    pub vehicles: u16,
    /// Grid spacing of the vehicles' homes (m): vehicle i at row i / C (north), column i % C
    /// (east), C = --columns or the smallest C with C*C >= N.
    #[arg(long, default_value_t = 5.0)]
    pub spacing: f64,
    /// Grid columns (default: ceil(sqrt(N))).
    #[arg(long)]
    pub columns: Option<u16>,
    /// Homes from a file instead of the grid: one line per vehicle, `lat,lon[,alt]` (deg, deg,
    /// m AMSL; a missing altitude is --home-alt's); `#` starts a comment.
    #[arg(long)]
    pub positions: Option<PathBuf>,
    /// Serve every vehicle's GCS link from one socket (--gcs-local, default 18570+I): frames are
    /// routed by target system (0 or none: every vehicle), as mavlink-router users expect.
    #[arg(long)]
    pub gcs_local_shared: bool,
    /// Tick threads (default: one per core, at most one per vehicle).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Do not ask for real-time scheduling. By default the tick threads run under SCHED_FIFO
    /// priority 10 when the process may (root or CAP_SYS_NICE; otherwise normal scheduling, said
    /// at start), as PX4's POSIX build runs its tasks; only at `--speed` 1 or below (a faster run may keep
    /// its thread busy, and must not starve its own clients of the CPU).
    #[arg(long)]
    pub no_realtime: bool,
    /// Run this many times faster than real time, or `max` (as fast as the CPU allows, each
    /// datagram still handled within one tick). Streams, timeouts, TIMESYNC, SYSTEM_TIME and
    /// tlog stamps are on vehicle time.
    #[arg(long, default_value = "1", value_parser = parse_speed)]
    pub speed: f64,
    /// Scenario file (TOML): plant, controller, drag and turbulence from it; its gusts and
    /// failures run from the first takeoff on.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Mission to store at start (QGC .plan, or .waypoints): flown when Mission mode starts.
    /// With --vehicles, every vehicle stores it.
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// The GCS link's tlog (default: logs/chadc-sitl-<unix time>-<instance>.tlog); the API
    /// link's is written beside it, named with `-api` before the extension. One file per link:
    /// every frame that came in or went out on it. With --vehicles, `-<instance>` is added
    /// before the extension.
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// Do not write tlogs.
    #[arg(long)]
    pub no_tlog: bool,
    /// Print the parameter table (Markdown: name, type, default, range, unit, meaning) and exit.
    #[arg(long)]
    pub print_params: bool,
    /// Print tick lateness (p50/p99/max) and the real-time factor of every vehicle every 10 s and
    /// at exit.
    #[arg(long)]
    pub stats: bool,
    /// Stop after this much vehicle time (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Initial controller (default: CTL_TYPE's default).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(crate::control::ControllerKind::NAMES))]
    pub controller: Option<String>,
    /// What the flight code flies on: `estimated` (the default: the navigation estimator on the
    /// simulated sensors, as a real vehicle) or `truth` (the plant's true state). Sets
    /// SIM_NAV_SRC's initial value (1 or 0); docs/nav.md.
    #[arg(long, value_parser = ["truth", "estimated"])]
    pub nav: Option<String>,
    /// GCS link local address (default 127.0.0.1:18570+instance). With --vehicles, vehicle i
    /// binds this port + i (unless --gcs-local-shared).
    #[arg(long)]
    pub gcs_local: Option<SocketAddr>,
    /// GCS link remote address until a peer speaks (default 127.0.0.1:14550), shared by every
    /// vehicle.
    #[arg(long)]
    pub gcs_remote: Option<SocketAddr>,
    /// API link local address (default 127.0.0.1:14580+instance). With --vehicles, vehicle i
    /// binds this port + i.
    #[arg(long)]
    pub api_local: Option<SocketAddr>,
    /// API link remote address until a peer speaks (default 127.0.0.1:14540+instance, at most
    /// 14549: instances 9 and above all send to 14549, as PX4's do). With --vehicles, vehicle i
    /// sends to this port + i.
    #[arg(long)]
    pub api_remote: Option<SocketAddr>,
    /// Home latitude (deg) [default: the --mission plan's planned home, else 47.397742]. With
    /// --vehicles, the grid's origin (vehicle 0's home).
    #[arg(long, allow_negative_numbers = true)]
    pub home_lat: Option<f64>,
    /// Home longitude (deg) [default: the plan's, else 8.545594].
    #[arg(long, allow_negative_numbers = true)]
    pub home_lon: Option<f64>,
    /// Home altitude AMSL (m) [default: the plan's, else 488].
    #[arg(long, allow_negative_numbers = true)]
    pub home_alt: Option<f64>,
    /// MAVLink 2 signing key file (32 bytes, or 32 + an 8-byte little-endian timestamp, or 64
    /// hex digits): sign everything sent, refuse unsigned or badly signed frames (RADIO_STATUS
    /// excepted). The key and the last timestamp are written back at exit and on SETUP_SIGNING.
    #[arg(long)]
    pub signing_key: Option<PathBuf>,
}

impl Default for RunArgs {
    fn default() -> Self {
        RunArgs {
            instance: 0,
            vehicles: 1,
            spacing: 5.0,
            columns: None,
            positions: None,
            gcs_local_shared: false,
            threads: None,
            no_realtime: false,
            speed: 1.0,
            scenario: None,
            mission: None,
            tlog: None,
            no_tlog: false,
            print_params: false,
            stats: false,
            duration: None,
            controller: None,
            nav: None,
            gcs_local: None,
            gcs_remote: None,
            api_local: None,
            api_remote: None,
            home_lat: None,
            home_lon: None,
            home_alt: None,
            signing_key: None,
        }
    }
}

impl RunArgs {
    /// The vehicle configuration these arguments describe, with home from `--home-*`, else from
    /// `plan_home` (a preloaded plan's planned home), else PX4 SITL's default.
    pub fn vehicle_config(&self, plan_home: Option<Geodetic>) -> Result<VehicleConfig> {
        self.member_config(0, plan_home)
    }

    /// Vehicle `i`'s configuration (instance `--instance` + i; explicit local addresses and the
    /// API remote move up by i; its home is the grid point i, or line i of `--positions`, read
    /// by the caller into `homes`).
    fn member_config(&self, i: u16, plan_home: Option<Geodetic>) -> Result<VehicleConfig> {
        let instance = u16::from(self.instance) + i;
        anyhow::ensure!(
            instance < 254,
            "--instance plus --vehicles must stay below 254 (system ids 1..254)"
        );
        anyhow::ensure!(
            self.speed.is_infinite() || (self.speed > 0.0 && self.speed <= 1000.0),
            "--speed must be in (0, 1000], or max"
        );
        let home = self.origin(plan_home)?;
        let mut c = VehicleConfig::for_instance(instance as u8);
        c.home = home;
        let shift = |a: SocketAddr| -> Result<SocketAddr> {
            let port = a
                .port()
                .checked_add(i)
                .with_context(|| format!("{a} plus vehicle {i} is past the last port"))?;
            Ok(SocketAddr::new(a.ip(), port))
        };
        let shared = self.gcs_local_shared;
        c.gcs_local = match self.gcs_local {
            Some(a) if !shared => shift(a)?,
            Some(a) => a,
            None if shared => VehicleConfig::for_instance(self.instance).gcs_local,
            None => c.gcs_local,
        };
        c.gcs_remote = self.gcs_remote.unwrap_or(c.gcs_remote);
        c.api_local = match self.api_local {
            Some(a) => shift(a)?,
            None => c.api_local,
        };
        c.api_remote = match self.api_remote {
            Some(a) => shift(a)?,
            None => c.api_remote,
        };
        Ok(c)
    }

    /// `--home-*`, else the plan's home, else PX4 SITL's.
    fn origin(&self, plan_home: Option<Geodetic>) -> Result<Geodetic> {
        let base = plan_home.unwrap_or_default();
        let home = Geodetic {
            lat_deg: self.home_lat.unwrap_or(base.lat_deg),
            lon_deg: self.home_lon.unwrap_or(base.lon_deg),
            alt_amsl_m: self.home_alt.unwrap_or(base.alt_amsl_m),
        };
        check_home(&home)?;
        Ok(home)
    }

    /// Every vehicle's home: the grid about the origin, or `positions` (the lines of
    /// `--positions`, already read).
    fn homes(&self, plan_home: Option<Geodetic>, positions: Option<&str>) -> Result<Vec<Geodetic>> {
        let n = usize::from(self.vehicles);
        let origin = self.origin(plan_home)?;
        if let Some(text) = positions {
            let homes = parse_positions(text, origin.alt_amsl_m)?;
            anyhow::ensure!(
                homes.len() >= n,
                "--positions lists {} positions for {n} vehicles",
                homes.len()
            );
            return Ok(homes.into_iter().take(n).collect());
        }
        anyhow::ensure!(
            self.spacing.is_finite() && (0.0..=1000.0).contains(&self.spacing),
            "--spacing must be within 0 .. 1000 m"
        );
        let cols = match self.columns {
            Some(c) => {
                anyhow::ensure!(c >= 1, "--columns must be at least 1");
                usize::from(c)
            }
            None => (1..=n).find(|c| c * c >= n).unwrap_or(1),
        };
        Ok((0..n)
            .map(|i| {
                let ned = nalgebra::Vector3::new(
                    (i / cols) as f64 * self.spacing,
                    (i % cols) as f64 * self.spacing,
                    0.0,
                );
                crate::frames::ned_to_geodetic(&origin, ned)
            })
            .collect())
    }
}

fn check_home(home: &Geodetic) -> Result<()> {
    anyhow::ensure!(
        home.lat_deg.abs() < 89.0 && home.lon_deg.abs() <= 180.0 && home.alt_amsl_m.is_finite(),
        "home must be a latitude within +-89 deg, a longitude within +-180 deg and a finite altitude"
    );
    Ok(())
}

/// `--positions`: `lat,lon[,alt]` per line; blank lines and `#` comments skipped.
fn parse_positions(text: &str, default_alt_m: f64) -> Result<Vec<Geodetic>> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        let num = |s: &str| -> Result<f64> {
            s.parse::<f64>()
                .with_context(|| format!("--positions line {}: `{s}` is not a number", n + 1))
        };
        anyhow::ensure!(
            f.len() == 2 || f.len() == 3,
            "--positions line {}: want lat,lon[,alt], got `{line}`",
            n + 1
        );
        let home = Geodetic {
            lat_deg: num(f[0])?,
            lon_deg: num(f[1])?,
            alt_amsl_m: if f.len() == 3 {
                num(f[2])?
            } else {
                default_alt_m
            },
        };
        check_home(&home).with_context(|| format!("--positions line {}", n + 1))?;
        out.push(home);
    }
    Ok(out)
}

/// One link's tlog, stamped by the caller (Unix start time plus vehicle time), written by the
/// process's tlog writer thread (see [`super::tlog_writer`]).
pub struct Tlog(Option<TlogThread>);

impl Tlog {
    /// No log.
    pub fn none() -> Self {
        Tlog(None)
    }

    fn create(path: &Path) -> Result<Self> {
        let w = TlogThread::create(path)
            .with_context(|| format!("creating the tlog {}", path.display()))?;
        tracing::info!("tlog: {}", path.display());
        Ok(Tlog(Some(w)))
    }

    /// Append `frame` stamped `unix_us` (never waits on the disk).
    pub fn write(&mut self, unix_us: u64, frame: &[u8]) {
        if let Some(w) = self.0.as_mut() {
            w.write(unix_us, frame);
        }
    }

    /// Once per tick: hand what is buffered to the writer when it is due (`now`: wall clock).
    pub fn pump(&mut self, now: std::time::Instant) {
        if let Some(w) = self.0.as_mut() {
            w.pump(now);
        }
    }

    /// Push the buffered frames to the file (the log protocol is about to read it).
    pub fn flush(&mut self) {
        if let Some(w) = self.0.as_mut() {
            w.flush();
        }
    }

    /// The write failure that stopped this tlog, once (the runner tells every peer).
    pub fn take_failure(&mut self) -> Option<String> {
        self.0.as_mut().and_then(TlogThread::take_failure)
    }

    /// Write what is buffered, close, and report frames written and lost.
    pub fn finish(&mut self, link: &str) -> Result<()> {
        if let Some(w) = self.0.take() {
            let r = w.finish();
            match r.failure {
                Some(f) => tracing::error!(
                    "{link} tlog: write failed ({f}); logging stopped: {} frames written, {} lost",
                    r.written,
                    r.lost
                ),
                None if r.lost > 0 => tracing::warn!(
                    "{link} tlog: {} frames written, {} lost (the disk could not keep up)",
                    r.written,
                    r.lost
                ),
                None => tracing::info!("{link} tlog: {} frames written", r.written),
            }
        }
        Ok(())
    }
}

/// Write `station`'s signing key and its latest timestamp back to `path`.
pub fn save_signing_key(path: Option<&Path>, station: &Station) {
    let (Some(path), Some(key)) = (path, station.signing_key()) else {
        return;
    };
    if let Err(e) = std::fs::write(path, key.to_bytes()) {
        tracing::warn!("signing key: writing {} failed: {e}", path.display());
    }
}

/// The tlog paths of the GCS and the API link: `--tlog PATH` names the GCS link's, the API
/// link's is beside it with `-api` before the extension (one file per link, so each holds one
/// sequence of our frames and log tools count no false losses).
fn tlog_paths(args: &RunArgs, instance: u8) -> (PathBuf, PathBuf) {
    let gcs = match &args.tlog {
        Some(p) if args.vehicles > 1 => {
            let stem = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            match p.extension() {
                Some(ext) => {
                    p.with_file_name(format!("{stem}-{instance}.{}", ext.to_string_lossy()))
                }
                None => p.with_file_name(format!("{stem}-{instance}")),
            }
        }
        Some(p) => p.clone(),
        None => {
            let secs = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            PathBuf::from(format!("logs/chadc-sitl-{secs}-{instance}.tlog"))
        }
    };
    let stem = gcs
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let api = match gcs.extension() {
        Some(ext) => gcs.with_file_name(format!("{stem}-api.{}", ext.to_string_lossy())),
        None => gcs.with_file_name(format!("{stem}-api")),
    };
    (gcs, api)
}

/// Run the live vehicle (or `--vehicles N`) until Ctrl-C / SIGTERM (or `--duration`).
pub fn run(args: RunArgs) -> Result<()> {
    if args.print_params {
        print!("{}", crate::autopilot::params::markdown_table());
        return Ok(());
    }
    use std::io::IsTerminal as _;
    let _ = tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        // Colour only on a terminal: logs redirected to files or CI stay plain text.
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
    let started = Instant::now();
    let unix_start_us = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);
    let n = args.vehicles;
    let fleet = n > 1;
    // A plan is read first: its planned home is where the vehicle starts unless --home-* say otherwise.
    let plan = match &args.mission {
        Some(path) => Some((path, crate::plan::load(path)?)),
        None => None,
    };
    let plan_home = plan.as_ref().and_then(|(_, p)| p.home);
    let positions = match &args.positions {
        Some(p) => {
            Some(std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)
        }
        None => None,
    };
    let homes = args.homes(plan_home, positions.as_deref())?;
    let scenario = match &args.scenario {
        Some(p) => Some(Scenario::load(p)?),
        None => None,
    };
    let controller = match &args.controller {
        Some(name) => Some(name.parse::<crate::control::ControllerKind>()?),
        None => None,
    };
    let signing_key = match &args.signing_key {
        Some(path) => {
            let bytes = std::fs::read(path)
                .with_context(|| format!("reading the signing key {}", path.display()))?;
            let key = SigningKey::parse(&bytes)
                .with_context(|| format!("the signing key {}", path.display()))?;
            tracing::info!(
                "signing: every frame signed, unsigned frames refused (key {})",
                path.display()
            );
            Some(key)
        }
        None => None,
    };
    let mut members = Vec::with_capacity(usize::from(n));
    for (i, home) in (0..n).zip(homes) {
        let mut config = args.member_config(i, plan_home)?;
        config.home = home;
        config.unix_start_us = unix_start_us;
        // The tlogs' paths are decided first: the vehicle's log protocol serves their directory.
        let tlog_paths = (!args.no_tlog).then(|| tlog_paths(&args, config.instance));
        config.tlogs = tlog_paths
            .iter()
            .flat_map(|(gcs, api)| [gcs.clone(), api.clone()])
            .collect();
        let mut vehicle = Vehicle::new(scenario.as_ref(), &config)?;
        if let Some(kind) = controller {
            vehicle
                .set_param(Param::CtlType, f64::from(kind.ctl_type()))
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        if let Some(nav) = args.nav.as_deref() {
            let src = crate::nav::NavSource::from_name(nav)
                .ok_or_else(|| anyhow::anyhow!("--nav must be truth or estimated, got {nav}"))?;
            let v = src.to_param();
            vehicle
                .set_param(Param::SimNavSrc, v)
                .map_err(|e| anyhow::anyhow!("{e}"))?;
        }
        if let Some((path, plan)) = &plan {
            let items = plan.items.len();
            vehicle
                .preload_plan(plan.clone())
                .with_context(|| format!("storing the mission of {}", path.display()))?;
            if i == 0 {
                tracing::info!(
                    "mission: {} items from {}{}",
                    items,
                    path.display(),
                    if fleet { " (every vehicle)" } else { "" }
                );
            }
        }
        let tlogs = match &tlog_paths {
            None => [Tlog::none(), Tlog::none()],
            Some((gcs, api)) => [Tlog::create(gcs)?, Tlog::create(api)?],
        };
        let who = if fleet {
            format!("vehicle {i}: ")
        } else {
            String::new()
        };
        for (name, local, remote) in [
            ("GCS", config.gcs_local, config.gcs_remote),
            ("API", config.api_local, config.api_remote),
        ] {
            tracing::info!(
                "{who}{name} link: local udp {local} -> remote udp {remote} (sysid {}, compid 1; every peer that addresses us is served)",
                config.system_id
            );
        }
        tracing::info!(
            "{who}landed and disarmed at {:.7}, {:.7}, {:.1} m AMSL; controller {}; flies on the {} state (SIM_NAV_SRC); speed x{}",
            config.home.lat_deg,
            config.home.lon_deg,
            config.home.alt_amsl_m,
            crate::control::ControllerKind::from_ctl_type(vehicle.params().i(Param::CtlType))
                .map(|k| k.name())
                .unwrap_or("?"),
            vehicle.nav_source().name(),
            if args.speed.is_finite() {
                args.speed.to_string()
            } else {
                "max".to_owned()
            }
        );
        config.signing_key = args.signing_key.clone();
        let mut station = Station::new(vehicle, &config);
        // Signing timestamps start at the wall clock of vehicle time 0 (a SETUP_SIGNING key too).
        station.set_signing(signing_key.as_ref(), timestamp_from_unix_us(unix_start_us));
        members.push(Member {
            config,
            station,
            tlogs,
        });
    }
    let cores = std::thread::available_parallelism()
        .map(|c| c.get())
        .unwrap_or(1);
    let threads = args.threads.unwrap_or(cores).clamp(1, usize::from(n));
    let opts = FleetOptions {
        speed: args.speed,
        end_us: args.duration.map(|d| (d.max(0.0) * 1e6) as u64),
        stats: args.stats,
        threads,
        gcs_shared: args
            .gcs_local_shared
            .then(|| members.first().map(|m| m.config.gcs_local))
            .flatten(),
        unix_start_us,
        realtime_priority: (!args.no_realtime).then_some(10),
        started,
    };
    let stop = Arc::new(AtomicBool::new(false));
    fleet::run(members, &opts, stop)?;
    Ok(())
}

/// Ctrl-C or SIGTERM.
pub(super) async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        run: RunArgs,
    }

    #[test]
    fn the_api_remote_port_follows_px4_s_rule_and_help_says_so() {
        for (instance, port) in [
            (0, 14540),
            (1, 14541),
            (8, 14548),
            (9, 14549),
            (10, 14549),
            (42, 14549),
        ] {
            let args = RunArgs {
                instance,
                ..RunArgs::default()
            };
            let c = args.vehicle_config(None).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(c.api_remote.port(), port, "instance {instance}");
            assert_eq!(c.api_local.port(), 14580 + u16::from(instance));
        }
        let help = <Cli as clap::CommandFactory>::command()
            .render_long_help()
            .to_string();
        assert!(help.contains("14549"), "{help}");
    }

    #[test]
    fn each_link_has_its_own_tlog_the_api_one_named_after_the_gcs_one() {
        let args = RunArgs {
            tlog: Some(PathBuf::from("out/flight.tlog")),
            ..RunArgs::default()
        };
        assert_eq!(
            tlog_paths(&args, 0),
            (
                PathBuf::from("out/flight.tlog"),
                PathBuf::from("out/flight-api.tlog")
            )
        );
        let args = RunArgs {
            tlog: Some(PathBuf::from("flight")),
            ..RunArgs::default()
        };
        assert_eq!(tlog_paths(&args, 0).1, PathBuf::from("flight-api"));
        let (gcs, api) = tlog_paths(&RunArgs::default(), 3);
        let (gcs, api) = (gcs.to_string_lossy(), api.to_string_lossy());
        assert!(
            gcs.starts_with("logs/chadc-sitl-") && gcs.ends_with("-3.tlog"),
            "{gcs}"
        );
        assert_eq!(api, gcs.replace("-3.tlog", "-3-api.tlog"));
    }
}
