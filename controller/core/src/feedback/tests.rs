//! The feedback terms on a kinematic walk: the walker's targets turned into measured joints by
//! the leg IK (a perfect servo), so that "measured" equals "what the pattern implies" unless a
//! test disturbs it.

use nalgebra::{UnitQuaternion, Vector3};

use ipc_schema::{SensorSample, LEG_JOINTS};

use super::*;
use crate::dmp::{DmpParams, PeriodSpec, Provenance};
use crate::gait::learned::{learn_gait, LearnedGait};
use crate::gait::pattern::{GaitParameters, ReferencePattern};
use crate::gait::task::TaskRequest;
use crate::ik::{FootTarget, FootVelocity};
use crate::leg::Leg;
use crate::walk::{WalkTiming, Walker};

fn robot() -> RobotModel {
    RobotModel::from_toml_str(
        include_str!("../../../../configs/robot.toml"),
        "configs/robot.toml",
    )
    .unwrap()
}

/// A walker at hip height 0.56 m with the robot's step width, walking at full amplitude.
fn walking(robot: &RobotModel) -> Walker {
    let params = GaitParameters {
        com_height: 0.56 + robot.com_height_above_hip(0.56),
        ..GaitParameters::PROTOTYPE
    };
    let demo = ReferencePattern::new(params)
        .unwrap()
        .sample(1000.0, 1)
        .unwrap();
    let learned = learn_gait(
        &demo,
        &DmpParams::default(),
        PeriodSpec::SinglePeriod,
        Provenance::default(),
    )
    .unwrap();
    let model = LearnedGait::new(learned, robot.com_height_above_hip(0.56)).unwrap();
    let timing = WalkTiming {
        start_steps: 1.0,
        stop_steps: 1.0,
        omega_time_constant: 0.3,
    };
    let mut w = Walker::new(&model, timing, TaskRequest::of(model.base()), 0.0).unwrap();
    w.set_coupling(true);
    w.start().unwrap();
    while !w.walking_fully() {
        w.tick(1e-3).unwrap();
    }
    w
}

/// The sample a perfect servo gives for the walker's current targets: joints by IK, joint rates
/// by the IK's differences, the pelvis at `attitude`, both soles loaded as the pattern says.
fn sample_of(w: &Walker, kin: &LegKinematics, attitude: UnitQuaternion<f64>) -> SensorSample {
    let mut s = SensorSample::zeroed();
    let f = w.feet();
    for side in Leg::BOTH {
        let i = side.index();
        let target = FootTarget::flat(f.position[side]);
        let q = kin.ik(side, &target).q;
        let velocity = FootVelocity {
            linear: f.velocity[side],
            yaw_rate: 0.0,
        };
        let (qd, _) = kin.joint_velocities(side, &target, &velocity, 1e-3);
        let o = side.joint_offset();
        s.q[o..o + LEG_JOINTS].copy_from_slice(&q);
        s.qd[o..o + LEG_JOINTS].copy_from_slice(&qd);
        let stance = w.leg_phase(i) >= w.swing_span();
        s.foot_force[i] = if stance { 480.0 } else { 0.0 };
    }
    let q = attitude.quaternion();
    s.pelvis_orientation = [q.w, q.i, q.j, q.k];
    s
}

#[test]
fn an_upright_pelvis_and_its_soles() {
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let w = walking(&robot);
    let s = sample_of(&w, &kin, UnitQuaternion::identity());
    let e = BodyEstimate::of(&s, &kin);
    assert_eq!((e.roll, e.pitch), (0.0, 0.0));
    let f = w.feet();
    for leg in 0..2 {
        let p = Vector3::from(f.position[Leg::BOTH[leg]]);
        assert!(
            (e.sole[leg] - p).norm() < 1e-9,
            "{leg}: {:?} vs {p:?}",
            e.sole[leg]
        );
        // The legs' own motion: the DMPs' velocity, to the accuracy of the IK's joint rates
        // for it (a central difference over the 1 ms period, O(dt²)).
        let v = Vector3::from(f.velocity[Leg::BOTH[leg]]);
        assert!(
            (e.sole_velocity[leg] - v).norm() < 1e-6,
            "{leg}: {:?} vs {v:?}",
            e.sole_velocity[leg]
        );
        assert!((e.foot[leg] * Vector3::z() - Vector3::z()).norm() < 1e-9);
    }
}

