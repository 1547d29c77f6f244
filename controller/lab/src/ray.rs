//! The Ray executor of the trial runner (`--ray ADDRESS`): each trial runs as a Ray task on one
//! of the cluster's nodes.
//!
//! The runner starts the sim host's Python driver (`python -m sim_host.lab.ray_sweep`, the
//! interpreter of the specs' sim host environment) and talks to it in JSON lines: the driver
//! connects to the cluster (bounded by [`CONNECT_TIMEOUT`]), takes one job per trial left to run
//! and submits one task per job; each task runs `dmpwalk trial` on its node (so the controller
//! and the sim host of a trial share that node's iceoryx2 shared memory) and replies with the
//! trial's `record.json`. Everything else is the runner's, as with the local pool: which trials
//! are left (`--resume`), the journal, the record checks, the one results file.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};

use crate::sweep::SweepError;
use crate::trial::{TrialRecord, TrialSpec, LOG_FILE};

/// How long the driver may take to reach the cluster (it gives up by itself then): a head on a
/// reachable network answers within seconds; an address where none answers would otherwise
/// keep Ray retrying for minutes.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(30);

/// On top of [`CONNECT_TIMEOUT`]: starting Python and importing Ray (a few seconds on a loaded
/// 2-core machine); past both the runner kills the driver.
const START_MARGIN: Duration = Duration::from_secs(30);

/// The driver's module.
const DRIVER_MODULE: &str = "sim_host.lab.ray_sweep";

/// The driver's exit code after SIGINT (`EXIT_INTERRUPTED` in the module).
const DRIVER_INTERRUPTED: i32 = 130;

/// Lines of the driver's stderr kept for an error message.
const STDERR_LINES: usize = 20;

/// How often the runner looks at the stop flag while trials run.
const POLL: Duration = Duration::from_millis(50);

/// What the runner sends for one trial (`run_trial`'s argument in the module).
#[derive(Debug, Serialize)]
struct Job<'a> {
    index: usize,
    exe: &'a Path,
    cwd: &'a Path,
    dir: PathBuf,
    prefix: String,
    /// The spec's JSON text, written as is on the node (its hash is this side's).
    spec: String,
}

/// A line from the driver.
#[derive(Debug, Deserialize)]
#[serde(tag = "event", rename_all = "lowercase")]
enum Message {
    Connected { nodes: u64, cpus: f64 },
    Error { message: String },
    Result(Reply),
}

/// The outcome of one task.
#[derive(Debug, Deserialize)]
struct Reply {
    index: usize,
    /// The node it ran on (host name and address); None when the task itself was lost.
    node: Option<String>,
    /// The trial's exit code; None when it did not start.
    exit: Option<i32>,
    /// `record.json`'s text.
    record: Option<String>,
    /// Why the trial could not start on the node.
    error: Option<String>,
}

/// A driver connected to a cluster, before the trials are handed over.
pub struct Driver {
    address: String,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<Result<Message, String>>,
    stderr: Arc<Mutex<VecDeque<String>>>,
    /// Nodes alive and CPUs of the cluster when it connected.
    pub nodes: u64,
    /// CPUs of the cluster when it connected.
    pub cpus: f64,
}

