//! Issue 17's runner and issue 15.3's `dmpwalk robustness`, end to end: worker processes each
//! running `dmpwalk trial` (sim host + controller over iceoryx2, lockstep), the streamed
//! results file, resume after SIGINT, error rows, refused input; the Ray executor against a
//! real local Ray head (started and stopped here).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use dmpwalk_tests::{config, dmpwalk_bin, repo_root, run_bounded, unique_prefix, Scratch};

/// Bound of one robustness run of the tiny protocol in these tests.
const RUN_TIMEOUT: Duration = Duration::from_secs(600);

fn robustness(out: &Path, extra: &[&str], prefix: &str) -> Command {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("robustness")
        .arg("--config")
        .arg(config("robustness_tiny.toml"))
        .arg("--out")
        .arg(out)
        .arg("--service-prefix")
        .arg(prefix)
        .args(extra)
        .current_dir(repo_root());
    cmd
}

/// A CSV file as rows of column → value (no quoted commas in the files read here).
fn csv_rows(path: &Path) -> Vec<BTreeMap<String, String>> {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            header
                .iter()
                .map(|h| h.to_string())
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

fn data_lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

#[test]
fn robustness_writes_rows_rates_figure_and_resumes_after_sigint_without_rerunning() {
    // One draw per category (level, friction), off and on: 4 trials.
    let whole = Scratch::new("robust-whole");
    let o = run_bounded(
        robustness(
            whole.path(),
            &["--trials", "1", "--jobs", "2"],
            &unique_prefix("rw"),
        ),
        RUN_TIMEOUT,
    );
    assert_eq!(o.code(), 0, "{}\n{}", o.stdout, o.stderr);
    let trials = csv_rows(&whole.path().join("trials.csv"));
    assert_eq!(trials.len(), 4);
    let header = std::fs::read_to_string(whole.path().join("trials.csv")).unwrap();
    let header = header.lines().next().unwrap();
    for col in [
        "trial",
        "category",
        "feedback",
        "edge_x_m",
        "height_m",
        "mu",
        "crossed",
        "fell",
        "distance_m",
        "max_tilt_deg",
        "digest",
    ] {
        assert!(header.split(',').any(|c| c == col), "{col} in {header}");
    }
    for r in &trials {
        assert_eq!(r["status"], "ok", "{r:?}");
        assert_eq!(r["digest"].len(), 16, "{r:?}");
        let cat = r["category"].as_str();
        // Every sampled parameter of its category is present and inside the config's range.
        if cat == "level" {
            let h: f64 = r["height_m"].parse().unwrap();
            assert!((-0.03..=0.04).contains(&h), "{r:?}");
            let e: f64 = r["edge_x_m"].parse().unwrap();
            assert!((0.6..0.6 + 0.4 + 1e-9).contains(&e), "{r:?}");
        } else {
            assert_eq!(cat, "friction");
            let mu: f64 = r["mu"].parse().unwrap();
            assert!((0.4..=1.0).contains(&mu), "{r:?}");
        }
    }
    // The summary's rates are the rows' rates, with a Wilson interval, off beside on.
    let summary = std::fs::read_to_string(whole.path().join("summary.md")).unwrap();
    for cat in ["level", "friction"] {
        let line = summary
            .lines()
            .find(|l| l.starts_with(&format!("| {cat} |")))
            .unwrap_or_else(|| panic!("no {cat} row in\n{summary}"));
        for setting in ["off", "on"] {
            let k = trials
                .iter()
                .filter(|r| r["category"] == cat && r["feedback"] == setting)
                .filter(|r| r["crossed"] == "true")
                .count();
            assert!(line.contains(&format!("({k}/1;")), "{setting}: {line}");
        }
        assert_eq!(line.matches("95 % CI").count(), 2, "{line}");
    }
    let png = std::fs::read(whole.path().join("robustness.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));

    // `--report`: the same summary, figure table and figure from trials.csv alone (no trial
    // runs: `make reports`); another seed's protocol refuses the file, naming its line.
    let report = Scratch::new("robust-report");
    let file = whole.path().join("trials.csv");
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(["robustness", "--trials", "1", "--report"])
        .arg(&file)
        .arg("--config")
        .arg(config("robustness_tiny.toml"))
        .arg("--out")
        .arg(report.path())
        .current_dir(repo_root());
    let o = run_bounded(cmd, RUN_TIMEOUT);
    assert_eq!(o.code(), 0, "{}\n{}", o.stdout, o.stderr);
    assert!(!report.path().join("trials").exists(), "no trial ran");
    for name in ["summary.md", "figure.csv", "robustness.png"] {
        let (a, b) = (whole.path().join(name), report.path().join(name));
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "{} differs from {}",
            b.display(),
            a.display()
        );
    }
    // The runner's results.csv (all an interrupted run has) reports the same, and gives the
    // trials.csv.
    let from_results = Scratch::new("robust-report-results");
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(["robustness", "--trials", "1", "--report"])
        .arg(whole.path().join("results.csv"))
        .arg("--config")
        .arg(config("robustness_tiny.toml"))
        .arg("--out")
        .arg(from_results.path())
        .current_dir(repo_root());
    let o = run_bounded(cmd, RUN_TIMEOUT);
    assert_eq!(o.code(), 0, "{}\n{}", o.stdout, o.stderr);
    for name in ["trials.csv", "summary.md", "figure.csv", "robustness.png"] {
        let (a, b) = (whole.path().join(name), from_results.path().join(name));
        assert!(
            std::fs::read(&a).unwrap() == std::fs::read(&b).unwrap(),
            "{} differs from {}",
            b.display(),
            a.display()
        );
    }
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(["robustness", "--trials", "1", "--seed", "999", "--report"])
        .arg(&file)
        .arg("--config")
        .arg(config("robustness_tiny.toml"))
        .arg("--out")
        .arg(report.path())
        .current_dir(repo_root());
    let o = run_bounded(cmd, RUN_TIMEOUT);
    assert_eq!(o.code(), 2, "{}\n{}", o.stdout, o.stderr);
    assert!(
        o.stderr.contains("trials.csv: line 2") && o.stderr.contains("none of this protocol's"),
        "{}",
        o.stderr
    );

    // The same sweep one trial at a time, interrupted by SIGINT once a row is on disk.
    let cut = Scratch::new("robust-cut");
    let mut cmd = robustness(
        cut.path(),
        &["--trials", "1", "--jobs", "1"],
        &unique_prefix("rc"),
    );
    let mut child = cmd
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let results = cut.path().join("results.csv");
    let start = Instant::now();
    while data_lines(&results) < 1 {
        assert!(
            start.elapsed() < RUN_TIMEOUT,
            "no row within {RUN_TIMEOUT:?}"
        );
        assert!(child.try_wait().unwrap().is_none(), "ended before a row");
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: a signal to our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < RUN_TIMEOUT, "did not stop after SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert_eq!(status.code(), Some(130), "{status}");
    let kept = data_lines(&results);
    assert!((1..4).contains(&kept), "{kept} rows kept");
    let first_rows = csv_rows(&results);

    let o = run_bounded(
        robustness(
            cut.path(),
            &["--trials", "1", "--jobs", "2", "--resume"],
            &unique_prefix("rr"),
        ),
        RUN_TIMEOUT,
    );
    assert_eq!(o.code(), 0, "{}\n{}", o.stdout, o.stderr);
    assert!(
        o.stdout
            .contains(&format!("{} trials run, {kept} already recorded", 4 - kept)),
        "{}",
        o.stdout
    );
    // Same seed, same rows: the resumed sweep's table equals the uninterrupted one's.
    assert_eq!(
        std::fs::read_to_string(cut.path().join("trials.csv")).unwrap(),
        std::fs::read_to_string(whole.path().join("trials.csv")).unwrap()
    );
    // No finished trial ran twice: each recorded before the interruption started once, and
    // every trial has exactly one row.
    let rows = csv_rows(&results);
    assert_eq!(rows.len(), 4);
    let journal = std::fs::read_to_string(cut.path().join("results.journal")).unwrap();
    for r in &first_rows {
        let starts = journal
            .lines()
            .filter(|l| l.starts_with(&format!("start {} ", r["key"])))
            .count();
        assert_eq!(
            starts, 1,
            "{} started {starts} times:\n{journal}",
            r["name"]
        );
    }
    let mut keys: Vec<&str> = rows.iter().map(|r| r["key"].as_str()).collect();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), 4);
}

fn spec(name: &str, duration: f64, sim_toml: &str) -> serde_json::Value {
    spec_of(name, "walk.toml", duration, sim_toml)
}

/// A trial spec of a committed controller config.
fn spec_of(name: &str, controller: &str, duration: f64, sim_toml: &str) -> serde_json::Value {
    let file = config(controller);
    serde_json::json!({
        "version": 1,
        "name": name,
        "controller": { "file": file, "toml": std::fs::read_to_string(&file).unwrap() },
        "sim": { "toml": sim_toml },
        "duration": duration,
        "seed": 0,
        "telemetry": "none",
        "analysis": { "kind": "walk", "cross_x": null },
    })
}

#[test]
fn a_crashing_trial_is_an_error_row_and_the_other_trial_keeps_the_open_loop_digest() {
    let out = Scratch::new("sweep-crash");
    let flat = std::fs::read_to_string(config("sim/flat.toml")).unwrap();
    // The sim host refuses this config (friction beyond 5) and exits: the trial crashes.
    let bad = "robot = \"robot.toml\"\n[physics]\nfriction = 99.0\n";
    let specs = out.path().join("specs.jsonl");
    let lines = [spec("bad", 20.0, bad), spec("walk20", 20.0, &flat)]
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&specs, lines).unwrap();
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("sweep")
        .arg("--specs")
        .arg(&specs)
        .arg("--out")
        .arg(out.path())
        .arg("--jobs")
        .arg("2")
        .arg("--service-prefix")
        .arg(unique_prefix("crash"))
        .current_dir(repo_root());
    let o = run_bounded(cmd, RUN_TIMEOUT);
    assert_eq!(o.code(), 1, "{}\n{}", o.stdout, o.stderr);
    assert!(o.stderr.contains("bad:"), "{}", o.stderr);
    let rows = csv_rows(&out.path().join("results.csv"));
    assert_eq!(rows.len(), 2);
    let bad = rows.iter().find(|r| r["name"] == "bad").unwrap();
    assert_eq!(bad["status"], "error");
    let log = Path::new(&bad["log"]);
    let text = std::fs::read_to_string(log).unwrap();
    assert!(text.contains("friction"), "the log says why:\n{text}");
    let good = rows.iter().find(|r| r["name"] == "walk20").unwrap();
    assert_eq!(good["status"], "ok", "{good:?}");
    // The paper's open-loop walk through a spec is the same run as `hil` (TEAM.md baseline).
    assert_eq!(good["digest"], "6181fad5a9af69b1");
}

