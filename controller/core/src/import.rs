//! From an imported model's record to a robot file: what `dmpwalk robot import` writes.
//!
//! The sim host's importer (`python -m sim_host.simulation.importer --mjcf FILE --map MAP.toml`)
//! compiles the user's MJCF with MuJoCo and prints a [`RobotImport`] record (JSON, schema
//! [`SCHEMA`]): per leg the six joints' axes (with the model's sign), anchors, ranges and torque
//! limits, the sole under the ankle, the masses and the standing heights, all in the pelvis frame
//! at q = 0. [`robot_file`] turns it into the text of a robot file (`robot.toml`'s schema plus
//! `[source]` and `[chain.left]`/`[chain.right]`, see [`crate::robot`]) after checking the chains
//! ([`crate::chain::check_chain`]). This module parses nothing and reads no file: the lab crate
//! runs the importer and writes the result.
//!
//! The existing sections are filled so that everything that reads `robot.toml` keeps working:
//! - `[geometry]`: the leg lengths are the chains' best fit ([`crate::chain::fit`]); the foot is
//!   the sole's box; `foot_thickness` (not in the record) is a quarter of the ankle height;
//!   `torso_height` is chosen so that the point-mass centre of mass of
//!   [`crate::robot::RobotModel::com_height_above_hip`] equals the model's at the standing pose
//!   (straight legs); `torso_width`/`torso_depth`/`head_height` are shape-only placeholders.
//! - `[mass]`: one leg's mass split thigh 45 %, shank 35 %, foot 20 % (a typical humanoid's
//!   proportions; only the centre-of-mass estimate uses the split); the rest of the robot
//!   pelvis 30 %, torso 70 %. The total is the model's.
//! - `[[joint]]`: the wire's names, ranges converted to the wire's sign and clipped to what the IK
//!   accepts ([`crate::robot::joint_range_bounds`]); a joint without a range gets the whole
//!   accepted interval, one without a torque limit gets `total_mass · g · leg length` (the torque
//!   that holds the whole robot on a leg-length lever).
//! - `[drive]`: zeros (the model's own joint dynamics apply).

use std::fmt::Write as _;

use ipc_schema::{JOINT_NAMES, LEG_JOINTS};
use serde::Deserialize;

use crate::chain::{
    check_chain, fit, ChainError, ChainJoint, ChainReport, LegChain, CANONICAL_AXES, ROLES,
};
use crate::leg::{Leg, PerLeg};
use crate::robot::{joint_range_bounds, leg_joint, FORMAT_VERSION};

/// The record's schema name.
pub const SCHEMA: &str = "dmpwalk.robot_import/1";
/// Standard gravity (m/s²), for the default torque limit.
const G: f64 = 9.81;
/// One leg's mass split (thigh, shank, foot).
pub const LEG_SPLIT: [f64; 3] = [0.45, 0.35, 0.20];
/// The upper body's split (pelvis, torso).
pub const UPPER_SPLIT: [f64; 2] = [0.3, 0.7];

/// The importer's record (see the module doc).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotImport {
    /// [`SCHEMA`].
    pub schema: String,
    /// The model files.
    pub source: ImportSource,
    /// The model's name.
    pub name: String,
    /// The pelvis body.
    pub pelvis: String,
    /// Whole robot (kg).
    pub total_mass: f64,
    /// One leg (kg).
    pub leg_mass: f64,
    /// Heights at the standing pose.
    pub standing: Standing,
    /// The legs.
    pub legs: ImportLegs,
    /// Joints held at a posture (arms, head).
    pub held: Vec<Held>,
    /// MuJoCo's FK at sampled joint angles (with `--fk-samples`).
    #[serde(default)]
    pub fk_samples: Vec<FkSample>,
}

/// The model files, absolute, with their hashes.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportSource {
    /// The MJCF.
    pub mjcf: String,
    /// Its SHA-256.
    pub sha256: String,
    /// The map.
    pub map: String,
    /// Its SHA-256.
    pub map_sha256: String,
}

