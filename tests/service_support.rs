//! Shared by the daemon and fault tests (`#[path]`-included, not a test of its own): the sim
//! host and `dmpwalk run` as separately started, separately killable processes with their logs
//! captured line by line (with arrival times), a persistent reader of the controller's status,
//! recorders of the sensor and command streams, and config variants beside the committed ones.
//!
//! Every child is killed (SIGKILL) and reaped on drop, and dies with the test process
//! (parent-death signal), so a failing test leaves no process behind.

#![allow(dead_code)]

use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dmpwalk_tests::{config, dmpwalk_bin, python, repo_root};
use iceoryx2::prelude::*;
use ipc_schema::{services::ServiceNames, CommandSample, ControllerStatus, SensorSample};

/// Lines a child wrote to stderr, each with the time it arrived here.
#[derive(Clone, Default)]
pub struct Log(Arc<Mutex<Vec<(Instant, String)>>>);

impl Log {
    fn capture(&self, pipe: impl std::io::Read + Send + 'static) {
        let lines = Arc::clone(&self.0);
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                lines.lock().unwrap().push((Instant::now(), line));
            }
        });
    }

    /// Everything so far, one line each.
    pub fn text(&self) -> String {
        let v = self.0.lock().unwrap();
        v.iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// The first line holding `needle` after line `from`, with its arrival time and index.
    pub fn find_from(&self, from: usize, needle: &str) -> Option<(usize, Instant, String)> {
        let v = self.0.lock().unwrap();
        v.iter()
            .enumerate()
            .skip(from)
            .find(|(_, (_, l))| l.contains(needle))
            .map(|(i, (t, l))| (i, *t, l.clone()))
    }

    /// How many lines so far.
    pub fn len(&self) -> usize {
        self.0.lock().unwrap().len()
    }

    /// How many lines hold `needle`.
    pub fn count(&self, needle: &str) -> usize {
        let v = self.0.lock().unwrap();
        v.iter().filter(|(_, l)| l.contains(needle)).count()
    }
}

/// A child process with its stderr captured.
pub struct Proc {
    pub name: &'static str,
    pub child: Child,
    pub log: Log,
}

