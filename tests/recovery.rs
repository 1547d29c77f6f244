//! Issue 16's safe stop and recovery in lockstep, deterministically: the walk controller of
//! configs/walk.toml in this process, the MuJoCo sim host answered sample by sample, and a gap
//! of the link made by this harness exactly as the realtime loop and the realtime sim host
//! would live it, at a seeded random moment of the walk:
//!
//! - **sim host stopped** for `GAP` (the robot frozen with it): the controller ticks on its own
//!   clock on the last sample, riding through up to the bound, then makes the safe stop and
//!   ticks on (as `control_loop` does in realtime); the sim host, continued, steps with the
//!   newest command; the next sample is the return of the samples;
//! - **controller stopped** for `GAP`: the sim host keeps the last command for its
//!   `command_timeout` (the bound), then goes into its hold (`[damping_hold]` of
//!   configs/sim/flat.toml: the last command's positions with its gains, then a fade into
//!   damping) until the controller runs again; the first sample it sees is past the bound: the
//!   safe stop, the samples' return and a tick of the longest `dt` at once.
//!
//! Afterwards the robot must stand (STAND) without having fallen, and `start` must walk again.
//! Each draw is its own sim host; the figure is the fall rate over the draws with its Wilson
//! interval.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use dmpwalk_core::control::Controller;
use dmpwalk_core::fall::{fallen, tilt_from_quaternion};
use dmpwalk_core::robot::RobotModel;
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::config::Config;
use dmpwalk_runtime::control_loop::fill_tick_record;
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_runtime::ipc::ControllerPorts;
use dmpwalk_runtime::stack::build_controller;
use dmpwalk_runtime::telemetry::TickRecord;
use dmpwalk_tests::{config, python, unique_prefix};
use ipc_schema::{command_mode, gait_request_kind, CommandSample, GaitRequest, SensorSample};

#[path = "service_support.rs"]
mod support;

/// The ride-through bound of configs/walk.toml (`[loop] ride_through_ms`) and the sim host's
/// `command_timeout` of configs/sim/flat.toml (s).
const BOUND: f64 = 0.050;
/// The control period (s).
const DT: f64 = 0.001;
/// The longest tick the controller integrates (control.rs MAX_TICK), the `dt` a stalled
/// realtime loop hands it.
const LONG_DT: f64 = 0.1;
/// The gap's moment is drawn uniformly over two steps (one of each leg: every phase of the
/// walk) after the start ramp is done (the script starts at 2 s; three steps of 0.7 s).
const GAP_FROM: f64 = 4.5;
const GAP_SPAN: f64 = 1.4;
/// Stand within this after the samples return (s of sim time).
const STAND_WITHIN: f64 = 6.0;
/// Walk this long after the new `start` (s of sim time), the start ramp and a step.
const WALK_AGAIN: f64 = 3.0;

/// Who is stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Sim,
    Controller,
}

/// SplitMix64, uniform in [0, 1).
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What one draw did.
#[derive(Debug)]
struct Outcome {
    /// Sensor time of the gap's start (s) and the walk's phase then.
    at: f64,
    phase: f64,
    /// Sensor time of the first fall (s), if any.
    fell: Option<f64>,
    /// Sensor time the robot stood again (s).
    stood: Option<f64>,
    /// Walked again after `start` (state WALK reached).
    walked_again: bool,
    /// Lowest pelvis and largest tilt after the gap (m, deg).
    min_z: f64,
    max_tilt: f64,
}

/// The sim host's hold when commands stop (`[damping_hold]` of its config): the last command's
/// positions with its gains for `position_time`, then the gains faded linearly over
/// `fade_time` into the damping `kd`.
struct Hold {
    position_time: f64,
    fade_time: f64,
    kd: f64,
}

impl Hold {
    fn load(sim_config: &Path) -> Self {
        let text = std::fs::read_to_string(sim_config).unwrap();
        let t: toml::Table = toml::from_str(&text).unwrap();
        let h = &t["damping_hold"];
        let get = |k: &str| {
            h[k].as_float()
                .unwrap_or_else(|| panic!("{}: damping_hold.{k}", sim_config.display()))
        };
        Self {
            position_time: get("position_time"),
            fade_time: get("fade_time"),
            kd: get("kd"),
        }
    }

