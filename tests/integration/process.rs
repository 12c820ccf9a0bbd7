//! The real binary as a child process, for the durability tests (`durability.rs`) and the
//! service measurements (`benches/service_measure.rs`, which includes this file with
//! `#[path]`): a temporary data directory, `riccati-pnt serve` started on a free loopback port
//! and found by its "listening" log line, killed with SIGKILL on drop; and the epochs and
//! session object they post.

#![allow(dead_code)] // each includer uses a different subset

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use riccati_pnt::sim::{ScenarioConfig, generate_3d};
use riccati_pnt::wire::Epoch;
use serde_json::{Value, json};

/// How long the process may take to start or to exit.
const STEP: Duration = Duration::from_secs(30);

/// A fresh directory under the system's temporary one, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().subsec_nanos();
        let dir = std::env::temp_dir().join(format!("riccati-pnt-{name}-{}-{nanos}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// `riccati-pnt serve` as a child process.
pub struct Process {
    child: Child,
    pub base: String,
    pub addr: String,
    /// The start-up's "sessions restored" log line.
    restored: String,
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn strip_ansi(line: &str) -> String {
    let mut out = String::with_capacity(line.len());
    let mut chars = line.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

impl Process {
    /// Start on a free port with `dir` as the data directory; waits for "listening".
    pub fn start(dir: &Path, extra: &[&str]) -> Self {
        let mut data_dir = vec!["--data-dir".as_ref(), dir.as_os_str()];
        data_dir.extend(extra.iter().map(std::ffi::OsStr::new));
        Self::spawn(&data_dir)
    }

    /// Start with `--ephemeral` (and `extra`).
    pub fn start_ephemeral(extra: &[&str]) -> Self {
        let mut args = vec![std::ffi::OsStr::new("--ephemeral")];
        args.extend(extra.iter().map(std::ffi::OsStr::new).filter(|a| *a != "--ephemeral"));
        Self::spawn(&args)
    }

    fn spawn(extra: &[&std::ffi::OsStr]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_riccati-pnt"))
            .args(["serve", "--addr", "127.0.0.1:0", "--create-burst", "0"])
            .args(extra)
            .env("RUST_LOG", "info")
            .env("NO_COLOR", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary starts");
        let stderr = child.stderr.take().unwrap();
        let (found, wait) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut sent = false;
            let mut restored = String::new();
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let line = strip_ansi(&line);
                if line.contains("sessions restored") {
                    restored = line.clone();
                }
                if !sent
                    && line.contains("listening")
                    && let Some(at) = line.split("addr=").nth(1)
                {
                    let addr = at.split_whitespace().next().unwrap_or("").to_string();
                    let _ = found.send((addr, std::mem::take(&mut restored)));
                    sent = true;
                }
            }
        });
        let (addr, restored) = wait.recv_timeout(STEP).expect("the server says where it listens");
        Self { child, base: format!("http://{addr}"), addr, restored }
    }

    /// A number of the start-up's "sessions restored" line (`sessions`, `epochs_replayed`,
    /// `from_snapshots`, …); `None` when the line or the field is missing.
    pub fn restored(&self, field: &str) -> Option<u64> {
        let at = self.restored.split(&format!("{field}=")).nth(1)?;
        at.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
    }

    pub fn pid(&self) -> i32 {
        i32::try_from(self.child.id()).unwrap()
    }

    /// SIGKILL: no shutdown, no flush.
    pub fn kill_9(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }

    /// Wait (bounded) for the process to exit by itself; its exit code.
    pub fn wait_exit(&mut self) -> Option<i32> {
        let deadline = Instant::now() + STEP;
        while Instant::now() < deadline {
            if let Some(status) = self.child.try_wait().unwrap() {
                return status.code();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

/// A static GPS receiver's epochs, noise-free.
pub fn gps_epochs(duration_s: f64) -> Vec<Epoch> {
    let cfg = ScenarioConfig { range_sigma_m: 0.5, duration_s, ..ScenarioConfig::default_for("gps-static").unwrap() };
    generate_3d("gps-static", &cfg)
        .unwrap()
        .iter()
        .map(|e| riccati_pnt::session::convert::wire_epoch(&e.epoch, None))
        .collect()
}

/// A session with the Earth-frame outputs (NMEA and the error to the receiver), so every part
/// of a fix is covered.
pub fn gnss_session(epochs: &[Epoch]) -> Value {
    // Any point near the receiver will do as the reference.
    let first = &epochs[0].satellites[0].position;
    let r = (first[0] * first[0] + first[1] * first[1] + first[2] * first[2]).sqrt();
    let surface: Vec<f64> = first.iter().map(|c| c / r * 6.371e6).collect();
    json!({"model": "clock_bias", "dimension": 3, "frame": "ecef", "diagnostics": {"uniqueness_every": 3},
           "output": {"reference_position": surface, "nmea": true}})
}
