//! Issue 16, local security: who may talk to a running controller. The user it runs as (and
//! root) may; any other local user may not. The test runs the controller and the sim host as
//! root under umask 000 (the most permissive a service could be started with), then, as user
//! `nobody` (dropped to with `setpriv`), tries every way in: the operator commands (the gait
//! request-response service and the status service), a second controller (publisher of the
//! command service, subscriber of the sensor service) and a second sim host (publisher of the
//! sensor service), and reading or writing the services' shared-memory segments directly.
//! Every attempt must fail, and the controller must run on unharmed.
//!
//! It needs root to run anything as another user: not root, it fails (CI runs as root).

#[path = "service_support.rs"]
mod support;

use std::os::unix::fs::PermissionsExt;
use std::process::Command;
use std::time::Duration;

use dmpwalk_tests::{
    config, dmpwalk_bin, iceoryx_shm_files, python, repo_root, run_bounded, shm_file_pids,
    unique_prefix, Output,
};
use ipc_schema::controller_state;
use support::{Proc, StatusReader};

const START: Duration = Duration::from_secs(40);
/// The other user: `nobody` exists on every Debian system and owns nothing.
const OTHER_UID: &str = "65534";
const OTHER_GID: &str = "65534";
/// An attempt that is refused ends well before its bounded run would kill it (30 s): Python's
/// start-up alone takes seconds on a loaded machine.
const REFUSED_WITHIN: Duration = Duration::from_secs(25);
/// Permission bits for group and others: none may be set on the services' files.
const GROUP_OTHER: u32 = 0o077;

/// `program args...` as the other user, bounded in time.
fn as_other_user(program: &std::path::Path, args: &[&str]) -> Output {
    as_other_user_with(program, args, &[])
}

/// As [`as_other_user`] with extra environment.
fn as_other_user_with(program: &std::path::Path, args: &[&str], env: &[(&str, String)]) -> Output {
    let mut cmd = Command::new("setpriv");
    cmd.args([
        "--reuid",
        OTHER_UID,
        "--regid",
        OTHER_GID,
        "--clear-groups",
        "--",
    ])
    .arg(program)
    .args(args)
    .current_dir(repo_root())
    // Its own HOME: nobody's /nonexistent would make iceoryx2 look for a user config there.
    .env("HOME", "/tmp");
    for (k, v) in env {
        cmd.env(k, v);
    }
    run_bounded(cmd, Duration::from_secs(30))
}

/// Started as root under umask 000: whatever the services' files get, they get despite it.
fn spawn_umask_000(name: &'static str, program: &std::path::Path, args: &[&str]) -> Proc {
    let mut cmd = Command::new("sh");
    cmd.args(["-c", "umask 000 && exec \"$0\" \"$@\""])
        .arg(program)
        .args(args)
        .env_remove("NOTIFY_SOCKET");
    Proc::spawn(name, cmd)
}