#[test]
fn the_tilt_is_the_imus_without_its_yaw() {
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let w = walking(&robot);
    let attitude = UnitQuaternion::from_euler_angles(0.03, 0.1, 0.7);
    let e = BodyEstimate::of(&sample_of(&w, &kin, attitude), &kin);
    assert!((e.roll - 0.03).abs() < 1e-12 && (e.pitch - 0.1).abs() < 1e-12);
    let (_, _, yaw) = e.tilt.euler_angles();
    assert!(yaw.abs() < 1e-12);
}

#[test]
fn the_unperturbed_pattern_has_no_dcm_error_and_a_lean_has_one() {
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let w = walking(&robot);
    let com = robot.com_height_above_hip(0.56);
    let z_c = 0.56 + com;
    let p = placement::Placement::new(com, (GRAVITY / z_c).sqrt());
    let stance = if w.leg_phase(0) < w.swing_span() {
        1
    } else {
        0
    };
    let upright = BodyEstimate::of(&sample_of(&w, &kin, UnitQuaternion::identity()), &kin);
    let e = p.error(&upright, &w, stance);
    assert!(e.norm() < 1e-5, "{e:?}");
    // Leaning forward by θ about the stance sole moves the centre of mass forward by about
    // its height above the sole times θ.
    let theta = 0.05;
    let lean = UnitQuaternion::from_euler_angles(0.0, theta, 0.0);
    let leaning = BodyEstimate::of(&sample_of(&w, &kin, lean), &kin);
    let e = p.error(&leaning, &w, stance);
    assert!(
        (e.x - z_c * theta).abs() < 0.01 * z_c * theta + 0.004,
        "{e:?}"
    );
    assert!(e.y.abs() < 2e-3, "{e:?}");
    // Falling forward at θ̇ adds the pendulum's velocity term: z_c·θ̇/ω₀.
    let mut s = sample_of(&w, &kin, UnitQuaternion::identity());
    s.imu_angular_velocity = [0.0, 0.2, 0.0];
    let falling = BodyEstimate::of(&s, &kin);
    let e = p.error(&falling, &w, stance);
    let omega0 = (GRAVITY / z_c).sqrt();
    assert!(
        (e.x - 0.2 * z_c / omega0).abs() < 0.2 * 0.2 * z_c / omega0,
        "{e:?}"
    );
}

#[test]
fn placement_shifts_the_swing_goal_once_per_step_within_its_bounds() {
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let mut w = walking(&robot);
    let cfg = PlacementConfig {
        enabled: true,
        gain: [1.0, 1.0],
        sample_share: 0.5,
        bias: [0.0; 2],
        dead_band: 0.002,
        max_shift: [0.05, 0.04],
        max_inward: 0.01,
    };
    let com = robot.com_height_above_hip(0.56);
    let mut p = placement::Placement::new(com, (GRAVITY / (0.56 + com)).sqrt());
    // Lean forward and to the left (roll < 0: the left side down) throughout: every swing foot
    // goes forward and left.
    let lean = UnitQuaternion::from_euler_angles(-0.03, 0.03, 0.0);
    let mut changes = [0; 2];
    let mut last = p.offsets();
    for _ in 0..3000 {
        let e = BodyEstimate::of(&sample_of(&w, &kin, lean), &kin);
        p.tick(&cfg, &e, &mut w);
        for leg in 0..2 {
            if p.offsets()[leg] != last[leg] {
                // Only in that leg's swing, once it has gone `sample_share` of its way.
                let share = w.leg_phase(leg) / w.swing_span();
                assert!((cfg.sample_share..1.0).contains(&share), "{leg}: {share}");
                changes[leg] += 1;
            }
        }
        last = p.offsets();
        w.tick(1e-3).unwrap();
    }
    // Three seconds at 0.7 s a step: at most one shift per swing, two or three swings a foot.
    assert!(changes.iter().all(|&c| (1..=3).contains(&c)), "{changes:?}");
    for leg in 0..2 {
        assert_eq!(last[leg][0], cfg.max_shift[0], "{last:?}");
    }
    // To the left: outward for the left foot (up to max_shift), inward for the right (up to
    // max_inward).
    assert_eq!(last[0][1], cfg.max_shift[1], "{last:?}");
    assert_eq!(last[1][1], cfg.max_inward, "{last:?}");
}

