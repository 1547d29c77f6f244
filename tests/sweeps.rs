//! Issue 17's runner and issue 15.3's `dmpwalk robustness`, end to end: worker processes each
//! running `dmpwalk trial` (sim host + controller over iceoryx2, lockstep), the streamed
//! results file, resume after SIGINT, error rows, refused input.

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
    let walk = config("walk.toml");
    serde_json::json!({
        "version": 1,
        "name": name,
        "controller": { "file": walk, "toml": std::fs::read_to_string(&walk).unwrap() },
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