/// Heights above the ground at the standing pose (m).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Standing {
    /// The pelvis body's origin.
    pub pelvis_height: f64,
    /// The whole robot's centre of mass.
    pub com_height: f64,
}

/// Both legs.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportLegs {
    /// Left.
    pub left: ImportLeg,
    /// Right.
    pub right: ImportLeg,
}

/// One leg.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportLeg {
    /// Hip yaw … ankle roll.
    pub joints: Vec<ImportJoint>,
    /// The sole.
    pub sole: ImportSole,
}

/// One leg joint as the model has it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportJoint {
    /// The model's joint name.
    pub name: String,
    /// Unit axis, the model's sign.
    pub axis: [f64; 3],
    /// A point on the axis.
    pub anchor: [f64; 3],
    /// The model's range (model sign), if limited.
    pub range: Option<[f64; 2]>,
    /// The model's torque limit, if any.
    pub torque_limit: Option<f64>,
}

/// The sole under the ankle.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportSole {
    /// The sole geoms.
    pub geoms: Vec<String>,
    /// The sole plane's point below the ankle-roll anchor.
    pub reference: [f64; 3],
    /// The sole's centre on its plane.
    pub centre: [f64; 3],
    /// Extent along x.
    pub length: f64,
    /// Extent along y.
    pub width: f64,
}

/// A held joint.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Held {
    /// The model's joint name.
    pub name: String,
    /// Its posture (rad).
    pub posture: f64,
}

/// MuJoCo's foot pose at one configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkSample {
    /// `"left"` or `"right"`.
    pub leg: String,
    /// The leg's six joint angles, the model's sign.
    pub q: [f64; 6],
    /// The foot reference point.
    pub reference: [f64; 3],
    /// The foot's rotation, row-major (columns are the foot's axes).
    pub rotation: [[f64; 3]; 3],
}

/// Why a record could not become a robot file. Each names the joint or value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImportError {
    /// Not the schema this writer understands.
    #[error("the importer's record has schema \"{found}\"; this dmpwalk reads \"{SCHEMA}\"")]
    Schema {
        /// The record's.
        found: String,
    },
    /// Not six joints in a leg.
    #[error(
        "{leg} leg has {found} joints in the record; expected 6 (hip yaw, hip roll, hip pitch, \
         knee, ankle pitch, ankle roll)"
    )]
    JointCount {
        /// The leg.
        leg: Leg,
        /// How many.
        found: usize,
    },
    /// The chain check failed.
    #[error("{0}")]
    Chain(#[from] ChainError),
    /// A joint's range (in the wire's sign, after clipping to what the IK accepts) leaves out 0,
    /// the straight-leg pose.
    #[error(
        "{leg} leg, {role} joint \"{name}\": range {range:?} (wire sign, clipped to {allowed}) \
         does not contain 0, the straight-leg pose at q = 0"
    )]
    Range {
        /// The leg.
        leg: Leg,
        /// The role.
        role: &'static str,
        /// The model's name.
        name: String,
        /// The range after conversion and clipping.
        range: [f64; 2],
        /// The accepted interval.
        allowed: &'static str,
    },
    /// A number that must be positive and finite is not.
    #[error("the importer's {what} = {value} is not a positive finite number")]
    Value {
        /// Which.
        what: String,
        /// Its value.
        value: f64,
    },
}

/// What [`robot_file`] made: the file's text, the chain check's measurements, and notes on what
/// was clipped or defaulted (also in the file's header).
#[derive(Debug, Clone, PartialEq)]
pub struct RobotFile {
    /// The robot file.
    pub text: String,
    /// The offsets measured.
    pub report: ChainReport,
    /// One line per clipped range or defaulted torque limit.
    pub notes: Vec<String>,
}