impl Proc {
    pub fn spawn(name: &'static str, mut cmd: Command) -> Self {
        cmd.current_dir(repo_root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        let mut child = cmd.spawn().unwrap_or_else(|e| panic!("spawn {name}: {e}"));
        let log = Log::default();
        log.capture(child.stderr.take().unwrap());
        // stdout (the summary) joins the same log.
        log.capture(child.stdout.take().unwrap());
        Proc { name, child, log }
    }

    /// The pid.
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends `sig`.
    pub fn signal(&self, sig: i32) {
        // SAFETY: signalling a child this test started and has not reaped.
        unsafe { libc::kill(self.pid(), sig) };
    }

    /// SIGKILL and reap.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Waits for a log line holding `needle`, failing with the log after `timeout`.
    pub fn wait_for(&self, needle: &str, timeout: Duration) -> (Instant, String) {
        self.wait_for_from(0, needle, timeout)
    }

    /// As [`Proc::wait_for`], among lines after index `from` (see [`Log::len`]).
    pub fn wait_for_from(&self, from: usize, needle: &str, timeout: Duration) -> (Instant, String) {
        let start = Instant::now();
        loop {
            if let Some((_, t, l)) = self.log.find_from(from, needle) {
                return (t, l);
            }
            assert!(
                start.elapsed() < timeout,
                "{}: no {needle:?} within {timeout:?}; log:\n{}",
                self.name,
                self.log.text()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Waits for the exit, failing after `timeout`.
    pub fn wait_exit(&mut self, timeout: Duration) -> ExitStatus {
        let start = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                // Let the log threads catch the last lines.
                std::thread::sleep(Duration::from_millis(50));
                return st;
            }
            assert!(
                start.elapsed() < timeout,
                "{} did not exit within {timeout:?}; log:\n{}",
                self.name,
                self.log.text()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.kill();
        }
    }
}

/// Starts the sim host on flat ground (`configs/sim/flat.toml` unless `sim_config` is given).
pub fn sim_host(prefix: &str, realtime: bool) -> Proc {
    sim_host_with(prefix, realtime, &config("sim/flat.toml"))
}

/// Starts the sim host with a sim config.
pub fn sim_host_with(prefix: &str, realtime: bool, sim_config: &Path) -> Proc {
    let mut cmd = Command::new(python());
    cmd.args(["-m", "sim_host", "--config"])
        .arg(sim_config)
        .args(["--service-prefix", prefix]);
    if realtime {
        cmd.arg("--realtime");
    }
    Proc::spawn("sim host", cmd)
}

/// Starts `dmpwalk run --config CONFIG --service-prefix PREFIX ARGS...` with extra environment.
pub fn controller(config: &Path, prefix: &str, args: &[&str], env: &[(&str, &str)]) -> Proc {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(["run", "--config"])
        .arg(config)
        .args(["--service-prefix", prefix])
        .args(args)
        .env_remove("NOTIFY_SOCKET")
        .env_remove("WATCHDOG_USEC")
        .env_remove("WATCHDOG_PID");
    for (k, v) in env {
        cmd.env(k, v);
    }
    Proc::spawn("controller", cmd)
}

/// The test's own iceoryx2 node (iceoryx2's signal handling off, dead nodes cleaned first).
pub fn node(name: &str) -> Node<ipc::Service> {
    dmpwalk_runtime::ipc::create_node(name).unwrap().0
}

/// A persistent subscriber of the controller's status (one connection for the whole test).
pub struct StatusReader {
    node: Node<ipc::Service>,
    names: ServiceNames,
    port: Option<dmpwalk_runtime::ipc::StatusSubscriber>,
    last: Option<ControllerStatus>,
}

impl StatusReader {
    pub fn new(prefix: &str) -> Self {
        Self {
            node: node("test-status"),
            names: ServiceNames::new(prefix).unwrap(),
            port: None,
            last: None,
        }
    }

    /// Opens the subscriber now (the service must exist within `timeout`).
    pub fn connect(&mut self, timeout: Duration) {
        let start = Instant::now();
        while self.port.is_none() {
            self.latest();
            assert!(
                start.elapsed() < timeout,
                "no status service {}",
                self.names.status()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// The newest status, if the service exists and published one.
    pub fn latest(&mut self) -> Option<ControllerStatus> {
        if self.port.is_none() {
            self.port = match dmpwalk_runtime::ipc::StatusSubscriber::open(&self.node, &self.names)
            {
                Ok(p) => Some(p),
                Err(e @ dmpwalk_runtime::ipc::IpcError::Port { .. }) => panic!("{e}"),
                Err(_) => None,
            };
        }
        if let Some(s) = self.port.as_ref().and_then(|p| p.newest()) {
            self.last = Some(s);
        }
        self.last
    }

    /// Waits until the status satisfies `pred`, failing with `what` and the last status.
    pub fn wait(
        &mut self,
        what: &str,
        timeout: Duration,
        pred: impl Fn(&ControllerStatus) -> bool,
    ) -> ControllerStatus {
        let start = Instant::now();
        loop {
            if let Some(s) = self.latest() {
                if pred(&s) {
                    return s;
                }
            }
            assert!(
                start.elapsed() < timeout,
                "status: no {what} within {timeout:?}; last: {:?}",
                self.last
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// Every sample of one stream the test saw, with the time it saw it.
pub struct Recorder<T: Copy + Send + 'static> {
    pub samples: Arc<Mutex<Vec<(Instant, T)>>>,
    done: Arc<AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl<T> Recorder<T>
where
    T: Copy + Send + core::fmt::Debug + ZeroCopySend + 'static,
{
    /// Subscribes to `<prefix>/<service>` on its own thread, polling every 100 µs.
    pub fn start(prefix: &str, service: &str, type_name: &'static str) -> Self {
        let samples = Arc::new(Mutex::new(Vec::new()));
        let done = Arc::new(AtomicBool::new(false));
        let name = format!("{prefix}/{service}");
        let (s, d) = (Arc::clone(&samples), Arc::clone(&done));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let handle = std::thread::spawn(move || {
            let node = node("test-recorder");
            let svc = dmpwalk_runtime::ipc::open_stream::<T>(&node, &name, type_name).unwrap();
            let sub = svc.subscriber_builder().create().unwrap();
            ready_tx.send(()).unwrap();
            while !d.load(Ordering::Relaxed) {
                while let Ok(Some(x)) = sub.receive() {
                    s.lock().unwrap().push((Instant::now(), *x));
                }
                std::thread::sleep(Duration::from_micros(100));
            }
        });
        ready_rx.recv_timeout(Duration::from_secs(10)).unwrap();
        Self {
            samples,
            done,
            handle: Some(handle),
        }
    }

    /// A copy of what arrived so far.
    pub fn snapshot(&self) -> Vec<(Instant, T)> {
        self.samples.lock().unwrap().clone()
    }
}

impl<T: Copy + Send + 'static> Drop for Recorder<T> {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Records the commands the controller sends.
pub fn command_recorder(prefix: &str) -> Recorder<CommandSample> {
    Recorder::start(prefix, "command", CommandSample::TYPE_NAME)
}

/// Records the samples the sim host sends.
pub fn sensor_recorder(prefix: &str) -> Recorder<SensorSample> {
    Recorder::start(prefix, "sensor", SensorSample::TYPE_NAME)
}

/// A variant of a committed config, written beside it (so its relative paths resolve) under a
/// hidden name, removed on drop.
pub struct Variant(pub PathBuf);

impl Variant {
    pub fn new(base: &str, name: &str, edit: impl Fn(String) -> String) -> Self {
        let text = std::fs::read_to_string(config(base)).unwrap();
        let path = config(base).with_file_name(format!(
            ".test-{}-{name}-{}.toml",
            std::process::id(),
            dmpwalk_tests::unique_prefix("v")
        ));
        let v = Variant(path);
        v.write(&edit(text));
        v
    }

    /// Replaces the file's text (atomically: a reader never sees half a file).
    pub fn write(&self, text: &str) {
        let tmp = self.0.with_extension("tmp");
        std::fs::write(&tmp, text).unwrap();
        std::fs::rename(&tmp, &self.0).unwrap();
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    pub fn text(&self) -> String {
        std::fs::read_to_string(&self.0).unwrap()
    }
}

impl Drop for Variant {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// A `ms` figure for messages.
pub fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Whether every value of a command is finite.
pub fn command_finite(c: &CommandSample) -> bool {
    c.q_des
        .iter()
        .chain(&c.qd_des)
        .chain(&c.kp)
        .chain(&c.kd)
        .all(|v| v.is_finite())
}

/// Starts the walk as an operator would: whenever the controller stands, ask it to START
/// (again, if a lost link made it stand up anew), until it walks.
pub fn start_walking(prefix: &str, status: &mut StatusReader, timeout: Duration) {
    use ipc_schema::controller_state::{STAND, WALK};
    let client = dmpwalk_runtime::ipc::OperatorClient::new(prefix).unwrap();
    let start = Instant::now();
    let mut asked: Option<Instant> = None;
    loop {
        if let Some(s) = status.latest() {
            if s.state == WALK {
                return;
            }
            if s.state == STAND && asked.is_none_or(|t| t.elapsed() > Duration::from_millis(500)) {
                let mut r = ipc_schema::GaitRequest::zeroed();
                r.kind = ipc_schema::gait_request_kind::START;
                let _ = client.request(r, Duration::from_secs(2));
                asked = Some(Instant::now());
            }
        }
        assert!(
            start.elapsed() < timeout,
            "not walking within {timeout:?}; last status {:?}",
            status.latest()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}
