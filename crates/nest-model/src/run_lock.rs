//! One writer per run folder: [`RunLock`], an OS file lock on `<run>/lock`.
//!
//! A training run holds the lock from before its data is built until it exits. The lock is
//! the operating system's (`flock` on Unix, `LockFileEx` on Windows, through `fs4`), so it is
//! released when the process ends in any way, a crash or `kill -9` included: a lock file left
//! behind by a dead process does not block a later run. The file holds the holder's pid, host,
//! start time and command line, so that a refused second writer can name them.
//!
//! The lock belongs to the open file, not to the process: a child forked while it is held
//! (`std::process::Command::spawn`) shares it until its `exec` closes the descriptor, so a
//! lock dropped in that window is released only then.
//!
//! Acquiring also checks that the folder is writable (the lock file is created and written in
//! it), before anything expensive has been done.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{ModelError, Result};

/// The lock file's name inside the run folder.
pub const LOCK_FILE: &str = "lock";

/// The held lock of a run folder; dropping it (or the process ending) releases it.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    _file: File,
}

impl RunLock {
    /// Creates `dir` if needed and takes its lock without waiting, writing `holder` (and the
    /// pid, host and start time) into the lock file.
    ///
    /// # Errors
    /// [`ModelError::RunLocked`] naming the folder and the holder's line when another process
    /// (or another `RunLock` of this one) holds it; [`ModelError::Checkpoint`] naming the
    /// folder or the lock file when it cannot be created or written (a read-only `--out`).
    pub fn acquire(dir: &Path, holder: &str) -> Result<Self> {
        let io = |path: &Path, what: &str, e: std::io::Error| ModelError::Checkpoint {
            path: path.display().to_string(),
            reason: format!("{what}: {e}"),
        };
        std::fs::create_dir_all(dir).map_err(|e| io(dir, "cannot create the run folder", e))?;
        let path = dir.join(LOCK_FILE);
        // Neither truncate nor write before the lock is ours: the holder's line must survive
        // a refused attempt.
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| io(&path, "the run folder is not writable", e))?;
        match fs4::FileExt::try_lock(&file) {
            Ok(()) => {}
            Err(fs4::TryLockError::WouldBlock) => {
                let mut text = String::new();
                file.read_to_string(&mut text).ok();
                let holder = text.trim();
                return Err(ModelError::RunLocked {
                    dir: dir.display().to_string(),
                    holder: if holder.is_empty() {
                        "a process that has not written its name yet".into()
                    } else {
                        holder.to_string()
                    },
                });
            }
            Err(fs4::TryLockError::Error(e)) => {
                return Err(io(&path, "cannot lock the run folder", e));
            }
        }
        let line = format!(
            "pid {} on {} since {} ({holder})\n",
            std::process::id(),
            host_name(),
            utc_now()
        );
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| file.write_all(line.as_bytes()))
            .and_then(|()| file.flush())
            .map_err(|e| io(&path, "the run folder is not writable", e))?;
        Ok(RunLock { path, _file: file })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The machine's host name, as far as it can be found without a system call crate.
fn host_name() -> String {
    std::env::var("HOSTNAME")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| {
            std::fs::read_to_string("/proc/sys/kernel/hostname")
                .ok()
                .map(|h| h.trim().to_string())
                .filter(|h| !h.is_empty())
        })
        .unwrap_or_else(|| "an unknown host".into())
}

/// The current UTC time as `YYYY-MM-DDTHH:MM:SSZ`.
fn utc_now() -> String {
    utc(std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()))
}

/// `secs` after the Unix epoch as `YYYY-MM-DDTHH:MM:SSZ`.
fn utc(secs: u64) -> String {
    let (days, rem) = ((secs / 86_400) as i64, secs % 86_400);
    // Howard Hinnant's days-to-civil algorithm.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_follow_the_civil_calendar() {
        assert_eq!(utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(utc(1_797_465_599), "2026-12-16T23:59:59Z");
    }
}
