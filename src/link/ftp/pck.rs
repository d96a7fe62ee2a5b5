//! The packed parameter file `param.pck` (ArduPilot's layout, which PX4 serves at
//! `@PARAM/param.pck`): encoding a download from the parameter table, and parsing an upload as it
//! streams in.
//!
//! Layout (little-endian): a 6-byte header `magic u16, num u16, total u16`, then one entry per
//! parameter: byte 0 = type (low nibble: 1 INT8, 2 INT16, 3 INT32, 4 FLOAT) and flags (high
//! nibble, bit 0: a default value follows), byte 1 = `common_len` (low nibble: bytes shared with
//! the previous name) and `name_len - 1` (high nibble), the name's suffix, the value, and the
//! default if flagged. Zero bytes between entries are padding, inserted so that no value straddles
//! an FTP read block. Never touches the wire or the vehicle: the table comes in, bytes go out.

use crate::autopilot::params::PARAM_DEFS;
use crate::autopilot::{Param, ParamKind, ParamTable, ParamValue};

/// Magic of a file with values only.
pub const MAGIC: u16 = 0x671B;
/// Magic of a file whose entries may carry their default.
pub const MAGIC_WITH_DEFAULTS: u16 = 0x671C;
/// Entry types (the low nibble of byte 0).
const TYPE_INT8: u8 = 1;
const TYPE_INT16: u8 = 2;
const TYPE_INT32: u8 = 3;
const TYPE_FLOAT: u8 = 4;
/// Flag bit (high nibble of byte 0): a default follows the value.
const FLAG_DEFAULT: u8 = 0x10;
/// Longest name the format holds.
const MAX_NAME: usize = 16;
/// Header length.
pub const HEADER_LEN: usize = 6;
/// The largest upload: the header's length field is a u16.
pub const MAX_UPLOAD_BYTES: usize = u16::MAX as usize;

/// What a download contains (the query of `@PARAM/param.pck?...`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Query {
    /// Entries carry their default when it differs from the value (magic 0x671C).
    pub with_defaults: bool,
    /// First parameter index.
    pub start: usize,
    /// At most this many entries (0: all).
    pub count: usize,
}

/// Why a query was refused (answered with NAK Fail, as PX4 does).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadQuery;

impl Query {
    /// Parse `withdefaults=0|1&start=N&count=N` (any order, any subset; unknown keys ignored, as
    /// PX4). `start` past the last parameter, `withdefaults` other than 0 or 1, or a count
    /// of 65535 or more are refused.
    pub fn parse(query: &str, n_params: usize) -> Result<Query, BadQuery> {
        let mut q = Query {
            with_defaults: false,
            start: 0,
            count: 0,
        };
        for pair in query.split('&').filter(|p| !p.is_empty()) {
            let (key, value) = pair.split_once('=').unwrap_or((pair, ""));
            let num = || value.parse::<usize>().map_err(|_| BadQuery);
            match key {
                "withdefaults" => {
                    q.with_defaults = match num()? {
                        0 => false,
                        1 => true,
                        _ => return Err(BadQuery),
                    }
                }
                "start" => q.start = num()?,
                "count" => q.count = num()?,
                _ => {}
            }
        }
        if q.start >= n_params || q.count >= usize::from(u16::MAX) {
            return Err(BadQuery);
        }
        Ok(q)
    }
}

fn raw_bits(v: ParamValue) -> [u8; 4] {
    match v {
        ParamValue::Int(i) => i.to_le_bytes(),
        ParamValue::Real(f) => f.to_le_bytes(),
    }
}

