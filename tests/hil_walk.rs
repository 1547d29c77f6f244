//! Issue 5's cross-process tests: the robot walks in MuJoCo, open loop (DMP targets, leg IK,
//! joint PD; no balance feedback), as two processes over iceoryx2 in lockstep.

use std::time::Duration;

use dmpwalk_tests::{config, hil, read_json, unique_prefix, Scratch, Telemetry};

/// Mean forward speed between sensor times `from` and `to` (pelvis x).
fn mean_speed(t: &Telemetry, from: f64, to: f64) -> f64 {
    let time = t.col("t");
    let x = t.col("pelvis_x");
    let i = time.iter().position(|&s| s >= from).unwrap();
    let j = time.iter().rposition(|&s| s <= to).unwrap();
    (x[j] - x[i]) / (time[j] - time[i])
}

const HIP: f64 = 0.56;

fn run(
    cfg: &str,
    script: Option<&str>,
    seconds: f64,
    name: &str,
) -> (Scratch, serde_json::Value, Telemetry) {
    let out = Scratch::new(name);
    let prefix = unique_prefix(name);
    let cfg = config(cfg);
    let duration = seconds.to_string();
    let mut args = vec![
        "--config".to_string(),
        cfg.to_str().unwrap().to_string(),
        "--duration".to_string(),
        duration,
        "--out".to_string(),
        out.path().to_str().unwrap().to_string(),
    ];
    if let Some(text) = script {
        let path = out.path().join("script.toml");
        std::fs::write(&path, text).unwrap();
        args.push("--script".into());
        args.push(path.to_str().unwrap().to_string());
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let o = hil(&args, &prefix, Duration::from_secs(600));
    assert_eq!(o.code(), 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    let s = read_json(&out.path().join("summary.json"));
    let t = Telemetry::read(out.path());
    (out, s, t)
}

#[test]
fn walks_twenty_metres_at_the_base_gait() {
    // configs/walk.toml: stand up, start at 2 s, walk at the base gait (feedback off).
    let (_out, s, t) = run("walk.toml", None, 85.0, "walk20");
    assert_eq!(t.fell_at(HIP), None, "fell: {s}");
    let px = t.col("pelvis_x");
    let distance = px[px.len() - 1] - px[0];
    assert!(distance >= 20.0, "walked {distance:.2} m");
    // Mean forward speed after the start ramp within 10% of the commanded 0.2857 m/s.
    let v = mean_speed(&t, 10.0, 85.0);
    assert!(
        (v / 0.2857 - 1.0).abs() < 0.10,
        "mean speed {v:.4} m/s vs 0.2857"
    );
    println!("walked {distance:.2} m, mean speed {v:.4} m/s (commanded 0.2857)");
}

#[test]
fn feet_track_the_dmp_targets() {
    let (out, _s, t) = run("walk.toml", None, 20.0, "track");
    assert_eq!(t.fell_at(HIP), None);
    // Measured feet (FK of the measured joints) against the DMP targets while walking.
    let read = |name: &str| {
        dmpwalk_runtime::files::read_demo_file(
            out.path().join(name),
            &dmpwalk_core::gait::demo_csv::DemoRequirements::default(),
        )
        .unwrap()
    };
    let target = read("feet_target.csv");
    let measured = read("feet_measured.csv");
    let mut sum = 0.0;
    let mut n = 0;
    for (i, &time) in target.time().iter().enumerate() {
        if time < 10.0 {
            continue;
        }
        let (a, b) = (target.feet()[i], measured.feet()[i]);
        for (p, q) in [(a.left, b.left), (a.right, b.right)] {
            sum += (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
            n += 1;
        }
    }
    let rmse = (sum / n as f64).sqrt();
    // Stiff joint servos track the IK setpoints to a few millimetres at the feet; 1 cm leaves
    // room for the stance leg's deflection under load.
    assert!(rmse < 0.01, "feet tracking RMSE {rmse:.4} m");
    println!("feet tracking RMSE {:.2} mm", rmse * 1e3);
}

#[test]
fn speed_and_step_length_changes_and_a_restart() {
    let script = concat!(
        "[[script]]\nat = 2.0\naction = \"start\"\n",
        "[[script]]\nat = 15.0\naction = \"set\"\nspeed = 0.35\n",
        "[[script]]\nat = 25.0\naction = \"set\"\nstep_length = 0.24\n",
        "[[script]]\nat = 35.0\naction = \"stop\"\n",
        "[[script]]\nat = 42.0\naction = \"start\"\n",
    );
    let (_out, s, t) = run("walk.toml", Some(script), 60.0, "changes");
    assert_eq!(t.fell_at(HIP), None, "fell: {s}");
    let state = t.col("state");
    let time = t.col("t");
    let at = |when: f64| state[time.iter().position(|&x| x >= when).unwrap()] as u32;
    // Scripted: start 2 s, speed up 15 s, longer steps 25 s, stop 35 s, start 42 s.
    assert_eq!(at(12.0), ipc_schema::controller_state::WALK);
    assert_eq!(at(41.0), ipc_schema::controller_state::STAND);
    assert_eq!(at(55.0), ipc_schema::controller_state::WALK);
    // The speed follows the commands.
    let v1 = mean_speed(&t, 8.0, 15.0);
    let v2 = mean_speed(&t, 19.0, 25.0);
    assert!(
        v2 > v1 * 1.1,
        "speed change not followed: {v1:.3} -> {v2:.3}"
    );
    println!("speed {v1:.3} -> {v2:.3} m/s");
}
