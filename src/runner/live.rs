//! The real-time loop: one tokio task owns the [`Station`] (the vehicle and its links) and the
//! two links' sockets. A `select!` waits for a datagram on either socket or the next tick
//! deadline; ticks are paced against the wall clock from a fixed start (deadline
//! `k * dt / speed`), so the rate never drifts, and missed deadlines are caught up by ticking
//! back to back. Everything happens in this one task: deterministic order, no locks.
//!
//! Owns sockets, pacing, shutdown, the run statistics and the tlog files; everything the
//! vehicle says and answers comes from the station.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use tokio::net::UdpSocket;

use super::config::VehicleConfig;
use super::station::{LinkOutput, Output, Station, link_name};
use super::tlog_writer::TlogThread;
use super::vehicle::Vehicle;
use crate::autopilot::Param;
use crate::autopilot::Severity;
use crate::config::Scenario;
use crate::frames::Geodetic;
use crate::link::signing::{SigningKey, timestamp_from_unix_us};
use crate::link::{LinkKind, VehicleApi};

/// Ticks later than this behind schedule are dropped (the vehicle slows instead of racing).
const MAX_CATCH_UP: Duration = Duration::from_millis(500);
/// A tick may run this much before its deadline. tokio's timer has a 1 ms granularity (it
/// rounds a deadline up to the next millisecond), so waking half a millisecond early bounds
/// the offset from the deadline by half a millisecond either way; the average rate is exact.
const EARLY: Duration = Duration::from_micros(500);

/// `chadc-sitl run`: the live vehicle.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// PX4-style instance I: system id 1+I, local ports 18570+I (GCS) and 14580+I (API), API
    /// remote port 14540+I up to 14549 (PX4's rule: every instance from 9 on sends to 14549).
    #[arg(long, default_value_t = 0)]
    pub instance: u8,
    /// Run this many times faster than real time (streams and timeouts are on vehicle time).
    #[arg(long, default_value_t = 1.0)]
    pub speed: f64,
    /// Scenario file (TOML): plant, controller, drag and turbulence from it; its gusts and
    /// failures run from the first takeoff on.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Mission to store at start (QGC .plan, or .waypoints): flown when Mission mode starts.
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// The GCS link's tlog (default: logs/chadc-sitl-<unix time>-<instance>.tlog); the API
    /// link's is written beside it, named with `-api` before the extension. One file per link:
    /// every frame that came in or went out on it.
    #[arg(long)]
    pub tlog: Option<PathBuf>,
    /// Do not write tlogs.
    #[arg(long)]
    pub no_tlog: bool,
    /// Print the parameter table (Markdown: name, type, default, range, unit, meaning) and exit.
    #[arg(long)]
    pub print_params: bool,
    /// Print tick lateness (p50/p99/max) and the real-time factor every 10 s and at exit.
    #[arg(long)]
    pub stats: bool,
    /// Stop after this much vehicle time (s).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Initial controller (default: CTL_TYPE's default).
    #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(crate::control::ControllerKind::NAMES))]
    pub controller: Option<String>,
    /// GCS link local address (default 127.0.0.1:18570+instance).
    #[arg(long)]
    pub gcs_local: Option<SocketAddr>,
    /// GCS link remote address until a peer speaks (default 127.0.0.1:14550).
    #[arg(long)]
    pub gcs_remote: Option<SocketAddr>,
    /// API link local address (default 127.0.0.1:14580+instance).
    #[arg(long)]
    pub api_local: Option<SocketAddr>,
    /// API link remote address until a peer speaks (default 127.0.0.1:14540+instance, at most
    /// 14549: instances 9 and above all send to 14549, as PX4's do).
    #[arg(long)]
    pub api_remote: Option<SocketAddr>,
    /// Home latitude (deg) [default: the --mission plan's planned home, else 47.397742].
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
            speed: 1.0,
            scenario: None,
            mission: None,
            tlog: None,
            no_tlog: false,
            print_params: false,
            stats: false,
            duration: None,
            controller: None,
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
        anyhow::ensure!(self.instance < 254, "--instance must be below 254");
        anyhow::ensure!(
            self.speed.is_finite() && self.speed > 0.0 && self.speed <= 1000.0,
            "--speed must be in (0, 1000]"
        );
        let base = plan_home.unwrap_or_default();
        let home = Geodetic {
            lat_deg: self.home_lat.unwrap_or(base.lat_deg),
            lon_deg: self.home_lon.unwrap_or(base.lon_deg),
            alt_amsl_m: self.home_alt.unwrap_or(base.alt_amsl_m),
        };
        anyhow::ensure!(
            home.lat_deg.abs() < 89.0 && home.lon_deg.abs() <= 180.0 && home.alt_amsl_m.is_finite(),
            "home must be a latitude within +-89 deg, a longitude within +-180 deg and a finite altitude"
        );
        let mut c = VehicleConfig::for_instance(self.instance);
        c.home = home;
        c.gcs_local = self.gcs_local.unwrap_or(c.gcs_local);
        c.gcs_remote = self.gcs_remote.unwrap_or(c.gcs_remote);
        c.api_local = self.api_local.unwrap_or(c.api_local);
        c.api_remote = self.api_remote.unwrap_or(c.api_remote);
        Ok(c)
    }
}

