//! The tree the FTP server serves. Every file is made in memory; nothing is read from or
//! written to the disk, so no path can reach outside the tree:
//!
//! ```text
//! @PARAM/param.pck[?withdefaults=1&start=N&count=N]   the parameters, packed (read; write = upload)
//! etc/extras/component_general.json                  component metadata: what is described where
//! etc/extras/parameters.json                         parameter metadata in QGroundControl's schema
//! ```
//!
//! A leading `/` is optional. The metadata files are generated once from the parameter table
//! (`PARAM_DEFS`), so QGroundControl shows the same descriptions, units and ranges as the README.

use std::sync::OnceLock;

use serde_json::{Value, json};

use super::pck;
use crate::autopilot::ParamTable;
use crate::autopilot::params::{PARAM_DEFS, ParamKind};

/// Where the parameter file lives.
pub const PARAM_DIR: &str = "@PARAM";
/// The parameter file's name.
pub const PARAM_FILE: &str = "param.pck";
/// The metadata directory.
pub const METADATA_DIR: &str = "etc/extras";
/// General metadata (COMPONENT_METADATA points here).
pub const GENERAL_FILE: &str = "component_general.json";
/// Parameter metadata.
pub const PARAMETERS_FILE: &str = "parameters.json";
/// The URI of the general metadata file, as COMPONENT_METADATA carries it.
pub const GENERAL_URI: &str = "mftp://etc/extras/component_general.json";
/// COMP_METADATA_TYPE_PARAMETER.
const COMP_METADATA_TYPE_PARAMETER: u32 = 1;

/// The MAVLink CRC32 (reflected polynomial 0xEDB88320, initial value 0, no final inversion) of
/// `bytes`: what CalcFileCRC32 answers and COMPONENT_METADATA's `file_crc` carries.
pub fn crc32(bytes: &[u8]) -> u32 {
    const TABLE: [u32; 256] = {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    };
    bytes.iter().fold(0u32, |crc, b| {
        TABLE[((crc ^ u32::from(*b)) & 0xff) as usize] ^ (crc >> 8)
    })
}

/// The two metadata files and the general file's CRC.
#[derive(Debug)]
pub struct Metadata {
    /// `component_general.json`.
    pub general: Vec<u8>,
    /// `parameters.json`.
    pub parameters: Vec<u8>,
    /// CRC32 of `general`.
    pub general_crc: u32,
}

fn number(v: f64) -> Value {
    if v.fract() == 0.0 && v.abs() < 1e15 {
        json!(v as i64)
    } else {
        json!(v)
    }
}

/// The parameter metadata JSON (QGroundControl's `parameters.json` schema, version 1).
fn parameters_json() -> Value {
    let params: Vec<Value> = PARAM_DEFS
        .iter()
        .map(|d| {
            let mut p = json!({
                "name": d.name,
                "type": match d.kind { ParamKind::Int => "Int32", ParamKind::Real => "Float" },
                "shortDesc": d.description,
                "default": number(d.default),
                "group": d.group(),
                "decimalPlaces": d.decimals(),
                "category": "Standard",
            });
            let long = d.full_description();
            if !long.is_empty() {
                p["longDesc"] = json!(long);
            }
            if !d.unit.is_empty() {
                p["units"] = json!(d.unit);
            }
            // An INT32 "any value" row has no range to show.
            if !(d.kind == ParamKind::Int && d.min <= f64::from(i32::MIN)) {
                p["min"] = number(d.min);
                p["max"] = number(d.max);
            }
            if d.reboot_required {
                p["rebootRequired"] = json!(true);
            }
            if d.read_only {
                p["readOnly"] = json!(true);
            }
            p
        })
        .collect();
    json!({ "version": 1, "parameters": params })
}

/// The metadata files, made on first use.
pub fn metadata() -> &'static Metadata {
    static META: OnceLock<Metadata> = OnceLock::new();
    META.get_or_init(|| {
        let parameters = serde_json::to_vec_pretty(&parameters_json()).unwrap_or_default();
        let general = json!({
            "version": 1,
            "metadataTypes": [{
                "type": COMP_METADATA_TYPE_PARAMETER,
                "uri": format!("mftp://{METADATA_DIR}/{PARAMETERS_FILE}"),
                "fileCrc": crc32(&parameters),
            }],
        });
        let general = serde_json::to_vec_pretty(&general).unwrap_or_default();
        Metadata {
            general_crc: crc32(&general),
            general,
            parameters,
        }
    })
}

/// A path the server understood.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Node {
    /// A directory, by its normalised path ("" = root).
    Dir(&'static str),
    /// `@PARAM/param.pck` with its query ("" when none).
    ParamFile(String),
    /// `etc/extras/component_general.json`.
    General,
    /// `etc/extras/parameters.json`.
    Parameters,
}

/// Why a path was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathError {
    /// A `..` component (or a NUL): never served (NAK FailFileProtected, as PX4).
    Protected,
    /// Not in the tree (NAK FileNotFound).
    NotFound,
}