#[test]
fn zero_or_negative_jobs_and_bad_protocols_are_refused_before_anything_starts() {
    for jobs in ["0", "-1", "two"] {
        let out = Scratch::new("jobs");
        let dir = out.path().join("never");
        let o = run_bounded(
            robustness(&dir, &["--jobs", jobs], &unique_prefix("jobs")),
            Duration::from_secs(30),
        );
        assert_eq!(o.code(), 2, "--jobs {jobs}: {}", o.stderr);
        assert!(o.stderr.contains("--jobs"), "{}", o.stderr);
        assert!(!dir.exists(), "nothing is written");
    }
    let out = Scratch::new("protocol");
    let cfg = out.path().join("p.toml");
    let text = std::fs::read_to_string(config("robustness_tiny.toml"))
        .unwrap()
        .replace(
            "off = \"walk.toml\"",
            &format!("off = {:?}", config("walk.toml")),
        )
        .replace(
            "on = \"walk.toml\"",
            &format!("on = {:?}", config("walk.toml")),
        )
        .replace("mu = [0.4, 1.0]", "mu = [0.4, 9.0]");
    std::fs::write(&cfg, text).unwrap();
    let dir = out.path().join("never");
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("robustness")
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&dir);
    let o = run_bounded(cmd, Duration::from_secs(30));
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("p.toml") && o.stderr.contains("`friction.mu[1]`"),
        "{}",
        o.stderr
    );
    assert!(!dir.exists());
}