/// Tick lateness histogram: 10 µs buckets up to 100 ms (fixed size: no allocation per tick).
struct Lateness {
    buckets: Vec<u32>,
    count: u64,
    max_us: u64,
}

impl Lateness {
    const BUCKET_US: u64 = 10;
    fn new() -> Self {
        Lateness {
            buckets: vec![0; 10_001],
            count: 0,
            max_us: 0,
        }
    }
    fn record(&mut self, late: Duration) {
        let us = late.as_micros() as u64;
        let i = ((us / Self::BUCKET_US) as usize).min(self.buckets.len() - 1);
        self.buckets[i] += 1;
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }
    fn quantile_us(&self, q: f64) -> u64 {
        let want = (self.count as f64 * q).ceil() as u64;
        let mut acc = 0u64;
        for (i, n) in self.buckets.iter().enumerate() {
            acc += u64::from(*n);
            if acc >= want.max(1) {
                return (i as u64 + 1) * Self::BUCKET_US;
            }
        }
        self.max_us
    }
}

/// One link's sockets, tlog and counters.
struct Wire {
    kind: LinkKind,
    /// Receives (tokio: the loop waits on it).
    socket: UdpSocket,
    /// Sends: a plain handle to the same socket. A tokio socket's `try_send_to` answers
    /// WouldBlock without trying until the runtime has polled the socket's readiness once, which
    /// it had not yet done when the first tick's frames went out: they were lost. A `sendto` on
    /// this handle always reaches the kernel (non-blocking: a full socket buffer drops the frame).
    sender: std::net::UdpSocket,
    tlog: Tlog,
    sent: u64,
    dropped: u64,
}

impl Wire {
    fn name(&self) -> &'static str {
        link_name(self.kind)
    }

    /// Log the frames that came in, send the frames to send; a frame is logged only once it went
    /// out (one that could not be sent is counted as dropped, not logged).
    fn transmit(&mut self, out: &LinkOutput) {
        for f in out.rx_frames() {
            self.tlog.write(f);
        }
        for f in out.tx_frames() {
            // Every peer gets every frame (link::peers); logged once if it reached any.
            let mut reached = false;
            for dest in out.dests() {
                match self.sender.send_to(f, dest) {
                    Ok(_) => {
                        self.sent += 1;
                        reached = true;
                    }
                    Err(_) => self.dropped += 1,
                }
            }
            if reached {
                self.tlog.write(f);
            }
        }
    }
}

fn transmit(wires: &mut [Wire; 2], output: &Output) {
    for w in wires.iter_mut() {
        w.transmit(output.link(w.kind));
    }
}

struct Tlog(Option<TlogThread>);

