//! Issue 8's daemon tests: `dmpwalk run` as a systemd-style service next to a separately
//! started sim host (lockstep unless said otherwise): sd_notify over a socket the test opens
//! itself, SIGTERM/SIGINT through the stop ramp, SIGHUP reloads, the realtime set-up's
//! refusals, the MCAP telemetry read back, and the unit file checked by `systemd-analyze`.
//!
//! `soak_ten_minutes_realtime` is `#[ignore]`d: `make soak` runs it.

#[path = "service_support.rs"]
mod support;

use std::os::unix::net::UnixDatagram;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dmpwalk_tests::{config, read_json, repo_root, unique_prefix, Scratch};
use ipc_schema::controller_state;
use support::{controller, ms, sim_host, StatusReader, Variant};

const START: Duration = Duration::from_secs(40);

/// Datagrams received on a notify socket, with their arrival times.
struct NotifySocket {
    path: std::path::PathBuf,
    messages: Arc<Mutex<Vec<(Instant, String)>>>,
}

impl NotifySocket {
    fn bind(dir: &std::path::Path) -> Self {
        let path = dir.join("notify.sock");
        let sock = UnixDatagram::bind(&path).unwrap();
        sock.set_read_timeout(Some(Duration::from_millis(100)))
            .unwrap();
        let messages = Arc::new(Mutex::new(Vec::new()));
        let m = Arc::clone(&messages);
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            // Ends when the test process does.
            loop {
                if let Ok(n) = sock.recv(&mut buf) {
                    let text = String::from_utf8_lossy(&buf[..n]).into_owned();
                    let now = Instant::now();
                    let mut v = m.lock().unwrap();
                    for line in text.lines() {
                        v.push((now, line.to_string()));
                    }
                }
            }
        });
        Self { path, messages }
    }

    fn all(&self) -> Vec<(Instant, String)> {
        self.messages.lock().unwrap().clone()
    }

    fn wait_for(&self, line: &str, timeout: Duration) -> Instant {
        let start = Instant::now();
        loop {
            if let Some((t, _)) = self.all().into_iter().find(|(_, l)| l == line) {
                return t;
            }
            assert!(
                start.elapsed() < timeout,
                "no {line:?} on the notify socket within {timeout:?}; got:\n{}",
                self.dump()
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn pings_between(&self, from: Instant, to: Instant) -> Vec<Instant> {
        self.all()
            .into_iter()
            .filter(|(t, l)| l == "WATCHDOG=1" && *t >= from && *t < to)
            .map(|(t, _)| t)
            .collect()
    }

    fn dump(&self) -> String {
        self.all()
            .into_iter()
            .map(|(_, l)| l)
            .collect::<Vec<_>>()
            .join("\n")
    }
}

#[test]
fn notify_socket_gets_ready_watchdog_status_and_stopping() {
    let scratch = Scratch::new("notify");
    let notify = NotifySocket::bind(scratch.path());
    let prefix = unique_prefix("notify");
    let mut sim = sim_host(&prefix, false);
    let sock = notify.path.to_str().unwrap().to_string();
    // WATCHDOG_USEC = 200 ms: a ping every 100 ms.
    let mut ctl = controller(
        &config("stand.toml"),
        &prefix,
        &[],
        &[("NOTIFY_SOCKET", &sock), ("WATCHDOG_USEC", "200000")],
    );
    let mut status = StatusReader::new(&prefix);

    // READY=1 only once the robot stands.
    let ready = notify.wait_for("READY=1", START);
    let (stand_at, _) = ctl.wait_for("controller state: stand", Duration::from_secs(1));
    assert!(
        stand_at <= ready + Duration::from_millis(20),
        "READY=1 came before the stand"
    );
    let s = status.wait("a standing controller", Duration::from_secs(2), |s| {
        s.state == controller_state::STAND
    });
    assert!(
        (s.pelvis_height - 0.58).abs() < 0.03,
        "READY with pelvis at {}",
        s.pelvis_height
    );
    let before_ready: Vec<String> = notify
        .all()
        .into_iter()
        .filter(|(t, _)| *t < ready)
        .map(|(_, l)| l)
        .collect();
    assert!(
        !before_ready.iter().any(|l| l == "READY=1"),
        "{before_ready:?}"
    );
    assert!(
        before_ready.iter().any(|l| l.starts_with("STATUS=waiting")),
        "{before_ready:?}"
    );

    // Pings while the loop ticks: at least 5 in one second at a 100 ms interval.
    std::thread::sleep(Duration::from_millis(1000));
    let pings = notify.pings_between(ready, ready + Duration::from_millis(1000));
    assert!(
        pings.len() >= 5,
        "{} pings in 1 s:\n{}",
        pings.len(),
        notify.dump()
    );
    let statuses: Vec<String> = notify
        .all()
        .into_iter()
        .filter_map(|(_, l)| l.strip_prefix("STATUS=").map(str::to_string))
        .collect();
    assert!(
        statuses.iter().any(|l| l.starts_with("stand | link up")),
        "{statuses:?}"
    );

    // A stalled loop (its lockstep sim host stopped: no samples, no ticks) gets no pings.
    sim.signal(libc::SIGSTOP);
    let stalled = Instant::now();
    std::thread::sleep(Duration::from_millis(800));
    // One ping may already be on its way when the ticks stop; then none for 3 intervals.
    let during = notify.pings_between(stalled + Duration::from_millis(250), Instant::now());
    assert!(
        during.is_empty(),
        "{} watchdog pings while the loop was stalled",
        during.len()
    );
    ctl.wait_for("watchdog pings withheld", Duration::from_secs(1));
    // Once it runs again (the sim host resumes, in its damping hold), so do the pings.
    sim.signal(libc::SIGCONT);
    let resumed = Instant::now();
    let start = Instant::now();
    while notify.pings_between(resumed, Instant::now()).is_empty() {
        assert!(
            start.elapsed() < Duration::from_secs(5),
            "no pings after the loop resumed:\n{}",
            ctl.log.text()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    ctl.wait_for("watchdog pings resumed", Duration::from_secs(2));

    // SIGINT: STOPPING=1, exit 0 within the stop timeout (2 s).
    ctl.signal(libc::SIGINT);
    let t0 = Instant::now();
    let st = ctl.wait_exit(Duration::from_secs(5));
    let took = t0.elapsed();
    assert!(st.success(), "exit {st:?}:\n{}", ctl.log.text());
    assert!(took < Duration::from_millis(2500), "exit took {took:?}");
    notify.wait_for("STOPPING=1", Duration::from_secs(1));
    notify.wait_for("STATUS=stopped", Duration::from_secs(1));
    println!(
        "notify: READY after stand, {} pings in the first second, exit {:.0} ms after SIGINT",
        pings.len(),
        ms(took)
    );
    sim.kill();
}

#[test]
fn sigterm_mid_walk_ramps_down_holds_and_exits_in_time_with_mcap_telemetry() {
    let out = Scratch::new("sigterm");
    let prefix = unique_prefix("sigterm");
    // A stop timeout with room for the ramp (two 0.7 s steps) on a busy machine; the default
    // 2 s is what the notify test's SIGINT exits within.
    let variant = Variant::new("walk.toml", "sigterm", |t| {
        t.replace("stop_timeout_s = 2.0", "stop_timeout_s = 4.0")
    });
    assert!(variant.text().contains("stop_timeout_s = 4.0"));
    let mut sim = sim_host(&prefix, false);
    let mut ctl = controller(
        variant.path(),
        &prefix,
        &["--out", out.path().to_str().unwrap()],
        &[],
    );
    let mut status = StatusReader::new(&prefix);
    support::start_walking(&prefix, &mut status, START);

    ctl.signal(libc::SIGTERM);
    let t0 = Instant::now();
    let st = ctl.wait_exit(Duration::from_secs(6));
    let took = t0.elapsed();
    assert!(st.success(), "exit {st:?}:\n{}", ctl.log.text());
    let log = ctl.log.text();
    assert!(
        log.contains("SIGTERM: stopping the walk through its stop ramp"),
        "{log}"
    );
    assert!(log.contains("the robot holds its stance"), "{log}");
    // Within the configured time (and the process is gone, not just the loop).
    assert!(took < Duration::from_millis(4000), "exit took {took:?}");
    let s = read_json(&out.path().join("summary.json"));
    assert_eq!(s["final_state"], "stand", "{s}");
    assert_eq!(s["nonfinite_commands_replaced"], 0, "{s}");

    // The MCAP file holds every record handed to the writer, in order, all finite, and shows
    // the walk, its stop ramp and the stance.
    let records = s["telemetry_records"].as_u64().unwrap();
    assert_eq!(s["telemetry_dropped"], 0, "{s}");
    let mut states = Vec::<String>::new();
    let mut last_seq = None;
    let mut nulls = 0;
    let n = dmpwalk_runtime::telemetry::read_mcap(
        &out.path().join(dmpwalk_runtime::telemetry::MCAP_FILE),
        |m| {
            assert_eq!(m.topic, dmpwalk_runtime::telemetry::MCAP_TOPIC);
            let v: serde_json::Value = serde_json::from_slice(m.data).unwrap();
            let seq = v["seq"].as_u64().unwrap();
            if let Some(l) = last_seq {
                assert_eq!(seq, l + 1);
            }
            last_seq = Some(seq);
            let name = v["state_name"].as_str().unwrap().to_string();
            if states.last() != Some(&name) {
                states.push(name);
            }
            for q in v["q_des"].as_object().unwrap().values() {
                nulls += q.is_null() as u32;
            }
        },
    )
    .unwrap();
    assert_eq!(n, records);
    assert_eq!(nulls, 0);
    let tail: Vec<&str> = states
        .iter()
        .rev()
        .take(3)
        .rev()
        .map(|s| s.as_str())
        .collect();
    assert_eq!(tail, ["walk", "stop", "stand"], "{states:?}");
    assert!(out.path().join("telemetry.csv").exists());
    println!(
        "SIGTERM mid-walk: exit 0 after {:.0} ms; {records} telemetry records in MCAP",
        ms(took)
    );
    sim.kill();
}

#[test]
fn sighup_reloads_gait_targets_and_refuses_a_bad_file() {
    let prefix = unique_prefix("sighup");
    let variant = Variant::new("walk.toml", "sighup", |t| t);
    let original = variant.text();
    let mut sim = sim_host(&prefix, false);
    let mut ctl = controller(variant.path(), &prefix, &[], &[]);
    let mut status = StatusReader::new(&prefix);
    support::start_walking(&prefix, &mut status, START);
    let s = status.latest().unwrap();
    assert!((s.target.step_length - 0.20).abs() < 1e-12, "{s:?}");

    // A good reload: new step length and speed (same step period, 0.7 s).
    let good = original
        .replace("step_length = 0.20\n", "step_length = 0.16\n")
        .replace("speed = 0.2857\n", "speed = 0.2286\n");
    assert_ne!(good, original);
    variant.write(&good);
    let mark = ctl.log.len();
    ctl.signal(libc::SIGHUP);
    ctl.wait_for_from(
        mark,
        "SIGHUP: gait targets reloaded",
        Duration::from_secs(5),
    );
    let s = status.wait("the reloaded targets", Duration::from_secs(5), |s| {
        (s.target.step_length - 0.16).abs() < 1e-12
    });
    assert!((s.target.speed - 0.2286).abs() < 1e-12, "{s:?}");
    assert_eq!(s.state, controller_state::WALK, "the walk goes on");

    // Bad reloads are refused with a message naming the problem; the targets stay.
    for (bad, needle) in [
        (
            good.replace("step_length = 0.16\n", "step_length = 0.9\n"),
            "gait.target.step_length",
        ),
        (good.replace("speed = 0.2286\n", "speed = \n"), "line"),
        (
            good.replace("[gait.target]", "[gait.target]\nstride = 1.0"),
            "stride",
        ),
    ] {
        variant.write(&bad);
        let mark = ctl.log.len();
        let ticks = status.latest().unwrap().ticks;
        ctl.signal(libc::SIGHUP);
        let (_, line) = ctl.wait_for_from(mark, "SIGHUP: reload refused", Duration::from_secs(5));
        assert!(line.contains(needle), "{needle:?} not in {line}");
        assert!(line.contains("stay step_length 0.16"), "{line}");
        let s = status.wait("the loop ticking on", Duration::from_secs(5), |s| {
            s.ticks > ticks + 100
        });
        assert!((s.target.step_length - 0.16).abs() < 1e-12, "{s:?}");
        assert!(ipc_schema::controller_state_name(s.state) != "link-lost");
    }
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
    sim.kill();
}

#[test]
fn realtime_setup_refusals_warn_once_each_and_the_daemon_goes_on() {
    let prefix = unique_prefix("rtsetup");
    // CPU 1000 does not exist here: pinning is refused. SCHED_FIFO and mlockall may or may not
    // be granted (root, LimitRTPRIO); each refusal is one warning.
    let variant = Variant::new("stand.toml", "rtsetup", |t| {
        t.replace("fifo_priority = 0 ", "fifo_priority = 10 ")
            .replace("lock_memory = false", "lock_memory = true")
            .replace("cpu = -1 ", "cpu = 1000 ")
    });
    assert!(variant.text().contains("cpu = 1000"));
    let mut sim = sim_host(&prefix, false);
    let mut ctl = controller(variant.path(), &prefix, &[], &[]);
    ctl.wait_for("ready: the robot stands", START);
    let log = ctl.log.text();
    assert_eq!(
        ctl.log.count("cannot pin the control thread to CPU 1000"),
        1,
        "{log}"
    );
    let warnings = ctl.log.count("realtime set-up: cannot");
    let granted =
        log.contains("SCHED_FIFO priority 10") as usize + log.contains("memory locked") as usize;
    assert_eq!(warnings + granted, 3, "one line per step:\n{log}");
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
    sim.kill();
    println!(
        "realtime set-up: {warnings} refused (one warning each), {granted} of SCHED_FIFO/mlockall granted"
    );
}

#[test]
fn unit_file_passes_systemd_analyze_verify() {
    let unit = repo_root().join("configs/dmpwalk.service");
    let text = std::fs::read_to_string(&unit).unwrap();
    let directive = |key: &str| {
        text.lines()
            .map(str::trim)
            .find_map(|l| l.strip_prefix(key).and_then(|r| r.strip_prefix('=')))
            .map(str::trim)
    };
    assert_eq!(directive("Type"), Some("notify"));
    assert_eq!(directive("Restart"), Some("on-failure"));
    assert!(directive("WatchdogSec").is_some());
    assert!(directive("LimitRTPRIO").is_some());
    assert!(directive("LimitMEMLOCK").is_some());
    assert!(directive("ExecStart").is_some_and(|e| e.contains(" run --config ")));
    // A private /tmp or a dynamic user would hide or remove iceoryx2's shared memory.
    assert!(directive("PrivateTmp").is_none_or(|v| v == "no"));
    assert!(directive("DynamicUser").is_none_or(|v| v == "no"));
    assert!(directive("RemoveIPC").is_none_or(|v| v == "no"));

    // No silent skip: without systemd-analyze the unit is not verified, so the test fails and
    // says how to get it (`make setup` installs it where it can: as root with apt-get).
    let found = std::process::Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        found,
        "systemd-analyze is not installed, so configs/dmpwalk.service cannot be verified: \
         install it with `apt-get install systemd` (as root; `make setup` does this where it can)"
    );
    // verify checks that ExecStart's program exists: point it at this build, in a copy.
    let scratch = Scratch::new("unit");
    let bin = dmpwalk_tests::dmpwalk_bin();
    let exec = directive("ExecStart").unwrap();
    let program = exec.split_whitespace().next().unwrap();
    let copy = scratch.path().join("dmpwalk.service");
    std::fs::write(&copy, text.replace(program, bin.to_str().unwrap())).unwrap();
    let out = std::process::Command::new("systemd-analyze")
        .arg("verify")
        .arg(&copy)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "systemd-analyze verify failed:\n{stderr}"
    );
    // verify also warns (exit 0) about unknown keys and bad values: none.
    let ours: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("dmpwalk.service"))
        .collect();
    assert!(ours.is_empty(), "{ours:?}");
}

/// `make soak`: ten minutes of realtime walking and standing (600,000 ticks), checking that no
/// value is non-finite, the controller's memory does not grow after the first second, and
/// counting the missed ticks. `SOAK_SECONDS` shortens it.
#[test]
#[ignore]
fn soak_ten_minutes_realtime() {
    let seconds: f64 = std::env::var("SOAK_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(600.0);
    let out = match std::env::var("SOAK_OUT") {
        Ok(d) => {
            std::fs::create_dir_all(&d).unwrap();
            std::path::PathBuf::from(d)
        }
        Err(_) => Scratch::new("soak").path().to_path_buf(),
    };
    let prefix = unique_prefix("soak");
    // Standing, with walking bouts on command: walk 15 s, stand 45 s, each minute, on ground
    // long enough for ten bouts (the open-loop walk may fall; the loop is what is soaked).
    let ground = Variant::new("sim/flat.toml", "soak", |t| {
        t.replace("extent = [-5.0, 20.0]", "extent = [-5.0, 60.0]")
    });
    assert!(ground.text().contains("[-5.0, 60.0]"));
    let mut sim = support::sim_host_with(&prefix, true, ground.path());
    let duration = format!("{seconds}");
    let mut ctl = controller(
        &config("stand.toml"),
        &prefix,
        &[
            "--realtime",
            "--duration",
            &duration,
            "--out",
            out.to_str().unwrap(),
            "--telemetry",
            &std::env::var("SOAK_TELEMETRY").unwrap_or_else(|_| "mcap".into()),
        ],
        &[],
    );
    let pid = ctl.pid();
    let rss = move || -> Option<u64> {
        let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
        let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
        line.split_whitespace().nth(1)?.parse().ok()
    };
    let mut status = StatusReader::new(&prefix);
    status.wait("a running loop", START, |s| s.sim_link == 1 && s.ticks > 0);
    let t0 = Instant::now();
    // The baseline: RSS after the loop's first second.
    std::thread::sleep(Duration::from_secs(1));
    let rss_first = rss().unwrap();
    let mut rss_max = rss_first;
    let mut samples = vec![(0.0, rss_first)];
    let client = dmpwalk_runtime::ipc::OperatorClient::new(&prefix).unwrap();
    let request = |kind| {
        let mut r = ipc_schema::GaitRequest::zeroed();
        r.kind = kind;
        let _ = client.request(r, Duration::from_secs(2));
    };
    let mut walking = false;
    loop {
        let t = t0.elapsed().as_secs_f64();
        if ctl.child.try_wait().unwrap().is_some() {
            break;
        }
        let minute_phase = t % 60.0;
        if !walking && (5.0..20.0).contains(&minute_phase) {
            request(ipc_schema::gait_request_kind::START);
            walking = true;
        } else if walking && !(5.0..20.0).contains(&minute_phase) {
            request(ipc_schema::gait_request_kind::STOP);
            walking = false;
        }
        if let Some(r) = rss() {
            rss_max = rss_max.max(r);
            let every = if t < 20.0 { 1.0 } else { 10.0 };
            if samples.last().is_none_or(|(ts, _)| t - ts >= every) {
                samples.push((t, r));
            }
        }
        assert!(
            t < seconds + 60.0,
            "the soak did not end:\n{}",
            ctl.log.text()
        );
        std::thread::sleep(Duration::from_millis(250));
    }
    let st = ctl.wait_exit(Duration::from_secs(10));
    assert!(st.success(), "{}", ctl.log.text());
    sim.kill();
    let s = read_json(&out.join("summary.json"));
    let mut nulls = 0u64;
    let mut messages = 0u64;
    let mcap = out.join(dmpwalk_runtime::telemetry::MCAP_FILE);
    if mcap.exists() {
        dmpwalk_runtime::telemetry::read_mcap(&mcap, |m| {
            messages += 1;
            // serde_json writes a non-finite float as null.
            nulls += m.data.windows(4).filter(|w| w == b"null").count() as u64;
        })
        .unwrap();
    }
    let growth_kib = rss_max.saturating_sub(rss_first);
    // After the warm-up (the telemetry writer's buffers reach their working size with the
    // first chunks and the first walking bout), the steady state.
    let steady_from = samples
        .iter()
        .find(|(t, _)| *t >= 20.0)
        .map_or(rss_max, |(_, r)| *r);
    let steady_growth_kib = rss_max.saturating_sub(steady_from);
    let report = serde_json::json!({
        "seconds": seconds,
        "ticks": s["ticks"],
        "missed_ticks": s["missed_ticks"],
        "slots": s["slots"],
        "lateness_ns": s["lateness_ns"],
        "compute_ns": s["compute_ns"],
        "samples_rejected": s["samples_rejected"],
        "stale_ticks": s["stale_ticks"],
        "link_losses": s["link_losses"],
        "nonfinite_commands_replaced": s["nonfinite_commands_replaced"],
        "telemetry_records": s["telemetry_records"],
        "telemetry_dropped": s["telemetry_dropped"],
        "mcap_messages": messages,
        "mcap_nulls": nulls,
        "rss_kib_after_1s": rss_first,
        "rss_kib_max": rss_max,
        "rss_growth_kib": growth_kib,
        "rss_kib_at_20s": steady_from,
        "rss_growth_after_20s_kib": steady_growth_kib,
        "rss_samples_kib": samples,
    });
    let text = serde_json::to_string_pretty(&report).unwrap();
    std::fs::write(out.join("soak.json"), &text).unwrap();
    println!("soak result ({}):\n{text}", out.join("soak.json").display());
    assert_eq!(s["nonfinite_commands_replaced"], 0);
    assert_eq!(s["samples_rejected"], 0);
    assert_eq!(nulls, 0, "non-finite values in the telemetry");
    // Memory: bounded buffers filling up in the first seconds (the MCAP writer's compressed
    // chunk, about 1 MiB at most), then flat but for the MCAP chunk index (one small entry per
    // 4 MiB chunk, about 1.3 s of ticks).
    assert!(
        growth_kib <= 2048,
        "RSS grew by {growth_kib} KiB after the first second"
    );
    assert!(
        steady_growth_kib <= 256,
        "RSS grew by {steady_growth_kib} KiB after the warm-up"
    );
    // Every 1 kHz slot is a tick or a missed tick (reported, not judged: a busy machine misses).
    let (ticks, missed) = (
        s["ticks"].as_u64().unwrap(),
        s["missed_ticks"].as_u64().unwrap(),
    );
    assert_eq!(ticks + missed, s["slots"].as_u64().unwrap(), "{s}");
}
