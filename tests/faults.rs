//! Issue 8's faults, survived across processes: the controller (`dmpwalk run`) and the sim host
//! started separately, each killed with SIGKILL in turn, both restarted ten times, corrupt
//! sensor samples from a test process posing as the sim host, and bad operator commands.
//!
//! Each test has its own service prefix, bounds every wait, and prints the figures it measured
//! (detection latencies) so that a run shows them.

#[path = "service_support.rs"]
mod support;

use std::process::Command;
use std::time::{Duration, Instant};

use dmpwalk_tests::{
    config, dmpwalk_bin, iceoryx_shm_files, read_json, run_bounded, shm_file_pids, unique_prefix,
    Scratch,
};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use ipc_schema::{
    controller_state, gait_request_kind, refusal, sensor_status, task_field, CommandSample,
    GaitRequest, SensorSample, SCHEMA_VERSION,
};
use support::{
    command_finite, command_recorder, controller, ms, node, sensor_recorder, sim_host,
    StatusReader, Variant,
};

const START: Duration = Duration::from_secs(40);
/// `[loop] link_timeout_ms` in the committed configs: the link is reported lost.
const TIMEOUT_MS: f64 = 15.0;
/// `[loop] ride_through_ms` and the sim host's `command_timeout` in the committed configs: a
/// gap is ridden through this long before the safe stop (issue 16), and the sim host keeps the
/// last command as long before its damping hold.
const RIDE_THROUGH_MS: f64 = 50.0;
/// Noticing a dead peer: the bound, plus 10 ms for the first tick after it and for scheduling
/// on a shared two-core machine.
const NOTICE_MS: f64 = RIDE_THROUGH_MS + 10.0;

fn request(
    prefix: &str,
    kind: u32,
    fields: u32,
    set: impl Fn(&mut GaitRequest),
) -> ipc_schema::GaitReply {
    let client = dmpwalk_runtime::ipc::OperatorClient::new(prefix).unwrap();
    let mut r = GaitRequest::zeroed();
    r.id = 7;
    r.kind = kind;
    r.fields = fields;
    set(&mut r);
    client.request(r, Duration::from_secs(5)).unwrap()
}

/// Waits for the stance, then starts the walk (as an operator would) and waits for it.
fn walk_on_command(prefix: &str, status: &mut StatusReader) {
    support::start_walking(prefix, status, START);
}

#[test]
fn shm_file_names_decode_to_pids() {
    let id = |pid: u32, counter: u32| -> u128 {
        (u128::from(counter) << 96) | (u128::from(pid) << 64) | 12345
    };
    let data = format!("iox2_0354a2_{}.data", id(16822, 1));
    assert_eq!(shm_file_pids(&data), [16822]);
    let conn = format!("iox2_b9fc73_{}_{}.connection", id(7, 5), id(9, 2));
    assert_eq!(shm_file_pids(&conn), [7, 9]);
    assert!(shm_file_pids("iox2_9204dd_node.0_10_0.global_mgmt")
        .iter()
        .all(|&p| p == 0));
}

