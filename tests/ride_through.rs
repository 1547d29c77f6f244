//! Issue 16's ride-through, across processes in realtime pacing (as on a robot): the sim host
//! or the controller stopped with SIGSTOP mid-walk and continued with SIGCONT.
//!
//! - a 30 ms stop (under the 50 ms bound of `[loop] ride_through_ms` and of the sim host's
//!   `command_timeout`): the walk goes on without a fall and its speed recovers, no safe stop;
//! - a 300 ms stop: the safe stop (SAFE_STOP, reason LINK_GAP, logged), no fall, the robot
//!   stands up when samples return, and `start` walks again.
//!
//! The machine is shared with other engineers' work, and the VM itself stalls now and then
//! (377 ms was seen idle): a stall past the bound turns any gap into a safe stop, so a short
//! stop's trial that overlapped one cannot show a ride-through. Each short-stop trial is watched
//! by a probe thread of this test (1 ms sleeps on its own clock, independent of both processes),
//! by the length of the stop as the test measured it, and by the controller's own count of
//! ticks ridden through (a peer starved by the load shows up there, not in the probe); a trial
//! in which the probe overslept by [`STALL_MS`] or more, the stop lasted past
//! [`SHORT_LIMIT_MS`], or the controller rode through [`STALL_MS`] ticks or more of gaps
//! besides the stop's own, is invalid whatever its outcome: it is logged with the stall measured and run again, at most [`TRIALS`] times in all;
//! if every trial is invalid the test fails saying so (never a silent pass). A valid trial's
//! assertions all apply. The long stops need no such guard: a stall only lengthens their gap.
//! Every wait is bounded.

#[path = "service_support.rs"]
mod support;

use std::time::{Duration, Instant};

use dmpwalk_core::fall::tilt_from_quaternion;
use dmpwalk_tests::{config, unique_prefix};
use ipc_schema::{command_mode, controller_state, safe_stop_reason, sensor_status, SensorSample};
use support::{
    command_finite, command_recorder, controller, ms, sensor_recorder, sim_host, Proc, StatusReader,
};

const START: Duration = Duration::from_secs(40);
/// `[loop] ride_through_ms` of configs/walk.toml and `command_timeout` of configs/sim/flat.toml.
const RIDE_THROUGH_MS: f64 = 50.0;
/// The short stop: 20 ms under the bound, room for the test's own sleep to overshoot on a
/// loaded machine (the stop as measured must stay under [`SHORT_LIMIT_MS`]).
const SHORT: Duration = Duration::from_millis(30);
/// A short stop that lasted longer than this (the test process overslept) cannot show a ride
/// through: 5 ms under the bound, for the peer's first tick after the stop.
const SHORT_LIMIT_MS: f64 = RIDE_THROUGH_MS - 5.0;
/// A probe oversleep at least this long (ms) invalidates a short-stop trial: the 30 ms stop and
/// a stall of this length together reach the 50 ms bound.
const STALL_MS: f64 = RIDE_THROUGH_MS - 30.0;
/// Short-stop trials at most (the first and two more after measured stalls).
const TRIALS: usize = 3;
/// The long stop: six times the bound.
const LONG: Duration = Duration::from_millis(300);
/// The configs' hip height (m) and the fall rule of the run summary: pelvis below 70 % of it
/// or torso tilt over 30°.
const HIP: f64 = 0.56;
const FALL_TILT_DEG: f64 = 30.0;
/// Speed windows: six whole steps (the base gait's 0.7 s step), so the pelvis's swing within a
/// step averages out, and so do the realtime walk's uneven steps on a loaded machine (three-step
/// windows measured 0.26 to 0.32 m/s here while other builds ran).
const WINDOW_S: f64 = 4.2;
/// The speed after the stop against the speed before, over the same length of walk: hil_walk
/// holds the open-loop walk's long-run mean within 10 % of the command; 15 % over six steps
/// says "recovered".
const SPEED_TOLERANCE: f64 = 0.15;