/// The sign of joint `k`'s axis relative to its role's canonical axis.
fn sign_of(axis: &[f64; 3], k: usize) -> f64 {
    if crate::chain::dot(axis, &CANONICAL_AXES[k]) < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// The record's legs as chains (the wire sign of each joint from its axis).
pub fn chains(record: &RobotImport) -> Result<PerLeg<LegChain>, ImportError> {
    let leg = |side: Leg, l: &ImportLeg| -> Result<LegChain, ImportError> {
        if l.joints.len() != LEG_JOINTS {
            return Err(ImportError::JointCount {
                leg: side,
                found: l.joints.len(),
            });
        }
        Ok(LegChain {
            joints: core::array::from_fn(|k| {
                let j = &l.joints[k];
                ChainJoint {
                    name: j.name.clone(),
                    axis: j.axis,
                    anchor: j.anchor,
                    sign: sign_of(&j.axis, k),
                }
            }),
            sole_geoms: l.sole.geoms.clone(),
            sole_reference: l.sole.reference,
            sole_centre: l.sole.centre,
            sole_length: l.sole.length,
            sole_width: l.sole.width,
        })
    };
    Ok(PerLeg {
        left: leg(Leg::Left, &record.legs.left)?,
        right: leg(Leg::Right, &record.legs.right)?,
    })
}

fn v3(p: &[f64; 3]) -> String {
    format!("[{:?}, {:?}, {:?}]", p[0], p[1], p[2])
}

fn positive(what: &str, value: f64) -> Result<f64, ImportError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ImportError::Value {
            what: what.to_string(),
            value,
        })
    }
}

