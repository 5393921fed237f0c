//! The stage processes: started with piped output, stderr kept (whole in DIR/logs/NAME.log,
//! the last lines in memory for a failure report), stopped with SIGTERM then SIGKILL.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError, channel};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const TAIL: usize = 20;

pub struct Stage {
    pub name: String,
    child: Child,
    stdout: Receiver<String>,
    tail: Arc<Mutex<VecDeque<String>>>,
    pub exit: Option<ExitStatus>,
}

impl Stage {
    pub fn spawn(name: &str, program: &Path, args: &[String], logs: &Path) -> Result<Stage, String> {
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| {
                let bare = program.components().count() == 1;
                let beside = std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_owned));
                match beside.filter(|_| bare && e.kind() == std::io::ErrorKind::NotFound) {
                    // A bare name was looked for beside gmipc, then on PATH (pipeline::resolve).
                    Some(dir) => format!(
                        "cannot start stage {name}: {} is neither beside this gmipc (in {}) nor on PATH; \
                         build it (cargo build --release) or give its path in launch/pipeline.toml",
                        program.display(),
                        dir.display()
                    ),
                    None => format!("cannot start stage {name} ({}): {e}", program.display()),
                }
            })?;
        let (tx, stdout) = channel();
        let out = child.stdout.take().expect("piped");
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let (err, keep) = (child.stderr.take().expect("piped"), tail.clone());
        let mut log = std::fs::File::create(logs.join(format!("{name}.log"))).ok();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Some(f) = log.as_mut() {
                    let _ = writeln!(f, "{line}");
                }
                let mut t = keep.lock().unwrap_or_else(|p| p.into_inner());
                if t.len() == TAIL {
                    t.pop_front();
                }
                t.push_back(line);
            }
        });
        Ok(Stage { name: name.to_owned(), child, stdout, tail, exit: None })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits for a stdout line starting with `prefix`; stdout lines before it are returned too.
    pub fn wait_line(&mut self, prefix: &str, timeout: Duration) -> Result<Vec<String>, String> {
        let deadline = Instant::now() + timeout;
        let mut seen = Vec::new();
        loop {
            match self.stdout.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(line) => {
                    let done = line.starts_with(prefix);
                    seen.push(line);
                    if done {
                        return Ok(seen);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {
                    return Err(format!(
                        "stage {} did not get ready within {} s",
                        self.name,
                        timeout.as_secs()
                    ));
                }
                Err(RecvTimeoutError::Disconnected) => {
                    std::thread::sleep(Duration::from_millis(50));
                    let status = self.poll().map(|s| s.to_string()).unwrap_or_else(|| "closed stdout".into());
                    return Err(format!("stage {} exited before it was ready ({status})", self.name));
                }
            }
        }
    }

    /// The exit status, once it has exited.
    pub fn poll(&mut self) -> Option<ExitStatus> {
        if self.exit.is_none() {
            self.exit = self.child.try_wait().ok().flatten();
        }
        self.exit
    }

    pub fn tail(&self) -> Vec<String> {
        self.tail.lock().unwrap_or_else(|p| p.into_inner()).iter().cloned().collect()
    }

    fn signal(&self, sig: i32) {
        // SAFETY: kill(2) on the pid of our own, not yet reaped, child.
        unsafe { libc::kill(self.child.id() as i32, sig) };
    }
}

/// SIGTERM to every stage still running, SIGKILL to those left after `grace`; reaps all.
pub fn stop_all(stages: &mut [Stage], grace: Duration) {
    for s in stages.iter_mut() {
        if s.poll().is_none() {
            s.signal(libc::SIGTERM);
        }
    }
    let deadline = Instant::now() + grace;
    while Instant::now() < deadline && stages.iter_mut().any(|s| s.poll().is_none()) {
        std::thread::sleep(Duration::from_millis(10));
    }
    for s in stages.iter_mut() {
        if s.poll().is_none() {
            s.signal(libc::SIGKILL);
            s.exit = s.child.wait().ok();
        }
    }
}
