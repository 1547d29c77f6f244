//! Balance feedback as coupling terms on the DMPs.
//!
//! The six learned primitives stay the source of the motion: each term only moves a DMP
//! parameter the paper already modulates (a goal g, the shared oscillator's phase φ and
//! frequency ω, the ground adaptation's g/r), or adds a small correction to the joint
//! setpoints of the targets the DMPs give. Every term is switched on its own in `[feedback]`;
//! with all of them off (or the section absent) the controller is the paper's open-loop walk,
//! bit for bit.
//!
//! The state comes from what a robot has: the IMU (orientation, angular rate), the measured
//! joints (leg kinematics of the stance foot) and the soles' contact sensors
//! ([`estimate::BodyEstimate`]); the simulator's ground-truth pelvis position and velocity are
//! never read.
//!
//! | term | measures | moves | module |
//! |---|---|---|---|
//! | foot placement | divergent component of motion ξ against the pattern's | swing foot's X, Y goals g, once per step | [`placement`] |
//! | torso attitude | pelvis tilt and rate (IMU) | stance ankle and hip setpoints; the swing foot's targets into the gravity-aligned frame | [`attitude`] |
//! | phase | touchdown events | φ (partial reset) and ω (adaptive frequency) of the one oscillator | [`phase`] |
//! | ground | sole corner loads (centre of pressure), foot attitude, the stance sole's slope | the height the impact-triggered g/r adaptation measures; the feet's height targets sheared along a measured slope; the ankles | [`ground`] |
//!
//! Everything per tick is allocation-free and a few hundred floating-point operations.

pub mod attitude;
pub mod estimate;
pub mod ground;
pub mod phase;
pub mod placement;

use ipc_schema::{SensorSample, LEG_JOINTS};

pub use attitude::AttitudeConfig;
pub use estimate::BodyEstimate;
pub use ground::GroundConfig;
pub use phase::PhaseConfig;
pub use placement::PlacementConfig;

use crate::ik::LegKinematics;
use crate::robot::{leg_joint, RobotModel};
use crate::walk::{FeetTargets, Walker};

/// Gravity (m/s²), for the pendulum's ω₀ = √(g/z_c): the gait's, one definition.
pub use crate::gait::pattern::GRAVITY;

/// Normal force below which the soles together count as unloaded (N): a robot in the air, or
/// sensors that say nothing; far above the contact sensors' noise.
const UNLOADED: f64 = 20.0;

/// The share of the body's weight each sole carries, `[left, right]`, from the normal forces;
/// with no load at all, the pattern's stance leg (1) and swing leg (0).
pub fn load_share(s: &SensorSample, walker: &Walker) -> [f64; 2] {
    let f = [s.foot_force[0].max(0.0), s.foot_force[1].max(0.0)];
    let total = f[0] + f[1];
    if total > UNLOADED {
        [f[0] / total, f[1] / total]
    } else {
        let swing = walker.swing_span();
        core::array::from_fn(|leg| {
            if walker.leg_phase(leg) < swing {
                0.0
            } else {
                1.0
            }
        })
    }
}

/// `[feedback]`: the four terms. Each sub-section is required when the section is present and
/// has its own `enabled`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedbackConfig {
    /// Foot placement from the divergent component of motion.
    pub placement: PlacementConfig,
    /// Torso attitude: hip and ankle strategy from the IMU.
    pub attitude: AttitudeConfig,
    /// Phase resetting and frequency adaptation at touchdown.
    pub phase: PhaseConfig,
    /// Touchdown handling wherever the sole lands (centre of pressure, foot attitude).
    pub ground: GroundConfig,
}

/// A config value out of its allowed range: what [`FeedbackConfig::check`] reports, for the
/// config loader to name with its file.
#[derive(Debug, Clone, PartialEq)]
pub struct RangeError {
    /// Dotted path of the field below `feedback.`.
    pub field: &'static str,
    /// The value found.
    pub value: f64,
    /// Allowed range.
    pub lo: f64,
    /// Allowed range.
    pub hi: f64,
    /// Its unit.
    pub unit: &'static str,
}

/// Checks `value` against `[lo, hi]`.
pub(crate) fn bounded(
    field: &'static str,
    value: f64,
    lo: f64,
    hi: f64,
    unit: &'static str,
) -> Result<(), RangeError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(RangeError {
            field,
            value,
            lo,
            hi,
            unit,
        })
    }
}

impl FeedbackConfig {
    /// Every term off.
    pub const OFF: Self = Self {
        placement: PlacementConfig::OFF,
        attitude: AttitudeConfig::OFF,
        phase: PhaseConfig::OFF,
        ground: GroundConfig::OFF,
    };