    /// The servo law `t` s into the hold after `held`, as a HOLD command (kp·(q_des − q) − kd·qd,
    /// the same law the sim host sets).
    fn command(&self, held: &CommandSample, t: f64) -> CommandSample {
        let x = if self.fade_time > 0.0 {
            ((t - self.position_time) / self.fade_time).clamp(0.0, 1.0)
        } else {
            f64::from(t >= self.position_time)
        };
        let mut c = *held;
        c.mode = command_mode::HOLD;
        c.qd_des = [0.0; ipc_schema::JOINT_COUNT];
        for j in 0..ipc_schema::JOINT_COUNT {
            c.kp[j] = (1.0 - x) * held.kp[j];
            c.kd[j] = (1.0 - x) * held.kd[j] + x * self.kd;
        }
        c
    }
}

/// The lockstep link to the sim host: the newest sample not yet answered.
struct Link {
    ports: ControllerPorts,
    sample: SensorSample,
    answered: Option<u64>,
}

impl Link {
    fn next(&mut self) -> SensorSample {
        let t0 = Instant::now();
        loop {
            let mut arrived = false;
            while let Some(frame) = self.ports.receive_sensor() {
                self.sample = *frame;
                arrived = true;
            }
            if arrived && self.answered.is_none_or(|a| self.sample.seq > a) {
                return self.sample;
            }
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "no sensor sample for 30 s (last answered {:?})",
                self.answered
            );
            std::thread::sleep(Duration::from_micros(20));
        }
    }

    fn answer(&mut self, s: &SensorSample, cmd: &mut CommandSample) {
        cmd.seq = s.seq;
        self.answered = Some(s.seq);
        let mut loan = self.ports.loan_command().expect("a command sample to loan");
        *loan.payload_mut() = *cmd;
        assert!(self.ports.send_command(loan), "command not sent");
    }
}

fn start_request() -> GaitRequest {
    let mut r = GaitRequest::zeroed();
    r.kind = gait_request_kind::START;
    r
}

/// One draw: walk, a gap of `gap` s of `side` at sensor time `at`, recover, start again.
fn draw(
    ctl_config: &Config,
    robot: &RobotModel,
    hold: &Hold,
    side: Side,
    at: f64,
    gap: f64,
) -> Outcome {
    let prefix = unique_prefix("recovery");
    let mut cmd = Command::new(python());
    cmd.args(["-m", "sim_host", "--config"])
        .arg(config("sim/flat.toml"))
        .args(["--service-prefix", &prefix])
        // Lockstep: this harness never keeps it waiting on purpose; a loaded machine must not
        // put it into its hold either.
        .args(["--command-timeout", "10"]);
    let mut sim = support::Proc::spawn("sim host", cmd);
    // Python and MuJoCo take a while to load on a loaded machine.
    sim.wait_for("waiting for the controller", Duration::from_secs(90));
    let mut link = Link {
        ports: ControllerPorts::open(&prefix).unwrap(),
        sample: SensorSample::zeroed(),
        answered: None,
    };
    let mut c: Controller = build_controller(ctl_config, robot).unwrap();
    let hip = ctl_config.stance.hip_height;
    let mut out = CommandSample::zeroed();
    let mut last_time: Option<f64> = None;
    let mut o = Outcome {
        at,
        phase: f64::NAN,
        fell: None,
        stood: None,
        walked_again: false,
        min_z: f64::INFINITY,
        max_tilt: 0.0,
    };
    let mut trace = trace_file(side, at);
    let mut rec = TickRecord::zeroed();
    let kin = dmpwalk_core::ik::LegKinematics::new(robot);
    let mut gap_done = false;
    let mut started_again: Option<f64> = None;
    let mut returned_at = f64::NAN;
    loop {
        let s = link.next();
        let tilt = tilt_from_quaternion(&s.pelvis_orientation);
        if gap_done {
            o.min_z = o.min_z.min(s.pelvis_position[2]);
            o.max_tilt = o.max_tilt.max(tilt.to_degrees());
        }
        if o.fell.is_none() && fallen(s.pelvis_position[2], tilt, hip) {
            o.fell = Some(s.time);
            break;
        }
        let dt = last_time.map_or(DT, |t| s.time - t);
        last_time = Some(s.time);
        c.tick(&s, dt, &mut out);
        if let Some(f) = trace.as_mut() {
            trace_row(f, &c, &s, &out, &mut rec, &kin);
        }
        if !gap_done && s.time >= at {
            assert_eq!(c.state(), ControllerState::Walk, "not walking at {at} s");
            o.phase = c.walker().phase_and_omega().0;
            gap_done = true;
            let ticks = (gap / DT).round() as usize;
            match side {
                Side::Sim => {
                    // The robot frozen at `s`; the controller ticks on with it.
                    for i in 1..=ticks {
                        if i as f64 * DT > BOUND && c.state() != ControllerState::SafeStop {
                            c.safe_stop();
                        }
                        c.tick(&s, DT, &mut out);
                    }
                    link.answer(&s, &mut out);
                    let s = link.next();
                    c.samples_returned(&s);
                    c.tick(&s, DT, &mut out);
                    last_time = Some(s.time);
                    returned_at = s.time;
                    link.answer(&s, &mut out);
                }
                Side::Controller => {
                    // The sim host on the last command, then in its hold.
                    link.answer(&s, &mut out);
                    let held = out;
                    for i in 1..ticks {
                        let s = link.next();
                        let t = i as f64 * DT;
                        let mut cmd = if t <= BOUND {
                            held
                        } else {
                            hold.command(&held, t - BOUND - DT)
                        };
                        link.answer(&s, &mut cmd);
                    }
                    let s = link.next();
                    c.safe_stop();
                    c.samples_returned(&s);
                    c.tick(&s, LONG_DT, &mut out);
                    last_time = Some(s.time);
                    returned_at = s.time;
                    link.answer(&s, &mut out);
                }
            }
            continue;
        }
        if gap_done && o.stood.is_none() && c.state() == ControllerState::Stand {
            o.stood = Some(s.time);
            let reply = c.handle_request(&start_request());
            assert_eq!(reply.accepted, 1, "start refused standing: {reply:?}");
            started_again = Some(s.time);
        }
        if started_again.is_some() && c.state() == ControllerState::Walk {
            o.walked_again = true;
        }
        link.answer(&s, &mut out);
        if gap_done && o.stood.is_none() && s.time > returned_at + STAND_WITHIN {
            break;
        }
        if started_again.is_some_and(|t| s.time > t + WALK_AGAIN) {
            break;
        }
    }
    sim.kill();
    o
}