#[test]
fn attitude_turns_the_loaded_ankle_and_levels_the_swing_foot() {
    let cfg = AttitudeConfig {
        enabled: true,
        ankle_kp: [1.0, 2.0],
        ankle_kd: [0.0, 0.0],
        hip_kp: [0.5, 0.5],
        hip_kd: [0.0, 0.0],
        tilt_dead_band: 0.02,
        rate_dead_band: 0.3,
        swing_level: 1.0,
        max_correction: 0.3,
        heading: 0.0,
        heading_time_constant: 0.2,
    };
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let w = walking(&robot);
    let pitch = 0.06;
    let s = sample_of(&w, &kin, UnitQuaternion::from_euler_angles(0.0, pitch, 0.0));
    let e = BodyEstimate::of(&s, &kin);
    let mut a = attitude::Attitude::default();
    let mut feet = w.feet();
    let before = w.feet();
    let load = [1.0, 0.0];
    let dq = a.tick(&cfg, &e, load, &mut feet, 1e-3);
    // Stance (left, loaded): k·(θ − dead band) at the ankle and the hip, nothing in roll.
    let excess = pitch - cfg.tilt_dead_band;
    assert!((dq[0][leg_joint::ANKLE_PITCH] - 2.0 * excess).abs() < 1e-12);
    assert!((dq[0][leg_joint::HIP_PITCH] - 0.5 * excess).abs() < 1e-12);
    assert_eq!(dq[0][leg_joint::ANKLE_ROLL], 0.0);
    assert_eq!(feet.position[Leg::Left], before.position[Leg::Left]);
    // Swing (right): the foot tilted back by the whole tilt, its target turned into the pelvis
    // frame, so that the pelvis' tilt puts it where the pattern meant it.
    assert!((dq[1][leg_joint::ANKLE_PITCH] + pitch).abs() < 1e-12);
    let back = e.tilt * Vector3::from(feet.position[Leg::Right]);
    assert!((back - Vector3::from(before.position[Leg::Right])).norm() < 1e-12);
}

#[test]
fn phase_resets_part_of_a_touchdowns_error_and_keeps_the_legs_apart() {
    let cfg = PhaseConfig {
        enabled: true,
        reset_gain: [0.5, 0.5],
        dead_band: 0.0,
        frequency_gain: 0.5,
        max_frequency_change: 0.1,
        window: 0.6,
    };
    let robot = robot();
    let mut w = walking(&robot);
    // Run to 0.3 rad before the left foot's planned touchdown.
    while (w.leg_phase(0) - (w.swing_span() - 0.3)).abs() > 2e-3 {
        w.tick(1e-3).unwrap();
    }
    let mut ph = phase::Phase::default();
    let mut s = SensorSample::zeroed();
    ph.tick(&cfg, &s, &mut w);
    let before = w.leg_phase(0);
    s.touchdown_count[0] += 1;
    ph.tick(&cfg, &s, &mut w);
    let delta = w.swing_span() - before;
    assert!((w.leg_phase(0) - (before + 0.5 * delta)).abs() < 1e-12);
    let apart = (w.leg_phase(1) - w.leg_phase(0)).rem_euclid(core::f64::consts::TAU);
    assert!((apart - core::f64::consts::PI).abs() < 1e-12);
    // The step came early: faster, by the averaged frequency error, within the bound.
    let expected = 0.5 * w.nominal_omega() * delta / core::f64::consts::PI;
    assert!((ph.omega_offset() - expected).abs() < 1e-12);
    // A touchdown far from the planned one (a stumble in mid-swing) moves nothing.
    while (w.leg_phase(1) - 0.5).abs() > 2e-3 {
        w.tick(1e-3).unwrap();
    }
    let at = w.leg_phase(1);
    s.touchdown_count[1] += 1;
    ph.tick(&cfg, &s, &mut w);
    assert_eq!(w.leg_phase(1), at);
}