    /// Whether any term is on.
    pub fn any(&self) -> bool {
        self.placement.enabled || self.attitude.enabled || self.phase.enabled || self.ground.enabled
    }

    /// The terms that are on, by their `[feedback]` sub-section names (empty: open loop).
    pub fn enabled_terms(&self) -> Vec<&'static str> {
        [
            ("placement", self.placement.enabled),
            ("attitude", self.attitude.enabled),
            ("phase", self.phase.enabled),
            ("ground", self.ground.enabled),
        ]
        .into_iter()
        .filter_map(|(name, on)| on.then_some(name))
        .collect()
    }

    /// One phrase for reports: "open loop, no balance feedback" or "balance feedback on:
    /// attitude, ground".
    pub fn describe(&self) -> String {
        let on = self.enabled_terms();
        if on.is_empty() {
            "open loop, no balance feedback".to_string()
        } else {
            format!("balance feedback on: {}", on.join(", "))
        }
    }

    /// Every value within its range (the first one that is not).
    pub fn check(&self) -> Result<(), RangeError> {
        self.placement.check()?;
        self.attitude.check()?;
        self.phase.check()?;
        self.ground.check()
    }
}

/// Names of the feedback's telemetry columns, in [`Feedback::telemetry`] order.
pub const TELEMETRY_COLUMNS: [&str; 14] = [
    "fb_dcm_error_x",
    "fb_dcm_error_y",
    "fb_place_left_x",
    "fb_place_left_y",
    "fb_place_right_x",
    "fb_place_right_y",
    "fb_ankle_pitch_left",
    "fb_ankle_pitch_right",
    "fb_phase_shift",
    "fb_omega_offset",
    "fb_cop_x_left",
    "fb_cop_x_right",
    "fb_foot_pitch_left",
    "fb_foot_pitch_right",
];

/// Units of [`TELEMETRY_COLUMNS`], in the same order.
pub const TELEMETRY_UNITS: [&str; TELEMETRY_COLUMNS.len()] = [
    "m", "m", "m", "m", "m", "m", "rad", "rad", "rad", "rad/s", "m", "m", "rad", "rad",
];

/// The feedback of one controller: configuration, the robot's constants it needs, and the
/// terms' state between ticks.
#[derive(Debug, Clone)]
pub struct Feedback {
    config: FeedbackConfig,
    placement: placement::Placement,
    attitude: attitude::Attitude,
    phase: phase::Phase,
    ground: ground::Ground,
    /// The last joint corrections, `[leg][joint]` (rad).
    last_dq: [[f64; LEG_JOINTS]; 2],
    /// The last sample's sole contacts.
    contacts: [ground::SoleContact; 2],
    /// The last estimate's sole pitch (toe down > 0) in the heading frame, `[left, right]`.
    foot_pitch: [f64; 2],
}

impl Feedback {
    /// The feedback of `config` for `robot` walking at hip height `hip_height` (m).
    pub fn new(config: FeedbackConfig, robot: &RobotModel, hip_height: f64) -> Self {
        let com_above_hip = robot.com_height_above_hip(hip_height);
        let z_c = hip_height + com_above_hip;
        Self {
            config,
            placement: placement::Placement::new(com_above_hip, (GRAVITY / z_c).sqrt()),
            attitude: attitude::Attitude::default(),
            phase: phase::Phase::default(),
            ground: ground::Ground::new(&robot.geometry, z_c),
            last_dq: [[0.0; LEG_JOINTS]; 2],
            contacts: [ground::SoleContact::default(); 2],
            foot_pitch: [0.0; 2],
        }
    }

    /// The configuration.
    pub fn config(&self) -> &FeedbackConfig {
        &self.config
    }

    /// Whether any term is on.
    pub fn any(&self) -> bool {
        self.config.any()
    }

    /// Whether the ground term replaces the soles' measured heights.
    pub fn ground_on(&self) -> bool {
        self.config.ground.enabled
    }

    /// The body estimate of a sample; each sole's contacts are read from it too, once per tick,
    /// for the terms that follow.
    pub fn estimate(&mut self, s: &SensorSample, kin: &LegKinematics) -> BodyEstimate {
        self.contacts = self.ground.sole_contacts(s);
        BodyEstimate::of(s, kin)
    }

    /// The ground term: each sole's contact height relative to the pelvis origin, gravity-aligned
    /// (m), for the impact-triggered adaptation.
    pub fn contact_heights(&self, est: &BodyEstimate, s: &SensorSample) -> [f64; 2] {
        self.ground.contact_heights(&self.config.ground, est, s)
    }