/// With RECOVERY_TRACE=DIR: one CSV of every tick of each draw (what the controller did and
/// what the robot did), for finding out why a draw fell.
fn trace_file(side: Side, at: f64) -> Option<std::io::BufWriter<std::fs::File>> {
    use std::io::Write;
    let dir = std::env::var("RECOVERY_TRACE").ok()?;
    std::fs::create_dir_all(&dir).unwrap();
    let path = Path::new(&dir).join(format!("{side:?}-{at:.4}.csv"));
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    writeln!(
        f,
        "t,state,phase,mode,contact_l,contact_r,force_l,force_r,px,py,pz,vx,vy,vz,roll,pitch,\
         yaw,tgt_lx,tgt_ly,tgt_lz,tgt_rx,tgt_ry,tgt_rz,meas_lx,meas_ly,meas_lz,meas_rx,meas_ry,\
         meas_rz,ground_l,ground_r,body,g_lz,g_rz,adjust"
    )
    .unwrap();
    Some(f)
}

fn trace_row(
    f: &mut impl std::io::Write,
    c: &Controller,
    s: &SensorSample,
    out: &CommandSample,
    r: &mut TickRecord,
    kin: &dmpwalk_core::ik::LegKinematics,
) {
    fill_tick_record(r, c, s, out);
    let d = dmpwalk_runtime::telemetry::Derived::of(r, kin);
    let mut row = format!(
        "{:.3},{},{:.3},{},{},{},{:.1},{:.1}",
        s.time,
        c.state().wire(),
        r.phase,
        out.mode,
        s.foot_contact[0],
        s.foot_contact[1],
        s.foot_force[0],
        s.foot_force[1]
    );
    for v in s
        .pelvis_position
        .iter()
        .chain(&s.pelvis_velocity)
        .chain(&d.rpy)
    {
        row += &format!(",{v:.4}");
    }
    for feet in [&r.foot_target, &d.feet_measured] {
        for leg in dmpwalk_core::leg::Leg::BOTH {
            for v in feet[leg] {
                row += &format!(",{v:.4}");
            }
        }
    }
    row += &format!(
        ",{:.4},{:.4},{:.4},{:.4},{:.4},{}",
        r.ground[dmpwalk_core::leg::Leg::Left],
        r.ground[dmpwalk_core::leg::Leg::Right],
        r.body,
        r.dmp_g[dmpwalk_core::leg::Leg::Left][2],
        r.dmp_g[dmpwalk_core::leg::Leg::Right][2],
        r.adjust_foot.map_or(-1, |l| l.index() as i64)
    );
    writeln!(f, "{row}").unwrap();
}

