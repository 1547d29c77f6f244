//! Gait and servo defaults that fit a robot (issue 18.4), for a controller config of a robot
//! other than the built-in one (`dmpwalk robot defaults --robot FILE` prints them as TOML to
//! paste into `[stance]`, `[gains]` and `[gait]`; every value stays a config field, so the
//! config overrides any of them).
//!
//! The rules scale the built-in robot's tuned walk (`configs/walk.toml`: leg L₀ = 0.67 m from
//! hip to sole, 49 kg) by the robot's own numbers:
//! - lengths (hip height, step length, clearance and their operator limits) by the leg length
//!   ratio s = L / L₀, L = [`RobotModel::straight_leg_hip_height`] (an imported robot's hip
//!   height adds how far its hip centres lie below its pelvis origin);
//! - the step width is the distance between the hips (feet below the hips);
//! - times (step period and its limits) by the linear inverted pendulum's time scale
//!   √(z_c / z_c₀), z_c the centre-of-mass height above the soles at the default hip height
//!   ([`RobotModel::com_height_above_hip`]); speeds by s / √(z_c / z_c₀) (equal Froude number);
//! - servo stiffness by weight × lever, kp = kp₀ · (M·L)/(M₀·L₀), and damping keeps the built-in
//!   kd = kp/50 s ratio scaled by the same time scale.
//!
//! The built-in robot gets the built-in walk's numbers back (a test checks it).

use crate::robot::RobotModel;

/// The built-in robot's leg length, hip to sole (m).
const L0: f64 = 0.67;
/// The built-in robot's mass (kg).
const M0: f64 = 49.0;
/// The built-in walk: hip height, step length, clearance (m) and step period (s).
const HIP_HEIGHT0: f64 = 0.56;
const STEP_LENGTH0: f64 = 0.20;
const CLEARANCE0: f64 = 0.04;
const STEP_PERIOD0: f64 = 0.70;
/// The built-in walk's operator limits.
const STEP_LENGTH_LIMITS0: [f64; 2] = [0.05, 0.30];
const SPEED_LIMITS0: [f64; 2] = [0.05, 0.50];
const CLEARANCE_LIMITS0: [f64; 2] = [0.01, 0.07];
const HIP_HEIGHT_LIMITS0: [f64; 2] = [0.52, 0.60];
const STEP_PERIOD_LIMITS0: [f64; 2] = [0.45, 1.20];
/// The built-in servo stiffness per leg joint (N·m/rad) and kd/kp (s).
const KP0: [f64; 6] = [2000.0, 4000.0, 4000.0, 4000.0, 4000.0, 4000.0];
const KD_OVER_KP0: f64 = 1.0 / 50.0;

/// Defaults for one robot (see the module doc for the rules).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaitDefaults {
    /// `[stance] hip_height` (m).
    pub hip_height: f64,
    /// `[stance] step_width` (m).
    pub step_width: f64,
    /// `[gait] demo_step_length` and `[gait.target] step_length` (m).
    pub step_length: f64,
    /// `[gait] demo_step_period` (s).
    pub step_period: f64,
    /// `[gait] demo_clearance` and `[gait.target] clearance` (m).
    pub clearance: f64,
    /// `[gait.target] speed` (m/s): step length over period.
    pub speed: f64,
    /// `[gait.limits] step_length`.
    pub step_length_limits: [f64; 2],
    /// `[gait.limits] speed`.
    pub speed_limits: [f64; 2],
    /// `[gait.limits] clearance`.
    pub clearance_limits: [f64; 2],
    /// `[gait.limits] hip_height`.
    pub hip_height_limits: [f64; 2],
    /// `[gait.limits] step_period`.
    pub step_period_limits: [f64; 2],
    /// `[gains] kp` per leg joint (N·m/rad).
    pub kp: [f64; 6],
    /// `[gains] kd` per leg joint (N·m·s/rad).
    pub kd: [f64; 6],
}

/// How far the hip centres lie below the pelvis origin (m): 0 for the built-in robot, the mean
/// hip pitch anchor depth of an imported one.
fn hip_drop(robot: &RobotModel) -> f64 {
    use crate::robot::leg_joint::HIP_PITCH;
    match &robot.chain {
        None => 0.0,
        Some(c) => {
            -0.5 * (c.left.joints[HIP_PITCH].anchor[2] + c.right.joints[HIP_PITCH].anchor[2])
        }
    }
}

/// The centre-of-mass height above the soles with the hips `hip_height` above them (the
/// LIPM's z_c).
fn zc(robot: &RobotModel, hip_height: f64) -> f64 {
    hip_height + robot.com_height_above_hip(hip_height)
}

impl GaitDefaults {
    /// The defaults for `robot`.
    pub fn for_robot(robot: &RobotModel) -> Self {
        let leg = robot.straight_leg_hip_height();
        let s = leg / L0;
        // An imported robot's pelvis origin (its pelvis body's) may sit above the hip centres:
        // the stance's hip height is the pelvis origin's, the leg's share is scaled.
        let drop = hip_drop(robot);
        let hip_height = HIP_HEIGHT0 * s + drop;
        let time = (zc(robot, hip_height - drop) / ZC0).sqrt();
        let scale = |v: [f64; 2], k: f64| [v[0] * k, v[1] * k];
        let step_length = STEP_LENGTH0 * s;
        let step_period = STEP_PERIOD0 * time;
        let stiffness = robot.total_mass() * leg / (M0 * L0);
        let kp = KP0.map(|k| k * stiffness);
        Self {
            hip_height,
            step_width: 2.0 * robot.geometry.hip_offset_y,
            step_length,
            step_period,
            clearance: CLEARANCE0 * s,
            speed: step_length / step_period,
            step_length_limits: scale(STEP_LENGTH_LIMITS0, s),
            speed_limits: scale(SPEED_LIMITS0, s / time),
            clearance_limits: scale(CLEARANCE_LIMITS0, s),
            hip_height_limits: [
                HIP_HEIGHT_LIMITS0[0] * s + drop,
                HIP_HEIGHT_LIMITS0[1] * s + drop,
            ],
            step_period_limits: scale(STEP_PERIOD_LIMITS0, time),
            kp,
            kd: kp.map(|k| k * KD_OVER_KP0 * time),
        }
    }

