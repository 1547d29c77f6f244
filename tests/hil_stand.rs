//! Issue 2's cross-process tests: the sim host and the controller as two processes over
//! iceoryx2, in lockstep and in realtime, standing the biped up and holding it.

use std::time::Duration;

use dmpwalk_tests::{config, f, hil, read_json, unique_prefix, Scratch};

/// The stance hip height of configs/stand.toml.
const HIP_HEIGHT: f64 = 0.58;

#[test]
fn lockstep_stands_for_ten_simulated_seconds() {
    let out = Scratch::new("stand10");
    let prefix = unique_prefix("stand10");
    let cfg = config("stand.toml");
    let o = hil(
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--duration",
            "10",
            "--out",
            out.path().to_str().unwrap(),
        ],
        &prefix,
        Duration::from_secs(120),
    );
    assert_eq!(o.code(), 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    let s = read_json(&out.path().join("summary.json"));
    // Ten simulated seconds at 1 kHz: one tick per sample.
    assert!(f(&s, "sim_time") >= 9.999, "{s}");
    assert!(f(&s, "ticks") >= 10_000.0, "{s}");
    // Standing: pelvis within 2 cm of the configured hip height, tilt under 5 degrees.
    let h = f(&s, "pelvis.height_final");
    assert!((h - HIP_HEIGHT).abs() < 0.02, "pelvis height {h}: {s}");
    assert!(f(&s, "pelvis.tilt_final_deg") < 5.0, "{s}");
    assert!(f(&s, "pelvis.tilt_max_deg") < 5.0, "{s}");
    assert_eq!(s["final_state"], "stand", "{s}");
    // Every command finite: the controller's guard never had to step in, and the sim host
    // (which checks every command it receives) rejected none.
    assert_eq!(f(&s, "nonfinite_commands_replaced"), 0.0, "{s}");
    assert_eq!(f(&s, "samples_rejected"), 0.0, "{s}");
    assert!(
        o.stderr.contains("rejected commands 0"),
        "the sim host's exit summary should report zero rejected commands:\n{}",
        o.stderr
    );
    // Faster than real time.
    assert!(f(&s, "real_time_factor") > 1.0, "{s}");
    println!(
        "lockstep: real-time factor {:.1}, compute p50 {} ns",
        f(&s, "real_time_factor"),
        f(&s, "compute_ns.p50")
    );
}

#[test]
fn realtime_mode_stands_and_accounts_for_every_slot() {
    let out = Scratch::new("rt5");
    let prefix = unique_prefix("rt5");
    let cfg = config("stand.toml");
    let o = hil(
        &[
            "--config",
            cfg.to_str().unwrap(),
            "--duration",
            "5",
            "--realtime",
            "--out",
            out.path().to_str().unwrap(),
        ],
        &prefix,
        Duration::from_secs(60),
    );
    assert_eq!(o.code(), 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    let s = read_json(&out.path().join("summary.json"));
    let h = f(&s, "pelvis.height_final");
    assert!((h - HIP_HEIGHT).abs() < 0.02, "pelvis height {h}: {s}");
    assert!(f(&s, "pelvis.tilt_final_deg") < 5.0, "{s}");
    assert_eq!(f(&s, "nonfinite_commands_replaced"), 0.0, "{s}");
    // Every 1 ms slot between the first and the last deadline is a tick or a missed tick.
    let ticks = f(&s, "ticks");
    let missed = f(&s, "missed_ticks");
    let slots = f(&s, "slots");
    assert!(
        (ticks + missed - slots).abs() <= 1.0,
        "ticks {ticks} + missed {missed} vs slots {slots}"
    );
    let span = f(&s, "slots_span");
    assert!(
        (slots - 1.0 - span * 1000.0).abs() < 1.0,
        "slots {slots} over {span} s"
    );
    assert!(span >= 5.0, "{s}");
    // Lateness depends on the machine: printed, not asserted.
    println!(
        "realtime: ticks {ticks}, missed {missed}, lateness p50/p99/p99.9/max = {}/{}/{}/{} ns",
        f(&s, "lateness_ns.p50"),
        f(&s, "lateness_ns.p99"),
        f(&s, "lateness_ns.p999"),
        f(&s, "lateness_ns.max")
    );
}

#[test]
fn lockstep_is_deterministic_bit_for_bit() {
    let cfg = config("stand.toml");
    let mut digests = Vec::new();
    for run in 0..2 {
        let out = Scratch::new("det");
        let prefix = unique_prefix(&format!("det{run}"));
        let o = hil(
            &[
                "--config",
                cfg.to_str().unwrap(),
                "--duration",
                "3",
                "--out",
                out.path().to_str().unwrap(),
            ],
            &prefix,
            Duration::from_secs(60),
        );
        assert_eq!(o.code(), 0, "{}", o.stderr);
        let s = read_json(&out.path().join("summary.json"));
        digests.push((
            s["trajectory_digest"].as_str().unwrap().to_string(),
            s["pelvis"]["position_final"].to_string(),
            f(&s, "ticks"),
        ));
    }
    assert_eq!(
        digests[0], digests[1],
        "two lockstep runs of one config differ"
    );
}
