//! The robot model: a typed, validated view of `configs/robot.toml`.
//!
//! `configs/robot.toml` is the single source of truth of the biped; the sim host builds its MJCF
//! from the same file and a cross-process test checks MuJoCo's forward kinematics against
//! [`crate::ik`]. This module parses it once at start-up ([`RobotModel::from_toml_str`]; the
//! runtime's `files::LoadFile` reads the file), rejects unknown fields, checks every value
//! against the range the controller relies on, and hands out a [`RobotModel`] the 1 kHz loop can
//! trust without further checks. Errors name the file, the field and the allowed range.
//!
//! Frames and signs are those of the file's header: the pelvis frame has its origin midway between
//! the hip centres, x forward, y left, z up; at q = 0 each leg hangs straight down.
//!
//! ```
//! use dmpwalk_core::robot::RobotModel;
//! let text = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/robot.toml"));
//! let robot = RobotModel::from_toml_str(text, "configs/robot.toml").unwrap();
//! let zc = 0.56 + robot.com_height_above_hip(0.56);
//! println!("{}: {:.1} kg, CoM {:.3} m above the sole", robot.name, robot.total_mass(), zc);
//! ```

use std::path::{Path, PathBuf};

use ipc_schema::{JOINT_COUNT, JOINT_NAMES, LEG_JOINTS};
use serde::Deserialize;

use crate::chain::{check_chain, ChainError, ChainJoint, LegChain};
use crate::leg::{Leg, PerLeg};

/// The `format_version` this loader understands.
pub const FORMAT_VERSION: u32 = 1;

/// Index of each joint within a leg's six (the order of `ipc_schema::JOINT_NAMES`).
pub mod leg_joint {
    /// Hip yaw, about z.
    pub const HIP_YAW: usize = 0;
    /// Hip roll, about x.
    pub const HIP_ROLL: usize = 1;
    /// Hip pitch, about y.
    pub const HIP_PITCH: usize = 2;
    /// Knee, about y.
    pub const KNEE: usize = 3;
    /// Ankle pitch, about y.
    pub const ANKLE_PITCH: usize = 4;
    /// Ankle roll, about x.
    pub const ANKLE_ROLL: usize = 5;
}

/// Why `robot.toml` was refused. Every message names the file; value errors also name the field
/// and the allowed range.
#[derive(Debug, thiserror::Error)]
pub enum RobotModelError {
    /// The file could not be read (by the runtime's loader: this crate reads no files).
    #[error("robot model {}: cannot read: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not valid TOML, a missing or unknown field, or a value of the wrong type.
    #[error("robot model {}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// The TOML parser's message (field, line and column).
        message: String,
    },
    /// A value outside the range the controller relies on.
    #[error("robot model {}: {field} = {value} is out of range; allowed: {allowed}", path.display())]
    OutOfRange {
        /// The file.
        path: PathBuf,
        /// The field, as a TOML path (`geometry.thigh_length`, `joint[3].range`).
        field: String,
        /// The offending value.
        value: String,
        /// The allowed range.
        allowed: String,
    },
    /// A joint range whose lower end is not below its upper end.
    #[error(
        "robot model {}: {field} = [{lo}, {hi}] of joint \"{joint}\" is inverted or empty; \
         allowed: [lo, hi] with lo < hi",
        path.display()
    )]
    InvertedRange {
        /// The file.
        path: PathBuf,
        /// The field (`joint[i].range`).
        field: String,
        /// The joint's name.
        joint: String,
        /// Lower end as written.
        lo: f64,
        /// Upper end as written.
        hi: f64,
    },
    /// The `[[joint]]` entries are not the wire's joints, in the wire's order.
    #[error(
        "robot model {}: {field} is \"{found}\" but the wire order (ipc_schema::JOINT_NAMES) \
         needs \"{expected}\" there",
        path.display()
    )]
    JointOrder {
        /// The file.
        path: PathBuf,
        /// The field (`joint[i].name`).
        field: String,
        /// The name in the file.
        found: String,
        /// The name the wire order expects.
        expected: &'static str,
    },
    /// A `[chain.*]` section that the controller's leg kinematics cannot work with.
    #[error("robot model {}: chain: {source}", path.display())]
    Chain {
        /// The file.
        path: PathBuf,
        /// What the chain check found.
        source: Box<ChainError>,
    },
    /// Not exactly one `[[joint]]` entry per wire joint.
    #[error(
        "robot model {}: joint has {found} entries; allowed: exactly {expected} \
         (ipc_schema::JOINT_NAMES)",
        path.display()
    )]
    JointCount {
        /// The file.
        path: PathBuf,
        /// Entries in the file.
        found: usize,
        /// `JOINT_COUNT`.
        expected: usize,
    },
}