/// Bound on starting a local Ray head (Python, GCS, raylet) on a loaded 2-core machine.
const RAY_START_TIMEOUT: Duration = Duration::from_secs(120);
/// Bound on a Ray head's processes ending after SIGTERM to its process group.
const RAY_STOP_TIMEOUT: Duration = Duration::from_secs(20);
/// The Ray executor's bound on reaching a cluster (lab's `ray::CONNECT_TIMEOUT` and the start
/// margin on top of it), with slack for a loaded machine.
const RAY_REFUSAL_TIMEOUT: Duration = Duration::from_secs(75);

/// Free TCP ports on the loopback, all bound at once so they differ (released on return).
fn free_ports(n: usize) -> Vec<u16> {
    let socks: Vec<std::net::TcpListener> = (0..n)
        .map(|_| std::net::TcpListener::bind("127.0.0.1:0").unwrap())
        .collect();
    socks
        .iter()
        .map(|s| s.local_addr().unwrap().port())
        .collect()
}

/// Processes whose command line mentions `needle` (a path only ours contain).
fn processes_mentioning(needle: &str) -> Vec<(u32, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(raw) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&raw).replace('\0', " ");
        if cmd.contains(needle) && pid != std::process::id() {
            out.push((pid, cmd));
        }
    }
    out
}