/// Mean forward speed of the pelvis between sensor times `from` and `to` (s), from recorded
/// samples.
fn speed(samples: &[(Instant, SensorSample)], from: f64, to: f64) -> f64 {
    let i = samples.iter().position(|(_, s)| s.time >= from).unwrap();
    let j = samples.iter().rposition(|(_, s)| s.time <= to).unwrap();
    let (a, b) = (&samples[i].1, &samples[j].1);
    assert!(
        b.time - a.time > 0.9 * (to - from),
        "window {from}..{to} not covered"
    );
    (b.pelvis_position[0] - a.pelvis_position[0]) / (b.time - a.time)
}

/// The first sample that meets the fall rule, if any.
fn fall(samples: &[(Instant, SensorSample)]) -> Option<SensorSample> {
    samples.iter().map(|(_, s)| *s).find(|s| {
        s.pelvis_position[2] < 0.7 * HIP
            || tilt_from_quaternion(&s.pelvis_orientation).to_degrees() > FALL_TILT_DEG
    })
}

/// The test's own stall probe: a thread sleeping 1 ms at a time, noting every wake-up that came
/// [`STALL_MS`] or more late (when, and by how much).
struct StallProbe {
    stalls: std::sync::Arc<std::sync::Mutex<Vec<(Instant, f64)>>>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
}

impl StallProbe {
    fn start() -> Self {
        let stalls = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (s, q) = (stalls.clone(), stop.clone());
        std::thread::spawn(move || {
            let nap = Duration::from_millis(1);
            while !q.load(std::sync::atomic::Ordering::Relaxed) {
                let t = Instant::now();
                std::thread::sleep(nap);
                let late = ms(t.elapsed()) - 1.0;
                if late >= STALL_MS {
                    s.lock().unwrap().push((t, late));
                }
            }
        });
        Self { stalls, stop }
    }

    /// The longest stall that began after `from`, if any (ms).
    fn worst_since(&self, from: Instant) -> Option<f64> {
        let v = self.stalls.lock().unwrap();
        v.iter()
            .filter(|(t, _)| *t >= from)
            .map(|(_, late)| *late)
            .reduce(f64::max)
    }
}

impl Drop for StallProbe {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
    }
}

/// Sim host and controller, both realtime, walking steadily (the start ramp done).
struct Walk {
    prefix: String,
    sim: Proc,
    ctl: Proc,
    status: StatusReader,
}

fn walking(name: &str) -> Walk {
    let prefix = unique_prefix(name);
    let sim = sim_host(&prefix, true);
    let ctl = controller(&config("walk.toml"), &prefix, &["--realtime"], &[]);
    let mut status = StatusReader::new(&prefix);
    support::start_walking(&prefix, &mut status, START);
    Walk {
        prefix,
        sim,
        ctl,
        status,
    }
}

/// Stops `who` with SIGSTOP for `pause`, then SIGCONT; returns how long it really was stopped
/// (from the test's side).
fn stop_for(who: &Proc, pause: Duration) -> (Instant, f64) {
    let t0 = Instant::now();
    who.signal(libc::SIGSTOP);
    std::thread::sleep(pause);
    who.signal(libc::SIGCONT);
    (t0, ms(t0.elapsed()))
}

/// The speed over the window before `at`, then after `settle` s of walk past the resume.
fn speeds_around(samples: &[(Instant, SensorSample)], stopped: Instant, settle: f64) -> (f64, f64) {
    let before_end = samples
        .iter()
        .rev()
        .find(|(t, _)| *t < stopped)
        .map(|(_, s)| s.time)
        .unwrap();
    let after_start = samples
        .iter()
        .find(|(t, _)| *t > stopped)
        .map(|(_, s)| s.time)
        .unwrap()
        + settle;
    (
        speed(samples, before_end - WINDOW_S, before_end),
        speed(samples, after_start, after_start + WINDOW_S),
    )
}