#[test]
fn the_contact_is_where_the_sole_meets_the_ground() {
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let w = walking(&robot);
    let g = ground::Ground::new(&robot.geometry, 0.6);
    let cfg = GroundConfig {
        enabled: true,
        min_corner_force: 50.0,
        conform: 0.0,
        conform_time_constant: 0.05,
        max_conform: 0.3,
        still_rate: 0.2,
        fall_rate: 0.3,
        edge_band: 0.03,
        toe_edge: 0.075,
        slope: 0.0,
        slope_time_constant: 0.3,
        slope_dead_band: 0.03,
        slope_lean: 0.0,
        rim_lift: 0.02,
        hold_from: 0.012,
        tip_pitch: 0.06,
        tip_time_share: 1.0,
        search_time_share: 1.0,
    };
    let flat = sample_of(&w, &kin, UnitQuaternion::identity());
    let e = BodyEstimate::of(&flat, &kin);
    let h = g.contact_heights(&cfg, &e, &flat);
    for leg in 0..2 {
        assert!((h[leg] - e.sole[leg].z).abs() < 1e-12);
    }
    // Pitched toe-down by 0.1 rad (the pelvis, the sole with it) and unloaded: the toe is the
    // lowest point, foot_centre_x + foot_length/2 ahead of the reference point.
    let tilted = sample_of(&w, &kin, UnitQuaternion::from_euler_angles(0.0, 0.1, 0.0));
    let e = BodyEstimate::of(&tilted, &kin);
    let geo = &robot.geometry;
    let toe = geo.foot_centre_x + 0.5 * geo.foot_length;
    let h = g.contact_heights(&cfg, &e, &tilted);
    assert!((h[1] - (e.sole[1].z - toe * 0.1f64.sin())).abs() < 1e-9);
    // Loaded at the heel only: the centre of pressure, on the heel's edge.
    let mut heel = tilted;
    heel.foot_corner_force[4..8].copy_from_slice(&[0.0, 0.0, 200.0, 200.0]);
    let heel_x = geo.foot_centre_x - 0.5 * geo.foot_length;
    let h = g.contact_heights(&cfg, &e, &heel);
    assert!((h[1] - (e.sole[1].z - heel_x * 0.1f64.sin())).abs() < 1e-9);
}

#[test]
fn the_defaults_of_off_are_within_range_and_a_bad_gain_is_named() {
    assert_eq!(FeedbackConfig::OFF.check(), Ok(()));
    assert!(!FeedbackConfig::OFF.any());
    let mut c = FeedbackConfig::OFF;
    c.placement.gain[1] = 7.0;
    let e = c.check().unwrap_err();
    assert_eq!(
        (e.field, e.value, e.lo, e.hi),
        ("placement.gain[1]", 7.0, 0.0, 3.0)
    );
    let mut c = FeedbackConfig::OFF;
    c.attitude.swing_level = f64::NAN;
    assert_eq!(c.check().unwrap_err().field, "attitude.swing_level");
}

/// The ground term's values as `configs/walk_feedback.toml` has them.
fn ground_config() -> GroundConfig {
    GroundConfig {
        enabled: true,
        min_corner_force: 50.0,
        conform: 1.0,
        conform_time_constant: 0.05,
        max_conform: 0.3,
        still_rate: 0.2,
        fall_rate: 0.3,
        edge_band: 0.03,
        toe_edge: 0.11,
        slope: 1.0,
        slope_time_constant: 0.3,
        slope_dead_band: 0.03,
        slope_lean: 0.0,
        rim_lift: 0.025,
        hold_from: 0.012,
        tip_pitch: 0.06,
        tip_time_share: 1.0,
        search_time_share: 1.0,
    }
}

