//! Issue 15.2's cross-process tests: balance feedback as coupling terms on the DMPs, in lockstep
//! HIL runs (`dmpwalk trial`: the sim host and the controller as two processes over iceoryx2).
//!
//! - With every feedback term off the walk is the paper's open-loop one, bit for bit: the
//!   trajectory digest of `configs/walk.toml` (TEAM.md), and `configs/walk_feedback.toml` with
//!   its four switches off gives the same digest.
//! - Cases where the feedback helps: draws of the robustness protocol's own sampler
//!   (`dmpwalk_lab::robustness::specs` on `configs/robustness.toml`), each walked by the
//!   protocol's two controllers (open loop and `walk_feedback.toml`) with the protocol's success
//!   criterion (the very trials of the protocol). The draws are, per category, the first two
//!   (lowest index) of the evaluation run quoted in README ("Robustness") that fall open loop
//!   and are crossed with feedback, not placed by hand; each test checks both halves.
//!   Categories where the feedback does not help have no such test: friction and payload (every
//!   draw that the feedback walked was walked open loop too); README ("Robustness") has the
//!   rates.
//! - The gains: `walk_feedback.toml`'s `[feedback]` is the candidate the documented procedure
//!   chose (docs/feedback_gains.md), and the training protocol it used has the evaluation
//!   protocol's distributions with another seed.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use dmpwalk_lab::robustness::{self, RobustnessConfig};
use dmpwalk_lab::trial::{TrialRecord, TrialSpec};
use dmpwalk_tests::{config, dmpwalk_bin, repo_root, run_bounded, unique_prefix, Scratch};

/// The open-loop walk's digest over 20 s (TEAM.md, measured on `main` at e19569c).
const WALK_DIGEST_20S: &str = "6181fad5a9af69b1";

/// Ample for one lockstep trial on a loaded 2-core machine.
const TRIAL_TIMEOUT: Duration = Duration::from_secs(600);