impl Tlog {
    fn create(path: &Path) -> Result<Self> {
        let w = TlogThread::create(path)
            .with_context(|| format!("creating the tlog {}", path.display()))?;
        tracing::info!("tlog: {}", path.display());
        Ok(Tlog(Some(w)))
    }

    fn write(&mut self, frame: &[u8]) {
        if let Some(w) = self.0.as_ref() {
            let us = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| d.as_micros() as u64)
                .unwrap_or(0);
            w.write(us, frame);
        }
    }

    /// Push the buffered frames to the file (the log protocol is about to read it).
    fn flush(&mut self) {
        if let Some(w) = self.0.as_ref() {
            w.flush();
        }
    }

    /// The write failure that stopped this tlog, once.
    fn take_failure(&self) -> Option<String> {
        self.0.as_ref().and_then(TlogThread::take_failure)
    }

    fn finish(&mut self, link: &str) -> Result<()> {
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

/// Tell every link's peers (STATUSTEXT CRITICAL) that a tlog stopped.
fn report_tlog_failures(wires: &mut [Wire; 2], station: &mut Station) {
    for k in 0..wires.len() {
        if let Some(e) = wires[k].tlog.take_failure() {
            let text = format!(
                "{} tlog write failed, logging stopped: {e}",
                wires[k].name()
            );
            tracing::error!("{text}");
            transmit(wires, station.announce(Severity::Critical, &text));
        }
    }
}

/// Write the signing key and its latest timestamp back to `path`.
fn save_signing_key(path: Option<&Path>, station: &Station) {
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
    let gcs = args.tlog.clone().unwrap_or_else(|| {
        let secs = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0);
        PathBuf::from(format!("logs/chadc-sitl-{secs}-{instance}.tlog"))
    });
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

/// Run the live vehicle until Ctrl-C / SIGTERM (or `--duration`).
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
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?;
    rt.block_on(run_async(args))
}