/// Runs `n` seeded draws of `side`, prints each and the fall rate; returns the outcomes.
fn draws(side: Side, seed: u64, n: usize, gap: f64) -> Vec<Outcome> {
    let file = config("walk.toml");
    let ctl_config = Config::load(Path::new(&file)).unwrap();
    let robot = RobotModel::load(&ctl_config.robot).unwrap();
    let hold = Hold::load(&ctl_config.sim.config);
    let mut rng = Rng(seed);
    let mut v = Vec::new();
    for k in 0..n {
        let at = GAP_FROM + GAP_SPAN * rng.uniform();
        let o = draw(&ctl_config, &robot, &hold, side, at, gap);
        println!(
            "{side:?} stopped {:.0} ms, draw {k}: at {:.4} s (phase {:.2} rad): fell {:?}, stood \
             {:?}, walked again {}; after the gap pelvis min {:.3} m, tilt max {:.1} deg",
            gap * 1e3,
            o.at,
            o.phase,
            o.fell,
            o.stood,
            o.walked_again,
            o.min_z,
            o.max_tilt
        );
        v.push(o);
    }
    let falls = v.iter().filter(|o| o.fell.is_some()).count();
    let (lo, hi) = dmpwalk_lab::robustness::wilson(falls, n);
    println!(
        "{side:?} stopped {:.0} ms: {falls}/{n} draws fell (seed {seed}; rate 95 % Wilson \
         interval [{lo:.2}, {hi:.2}])",
        gap * 1e3
    );
    v
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("{name}={v}: not a number"))
        })
        .unwrap_or(default)
}

/// The fall rate over many draws (RECOVERY_DRAWS per side, RECOVERY_SEED, RECOVERY_GAP_MS):
/// `make test-recovery`.
#[test]
#[ignore = "minutes: RECOVERY_DRAWS draws of each side; `make test-recovery` runs it"]
fn fall_rate_after_a_long_gap() {
    let n = env_or("RECOVERY_DRAWS", 20usize);
    let seed = env_or("RECOVERY_SEED", 1u64);
    let gap = env_or("RECOVERY_GAP_MS", 300.0f64) * 1e-3;
    let mut bad = 0;
    let sides: &[Side] = match std::env::var("RECOVERY_SIDE").as_deref() {
        Ok("sim") => &[Side::Sim],
        Ok("controller") => &[Side::Controller],
        Ok(other) => panic!("RECOVERY_SIDE={other}: expected sim or controller"),
        Err(_) => &[Side::Sim, Side::Controller],
    };
    for &side in sides {
        for o in draws(side, seed, n, gap) {
            bad += (o.fell.is_some() || o.stood.is_none() || !o.walked_again) as usize;
        }
    }
    assert_eq!(
        bad, 0,
        "draws that fell, did not stand or did not walk again"
    );
}

/// `make test`'s share, sim host side: four seeded draws (seed 1), every one stands and walks
/// again (measured: 0 of 40 draws of seeds 1 and 7 fall; before the fix 12 of 40, and one of
/// these four).
#[test]
fn a_long_stop_of_the_sim_host_mid_walk_ends_standing_and_walks_again() {
    let v = draws(Side::Sim, 1, 4, 0.300);
    let bad: Vec<_> = v
        .iter()
        .filter(|o| o.fell.is_some() || o.stood.is_none() || !o.walked_again)
        .collect();
    assert!(bad.is_empty(), "{bad:#?}");
}

