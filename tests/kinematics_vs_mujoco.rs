//! The controller's leg kinematics against MuJoCo's, on the model the sim host builds from the
//! same `configs/robot.toml`: the two copies of the geometry (Rust closed form, MJCF) must agree.
//!
//! Runs `.venv/bin/python -m sim_host.simulation.kinematics --robot configs/robot.toml`, which reads JSON
//! arrays of 12 joint angles (wire order) on stdin, one per line, and prints one JSON line per
//! input, `{"left_sole": [x,y,z], "right_sole": [...], "left_ankle": [...], "right_ankle": [...]}`
//! in the pelvis frame. Floats cross the pipe in shortest round-trip form, so the comparison sees
//! (to within an ulp) the doubles each side computed.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Mutex};
use std::time::{Duration, Instant};

use dmpwalk_core::ik::{FootTarget, LegKinematics};
use dmpwalk_core::leg::{Leg, PerLeg};
use dmpwalk_core::robot::RobotModel;
use dmpwalk_runtime::files::LoadFile;
use ipc_schema::{JOINT_COUNT, LEG_JOINTS};

/// Largest allowed distance between a point from the Rust FK and MuJoCo's (m).
const TOL: f64 = 1e-9;
/// Random joint configurations within the limits.
const RANDOM_CONFIGS: usize = 400;
/// The whole exchange must finish within this (a hung tool fails the test, not CI).
const TIMEOUT: Duration = Duration::from_secs(120);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// SplitMix64, uniform in [0, 1): deterministic configurations, no dependency.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// One output line of the tool.
#[derive(Debug)]
struct MujocoFeet {
    sole: [[f64; 3]; 2],
    ankle: [[f64; 3]; 2],
}

fn parse_line(line: &str) -> Result<MujocoFeet, String> {
    let map: HashMap<String, [f64; 3]> =
        serde_json::from_str(line).map_err(|e| format!("{e} in {line:?}"))?;
    let get = |key: &str| {
        map.get(key)
            .copied()
            .ok_or_else(|| format!("no \"{key}\" in {line:?}"))
    };
    Ok(MujocoFeet {
        sole: [get("left_sole")?, get("right_sole")?],
        ankle: [get("left_ankle")?, get("right_ankle")?],
    })
}