/// Waits (bounded) until the recorded samples after `since` (all, if None) span `span` s of
/// sensor time.
fn wait_for_sim_time(samples: &support::Recorder<SensorSample>, since: Option<Instant>, span: f64) {
    let start = Instant::now();
    loop {
        let v = samples.snapshot();
        let times: Vec<f64> = v
            .iter()
            .filter(|(t, _)| since.is_none_or(|s| *t > s))
            .map(|(_, s)| s.time)
            .collect();
        if let (Some(first), Some(last)) = (times.first(), times.last()) {
            if last - first >= span {
                return;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs_f64(10.0 * span + 10.0),
            "no {span} s of sensor time recorded"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A short stop of either side: ridden through; the walk goes on, its speed recovers. Trials
/// invalidated by a measured stall of the machine are run again (module doc), at most
/// [`TRIALS`].
fn short_stop_is_ridden_through(name: &str, stop_sim: bool) {
    let mut invalid = Vec::new();
    for trial in 1..=TRIALS {
        match short_stop_trial(&format!("{name}-{trial}"), stop_sim) {
            Ok(()) => return,
            Err(why) => {
                println!("trial {trial} of {TRIALS} invalid, run again: {why}");
                invalid.push(why);
            }
        }
    }
    panic!(
        "every one of {TRIALS} trials was invalidated by a measured stall of the machine (it \
         cannot show a ride-through now): {invalid:?}"
    );
}

/// One trial of [`short_stop_is_ridden_through`]: Err(why) if a stall of the machine was
/// measured during it (invalid, whatever happened); otherwise its assertions.
fn short_stop_trial(name: &str, stop_sim: bool) -> Result<(), String> {
    let probe = StallProbe::start();
    let mut w = walking(name);
    let samples = sensor_recorder(&w.prefix);
    let commands = command_recorder(&w.prefix);
    // Three steps of steady walk for the speed before (sim time: on a loaded machine the sim
    // host's clock falls behind the wall's).
    wait_for_sim_time(&samples, None, WINDOW_S + 0.1);
    let before = w.status.latest().unwrap();
    let window = Instant::now();
    let mark = w.ctl.log.len();
    let (stopped, lasted) = stop_for(if stop_sim { &w.sim } else { &w.ctl }, SHORT);
    // One step to settle, three to measure.
    wait_for_sim_time(&samples, Some(stopped), 0.7 + WINDOW_S + 0.1);
    let after = w
        .status
        .wait("a status after the stop", Duration::from_secs(5), |s| {
            s.ticks > before.ticks + 2000
        });
    if lasted >= SHORT_LIMIT_MS {
        return Err(format!(
            "the test's own {SHORT:?} stop lasted {lasted:.1} ms (the test overslept), past \
             {SHORT_LIMIT_MS} ms"
        ));
    }
    // The stop's own gap: as long as it lasted when the sim host was stopped; none when the
    // controller was (it does not tick while stopped).
    let own = if stop_sim { lasted.ceil() as u64 } else { 0 };
    let extra = (after.ridden_through_ticks - before.ridden_through_ticks).saturating_sub(own);
    if extra as f64 >= STALL_MS {
        return Err(format!(
            "the controller rode through {extra} ticks of gaps besides the stop's own {own} \
             ({} gaps in the trial): the machine starved a peer",
            after.link_gaps - before.link_gaps
        ));
    }
    if let Some(late) = probe.worst_since(window) {
        return Err(format!(
            "the stall probe overslept by {late:.1} ms (>= {STALL_MS} ms) during the trial; \
             status after: {} link gaps, {} safe stops",
            after.link_gaps, after.safe_stops
        ));
    }
    let v = samples.snapshot();
    let (v_before, v_after) = speeds_around(&v, stopped, 0.7);
    let who = if stop_sim { "sim host" } else { "controller" };
    println!(
        "{who} stopped {lasted:.1} ms mid-walk: link gaps {} -> {}, ticks ridden through {} -> \
         {}, safe stops {}; speed {v_before:.3} m/s before, {v_after:.3} m/s after",
        before.link_gaps,
        after.link_gaps,
        before.ridden_through_ticks,
        after.ridden_through_ticks,
        after.safe_stops
    );
    assert_eq!(after.state, controller_state::WALK, "{after:?}");
    // None for this stop (a loaded machine may have stalled the controller past the bound
    // before it: those are counted, and are not this test's).
    assert_eq!(after.safe_stops, before.safe_stops, "{after:?}");
    assert!(after.link_gaps > before.link_gaps, "{after:?}");
    if stop_sim {
        // The controller ticked on through the gap (1.5 periods of it are jitter, not gap).
        let ridden = after.ridden_through_ticks - before.ridden_through_ticks;
        assert!(
            ridden as f64 >= SHORT.as_secs_f64() * 1e3 - 2.0,
            "{ridden} ticks"
        );
        assert!(
            w.ctl.log.find_from(mark, "ticks ridden through").is_some(),
            "{}",
            w.ctl.log.text()
        );
    }
    assert!(
        w.ctl.log.find_from(mark, "safe stop").is_none(),
        "{}",
        w.ctl.log.text()
    );
    // The robot side kept servoing on the last command: no damping hold.
    let held = v
        .iter()
        .filter(|(t, s)| *t > stopped && s.status & sensor_status::DAMPING_HOLD != 0)
        .count();
    assert_eq!(held, 0, "damping hold during a {lasted:.1} ms stop");
    assert!(fall(&v).is_none(), "fell: {:?}", fall(&v));
    assert!(commands.snapshot().iter().all(|(_, c)| command_finite(c)));
    assert!(
        (v_after - v_before).abs() <= SPEED_TOLERANCE * v_before,
        "speed {v_before:.3} m/s before, {v_after:.3} m/s after"
    );
    w.ctl.signal(libc::SIGTERM);
    assert!(w.ctl.wait_exit(Duration::from_secs(5)).success());
    Ok(())
}

/// A long stop of either side: the safe stop, no fall, stand, then `start` walks again.
fn long_stop_is_a_safe_stop_then_start_walks_again(name: &str, stop_sim: bool) {
    let mut w = walking(name);
    let samples = sensor_recorder(&w.prefix);
    let commands = command_recorder(&w.prefix);
    std::thread::sleep(Duration::from_millis(500));
    let mark = w.ctl.log.len();
    let before = w.status.latest().unwrap();
    let one_more = |s: &ipc_schema::ControllerStatus| {
        s.safe_stops > before.safe_stops && s.safe_stop_reason == safe_stop_reason::LINK_GAP
    };
    let (stopped, lasted) = if stop_sim {
        // While the sim host is stopped the controller runs on: the status shows the safe stop.
        let t0 = Instant::now();
        w.sim.signal(libc::SIGSTOP);
        let s = w.status.wait("the safe stop", LONG * 2, |s| {
            s.state == controller_state::SAFE_STOP
        });
        assert_eq!(s.sim_link, 0, "{s:?}");
        assert!(one_more(&s), "{s:?}");
        std::thread::sleep(LONG.saturating_sub(t0.elapsed()));
        w.sim.signal(libc::SIGCONT);
        (t0, ms(t0.elapsed()))
    } else {
        stop_for(&w.ctl, LONG)
    };
    let (_, line) = w
        .ctl
        .wait_for_from(mark, "safe stop (", Duration::from_secs(5));
    assert!(line.contains("ride-through bound of 50 ms"), "{line}");
    // Samples are back: the robot stands up from where it is and stands.
    let s = w
        .status
        .wait("standing again", Duration::from_secs(20), |s| {
            s.state == controller_state::STAND && s.sim_link == 1
        });
    assert!(one_more(&s), "{s:?}");
    assert!((s.pelvis_height - HIP).abs() < 0.03, "{s:?}");
    let v = samples.snapshot();
    assert!(fall(&v).is_none(), "fell: {:?}", fall(&v));
    let cmds = commands.snapshot();
    assert!(cmds.iter().all(|(_, c)| command_finite(c)));
    let hold = cmds
        .iter()
        .filter(|(t, c)| *t > stopped && c.mode == command_mode::HOLD)
        .count();
    assert!(hold > 0, "no stance-hold command after the stop");
    let held = v
        .iter()
        .filter(|(t, s)| *t > stopped && s.status & sensor_status::DAMPING_HOLD != 0)
        .count();
    let who = if stop_sim { "sim host" } else { "controller" };
    println!(
        "{who} stopped {lasted:.1} ms mid-walk: safe stop (link gap), {hold} stance-hold \
         commands, {held} samples in the sim host's hold; stands again: pelvis {:.3} m, \
         tilt {:.1} deg",
        s.pelvis_height,
        s.tilt.to_degrees()
    );
    if stop_sim {
        // The sim host was frozen with its robot: it never went limp.
        assert_eq!(held, 0);
    } else {
        // Past its command timeout (the same 50 ms) the sim host went into its hold.
        assert!(held > 0);
    }
    drop(commands);

    // `start` works again, and the robot walks without falling.
    let client = dmpwalk_runtime::ipc::OperatorClient::new(&w.prefix).unwrap();
    let mut r = ipc_schema::GaitRequest::zeroed();
    r.kind = ipc_schema::gait_request_kind::START;
    let reply = client.request(r, Duration::from_secs(5)).unwrap();
    assert_eq!(reply.accepted, 1, "{reply:?}");
    // WALK follows the start ramp. A stall of the loaded machine past the bound before then is
    // a further safe stop (counted; the robot stands up again): `start` is asked again only
    // when it stands, within the same bounded wait.
    let stops = w.status.latest().unwrap().safe_stops;
    support::start_walking(&w.prefix, &mut w.status, START);
    let s = w.status.latest().unwrap();
    if s.safe_stops > stops {
        println!(
            "{} further safe stop(s) of machine stalls before walking again",
            s.safe_stops - stops
        );
    }
    // Two more seconds of walk (or of whatever a stall of the loaded machine makes of it: a
    // further safe stop is counted and stands the robot up, which is no fall either).
    std::thread::sleep(Duration::from_secs(2));
    let v = samples.snapshot();
    assert!(fall(&v).is_none(), "fell: {:?}", fall(&v));
    w.ctl.signal(libc::SIGTERM);
    assert!(w.ctl.wait_exit(Duration::from_secs(5)).success());
}

#[test]
#[ignore = "realtime: a stall of the machine past the 50 ms bound (one of 377 ms was seen on the idle 2-core VM) turns the gap into a safe stop; `make test-ride-through` runs it"]
fn sim_host_stopped_30_ms_mid_walk_is_ridden_through() {
    short_stop_is_ridden_through("ride-sim", true);
}

#[test]
#[ignore = "realtime: a stall of the machine past the 50 ms bound (one of 377 ms was seen on the idle 2-core VM) turns the gap into a safe stop; `make test-ride-through` runs it"]
fn controller_stopped_30_ms_mid_walk_is_ridden_through() {
    short_stop_is_ridden_through("ride-ctl", false);
}

#[test]
#[ignore = "realtime: on the loaded 2-core VM its stalls past the 50 ms bound make further safe stops, so the walk after `start` may not last (the stand-up from mid-step no longer falls: tests/recovery.rs); `make test-ride-through` runs it"]
fn sim_host_stopped_300_ms_is_a_safe_stop_then_start_walks_again() {
    long_stop_is_a_safe_stop_then_start_walks_again("safestop-sim", true);
}

#[test]
#[ignore = "realtime: on the loaded 2-core VM its stalls past the 50 ms bound make further safe stops, so the walk after `start` may not last (the stand-up from mid-step no longer falls: tests/recovery.rs); `make test-ride-through` runs it"]
fn controller_stopped_300_ms_is_a_safe_stop_then_start_walks_again() {
    long_stop_is_a_safe_stop_then_start_walks_again("safestop-ctl", false);
}