/// Both feet flat in the pelvis frame at `x` (m, `[left, right]`) and the same height, loaded
/// with `force` (N) each spread evenly over the sole's corners, the pelvis pitched by `pitch`.
fn standing_sample(kin: &LegKinematics, x: [f64; 2], force: [f64; 2], pitch: f64) -> SensorSample {
    let mut s = SensorSample::zeroed();
    for side in Leg::BOTH {
        let i = side.index();
        let y = if i == 0 { 0.09 } else { -0.09 };
        let q = kin.ik(side, &FootTarget::flat([x[i], y, -0.53])).q;
        let o = side.joint_offset();
        s.q[o..o + LEG_JOINTS].copy_from_slice(&q);
        s.foot_force[i] = force[i];
        s.foot_corner_force[4 * i..4 * i + 4].copy_from_slice(&[0.25 * force[i]; 4]);
    }
    let q = UnitQuaternion::from_euler_angles(0.0, pitch, 0.0);
    let q = q.quaternion();
    s.pelvis_orientation = [q.w, q.i, q.j, q.k];
    s
}

#[test]
fn a_measured_slope_is_followed_by_shearing_the_targets_and_levelling_the_heights() {
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    let cfg = ground_config();
    let mut g = ground::Ground::new(&robot.geometry, 0.6);
    // 0.08 rad down the heading (beyond twice the dead band: followed whole). The soles lie on
    // it (the pelvis pitched with them); the left one still and carrying the body.
    let theta = 0.08;
    let single = standing_sample(&kin, [0.0, -0.1], [480.0, 0.0], theta);
    let e = BodyEstimate::of(&single, &kin);
    let contacts = g.sole_contacts(&single);
    for _ in 0..3000 {
        g.slope_tick(&cfg, &e, [1.0, 0.0], &contacts, 1e-3);
    }
    assert!((g.expected_slope(&cfg) - theta).abs() < 1e-3);
    let rise = g.rise(&cfg);
    assert!((rise + theta.tan()).abs() < 1e-3);
    // A foot 0.1 m ahead of the hip is held lower by the rise there, one behind higher.
    let mut feet = FeetTargets::default();
    feet.position[Leg::Left] = [0.1, 0.09, -0.5];
    feet.position[Leg::Right] = [-0.1, -0.09, -0.5];
    feet.velocity[Leg::Right] = [-0.3, 0.0, 0.0];
    g.shear(&cfg, &mut feet);
    assert!((feet.position[Leg::Left][2] - (-0.5 + 0.1 * rise)).abs() < 1e-12);
    assert!((feet.position[Leg::Right][2] - (-0.5 - 0.1 * rise)).abs() < 1e-12);
    assert!((feet.velocity[Leg::Right][2] - (-0.3 * rise)).abs() < 1e-12);
    // Both soles on the slope 0.2 m apart: their gravity-aligned heights differ by the slope's
    // drop, the levelled ones the adaptation gets agree (the slope is no step for it).
    let double = standing_sample(&kin, [0.1, -0.1], [240.0, 240.0], theta);
    let e = BodyEstimate::of(&double, &kin);
    let level = g.contact_heights(&cfg, &e, &double);
    assert!((level[0] - level[1]).abs() < 1e-5, "{level:?}");
    let plain = ground::Ground::new(&robot.geometry, 0.6).contact_heights(&cfg, &e, &double);
    assert!(
        ((plain[1] - plain[0]) - 0.2 * theta.sin()).abs() < 2e-3,
        "{plain:?}"
    );
    // Within the dead band: level, nothing moves.
    let mut g = ground::Ground::new(&robot.geometry, 0.6);
    let gentle = standing_sample(&kin, [0.0, -0.1], [480.0, 0.0], 0.02);
    let e = BodyEstimate::of(&gentle, &kin);
    let contacts = g.sole_contacts(&gentle);
    for _ in 0..3000 {
        g.slope_tick(&cfg, &e, [1.0, 0.0], &contacts, 1e-3);
    }
    assert_eq!(g.rise(&cfg), 0.0);
    let before = feet;
    g.shear(&cfg, &mut feet);
    assert_eq!(feet, before);
}