async fn shutdown_signal() {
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

async fn run_async(args: RunArgs) -> Result<()> {
    let started = Instant::now();
    // A plan is read first: its planned home is where the vehicle starts unless --home-* say otherwise.
    let plan = match &args.mission {
        Some(path) => Some((path, crate::plan::load(path)?)),
        None => None,
    };
    let mut config = args.vehicle_config(plan.as_ref().and_then(|(_, p)| p.home))?;
    // The tlogs' paths are decided first: the vehicle's log protocol serves their directory.
    let tlog_paths = (!args.no_tlog).then(|| tlog_paths(&args, config.instance));
    config.tlogs = tlog_paths
        .iter()
        .flat_map(|(gcs, api)| [gcs.clone(), api.clone()])
        .collect();
    let scenario = match &args.scenario {
        Some(p) => Some(Scenario::load(p)?),
        None => None,
    };
    let mut vehicle = Vehicle::new(scenario.as_ref(), &config)?;
    if let Some(name) = &args.controller {
        let kind: crate::control::ControllerKind = name.parse()?;
        vehicle
            .set_param(Param::CtlType, f64::from(kind.ctl_type()))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    if let Some((path, plan)) = plan {
        let n = plan.items.len();
        vehicle
            .preload_plan(plan)
            .with_context(|| format!("storing the mission of {}", path.display()))?;
        tracing::info!(
            "mission: {} items from {}; home {:.7}, {:.7}, {:.1} m AMSL",
            n,
            path.display(),
            config.home.lat_deg,
            config.home.lon_deg,
            config.home.alt_amsl_m
        );
    }
    let bind = |kind: LinkKind, addr: SocketAddr, tlog: Tlog| -> Result<Wire> {
        let what = link_name(kind);
        let s = std::net::UdpSocket::bind(addr)
            .with_context(|| format!("binding the {what} link to {addr}"))?;
        s.set_nonblocking(true)?;
        let sender = s
            .try_clone()
            .with_context(|| format!("cloning the {what} socket"))?;
        let socket =
            UdpSocket::from_std(s).with_context(|| format!("registering the {what} socket"))?;
        Ok(Wire {
            kind,
            socket,
            sender,
            tlog,
            sent: 0,
            dropped: 0,
        })
    };
    let (tlog_gcs, tlog_api) = match &tlog_paths {
        None => (Tlog(None), Tlog(None)),
        Some((gcs, api)) => (Tlog::create(gcs)?, Tlog::create(api)?),
    };
    let mut wires = [
        bind(LinkKind::Gcs, config.gcs_local, tlog_gcs)?,
        bind(LinkKind::Api, config.api_local, tlog_api)?,
    ];
    let mut station = Station::new(vehicle, &config);
    if let Some(path) = &args.signing_key {
        let bytes = std::fs::read(path)
            .with_context(|| format!("reading the signing key {}", path.display()))?;
        let key = SigningKey::parse(&bytes)
            .with_context(|| format!("the signing key {}", path.display()))?;
        let now_us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        station.set_signing(Some(&key), timestamp_from_unix_us(now_us));
        tracing::info!(
            "signing: frames signed, unsigned frames refused (key {})",
            path.display()
        );
    } else {
        // A SETUP_SIGNING may set a key later: its timestamps run from now.
        let now_us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_micros() as u64)
            .unwrap_or(0);
        station.set_signing(None, timestamp_from_unix_us(now_us));
    }
    // First heartbeat (and every stream) at once.
    transmit(&mut wires, station.tick());
    let first_frames_ms = started.elapsed().as_secs_f64() * 1e3;
    for w in &wires {
        let local = w
            .socket
            .local_addr()
            .map(|a| a.to_string())
            .unwrap_or_default();
        tracing::info!(
            "{} link: local udp {} -> remote udp {} (sysid {}, compid 1; every peer that addresses us is served)",
            w.name(),
            local,
            station.peer(w.kind),
            config.system_id
        );
    }
    let vehicle = station.vehicle();
    tracing::info!(
        "vehicle: landed and disarmed at {:.6}, {:.6}, {:.1} m AMSL; controller {}; speed x{}; first heartbeat sent {:.1} ms after start",
        config.home.lat_deg,
        config.home.lon_deg,
        config.home.alt_amsl_m,
        crate::control::ControllerKind::from_ctl_type(vehicle.params().i(Param::CtlType))
            .map(|k| k.name())
            .unwrap_or("?"),
        args.speed,
        first_frames_ms
    );

    let tick_wall = Duration::from_secs_f64(vehicle.dt_s() / args.speed);
    let end_us = args.duration.map(|d| (d.max(0.0) * 1e6) as u64);
    let mut lateness = Lateness::new();
    let mut epoch = Instant::now();
    let mut ticks_since_epoch: u64 = 0;
    let mut next_deadline = epoch + tick_wall;
    let mut dropped_ticks: u64 = 0;
    let wall0 = Instant::now();
    let vt0 = vehicle.time_us();
    let mut last_stats = Instant::now();
    let mut buf_gcs = vec![0u8; 65_536];
    let mut buf_api = vec![0u8; 65_536];
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);

    loop {
        tokio::select! {
            biased;
            _ = &mut shutdown => break,
            _ = tokio::time::sleep_until((next_deadline - EARLY).into()) => {
                // Every tick due (or due within EARLY), back to back; each one's lateness counts.
                loop {
                    let now = Instant::now();
                    if next_deadline > now + EARLY {
                        break;
                    }
                    lateness.record(now.saturating_duration_since(next_deadline));
                    if station.take_log_flush_request() {
                        // The log protocol lists the tlogs on this tick: all they hold so far.
                        for w in wires.iter_mut() {
                            w.tlog.flush();
                        }
                    }
                    transmit(&mut wires, station.tick());
                    report_tlog_failures(&mut wires, &mut station);
                    if station.take_key_change() {
                        save_signing_key(args.signing_key.as_deref(), &station);
                    }
                    ticks_since_epoch += 1;
                    next_deadline = epoch + tick_wall.mul_f64(ticks_since_epoch as f64 + 1.0);
                    let now = Instant::now();
                    if now > next_deadline + MAX_CATCH_UP {
                        // Far behind (suspended, overloaded): restart the schedule from now.
                        let behind = now.duration_since(next_deadline);
                        dropped_ticks += (behind.as_secs_f64() / tick_wall.as_secs_f64()) as u64;
                        epoch = now;
                        ticks_since_epoch = 0;
                        next_deadline = epoch + tick_wall;
                        tracing::warn!(
                            "fell {:.0} ms behind real time; schedule restarted",
                            behind.as_secs_f64() * 1e3
                        );
                        break;
                    }
                }
                if end_us.is_some_and(|e| station.vehicle().time_us() >= e) {
                    break;
                }
                if args.stats && last_stats.elapsed() >= Duration::from_secs(10) {
                    last_stats = Instant::now();
                    log_stats(&lateness, wall0, vt0, station.vehicle(), args.speed, dropped_ticks);
                    log_guard_stats(&station);
                }
            }
            // A datagram on one link: handle it, then give the other link one datagram too, so a
            // flood on one socket can neither starve the other nor (the tick branch comes first)
            // the vehicle.
            r = wires[0].socket.recv_from(&mut buf_gcs) => {
                if let Ok((n, from)) = r {
                    transmit(&mut wires, station.on_datagram(LinkKind::Gcs, &buf_gcs[..n], from));
                }
                if let Ok((n, from)) = wires[1].socket.try_recv_from(&mut buf_api) {
                    transmit(&mut wires, station.on_datagram(LinkKind::Api, &buf_api[..n], from));
                }
            }
            r = wires[1].socket.recv_from(&mut buf_api) => {
                if let Ok((n, from)) = r {
                    transmit(&mut wires, station.on_datagram(LinkKind::Api, &buf_api[..n], from));
                }
                if let Ok((n, from)) = wires[0].socket.try_recv_from(&mut buf_gcs) {
                    transmit(&mut wires, station.on_datagram(LinkKind::Gcs, &buf_gcs[..n], from));
                }
            }
        }
    }
    if args.stats {
        log_stats(
            &lateness,
            wall0,
            vt0,
            station.vehicle(),
            args.speed,
            dropped_ticks,
        );
        log_guard_stats(&station);
    }
    save_signing_key(args.signing_key.as_deref(), &station);
    for w in wires.iter_mut() {
        w.tlog.finish(w.name())?;
        tracing::info!(
            "{} link: {}",
            w.name(),
            station.link(w.kind).guard().stats().summary()
        );
        let s = station.link(w.kind).stats();
        tracing::info!(
            "{} link: {} datagrams / {} frames in, {} frames out, {} dropped (socket full or unreachable)",
            w.name(),
            s.rx_datagrams,
            s.rx_frames,
            w.sent,
            w.dropped
        );
    }
    tracing::info!(
        "stopped at vehicle time {:.1} s",
        station.vehicle().time_us() as f64 * 1e-6
    );
    Ok(())
}

/// Each link's budgets, refusals per reason and signing verdicts (`--stats`).
fn log_guard_stats(station: &Station) {
    for kind in [LinkKind::Gcs, LinkKind::Api] {
        tracing::info!(
            "stats: {} link: {}",
            link_name(kind),
            station.link(kind).guard().stats().summary()
        );
    }
}

fn log_stats(
    lateness: &Lateness,
    wall0: Instant,
    vt0: u64,
    vehicle: &Vehicle,
    speed: f64,
    dropped: u64,
) {
    let wall_s = wall0.elapsed().as_secs_f64();
    let vt_s = (vehicle.time_us() - vt0) as f64 * 1e-6;
    let rtf = if wall_s > 0.0 { vt_s / wall_s } else { 0.0 };
    tracing::info!(
        "stats: tick lateness p50 {} us, p99 {} us, max {} us over {} ticks; real-time factor {:.4} (requested {}), {} ticks dropped",
        lateness.quantile_us(0.5),
        lateness.quantile_us(0.99),
        lateness.max_us,
        lateness.count,
        rtf,
        speed,
        dropped
    );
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