/// Resolve a request path: an optional leading `/`, no `..`, trailing `/` ignored.
pub fn resolve(path: &str) -> Result<Node, PathError> {
    let (path, query) = path.split_once('?').unwrap_or((path, ""));
    if path.split('/').any(|c| c == "..") || path.contains('\0') {
        return Err(PathError::Protected);
    }
    let p = path.trim_start_matches('/').trim_end_matches('/');
    let node = match p {
        "" => Node::Dir(""),
        "@PARAM" => Node::Dir(PARAM_DIR),
        "etc" => Node::Dir("etc"),
        "etc/extras" => Node::Dir(METADATA_DIR),
        "@PARAM/param.pck" => Node::ParamFile(query.to_string()),
        "etc/extras/component_general.json" => Node::General,
        "etc/extras/parameters.json" => Node::Parameters,
        _ => return Err(PathError::NotFound),
    };
    // Only the parameter file takes a query.
    if !query.is_empty() && !matches!(node, Node::ParamFile(_)) {
        return Err(PathError::NotFound);
    }
    Ok(node)
}

/// A directory entry as ListDirectory packs it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DirEntry {
    /// `D<name>`.
    Dir(&'static str),
    /// `F<name>\t<size>`.
    File(&'static str, usize),
}

/// The entries of directory `dir`.
pub fn list(dir: &str, table: &ParamTable, block: usize) -> Vec<DirEntry> {
    match dir {
        "" => vec![DirEntry::Dir(PARAM_DIR), DirEntry::Dir("etc")],
        "etc" => vec![DirEntry::Dir("extras")],
        PARAM_DIR => vec![DirEntry::File(
            PARAM_FILE,
            pck::encode(
                table,
                pck::Query {
                    with_defaults: false,
                    start: 0,
                    count: 0,
                },
                block,
            )
            .len(),
        )],
        METADATA_DIR => {
            let m = metadata();
            vec![
                DirEntry::File(GENERAL_FILE, m.general.len()),
                DirEntry::File(PARAMETERS_FILE, m.parameters.len()),
            ]
        }
        _ => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_is_mavlinks_unreflected_variant() {
        // Init 0, no final XOR: the standard CRC-32 of "123456789" is 0xCBF43926; this one is
        // that value's complement-free cousin (MAVSDK's and PX4's crc32part give 0x2DFD2D88).
        assert_eq!(crc32(b"123456789"), 0x2DFD_2D88);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn paths_resolve_inside_the_tree_only() {
        assert_eq!(
            resolve("/@PARAM/param.pck?withdefaults=1"),
            Ok(Node::ParamFile("withdefaults=1".into()))
        );
        assert_eq!(
            resolve("@PARAM/param.pck"),
            Ok(Node::ParamFile(String::new()))
        );
        assert_eq!(
            resolve("etc/extras/component_general.json"),
            Ok(Node::General)
        );
        assert_eq!(resolve("/etc/extras/"), Ok(Node::Dir(METADATA_DIR)));
        assert_eq!(resolve("/"), Ok(Node::Dir("")));
        assert_eq!(resolve("/etc/../etc/passwd"), Err(PathError::Protected));
        assert_eq!(resolve("../../etc/passwd"), Err(PathError::Protected));
        assert_eq!(resolve("/etc/passwd"), Err(PathError::NotFound));
        assert_eq!(resolve("/fs/microsd/log"), Err(PathError::NotFound));
        assert_eq!(
            resolve("etc/extras/parameters.json?x=1"),
            Err(PathError::NotFound)
        );
    }

    #[test]
    fn parameter_metadata_has_every_row_with_qgc_fields() {
        let m = metadata();
        let v: Value = serde_json::from_slice(&m.parameters).unwrap_or_default();
        assert_eq!(v["version"], 1);
        let params = v["parameters"].as_array().cloned().unwrap_or_default();
        assert_eq!(params.len(), PARAM_DEFS.len());
        let find = |n: &str| {
            params
                .iter()
                .find(|p| p["name"] == n)
                .cloned()
                .unwrap_or_default()
        };
        let ctl = find("CTL_PHI");
        assert_eq!(ctl["type"], "Float");
        assert_eq!(ctl["group"], "CHADC control");
        assert_eq!(ctl["decimalPlaces"], 4);
        assert_eq!(ctl["min"], 0.0001);
        let sys = find("SYS_FAILURE_EN");
        assert_eq!(sys["type"], "Int32");
        assert_eq!(sys["default"], 1);
        let bat = find("SENS_EN_GPSSIM");
        assert_eq!(bat["rebootRequired"], true);
        assert!(
            bat["longDesc"]
                .as_str()
                .unwrap_or("")
                .contains("does not act on it")
        );
        assert_eq!(find("SIM_WIND_N")["units"], "m/s");
        let g: Value = serde_json::from_slice(&m.general).unwrap_or_default();
        assert_eq!(g["metadataTypes"][0]["type"], 1);
        assert_eq!(
            g["metadataTypes"][0]["uri"],
            "mftp://etc/extras/parameters.json"
        );
        assert_eq!(g["metadataTypes"][0]["fileCrc"], crc32(&m.parameters));
        assert_eq!(m.general_crc, crc32(&m.general));
    }
}