/// `make test`'s share, controller side: six seeded draws (seed 1), every one stands and walks
/// again. Of the 300 ms, 250 are in the sim host's hold past its command timeout, which keeps
/// the last command's positions with its gains for its first second (configs/sim/flat.toml
/// `[damping_hold]`, as a robot's drives hold on a lost command stream): the robot is where it
/// was when the controller returns (measured, `make test-recovery`: 0 of 60 draws of seeds 7
/// and 11 fall, pelvis at least 0.55 m and tilt at most 5°; with the pure damping hold before,
/// 6 of 30 of seed 7 fell after a 4-8 cm sag, and four of these six).
#[test]
fn a_long_stop_of_the_controller_mid_walk_ends_standing_and_walks_again() {
    let v = draws(Side::Controller, 1, 6, 0.300);
    let bad: Vec<_> = v
        .iter()
        .filter(|o| o.fell.is_some() || o.stood.is_none() || !o.walked_again)
        .collect();
    assert!(bad.is_empty(), "{bad:#?}");
}

// The walking controller with a kinematic stand-in robot (perfect servo, level ground).
#[path = "../benches/support/walking.rs"]
#[allow(dead_code)]
mod walking;

/// Without a simulator (the stand-in of benches/support/walking.rs), at ten seeded moments of
/// the walk: a gap's safe stop brings the raised foot of the last targets down at its own x/y
/// within 0.25 s and holds that double support (HOLD commands, the other foot where it was);
/// when samples return from a perturbed pose (±0.05 rad on every joint, as after a sag), the
/// first setpoints are the measured joints (no jump: the old stand-up servoed the feet flat at
/// once); the robot then stands and `start` is accepted.
#[test]
fn a_safe_stop_lands_the_raised_foot_and_the_stand_up_starts_from_the_measured_joints() {
    use dmpwalk_core::leg::Leg;
    use dmpwalk_core::record::TickRecord;
    let targets = |c: &Controller| {
        let mut r = TickRecord::zeroed();
        c.fill_record(&mut r);
        r.foot_target
    };
    let mut rng = Rng(3);
    let mut raised_draws = 0;
    for draw in 0..10 {
        let mut w = walking::Walking::new();
        for _ in 0..(rng.uniform() * 1400.0) as usize {
            w.world();
            w.tick();
        }
        assert_eq!(w.controller.state(), ControllerState::Walk);
        let at = targets(&w.controller);
        let (hi, lo) = if at[Leg::Left][2] > at[Leg::Right][2] {
            (Leg::Left, Leg::Right)
        } else {
            (Leg::Right, Leg::Left)
        };
        let raised = at[hi][2] - at[lo][2] > 0.005;
        raised_draws += raised as usize;
        w.controller.safe_stop();
        for k in 1..=300 {
            w.tick();
            assert_eq!(w.cmd.mode, command_mode::HOLD, "draw {draw}, tick {k}");
        }
        let held = targets(&w.controller);
        let want_hi_z = if raised { at[lo][2] } else { at[hi][2] };
        assert!(
            (held[hi][2] - want_hi_z).abs() < 1e-9,
            "draw {draw}: {at:?} -> {held:?}"
        );
        for k in 0..2 {
            assert!(
                (held[hi][k] - at[hi][k]).abs() < 1e-9,
                "draw {draw}: {at:?} -> {held:?}"
            );
        }
        for k in 0..3 {
            assert!(
                (held[lo][k] - at[lo][k]).abs() < 1e-9,
                "draw {draw}: {at:?} -> {held:?}"
            );
        }
        // Samples return from a perturbed pose.
        for q in w.robot.sample.q.iter_mut() {
            *q += 0.1 * (rng.uniform() - 0.5);
        }
        w.robot.sample.seq += 1;
        w.robot.sample.time += w.robot.dt;
        w.controller.samples_returned(&w.robot.sample);
        w.tick();
        let jump = w
            .cmd
            .q_des
            .iter()
            .zip(&w.robot.sample.q)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            jump < 1e-3,
            "draw {draw}: first setpoints {jump} rad off the measured joints"
        );
        for _ in 0..2500 {
            w.world();
            w.tick();
        }
        assert_eq!(w.controller.state(), ControllerState::Stand, "draw {draw}");
        let reply = w.controller.handle_request(&start_request());
        assert_eq!(reply.accepted, 1, "draw {draw}: {reply:?}");
    }
    // Both kinds were drawn.
    assert!(
        (1..10).contains(&raised_draws),
        "{raised_draws} of 10 raised"
    );
}
