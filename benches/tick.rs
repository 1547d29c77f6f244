//! The whole control tick without I/O (target: median ≤ 5 µs, 0.5% of the 1 ms period).
//!
//! The controller of `configs/walk.toml` is built, stood up and started (its script starts the
//! walk at 2 s; a START request is sent as well), and ticked until it is in the WALK state, all
//! before measuring. Then each measured iteration is what the loop does between receiving a
//! sample and sending the command:
//! - `tick/controller`: `Controller::tick` alone (six DMPs on their oscillator, both legs' IK and
//!   joint velocities, the command fill);
//! - `tick/full`: the same plus the final guard (`run::guard_command`) and the telemetry record
//!   fill (`Controller::fill_record` and the sample's fields), as in `run::run`.
//!
//! The walk is open loop, so the sensor sample only needs to be plausible: its joints follow the
//! previous command exactly (a perfect servo), its sequence number and time advance by one tick.
//!
//! `cargo bench -p dmpwalk-benches --bench tick`

use std::hint::black_box;
use std::path::Path;

use criterion::{criterion_group, criterion_main, Criterion};
use dmpwalk::config::Config;
use dmpwalk::control::Controller;
use dmpwalk::robot::RobotModel;
use dmpwalk::run::{guard_command, tilt_from_quaternion};
use dmpwalk::telemetry::TickRecord;
use ipc_schema::{
    controller_state, gait_request_kind, CommandSample, GaitRequest, SensorSample, SCHEMA_VERSION,
};

/// The walking controller, the sample it last answered and its last command.
struct Walking {
    controller: Controller,
    sample: SensorSample,
    cmd: CommandSample,
    dt: f64,
}

impl Walking {
    fn new() -> Self {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/walk.toml");
        let config = Config::load(&file).expect("configs/walk.toml loads");
        let robot = RobotModel::load(&config.robot).expect("the robot model loads");
        let controller = Controller::new(&config, &robot).expect("the walk controller builds");
        let mut sample = SensorSample::zeroed();
        sample.schema_version = SCHEMA_VERSION;
        sample.pelvis_orientation = [1.0, 0.0, 0.0, 0.0];
        sample.pelvis_position = [0.0, 0.0, config.stance.hip_height];
        sample.applied_cmd_seq = u64::MAX;
        let mut w = Self {
            controller,
            sample,
            cmd: CommandSample::zeroed(),
            dt: config.period(),
        };
        w.start_walking();
        w
    }

    /// Stand up, start, and tick through the start ramp (bounded: 60 s of ticks).
    fn start_walking(&mut self) {
        let mut start = GaitRequest::zeroed();
        start.id = 1;
        start.kind = gait_request_kind::START;
        for _ in 0..60_000 {
            self.step();
            if self.controller.state() == controller_state::STAND {
                self.controller.handle_request(&start);
            }
            if self.controller.state() == controller_state::WALK {
                // A little into the walk, so that the measured ticks are mid-gait.
                for _ in 0..1000 {
                    self.step();
                }
                assert_eq!(self.controller.state(), controller_state::WALK);
                return;
            }
        }
        panic!(
            "the walk controller did not reach WALK within 60 s of ticks (state {})",
            ipc_schema::controller_state_name(self.controller.state())
        );
    }

    /// The next sample (a perfect servo), then one controller tick.
    #[inline]
    fn step(&mut self) {
        self.sample.seq += 1;
        self.sample.time += self.dt;
        self.sample.q = self.cmd.q_des;
        self.sample.qd = self.cmd.qd_des;
        self.sample.applied_cmd_seq = self.cmd.seq;
        self.controller
            .tick(black_box(&self.sample), black_box(self.dt), &mut self.cmd);
    }
}

/// The telemetry record as `run::run` fills it.
#[inline]
fn fill(record: &mut TickRecord, c: &Controller, s: &SensorSample, cmd: &CommandSample) {
    c.fill_record(record);
    record.seq = s.seq;
    record.time = s.time;
    record.q_des = cmd.q_des;
    record.q = s.q;
    record.contact = s.foot_contact;
    record.foot_force = s.foot_force;
    record.pelvis = s.pelvis_position;
    record.tilt = tilt_from_quaternion(&s.pelvis_orientation);
    record.orientation = s.pelvis_orientation;
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("tick");

    let mut w = Walking::new();
    g.bench_function("controller", |b| {
        b.iter(|| {
            w.step();
            black_box(&w.cmd);
        })
    });
    assert_eq!(w.controller.state(), controller_state::WALK);

    let mut w = Walking::new();
    let mut record = TickRecord::zeroed();
    g.bench_function("full", |b| {
        b.iter(|| {
            w.step();
            let damping = w.controller.damping();
            black_box(guard_command(&mut w.cmd, damping));
            fill(&mut record, &w.controller, &w.sample, &w.cmd);
            black_box(&record);
        })
    });
    assert_eq!(w.controller.state(), controller_state::WALK);
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
