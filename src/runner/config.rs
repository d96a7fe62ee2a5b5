//! The live vehicle's own configuration: identity, home, the links' addresses.
//!
//! Plain data with defaults that match PX4 SITL; the runner fills it from the command line.
//! Never touches the simulation's physical parameters (those live in the scenario).

use std::net::SocketAddr;
use std::path::PathBuf;

use crate::frames::Geodetic;

/// GCS link local port (PX4 SITL: 18570 + instance).
pub const GCS_LOCAL_PORT: u16 = 18570;
/// GCS link remote port (QGC listens here; shared by all instances).
pub const GCS_REMOTE_PORT: u16 = 14550;
/// API link local port (14580 + instance).
pub const API_LOCAL_PORT: u16 = 14580;
/// API link remote port (MAVSDK / MAVROS: 14540 + instance).
pub const API_REMOTE_PORT: u16 = 14540;

/// Identity and addresses of one live vehicle.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleConfig {
    /// PX4-style instance number: adds to ports and system id.
    pub instance: u8,
    /// MAVLink system id (1 + instance).
    pub system_id: u8,
    /// Home (start position and local origin).
    pub home: Geodetic,
    /// GCS link: bind here.
    pub gcs_local: SocketAddr,
    /// GCS link: send here until a peer speaks.
    pub gcs_remote: SocketAddr,
    /// API link: bind here.
    pub api_local: SocketAddr,
    /// API link: send here until a peer speaks.
    pub api_remote: SocketAddr,
    /// This session's tlogs (one per link), written by the runner; empty without a tlog. The log
    /// protocol serves the `.tlog` files of their directory.
    pub tlogs: Vec<PathBuf>,
    /// Unix time (us) at vehicle time 0 (SYSTEM_TIME and the tlog stamps are this plus vehicle
    /// time); 0: unknown.
    pub unix_start_us: u64,
    /// The MAVLink signing key file (`--signing-key`), written back with the latest timestamp at
    /// exit and when a SETUP_SIGNING changes the key; None: a SETUP_SIGNING key lasts until exit.
    pub signing_key: Option<PathBuf>,
}

impl VehicleConfig {
    /// PX4 SITL defaults for `instance` on loopback.
    pub fn for_instance(instance: u8) -> Self {
        let i = u16::from(instance);
        let lo = |port: u16| SocketAddr::from(([127, 0, 0, 1], port));
        VehicleConfig {
            instance,
            system_id: instance.saturating_add(1),
            home: Geodetic::default(),
            gcs_local: lo(GCS_LOCAL_PORT + i),
            gcs_remote: lo(GCS_REMOTE_PORT),
            api_local: lo(API_LOCAL_PORT + i),
            // PX4: instances above 9 all use 14549.
            api_remote: lo(API_REMOTE_PORT + i.min(9)),
            tlogs: Vec::new(),
            unix_start_us: 0,
            signing_key: None,
        }
    }
}

impl Default for VehicleConfig {
    fn default() -> Self {
        Self::for_instance(0)
    }
}
