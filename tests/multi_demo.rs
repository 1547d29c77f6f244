//! Issue 14.3 across processes: a model learned by `dmpwalk learn` from three demonstrations
//! (format version 2) is loaded by the controller (`[gait] model = "file.toml"`) and walked in
//! lockstep HIL at a gait none of them shows; the controller's foot targets are that model's
//! generalised gait, not the single-demonstration one.

use std::process::Command;
use std::time::Duration;

use dmpwalk_core::dmp::ModelDocument;
use dmpwalk_core::gait::learned::ROLLOUT_DT;
use dmpwalk_core::gait::task::TaskRequest;
use dmpwalk_core::robot::RobotModel;
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_tests::{
    dmpwalk_bin, hil, python, read_json, repo_root, run_bounded, unique_prefix, Scratch, Telemetry,
};

const HIP: f64 = 0.56;

/// Step length of every demonstration and of the walk (m).
const STEP: f64 = 0.2;
/// Speeds of the demonstrations (m/s): the base gait (step period 0.7 s) and step periods of
/// 0.27 s and 1.813 s (the Fig. 3 choice, Chebyshev nodes of ln T over the grid's range).
const DEMO_SPEEDS: [f64; 3] = [0.2857, 0.7407, 0.1103];
/// The walk's speed: a grid point of Fig. 3 (step period 0.933 s) that no demonstration shows.
const WALK_SPEED: f64 = 0.2143;
/// After the start ramp (start at 2 s, three steps) the walk is on its limit cycle.
const STEADY_FROM: f64 = 12.0;

fn dmpwalk(dir: &std::path::Path, args: &[&str]) {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(args).current_dir(dir);
    let o = run_bounded(cmd, Duration::from_secs(120));
    assert_eq!(o.code(), 0, "dmpwalk {args:?}: {}", o.stderr);
}

/// The least RMSE (both feet, m) of one period of `target` starting within a period after
/// [`STEADY_FROM`] (1 ms steps: the controller's phase origin is its own) against the period
/// of `rollout`, which starts at phase 0.
fn aligned_rmse(
    target: &dmpwalk_core::gait::demo_csv::Demonstration,
    rollout: &dmpwalk_core::gait::demo_csv::Demonstration,
    period: f64,
) -> f64 {
    let shifts = (period / ROLLOUT_DT) as usize;
    (0..shifts)
        .map(|k| {
            let e = dmpwalk_lab::generalize::period_rmse(
                target,
                STEADY_FROM + k as f64 * ROLLOUT_DT,
                rollout,
                0.0,
                period,
                500,
            );
            0.5 * (e[0] + e[1])
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn the_controller_walks_a_three_demonstration_model() {
    let dir = Scratch::new("multiwalk");
    let d = dir.path();
    let robot = repo_root().join("configs/robot.toml");
    let robot_arg = robot.to_str().unwrap();
    let mut learn = vec!["learn".to_string()];
    for (k, v) in DEMO_SPEEDS.iter().enumerate() {
        let name = format!("demo{k}.csv");
        dmpwalk(
            d,
            &[
                "demo",
                "--robot",
                robot_arg,
                "--step-length",
                &STEP.to_string(),
                "--speed",
                &v.to_string(),
                "--out",
                &name,
            ],
        );
        learn.extend(["--demo".to_string(), name]);
    }
    learn.extend(["--robot", robot_arg, "--out", "multi.toml"].map(String::from));
    let learn: Vec<&str> = learn.iter().map(String::as_str).collect();
    dmpwalk(d, &learn);
    dmpwalk(
        d,
        &[
            "learn",
            "--demo",
            "demo0.csv",
            "--robot",
            robot_arg,
            "--out",
            "single.toml",
        ],
    );
    let multi = ModelDocument::load(d.join("multi.toml")).unwrap();
    assert!(matches!(multi, ModelDocument::Several(ref s) if s.demonstrations().len() == 3));

    // walk.toml with the model and the walk's speed; paths absolute (the config is elsewhere).
    let configs = repo_root().join("configs");
    let walk = std::fs::read_to_string(configs.join("walk.toml")).unwrap();
    let edits = [
        (
            "robot = \"robot.toml\"",
            format!("robot = \"{}\"", robot.display()),
        ),
        (
            "config = \"sim/flat.toml\"",
            format!("config = \"{}\"", configs.join("sim/flat.toml").display()),
        ),
        (
            "python = \"../.venv/bin/python\"",
            format!("python = \"{}\"", python().display()),
        ),
        ("[gait]\n", "[gait]\nmodel = \"multi.toml\"\n".to_string()),
        ("speed = 0.2857\n", format!("speed = {WALK_SPEED}\n")),
    ];
    let mut text = walk.clone();
    for (from, to) in &edits {
        assert_eq!(text.matches(from).count(), 1, "walk.toml: {from}");
        text = text.replacen(from, to, 1);
    }
    let config = d.join("multi_walk.toml");
    std::fs::write(&config, text).unwrap();
    let out = d.join("run");
    let o = hil(
        &[
            "--config",
            config.to_str().unwrap(),
            "--duration",
            "20",
            "--out",
            out.to_str().unwrap(),
            "--telemetry",
            "csv",
        ],
        &unique_prefix("multiwalk"),
        Duration::from_secs(300),
    );
    assert_eq!(o.code(), 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    let s = read_json(&out.join("summary.json"));
    let t = Telemetry::read(&out);
    assert_eq!(t.fell_at(HIP), None, "fell: {s}");

    // The controller's targets on the limit cycle against each model's kinematic rollout at
    // the walk's task variables.
    let target = dmpwalk_lab::generalize::read_feet_log(&out.join("feet_target.csv")).unwrap();
    let robot_model = RobotModel::load(&robot).unwrap();
    let req = TaskRequest {
        step_length: STEP,
        speed: WALK_SPEED,
        clearance: 0.04,
        hip_height: HIP,
        step_width: 0.18,
    };
    let period = 2.0 * STEP / WALK_SPEED;
    let error = |file: &str| {
        let doc = ModelDocument::load(d.join(file)).unwrap();
        let gait = dmpwalk_lab::tools::gait_of_document(doc, &robot_model).unwrap();
        let roll = gait.rollout(&req, 1, ROLLOUT_DT).unwrap();
        aligned_rmse(&target, &roll, period)
    };
    let (e_multi, e_single) = (error("multi.toml"), error("single.toml"));
    println!(
        "controller targets vs kinematic rollout at {STEP} m, {WALK_SPEED} m/s: three \
         demonstrations {:.3} mm, one {:.3} mm",
        1e3 * e_multi,
        1e3 * e_single
    );
    // The walker follows the multi-demonstration gait to the rollout's precision; the
    // single-demonstration gait differs by millimetres at this step period.
    assert!(e_multi < 1e-3, "{e_multi}");
    assert!(e_single > 4.0 * e_multi, "{e_single} vs {e_multi}");
}