// ---- The file as written -------------------------------------------------------------------

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RobotFile {
    format_version: u32,
    name: String,
    geometry: Geometry,
    mass: Masses,
    joint: Vec<JointFile>,
    drive: Drive,
    /// Only in robot files written by `dmpwalk robot import`.
    source: Option<Source>,
    /// Only in robot files written by `dmpwalk robot import` (or by hand for such a robot).
    chain: Option<ChainFiles>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainFiles {
    left: ChainFile,
    right: ChainFile,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainFile {
    sole_geoms: Vec<String>,
    sole_reference: [f64; 3],
    sole_centre: [f64; 3],
    sole_length: f64,
    sole_width: f64,
    joint: Vec<ChainJointFile>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainJointFile {
    name: String,
    axis: [f64; 3],
    anchor: [f64; 3],
    sign: i64,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointFile {
    name: String,
    range: [f64; 2],
    torque_limit: f64,
}

// ---- The validated model -------------------------------------------------------------------

/// Where an imported robot came from, as in `[source]`: the sim host loads `mjcf` itself.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// The MJCF model, relative to the robot file's directory.
    pub mjcf: String,
    /// The joint map (`MAP.toml`), relative to the robot file's directory.
    pub map: String,
    /// SHA-256 of the MJCF file (lowercase hex).
    pub sha256: String,
    /// SHA-256 of the map file (lowercase hex).
    pub map_sha256: String,
}

/// Link geometry (metres), as in `[geometry]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// Pelvis origin to each hip centre along y (left hip at +y, right at −y).
    pub hip_offset_y: f64,
    /// Hip centre to knee axis.
    pub thigh_length: f64,
    /// Knee axis to ankle centre.
    pub shank_length: f64,
    /// Ankle centre to sole (the foot reference point is this far below the ankle centre).
    pub ankle_height: f64,
    /// Sole box, along x.
    pub foot_length: f64,
    /// Sole box, along y.
    pub foot_width: f64,
    /// Sole box, along z (its bottom face is the sole).
    pub foot_thickness: f64,
    /// Sole box centre ahead of the ankle centre.
    pub foot_centre_x: f64,
    /// Pelvis origin to the shoulder line (torso, arms and head are one rigid body).
    pub torso_height: f64,
    /// Torso box, along y.
    pub torso_width: f64,
    /// Torso box, along x.
    pub torso_depth: f64,
    /// Head block above the shoulder line (shape only; its mass is part of `mass.torso`).
    pub head_height: f64,
}

/// Link masses (kilograms), as in `[mass]`; thigh, shank and foot are per leg.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Masses {
    /// Pelvis.
    pub pelvis: f64,
    /// Torso, arms and head.
    pub torso: f64,
    /// One thigh.
    pub thigh: f64,
    /// One shank.
    pub shank: f64,
    /// One foot.
    pub foot: f64,
}

/// Joint drive parameters, as in `[drive]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Drive {
    /// Reflected rotor inertia per joint (kg·m²).
    pub armature: f64,
    /// Passive joint damping (N·m·s/rad).
    pub damping: f64,
}

/// One joint, validated: a wire name, a non-empty range and a positive torque limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Joint {
    /// The name in `ipc_schema::JOINT_NAMES` at this joint's index.
    pub name: &'static str,
    /// Lower limit (rad).
    pub lo: f64,
    /// Upper limit (rad).
    pub hi: f64,
    /// Torque limit (N·m), symmetric.
    pub torque_limit: f64,
}

/// The robot, validated once: every length and mass positive and finite, joints in wire order
/// with ranges the closed-form leg IK can work with (see [`RobotModel::from_toml_str`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotModel {
    /// The model's name.
    pub name: String,
    /// Link geometry.
    pub geometry: Geometry,
    /// Link masses.
    pub mass: Masses,
    /// Joints in `ipc_schema::JOINT_NAMES` order.
    pub joints: [Joint; JOINT_COUNT],
    /// Drive parameters.
    pub drive: Drive,
    /// An imported robot's model files (`None` for the built-in robot).
    pub source: Option<Source>,
    /// An imported robot's general leg chains, checked by [`check_chain`] (`None` for the
    /// built-in robot, whose legs are exactly the closed form's).
    pub chain: Option<PerLeg<LegChain>>,
}

/// Largest link length accepted (m): anything longer is a unit mistake, not a humanoid.
const MAX_LENGTH: f64 = 5.0;
/// Largest link mass accepted (kg): a unit mistake beyond it.
const MAX_MASS: f64 = 1000.0;
/// Largest torque limit accepted (N·m): a unit mistake beyond it.
const MAX_TORQUE: f64 = 10_000.0;
/// Largest reflected rotor inertia accepted (kg·m²).
const MAX_ARMATURE: f64 = 100.0;
/// Largest passive joint damping accepted (N·m·s/rad).
const MAX_DAMPING: f64 = 1000.0;

/// The interval a number of `robot.toml` must lie in (finite, with open or closed ends).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Lower end.
    pub lo: f64,
    /// Upper end.
    pub hi: f64,
    /// Whether `lo` itself is excluded.
    pub lo_open: bool,
    /// Whether `hi` itself is excluded.
    pub hi_open: bool,
    /// The unit, for messages.
    pub unit: &'static str,
}

impl Bounds {
    /// `(lo, hi]`: a positive size up to a sane maximum.
    const fn positive(hi: f64, unit: &'static str) -> Self {
        Self {
            lo: 0.0,
            hi,
            lo_open: true,
            hi_open: false,
            unit,
        }
    }

