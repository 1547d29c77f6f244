//! Issue 7's cross-process tests: the sim host's impact flags on flat ground, and the walk over
//! ground the controller is not told about (a platform, a sweep of steps) with the
//! impact-triggered adaptation of the DMPs' offsets, as two processes over iceoryx2 in lockstep.

#[path = "service_support.rs"]
mod support;

use std::path::Path;
use std::time::Duration;

use dmpwalk_tests::{
    config, dmpwalk_bin, hil, read_json, run_bounded, unique_prefix, Scratch, Telemetry,
};
use ipc_schema::controller_state;
use support::{sensor_recorder, Variant};

const HIP: f64 = 0.56;

/// `configs/walk.toml` with another sim config and the adaptation on or off.
fn walk_variant(name: &str, sim: &str, adaptation: bool) -> Variant {
    Variant::new("walk.toml", name, |text| {
        let mut out = String::new();
        for line in text.lines() {
            let l = if line.starts_with("config = \"sim/") {
                format!("config = \"sim/{sim}\"")
            } else if line.starts_with("enabled = ") {
                format!("enabled = {adaptation}")
            } else {
                line.to_string()
            };
            out.push_str(&l);
            out.push('\n');
        }
        out
    })
}

fn run_hil(cfg: &Path, seconds: f64, out: &Scratch, prefix: &str) -> Telemetry {
    let duration = seconds.to_string();
    let args = [
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        &duration,
        "--out",
        out.path().to_str().unwrap(),
    ];
    let o = hil(&args, prefix, Duration::from_secs(300));
    assert_eq!(o.code(), 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    Telemetry::read(out.path())
}

#[test]
fn one_impact_flag_per_touchdown_on_flat_ground_and_none_in_swing() {
    // The sensor samples as the controller gets them, recorded from the wire by this test,
    // against the controller's phase (telemetry, by sample seq): each foot's touchdown counter
    // rises once per planned touchdown and never while the foot is in mid-swing.
    let prefix = unique_prefix("impacts");
    let out = Scratch::new("impacts");
    let cfg = walk_variant("impacts", "flat.toml", false);
    let samples = sensor_recorder(&prefix);
    let t = run_hil(cfg.path(), 24.0, &out, &prefix);
    let recorded = samples.snapshot();
    drop(samples);
    assert_eq!(t.fell_at(HIP), None);
    let seqs = t.col("seq");
    let phase = t.col("phase");
    let state = t.col("state");
    // The telemetry row of a sample seq (one row per tick, sorted by seq).
    let row = |seq: u64| {
        let i = seqs.partition_point(|&x| x < seq as f64);
        (i < seqs.len() && seqs[i] == seq as f64).then_some(i)
    };
    // The steady walk: from 2.5 s after the start ramp (in the first steps after it the lateral
    // sway is still settling and a landed foot can roll off its sole for tens of milliseconds
    // and land again, a real second touchdown, which the sensor rightly reports).
    let time = t.col("t");
    let walk_from = (0..state.len())
        .find(|&i| state[i] as u32 == controller_state::WALK)
        .map(|i| time[i] + 2.5)
        .expect("never walking");
    let walking = |i: usize| state[i] as u32 == controller_state::WALK && time[i] >= walk_from;
    // The swing of the left foot is φ ∈ [0, π) (no double support in walk.toml), the right's
    // φ + π ∈ [0, π).
    let foot_phase = |leg: usize, i: usize| {
        (phase[i] + leg as f64 * core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
    };
    // Mid-swing: from a fifth of the swing to three quarters (on level ground the feet touch
    // down up to 0.5 rad, 16 % of the swing, before the planned touchdown: the support leg's
    // deflection under load).
    let mid_swing =
        |p: f64| (0.2 * core::f64::consts::PI..0.75 * core::f64::consts::PI).contains(&p);
    // The debounced contact flag (every tick, from telemetry) is never up in mid-swing.
    for (leg, name) in [(0, "contact_left"), (1, "contact_right")] {
        let contact = t.col(name);
        for i in 0..contact.len() {
            if walking(i) {
                let p = foot_phase(leg, i);
                assert!(
                    !(mid_swing(p) && contact[i] == 1.0),
                    "foot {leg} in contact in mid-swing (phase {p:.2}) at t = {}",
                    time[i]
                );
            }
        }
    }
    // The recorder may miss samples (a subscriber with safe overflow on a busy machine); the
    // counters and stamps carry every touchdown over the next second or so anyway.
    assert!(
        recorded.len() > 2_000,
        "recorded only {} samples",
        recorded.len()
    );
    let mut total = 0;
    for leg in 0..2 {
        // Distinct touchdowns: (counter, stamp) as the samples carried them.
        let mut events: Vec<(u32, u64)> = Vec::new();
        for (_, s) in &recorded {
            let e = (s.touchdown_count[leg], s.touchdown_seq[leg]);
            // Count 0 (stamp "never") is the time before the first touchdown.
            if e.0 > 0 && events.last() != Some(&e) {
                events.push(e);
            }
        }
        // While walking (not in the start ramp, where a barely lifted foot may touch down twice
        // in a step) the counter rises by one per touchdown: every value seen, none skipped.
        let walk: Vec<(u32, u64)> = events
            .iter()
            .copied()
            .filter(|&(_, seq)| row(seq).is_some_and(walking))
            .collect();
        for w in walk.windows(2) {
            assert_eq!(w[1].0, w[0].0 + 1, "foot {leg}: counter {:?}", w);
            assert!(w[1].1 > w[0].1);
        }
        // Each touchdown while walking comes at the end of a swing, one per step of this foot.
        let walk_events: Vec<u64> = walk.iter().map(|e| e.1).collect();
        for &seq in &walk_events {
            let p = foot_phase(leg, row(seq).unwrap());
            assert!(
                !mid_swing(p),
                "foot {leg}: touchdown at seq {seq} in mid-swing (phase {p:.2})"
            );
        }
        for w in walk_events.windows(2) {
            // One cycle (1.4 s) apart, not two flags for one landing.
            let gap = (w[1] - w[0]) as f64 * 1e-3;
            assert!(
                (1.2..1.6).contains(&gap),
                "foot {leg}: touchdowns {gap} s apart"
            );
        }
        total += walk_events.len();
    }
    assert!(total >= 20, "only {total} touchdowns while walking");
    println!("{total} touchdowns while walking, one flag each, none in swing");
}

/// The Z offsets g of both feet at the tick nearest `time`.
fn offsets_at(t: &Telemetry, time: f64) -> [f64; 2] {
    let ts = t.col("t");
    let i = ts.iter().position(|&x| x >= time).unwrap();
    [t.col("dmp_g_left_z")[i], t.col("dmp_g_right_z")[i]]
}

#[test]
fn walks_onto_a_three_centimetre_platform_and_off_again_with_adaptation() {
    // configs/sim/platform_3cm.toml: up 3 cm at x = 1.5 m, down again at 2.5 m.
    let prefix = unique_prefix("platform");
    let out = Scratch::new("platform");
    let cfg = walk_variant("platform", "platform_3cm.toml", true);
    let t = run_hil(cfg.path(), 22.0, &out, &prefix);
    let s = read_json(&out.path().join("summary.json"));
    assert_eq!(t.fell_at(HIP), None, "fell: {s}");
    let time = t.col("t");
    let px = t.col("pelvis_x");
    let state = t.col("state");
    let last = time.len() - 1;
    assert!(px[last] > 3.5, "pelvis only got to x = {:.2} m", px[last]);
    assert_eq!(
        state[last] as u32,
        controller_state::WALK,
        "no longer walking"
    );
    // The adaptation saw both edges: feet raised onto the platform, lowered off it.
    // (An adjustment's effect on the planned stance level g − r of the foot's Z DMP.)
    let foot = t.col("adjust_foot");
    let (g_old, g_new) = (t.col("adjust_g_old"), t.col("adjust_g_new"));
    let (r_old, r_new) = (t.col("adjust_r_old"), t.col("adjust_r_new"));
    let (mut up, mut down) = ([0; 2], [0; 2]);
    for i in 0..foot.len() {
        if foot[i] >= 0.0 {
            let f = foot[i] as usize;
            let change = (g_new[i] - r_new[i]) - (g_old[i] - r_old[i]);
            if change > 1e-6 {
                up[f] += 1;
            } else if change < -1e-6 {
                down[f] += 1;
            }
        }
    }
    assert!(up[0] >= 1 && up[1] >= 1, "raised: {up:?}");
    assert!(down[0] >= 1 && down[1] >= 1, "lowered: {down:?}");
    // On the platform both feet's ground estimates are about 3 cm above where they were before
    // it; beyond it they agree again. (Only their difference moves the feet: the body follows
    // the support, so a level both estimates share changes nothing.)
    let when = |x: f64| time[px.iter().position(|&p| p >= x).unwrap()];
    let i_on = time.iter().position(|&x| x >= when(2.1)).unwrap();
    for g in [t.col("ground_left")[i_on], t.col("ground_right")[i_on]] {
        assert!((g - 0.03).abs() < 0.01, "on the platform: ground {g:.4} m");
    }
    let (gl, gr) = (t.col("ground_left")[last], t.col("ground_right")[last]);
    assert!(
        (gl - gr).abs() < 5e-3,
        "after the platform: ground {gl:.4}, {gr:.4} m"
    );
    // The parameters return to nominal: the Z offsets after the platform as before it.
    let before = offsets_at(&t, when(1.0));
    let after = offsets_at(&t, time[last]);
    for k in 0..2 {
        assert!(
            (after[k] - before[k]).abs() < 3e-3,
            "offsets {before:?} before, {after:?} after"
        );
    }
    // ω is never touched.
    let omega = t.col("omega");
    let walk: Vec<f64> = (0..omega.len())
        .filter(|&i| state[i] as u32 == controller_state::WALK)
        .map(|i| omega[i])
        .collect();
    let span = walk.iter().cloned().fold(f64::MIN, f64::max)
        - walk.iter().cloned().fold(f64::MAX, f64::min);
    assert!(span < 1e-9, "omega varied by {span}");
    println!(
        "platform crossed: pelvis at {:.2} m, raised {up:?}, lowered {down:?}",
        px[last]
    );
}

fn uneven(config_text: &str, name: &str) -> (Scratch, std::process::ExitStatus, String) {
    let out = Scratch::new(name);
    // Beside the committed configs, so `controller = "walk.toml"` resolves.
    let cfg = config(&format!(".test-uneven-{}-{name}.toml", std::process::id()));
    std::fs::write(&cfg, config_text).unwrap();
    let mut cmd = std::process::Command::new(dmpwalk_bin());
    cmd.arg("uneven")
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(out.path())
        .arg("--service-prefix")
        .arg(unique_prefix(name))
        .current_dir(dmpwalk_tests::repo_root());
    let o = run_bounded(cmd, Duration::from_secs(600));
    let _ = std::fs::remove_file(&cfg);
    (out, o.status, format!("{}\n{}", o.stdout, o.stderr))
}

const DOCUMENTED: &str = "terrain,height_m,adaptation,outcome,crossed,fell,fell_at_x_m,\
peak_tilt_deg,max_foot_force_n,max_foot_force_bw,distance_m,adjust_up,adjust_down,omega_span,\
ground_left_m,ground_right_m";

fn rows(dir: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let text = std::fs::read_to_string(dir.join("uneven.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_string)
        .collect();
    lines
        .map(|l| {
            header
                .iter()
                .cloned()
                .zip(l.split(',').map(str::to_string))
                .collect()
        })
        .collect()
}

#[test]
fn sweep_from_minus_two_to_plus_four_cm_crosses_every_height_with_adaptation() {
    let text = "controller = \"walk.toml\"\n\
                heights = [-0.02, -0.01, 0.01, 0.02, 0.03, 0.04]\n\
                adaptation = [\"on\"]\n\
                clearance = 0.06\nstep_x = 1.5\ndrop_x = 1.46\nwalk_past = 1.0\nduration = 18.0\n";
    let (out, status, log) = uneven(text, "sweep");
    assert!(status.success(), "{log}");
    let rows = rows(out.path());
    assert_eq!(rows.len(), 6, "{log}");
    for r in &rows {
        assert_eq!(r["adaptation"], "on");
        assert_eq!(
            r["outcome"], "crossed",
            "height {} m: {r:?}\n{log}",
            r["height_m"]
        );
        assert_eq!(r["omega_span"].parse::<f64>().unwrap(), 0.0, "{r:?}");
        let h: f64 = r["height_m"].parse().unwrap();
        // The adaptation noticed the edge: a rise raises a foot's offset, a drop lowers one.
        let key = if h > 0.0 { "adjust_up" } else { "adjust_down" };
        assert!(r[key].parse::<u32>().unwrap() >= 1, "{r:?}");
    }
    println!(
        "{}",
        std::fs::read_to_string(out.path().join("summary.md")).unwrap()
    );
}

#[test]
fn uneven_writes_the_documented_csv_summary_and_figure() {
    let text = "controller = \"walk.toml\"\n\
                heights = [0.02]\n\
                adaptation = [\"off\", \"on\"]\n\
                clearance = 0.06\nstep_x = 1.5\ndrop_x = 1.46\nwalk_past = 0.5\nduration = 12.0\n\
                [figure]\nstep_height = 0.02\nsnapshot_x = [-0.2, 0.2]\nwidth = 160\nheight = 120\n\
                [[figure.poses]]\nlabel = \"base\"\nstep_length = 0.2\nspeed = 0.2857\n\
                clearance = 0.04\nhip_height = 0.56\n";
    let (out, status, log) = uneven(text, "outputs");
    assert!(status.success(), "{log}");
    let csv = std::fs::read_to_string(out.path().join("uneven.csv")).unwrap();
    assert_eq!(csv.lines().next(), Some(DOCUMENTED));
    let rows = rows(out.path());
    assert_eq!(rows.len(), 2);
    assert_eq!(
        rows.iter()
            .map(|r| r["adaptation"].as_str())
            .collect::<Vec<_>>(),
        ["off", "on"]
    );
    for r in &rows {
        assert_eq!(r.len(), DOCUMENTED.split(',').count());
        assert!(["crossed", "fell", "stopped", "short"].contains(&r["outcome"].as_str()));
        assert!(
            r["max_foot_force_bw"].parse::<f64>().unwrap() > 0.5,
            "{r:?}"
        );
    }
    let summary = std::fs::read_to_string(out.path().join("summary.md")).unwrap();
    assert!(summary.contains("adaptation off") && summary.contains("adaptation on"));
    // The strip: a PNG of one row of poses and one row per run, two snapshots wide.
    let png = std::fs::read(out.path().join("fig4.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
    let w = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!((w, h), (2 * 160, 3 * 120));
    // The renderer was handed the strip as a typed spec: poses first, then off and on.
    let spec: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("fig4.spec.json")).unwrap())
            .unwrap();
    assert_eq!(spec["kind"], "strip");
    let labels: Vec<&str> = spec["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, ["poses", "on", "off"]);
    assert_eq!(spec["rows"][0]["snapshots"][0]["caption"], "base");
}