#[test]
fn sim_host_killed_mid_walk_controller_notices_stops_then_resumes() {
    // Realtime, as on a robot: the controller ticks on its clock whether or not samples come.
    let prefix = unique_prefix("killsim");
    let mut sim = sim_host(&prefix, true);
    let mut ctl = controller(&config("walk.toml"), &prefix, &["--realtime"], &[]);
    let mut status = StatusReader::new(&prefix);
    walk_on_command(&prefix, &mut status);
    let commands = command_recorder(&prefix);
    let samples = sensor_recorder(&prefix);
    std::thread::sleep(Duration::from_millis(500));
    let mark = ctl.log.len();

    let killed = Instant::now();
    sim.kill();
    let s = status.wait("the link reported lost", Duration::from_secs(3), |s| {
        s.sim_link == 0
    });
    assert_eq!(s.sim_link, 0);
    ctl.wait_for_from(mark, "sensor link lost", Duration::from_secs(2));
    let s = status.wait("the safe stop", Duration::from_secs(3), |s| {
        s.state == controller_state::SAFE_STOP
    });
    assert!(s.safe_stops >= 1, "{s:?}");
    assert_eq!(
        s.safe_stop_reason,
        ipc_schema::safe_stop_reason::LINK_GAP,
        "{s:?}"
    );
    ctl.wait_for_from(mark, "safe stop (", Duration::from_secs(2));
    std::thread::sleep(Duration::from_millis(200));
    let cmds = commands.snapshot();
    let (last_sample, _) = *samples.snapshot().last().unwrap();
    // Walking targets (ACTIVE) until the bound, then the stance hold (HOLD) of the safe stop.
    let first_hold = cmds
        .iter()
        .find(|(t, c)| *t > last_sample && c.mode == ipc_schema::command_mode::HOLD)
        .map(|(t, _)| *t)
        .unwrap();
    let active_after = cmds
        .iter()
        .filter(|(t, c)| *t > first_hold && c.mode != ipc_schema::command_mode::HOLD)
        .count();
    assert_eq!(active_after, 0);
    // Within the bound the walk went on, blind, on the last sample.
    let ridden = cmds
        .iter()
        .filter(|(t, c)| {
            *t > last_sample && *t < first_hold && c.mode == ipc_schema::command_mode::ACTIVE
        })
        .count();
    assert!(ridden > 0, "no walking targets after the last sample");
    assert!(cmds.iter().all(|(_, c)| command_finite(c)));
    let since_kill = ms(first_hold.saturating_duration_since(killed));
    let since_sample = ms(first_hold.saturating_duration_since(last_sample));
    println!(
        "sim host SIGKILLed: the controller rode through, then its safe stop (stance hold) \
         {since_kill:.1} ms after the kill, {since_sample:.1} ms after the last sample, \
         {ridden} walking commands between (ride-through bound {RIDE_THROUGH_MS} ms, link reported lost after {TIMEOUT_MS} ms)"
    );
    // It waits out its bound (no false alarm) and stops at its first tick after it.
    assert!(since_sample >= RIDE_THROUGH_MS - 1.0, "{since_sample} ms");
    assert!(since_kill <= NOTICE_MS, "{since_kill} ms");
    drop(commands);
    drop(samples);

    // A new sim host: the controller stands the robot up from where it starts, then walks on
    // command.
    let mark = ctl.log.len();
    let _sim2 = sim_host(&prefix, true);
    ctl.wait_for_from(mark, "sensor link up", START);
    let s = status.wait("standing again", Duration::from_secs(20), |s| {
        s.state == controller_state::STAND && s.sim_link == 1
    });
    assert!((s.pelvis_height - 0.56).abs() < 0.03, "{s:?}");
    let reply = request(&prefix, gait_request_kind::START, 0, |_| {});
    assert_eq!(reply.accepted, 1, "{reply:?}");
    status.wait("walking again", Duration::from_secs(10), |s| {
        s.state == controller_state::WALK
    });
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
}

