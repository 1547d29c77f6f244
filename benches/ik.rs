//! Leg kinematics: one leg's IK (target: median ≤ 300 ns), both legs into a wire-order joint
//! array, FK, and the joint velocities the controller sends as qd_des.
//!
//! Targets cycle through a walking-like set (feet swinging ±0.12 m about the hips at a 0.56 m hip
//! height, with yaw) so that the numbers are not those of one lucky input.
//!
//! `one_leg_general_chain` is one leg's IK on an imported robot's general chain (`robots/mini`,
//! signed axes and a 3 mm hip yaw–roll offset): the closed-form seed plus the Newton refinement
//! (target: median ≤ 2 µs), on mini's own walking-like targets (scaled to its leg length).
//!
//! `cargo bench -p dmpwalk-benches --bench ik`

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use dmpwalk_core::ik::{FootTarget, FootVelocity, LegKinematics};
use dmpwalk_core::leg::{Leg, PerLeg};
use dmpwalk_core::robot::RobotModel;
use dmpwalk_runtime::files::LoadFile;

const N: usize = 64;

fn kinematics() -> LegKinematics {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/robot.toml");
    LegKinematics::new(&RobotModel::load(path).expect("configs/robot.toml loads"))
}

/// The imported `robots/mini`, whose legs are general chains.
fn mini() -> LegKinematics {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/mini/robot.toml");
    LegKinematics::new(&RobotModel::load(path).expect("robots/mini/robot.toml loads"))
}

/// `targets` scaled to a leg of `scale` times the built-in one, about `hip`.
fn scaled_targets(side: Leg, scale: f64, hip: [f64; 3]) -> [FootTarget; N] {
    targets(side).map(|t| FootTarget {
        position: [
            hip[0] + scale * t.position[0],
            hip[1] + scale * (t.position[1] - side.sign() * 0.09),
            hip[2] + scale * t.position[2],
        ],
        yaw: t.yaw,
    })
}

/// One foot's targets over a gait cycle, in the pelvis frame.
fn targets(side: Leg) -> [FootTarget; N] {
    core::array::from_fn(|i| {
        let phase = i as f64 / N as f64 * std::f64::consts::TAU;
        FootTarget {
            position: [
                0.12 * phase.sin(),
                side.sign() * 0.09 - 0.03 * phase.cos(),
                -0.56 + 0.04 * phase.cos().max(0.0),
            ],
            yaw: 0.1 * phase.sin(),
        }
    })
}

fn bench(c: &mut Criterion) {
    let kin = kinematics();
    let left = targets(Leg::Left);
    let right = targets(Leg::Right);
    let mut g = c.benchmark_group("ik");

    let mut i = 0;
    g.bench_function("one_leg", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            kin.ik(black_box(Leg::Left), black_box(&left[i]))
        })
    });

    let mut q = [0.0; ipc_schema::JOINT_COUNT];
    g.bench_function("both_legs", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            let targets = PerLeg {
                left: left[i],
                right: right[i],
            };
            let flags = kin.ik_both(black_box(&targets), &mut q);
            black_box(&q);
            flags
        })
    });

    let joints: Vec<[f64; 6]> = left.iter().map(|t| kin.ik(Leg::Left, t).q).collect();
    g.bench_function("fk_one_leg", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            kin.fk(black_box(Leg::Left), black_box(&joints[i]))
        })
    });

    let v = FootVelocity {
        linear: [0.4, 0.05, -0.1],
        yaw_rate: 0.2,
    };
    g.bench_function("joint_velocities_one_leg", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            kin.joint_velocities(
                black_box(Leg::Left),
                black_box(&left[i]),
                black_box(&v),
                1e-3,
            )
        })
    });

    // An imported robot: mini's leg is 0.255 m from hip to sole, the built-in's 0.67 m.
    let general = mini();
    let scale = 0.255 / 0.67;
    let mini_left = scaled_targets(Leg::Left, scale, general.hip(Leg::Left));
    assert!(
        mini_left
            .iter()
            .all(|t| general.ik(Leg::Left, t).flags.is_empty()),
        "mini's bench targets must be reachable"
    );
    g.bench_function("one_leg_general_chain", |b| {
        b.iter(|| {
            i = (i + 1) % N;
            general.ik(black_box(Leg::Left), black_box(&mini_left[i]))
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
