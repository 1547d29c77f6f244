//! Helpers for dmpwalk's cross-process tests: where the binaries and the Python environment
//! are, unique service prefixes, bounded child processes, and a look at iceoryx2's shared memory.
//!
//! Every cross-process test uses its own service prefix, starts and stops its own processes and
//! bounds them with a timeout, so a hang fails fast instead of stalling CI.

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The `dmpwalk` binary of the same build profile as the running test.
pub fn dmpwalk_bin() -> PathBuf {
    // A test executable lives in <target>/<profile>/deps/.
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().unwrap().parent().unwrap();
    let bin = profile_dir.join("dmpwalk");
    assert!(
        bin.exists(),
        "{} not built: run `cargo build --release -p dmpwalk` (make test does)",
        bin.display()
    );
    bin
}

/// The sim host's Python interpreter (the project's venv).
pub fn python() -> PathBuf {
    let p = repo_root().join(".venv/bin/python");
    assert!(p.exists(), "{} missing: run `make venv`", p.display());
    p
}

/// A config file of the repository.
pub fn config(rel: &str) -> PathBuf {
    repo_root().join("configs").join(rel)
}

static COUNTER: AtomicU32 = AtomicU32::new(0);

/// A service prefix no other test (or run) uses.
pub fn unique_prefix(test: &str) -> String {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_micros()
        % 1_000_000_000;
    format!("t-{test}-{}-{n}-{t}", std::process::id())
}

/// A fresh scratch directory under the target dir, removed on drop.
pub struct Scratch(PathBuf);

impl Scratch {
    /// A new empty directory.
    pub fn new(test: &str) -> Self {
        let exe = std::env::current_exe().unwrap();
        let base = exe.parent().unwrap().parent().unwrap().join("test-scratch");
        let dir = base.join(unique_prefix(test));
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    /// A new empty directory under the system's temporary directory, outside the checkout
    /// (for commands that must work from anywhere).
    pub fn outside_checkout(test: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("dmpwalk-{}", unique_prefix(test)));
        assert!(
            !dir.starts_with(repo_root()),
            "{} is inside the checkout",
            dir.display()
        );
        std::fs::create_dir_all(&dir).unwrap();
        Scratch(dir)
    }

    /// Its path.
    pub fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// What a finished child printed.
#[derive(Debug)]
pub struct Output {
    /// Exit status.
    pub status: ExitStatus,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
    /// Wall time it took.
    pub elapsed: Duration,
}

impl Output {
    /// Exit code (-1 if killed by a signal).
    pub fn code(&self) -> i32 {
        self.status.code().unwrap_or(-1)
    }
}

/// Runs `cmd` to completion, killing it (and failing) after `timeout`.
pub fn run_bounded(mut cmd: Command, timeout: Duration) -> Output {
    let start = Instant::now();
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let mut out_pipe = child.stdout.take().unwrap();
    let mut err_pipe = child.stderr.take().unwrap();
    let out_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = out_pipe.read_to_string(&mut s);
        s
    });
    let err_t = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = err_pipe.read_to_string(&mut s);
        s
    });
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if start.elapsed() > timeout {
            kill_tree(&mut child);
            let stdout = out_t.join().unwrap();
            let stderr = err_t.join().unwrap();
            panic!(
                "timed out after {timeout:?}: {cmd:?}\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        status,
        stdout: out_t.join().unwrap(),
        stderr: err_t.join().unwrap(),
        elapsed: start.elapsed(),
    }
}

/// Kills a child with SIGKILL and reaps it.
pub fn kill_tree(child: &mut Child) {
    let _ = child.kill();
    let _ = child.wait();
}

/// `dmpwalk hil` with `args` (a service prefix of its own is added), bounded by `timeout`.
pub fn hil(args: &[&str], prefix: &str, timeout: Duration) -> Output {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("hil")
        .args(args)
        .arg("--service-prefix")
        .arg(prefix);
    cmd.current_dir(repo_root());
    run_bounded(cmd, timeout)
}

/// Reads a JSON file.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The iceoryx2 shared-memory files currently in /dev/shm.
pub fn iceoryx_shm_files() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("iox2_"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// The pids an iceoryx2 shared-memory file name holds: its ids (services, ports) are a
/// creator's `UniqueSystemId`, a u128 of (seconds, nanoseconds, pid, counter) words.
pub fn shm_file_pids(file: &str) -> Vec<u32> {
    let stem = file.rsplit_once('.').map_or(file, |(s, _)| s);
    stem.split('_')
        .skip(2)
        .filter_map(|n| n.parse::<u128>().ok())
        .map(|v| (v >> 64) as u32)
        .collect()
}

/// A field of a JSON object as f64, with a clear failure.
pub fn f(v: &serde_json::Value, path: &str) -> f64 {
    let mut cur = v;
    for k in path.split('.') {
        cur = &cur[k];
    }
    cur.as_f64()
        .unwrap_or_else(|| panic!("{path} missing or not a number in {v}"))
}

/// A run's `telemetry.csv`, columns by name.
pub struct Telemetry {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Telemetry {
    /// Reads `dir/telemetry.csv`.
    pub fn read(dir: &Path) -> Self {
        let text = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
        let mut lines = text.lines();
        let header = lines
            .next()
            .unwrap()
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
            .collect();
        Telemetry { header, rows }
    }

    /// One column.
    pub fn col(&self, name: &str) -> Vec<f64> {
        let i = self
            .header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        self.rows.iter().map(|r| r[i]).collect()
    }

    /// When the robot fell, if it did (the project's one fall rule, `dmpwalk_core::fall`).
    pub fn fell_at(&self, hip_height: f64) -> Option<f64> {
        let time = self.col("t");
        let z = self.col("pelvis_z");
        let tilt = self.col("tilt");
        (0..time.len())
            .find(|&i| dmpwalk_core::fall::fallen(z[i], tilt[i], hip_height))
            .map(|i| time[i])
    }
}