/// The robot file for `record`; `mjcf` and `map` are the model files' paths relative to the
/// robot file's directory (as `[source]` records them).
pub fn robot_file(record: &RobotImport, mjcf: &str, map: &str) -> Result<RobotFile, ImportError> {
    if record.schema != SCHEMA {
        return Err(ImportError::Schema {
            found: record.schema.clone(),
        });
    }
    let legs = chains(record)?;
    let report = check_chain(&legs)?;
    let f = fit(&legs);
    let total = positive("total_mass", record.total_mass)?;
    let leg_mass = positive("leg_mass", record.leg_mass)?;
    let upper = positive("total_mass - 2 leg_mass", total - 2.0 * leg_mass)?;
    let mut notes = Vec::new();

    // The leg length: the hip centre's height above the sole at q = 0.
    let leg_length = f.thigh_length + f.shank_length + f.ankle_height;
    let default_torque = total * G * leg_length;

    // Joints in wire order.
    let mut joints = String::new();
    for (side, l) in [
        (Leg::Left, &record.legs.left),
        (Leg::Right, &record.legs.right),
    ] {
        let chain = &legs[side];
        for (k, j) in l.joints.iter().enumerate() {
            let wire = JOINT_NAMES[side.joint_offset() + k];
            let sign = chain.joints[k].sign;
            let (bounds, allowed) = joint_range_bounds(k);
            let range = match j.range {
                Some([lo, hi]) if sign > 0.0 => [lo, hi],
                Some([lo, hi]) => [-hi, -lo],
                None => {
                    notes.push(format!(
                        "{wire} ({}): no range in the model; using {allowed}",
                        j.name
                    ));
                    [bounds.lo, bounds.hi]
                }
            };
            let clipped = [range[0].max(bounds.lo), range[1].min(bounds.hi)];
            if clipped != range {
                notes.push(format!(
                    "{wire} ({}): range {range:?} (wire sign) clipped to {clipped:?}, within {allowed}",
                    j.name
                ));
            }
            if !(clipped[0] <= 0.0 && 0.0 <= clipped[1] && clipped[0] < clipped[1]) {
                return Err(ImportError::Range {
                    leg: side,
                    role: ROLES[k],
                    name: j.name.clone(),
                    range: clipped,
                    allowed,
                });
            }
            let torque = match j.torque_limit {
                Some(t) => positive(&format!("{} torque_limit", j.name), t)?,
                None => {
                    notes.push(format!(
                        "{wire} ({}): no torque limit in the model; using total_mass·g·leg length = {default_torque:.3} N·m",
                        j.name
                    ));
                    default_torque
                }
            };
            let _ = writeln!(
                joints,
                "[[joint]]\nname = \"{wire}\"    # {} (sign {:+})\nrange = [{:?}, {:?}]\ntorque_limit = {:?}",
                j.name, sign as i64, clipped[0], clipped[1], torque
            );
        }
    }

    // Masses and the torso height that reproduces the standing centre of mass.
    let [thigh, shank, foot] = LEG_SPLIT.map(|s| s * leg_mass);
    let [pelvis, torso] = UPPER_SPLIT.map(|s| s * upper);
    let (a, b, h) = (f.thigh_length, f.shank_length, f.ankle_height);
    let foot_thickness = 0.25 * h;
    let legs_moment = thigh * (-0.5 * a)
        + shank * (-(a + 0.5 * b))
        + foot * (-(a + b + h) + 0.5 * foot_thickness);
    let hip_z = 0.5
        * (legs.left.joints[leg_joint::HIP_PITCH].anchor[2]
            + legs.right.joints[leg_joint::HIP_PITCH].anchor[2]);
    let com_above_hip = record.standing.com_height - (record.standing.pelvis_height + hip_z);
    let mut torso_height = 2.0 * (total * com_above_hip - 2.0 * legs_moment) / torso;
    if !(torso_height.is_finite() && torso_height > 0.0) {
        notes.push(format!(
            "the standing centre of mass ({com_above_hip:.4} m above the hips) is too low for the \
             point-mass model; torso_height set to 0.01 m"
        ));
        torso_height = 0.01;
    }
    let mean = |g: &dyn Fn(&ImportSole) -> f64| {
        0.5 * (g(&record.legs.left.sole) + g(&record.legs.right.sole))
    };
    let foot_length = positive("sole length", mean(&|s| s.length))?;
    let foot_width = positive("sole width", mean(&|s| s.width))?;
    let foot_centre_x = mean(&|s| s.centre[0] - s.reference[0]);

    let src = &record.source;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Robot \"{}\", imported by `dmpwalk robot import` from\n#   {} (sha256 {})\n# with the map\n#   {} (sha256 {})\n\
         # (paths relative to this file).\n\
         # Re-import instead of editing: [chain.*] is the model's, the other sections are fitted to it\n\
         # (see dmpwalk_core::import for the rules). Pelvis body \"{}\"; offsets where the closed-form IK\n\
         # assumes axes meet (largest allowed {:.6} m):",
        record.name, mjcf, src.sha256, map, src.map_sha256, record.pelvis, report.max_offset
    );
    for o in &report.offsets {
        let _ = writeln!(s, "#   {} leg: {} = {:.6} m", o.leg, o.what, o.size);
    }
    for n in &notes {
        let _ = writeln!(s, "# note: {n}");
    }
    if !record.held.is_empty() {
        let held: Vec<String> = record
            .held
            .iter()
            .map(|h| format!("{} = {:?}", h.name, h.posture))
            .collect();
        let _ = writeln!(
            s,
            "# held by the sim host (from the map): {}",
            held.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "format_version = {FORMAT_VERSION}\nname = {:?}\n",
        record.name
    );
    let _ = writeln!(
        s,
        "[source]\nmjcf = {mjcf:?}\nmap = {map:?}\nsha256 = {:?}\nmap_sha256 = {:?}\n",
        src.sha256, src.map_sha256
    );
    let _ = writeln!(
        s,
        "[geometry]    # best fit of the chains below\nhip_offset_y = {:?}\nthigh_length = {:?}\nshank_length = {:?}\n\
         ankle_height = {:?}\nfoot_length = {:?}\nfoot_width = {:?}\nfoot_thickness = {:?}\nfoot_centre_x = {:?}\n\
         torso_height = {:?}    # gives the model's standing centre of mass\ntorso_width = {:?}\ntorso_depth = {:?}\nhead_height = 0.0\n",
        f.hip_offset_y, a, b, h, foot_length, foot_width, foot_thickness, foot_centre_x, torso_height,
        4.0 * f.hip_offset_y, foot_length
    );
    let _ = writeln!(
        s,
        "[mass]    # total {total:?} kg; legs split {LEG_SPLIT:?}, the rest {UPPER_SPLIT:?}\npelvis = {pelvis:?}\ntorso = {torso:?}\n\
         thigh = {thigh:?}\nshank = {shank:?}\nfoot = {foot:?}\n"
    );
    s.push_str(&joints);
    s.push_str(
        "\n[drive]    # the model's own joint dynamics apply\narmature = 0.0\ndamping = 0.0\n",
    );
    for side in Leg::BOTH {
        let c = &legs[side];
        let geoms: Vec<String> = c.sole_geoms.iter().map(|g| format!("{g:?}")).collect();
        let _ = writeln!(
            s,
            "\n[chain.{}]\nsole_geoms = [{}]\nsole_reference = {}\nsole_centre = {}\nsole_length = {:?}\nsole_width = {:?}",
            side.name(),
            geoms.join(", "),
            v3(&c.sole_reference),
            v3(&c.sole_centre),
            c.sole_length,
            c.sole_width
        );
        for j in &c.joints {
            let _ = writeln!(
                s,
                "[[chain.{}.joint]]\nname = {:?}\naxis = {}\nanchor = {}\nsign = {}",
                side.name(),
                j.name,
                v3(&j.axis),
                v3(&j.anchor),
                j.sign as i64
            );
        }
    }
    Ok(RobotFile {
        text: s,
        report,
        notes,
    })
}