    /// `[lo, hi]`.
    const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            hi,
            lo_open: false,
            hi_open: false,
            unit,
        }
    }

    /// Whether `value` is finite and within the interval.
    pub fn contains(&self, value: f64) -> bool {
        value.is_finite()
            && if self.lo_open {
                value > self.lo
            } else {
                value >= self.lo
            }
            && if self.hi_open {
                value < self.hi
            } else {
                value <= self.hi
            }
    }

    /// The interval in words: `(0, 5] m`.
    pub fn describe(&self) -> String {
        let open = if self.lo_open { '(' } else { '[' };
        let close = if self.hi_open { ')' } else { ']' };
        format!("{open}{}, {}{close} {}", self.lo, self.hi, self.unit)
    }
}

/// The numeric fields of `robot.toml` and the intervals they must lie in: the one rule set of
/// the robot's values. The validator below applies it; `make wire` writes it for the sim host
/// (`sim_host/src/sim_host/simulation/robot_limits.py`, [`robot_limits_python`]), which applies the same.
pub const FIELD_BOUNDS: [(&str, Bounds); 20] = [
    ("geometry.hip_offset_y", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.thigh_length", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.shank_length", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.ankle_height", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.foot_length", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.foot_width", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.foot_thickness", Bounds::positive(MAX_LENGTH, "m")),
    // Within the sole's half length too (checked with the foot length, below).
    (
        "geometry.foot_centre_x",
        Bounds::closed(-MAX_LENGTH, MAX_LENGTH, "m"),
    ),
    ("geometry.torso_height", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.torso_width", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.torso_depth", Bounds::positive(MAX_LENGTH, "m")),
    ("geometry.head_height", Bounds::closed(0.0, MAX_LENGTH, "m")),
    ("mass.pelvis", Bounds::positive(MAX_MASS, "kg")),
    ("mass.torso", Bounds::positive(MAX_MASS, "kg")),
    ("mass.thigh", Bounds::positive(MAX_MASS, "kg")),
    ("mass.shank", Bounds::positive(MAX_MASS, "kg")),
    ("mass.foot", Bounds::positive(MAX_MASS, "kg")),
    ("drive.armature", Bounds::closed(0.0, MAX_ARMATURE, "kg·m²")),
    (
        "drive.damping",
        Bounds::closed(0.0, MAX_DAMPING, "N·m·s/rad"),
    ),
    ("joint.torque_limit", Bounds::positive(MAX_TORQUE, "N·m")),
];

/// The numeric fields of an imported robot's chains (`[chain.left]`, `[chain.right]`, per leg;
/// `chain.coordinate` is every component of every anchor, sole reference and sole centre), with
/// [`FIELD_BOUNDS`] the rule set of a robot file (written for the sim host as `CHAIN_FIELDS`).
pub const CHAIN_BOUNDS: [(&str, Bounds); 3] = [
    ("chain.sole_length", Bounds::positive(MAX_LENGTH, "m")),
    ("chain.sole_width", Bounds::positive(MAX_LENGTH, "m")),
    (
        "chain.coordinate",
        Bounds::closed(-MAX_LENGTH, MAX_LENGTH, "m"),
    ),
];

/// The bounds of a field of [`FIELD_BOUNDS`].
fn bounds(field: &str) -> Bounds {
    match FIELD_BOUNDS
        .iter()
        .chain(&CHAIN_BOUNDS)
        .find(|(f, _)| *f == field)
    {
        Some((_, b)) => *b,
        None => unreachable!("{field} is not in FIELD_BOUNDS"),
    }
}

