//! `dmpwalk robot import` end to end on the hand-written second biped `robots/mini` (issue 18):
//! the import succeeds, the controller's FK of the imported chains agrees with MuJoCo's at a few
//! hundred random configurations, the committed `robots/mini/robot.toml` is what the import
//! writes today, the bad maps of `robots/mini/bad/` are refused with the importer's reason, and
//! mini walks 10 m in lockstep with the same controller.
//!
//! Runs the sim host's importer (`python -m sim_host.simulation.importer`) through the binary and
//! directly; about a second per MuJoCo run.

use std::path::{Path, PathBuf};
use std::process::Command;

use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::leg::Leg;
use dmpwalk_core::robot::RobotModel;
use dmpwalk_lab::import::{fk_error, run_importer};
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_tests::{dmpwalk_bin, python, repo_root, Scratch};

/// FK agreement required (m, and rotation-matrix entries).
const TOL: f64 = 1e-6;
/// FK samples per leg.
const SAMPLES: usize = 200;

fn mini(file: &str) -> PathBuf {
    repo_root().join("robots/mini").join(file)
}

fn import(map: &Path, out: &Path) -> std::process::Output {
    Command::new(dmpwalk_bin())
        .current_dir(repo_root())
        .args(["robot", "import", "--mjcf"])
        .arg(mini("mini.xml"))
        .arg("--map")
        .arg(map)
        .arg("--out")
        .arg(out)
        .output()
        .expect("dmpwalk runs")
}

#[test]
fn mini_imports_and_its_fk_matches_mujoco() {
    let scratch = Scratch::new("robot-import");
    let out = scratch.path().join("robot.toml");
    let run = import(&mini("map.toml"), &out);
    assert!(
        run.status.success(),
        "import failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let robot = RobotModel::load(&out).expect("the imported robot file loads");
    assert!(robot.chain.is_some(), "an imported robot has chains");
    let kin = LegKinematics::new(&robot);
    assert!(kin.is_general_chain());

    // MuJoCo's FK at seeded random configurations, against the controller's.
    let record = run_importer(
        &python(),
        &mini("mini.xml"),
        &mini("map.toml"),
        Some((SAMPLES, 11)),
    )
    .expect("the importer runs");
    assert_eq!(record.fk_samples.len(), 2 * SAMPLES);
    let worst = fk_error(&record, &robot).expect("an imported robot has chains");
    assert!(
        worst.0 <= TOL && worst.1 <= TOL,
        "controller FK vs MuJoCo: {worst:?}"
    );
    // Samples that exercise the joints: the feet are not all at the q = 0 pose.
    let spread = record
        .fk_samples
        .iter()
        .map(|s| s.reference[0].abs())
        .fold(0.0, f64::max);
    assert!(spread > 0.02, "FK samples barely move the feet: {spread} m");

    // IK on the imported chains reaches the FK samples' poses that are flat feet... and any
    // target near the stance: FK∘IK ≤ 1e-6 m.
    for side in Leg::BOTH {
        let hip = kin.hip(side);
        for dx in [-0.04, 0.0, 0.05] {
            let target = dmpwalk_core::ik::FootTarget::flat([
                hip[0] + dx,
                hip[1],
                hip[2] - 0.9 * (robot.straight_leg_hip_height()),
            ]);
            let sol = kin.ik(side, &target);
            assert!(sol.flags.is_empty(), "{side:?} {dx}: {:?}", sol.flags);
            let p = kin.fk(side, &sol.q).sole;
            let d = (0..3)
                .map(|i| (p[i] - target.position[i]).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(d <= TOL, "{side:?} {dx}: {d} m");
        }
    }

    // The committed robot file is today's import (same model, same hashes).
    let committed = RobotModel::load(mini("robot.toml")).expect("robots/mini/robot.toml loads");
    let mut fresh = robot.clone();
    fresh.source = committed.source.clone();
    assert_eq!(
        fresh.source.as_ref().map(|s| &s.sha256),
        robot.source.as_ref().map(|s| &s.sha256),
        "robots/mini/mini.xml changed: re-import (dmpwalk robot import --mjcf robots/mini/mini.xml \
         --map robots/mini/map.toml --out robots/mini/robot.toml)"
    );
    assert!(
        fresh == committed,
        "robots/mini/robot.toml is stale: re-import it (dmpwalk robot import --mjcf \
         robots/mini/mini.xml --map robots/mini/map.toml --out robots/mini/robot.toml)"
    );
}

#[test]
fn bad_maps_are_refused_with_the_importers_reason() {
    let scratch = Scratch::new("robot-import-bad");
    let mut seen = 0;
    for entry in std::fs::read_dir(mini("bad")).expect("robots/mini/bad exists") {
        let map = entry.unwrap().path();
        if map.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        seen += 1;
        let out = scratch.path().join("robot.toml");
        let run = import(&map, &out);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{}: {stderr}", map.display());
        assert!(
            stderr.starts_with("dmpwalk robot import: the importer refused")
                && (stderr.contains("legs.") || stderr.contains("hold."))
                && stderr.trim().lines().count() == 1,
            "{}: {stderr}",
            map.display()
        );
        assert!(!out.exists(), "{}: a robot file was written", map.display());
    }
    assert!(seen >= 5, "only {seen} bad maps in robots/mini/bad");
}

/// The imported mini walks: `configs/mini_walk.toml` (the gait defaults of `dmpwalk robot
/// defaults` for `robots/mini/robot.toml`, feedback off) in lockstep HIL with the sim host
/// simulating `robots/mini/mini.xml` itself, 70 s: at least 10 m forward, no fall, no safe stop,
/// still walking at the end.
#[test]
fn mini_walks_ten_metres_in_lockstep_without_a_fall() {
    let out = Scratch::new("mini-walk");
    let cfg = dmpwalk_tests::config("mini_walk.toml");
    let args = [
        "--config",
        cfg.to_str().unwrap(),
        "--duration",
        "70",
        "--out",
        out.path().to_str().unwrap(),
        "--telemetry",
        "csv",
    ];
    let o = dmpwalk_tests::hil(
        &args,
        &dmpwalk_tests::unique_prefix("mini-walk"),
        std::time::Duration::from_secs(300),
    );
    assert_eq!(o.code(), 0, "stdout:\n{}\nstderr:\n{}", o.stdout, o.stderr);
    let s = dmpwalk_tests::read_json(&out.path().join("summary.json"));
    assert_eq!(s["fell"], false, "{s}");
    assert_eq!(s["final_state"], "walk", "{s}");
    assert_eq!(s["safe_stops"], 0, "{s}");
    let forward = s["walk"]["distance"].as_f64().unwrap();
    assert!(forward >= 10.0, "walked {forward:.2} m: {s}");
    println!("mini walked {forward:.2} m forward in 70 s");
}