/// Hand-made records for the tests: a small biped (about 0.4 m of leg, 3 kg) with signed axes, an
/// offset between hip yaw and hip roll and slightly tilted pitch axes, drawn from a seed.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    /// SplitMix64, uniform in [0, 1).
    pub struct Rng(pub u64);
    impl Rng {
        pub fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        pub fn in_range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    /// Wire-sign ranges of one leg (left; the right's yaw and roll are mirrored).
    pub const WIRE_RANGES: [[f64; 2]; 6] = [
        [-0.6, 0.6],
        [-0.35, 0.5],
        [-1.8, 0.6],
        [0.0, 2.2],
        [-0.9, 0.6],
        [-0.35, 0.35],
    ];

    fn unit(v: [f64; 3]) -> [f64; 3] {
        let n = crate::chain::norm(&v);
        v.map(|x| x / n)
    }

    /// The left leg's joints and sole: `offset` (m) between the hip yaw and hip roll axes, axis
    /// tilts up to `tilt` (rad), signs and anchor slides drawn from `rng`.
    fn left_leg(rng: &mut Rng, offset: f64, tilt: f64) -> ImportLeg {
        let hip = [rng.in_range(-0.003, 0.003), 0.05, -0.045];
        let (thigh, shank, ankle) = (0.16, 0.15, 0.035);
        let yaw_anchor = [hip[0], hip[1] - offset, -0.02];
        let anchors = [
            yaw_anchor,
            hip,
            hip,
            [hip[0] + rng.in_range(-0.002, 0.002), hip[1], hip[2] - thigh],
            [hip[0], hip[1], hip[2] - thigh - shank],
            [
                hip[0] + rng.in_range(-3e-4, 3e-4),
                hip[1],
                hip[2] - thigh - shank,
            ],
        ];
        let joints = (0..6)
            .map(|k| {
                let mut axis = CANONICAL_AXES[k];
                for a in &mut axis {
                    *a += rng.in_range(-tilt, tilt);
                }
                let axis = unit(axis);
                let flip = if rng.next() < 0.5 { -1.0 } else { 1.0 };
                let axis = axis.map(|a| flip * a);
                let slide = rng.in_range(-0.01, 0.01);
                let anchor = core::array::from_fn(|i| anchors[k][i] + slide * axis[i]);
                let [lo, hi] = WIRE_RANGES[k];
                ImportJoint {
                    name: format!("l_{}", ROLES[k].replace(' ', "_")),
                    axis,
                    anchor,
                    range: Some(if flip > 0.0 { [lo, hi] } else { [-hi, -lo] }),
                    torque_limit: if k == 0 { None } else { Some(8.0) },
                }
            })
            .collect();
        let a = anchors[5];
        let reference = [a[0], a[1], a[2] - ankle];
        ImportLeg {
            joints,
            sole: ImportSole {
                geoms: vec!["l_sole_front".into(), "l_sole_back".into()],
                reference,
                centre: [reference[0] + 0.01, reference[1], reference[2]],
                length: 0.1,
                width: 0.05,
            },
        }
    }

    /// The mirror image of a left leg (y → −y; axes as pseudovectors, so ranges stay).
    fn mirrored(left: &ImportLeg) -> ImportLeg {
        let m = |p: &[f64; 3]| [p[0], -p[1], p[2]];
        ImportLeg {
            joints: left
                .joints
                .iter()
                .map(|j| ImportJoint {
                    name: j.name.replacen("l_", "r_", 1),
                    axis: [-j.axis[0], j.axis[1], -j.axis[2]],
                    anchor: m(&j.anchor),
                    range: j.range,
                    torque_limit: j.torque_limit,
                })
                .collect(),
            sole: ImportSole {
                geoms: vec!["r_sole_front".into(), "r_sole_back".into()],
                reference: m(&left.sole.reference),
                centre: m(&left.sole.centre),
                length: left.sole.length,
                width: left.sole.width,
            },
        }
    }

    /// A record drawn from `seed`.
    pub fn record(seed: u64, offset: f64, tilt: f64) -> RobotImport {
        let mut rng = Rng(seed);
        let left = left_leg(&mut rng, offset, tilt);
        let right = mirrored(&left);
        RobotImport {
            schema: SCHEMA.into(),
            source: ImportSource {
                mjcf: "/robots/mini/mini.xml".into(),
                sha256: "ab".repeat(32),
                map: "/robots/mini/map.toml".into(),
                map_sha256: "cd".repeat(32),
            },
            name: "mini".into(),
            pelvis: "pelvis".into(),
            total_mass: 3.0,
            leg_mass: 0.6,
            standing: Standing {
                pelvis_height: 0.415,
                com_height: 0.36,
            },
            legs: ImportLegs { left, right },
            held: vec![Held {
                name: "l_shoulder".into(),
                posture: 0.1,
            }],
            fk_samples: Vec::new(),
        }
    }

    /// The robot model of a record drawn from `seed`.
    pub fn model(seed: u64, offset: f64, tilt: f64) -> crate::robot::RobotModel {
        let file = robot_file(&record(seed, offset, tilt), "mini.xml", "map.toml")
            .unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        crate::robot::RobotModel::from_toml_str(&file.text, "mini/robot.toml")
            .unwrap_or_else(|e| panic!("seed {seed}: {e}\n{}", file.text))
    }
}