    /// The defaults as TOML fragments of a controller config's sections.
    pub fn to_toml(&self) -> String {
        let f = |x: f64| format!("{:.4}", x);
        let pair = |v: [f64; 2]| format!("[{}, {}]", f(v[0]), f(v[1]));
        let list = |v: [f64; 6]| {
            let items: Vec<String> = v.iter().map(|x| format!("{x:.1}")).collect();
            format!("[{}]", items.join(", "))
        };
        format!(
            "# Defaults scaled from the built-in walk (dmpwalk_core::gait::defaults); paste into the\n\
             # controller config and adjust.\n\
             [stance]\nhip_height = {}\nstep_width = {}\n\n\
             [gains]    # hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll\nkp = {}\nkd = {}\n\n\
             [gait]\ndemo_step_length = {}\ndemo_step_period = {}\ndemo_clearance = {}\n\n\
             [gait.target]\nstep_length = {}\nspeed = {}\nclearance = {}\n\n\
             [gait.limits]\nstep_length = {}\nspeed = {}\nclearance = {}\nhip_height = {}\nstep_period = {}\n",
            f(self.hip_height),
            f(self.step_width),
            list(self.kp),
            list(self.kd),
            f(self.step_length),
            f(self.step_period),
            f(self.clearance),
            f(self.step_length),
            f(self.speed),
            f(self.clearance),
            pair(self.step_length_limits),
            pair(self.speed_limits),
            pair(self.clearance_limits),
            pair(self.hip_height_limits),
            pair(self.step_period_limits),
        )
    }
}

/// The built-in robot's z_c at its 0.56 m hip height (m): `configs/robot.toml` through
/// [`RobotModel::com_height_above_hip`] (a test recomputes it).
const ZC0: f64 = 0.573_724_489_795_918_4;

#[cfg(test)]
mod tests {
    use super::*;

    fn builtin() -> RobotModel {
        let text = include_str!("../../../../configs/robot.toml");
        RobotModel::from_toml_str(text, "configs/robot.toml").unwrap()
    }

    #[test]
    fn the_builtin_robot_gets_the_builtin_walk_back() {
        let robot = builtin();
        assert!(
            (zc(&robot, HIP_HEIGHT0) - ZC0).abs() < 1e-12,
            "{}",
            zc(&robot, HIP_HEIGHT0)
        );
        let d = GaitDefaults::for_robot(&robot);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
        assert!(close(d.hip_height, 0.56) && close(d.step_width, 0.18));
        assert!(close(d.step_length, 0.20) && close(d.step_period, 0.70));
        assert!(close(d.clearance, 0.04) && close(d.speed, 0.20 / 0.70));
        assert!(close(d.speed_limits[1], 0.50) && close(d.step_period_limits[0], 0.45));
        assert!(close(d.kp[0], 2000.0) && close(d.kd[1], 80.0));
    }

    #[test]
    fn a_small_robot_gets_a_smaller_slower_softer_gait() {
        let small = crate::import::testing::model(4, 0.004, 0.0);
        let (d, b) = (
            GaitDefaults::for_robot(&small),
            GaitDefaults::for_robot(&builtin()),
        );
        let s = small.straight_leg_hip_height() / L0;
        let drop = hip_drop(&small);
        assert!(drop > 0.0);
        assert!(((d.hip_height - drop) / b.hip_height - s).abs() < 1e-12);
        assert!(d.hip_height - drop < small.straight_leg_hip_height());
        assert!((d.step_width - 2.0 * small.geometry.hip_offset_y).abs() < 1e-12);
        // Shorter pendulum: shorter period, lower speed.
        assert!(d.step_period < b.step_period && d.speed < b.speed);
        // 3 kg on a 0.35 m leg against 49 kg on 0.67 m: about 3 % of the stiffness.
        let ratio = d.kp[1] / b.kp[1];
        assert!((ratio - 3.0 * small.straight_leg_hip_height() / (49.0 * 0.67)).abs() < 1e-12);
        let text = d.to_toml();
        let table: toml::Table = toml::from_str(&text).expect("the fragment is TOML");
        assert!(
            table["gait"]["limits"]["hip_height"]
                .as_array()
                .unwrap()
                .len()
                == 2
        );
        for (lo, hi, v) in [
            (d.hip_height_limits[0], d.hip_height_limits[1], d.hip_height),
            (
                d.step_length_limits[0],
                d.step_length_limits[1],
                d.step_length,
            ),
            (d.speed_limits[0], d.speed_limits[1], d.speed),
            (
                d.step_period_limits[0],
                d.step_period_limits[1],
                d.step_period,
            ),
        ] {
            assert!(lo <= v && v <= hi, "{v} not in [{lo}, {hi}]");
        }
    }
}