/// Runs one spec through `dmpwalk trial` and reads its record.
fn trial(spec: &TrialSpec, name: &str) -> TrialRecord {
    let out = Scratch::new(name);
    let file = out.path().join("spec.json");
    std::fs::write(&file, serde_json::to_string(spec).unwrap()).unwrap();
    let dir = out.path().join("trial");
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.arg("trial")
        .arg("--spec")
        .arg(&file)
        .arg("--out")
        .arg(&dir)
        .arg("--service-prefix")
        .arg(unique_prefix(name))
        .current_dir(repo_root());
    let o = run_bounded(cmd, TRIAL_TIMEOUT);
    assert_eq!(
        o.code(),
        0,
        "{name}: stdout:\n{}\nstderr:\n{}",
        o.stdout,
        o.stderr
    );
    let text = std::fs::read_to_string(dir.join("record.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The protocol's (off, on) specs of draw `index` of `category`, exactly as `make robustness`
/// runs them (lockstep: the same trials, bit for bit).
fn draw(category: &str, index: u32) -> (TrialSpec, TrialSpec) {
    let cfg = RobustnessConfig::load(&config("robustness.toml"), Some(i64::from(index) + 1), None)
        .unwrap();
    let specs = robustness::specs(&cfg).unwrap();
    let pick = |setting: &str| {
        let name = format!("{category}-{index:05}-{setting}");
        specs.iter().find(|s| s.name == name).unwrap().clone()
    };
    (pick("off"), pick("on"))
}

/// The draw falls (or does not get past its line) open loop and is crossed with feedback.
fn falls_open_loop_and_crossed_with_feedback(category: &str, index: u32) {
    let (off, on) = draw(category, index);
    let what = format!("{category} draw {index} {:?}", on.params);
    let r = trial(&off, &format!("fb-{category}-{index}-off"));
    assert_eq!(
        r.core.crossed,
        Some(false),
        "{what}: open loop crossed: {:?}",
        r.core
    );
    let r = trial(&on, &format!("fb-{category}-{index}-on"));
    assert_eq!(
        r.core.crossed,
        Some(true),
        "{what}: with feedback: {:?}",
        r.core
    );
}

// Level changes: the protocol's draws 1 (+2.0 cm, edge at 1.41 m) and 3 (+1.0 cm at 1.49 m).
#[test]
fn level_change_draw_1() {
    falls_open_loop_and_crossed_with_feedback("level", 1);
}

#[test]
fn level_change_draw_3() {
    falls_open_loop_and_crossed_with_feedback("level", 3);
}

// Stairs: the protocol's draws 0 (first edge at 1.32 m) and 2 (at 1.66 m).
#[test]
fn stairs_draw_0() {
    falls_open_loop_and_crossed_with_feedback("stairs", 0);
}

#[test]
fn stairs_draw_2() {
    falls_open_loop_and_crossed_with_feedback("stairs", 2);
}

// Ramps: the protocol's draws 2 (+4.7° from 1.45 m) and 5 (+4.7° from 1.42 m).
#[test]
fn ramp_draw_2() {
    falls_open_loop_and_crossed_with_feedback("ramp", 2);
}

#[test]
fn ramp_draw_5() {
    falls_open_loop_and_crossed_with_feedback("ramp", 5);
}

// Pushes: the protocol's draws 11 (11.9 N·s towards −54°) and 17 (13.1 N·s towards 107°).
#[test]
fn push_draw_11() {
    falls_open_loop_and_crossed_with_feedback("push", 11);
}

#[test]
fn push_draw_17() {
    falls_open_loop_and_crossed_with_feedback("push", 17);
}

// Rough ground: the protocol's draws 0 (amplitude 3.6 mm) and 2 (9.0 mm) of seed 1.
#[test]
fn rough_ground_draw_0() {
    falls_open_loop_and_crossed_with_feedback("rough", 0);
}

#[test]
fn rough_ground_draw_2() {
    falls_open_loop_and_crossed_with_feedback("rough", 2);
}

#[test]
fn open_loop_digest_is_unchanged_and_the_switches_restore_it() {
    // The open-loop walk and walk_feedback.toml with its four switches off, 20 s on flat
    // ground, through the trial runner (the same run as `hil`).
    let flat = std::fs::read_to_string(config("sim/flat.toml")).unwrap();
    let spec = |file: &Path, toml: String| {
        let v = serde_json::json!({
            "version": dmpwalk_lab::trial::SPEC_VERSION,
            "name": "digest",
            "controller": { "file": file, "toml": toml },
            "sim": { "toml": flat },
            "duration": 20.0,
            "seed": 0,
            "telemetry": "none",
            "analysis": { "kind": "walk", "cross_x": null },
        });
        serde_json::from_value::<TrialSpec>(v).unwrap()
    };
    let walk = config("walk.toml");
    let r = trial(
        &spec(&walk, std::fs::read_to_string(&walk).unwrap()),
        "fb-digest-walk",
    );
    assert_eq!(r.core.digest, WALK_DIGEST_20S, "configs/walk.toml, 20 s");
    let fb = config("walk_feedback.toml");
    let text = std::fs::read_to_string(&fb).unwrap();
    let at = text.find("[feedback.").unwrap();
    let (head, tail) = text.split_at(at);
    assert!(
        tail.contains("enabled = true"),
        "walk_feedback.toml has a term on"
    );
    let off = format!(
        "{head}{}",
        tail.replace("enabled = true", "enabled = false")
    );
    let r = trial(&spec(&fb, off), "fb-digest-off");
    assert_eq!(
        r.core.digest, WALK_DIGEST_20S,
        "walk_feedback.toml, every term off"
    );
}

#[test]
fn the_training_protocol_draws_from_the_evaluation_protocols_distributions() {
    let eval = RobustnessConfig::load(&config("robustness.toml"), None, None).unwrap();
    let train = RobustnessConfig::load(&config("robustness_train.toml"), None, None).unwrap();
    assert_ne!(
        eval.seed, train.seed,
        "training and evaluation share a seed"
    );
    assert_eq!(eval.controllers.off, train.controllers.off);
    assert_eq!(eval.controllers.on, train.controllers.on);
    let strip = |c: &RobustnessConfig| {
        let mut c = c.clone();
        c.seed = 0;
        c.trials = 1;
        format!("{c:?}")
    };
    assert_eq!(strip(&eval), strip(&train));
}

#[test]
fn the_committed_feedback_is_the_chosen_candidate() {
    // docs/feedback_gains.md: the candidate `tools/feedback_gains.py` chose on the training
    // draws, as the generated table (from the committed per-pair results) names it.
    let table =
        std::fs::read_to_string(repo_root().join("docs/generated/feedback_gains.md")).unwrap();
    let chosen = table
        .split("Chosen: `")
        .nth(1)
        .and_then(|rest| rest.split('`').next())
        .expect("docs/generated/feedback_gains.md names the chosen candidate");
    let section = |file: &str| {
        let t = std::fs::read_to_string(config(file)).unwrap();
        let a = t.find("[feedback.placement]").unwrap();
        let b = a + t[a..].find("\nrim_lift").unwrap();
        t[a..b].to_string()
    };
    assert_eq!(
        section("walk_feedback.toml"),
        section(&format!("feedback_gains/{chosen}.toml")),
        "configs/walk_feedback.toml's [feedback] is not the chosen candidate `{chosen}`"
    );
}

#[test]
fn the_feedback_fig3_grid_is_the_open_loop_one() {
    // configs/generalize_feedback.toml: generalize.toml walked by walk_feedback.toml.
    let lines = |file: &str| {
        std::fs::read_to_string(config(file))
            .unwrap()
            .lines()
            .filter(|l| !l.starts_with('#') && !l.starts_with("sim_controller"))
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    let open = lines("generalize.toml");
    assert!(open.len() > 10, "generalize.toml read");
    assert_eq!(open, lines("generalize_feedback.toml"));
    let fb = std::fs::read_to_string(config("generalize_feedback.toml")).unwrap();
    assert!(fb.contains("sim_controller = \"walk_feedback.toml\""));
}