#[cfg(test)]
mod tests {
    use super::testing::*;
    use super::*;
    use crate::robot::RobotModel;

    #[test]
    fn a_record_becomes_a_robot_file_that_loads_with_its_chain() {
        let rec = record(1, 0.006, 0.01);
        let file = robot_file(&rec, "mini.xml", "map.toml").unwrap();
        let robot = RobotModel::from_toml_str(&file.text, "mini/robot.toml").unwrap();
        assert_eq!(robot.name, "mini");
        let src = robot.source.as_ref().unwrap();
        assert_eq!(
            (src.mjcf.as_str(), src.map.as_str()),
            ("mini.xml", "map.toml")
        );
        assert_eq!(src.sha256, "ab".repeat(32));
        let chain = robot.chain.as_ref().unwrap();
        for (k, j) in chain.left.joints.iter().enumerate() {
            assert_eq!(j.name, rec.legs.left.joints[k].name);
            assert_eq!(j.axis, rec.legs.left.joints[k].axis);
            // Wire ranges: the model's converted by the sign, back to the wire's.
            assert_eq!(
                [robot.joints[k].lo, robot.joints[k].hi],
                WIRE_RANGES[k],
                "joint {k}"
            );
        }
        assert!((robot.total_mass() - 3.0).abs() < 1e-12);
        // The point-mass centre of mass reproduces the standing one (straight legs).
        let hip_z = chain.left.joints[2].anchor[2];
        let hip_height = robot.straight_leg_hip_height();
        let com = robot.com_height_above_hip(hip_height);
        assert!((com - (0.36 - (0.415 + hip_z))).abs() < 1e-9, "{com}");
        // Geometry: the hand-made leg's lengths (up to the axis tilts).
        assert!((robot.geometry.thigh_length - 0.16).abs() < 3e-3);
        assert!((robot.geometry.ankle_height - 0.035).abs() < 3e-3);
        // The defaulted torque limit is noted, with its rule.
        assert!(file
            .notes
            .iter()
            .any(|n| n.contains("left_hip_yaw") && n.contains("torque")));
        assert!(file
            .text
            .contains("hip yaw (l_hip_yaw) to hip roll (l_hip_roll) axis distance"));
        assert_eq!(file.report.offsets.len(), 16);
    }