#[test]
fn another_user_can_neither_open_nor_publish_into_the_services_and_the_controller_runs_on() {
    // SAFETY: geteuid has no preconditions.
    let euid = unsafe { libc::geteuid() };
    assert_eq!(
        euid, 0,
        "this test runs a client as another user (`setpriv` to uid {OTHER_UID}), which needs \
         root: run it as root (CI does), e.g. `sudo make test-hil`"
    );
    let prefix = unique_prefix("security");
    let started = std::time::SystemTime::now();
    let cfg = config("stand.toml");
    let mut ctl = spawn_umask_000(
        "controller",
        &dmpwalk_bin(),
        &[
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--service-prefix",
            &prefix,
            // As the unit runs it.
            "--realtime",
        ],
    );
    let sim_cfg = config("sim/flat.toml");
    let _sim = spawn_umask_000(
        "sim host",
        &python(),
        &[
            "-m",
            "sim_host",
            "--config",
            sim_cfg.to_str().unwrap(),
            "--service-prefix",
            &prefix,
            "--realtime",
        ],
    );
    ctl.wait_for("ready: the robot stands", START);
    let mut status = StatusReader::new(&prefix);
    let before = status.wait("standing", Duration::from_secs(10), |s| {
        s.state == controller_state::STAND && s.sim_link == 1
    });

    // The services' segments: owner-only, despite umask 000.
    let pids = [ctl.pid() as u32, _sim.pid() as u32];
    let ours: Vec<String> = iceoryx_shm_files()
        .into_iter()
        .filter(|f| shm_file_pids(f).iter().any(|p| pids.contains(p)))
        .collect();
    assert!(
        ours.len() >= 4,
        "too few segments of the controller and the sim host: {ours:?}"
    );
    for f in &ours {
        let mode = std::fs::metadata(format!("/dev/shm/{f}"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & GROUP_OTHER, 0, "/dev/shm/{f}: mode {mode:o}");
    }
    // iceoryx2's own directory: no way in for others, and the files of our processes' nodes
    // (named by the node's id, which holds the pid) and the services' static configs written
    // since the test started are owner-only as well.
    let root = std::path::Path::new("/tmp/iceoryx2");
    for dir in [
        root.to_path_buf(),
        root.join("services"),
        root.join("nodes"),
    ] {
        let mode = std::fs::metadata(&dir).unwrap().permissions().mode();
        assert_eq!(mode & 0o007, 0, "{}: mode {mode:o}", dir.display());
    }
    let node_pid = |name: &str| {
        name.trim_start_matches("iox2_")
            .split('.')
            .next()
            .and_then(|id| id.parse::<u128>().ok())
            .map(|v| (v >> 64) as u32)
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(root.join("nodes")).unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        if !node_pid(&name).is_some_and(|p| pids.contains(&p)) {
            continue;
        }
        if entry.path().is_dir() {
            files.extend(
                std::fs::read_dir(entry.path())
                    .unwrap()
                    .flatten()
                    .map(|e| e.path()),
            );
        } else {
            files.push(entry.path());
        }
    }
    let nodes = files.len();
    assert!(
        nodes >= 2,
        "no node files of the controller and the sim host"
    );
    for entry in std::fs::read_dir(root.join("services")).unwrap().flatten() {
        let modified = entry.metadata().and_then(|m| m.modified()).ok();
        if modified.is_some_and(|m| m >= started) {
            files.push(entry.path());
        }
    }
    for f in &files {
        let mode = std::fs::metadata(f).unwrap().permissions().mode();
        assert_eq!(mode & GROUP_OTHER, 0, "{}: mode {mode:o}", f.display());
    }
    println!(
        "{} segments, {nodes} node files and {} service files of the controller and the sim \
         host (umask 000): all owner-only; /tmp/iceoryx2 closed to others",
        ours.len(),
        files.len() - nodes
    );

    // The other user tries every way in. The venv's interpreter may be a link into root's home
    // (pyenv), which the other user cannot run: the system's Python 3.11 with the venv's
    // packages and the sim host's source on the path runs the same sim host.
    let bin = dmpwalk_bin();
    let other_python = ["/usr/bin/python3", "/usr/local/bin/python3"]
        .iter()
        .map(std::path::PathBuf::from)
        .find(|p| p.exists())
        .unwrap_or_else(python);
    let site = std::fs::read_dir(repo_root().join(".venv/lib"))
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path().join("site-packages"))
        .find(|p| p.exists())
        .expect(".venv/lib/python3.*/site-packages");
    let python_path = format!(
        "{}:{}",
        site.display(),
        repo_root().join("sim_host/src").display()
    );
    let attempts: Vec<(&str, Output)> = vec![
        (
            "dmpwalk status (status service)",
            as_other_user(&bin, &["status", "--service-prefix", &prefix]),
        ),
        (
            "dmpwalk start (gait service)",
            as_other_user(&bin, &["start", "--service-prefix", &prefix]),
        ),
        (
            "dmpwalk set --speed 0.4 (gait service)",
            as_other_user(
                &bin,
                &["set", "--speed", "0.4", "--service-prefix", &prefix],
            ),
        ),
        (
            "dmpwalk run (publishes commands, reads samples)",
            as_other_user(
                &bin,
                &[
                    "run",
                    "--config",
                    cfg.to_str().unwrap(),
                    "--service-prefix",
                    &prefix,
                    "--connect-timeout",
                    "3",
                ],
            ),
        ),
        (
            "python -m sim_host (publishes samples, reads commands)",
            as_other_user_with(
                &other_python,
                &[
                    "-m",
                    "sim_host",
                    "--config",
                    sim_cfg.to_str().unwrap(),
                    "--service-prefix",
                    &prefix,
                ],
                &[("PYTHONPATH", python_path)],
            ),
        ),
    ];
    for (what, o) in &attempts {
        let last = o.stderr.lines().last().unwrap_or("");
        println!("as uid {OTHER_UID}: {what}: exit {}: {last}", o.code());
        assert_ne!(o.code(), 0, "{what} succeeded:\n{}\n{}", o.stdout, o.stderr);
        // Refused, not left waiting for a peer (the bounded run kills at 30 s).
        assert!(o.elapsed < REFUSED_WITHIN, "{what} took {:?}", o.elapsed);
        assert!(!o.stdout.contains("accepted"), "{what}: {}", o.stdout);
        // Refused by iceoryx2 (not, say, unable to start at all).
        assert!(
            o.stderr.contains("cannot create the iceoryx2 node"),
            "{what}: refused for another reason:\n{}",
            o.stderr
        );
    }
    // Directly at the segments: neither read nor written.
    for f in &ours {
        let path = format!("/dev/shm/{f}");
        let read = as_other_user(
            std::path::Path::new("/bin/sh"),
            &["-c", "exec head -c 1 \"$0\" >/dev/null", &path],
        );
        assert_ne!(read.code(), 0, "{path} readable by uid {OTHER_UID}");
        let write = as_other_user(
            std::path::Path::new("/bin/sh"),
            &["-c", "printf x >> \"$0\"", &path],
        );
        assert_ne!(write.code(), 0, "{path} writable by uid {OTHER_UID}");
    }
    println!(
        "as uid {OTHER_UID}: none of the {} segments could be read or written",
        ours.len()
    );

    // The controller ran on, unharmed: standing on fresh samples, nothing rejected, its targets
    // unchanged. (A loaded machine may stall a process past the ride-through bound: a safe stop
    // and a stand-up, counted, which are not the other user's doing.)
    let after = status.wait(
        "the loop running on, standing",
        Duration::from_secs(20),
        |s| s.ticks > before.ticks + 1000 && s.state == controller_state::STAND && s.sim_link == 1,
    );
    assert_eq!(after.rejected_samples, before.rejected_samples, "{after:?}");
    assert_eq!(after.target, before.target, "{after:?}");
    assert!(
        (after.pelvis_height - before.pelvis_height).abs() < 0.01,
        "{after:?}"
    );
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
}