impl RobotModel {
    /// Parses and validates robot-file text; `origin` names the file in error messages.
    ///
    /// Beyond "positive and finite", the checks are the preconditions of [`crate::ik`]: the knee
    /// range lies in [0, π] (the IK uses the flexed branch), hip and ankle roll ranges lie in
    /// (−π/2, π/2) (the hip's yaw–roll–pitch decomposition is unique there), and every range lies
    /// in [−π, π].
    pub fn from_toml_str(text: &str, origin: impl AsRef<Path>) -> Result<Self, RobotModelError> {
        let path = origin.as_ref().to_path_buf();
        let file: RobotFile = toml::from_str(text).map_err(|e| RobotModelError::Parse {
            path: path.clone(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let v = Validator { path: &path };

        if file.format_version != FORMAT_VERSION {
            return Err(v.out_of_range(
                "format_version",
                file.format_version,
                &FORMAT_VERSION.to_string(),
            ));
        }
        if file.name.trim().is_empty() {
            return Err(v.out_of_range("name", "\"\"", "a non-empty string"));
        }

        let g = &file.geometry;
        let m = &file.mass;
        let d = &file.drive;
        for (field, value) in [
            ("geometry.hip_offset_y", g.hip_offset_y),
            ("geometry.thigh_length", g.thigh_length),
            ("geometry.shank_length", g.shank_length),
            ("geometry.ankle_height", g.ankle_height),
            ("geometry.foot_length", g.foot_length),
            ("geometry.foot_width", g.foot_width),
            ("geometry.foot_thickness", g.foot_thickness),
            ("geometry.foot_centre_x", g.foot_centre_x),
            ("geometry.torso_height", g.torso_height),
            ("geometry.torso_width", g.torso_width),
            ("geometry.torso_depth", g.torso_depth),
            ("geometry.head_height", g.head_height),
            ("mass.pelvis", m.pelvis),
            ("mass.torso", m.torso),
            ("mass.thigh", m.thigh),
            ("mass.shank", m.shank),
            ("mass.foot", m.foot),
            ("drive.armature", d.armature),
            ("drive.damping", d.damping),
        ] {
            v.within(field, value, &bounds(field))?;
        }
        if g.foot_thickness >= g.ankle_height {
            return Err(v.out_of_range(
                "geometry.foot_thickness",
                g.foot_thickness,
                &format!("below geometry.ankle_height ({} m)", g.ankle_height),
            ));
        }
        let half_foot = 0.5 * g.foot_length;
        if !g.foot_centre_x.is_finite() || g.foot_centre_x.abs() >= half_foot {
            return Err(v.out_of_range(
                "geometry.foot_centre_x",
                g.foot_centre_x,
                &format!("(−{half_foot}, {half_foot}) m (the ankle stands over its sole)"),
            ));
        }

        if file.joint.len() != JOINT_COUNT {
            return Err(RobotModelError::JointCount {
                path,
                found: file.joint.len(),
                expected: JOINT_COUNT,
            });
        }
        let mut joints = [Joint {
            name: "",
            lo: 0.0,
            hi: 0.0,
            torque_limit: 0.0,
        }; JOINT_COUNT];
        for (i, (j, expected)) in file.joint.iter().zip(JOINT_NAMES).enumerate() {
            if j.name != expected {
                return Err(RobotModelError::JointOrder {
                    path,
                    field: format!("joint[{i}].name"),
                    found: j.name.clone(),
                    expected,
                });
            }
            let field = format!("joint[{i}].range");
            let [lo, hi] = j.range;
            let (ends, allowed) = joint_range_bounds(i % LEG_JOINTS);
            for end in [lo, hi] {
                if !ends.contains(end) {
                    return Err(v.out_of_range(
                        &field,
                        format_args!("[{lo}, {hi}]"),
                        &format!("both ends within {allowed} rad for {expected}"),
                    ));
                }
            }
            if lo >= hi {
                return Err(RobotModelError::InvertedRange {
                    path,
                    field,
                    joint: expected.to_string(),
                    lo,
                    hi,
                });
            }
            if !(lo <= 0.0 && 0.0 <= hi) {
                // q = 0 is the straight-leg pose the sim host starts from.
                return Err(v.out_of_range(
                    &field,
                    format_args!("[{lo}, {hi}]"),
                    "a range containing 0 (the straight-leg pose)",
                ));
            }
            v.within(
                &format!("joint[{i}].torque_limit"),
                j.torque_limit,
                &bounds("joint.torque_limit"),
            )?;
            joints[i] = Joint {
                name: expected,
                lo,
                hi,
                torque_limit: j.torque_limit,
            };
        }

        let chain = match file.chain {
            Some(c) => Some(v.chain(c)?),
            None => None,
        };
        if file.source.is_some() && chain.is_none() {
            return Err(v.out_of_range(
                "source",
                "a table",
                "[source] only with [chain.left] and [chain.right] (an imported robot has both)",
            ));
        }
        if let Some(src) = &file.source {
            for (field, hash) in [
                ("source.sha256", &src.sha256),
                ("source.map_sha256", &src.map_sha256),
            ] {
                if hash.len() != 64
                    || !hash
                        .bytes()
                        .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
                {
                    return Err(v.out_of_range(
                        field,
                        format_args!("\"{hash}\""),
                        "64 lowercase hex digits (SHA-256)",
                    ));
                }
            }
            for (field, rel) in [("source.mjcf", &src.mjcf), ("source.map", &src.map)] {
                if rel.trim().is_empty() {
                    return Err(v.out_of_range(field, "\"\"", "a path relative to the robot file"));
                }
            }
        }

        Ok(Self {
            name: file.name,
            geometry: file.geometry,
            mass: file.mass,
            joints,
            drive: file.drive,
            source: file.source,
            chain,
        })
    }

    /// Lower joint limits in wire order (rad).
    pub fn joint_lower(&self) -> [f64; JOINT_COUNT] {
        self.joints.map(|j| j.lo)
    }

    /// Upper joint limits in wire order (rad).
    pub fn joint_upper(&self) -> [f64; JOINT_COUNT] {
        self.joints.map(|j| j.hi)
    }

    /// Torque limits in wire order (N·m).
    pub fn torque_limits(&self) -> [f64; JOINT_COUNT] {
        self.joints.map(|j| j.torque_limit)
    }

    /// One leg's joint limits `[lo, hi]` in leg order (hip yaw … ankle roll).
    pub fn leg_limits(&self, leg: Leg) -> [[f64; 2]; LEG_JOINTS] {
        let base = leg.joint_offset();
        core::array::from_fn(|k| [self.joints[base + k].lo, self.joints[base + k].hi])
    }

    /// Total mass (kg): pelvis, torso and both legs.
    pub fn total_mass(&self) -> f64 {
        let m = &self.mass;
        m.pelvis + m.torso + 2.0 * (m.thigh + m.shank + m.foot)
    }

    /// Height of the pelvis origin above the sole with both legs straight (q = 0).
    pub fn straight_leg_hip_height(&self) -> f64 {
        let g = &self.geometry;
        g.thigh_length + g.shank_length + g.ankle_height
    }

    /// Height of the centre of mass above the pelvis origin (the hip line) when standing with
    /// the pelvis origin `hip_height` above the ground: both feet flat directly below their hips,
    /// knees bent forward as far as that height needs.
    ///
    /// An approximation with point masses: pelvis at the pelvis origin, torso at half
    /// `torso_height` above it, thigh and shank at their links' midpoints, foot at the sole box's
    /// centre (`foot_thickness / 2` above the sole). `hip_height` is clamped to what the legs can
    /// reach (straight legs at most). Add `hip_height` to get the LIPM's height z_c above the sole.
    pub fn com_height_above_hip(&self, hip_height: f64) -> f64 {
        let g = &self.geometry;
        let m = &self.mass;
        let (a, b) = (g.thigh_length, g.shank_length);
        let knee_max = self.joints[leg_joint::KNEE]
            .hi
            .min(self.joints[LEG_JOINTS + leg_joint::KNEE].hi);
        let reach_min = (a * a + b * b + 2.0 * a * b * knee_max.cos())
            .max(0.0)
            .sqrt();
        let hip_to_ankle = if hip_height.is_finite() {
            (hip_height - g.ankle_height).clamp(reach_min, a + b)
        } else {
            a + b
        };
        // The knee's distance below the hip along the vertical hip–ankle line.
        let knee_depth = (a * a - b * b + hip_to_ankle * hip_to_ankle) / (2.0 * hip_to_ankle);
        let sole = hip_to_ankle + g.ankle_height;
        let legs = m.thigh * (-0.5 * knee_depth)
            + m.shank * (-0.5 * (knee_depth + hip_to_ankle))
            + m.foot * (-sole + 0.5 * g.foot_thickness);
        (m.torso * 0.5 * g.torso_height + 2.0 * legs) / self.total_mass()
    }
}

/// The interval both ends of a joint's range must lie in, by the joint's index within the leg,
/// and its description: the preconditions of [`crate::ik`].
pub fn joint_range_bounds(k: usize) -> (Bounds, &'static str) {
    use core::f64::consts::{FRAC_PI_2, PI};
    // Strictly inside ±π/2 for the rolls: a hair less than π/2 itself.
    let roll = FRAC_PI_2 * (1.0 - 1e-9);
    match k {
        leg_joint::KNEE => (Bounds::closed(0.0, PI, "rad"), "[0, π]"),
        leg_joint::HIP_ROLL | leg_joint::ANKLE_ROLL => {
            (Bounds::closed(-roll, roll, "rad"), "(−π/2, π/2)")
        }
        _ => (Bounds::closed(-PI, PI, "rad"), "[−π, π]"),
    }
}

/// The Python module `sim_host/src/sim_host/simulation/robot_limits.py`: [`FIELD_BOUNDS`], the joint range
/// bounds per wire joint and [`FORMAT_VERSION`], for the sim host's own check of `robot.toml`
/// (`make wire` writes it; a test fails when the committed file is stale).
pub fn robot_limits_python() -> String {
    use std::fmt::Write as _;
    let py = |b: &Bounds| {
        let flag = |x: bool| if x { "True" } else { "False" };
        format!(
            "({:?}, {:?}, {}, {}, \"{}\")",
            b.lo,
            b.hi,
            flag(b.lo_open),
            flag(b.hi_open),
            b.unit
        )
    };
    let mut s = String::from(
        "# Generated by `dmpwalk schema --robot-limits` from dmpwalk-core's robot model: do not \
         edit.\n# Regenerate with `make wire`; the Rust tests fail when this file is stale.\n\
         \"\"\"The numeric rules of robot.toml (the controller's, which are the truth).\n\n\
         Each bound is ``(lo, hi, lo_open, hi_open, unit)``.\n\"\"\"\n\n",
    );
    let _ = writeln!(s, "FORMAT_VERSION = {FORMAT_VERSION}\n");
    s.push_str("# The numeric fields, by their TOML path; joint.torque_limit is every joint's.\n");
    s.push_str("FIELDS: dict[str, tuple[float, float, bool, bool, str]] = {\n");
    for (field, b) in &FIELD_BOUNDS {
        let _ = writeln!(s, "    \"{field}\": {},", py(b));
    }
    s.push_str("}\n\n# An imported robot's [chain.left] / [chain.right] numbers (per leg); chain.coordinate is\n# every component of every anchor, sole_reference and sole_centre.\n");
    s.push_str("CHAIN_FIELDS: dict[str, tuple[float, float, bool, bool, str]] = {\n");
    for (field, b) in &CHAIN_BOUNDS {
        let _ = writeln!(s, "    \"{field}\": {},", py(b));
    }
    s.push_str(
        "}\n\n# Both ends of each joint's range lie within these (the leg IK's preconditions).\n",
    );
    s.push_str("JOINT_RANGES: dict[str, tuple[float, float, bool, bool, str]] = {\n");
    for (i, name) in JOINT_NAMES.iter().enumerate() {
        let _ = writeln!(
            s,
            "    \"{name}\": {},",
            py(&joint_range_bounds(i % LEG_JOINTS).0)
        );
    }
    s.push_str("}\n");
    s
}

struct Validator<'a> {
    path: &'a Path,
}

impl Validator<'_> {
    fn out_of_range(
        &self,
        field: &str,
        value: impl std::fmt::Display,
        allowed: &str,
    ) -> RobotModelError {
        RobotModelError::OutOfRange {
            path: self.path.to_path_buf(),
            field: field.to_string(),
            value: value.to_string(),
            allowed: allowed.to_string(),
        }
    }

    /// The `[chain.*]` sections, typed and checked ([`check_chain`]).
    fn chain(&self, files: ChainFiles) -> Result<PerLeg<LegChain>, RobotModelError> {
        let coordinate = bounds("chain.coordinate");
        let leg_chain = |leg: Leg, c: ChainFile| -> Result<LegChain, RobotModelError> {
            let at = format!("chain.{}", leg.name());
            self.within(
                &format!("{at}.sole_length"),
                c.sole_length,
                &bounds("chain.sole_length"),
            )?;
            self.within(
                &format!("{at}.sole_width"),
                c.sole_width,
                &bounds("chain.sole_width"),
            )?;
            for (key, p) in [
                ("sole_reference", &c.sole_reference),
                ("sole_centre", &c.sole_centre),
            ] {
                for x in p {
                    self.within(&format!("{at}.{key}"), *x, &coordinate)?;
                }
            }
            if c.sole_geoms.is_empty() {
                return Err(self.out_of_range(
                    &format!("{at}.sole_geoms"),
                    "[]",
                    "at least one geom name",
                ));
            }
            if c.joint.len() != LEG_JOINTS {
                return Err(self.out_of_range(
                    &format!("{at}.joint"),
                    format_args!("{} entries", c.joint.len()),
                    "exactly 6 (hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll)",
                ));
            }
            let mut joints = Vec::with_capacity(LEG_JOINTS);
            for (k, j) in c.joint.into_iter().enumerate() {
                let field = format!("{at}.joint[{k}]");
                for x in &j.anchor {
                    self.within(&format!("{field}.anchor"), *x, &coordinate)?;
                }
                if j.sign != 1 && j.sign != -1 {
                    return Err(self.out_of_range(&format!("{field}.sign"), j.sign, "1 or -1"));
                }
                joints.push(ChainJoint {
                    name: j.name,
                    axis: j.axis,
                    anchor: j.anchor,
                    sign: j.sign as f64,
                });
            }
            let joints: [ChainJoint; LEG_JOINTS] = match joints.try_into() {
                Ok(j) => j,
                Err(_) => unreachable!("the count is checked above"),
            };
            Ok(LegChain {
                joints,
                sole_geoms: c.sole_geoms,
                sole_reference: c.sole_reference,
                sole_centre: c.sole_centre,
                sole_length: c.sole_length,
                sole_width: c.sole_width,
            })
        };
        let legs = PerLeg {
            left: leg_chain(Leg::Left, files.left)?,
            right: leg_chain(Leg::Right, files.right)?,
        };
        check_chain(&legs).map_err(|source| RobotModelError::Chain {
            path: self.path.to_path_buf(),
            source: Box::new(source),
        })?;
        Ok(legs)
    }

    /// `value` within `bounds`, finite.
    fn within(&self, field: &str, value: f64, bounds: &Bounds) -> Result<(), RobotModelError> {
        if bounds.contains(value) {
            Ok(())
        } else {
            Err(self.out_of_range(field, value, &bounds.describe()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const COMMITTED: &str = include_str!("../../../configs/robot.toml");
    const ORIGIN: &str = "configs/robot.toml";

    fn load_err(text: &str) -> String {
        match RobotModel::from_toml_str(text, ORIGIN) {
            Ok(_) => panic!("expected an error"),
            Err(e) => {
                let msg = e.to_string();
                assert!(
                    msg.contains(ORIGIN),
                    "message does not name the file: {msg}"
                );
                msg
            }
        }
    }

    #[test]
    fn committed_robot_toml_loads() {
        let robot =
            RobotModel::from_toml_str(COMMITTED, ORIGIN).expect("committed robot.toml is valid");
        assert_eq!(robot.name, "dmpwalk-biped");
        assert_eq!(robot.joints.map(|j| j.name), JOINT_NAMES);
        assert_eq!(robot.geometry.thigh_length, 0.30);
        assert_eq!(robot.joints[3].lo, 0.0);
        assert_eq!(robot.joints[3].hi, 2.3);
        assert_eq!(robot.torque_limits()[9], 300.0);
        assert_eq!(robot.leg_limits(Leg::Right)[1], [-0.5, 0.35]);
        assert_eq!(robot.leg_limits(Leg::Left)[1], [-0.35, 0.5]);
        assert!((robot.total_mass() - 49.0).abs() < 1e-12);
        assert!((robot.straight_leg_hip_height() - 0.67).abs() < 1e-12);
    }

    #[test]
    fn com_height_matches_a_hand_computation() {
        let robot = RobotModel::from_toml_str(COMMITTED, ORIGIN).unwrap();
        // Straight legs: thigh midpoint −0.15, shank −0.45, foot −0.67 + 0.0125.
        let straight =
            (22.0 * 0.25 + 2.0 * (4.0 * -0.15 + 3.0 * -0.45 + 1.5 * (-0.67 + 0.0125))) / 49.0;
        assert!((robot.com_height_above_hip(0.67) - straight).abs() < 1e-12);
        assert!((robot.com_height_above_hip(5.0) - straight).abs() < 1e-12);
        // Bent: hip 0.56 above the sole, hip–ankle 0.49, knee 0.245 below the hip (equal links).
        let bent =
            (22.0 * 0.25 + 2.0 * (4.0 * -0.1225 + 3.0 * -0.3675 + 1.5 * (-0.56 + 0.0125))) / 49.0;
        assert!((robot.com_height_above_hip(0.56) - bent).abs() < 1e-12);
        assert!(robot.com_height_above_hip(f64::NAN).is_finite());
        assert!(robot.com_height_above_hip(-1.0).is_finite());
    }

    #[test]
    fn unknown_field_names_the_field() {
        let text = COMMITTED.replace(
            "foot_centre_x = 0.02",
            "foot_centre_x = 0.02\ntoe_length = 0.05",
        );
        let msg = load_err(&text);
        assert!(msg.contains("toe_length"), "{msg}");
        let text = COMMITTED.replace("torque_limit = 300.0", "torque_limit = 300.0\ngear = 100");
        let msg = load_err(&text);
        assert!(msg.contains("gear"), "{msg}");
    }

    #[test]
    fn missing_field_and_wrong_type_are_parse_errors() {
        let text = COMMITTED.replace("shank_length = 0.30", "");
        let msg = load_err(&text);
        assert!(msg.contains("shank_length"), "{msg}");
        let text = COMMITTED.replace("thigh_length = 0.30", "thigh_length = \"long\"");
        let msg = load_err(&text);
        assert!(msg.contains("thigh_length"), "{msg}");
    }

    #[test]
    fn wrong_joint_order_names_both_joints() {
        let text = COMMITTED
            .replacen("name = \"left_hip_roll\"", "name = \"TMP\"", 1)
            .replacen("name = \"left_hip_yaw\"", "name = \"left_hip_roll\"", 1)
            .replacen("name = \"TMP\"", "name = \"left_hip_yaw\"", 1);
        let err = RobotModel::from_toml_str(&text, ORIGIN).unwrap_err();
        assert!(
            matches!(&err, RobotModelError::JointOrder { field, found, expected, .. }
                if field == "joint[0].name" && found == "left_hip_roll" && *expected == "left_hip_yaw"),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains(ORIGIN) && msg.contains("joint[0].name"),
            "{msg}"
        );
    }

    #[test]
    fn wrong_joint_count_is_refused() {
        let cut = COMMITTED.rfind("[[joint]]").unwrap();
        let drive = COMMITTED.find("[drive]").unwrap();
        let text = format!("{}{}", &COMMITTED[..cut], &COMMITTED[drive..]);
        let err = RobotModel::from_toml_str(&text, ORIGIN).unwrap_err();
        assert!(
            matches!(
                err,
                RobotModelError::JointCount {
                    found: 11,
                    expected: 12,
                    ..
                }
            ),
            "{err:?}"
        );
    }

    #[test]
    fn inverted_range_names_field_and_joint() {
        let text = COMMITTED.replacen("range = [0.0, 2.3]", "range = [2.3, 0.0]", 1);
        let err = RobotModel::from_toml_str(&text, ORIGIN).unwrap_err();
        assert!(
            matches!(&err, RobotModelError::InvertedRange { field, .. } if field == "joint[3].range"),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains(ORIGIN) && msg.contains("joint[3].range") && msg.contains("left_knee"),
            "{msg}"
        );
        let text = COMMITTED.replacen("range = [-0.5, 0.5]", "range = [0.5, 0.5]", 1);
        let msg = load_err(&text);
        assert!(msg.contains("joint[0].range"), "{msg}");
    }

    #[test]
    fn ranges_the_ik_cannot_use_are_refused() {
        // A hyperextending knee.
        let text = COMMITTED.replacen("range = [0.0, 2.3]", "range = [-0.1, 2.3]", 1);
        let msg = load_err(&text);
        assert!(
            msg.contains("joint[3].range") && msg.contains("[0, π]"),
            "{msg}"
        );
        // A roll range reaching ±π/2.
        let text = COMMITTED.replacen("range = [-0.35, 0.35]", "range = [-1.6, 0.35]", 1);
        let msg = load_err(&text);
        assert!(
            msg.contains("joint[5].range") && msg.contains("π/2"),
            "{msg}"
        );
        // A range without the straight-leg pose.
        let text = COMMITTED.replacen("range = [0.0, 2.3]", "range = [0.1, 2.3]", 1);
        let msg = load_err(&text);
        assert!(
            msg.contains("joint[3].range") && msg.contains("containing 0"),
            "{msg}"
        );
        let text = COMMITTED.replacen("range = [-1.8, 0.6]", "range = [-1.8, nan]", 1);
        let msg = load_err(&text);
        assert!(msg.contains("joint[2].range"), "{msg}");
    }

    #[test]
    fn non_positive_lengths_and_masses_name_field_and_range() {
        for (from, to, field) in [
            (
                "thigh_length = 0.30",
                "thigh_length = 0.0",
                "geometry.thigh_length",
            ),
            (
                "shank_length = 0.30",
                "shank_length = -0.3",
                "geometry.shank_length",
            ),
            (
                "ankle_height = 0.07",
                "ankle_height = inf",
                "geometry.ankle_height",
            ),
            (
                "hip_offset_y = 0.09",
                "hip_offset_y = 90.0",
                "geometry.hip_offset_y",
            ),
            (
                "foot_centre_x = 0.02",
                "foot_centre_x = 0.2",
                "geometry.foot_centre_x",
            ),
            (
                "foot_thickness = 0.025",
                "foot_thickness = 0.07",
                "geometry.foot_thickness",
            ),
            (
                "head_height = 0.13",
                "head_height = -0.1",
                "geometry.head_height",
            ),
            ("thigh = 4.0", "thigh = 0.0", "mass.thigh"),
            ("damping = 0.5", "damping = -0.5", "drive.damping"),
            (
                "torque_limit = 100.0",
                "torque_limit = 0.0",
                "joint[0].torque_limit",
            ),
        ] {
            let text = COMMITTED.replacen(from, to, 1);
            assert_ne!(text, COMMITTED, "{from} not found");
            let err = RobotModel::from_toml_str(&text, ORIGIN).unwrap_err();
            assert!(
                matches!(&err, RobotModelError::OutOfRange { field: f, .. } if f == field),
                "{err:?}"
            );
            let msg = err.to_string();
            assert!(msg.contains(field) && msg.contains("allowed:"), "{msg}");
        }
    }

    #[test]
    fn format_version_is_checked() {
        let text = COMMITTED.replace("format_version = 1", "format_version = 2");
        let msg = load_err(&text);
        assert!(msg.contains("format_version"), "{msg}");
    }

    /// The committed file with one number replaced (`section.key`, or `joint.key` of joint 0).
    fn with_value(field: &str, value: f64) -> String {
        let mut table: toml::Table = toml::from_str(COMMITTED).unwrap();
        let (section, key) = field.split_once('.').unwrap();
        let target = if section == "joint" {
            table["joint"].as_array_mut().unwrap()[0]
                .as_table_mut()
                .unwrap()
        } else {
            table[section].as_table_mut().unwrap()
        };
        assert!(target.contains_key(key), "{field} is not in robot.toml");
        target.insert(key.into(), toml::Value::Float(value));
        toml::to_string(&table).unwrap()
    }

    /// An imported robot's file with one chain number replaced; the field's name in messages.
    fn with_chain_value(field: &str, value: f64) -> (String, &'static str) {
        let rec = crate::import::testing::record(1, 0.004, 0.0);
        let text = crate::import::robot_file(&rec, "mini.xml", "map.toml")
            .unwrap()
            .text;
        let mut table: toml::Table = toml::from_str(&text).unwrap();
        let left = table["chain"]["left"].as_table_mut().unwrap();
        match field {
            "chain.coordinate" => {
                let joint = left["joint"].as_array_mut().unwrap()[0]
                    .as_table_mut()
                    .unwrap();
                joint["anchor"].as_array_mut().unwrap()[0] = toml::Value::Float(value);
                (
                    toml::to_string(&table).unwrap(),
                    "chain.left.joint[0].anchor",
                )
            }
            "chain.sole_length" | "chain.sole_width" => {
                let key = field.trim_start_matches("chain.");
                left.insert(key.into(), toml::Value::Float(value));
                let name = if key == "sole_length" {
                    "chain.left.sole_length"
                } else {
                    "chain.left.sole_width"
                };
                (toml::to_string(&table).unwrap(), name)
            }
            _ => panic!("{field} has no test here"),
        }
    }

    #[test]
    fn every_bound_of_the_table_is_applied_and_named() {
        for (field, b) in FIELD_BOUNDS.into_iter().chain(CHAIN_BOUNDS) {
            if field.starts_with("chain.") {
                for value in [b.lo - 1.0, b.hi * 1.5 + 1.0, f64::NAN] {
                    let (text, name) = with_chain_value(field, value);
                    let msg = load_err(&text);
                    assert!(msg.contains(name), "{field} = {value}: {msg}");
                }
                continue;
            }
            let outside = [
                if b.lo_open { b.lo } else { b.lo - 1.0 },
                b.hi * 1.5 + 1.0,
                f64::NAN,
            ];
            for value in outside {
                let msg = load_err(&with_value(field, value));
                let name = field.replace("joint.", "joint[0].");
                assert!(msg.contains(&name), "{field} = {value}: {msg}");
            }
        }
    }

    #[test]
    fn generated_robot_limits_are_committed() {
        let committed = include_str!("../../../sim_host/src/sim_host/simulation/robot_limits.py");
        assert!(
            committed == robot_limits_python(),
            "sim_host/src/sim_host/simulation/robot_limits.py is stale: regenerate it with `make wire` \
             (dmpwalk schema --robot-limits > sim_host/src/sim_host/simulation/robot_limits.py)"
        );
    }
}