/// The file for `query`, with values taken from `table` now, in index order. Padding follows
/// PX4: an entry whose value (and default) would straddle a `block`-byte boundary is moved by
/// zero bytes so that its value starts exactly on the boundary.
pub fn encode(table: &ParamTable, query: Query, block: usize) -> Vec<u8> {
    let end = if query.count == 0 {
        table.len()
    } else {
        (query.start + query.count).min(table.len())
    };
    let mut out = Vec::with_capacity(HEADER_LEN + 24 * (end - query.start));
    let magic = if query.with_defaults {
        MAGIC_WITH_DEFAULTS
    } else {
        MAGIC
    };
    out.extend_from_slice(&magic.to_le_bytes());
    out.extend_from_slice(&((end - query.start) as u16).to_le_bytes());
    out.extend_from_slice(&(table.len() as u16).to_le_bytes());
    let mut prev: &str = "";
    for p in &Param::ALL[query.start..end] {
        let d = p.def();
        let value = table.get(*p);
        let default = to_value(d.kind, d.default);
        let with_default = query.with_defaults && value != default;
        let name = d.name.as_bytes();
        let mut common = name
            .iter()
            .zip(prev.as_bytes())
            .take_while(|(a, b)| a == b)
            .count()
            .min(15);
        // The suffix is never empty.
        if common == name.len() {
            common -= 1;
        }
        let suffix = &name[common..];
        let data_len = if with_default { 8 } else { 4 };
        let packed = 2 + suffix.len() + data_len;
        let end_mod = (out.len() + packed) % block;
        if end_mod > 0 && end_mod < data_len {
            out.resize(out.len() + data_len - end_mod, 0);
        }
        let ty = match d.kind {
            ParamKind::Int => TYPE_INT32,
            ParamKind::Real => TYPE_FLOAT,
        };
        out.push(ty | if with_default { FLAG_DEFAULT } else { 0 });
        out.push(common as u8 | (((suffix.len() - 1) as u8) << 4));
        out.extend_from_slice(suffix);
        out.extend_from_slice(&raw_bits(value));
        if with_default {
            out.extend_from_slice(&raw_bits(default));
        }
        prev = d.name;
    }
    out
}

fn to_value(kind: ParamKind, v: f64) -> ParamValue {
    match kind {
        ParamKind::Int => ParamValue::Int(v as i32),
        ParamKind::Real => ParamValue::Real(v as f32),
    }
}

/// One entry of an upload: a name and a value as the file typed it.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Full name.
    pub name: String,
    /// The value (integers exact; FLOAT as f32 widened).
    pub value: EntryValue,
}

/// An entry's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EntryValue {
    /// INT8, INT16 or INT32.
    Int(i32),
    /// FLOAT.
    Float(f32),
}

impl EntryValue {
    /// As the value for a parameter of `kind`: integers as they are, a FLOAT truncated for an
    /// INT32 parameter (PX4's conversion).
    pub fn for_kind(self, kind: ParamKind) -> f64 {
        match (self, kind) {
            (EntryValue::Int(i), _) => f64::from(i),
            (EntryValue::Float(f), ParamKind::Real) => f64::from(f),
            (EntryValue::Float(f), ParamKind::Int) => {
                let t = f64::from(f).trunc();
                if t.is_finite() { t } else { f64::NAN }
            }
        }
    }
}

/// Why an upload failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UploadError {
    /// Not magic 0x671B (an upload carries no defaults), or a length below the header's.
    BadHeader,
    /// Flags set, an unknown type, or a name longer than 16 / sharing more than the previous one.
    BadEntry,
    /// Bytes past the length the header gave, or past the largest upload.
    TooLong,
}

/// A `param.pck` upload being received: WriteFile chunks are stored at their offset (so chunks
/// may come out of order or twice) and parsed as soon as they join the received prefix.
#[derive(Debug, Clone)]
pub struct Upload {
    data: Vec<u8>,
    have: Vec<bool>,
    /// Bytes of the contiguous received prefix.
    prefix: usize,
    /// Parsed up to here.
    parsed: usize,
    /// From the header: (entries, file length).
    header: Option<(u16, usize)>,
    entries: u16,
    prev_name: String,
    failed: Option<UploadError>,
}

impl Default for Upload {
    fn default() -> Self {
        Self::new()
    }
}

impl Upload {
    /// Nothing received yet.
    pub fn new() -> Self {
        Upload {
            data: Vec::new(),
            have: Vec::new(),
            prefix: 0,
            parsed: 0,
            header: None,
            entries: 0,
            prev_name: String::new(),
            failed: None,
        }
    }

    /// The first error, if the upload has failed.
    pub fn error(&self) -> Option<UploadError> {
        self.failed
    }

    /// Store `bytes` at `offset` and parse what became contiguous; every complete entry goes to
    /// `apply`. A chunk already received is accepted again without effect.
    pub fn write(
        &mut self,
        offset: usize,
        bytes: &[u8],
        mut apply: impl FnMut(Entry),
    ) -> Result<(), UploadError> {
        if let Some(e) = self.failed {
            return Err(e);
        }
        let end = offset + bytes.len();
        let limit = self.header.map_or(MAX_UPLOAD_BYTES, |(_, len)| len);
        if end > limit {
            return self.fail(UploadError::TooLong);
        }
        if end > self.data.len() {
            self.data.resize(end, 0);
            self.have.resize(end, false);
        }
        self.data[offset..end].copy_from_slice(bytes);
        self.have[offset..end].fill(true);
        while self.prefix < self.have.len() && self.have[self.prefix] {
            self.prefix += 1;
        }
        self.parse(&mut apply)
    }