    /// The ground term: how much higher than its impact each foot is to be held if an early
    /// impact comes now (m), `[left, right]`: `rim_lift` while the sole's load sits at its
    /// toe (the toe met a riser or a rim), else 0.
    pub fn hold_lifts(&self) -> [f64; 2] {
        let c = &self.contacts;
        let g = &self.config.ground;
        core::array::from_fn(|leg| {
            if c[leg].force >= g.min_corner_force && c[leg].cop[0] >= g.toe_edge {
                g.rim_lift
            } else {
                0.0
            }
        })
    }

    /// Before the walker's tick: the phase term (touchdown events), the ground term's slope
    /// and the foot placement term (once per step) act on the walker's oscillator, ground
    /// estimates and goals. Returns the share of real time the walk's time is to run at this
    /// tick: [`GroundConfig::search_time_share`] while a foot searches for lower ground,
    /// [`GroundConfig::tip_time_share`] while a stance sole tips back over a rim, else 1.
    pub fn before_walk(
        &mut self,
        est: &BodyEstimate,
        s: &SensorSample,
        walker: &mut Walker,
        dt: f64,
    ) -> f64 {
        if self.config.phase.enabled {
            self.phase.tick(&self.config.phase, s, walker);
        }
        let g = &self.config.ground;
        let load = g.enabled.then(|| load_share(s, walker));
        if let Some(load) = load {
            self.ground.slope_tick(g, est, load, &self.contacts, dt);
        }
        if self.config.placement.enabled {
            self.placement.tick(&self.config.placement, est, walker);
        }
        match load {
            Some(_) if g.search_time_share != 1.0 && walker.searching() => g.search_time_share,
            Some(load)
                if g.tip_time_share != 1.0
                    && self.ground.tipping_back(g, est, load, &self.contacts) =>
            {
                g.tip_time_share
            }
            _ => 1.0,
        }
    }

    /// After the walker's tick: the ground term's shear along the slope, the attitude term and
    /// the ground term's conforming ankles.
    /// `feet` (the DMPs' targets, meant in the heading frame) may be turned into the pelvis
    /// frame for the swing leg; the returned offsets are added to the IK's joint setpoints,
    /// `[left, right]` in leg joint order.
    pub fn after_walk(
        &mut self,
        est: &BodyEstimate,
        s: &SensorSample,
        walker: &Walker,
        feet: &mut FeetTargets,
        dt: f64,
    ) -> [[f64; LEG_JOINTS]; 2] {
        let load = load_share(s, walker);
        self.foot_pitch = core::array::from_fn(|leg| est.foot_tilt[leg][1]);
        if self.config.ground.enabled {
            self.ground.shear(&self.config.ground, feet);
        }
        let mut dq = if self.config.attitude.enabled {
            self.attitude
                .tick(&self.config.attitude, est, load, feet, dt)
        } else {
            [[0.0; LEG_JOINTS]; 2]
        };
        if self.config.ground.enabled {
            let c = self
                .ground
                .conform_tick(&self.config.ground, est, load, &self.contacts, dt);
            for leg in 0..2 {
                dq[leg][leg_joint::ANKLE_ROLL] += c[leg][0];
                dq[leg][leg_joint::ANKLE_PITCH] += c[leg][1];
            }
        }
        self.last_dq = dq;
        dq
    }

    /// The feet's yaw targets relative to the pelvis from the heading feedback, `[left, right]`
    /// (rad; 0 without it).
    pub fn foot_yaw(&self) -> [f64; 2] {
        if self.config.attitude.enabled {
            self.attitude.yaw()
        } else {
            [0.0; 2]
        }
    }

    /// The walk stopped or a new one starts: no step in progress.
    pub fn reset(&mut self) {
        self.placement.reset();
        self.phase.reset();
        self.ground.reset();
        self.attitude.reset();
    }

    /// This tick's values for the telemetry columns [`TELEMETRY_COLUMNS`].
    pub fn telemetry(&self) -> [f64; TELEMETRY_COLUMNS.len()] {
        let p = &self.placement;
        let a = [
            self.last_dq[0][leg_joint::ANKLE_PITCH],
            self.last_dq[1][leg_joint::ANKLE_PITCH],
        ];
        [
            p.dcm_error()[0],
            p.dcm_error()[1],
            p.offsets()[0][0],
            p.offsets()[0][1],
            p.offsets()[1][0],
            p.offsets()[1][1],
            a[0],
            a[1],
            self.phase.last_shift(),
            self.phase.omega_offset(),
            self.contacts[0].cop[0],
            self.contacts[1].cop[0],
            self.foot_pitch[0],
            self.foot_pitch[1],
        ]
    }
}

#[cfg(test)]
mod tests;