#[test]
fn controller_killed_mid_walk_sim_host_holds_then_a_new_controller_stands_it_up() {
    let prefix = unique_prefix("killctl");
    let sim = sim_host(&prefix, false);
    let mut ctl = controller(&config("stand.toml"), &prefix, &[], &[]);
    let mut status = StatusReader::new(&prefix);
    walk_on_command(&prefix, &mut status);
    let samples = sensor_recorder(&prefix);
    std::thread::sleep(Duration::from_millis(200));
    let mark = sim.log.len();

    let killed = Instant::now();
    ctl.kill();
    let start = Instant::now();
    let hold = loop {
        let v = samples.snapshot();
        if let Some((t, _)) = v
            .iter()
            .find(|(t, s)| *t > killed && s.status & sensor_status::DAMPING_HOLD != 0)
        {
            break *t;
        }
        assert!(
            start.elapsed() < Duration::from_secs(3),
            "no damping hold:\n{}",
            sim.log.text()
        );
        std::thread::sleep(Duration::from_millis(2));
    };
    sim.wait_for_from(mark, "damping hold", Duration::from_secs(1));
    let latency = ms(hold - killed);
    println!("controller SIGKILLed: the sim host's damping hold {latency:.1} ms after the kill");
    // The last command is kept for the ride-through bound (the last one came at most a tick
    // before the kill), then the hold.
    assert!(latency >= RIDE_THROUGH_MS - 2.0, "{latency} ms");
    assert!(latency <= NOTICE_MS, "{latency} ms");

    // A new controller cleans what the killed one left, connects and stands the robot up from
    // where it is, or says that it cannot.
    let mark = sim.log.len();
    let killed_pid = ctl.pid();
    let mut ctl2 = controller(&config("stand.toml"), &prefix, &[], &[]);
    ctl2.wait_for("sensor link up", START);
    // What the killed controller left is gone: cleaned by the new one (or already by another
    // process's node start or end, which cleans every dead node of the machine).
    assert_eq!(dead_nodes_of(killed_pid), 0);
    drop(samples);
    let cleaned_by = if ctl2.log.find_from(0, "cleaned the resources of").is_some() {
        "the new controller"
    } else {
        "another process"
    };
    let start = Instant::now();
    let outcome = loop {
        if ctl2.log.find_from(0, "ready: the robot stands").is_some() {
            break "stood up";
        }
        if ctl2
            .log
            .find_from(0, "cannot stand the robot up from where it is")
            .is_some()
        {
            break "said it cannot";
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "neither stood nor said why:\n{}",
            ctl2.log.text()
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    sim.wait_for_from(mark, "damping hold released", Duration::from_secs(5));
    let s = status.wait("standing", Duration::from_secs(5), |s| {
        s.state == controller_state::STAND
    });
    println!(
        "new controller (dead node cleaned by {cleaned_by}) {outcome}: pelvis {:.3} m, tilt \
         {:.1} deg",
        s.pelvis_height,
        s.tilt.to_degrees()
    );
    if outcome == "stood up" {
        assert!((s.pelvis_height - 0.58).abs() < 0.03, "{s:?}");
    }
    ctl2.signal(libc::SIGTERM);
    assert!(ctl2.wait_exit(Duration::from_secs(5)).success());
}

#[test]
fn a_new_controller_says_clearly_when_it_cannot_stand_the_robot_up() {
    // The controller killed while walking; the robot collapses in the sim host's damping hold.
    let prefix = unique_prefix("fallen");
    let _sim = sim_host(&prefix, false);
    let mut ctl = controller(&config("stand.toml"), &prefix, &[], &[]);
    let mut status = StatusReader::new(&prefix);
    walk_on_command(&prefix, &mut status);
    let samples = sensor_recorder(&prefix);
    ctl.kill();
    let start = Instant::now();
    loop {
        let v = samples.snapshot();
        if v.last().is_some_and(|(_, s)| s.pelvis_position[2] < 0.3) {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the robot did not fall in the damping hold: pelvis at {:?}",
            v.last().map(|(_, s)| s.pelvis_position)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(samples);
    let mut ctl2 = controller(&config("stand.toml"), &prefix, &[], &[]);
    let (_, line) = ctl2.wait_for("cannot stand the robot up from where it is", START);
    assert!(line.contains("it has fallen"), "{line}");
    assert!(
        ctl2.log.find_from(0, "ready: the robot stands").is_none(),
        "READY for a fallen robot"
    );
    println!("fallen robot: {line}");
    ctl2.signal(libc::SIGTERM);
    assert!(ctl2.wait_exit(Duration::from_secs(5)).success());
}

/// Dead iceoryx2 nodes (stale resources) of a process.
fn dead_nodes_of(pid: i32) -> usize {
    let mut n = 0;
    let _ = Node::<ipc::Service>::list(iceoryx2::config::Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            if view
                .id()
                .pid::<ipc::Service>()
                .ok()
                .map(|p| p.value() as i64)
                == Some(pid as i64)
            {
                n += 1;
            }
        }
        CallbackProgression::Continue
    });
    n
}

fn does_exist(name: &str, pattern: MessagingPattern) -> bool {
    let n = ServiceName::new(name).unwrap();
    ipc::Service::does_exist(&n, iceoryx2::config::Config::global_config(), pattern).unwrap_or(true)
}

#[test]
fn both_restarted_in_either_order_ten_times_leak_nothing() {
    let prefix = unique_prefix("restart10");
    let before = iceoryx_shm_files();
    let started = Instant::now();
    let mut pids = vec![std::process::id()];
    for round in 0..10 {
        let sim_first = round % 2 == 1;
        let (mut a, mut b) = if sim_first {
            let s = sim_host(&prefix, false);
            (s, controller(&config("stand.toml"), &prefix, &[], &[]))
        } else {
            let c = controller(&config("stand.toml"), &prefix, &[], &[]);
            (c, sim_host(&prefix, false))
        };
        pids.extend([a.pid() as u32, b.pid() as u32]);
        let mut status = StatusReader::new(&prefix);
        let s = status.wait(&format!("round {round}: a running loop"), START, |s| {
            s.sim_link == 1 && s.ticks > 200
        });
        assert!(s.ticks > 200);
        drop(status);
        // Killed in either order, too.
        if round % 3 == 0 {
            b.kill();
            a.kill();
        } else {
            a.kill();
            b.kill();
        }
    }
    // Last round: both stop cleanly; the controller stands first.
    let mut ctl = controller(&config("stand.toml"), &prefix, &[], &[]);
    let mut sim = sim_host(&prefix, false);
    pids.extend([ctl.pid() as u32, sim.pid() as u32]);
    ctl.wait_for("ready: the robot stands", START);
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
    sim.signal(libc::SIGTERM);
    assert!(
        sim.wait_exit(Duration::from_secs(5)).success(),
        "{}",
        sim.log.text()
    );
    println!("ten restarts in {:.1} s", started.elapsed().as_secs_f64());

    // Nothing of this prefix is left, and no shared memory leaked.
    let names = ipc_schema::services::ServiceNames::new(&prefix).unwrap();
    for name in [names.sensor(), names.command(), names.status()] {
        assert!(
            !does_exist(&name, MessagingPattern::PublishSubscribe),
            "{name} left"
        );
    }
    assert!(!does_exist(
        &names.gait(),
        MessagingPattern::RequestResponse
    ));
    // New files since the start, made by this test or the processes it started (other
    // processes on the machine may be using iceoryx2 meanwhile; their files are theirs).
    let after = iceoryx_shm_files();
    let new: Vec<&String> = after.iter().filter(|f| !before.contains(f)).collect();
    let leaked: Vec<&&String> = new
        .iter()
        .filter(|f| shm_file_pids(f).iter().any(|p| pids.contains(p)))
        .collect();
    println!(
        "/dev/shm: {} iox2_* files before, {} after, {} new of which {} from this test",
        before.len(),
        after.len(),
        new.len(),
        leaked.len()
    );
    assert!(leaked.is_empty(), "leaked shared memory: {leaked:?}");
}

/// A plausible sample of the robot standing on straight legs.
fn good_sample(seq: u64) -> SensorSample {
    let mut s = SensorSample::zeroed();
    s.seq = seq;
    s.applied_cmd_seq = seq.wrapping_sub(1);
    s.time = seq as f64 * 1e-3;
    s.pelvis_position = [0.0, 0.0, 0.67];
    s.pelvis_orientation = [1.0, 0.0, 0.0, 0.0];
    s.foot_force = [240.0, 240.0];
    s.foot_contact = [1, 1];
    s.touchdown_seq = [u64::MAX; 2];
    s.schema_version = SCHEMA_VERSION;
    s
}

#[test]
fn corrupt_sensor_samples_are_rejected_and_counted_and_no_command_is_non_finite() {
    let out = Scratch::new("corrupt");
    let prefix = unique_prefix("corrupt");
    // A long link timeout: the test's pauses (waiting for no answer) are not link losses. The
    // link timeout may not exceed the ride-through bound, so both are at their longest. After
    // SIGTERM no sample comes any more, and the controller waits out its stop timeout for one:
    // shorter than the link timeout, or the end of the test would count as a link loss.
    let variant = Variant::new("stand.toml", "corrupt", |t| {
        t.replace("link_timeout_ms = 15.0", "link_timeout_ms = 1000.0")
            .replace("ride_through_ms = 50.0", "ride_through_ms = 1000.0")
            .replace("stop_timeout_s = 2.0", "stop_timeout_s = 0.2")
    });
    for changed in [
        "link_timeout_ms = 1000.0",
        "ride_through_ms = 1000.0",
        "stop_timeout_s = 0.2",
    ] {
        assert!(variant.text().contains(changed), "{changed}");
    }
    let mut ctl = controller(
        variant.path(),
        &prefix,
        &["--out", out.path().to_str().unwrap(), "--telemetry", "none"],
        &[],
    );
    ctl.wait_for("controller up on service prefix", START);
    // Subscribed before the exchange: the loop publishes its status only while it ticks.
    let mut status = StatusReader::new(&prefix);
    status.connect(Duration::from_secs(5));
    let names = ipc_schema::services::ServiceNames::new(&prefix).unwrap();
    let node = node("test-fake-sim");
    let sensor_svc = dmpwalk_runtime::ipc::open_stream::<SensorSample>(
        &node,
        &names.sensor(),
        SensorSample::TYPE_NAME,
    )
    .unwrap();
    let command_svc = dmpwalk_runtime::ipc::open_stream::<CommandSample>(
        &node,
        &names.command(),
        CommandSample::TYPE_NAME,
    )
    .unwrap();
    let publisher = sensor_svc.publisher_builder().create().unwrap();
    let subscriber = command_svc.subscriber_builder().create().unwrap();
    let mut commands: Vec<CommandSample> = Vec::new();
    // Sends a sample and collects what comes back within `wait`.
    let exchange = |s: &SensorSample, wait: Duration, want: Option<u64>| -> Vec<CommandSample> {
        publisher.send_copy(*s).unwrap();
        let start = Instant::now();
        let mut got = Vec::new();
        while start.elapsed() < wait {
            while let Ok(Some(c)) = subscriber.receive() {
                got.push(*c);
            }
            if want.is_some_and(|w| got.iter().any(|c| c.seq == w)) {
                break;
            }
            std::thread::sleep(Duration::from_micros(50));
        }
        got
    };
    let answer = Duration::from_secs(5);
    let silence = Duration::from_millis(30);
    let mut seq = 0u64;
    for _ in 0..100 {
        let got = exchange(&good_sample(seq), answer, Some(seq));
        commands.extend_from_slice(&got);
        assert!(got.iter().any(|c| c.seq == seq), "no answer to {seq}");
        seq += 1;
    }
    type Corrupt = fn(&mut SensorSample, u64);
    let cases: Vec<(&str, Corrupt)> = vec![
        ("NaN joint angle", |s, _| s.q[3] = f64::NAN),
        ("infinite joint velocity", |s, _| s.qd[0] = f64::INFINITY),
        ("infinite torque", |s, _| s.tau[5] = f64::NEG_INFINITY),
        ("NaN orientation", |s, _| s.pelvis_orientation[0] = f64::NAN),
        ("NaN time", |s, _| s.time = f64::NAN),
        ("joint angle out of range", |s, _| s.q[7] = 40.0),
        ("negative foot force", |s, _| s.foot_force[1] = -3.0),
        ("accelerometer out of range", |s, _| {
            s.imu_acceleration[2] = 1e9
        }),
        ("non-unit quaternion", |s, _| {
            s.pelvis_orientation = [0.5, 0.0, 0.0, 0.0]
        }),
        ("sequence jump", |s, k| {
            s.seq = k + 5;
            s.time = (k + 5) as f64 * 1e-3;
        }),
        ("old sequence repeated", |s, k| {
            s.seq = k - 10;
            s.time = (k - 10) as f64 * 1e-3;
        }),
        ("time backwards", |s, k| s.time = (k - 50) as f64 * 1e-3),
        ("other schema version", |s, _| s.schema_version = 99),
    ];
    for (what, corrupt) in &cases {
        let mut bad = good_sample(seq);
        corrupt(&mut bad, seq);
        let last = *commands.last().unwrap();
        let got = exchange(&bad, silence, None);
        commands.extend_from_slice(&got);
        // Never integrated: at most the last command again (what the loop answers to a sample
        // it does not take), never one for the bad sample.
        for c in &got {
            assert_eq!(
                (c.seq, c.q_des),
                (last.seq, last.q_des),
                "{what}: answered {c:?}"
            );
        }
        // The walk of samples goes on from where it was.
        let got = exchange(&good_sample(seq), answer, Some(seq));
        commands.extend_from_slice(&got);
        assert!(
            got.iter().any(|c| c.seq == seq),
            "{what}: no answer to the next good sample"
        );
        seq += 1;
    }
    // A resend of the last sample (what the sim host does while it waits) is answered again,
    // with the same command: a duplicate, not an error.
    let last = *commands.last().unwrap();
    let got = exchange(&good_sample(seq - 1), answer, Some(seq - 1));
    commands.extend_from_slice(&got);
    let again = got.iter().find(|c| c.seq == seq - 1).unwrap();
    assert_eq!(again.q_des, last.q_des);
    for _ in 0..100 {
        let got = exchange(&good_sample(seq), answer, Some(seq));
        commands.extend_from_slice(&got);
        seq += 1;
    }
    let st = status.wait("the rejections counted", Duration::from_secs(5), |s| {
        s.rejected_samples == cases.len() as u64
    });
    assert_ne!(st.state, controller_state::LINK_LOST);
    // Stopped at once: no sample comes any more, and a wait here longer than the link timeout
    // would be a link loss. The monitor logs what it has not yet logged before it exits.
    ctl.signal(libc::SIGTERM);
    assert!(
        ctl.wait_exit(Duration::from_secs(5)).success(),
        "{}",
        ctl.log.text()
    );
    ctl.wait_for("sensor sample(s) rejected", Duration::from_secs(2));
    let s = read_json(&out.path().join("summary.json"));
    assert_eq!(s["samples_rejected"], cases.len() as u64, "{s}");
    assert_eq!(s["samples_duplicate"], 1, "{s}");
    assert_eq!(s["nonfinite_commands_replaced"], 0, "{s}");
    assert_eq!(s["link_losses"], 0, "{s}\n{}", ctl.log.text());
    assert!(!commands.is_empty());
    let bad: Vec<_> = commands.iter().filter(|c| !command_finite(c)).collect();
    assert!(bad.is_empty(), "non-finite commands: {bad:?}");
    println!(
        "corrupt samples: {} rejected and counted, {} commands received, all finite",
        cases.len(),
        commands.len()
    );
}

#[test]
fn bad_operator_commands_are_refused_and_the_walk_goes_on() {
    let prefix = unique_prefix("badops");
    let mut sim = sim_host(&prefix, false);
    let mut ctl = controller(&config("walk.toml"), &prefix, &[], &[]);
    let mut status = StatusReader::new(&prefix);
    walk_on_command(&prefix, &mut status);
    let walking = status.latest().unwrap();
    let target = walking.target;
    let still_walking = |status: &mut StatusReader, what: &str| {
        let before = status.latest().unwrap();
        let s = status.wait(
            &format!("the walk going on after {what}"),
            Duration::from_secs(5),
            |s| s.ticks > before.ticks + 50,
        );
        assert_eq!(s.state, controller_state::WALK, "{what}: {s:?}");
        assert_eq!(s.target.step_length, target.step_length, "{what}");
        assert_eq!(s.target.speed, target.speed, "{what}");
        assert_eq!(s.target.clearance, target.clearance, "{what}");
    };

    // Over the request-response service, as any client would send them.
    let r = request(
        &prefix,
        gait_request_kind::SET,
        task_field::STEP_LENGTH,
        |r| r.targets.step_length = 5.0,
    );
    assert_eq!((r.accepted, r.reason), (0, refusal::OUT_OF_RANGE), "{r:?}");
    assert_eq!((r.lo, r.hi), (0.05, 0.30));
    still_walking(&mut status, "step length 5 m");
    let r = request(&prefix, gait_request_kind::SET, task_field::SPEED, |r| {
        r.targets.speed = f64::NAN
    });
    assert_eq!((r.accepted, r.reason), (0, refusal::NOT_FINITE), "{r:?}");
    still_walking(&mut status, "speed NaN");
    let r = request(
        &prefix,
        gait_request_kind::SET,
        task_field::STEP_LENGTH | task_field::SPEED,
        |r| {
            r.targets.step_length = 0.30;
            r.targets.speed = 0.05;
        },
    );
    assert_eq!((r.accepted, r.reason), (0, refusal::INFEASIBLE), "{r:?}");
    still_walking(&mut status, "a 6 s step");
    let r = request(&prefix, 99, 0, |_| {});
    assert_eq!((r.accepted, r.reason), (0, refusal::UNKNOWN_KIND), "{r:?}");
    still_walking(&mut status, "an unknown request kind");
    // Unknown field bits select nothing: whatever the reply, nothing changes.
    let _ = request(&prefix, gait_request_kind::SET, 0xF0, |r| {
        r.targets.speed = 100.0
    });
    still_walking(&mut status, "unknown field bits");

    // From the command line.
    for (args, code, needle) in [
        (vec!["set", "--step-length", "5"], 2, "out of range"),
        // Negative and non-finite numbers reach the controller's range check (not the
        // argument parser) and come back with the allowed range.
        (
            vec!["set", "--step-length", "-1"],
            2,
            "refused: step_length = -1 is out of range (allowed 0.05 to 0.3)",
        ),
        (
            vec!["set", "--speed", "nan"],
            2,
            "refused: speed = NaN is not a finite number (allowed 0.05 to 0.5)",
        ),
        (
            vec!["set", "--clearance", "-inf"],
            2,
            "refused: clearance = -inf is not a finite number (allowed 0.01 to 0.07)",
        ),
        (
            vec!["set", "--hip-height=inf"],
            2,
            "refused: hip_height = inf is not a finite number (allowed 0.52 to 0.6)",
        ),
        (vec!["set", "--speed", "fast"], 2, "invalid value"),
        (vec!["set"], 2, "give at least one"),
    ] {
        let mut cmd = Command::new(dmpwalk_bin());
        cmd.args(&args).args(["--service-prefix", &prefix]);
        let o = run_bounded(cmd, Duration::from_secs(20));
        assert_eq!(o.code(), code, "{args:?}: {}", o.stderr);
        assert!(
            o.stderr.contains(needle),
            "{args:?}: {needle:?} not in {}",
            o.stderr
        );
        still_walking(&mut status, &args.join(" "));
    }
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
    sim.kill();
}

/// Runs `dmpwalk ARGS --service-prefix PREFIX`, bounded in time.
fn operator_cli(prefix: &str, args: &[&str]) -> dmpwalk_tests::Output {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(args).args(["--service-prefix", prefix]);
    run_bounded(cmd, Duration::from_secs(20))
}

#[test]
fn start_and_stop_refusals_name_the_state_and_what_would_make_them_possible() {
    // Realtime: the loop ticks (and answers requests) before the first sensor sample.
    let prefix = unique_prefix("refusals");
    let mut ctl = controller(&config("stand.toml"), &prefix, &["--realtime"], &[]);
    ctl.wait_for("controller up on service prefix", START);
    let mut status = StatusReader::new(&prefix);
    status.wait("the loop waiting for samples", START, |s| {
        s.state == controller_state::WAITING && s.ticks > 0
    });
    for (args, needle) in [
        (
            ["start"],
            "refused: start is not possible in state waiting: no sensor sample has arrived yet: \
             start the sim host",
        ),
        (
            ["stop"],
            "refused: stop is not possible in state waiting: the robot is not walking",
        ),
    ] {
        let o = operator_cli(&prefix, &args);
        assert_eq!(o.code(), 2, "{args:?}: {}", o.stderr);
        assert!(
            o.stderr.contains(needle),
            "{args:?}: {needle:?} not in {}",
            o.stderr
        );
        println!("{args:?} before the sim host: {}", o.stderr.trim());
    }
    // Out-of-range values are refused in any state, by the controller.
    let o = operator_cli(&prefix, &["set", "--step-length", "-1"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("allowed 0.05 to 0.3"), "{}", o.stderr);

    // While the robot stands up (1.5 s of wall time in realtime) a START is refused with that
    // state in the reply; sent in-process, so it arrives well inside the 1.5 s.
    let _sim = sim_host(&prefix, true);
    status.wait("standing up", START, |s| {
        s.state == controller_state::STAND_UP
    });
    let r = request(&prefix, gait_request_kind::START, 0, |_| {});
    assert_eq!(r.accepted, 0, "{r:?}");
    assert_eq!(
        (r.reason, r.state),
        (refusal::WRONG_STATE, controller_state::STAND_UP),
        "{r:?}"
    );
    // Once it stands, the same command is accepted and the robot walks.
    status.wait("standing", Duration::from_secs(20), |s| {
        s.state == controller_state::STAND
    });
    let o = operator_cli(&prefix, &["start"]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(o.stdout.contains("accepted"), "{}", o.stdout);
    status.wait("walking", Duration::from_secs(10), |s| {
        s.state == controller_state::WALK
    });
    ctl.signal(libc::SIGTERM);
    assert!(ctl.wait_exit(Duration::from_secs(5)).success());
}