    fn fail(&mut self, e: UploadError) -> Result<(), UploadError> {
        self.failed = Some(e);
        Err(e)
    }

    fn parse(&mut self, apply: &mut impl FnMut(Entry)) -> Result<(), UploadError> {
        if self.header.is_none() {
            if self.prefix < HEADER_LEN {
                return Ok(());
            }
            let u = |i: usize| u16::from_le_bytes([self.data[i], self.data[i + 1]]);
            let (magic, num, len) = (u(0), u(2), usize::from(u(4)));
            if magic != MAGIC || len < HEADER_LEN {
                return self.fail(UploadError::BadHeader);
            }
            if self.data.len() > len {
                return self.fail(UploadError::TooLong);
            }
            self.header = Some((num, len));
            self.parsed = HEADER_LEN;
        }
        loop {
            // Padding.
            while self.parsed < self.prefix && self.data[self.parsed] == 0 {
                self.parsed += 1;
            }
            if self.parsed + 2 > self.prefix {
                return Ok(());
            }
            let (b0, b1) = (self.data[self.parsed], self.data[self.parsed + 1]);
            let (ty, flags) = (b0 & 0x0F, b0 >> 4);
            let common = usize::from(b1 & 0x0F);
            let name_len = usize::from(b1 >> 4) + 1;
            let size = match ty {
                TYPE_INT8 => 1,
                TYPE_INT16 => 2,
                TYPE_INT32 | TYPE_FLOAT => 4,
                _ => return self.fail(UploadError::BadEntry),
            };
            if flags != 0 || common + name_len > MAX_NAME || common > self.prev_name.len() {
                return self.fail(UploadError::BadEntry);
            }
            let total = 2 + name_len + size;
            if self.parsed + total > self.prefix {
                return Ok(());
            }
            let at = self.parsed + 2;
            let suffix = &self.data[at..at + name_len];
            let Ok(suffix) = std::str::from_utf8(suffix) else {
                return self.fail(UploadError::BadEntry);
            };
            let mut name = String::with_capacity(common + name_len);
            name.push_str(&self.prev_name[..common]);
            name.push_str(suffix);
            let v = &self.data[at + name_len..at + name_len + size];
            let value = match ty {
                TYPE_INT8 => EntryValue::Int(i32::from(v[0] as i8)),
                TYPE_INT16 => EntryValue::Int(i32::from(i16::from_le_bytes([v[0], v[1]]))),
                TYPE_INT32 => EntryValue::Int(i32::from_le_bytes([v[0], v[1], v[2], v[3]])),
                _ => EntryValue::Float(f32::from_le_bytes([v[0], v[1], v[2], v[3]])),
            };
            self.parsed += total;
            self.entries = self.entries.saturating_add(1);
            self.prev_name.clone_from(&name);
            apply(Entry { name, value });
        }
    }

    /// True when the whole file arrived and parsed: the header's length received, no entry
    /// half done, and as many entries as the header said (PX4's rule for a successful
    /// TerminateSession).
    pub fn complete(&self) -> bool {
        match self.header {
            Some((num, len)) => {
                self.failed.is_none()
                    && self.prefix == len
                    && self.data.len() == len
                    && self.parsed == len
                    && self.entries == num
            }
            None => false,
        }
    }
}

/// A decoded file: the header's `num` and `total`, and every entry with its default, if it
/// carries one.
pub type Decoded = (u16, u16, Vec<(Entry, Option<EntryValue>)>);