/// Kills the tool if the test ends early (a panic included).
struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// One MuJoCo process at a time: the machine has two cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// MuJoCo's feet for each joint configuration, from one run of the tool.
fn mujoco_fk(configs: &[[f64; JOINT_COUNT]]) -> Vec<MujocoFeet> {
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let root = root();
    let python = root.join(".venv/bin/python");
    let robot = root.join("configs/robot.toml");
    assert!(
        python.exists(),
        "{} is missing: run `make venv` to create the sim host's Python environment",
        python.display()
    );
    let child = Command::new(&python)
        .args(["-m", "sim_host.simulation.kinematics", "--robot"])
        .arg(&robot)
        .current_dir(&root)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {}: {e}", python.display()));
    let mut child = KillOnDrop(child);
    let mut stdin = child.0.stdin.take().expect("piped stdin");
    let stdout = child.0.stdout.take().expect("piped stdout");
    let stderr = child.0.stderr.take().expect("piped stderr");

    // Feed and read on their own threads so that neither pipe can fill up and deadlock.
    let input: String = configs
        .iter()
        .map(|q| {
            let items: Vec<String> = q.iter().map(|x| format!("{x:?}")).collect();
            format!("[{}]\n", items.join(", "))
        })
        .collect();
    let writer = std::thread::spawn(move || {
        let result = stdin.write_all(input.as_bytes());
        drop(stdin);
        result
    });
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    let err_reader = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut BufReader::new(stderr), &mut text);
        text
    });

    let deadline = Instant::now() + TIMEOUT;
    let mut out = Vec::with_capacity(configs.len());
    while out.len() < configs.len() {
        let left = deadline.saturating_duration_since(Instant::now());
        match rx.recv_timeout(left) {
            Ok(Ok(line)) if line.trim().is_empty() => {}
            Ok(Ok(line)) => out.push(
                parse_line(&line)
                    .unwrap_or_else(|e| panic!("input {}: bad output line: {e}", out.len())),
            ),
            Ok(Err(e)) => panic!("reading sim_host.simulation.kinematics' stdout: {e}"),
            Err(mpsc::RecvTimeoutError::Timeout) => {
                panic!(
                    "sim_host.simulation.kinematics gave {} of {} lines in {TIMEOUT:?}",
                    out.len(),
                    configs.len()
                )
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => {
                drop(child);
                let stderr = err_reader.join().unwrap_or_default();
                panic!(
                    "sim_host.simulation.kinematics ended after {} of {} lines; its stderr:\n{stderr}",
                    out.len(),
                    configs.len()
                );
            }
        }
    }
    writer
        .join()
        .expect("writer thread")
        .expect("writing joint angles to sim_host.simulation.kinematics");
    let status = child
        .0
        .wait()
        .expect("waiting for sim_host.simulation.kinematics");
    assert!(
        status.success(),
        "sim_host.simulation.kinematics exited with {status}"
    );
    out
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn leg(q: &[f64; JOINT_COUNT], side: Leg) -> [f64; LEG_JOINTS] {
    let o = side.joint_offset();
    core::array::from_fn(|k| q[o + k])
}

fn model() -> RobotModel {
    RobotModel::load(root().join("configs/robot.toml")).expect("configs/robot.toml loads")
}

#[test]
fn rust_fk_equals_mujoco_fk() {
    let robot = model();
    let kin = LegKinematics::new(&robot);
    let (lo, hi) = (robot.joint_lower(), robot.joint_upper());

    // Zero, both corners of the limit box, then random configurations within the limits.
    let mut configs = vec![[0.0; JOINT_COUNT], lo, hi];
    let mut rng = Rng(0x5EED_0001);
    for _ in 0..RANDOM_CONFIGS {
        configs.push(core::array::from_fn(|i| {
            lo[i] + (hi[i] - lo[i]) * rng.next()
        }));
    }
    let mujoco = mujoco_fk(&configs);

    let mut worst = 0.0f64;
    for (n, (q, mj)) in configs.iter().zip(&mujoco).enumerate() {
        for side in Leg::BOTH {
            let pose = kin.fk(side, &leg(q, side));
            let s = side.index();
            let e_sole = dist(&pose.sole, &mj.sole[s]);
            let e_ankle = dist(&pose.ankle, &mj.ankle[s]);
            assert!(
                e_sole < TOL && e_ankle < TOL,
                "config {n} {q:?}, {side:?}: Rust sole {:?} ankle {:?}, MuJoCo sole {:?} ankle {:?}",
                pose.sole,
                pose.ankle,
                mj.sole[s],
                mj.ankle[s]
            );
            worst = worst.max(e_sole).max(e_ankle);
        }
    }
    eprintln!(
        "{} configurations: largest Rust–MuJoCo distance {worst:.3e} m",
        configs.len()
    );
}

#[test]
fn ik_solutions_put_mujocos_soles_on_the_targets() {
    let robot = model();
    let kin = LegKinematics::new(&robot);
    let mut rng = Rng(0x5EED_0002);
    let mut targets = Vec::new();
    let mut configs = Vec::new();
    while configs.len() < 200 {
        let t = PerLeg::from_fn(|leg| {
            let hip = kin.hip(leg);
            FootTarget {
                position: [
                    -0.08 + 0.23 * rng.next(),
                    hip[1] - 0.05 + 0.1 * rng.next(),
                    -0.62 + 0.1 * rng.next(),
                ],
                yaw: -0.3 + 0.6 * rng.next(),
            }
        });
        let mut q = [0.0; JOINT_COUNT];
        if kin.ik_both(&t, &mut q).iter().all(|(_, f)| f.is_empty()) {
            targets.push(t);
            configs.push(q);
        }
    }
    let mujoco = mujoco_fk(&configs);
    for (n, (t, mj)) in targets.iter().zip(&mujoco).enumerate() {
        for side in Leg::BOTH {
            let s = side.index();
            let e = dist(&t[side].position, &mj.sole[s]);
            assert!(
                e < TOL,
                "target {n} {side:?}: {:?}, MuJoCo sole {:?}",
                t[side],
                mj.sole[s]
            );
        }
    }
}

#[test]
fn output_lines_parse() {
    let line = r#"{"left_sole": [0.1, -2e-3, 3], "right_sole": [1,2,3], "left_ankle": [0,0,0], "right_ankle": [-0.0, 5.5, 1e300]}"#;
    let f = parse_line(line).unwrap();
    assert_eq!(f.sole[0], [0.1, -2e-3, 3.0]);
    assert_eq!(f.ankle[1], [-0.0, 5.5, 1e300]);
    assert!(parse_line(r#"{"left_sole": [1, 2]}"#).is_err());
    assert!(parse_line(r#"{"left_sole": [1, 2, 3]}"#).is_err());
}
