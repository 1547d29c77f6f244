//! SIGKILL leaves nothing that blocks the next start: iceoryx2's dead-node cleanup on start
//! removes what a killed process left, so a new run on the same service prefix works.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dmpwalk_tests::{config, dmpwalk_bin, f, hil, read_json, repo_root, unique_prefix, Scratch};

struct Running {
    child: std::process::Child,
    log: Arc<Mutex<Vec<String>>>,
}

impl Running {
    fn start(prefix: &str) -> Self {
        let mut child = Command::new(dmpwalk_bin())
            .current_dir(repo_root())
            .args(["hil", "--config"])
            .arg(config("stand.toml"))
            .args(["--duration", "600", "--service-prefix", prefix])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let err = child.stderr.take().unwrap();
        let l = Arc::clone(&log);
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                l.lock().unwrap().push(line);
            }
        });
        Running { child, log }
    }

    fn wait_for(&self, needle: &str, timeout: Duration) -> String {
        let start = Instant::now();
        loop {
            if let Some(l) = self.log.lock().unwrap().iter().find(|l| l.contains(needle)) {
                return l.clone();
            }
            assert!(
                start.elapsed() < timeout,
                "no {needle:?} within {timeout:?}; log:\n{}",
                self.log.lock().unwrap().join("\n")
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn sim_pid(&self) -> i32 {
        let line = self.wait_for("sim host started (pid ", Duration::from_secs(30));
        let rest = line.split("(pid ").nth(1).unwrap();
        rest.split(')').next().unwrap().parse().unwrap()
    }
}

fn sigkill(pid: i32) {
    // SAFETY: signalling a process this test started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
}

fn alive(pid: i32) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| s.contains(") Z "))
            .unwrap_or(true)
}

fn stands_again(prefix: &str) {
    let out = Scratch::new("restart");
    let o = hil(
        &[
            "--config",
            config("stand.toml").to_str().unwrap(),
            "--duration",
            "3",
            "--out",
            out.path().to_str().unwrap(),
        ],
        prefix,
        Duration::from_secs(60),
    );
    assert_eq!(o.code(), 0, "restart failed:\n{}", o.stderr);
    let s = read_json(&out.path().join("summary.json"));
    assert!((f(&s, "pelvis.height_final") - 0.58).abs() < 0.02, "{s}");
}

#[test]
fn both_processes_killed_then_restart_on_same_prefix() {
    let prefix = unique_prefix("kill-both");
    let mut run = Running::start(&prefix);
    let sim = run.sim_pid();
    run.wait_for("sensor link up", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(500));
    sigkill(sim);
    sigkill(run.child.id() as i32);
    let _ = run.child.wait();
    let start = Instant::now();
    while alive(sim) && start.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!alive(sim), "sim host {sim} survived SIGKILL");
    stands_again(&prefix);
}

#[test]
fn sim_host_killed_controller_notices_then_restart() {
    let prefix = unique_prefix("kill-sim");
    let mut run = Running::start(&prefix);
    let sim = run.sim_pid();
    run.wait_for("sensor link up", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(300));
    sigkill(sim);
    // The controller notices its sim host is gone and exits with an error.
    let start = Instant::now();
    let status = loop {
        if let Some(st) = run.child.try_wait().unwrap() {
            break st;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "hil did not notice"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(!status.success());
    run.wait_for(
        "sim host exited before the run ended",
        Duration::from_secs(2),
    );
    stands_again(&prefix);
}

#[test]
fn controller_killed_sim_host_follows_then_restart() {
    let prefix = unique_prefix("kill-ctl");
    let mut run = Running::start(&prefix);
    let sim = run.sim_pid();
    run.wait_for("sensor link up", Duration::from_secs(30));
    std::thread::sleep(Duration::from_millis(300));
    sigkill(run.child.id() as i32);
    let _ = run.child.wait();
    // The sim host belongs to the hil run: it is told (parent-death signal) and exits.
    let start = Instant::now();
    while alive(sim) && start.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(!alive(sim), "sim host {sim} outlived its hil run");
    stands_again(&prefix);
}