/// Decode a whole file (for tests and checks).
pub fn decode(bytes: &[u8]) -> Option<Decoded> {
    if bytes.len() < HEADER_LEN {
        return None;
    }
    let u = |i: usize| u16::from_le_bytes([bytes[i], bytes[i + 1]]);
    let (magic, num, total) = (u(0), u(2), u(4));
    if magic != MAGIC && magic != MAGIC_WITH_DEFAULTS {
        return None;
    }
    let mut out = Vec::new();
    let mut prev = String::new();
    let mut i = HEADER_LEN;
    while i < bytes.len() {
        if bytes[i] == 0 {
            i += 1;
            continue;
        }
        let (ty, flags) = (bytes[i] & 0x0F, bytes[i] >> 4);
        let common = usize::from(*bytes.get(i + 1)? & 0x0F);
        let name_len = usize::from(bytes[i + 1] >> 4) + 1;
        let size = match ty {
            TYPE_INT8 => 1,
            TYPE_INT16 => 2,
            TYPE_INT32 | TYPE_FLOAT => 4,
            _ => return None,
        };
        if common > prev.len() || common + name_len > MAX_NAME {
            return None;
        }
        let at = i + 2;
        let name = format!(
            "{}{}",
            &prev[..common],
            std::str::from_utf8(bytes.get(at..at + name_len)?).ok()?
        );
        let read = |o: usize| -> Option<EntryValue> {
            let v = bytes.get(o..o + size)?;
            Some(match ty {
                TYPE_INT8 => EntryValue::Int(i32::from(v[0] as i8)),
                TYPE_INT16 => EntryValue::Int(i32::from(i16::from_le_bytes([v[0], v[1]]))),
                TYPE_INT32 => EntryValue::Int(i32::from_le_bytes([v[0], v[1], v[2], v[3]])),
                _ => EntryValue::Float(f32::from_le_bytes([v[0], v[1], v[2], v[3]])),
            })
        };
        let value = read(at + name_len)?;
        let default = if flags & 1 != 0 {
            Some(read(at + name_len + size)?)
        } else {
            None
        };
        i = at + name_len + size * if default.is_some() { 2 } else { 1 };
        prev.clone_from(&name);
        out.push((Entry { name, value }, default));
    }
    Some((num, total, out))
}