/// A level body standing on its left sole, that sole at attitude `foot` turning at `foot_rate`
/// (the right sole level and still).
fn on_left_sole(foot: nalgebra::Rotation3<f64>, foot_rate: Vector3<f64>) -> BodyEstimate {
    BodyEstimate {
        tilt: nalgebra::Rotation3::identity(),
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
        rate: Vector3::zeros(),
        sole: [
            Vector3::new(0.0, 0.09, -0.53),
            Vector3::new(0.0, -0.09, -0.53),
        ],
        sole_velocity: [Vector3::zeros(); 2],
        foot: [foot, nalgebra::Rotation3::identity()],
        foot_rate: [foot_rate, Vector3::zeros()],
        foot_tilt: [estimate::sole_tilt(&foot), [0.0; 2]],
    }
}

/// The ankle corrections after `ticks` ms of a fresh ground term with the left sole carrying
/// the body (480 N) at centre of pressure `cop` (sole frame, m) and the right sole unloaded.
fn conformed(
    robot: &RobotModel,
    cfg: &GroundConfig,
    e: &BodyEstimate,
    cop: [f64; 2],
    ticks: usize,
) -> [[f64; 2]; 2] {
    let contact = [
        ground::SoleContact { force: 480.0, cop },
        ground::SoleContact::default(),
    ];
    let mut g = ground::Ground::new(&robot.geometry, 0.6);
    let mut c = [[0.0; 2]; 2];
    for _ in 0..ticks {
        c = g.conform_tick(cfg, e, [1.0, 0.0], &contact, 1e-3);
    }
    c
}

#[test]
fn a_sole_whose_unloaded_end_falls_is_followed_and_a_tipping_body_is_not() {
    let robot = robot();
    let cfg = ground_config();
    let estimate = |pitch_rate: f64| {
        on_left_sole(
            nalgebra::Rotation3::identity(),
            Vector3::new(0.0, pitch_rate, 0.0),
        )
    };
    // The load on a nosing ahead of the sole's middle (+2 cm), the heel turning down at
    // 0.5 rad/s: no ground under the heel; the ankle turns with the sole.
    let e = estimate(-0.5);
    let c = conformed(&robot, &cfg, &e, [0.04, 0.0], 100);
    assert!((c[0][1] - (-0.05)).abs() < 1e-9, "{c:?}");
    // The same turn with the load on the heel (the body tipping back over it, the toe
    // rising): held.
    let c = conformed(&robot, &cfg, &e, [-0.07, 0.0], 100);
    assert_eq!(c[0][1], 0.0);
    // The load on a nosing under the sole's middle (its x = +2 cm), the toe turning down:
    // no ground under the toe; followed.
    let e = estimate(0.5);
    let c = conformed(&robot, &cfg, &e, [0.02, 0.0], 100);
    assert!((c[0][1] - 0.05).abs() < 1e-9, "{c:?}");
    // The same turn with the load at the toe's rim (the body tipping forward over it, the
    // heel rising): held.
    let c = conformed(&robot, &cfg, &e, [0.12, 0.0], 100);
    assert_eq!(c[0][1], 0.0);
    // Slower than fall_rate from the start: not taken for a fall.
    let e = estimate(-0.25);
    let c = conformed(&robot, &cfg, &e, [0.04, 0.0], 100);
    assert_eq!(c[0][1], 0.0);
}

#[test]
fn a_still_sole_lying_tilted_is_conformed_to_and_one_standing_on_its_rim_is_not() {
    let robot = robot();
    let cfg = ground_config();
    // The left sole still, rolled 0.05 rad (its right side down), carrying the body.
    let roll = 0.05;
    let e = on_left_sole(
        nalgebra::Rotation3::from_euler_angles(roll, 0.0, 0.0),
        Vector3::zeros(),
    );
    // The load in the sole's middle: it lies on tilted ground; the ankle takes the tilt.
    let c = conformed(&robot, &cfg, &e, [0.02, 0.0], 1000);
    assert!((c[0][0] - roll).abs() < 1e-6, "{c:?}");
    // The load at the lowered (right) rim: the sole stands on it, tipped by the body leaning
    // over it; the ankle keeps pushing it flat.
    let c = conformed(&robot, &cfg, &e, [0.02, -0.05], 1000);
    assert_eq!(c[0][0], 0.0);
    // The load at the raised rim is no pivot of this tilt: conformed to.
    let c = conformed(&robot, &cfg, &e, [0.02, 0.05], 1000);
    assert!((c[0][0] - roll).abs() < 1e-6, "{c:?}");
}

