//! The logs the log protocol serves: the `.tlog` files in the directory of this session's tlogs
//! (one per link and session, a session being one run of `chadc-sitl run`), oldest first, this
//! session's last.
//!
//! Owns the file access only (listing, reading at an offset, deleting); the protocol is
//! `crate::link::logs`. The tlog being written is flushed by the runner when asked
//! ([`TlogDir::take_flush_request`]) before a list is answered, so its listed size covers what was
//! logged up to the request; a download serves exactly that many bytes. LOG_ERASE deletes the
//! other sessions' tlogs, never the one being written.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::time::UNIX_EPOCH;

use crate::link::logs::{LogInfo, LogSource};

/// The tlogs next to this session's.
#[derive(Debug)]
pub struct TlogDir {
    /// This session's tlogs (being written).
    current: Vec<PathBuf>,
    dir: PathBuf,
    /// The last list (ids index it).
    listed: Vec<PathBuf>,
    /// The file of the last read, kept open across the packets of a download.
    open: Option<(u16, File)>,
    flush_requested: bool,
}

fn is_tlog(p: &Path) -> bool {
    p.extension().is_some_and(|e| e == "tlog")
}

impl TlogDir {
    /// The logs of the directory of `current` (this session's tlogs; the first one's directory).
    pub fn new(current: Vec<PathBuf>) -> Self {
        let dir = match current.first().and_then(|p| p.parent()) {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        TlogDir {
            current,
            dir,
            listed: Vec::new(),
            open: None,
            flush_requested: false,
        }
    }

    /// True once after the log server asked for the tlog to be flushed.
    pub fn take_flush_request(&mut self) -> bool {
        std::mem::take(&mut self.flush_requested)
    }

    /// Every listed path is in `dir`, so the name says whether it is this session's.
    fn is_current(&self, p: &Path) -> bool {
        self.current.iter().any(|c| p.file_name() == c.file_name())
    }
}

fn mtime_s(p: &Path) -> u64 {
    std::fs::metadata(p)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| t.duration_since(UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_secs())
}

impl LogSource for TlogDir {
    fn request_flush(&mut self) {
        self.flush_requested = true;
    }

    fn list(&mut self, out: &mut Vec<LogInfo>) {
        self.open = None;
        let mut files: Vec<(bool, u64, PathBuf)> = std::fs::read_dir(&self.dir)
            .map(|rd| {
                rd.filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| is_tlog(p) && p.is_file())
                    .map(|p| (self.is_current(&p), mtime_s(&p), p))
                    .collect()
            })
            .unwrap_or_default();
        // Oldest first; this session's tlog last.
        files.sort();
        self.listed = files.into_iter().map(|(_, _, p)| p).collect();
        for p in &self.listed {
            let size = std::fs::metadata(p).map_or(0, |m| m.len());
            out.push(LogInfo {
                size,
                time_utc: mtime_s(p).min(u64::from(u32::MAX)) as u32,
            });
        }
    }

    fn read(&mut self, id: u16, ofs: u64, buf: &mut [u8]) -> usize {
        if self.open.as_ref().is_none_or(|(i, _)| *i != id) {
            let Some(path) = self.listed.get(usize::from(id)) else {
                return 0;
            };
            self.open = File::open(path).ok().map(|f| (id, f));
        }
        let Some((_, f)) = self.open.as_mut() else {
            return 0;
        };
        if f.seek(SeekFrom::Start(ofs)).is_err() {
            return 0;
        }
        let mut n = 0;
        while n < buf.len() {
            match f.read(&mut buf[n..]) {
                Ok(0) | Err(_) => break,
                Ok(k) => n += k,
            }
        }
        n
    }

    fn erase_all(&mut self) {
        self.open = None;
        let mut probe = Vec::new();
        self.list(&mut probe);
        for p in std::mem::take(&mut self.listed) {
            if !self.is_current(&p)
                && let Err(e) = std::fs::remove_file(&p)
            {
                tracing::warn!("LOG_ERASE: could not delete {}: {e}", p.display());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lists_the_directory_s_tlogs_with_the_current_last_and_erases_the_others() {
        let dir = std::env::temp_dir().join(format!("chadc-tlogdir-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        let current = dir.join("b-now.tlog");
        std::fs::write(dir.join("a-old.tlog"), b"old session").unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(dir.join("notes.txt"), b"not a log").unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(&current, b"this session so far").unwrap_or_else(|e| panic!("{e}"));
        let mut d = TlogDir::new(vec![current.clone()]);
        let mut l = Vec::new();
        d.list(&mut l);
        assert_eq!(l.len(), 2);
        assert_eq!(l[0].size, 11);
        assert_eq!(l[1].size, 19);
        let mut buf = [0u8; 8];
        assert_eq!(d.read(1, 5, &mut buf), 8);
        assert_eq!(&buf, b"session ");
        assert_eq!(d.read(0, 4, &mut buf), 7);
        assert_eq!(&buf[..7], b"session");
        assert_eq!(d.read(7, 0, &mut buf), 0);
        d.request_flush();
        assert!(d.take_flush_request());
        assert!(!d.take_flush_request());
        d.erase_all();
        assert!(!dir.join("a-old.tlog").exists());
        assert!(current.exists(), "the tlog being written stays");
        assert!(dir.join("notes.txt").exists(), "only tlogs are logs");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
