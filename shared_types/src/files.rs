//! Files are written whole or not at all: into a temporary file beside the target, then renamed.
//! The one helper every crate uses.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static NEXT: AtomicU64 = AtomicU64::new(0);

/// A temporary name beside `path`, unique to this process and call: `x.safetensors` and `x.json`
/// written at once (or two threads writing one file) never share one.
pub fn temp_path(path: &Path) -> std::io::Result<PathBuf> {
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other(format!("{} is not a file path", path.display())))?;
    let n = NEXT.fetch_add(1, Ordering::Relaxed);
    Ok(path.with_file_name(format!(".{}.tmp-{}-{n}", name.to_string_lossy(), std::process::id())))
}

/// Writes `bytes` to `path` through a synced temporary file and a rename; on failure the
/// temporary file is removed and `path` is as it was.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = temp_path(path)?;
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Removes the directories `{prefix}-{pid}` and `{prefix}-{pid}-...` under the system temp dir
/// whose process is gone (Linux: no /proc/PID): a command killed by a signal never reaches its
/// own clean-up, so the next one of its kind sweeps what it left.
pub fn sweep_stale_scratch(prefix: &str) {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else { return };
    for entry in entries.flatten() {
        let name = entry.file_name();
        let pid = name
            .to_str()
            .and_then(|n| n.strip_prefix(prefix))
            .and_then(|rest| rest.strip_prefix('-'))
            .and_then(|rest| rest.split('-').next())
            .and_then(|p| p.parse::<u32>().ok());
        let Some(pid) = pid else { continue };
        if pid != std::process::id() && !Path::new(&format!("/proc/{pid}")).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// A fresh directory under the system temp dir, named `{prefix}-{pid}-{n}`, removed with
/// everything in it when dropped: tests and commands leave nothing behind on any path out,
/// a failed assertion or an early return included.
pub struct ScratchDir(PathBuf);

impl ScratchDir {
    pub fn new(prefix: &str) -> std::io::Result<Self> {
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        let dir = std::env::temp_dir().join(format!("{prefix}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir)?;
        Ok(Self(dir))
    }

    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl std::ops::Deref for ScratchDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for ScratchDir {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_and_its_sidecar_never_share_a_temporary_file() {
        // The helper in the dataset module used `with_extension("tmp")`: both were `m.tmp`.
        let (a, b) =
            (temp_path(Path::new("d/m.safetensors")).unwrap(), temp_path(Path::new("d/m.json")).unwrap());
        assert_ne!(a, b);
        assert_eq!(a.parent(), Some(Path::new("d")));
        assert_ne!(temp_path(Path::new("d/m.json")).unwrap(), b, "two writes of one file");
    }

    #[test]
    fn a_scratch_dir_is_gone_once_dropped_with_what_it_holds() {
        let (a, b) = (ScratchDir::new("gmipc-scratch").unwrap(), ScratchDir::new("gmipc-scratch").unwrap());
        assert_ne!(a.path(), b.path());
        std::fs::create_dir_all(a.join("sub")).unwrap();
        std::fs::write(a.join("sub/f"), b"x").unwrap();
        let kept = a.to_path_buf();
        drop(a);
        assert!(!kept.exists());
        assert!(b.is_dir());
    }

    #[test]
    fn a_scratch_dir_of_a_process_that_is_gone_is_swept_and_a_live_ones_is_kept() {
        let tmp = std::env::temp_dir();
        // pid_max is at most 2^22 on Linux, so no process has this pid.
        let dead = tmp.join("gmipc-sweep-test-4000000000");
        let dead_n = tmp.join("gmipc-sweep-test-4000000001-3");
        let live = tmp.join(format!("gmipc-sweep-test-{}", std::process::id()));
        let other = tmp.join("gmipc-sweep-test-notapid");
        for d in [&dead, &dead_n, &live, &other] {
            std::fs::create_dir_all(d.join("sub")).unwrap();
        }
        sweep_stale_scratch("gmipc-sweep-test");
        assert!(!dead.exists() && !dead_n.exists(), "the dead processes' dirs are gone");
        assert!(live.is_dir() && other.is_dir(), "a live process's dir and a foreign name are kept");
        for d in [&live, &other] {
            let _ = std::fs::remove_dir_all(d);
        }
    }

    #[test]
    fn concurrent_writes_of_two_files_keep_their_own_bytes() {
        let dir = std::env::temp_dir().join(format!("gmipc-files-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (w, s) = (dir.join("m.safetensors"), dir.join("m.json"));
        std::thread::scope(|t| {
            for _ in 0..20 {
                t.spawn(|| atomic_write(&w, &[7u8; 4096]).unwrap());
                t.spawn(|| atomic_write(&s, b"{}").unwrap());
            }
        });
        assert_eq!(std::fs::read(&w).unwrap(), vec![7u8; 4096]);
        assert_eq!(std::fs::read(&s).unwrap(), b"{}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).collect();
        assert_eq!(left.len(), 2, "no temporary file left: {left:?}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_failed_write_leaves_the_target_as_it_was() {
        let dir = std::env::temp_dir().join(format!("gmipc-files-fail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("keep.json");
        std::fs::write(&target, b"old").unwrap();
        // A directory where the file should go: the rename fails.
        let blocked = dir.join("sub");
        std::fs::create_dir_all(blocked.join("x")).unwrap();
        assert!(atomic_write(&blocked, b"new").is_err());
        assert_eq!(std::fs::read(&target).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 2, "no temporary file left");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