/// A local Ray head (`ray start --head --block`, 2 CPUs), its own temp dir and ports on the
/// loopback, in its own process group; stopped by [`RayHead::stop`] (or on drop).
struct RayHead {
    child: Option<std::process::Child>,
    temp: std::path::PathBuf,
    address: String,
}

impl RayHead {
    fn start() -> Self {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        // Short: Ray's Unix sockets live under it (a socket path has at most 107 bytes).
        let temp = std::path::PathBuf::from(format!(
            "/tmp/dmpwalk-ray-{}-{}",
            std::process::id(),
            N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&temp);
        std::fs::create_dir_all(&temp).unwrap();
        // Every port Ray would otherwise take from its fixed defaults, so that a head of another
        // test or person on this machine does not collide with this one.
        let p = free_ports(18);
        let workers: Vec<String> = p[9..].iter().map(u16::to_string).collect();
        let ray = dmpwalk_tests::python().with_file_name("ray");
        let log = std::fs::File::create(temp.join("head.log")).unwrap();
        let mut cmd = Command::new(ray);
        cmd.args(["start", "--head", "--block", "--disable-usage-stats"])
            .args(["--node-ip-address", "127.0.0.1", "--num-cpus", "2"])
            .args(["--include-dashboard", "false"])
            .arg(format!("--port={}", p[0]))
            .arg(format!("--node-manager-port={}", p[1]))
            .arg(format!("--object-manager-port={}", p[2]))
            .arg(format!("--dashboard-port={}", p[3]))
            .arg(format!("--dashboard-agent-listen-port={}", p[4]))
            .arg(format!("--dashboard-agent-grpc-port={}", p[5]))
            .arg(format!("--runtime-env-agent-port={}", p[6]))
            .arg(format!("--metrics-export-port={}", p[7]))
            .arg(format!("--dashboard-grpc-port={}", p[8]))
            .arg(format!("--worker-port-list={}", workers.join(",")))
            .arg(format!("--temp-dir={}", temp.display()))
            .env("RAY_USAGE_STATS_ENABLED", "0")
            .stdin(std::process::Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log);
        std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
        let child = cmd.spawn().unwrap();
        let mut head = RayHead {
            child: Some(child),
            temp,
            address: format!("127.0.0.1:{}", p[0]),
        };
        let start = Instant::now();
        loop {
            let text = std::fs::read_to_string(head.temp.join("head.log")).unwrap_or_default();
            // `--block` prints this once every process of the head is up.
            if text.contains("block forever") {
                break;
            }
            let exited = head.child.as_mut().unwrap().try_wait().unwrap();
            if exited.is_some() || start.elapsed() > RAY_START_TIMEOUT {
                let left = head.stop();
                panic!("the Ray head did not start ({exited:?}; left {left:?}):\n{text}");
            }
            std::thread::sleep(Duration::from_millis(200));
        }
        head
    }

    /// Stops the head's process group and removes its temp dir; what was still running after
    /// the bound (then killed).
    fn stop(&mut self) -> Vec<(u32, String)> {
        let Some(mut child) = self.child.take() else {
            return Vec::new();
        };
        let group = child.id() as i32;
        // SAFETY: signals to the process group this test started (its leader is our child).
        unsafe { libc::kill(-group, libc::SIGTERM) };
        let needle = self.temp.to_string_lossy().to_string();
        let start = Instant::now();
        let mut reaped = false;
        while start.elapsed() < RAY_STOP_TIMEOUT {
            reaped = reaped || child.try_wait().unwrap().is_some();
            if reaped && processes_mentioning(&needle).is_empty() {
                break;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        let left = processes_mentioning(&needle);
        // SAFETY: as above; then each straggler by its pid (found by our own temp dir).
        unsafe { libc::kill(-group, libc::SIGKILL) };
        for (pid, _) in &left {
            unsafe { libc::kill(*pid as i32, libc::SIGKILL) };
        }
        let _ = child.wait();
        let _ = std::fs::remove_dir_all(&self.temp);
        left
    }
}

impl Drop for RayHead {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Session directories a Ray head started by process `pid` left in Ray's default temp dir.
fn default_ray_sessions_of(pid: u32) -> Vec<String> {
    std::fs::read_dir("/tmp/ray")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with("session_") && n.ends_with(&format!("_{pid}")))
                .collect()
        })
        .unwrap_or_default()
}

/// A record's figures: everything but where and how long it ran. The controller's tick count
/// goes too: on a loaded machine the lockstep loop can tick a few more times while a sample is
/// late (4001 against 4006 for the same 4 s walk, seen here), with the same trajectory digest.
fn figures(r: &dmpwalk_lab::trial::TrialRecord) -> dmpwalk_lab::trial::TrialRecord {
    let mut r = r.clone();
    r.core.wall_time_s = None;
    r.core.ticks = None;
    r.core.dir = Default::default();
    r.core.log = Default::default();
    r.core.error = String::new();
    r
}

fn sweep(specs: &Path, out: &Path, prefix: &str, extra: &[&str]) -> Command {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("sweep")
        .arg("--specs")
        .arg(specs)
        .arg("--out")
        .arg(out)
        .arg("--service-prefix")
        .arg(prefix)
        .args(extra)
        .current_dir(repo_root());
    cmd
}

#[test]
fn ray_records_equal_the_local_pool_s_and_resume_skips_them() {
    let scratch = Scratch::new("ray");
    let flat = std::fs::read_to_string(config("sim/flat.toml")).unwrap();
    let rough = std::fs::read_to_string(config("sim/rough.toml")).unwrap();
    // The sim host refuses this one (friction beyond 5): an error record on both executors.
    let bad = "robot = \"robot.toml\"\n[physics]\nfriction = 99.0\n";
    let specs = scratch.path().join("specs.jsonl");
    // Eight trials: open loop and with feedback, flat and rough, standing and walking, one bad.
    let lines: Vec<String> = [
        spec_of("stand5", "stand.toml", 5.0, &flat),
        spec_of("walk4", "walk.toml", 4.0, &flat),
        spec_of("rough4", "walk.toml", 4.0, &rough),
        spec_of("bad", "walk.toml", 4.0, bad),
        spec_of("stand3rough", "stand.toml", 3.0, &rough),
        spec_of("walk3", "walk.toml", 3.0, &flat),
        spec_of("fb4", "walk_feedback.toml", 4.0, &flat),
        spec_of("fb3rough", "walk_feedback.toml", 3.0, &rough),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    std::fs::write(&specs, lines.join("\n")).unwrap();

    let local = scratch.path().join("local");
    let o = run_bounded(
        sweep(&specs, &local, &unique_prefix("rl"), &["--jobs", "2"]),
        RUN_TIMEOUT,
    );
    assert_eq!(o.code(), 1, "one error row:\n{}\n{}", o.stdout, o.stderr);

    let mut head = RayHead::start();
    let on_ray = scratch.path().join("ray");
    let o = run_bounded(
        sweep(
            &specs,
            &on_ray,
            &unique_prefix("rr"),
            &["--ray", &head.address],
        ),
        RUN_TIMEOUT,
    );
    assert_eq!(o.code(), 1, "one error row:\n{}\n{}", o.stdout, o.stderr);
    assert!(
        o.stdout
            .contains("8 trials run, 0 already recorded, 1 errors"),
        "{}",
        o.stdout
    );
    // Resumed through the cluster: every trial is recorded, none runs again.
    let o = run_bounded(
        sweep(
            &specs,
            &on_ray,
            &unique_prefix("rs"),
            &["--ray", &head.address, "--resume"],
        ),
        RUN_TIMEOUT,
    );
    assert!(
        o.stdout.contains("0 trials run, 8 already recorded"),
        "{}\n{}",
        o.stdout,
        o.stderr
    );
    let head_pid = head.child.as_ref().unwrap().id();
    let temp = head.temp.clone();
    let left = head.stop();
    assert!(left.is_empty(), "Ray processes left running: {left:?}");
    assert!(!temp.exists(), "{} left", temp.display());
    let sessions = default_ray_sessions_of(head_pid);
    assert!(sessions.is_empty(), "left in /tmp/ray: {sessions:?}");

    let (_, local_rows) = dmpwalk_lab::sweep::read_results(&local.join("results.csv")).unwrap();
    let (_, ray_rows) = dmpwalk_lab::sweep::read_results(&on_ray.join("results.csv")).unwrap();
    assert_eq!(ray_rows.len(), 8);
    let by_name = |rows: &[dmpwalk_lab::trial::TrialRecord], name: &str| {
        rows.iter()
            .find(|r| r.core.name == name)
            .unwrap_or_else(|| panic!("no row {name}"))
            .clone()
    };
    use dmpwalk_lab::trial::Status;
    for name in [
        "stand5",
        "walk4",
        "rough4",
        "bad",
        "stand3rough",
        "walk3",
        "fb4",
        "fb3rough",
    ] {
        let l = by_name(&local_rows, name);
        let r = by_name(&ray_rows, name);
        // Same spec, same run: every figure and the digest, bit for bit.
        assert_eq!(figures(&r), figures(&l), "{name}");
        if name == "bad" {
            assert_eq!(r.core.status, Status::Error);
            // The error names the node it happened on, and the log there says why.
            assert!(r.core.error.starts_with("on node "), "{}", r.core.error);
            let log = std::fs::read_to_string(&r.core.log).unwrap();
            assert!(log.contains("friction"), "{log}");
        } else {
            assert_eq!(r.core.status, Status::Ok, "{name}: {}", r.core.error);
            assert_eq!(r.core.digest.len(), 16);
            assert!(on_ray
                .join("trials")
                .join(name)
                .join("record.json")
                .exists());
        }
    }
    // The open-loop stand through a spec, on the cluster, is the baseline run (TEAM.md).
    assert_eq!(by_name(&ray_rows, "stand5").core.digest, "f87db6bca97f5c53");
    // Handed over once each, in the first run only.
    let journal = std::fs::read_to_string(on_ray.join("results.journal")).unwrap();
    assert_eq!(journal.lines().count(), 8, "{journal}");
}

#[test]
fn an_unreachable_ray_address_exits_2_naming_it_before_anything_is_written() {
    let scratch = Scratch::new("ray-refused");
    let flat = std::fs::read_to_string(config("sim/flat.toml")).unwrap();
    let specs = scratch.path().join("specs.jsonl");
    std::fs::write(&specs, spec("walk4", 4.0, &flat).to_string()).unwrap();
    // A port nothing listens on (just released), and an address that is not one.
    let nobody = format!("127.0.0.1:{}", free_ports(1)[0]);
    for address in [nobody.as_str(), "no-port-here"] {
        let out = scratch.path().join("never");
        let o = run_bounded(
            sweep(&specs, &out, &unique_prefix("rn"), &["--ray", address]),
            RAY_REFUSAL_TIMEOUT,
        );
        assert_eq!(o.code(), 2, "{address}: {}\n{}", o.stdout, o.stderr);
        assert!(
            o.stderr
                .contains(&format!("cannot reach the Ray cluster at {address}")),
            "{}",
            o.stderr
        );
        assert!(!out.exists(), "nothing is written for {address}");
    }
}