    #[test]
    fn structural_errors_name_the_joint_and_what_was_expected() {
        // A leg in the wrong order: hip roll and hip pitch swapped.
        let mut rec = record(2, 0.004, 0.0);
        rec.legs.left.joints.swap(1, 2);
        let msg = robot_file(&rec, "m", "m").unwrap_err().to_string();
        assert!(
            msg.contains("left leg, hip roll joint \"l_hip_pitch\"") && msg.contains("±x"),
            "{msg}"
        );
        // A missing joint.
        let mut rec = record(2, 0.004, 0.0);
        rec.legs.right.joints.pop();
        let msg = robot_file(&rec, "m", "m").unwrap_err().to_string();
        assert!(msg.contains("right leg has 5 joints"), "{msg}");
        // A knee not parallel to the hip pitch (but within its own axis tolerance).
        let mut rec = record(2, 0.004, 0.0);
        let s = rec.legs.left.joints[3].axis[1].signum();
        rec.legs.left.joints[3].axis = [0.0, s * 0.08f64.cos(), 0.08f64.sin()];
        let msg = robot_file(&rec, "m", "m").unwrap_err().to_string();
        assert!(
            msg.contains("knee joint \"l_knee\"") && msg.contains("parallel"),
            "{msg}"
        );
        // An offset far beyond what the refinement is for: the number is in the message.
        let rec = record(2, 0.05, 0.0);
        let msg = robot_file(&rec, "m", "m").unwrap_err().to_string();
        assert!(
            msg.contains("hip yaw (l_hip_yaw) to hip roll (l_hip_roll) axis distance is 0.05"),
            "{msg}"
        );
        // Legs that are not mirror images.
        let mut rec = record(2, 0.004, 0.0);
        rec.legs.right.joints[3].anchor[2] -= 0.02;
        let msg = robot_file(&rec, "m", "m").unwrap_err().to_string();
        assert!(
            msg.contains("not mirrored") && msg.contains("l_knee") && msg.contains("r_knee"),
            "{msg}"
        );
        // A knee that only hyperextends.
        let mut rec = record(2, 0.004, 0.0);
        let s = rec.legs.left.joints[3].axis[1].signum();
        rec.legs.left.joints[3].range = Some(if s > 0.0 { [-1.0, -0.1] } else { [0.1, 1.0] });
        let msg = robot_file(&rec, "m", "m").unwrap_err().to_string();
        assert!(
            msg.contains("knee joint \"l_knee\"") && msg.contains("does not contain 0"),
            "{msg}"
        );
        let mut rec = record(2, 0.004, 0.0);
        rec.schema = "other/2".into();
        assert!(matches!(
            robot_file(&rec, "m", "m"),
            Err(ImportError::Schema { .. })
        ));
    }
}