#[test]
fn a_config_describes_the_terms_it_switches_on() {
    assert_eq!(
        FeedbackConfig::OFF.describe(),
        "open loop, no balance feedback"
    );
    let mut cfg = FeedbackConfig::OFF;
    cfg.ground.enabled = true;
    cfg.attitude.enabled = true;
    assert_eq!(cfg.enabled_terms(), ["attitude", "ground"]);
    assert_eq!(cfg.describe(), "balance feedback on: attitude, ground");
}

#[test]
fn a_stance_sole_tipping_back_over_a_rim_is_told_apart() {
    let robot = robot();
    let cfg = ground_config();
    let g = ground::Ground::new(&robot.geometry, 0.6);
    // The left sole turned toe up by `a` (rad; negative: toe down).
    let toe_up = |a: f64| {
        on_left_sole(
            nalgebra::Rotation3::from_euler_angles(0.0, -a, 0.0),
            Vector3::zeros(),
        )
    };
    // The left sole carrying the body with its centre of pressure at x (sole frame, m).
    let at = |x: f64| {
        [
            ground::SoleContact {
                force: 480.0,
                cop: [x, 0.0],
            },
            ground::SoleContact::default(),
        ]
    };
    let alone = [1.0, 0.0];
    // Toe up by 0.1 rad with the load on the heel's rim (heel x -0.09, band 0.03): tipping back.
    assert!(g.tipping_back(&cfg, &toe_up(0.1), alone, &at(-0.08)));
    // Not: toe up by less than tip_pitch, the load under the middle, toe down, or the sole
    // carrying less than half the weight.
    assert!(!g.tipping_back(&cfg, &toe_up(0.04), alone, &at(-0.08)));
    assert!(!g.tipping_back(&cfg, &toe_up(0.1), alone, &at(0.0)));
    assert!(!g.tipping_back(&cfg, &toe_up(-0.1), alone, &at(-0.08)));
    assert!(!g.tipping_back(&cfg, &toe_up(0.1), [0.4, 0.6], &at(-0.08)));
}

#[test]
fn a_foot_searching_for_lower_ground_runs_the_walks_time_at_its_share() {
    use crate::leg::PerLeg;
    use crate::walk::{ContactInput, HOLD_FROM, TEST_ADAPTATION};
    let robot = robot();
    let kin = LegKinematics::new(&robot);
    // Walks until the left foot, lifted and never set down again, has searched past max_depth
    // (a safe stop); returns the ticks it searched for.
    let searched_at = |share: f64| {
        let mut w = walking(&robot);
        w.set_adaptation(Some(TEST_ADAPTATION));
        let config = FeedbackConfig {
            ground: GroundConfig {
                search_time_share: share,
                ..ground_config()
            },
            ..FeedbackConfig::OFF
        };
        let mut fb = Feedback::new(config, &robot, 0.56);
        let mut searched = 0;
        for _ in 0..3000 {
            let s = sample_of(&w, &kin, UnitQuaternion::identity());
            let z = w.feet().position.map(|p| p[2]);
            let contacts = ContactInput {
                touchdowns: PerLeg::splat(0),
                contact: PerLeg::from_fn(|leg| {
                    leg == Leg::Right && w.leg_phase(1) >= w.swing_span()
                }),
                sole_height: z,
                hold_lift: PerLeg::splat(0.0),
                hold_from: HOLD_FROM,
            };
            w.observe_contacts(&contacts, 1e-3);
            let e = fb.estimate(&s, &kin);
            let time_share = fb.before_walk(&e, &s, &mut w, 1e-3);
            let searching = w.searching();
            assert_eq!(time_share, if searching { share } else { 1.0 });
            searched += usize::from(searching);
            w.tick(1e-3 * time_share).unwrap();
        }
        assert!(w.safe_stop());
        searched
    };
    // The search down to max_depth at the descent speed: 0.4 s of real time, whatever the share.
    for share in [1.0, 1.5] {
        let searched = searched_at(share);
        assert!(
            (searched as i64 - 400).abs() <= 2,
            "{share}: {searched} ticks"
        );
    }
}
