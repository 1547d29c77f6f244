//! Bad input at start-up: config errors stop with exit code 2 and a message naming the file,
//! the field and the allowed range, before anything starts; a missing peer is waited for, then
//! given up on; a peer built against another schema is refused naming both type names.

use std::process::Command;
use std::time::Duration;

use dmpwalk_tests::{config, dmpwalk_bin, hil, repo_root, run_bounded, unique_prefix};

use iceoryx2::prelude::*;

fn write_variant(name: &str, edit: impl Fn(String) -> String) -> std::path::PathBuf {
    // Keep the variant beside the committed configs so its relative paths resolve.
    let text = std::fs::read_to_string(config("stand.toml")).unwrap();
    let path = repo_root()
        .join("configs")
        .join(format!(".test-{}-{name}.toml", std::process::id()));
    std::fs::write(&path, edit(text)).unwrap();
    path
}

struct Cleanup(std::path::PathBuf);
impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn check_config(path: &std::path::Path) -> dmpwalk_tests::Output {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("check-config").arg(path);
    run_bounded(cmd, Duration::from_secs(20))
}

#[test]
fn config_errors_name_file_field_and_range() {
    type Edit = Box<dyn Fn(String) -> String>;
    let cases: Vec<(&str, Edit, Vec<&str>)> = vec![
        (
            "unknown",
            Box::new(|t: String| t.replace("[stance]", "[stance]\nhip_heigth = 0.5")),
            vec!["hip_heigth"],
        ),
        (
            "type",
            Box::new(|t: String| t.replace("rate_hz = 1000.0", "rate_hz = \"fast\"")),
            vec!["rate_hz"],
        ),
        (
            "range",
            Box::new(|t: String| t.replace("hip_height = 0.58", "hip_height = 0.95")),
            vec!["stance.hip_height", "0.95", "0.1 to 0.7"],
        ),
        (
            "gain",
            Box::new(|t: String| t.replace("kp = [ 1000.0", "kp = [ -1000.0")),
            vec!["gains.kp[0]", "0 to 100000"],
        ),
    ];
    for (name, edit, needles) in cases {
        let path = write_variant(name, edit);
        let _c = Cleanup(path.clone());
        for o in [
            check_config(&path),
            hil(
                &["--config", path.to_str().unwrap(), "--duration", "1"],
                &unique_prefix("cfg"),
                Duration::from_secs(20),
            ),
        ] {
            assert_eq!(o.code(), 2, "{name}: {}", o.stderr);
            assert!(
                o.stderr
                    .contains(path.file_name().unwrap().to_str().unwrap()),
                "{name}: {}",
                o.stderr
            );
            for n in &needles {
                assert!(o.stderr.contains(n), "{name}: {n:?} not in {}", o.stderr);
            }
            // Nothing started: no sim host line.
            assert!(!o.stderr.contains("sim host started"), "{}", o.stderr);
        }
    }
    let o = check_config(std::path::Path::new("/nonexistent/dmpwalk.toml"));
    assert_eq!(o.code(), 2);
    assert!(
        o.stderr.contains("/nonexistent/dmpwalk.toml"),
        "{}",
        o.stderr
    );
    let o = check_config(&config("stand.toml"));
    assert_eq!(o.code(), 0, "{}", o.stderr);
}

#[test]
fn bad_sim_config_stops_hil_with_exit_code_2() {
    let sim_cfg = repo_root()
        .join("configs/sim")
        .join(format!(".test-{}-bad.toml", std::process::id()));
    let text = std::fs::read_to_string(config("sim/flat.toml")).unwrap();
    std::fs::write(&sim_cfg, format!("{text}\nbogus_field = 1\n")).unwrap();
    let _c1 = Cleanup(sim_cfg.clone());
    let ctl = write_variant("simcfg", |t| {
        t.replace(
            "config = \"sim/flat.toml\"",
            &format!(
                "config = \"sim/{}\"",
                sim_cfg.file_name().unwrap().to_str().unwrap()
            ),
        )
    });
    let _c2 = Cleanup(ctl.clone());
    let o = hil(
        &["--config", ctl.to_str().unwrap(), "--duration", "1"],
        &unique_prefix("simcfg"),
        Duration::from_secs(30),
    );
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("bogus_field"), "{}", o.stderr);
}

#[test]
fn missing_sim_host_is_waited_for_then_given_up() {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(["run", "--config"])
        .arg(config("stand.toml"))
        .args(["--connect-timeout", "1.5", "--service-prefix"])
        .arg(unique_prefix("nopeer"));
    let o = run_bounded(cmd, Duration::from_secs(30));
    assert_ne!(o.code(), 0);
    assert!(
        o.stderr.contains("waiting for sensor samples"),
        "{}",
        o.stderr
    );
    assert!(
        o.stderr.contains("no sensor sample within 1.5 s"),
        "{}",
        o.stderr
    );
    assert!(o.elapsed >= Duration::from_millis(1400), "{:?}", o.elapsed);
}

/// A sensor sample of an older, incompatible schema.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("dmpwalk.SensorSample.v0")]
#[repr(C)]
struct OldSensorSample {
    seq: u64,
    q: [f64; 12],
}

#[test]
fn schema_mismatch_is_refused_naming_both_types() {
    let prefix = unique_prefix("schema");
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap();
    let name = ServiceName::new(&format!("{prefix}/sensor")).unwrap();
    let _svc = node
        .service_builder(&name)
        .publish_subscribe::<OldSensorSample>()
        .open_or_create()
        .unwrap();
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(["run", "--config"])
        .arg(config("stand.toml"))
        .args(["--connect-timeout", "2", "--service-prefix"])
        .arg(&prefix);
    let o = run_bounded(cmd, Duration::from_secs(30));
    assert_ne!(o.code(), 0);
    assert!(o.stderr.contains("dmpwalk.SensorSample.v0"), "{}", o.stderr);
    assert!(
        o.stderr.contains(ipc_schema::SensorSample::TYPE_NAME),
        "{}",
        o.stderr
    );
}