impl Driver {
    /// Starts the driver with `python` and waits until it reached the cluster at `address`;
    /// [`SweepError::RayUnreachable`] when it did not within [`CONNECT_TIMEOUT`].
    pub fn connect(address: &str, python: &Path) -> Result<Self, SweepError> {
        let unreachable = |message: String| SweepError::RayUnreachable {
            address: address.to_string(),
            message,
        };
        let mut cmd = Command::new(python);
        cmd.arg("-m")
            .arg(DRIVER_MODULE)
            .arg("--address")
            .arg(address)
            .arg("--connect-timeout")
            .arg(CONNECT_TIMEOUT.as_secs_f64().to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        crate::sweep::own_group_dying_with_parent(&mut cmd);
        let mut child = cmd.spawn().map_err(|e| {
            unreachable(format!(
                "cannot start the Ray driver ({} -m {DRIVER_MODULE}): {e}",
                python.display()
            ))
        })?;
        let stdout = child.stdout.take().expect("piped");
        let stderr_pipe = child.stderr.take().expect("piped");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { return };
                let m = serde_json::from_str::<Message>(&line)
                    .map_err(|e| format!("unreadable line from the driver ({e}): {line}"));
                if tx.send(m).is_err() {
                    return;
                }
            }
        });
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        let keep = Arc::clone(&stderr);
        std::thread::spawn(move || tail(stderr_pipe, &keep));
        let mut driver = Driver {
            address: address.to_string(),
            child,
            stdin: None,
            lines,
            stderr,
            nodes: 0,
            cpus: 0.0,
        };
        driver.stdin = driver.child.stdin.take();
        match driver.lines.recv_timeout(CONNECT_TIMEOUT + START_MARGIN) {
            Ok(Ok(Message::Connected { nodes, cpus })) => {
                driver.nodes = nodes;
                driver.cpus = cpus;
                Ok(driver)
            }
            Ok(Ok(Message::Error { message })) => {
                driver.end();
                Err(unreachable(message))
            }
            Ok(Ok(Message::Result(_))) | Ok(Err(_)) => {
                driver.end();
                Err(unreachable(format!(
                    "the driver did not say it connected{}",
                    driver.stderr_tail()
                )))
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                driver.end();
                Err(unreachable(format!(
                    "no answer within {} s{}",
                    (CONNECT_TIMEOUT + START_MARGIN).as_secs(),
                    driver.stderr_tail()
                )))
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                let status = driver.end();
                Err(unreachable(format!(
                    "the driver exited ({status}){}",
                    driver.stderr_tail()
                )))
            }
        }
    }

    /// Runs `todo` (indices into `specs`) on the cluster, sending each record through `tx` as
    /// its trial ends. When `stop` is set the driver cancels the running tasks; they send
    /// nothing. `Err` when the driver failed (the trials it did not report are left for
    /// `--resume`).
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        mut self,
        specs: &[TrialSpec],
        todo: &[usize],
        trials_dir: &Path,
        prefix: &str,
        exe: &Path,
        tx: &mpsc::Sender<(usize, TrialRecord)>,
        stop: &AtomicBool,
    ) -> Result<(), SweepError> {
        let address = self.address.clone();
        let failed = |message: String| SweepError::RayDriver {
            address: address.clone(),
            message,
        };
        let cwd = std::env::current_dir()
            .map_err(|e| failed(format!("cannot find the working directory: {e}")))?;
        let trials_dir = std::path::absolute(trials_dir)
            .map_err(|e| failed(format!("{}: {e}", trials_dir.display())))?;
        let exe =
            std::path::absolute(exe).map_err(|e| failed(format!("{}: {e}", exe.display())))?;
        {
            let mut stdin = self.stdin.take().expect("the driver's stdin, once");
            for &i in todo {
                let spec = &specs[i];
                let job = Job {
                    index: i,
                    exe: &exe,
                    cwd: &cwd,
                    dir: trials_dir.join(&spec.name),
                    prefix: format!("{prefix}-{i}"),
                    spec: serde_json::to_string_pretty(spec).expect("a spec serialises"),
                };
                let line = serde_json::to_string(&job).expect("a job serialises");
                if let Err(e) = writeln!(stdin, "{line}") {
                    self.end();
                    return Err(failed(format!(
                        "cannot hand trials to the driver: {e}{}",
                        self.stderr_tail()
                    )));
                }
            }
            // End of input: the driver submits them all.
        }
        let mut signalled = false;
        let mut broken = None;
        loop {
            match self.lines.recv_timeout(POLL) {
                Ok(Ok(Message::Result(reply))) => {
                    let Some(spec) = specs.get(reply.index) else {
                        broken = Some(format!("a result for trial {} of none", reply.index));
                        break;
                    };
                    if tx
                        .send(record_of(spec, &trials_dir.join(&spec.name), reply))
                        .is_err()
                    {
                        break;
                    }
                }
                Ok(Ok(other)) => {
                    broken = Some(format!("unexpected message from the driver: {other:?}"));
                    break;
                }
                Ok(Err(e)) => {
                    broken = Some(e);
                    break;
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            if stop.load(Ordering::Relaxed) && !signalled {
                // SAFETY: a signal to our own child's pid.
                unsafe { libc::kill(self.child.id() as i32, libc::SIGINT) };
                signalled = true;
            }
        }
        if let Some(why) = broken {
            self.end();
            return Err(failed(why));
        }
        let status = self.child.wait().map_err(|e| failed(e.to_string()))?;
        if status.success() || (signalled && status.code() == Some(DRIVER_INTERRUPTED)) {
            Ok(())
        } else {
            Err(failed(format!(
                "the driver exited ({status}){}",
                self.stderr_tail()
            )))
        }
    }

    /// Kills the driver (its group) and reaps it.
    fn end(&mut self) -> std::process::ExitStatus {
        // SAFETY: a signal to our own child's process group (it leads its own).
        unsafe { libc::kill(-(self.child.id() as i32), libc::SIGKILL) };
        self.child
            .wait()
            .unwrap_or_else(|_| std::os::unix::process::ExitStatusExt::from_raw(0))
    }

    /// The last lines the driver wrote to stderr, as the end of an error message.
    fn stderr_tail(&self) -> String {
        // Its reader ends with the pipe: give it a moment after the driver is gone.
        std::thread::sleep(POLL);
        let lines = self.stderr.lock().map(|l| l.clone()).unwrap_or_default();
        if lines.is_empty() {
            String::new()
        } else {
            let text: Vec<String> = lines.into_iter().collect();
            format!("; its stderr ends:\n  {}", text.join("\n  "))
        }
    }
}

/// Keeps the last [`STDERR_LINES`] lines of `pipe`.
fn tail(pipe: impl Read, keep: &Mutex<VecDeque<String>>) {
    for line in BufReader::new(pipe).lines() {
        let Ok(line) = line else { return };
        if let Ok(mut k) = keep.lock() {
            if k.len() == STDERR_LINES {
                k.pop_front();
            }
            k.push_back(line);
        }
    }
}

/// A reply as the runner's record: the same checks as a local trial's, and an error names the
/// node it happened on.
fn record_of(spec: &TrialSpec, dir: &Path, reply: Reply) -> (usize, TrialRecord) {
    let node = reply.node.as_deref().unwrap_or("an unknown node");
    let log = dir.join(LOG_FILE);
    let mut r = match reply.error {
        Some(why) => {
            let mut r = TrialRecord::error(spec, dir, why);
            r.core.log = log;
            r
        }
        None => {
            let exit = match reply.exit {
                Some(code) => format!("exit status: {code}"),
                None => "no exit status".to_string(),
            };
            crate::sweep::record_of(spec, dir, log, reply.exit, &exit, reply.record)
        }
    };
    if r.core.status == crate::trial::Status::Error {
        r.core.error = format!("on node {node}: {}", r.core.error);
    }
    (reply.index, r)
}

/// The interpreter of the sim host's environment that the specs name (their controller
/// config's `sim.python`): the driver runs there, beside Ray.
pub fn driver_python(spec: &TrialSpec) -> Result<PathBuf, SweepError> {
    spec.controller_config(Path::new("sim.toml"))
        .map(|c| c.sim.python)
        .map_err(|e| SweepError::Specs(format!("trial {:?}: {e}", spec.name)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_driver_s_lines_parse() {
        let m: Message = serde_json::from_str(
            r#"{"event": "connected", "address": "a:1", "nodes": 2, "cpus": 4.0}"#,
        )
        .unwrap();
        assert!(matches!(m, Message::Connected { nodes: 2, .. }));
        let m: Message = serde_json::from_str(
            r#"{"event": "result", "index": 3, "node": "n (1.2.3.4)", "exit": 1, "record": null, "error": null}"#,
        )
        .unwrap();
        let Message::Result(reply) = m else {
            panic!("{m:?}")
        };
        let spec = crate::trial::tests::spec("t");
        let (i, r) = record_of(&spec, Path::new("/d/t"), reply);
        assert_eq!(i, 3);
        assert_eq!(r.core.status, crate::trial::Status::Error);
        assert!(
            r.core.error.starts_with("on node n (1.2.3.4): ")
                && r.core.error.contains("without a record"),
            "{}",
            r.core.error
        );
        assert_eq!(r.core.log, Path::new("/d/t").join(LOG_FILE));
    }

    #[test]
    fn a_record_for_another_spec_is_an_error() {
        let spec = crate::trial::tests::spec("t");
        let other = crate::trial::tests::spec("u");
        let text = serde_json::to_string(&TrialRecord::new(&other, Path::new("/d/u"))).unwrap();
        let reply = Reply {
            index: 0,
            node: Some("n".into()),
            exit: Some(0),
            record: Some(text),
            error: None,
        };
        let (_, r) = record_of(&spec, Path::new("/d/t"), reply);
        assert!(r.core.error.contains("spec hash"), "{}", r.core.error);
        let ok = serde_json::to_string(&TrialRecord::new(&spec, Path::new("/d/t"))).unwrap();
        let reply = Reply {
            index: 0,
            node: Some("n".into()),
            exit: Some(0),
            record: Some(ok),
            error: None,
        };
        let (_, r) = record_of(&spec, Path::new("/d/t"), reply);
        assert_eq!(r.core.status, crate::trial::Status::Ok, "{}", r.core.error);
    }
}