/// Number of parameters (the `total` of a download).
pub fn parameter_count() -> usize {
    PARAM_DEFS.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    const BLOCK: usize = 239;

    #[test]
    fn a_download_decodes_to_every_parameter_with_its_bits() {
        let mut t = ParamTable::new();
        assert!(t.set(Param::CtlType, 2.0).is_ok());
        assert!(t.set(Param::MpcXyP, 1.5).is_ok());
        let q = Query::parse("withdefaults=1", t.len()).unwrap_or_else(|_| panic!());
        let bytes = encode(&t, q, BLOCK);
        let (num, total, entries) = decode(&bytes).unwrap_or_else(|| panic!("decodes"));
        assert_eq!(usize::from(num), t.len());
        assert_eq!(num, total);
        assert_eq!(entries.len(), t.len());
        for ((e, default), p) in entries.iter().zip(Param::ALL) {
            assert_eq!(e.name, p.def().name);
            let want = match t.get(*p) {
                ParamValue::Int(i) => EntryValue::Int(i),
                ParamValue::Real(f) => EntryValue::Float(f),
            };
            assert_eq!(e.value, want, "{}", e.name);
            // A default only where the value differs from it.
            let changed = matches!(p, Param::CtlType | Param::MpcXyP);
            assert_eq!(default.is_some(), changed, "{}", e.name);
        }
        assert_eq!(
            u16::from_le_bytes([bytes[0], bytes[1]]),
            MAGIC_WITH_DEFAULTS
        );
        // Without defaults: magic 0x671B and no flags.
        let plain = encode(
            &t,
            Query::parse("", t.len()).unwrap_or_else(|_| panic!()),
            BLOCK,
        );
        assert_eq!(u16::from_le_bytes([plain[0], plain[1]]), MAGIC);
        let (_, _, e) = decode(&plain).unwrap_or_else(|| panic!());
        assert!(e.iter().all(|(_, d)| d.is_none()));
    }

    #[test]
    fn no_value_straddles_a_read_block() {
        let t = ParamTable::new();
        for block in [20usize, 31, 64, 239] {
            let bytes = encode(
                &t,
                Query::parse("", t.len()).unwrap_or_else(|_| panic!()),
                block,
            );
            // Walk the entries and check where each value lies.
            let mut i = HEADER_LEN;
            let mut n = 0;
            while i < bytes.len() {
                if bytes[i] == 0 {
                    i += 1;
                    continue;
                }
                let name_len = usize::from(bytes[i + 1] >> 4) + 1;
                let v = i + 2 + name_len;
                assert_eq!(
                    v / block,
                    (v + 3) / block,
                    "block {block}: value at {v} straddles"
                );
                i = v + 4;
                n += 1;
            }
            assert_eq!(n, t.len());
            assert!(decode(&bytes).is_some());
        }
    }

    #[test]
    fn queries_select_and_bad_ones_are_refused() {
        let t = ParamTable::new();
        let q = Query::parse("start=3&count=2&foo=9", t.len()).unwrap_or_else(|_| panic!());
        let (num, total, e) = decode(&encode(&t, q, BLOCK)).unwrap_or_else(|| panic!());
        assert_eq!((num, usize::from(total)), (2, t.len()));
        assert_eq!(e[0].0.name, Param::ALL[3].def().name);
        assert_eq!(e[1].0.name, Param::ALL[4].def().name);
        for bad in ["withdefaults=2", "start=100000", "count=70000", "start=x"] {
            assert_eq!(Query::parse(bad, t.len()), Err(BadQuery), "{bad}");
        }
    }

    fn one_float(name: &str, v: f32) -> Vec<u8> {
        let mut body = vec![TYPE_FLOAT, ((name.len() - 1) as u8) << 4];
        body.extend_from_slice(name.as_bytes());
        body.extend_from_slice(&v.to_le_bytes());
        let mut f = MAGIC.to_le_bytes().to_vec();
        f.extend_from_slice(&1u16.to_le_bytes());
        f.extend_from_slice(&((HEADER_LEN + body.len()) as u16).to_le_bytes());
        f.extend_from_slice(&body);
        f
    }

    #[test]
    fn an_upload_in_any_chunk_order_applies_each_entry_once_and_completes() {
        // Two entries sharing a prefix, the second an INT8.
        let mut file = MAGIC.to_le_bytes().to_vec();
        file.extend_from_slice(&2u16.to_le_bytes());
        let mut body = vec![TYPE_FLOAT, 7 << 4];
        body.extend_from_slice(b"MPC_XY_P");
        body.extend_from_slice(&1.25f32.to_le_bytes());
        body.extend_from_slice(&[0, 0]); // padding
        body.extend_from_slice(&[TYPE_INT8, 4 | (3 << 4)]);
        body.extend_from_slice(b"TEST");
        body.push(0xFE); // -2
        file.extend_from_slice(&((HEADER_LEN + body.len()) as u16).to_le_bytes());
        file.extend_from_slice(&body);
        let mut got = Vec::new();
        let mut up = Upload::new();
        // Chunks of 5: last first, then the rest, one twice.
        let chunks: Vec<(usize, &[u8])> = file
            .chunks(5)
            .enumerate()
            .map(|(i, c)| (i * 5, c))
            .collect();
        let mut order: Vec<usize> = (0..chunks.len()).rev().collect();
        order.push(1);
        for i in order {
            let (o, c) = chunks[i];
            assert!(up.write(o, c, |e| got.push(e)).is_ok());
        }
        assert!(up.complete());
        assert_eq!(
            got,
            vec![
                Entry {
                    name: "MPC_XY_P".into(),
                    value: EntryValue::Float(1.25)
                },
                Entry {
                    name: "MPC_TEST".into(),
                    value: EntryValue::Int(-2)
                },
            ]
        );
    }

    #[test]
    fn bad_uploads_fail_and_incomplete_ones_do_not_complete() {
        let good = one_float("MPC_XY_P", 2.0);
        // Defaults magic.
        let mut bad = good.clone();
        bad[0..2].copy_from_slice(&MAGIC_WITH_DEFAULTS.to_le_bytes());
        assert_eq!(
            Upload::new().write(0, &bad, |_| {}),
            Err(UploadError::BadHeader)
        );
        // Flags on an entry.
        let mut bad = good.clone();
        bad[HEADER_LEN] |= FLAG_DEFAULT;
        assert_eq!(
            Upload::new().write(0, &bad, |_| {}),
            Err(UploadError::BadEntry)
        );
        // Past the header's length.
        let mut up = Upload::new();
        assert!(up.write(0, &good, |_| {}).is_ok());
        assert_eq!(
            up.write(good.len(), &[0], |_| {}),
            Err(UploadError::TooLong)
        );
        // Half a file.
        let mut up = Upload::new();
        assert!(up.write(0, &good[..good.len() - 2], |_| {}).is_ok());
        assert!(!up.complete());
        // A hole: later bytes only.
        let mut up = Upload::new();
        assert!(up.write(8, &good[8..], |_| {}).is_ok());
        assert!(!up.complete());
    }
}
