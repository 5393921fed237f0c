//! `gmipc reproduce --resume`: the record of a run's finished jobs, so that a run stopped by a
//! failed job or a closed shell goes on where it was instead of starting an hour over.

use std::path::{Path, PathBuf};

use crate::Failure;

/// The record of finished jobs: the signature on the first line, then one job name per line,
/// appended as each job ends.
pub struct Done {
    path: PathBuf,
}

impl Done {
    /// A fresh record, or with `resume` the jobs an earlier run of the same signature finished.
    pub fn open(logs: &Path, signature: &str, resume: bool) -> Result<(Self, Vec<String>), Failure> {
        let path = logs.join("done.txt");
        let finished = if resume {
            let text = std::fs::read_to_string(&path).map_err(|e| {
                Failure::input(format!(
                    "--resume: cannot read {} ({e}); nothing to go on with",
                    path.display()
                ))
            })?;
            let mut lines = text.lines();
            let was = lines.next().unwrap_or_default();
            if was != signature {
                return Err(Failure::input(format!(
                    "--resume: {} was made by `{was}`, not `{signature}`; run that, or start afresh without --resume",
                    path.display()
                )));
            }
            lines.filter(|l| !l.is_empty()).map(str::to_owned).collect()
        } else {
            std::fs::write(&path, format!("{signature}\n"))
                .map_err(|e| Failure::runtime(format!("cannot write {}: {e}", path.display())))?;
            Vec::new()
        };
        Ok((Self { path }, finished))
    }

    pub fn add(&self, job: &str) -> Result<(), String> {
        use std::io::Write;
        std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .and_then(|mut f| writeln!(f, "{job}"))
            .map_err(|e| format!("cannot write {}: {e}", self.path.display()))
    }
}
