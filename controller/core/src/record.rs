//! The per-tick record and its one column table.
//!
//! [`TickRecord`] is what the loop saw and the controller did in one tick, filled in place inside
//! the tick (plain `Copy` data, no allocation) and handed to the runtime's telemetry writer. What
//! the writer derives from it off the loop (the measured feet by forward kinematics, the pelvis
//! attitude as roll, pitch and yaw) is [`Derived`].
//!
//! [`columns`] is the one description of a row: every column's CSV name, its place in the MCAP
//! message's JSON tree, its unit and meaning, and its value ([`Field::get`]). The runtime
//! generates the CSV header and rows, the MCAP JSON Schema and messages, and its typed reader
//! from it, so the two files always hold the same columns.
//!
//! ```
//! use dmpwalk_core::record::{columns, Field, TickRecord, Derived, Value};
//! let r = TickRecord { seq: 7, ..TickRecord::zeroed() };
//! let seq = columns().iter().find(|c| c.field == Field::Seq).unwrap();
//! assert_eq!(seq.name, "seq");
//! assert_eq!(seq.field.get(&r, &Derived::default()), Value::Unsigned(7));
//! ```

use std::sync::OnceLock;

use ipc_schema::{JOINT_COUNT, JOINT_NAMES, LEG_JOINTS};

use crate::fall::tilt_from_quaternion;
use crate::feedback;
use crate::gait::pattern::Feet;
use crate::ik::LegKinematics;
use crate::leg::{Leg, PerLeg};
use crate::state::ControllerState;

/// One tick, as the loop saw it. Plain data, `Copy`: filled in place in the tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Sensor sequence number answered.
    pub seq: u64,
    /// Sensor time (s).
    pub time: f64,
    /// Controller state.
    pub state: ControllerState,
    /// Left-leg oscillator phase φ (rad).
    pub phase: f64,
    /// Oscillator frequency ω (rad/s).
    pub omega: f64,
    /// The six DMPs' outputs y (m, hip frame).
    pub dmp_y: Feet,
    /// The six DMPs' offsets g (m).
    pub dmp_g: Feet,
    /// The six DMPs' amplitudes r (m).
    pub dmp_r: Feet,
    /// Foot targets in the hip frame (m).
    pub foot_target: Feet,
    /// Joint position setpoints (rad).
    pub q_des: [f64; JOINT_COUNT],
    /// Measured joint positions (rad).
    pub q: [f64; JOINT_COUNT],
    /// Contact flags (the wire's 0/1).
    pub contact: PerLeg<u32>,
    /// Normal foot forces (N).
    pub foot_force: PerLeg<f64>,
    /// Pelvis position, world (m).
    pub pelvis: [f64; 3],
    /// Torso tilt (rad).
    pub tilt: f64,
    /// Pelvis orientation, world from pelvis (w, x, y, z); the files hold it as roll, pitch and
    /// yaw ([`Derived::rpy`]).
    pub orientation: [f64; 4],
    /// IK flags per leg (bits of [`crate::ik::IkFlags`]).
    pub ik_flags: PerLeg<u16>,
    /// The foot whose Z DMP the ground adaptation adjusted at this tick, if one was.
    pub adjust_foot: Option<Leg>,
    /// That DMP's offset g before and after (m).
    pub adjust_g: [f64; 2],
    /// That DMP's amplitude r before and after (m).
    pub adjust_r: [f64; 2],
    /// Estimated ground height under each foot relative to the nominal level (m).
    pub ground: PerLeg<f64>,
    /// The body's shift towards the support's ground (m).
    pub body: f64,
    /// Balance feedback, columns [`crate::feedback::TELEMETRY_COLUMNS`] (zero when off).
    pub feedback: [f64; crate::feedback::TELEMETRY_COLUMNS.len()],
    /// Wake-up lateness (ns; 0 in lockstep).
    pub lateness_ns: u64,
    /// Compute time of the previous tick (ns).
    pub compute_ns: u64,
    /// 1 if this tick ran on the last good sample inside a gap in the samples (ridden through).
    pub ridden_through: u32,
    /// Gaps in the sensor samples so far.
    pub link_gaps: u64,
    /// Safe stops so far.
    pub safe_stops: u64,
}

impl TickRecord {
    /// All zero (the orientation upright, no adjustment).
    pub const fn zeroed() -> Self {
        Self {
            seq: 0,
            time: 0.0,
            state: ControllerState::Waiting,
            phase: 0.0,
            omega: 0.0,
            dmp_y: PerLeg::splat([0.0; 3]),
            dmp_g: PerLeg::splat([0.0; 3]),
            dmp_r: PerLeg::splat([0.0; 3]),
            foot_target: PerLeg::splat([0.0; 3]),
            q_des: [0.0; JOINT_COUNT],
            q: [0.0; JOINT_COUNT],
            contact: PerLeg::splat(0),
            foot_force: PerLeg::splat(0.0),
            pelvis: [0.0; 3],
            tilt: 0.0,
            orientation: [1.0, 0.0, 0.0, 0.0],
            ik_flags: PerLeg::splat(0),
            adjust_foot: None,
            adjust_g: [0.0; 2],
            adjust_r: [0.0; 2],
            ground: PerLeg::splat(0.0),
            body: 0.0,
            feedback: [0.0; crate::feedback::TELEMETRY_COLUMNS.len()],
            lateness_ns: 0,
            compute_ns: 0,
            ridden_through: 0,
            link_gaps: 0,
            safe_stops: 0,
        }
    }

    /// The sample's part of the record: what the sensor sample held and the command sent.
    pub fn fill_io(
        &mut self,
        sample: &ipc_schema::SensorSample,
        command: &ipc_schema::CommandSample,
    ) {
        self.seq = sample.seq;
        self.time = sample.time;
        self.q_des = command.q_des;
        self.q = sample.q;
        self.contact = PerLeg::from_array(sample.foot_contact);
        self.foot_force = PerLeg::from_array(sample.foot_force);
        self.pelvis = sample.pelvis_position;
        self.tilt = tilt_from_quaternion(&sample.pelvis_orientation);
        self.orientation = sample.pelvis_orientation;
    }
}

/// What the writer derives from a record, off the loop.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Derived {
    /// The feet in the hip frame by forward kinematics of the measured joints (m).
    pub feet_measured: Feet,
    /// The pelvis attitude as roll, pitch, yaw (rad, ZYX).
    pub rpy: [f64; 3],
}

impl Derived {
    /// What `r` gives with the robot's leg kinematics.
    pub fn of(r: &TickRecord, kin: &LegKinematics) -> Self {
        Self {
            feet_measured: PerLeg::from_fn(|leg| {
                let o = leg.joint_offset();
                let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| r.q[o + j]);
                kin.fk(leg, &q).sole
            }),
            rpy: roll_pitch_yaw(&r.orientation),
        }
    }
}

/// Roll, pitch, yaw (rad, ZYX) of the unit quaternion (w, x, y, z).
pub fn roll_pitch_yaw(q: &[f64; 4]) -> [f64; 3] {
    let [qw, qx, qy, qz] = *q;
    let roll = (2.0 * (qw * qx + qy * qz)).atan2(1.0 - 2.0 * (qx * qx + qy * qy));
    let pitch = (2.0 * (qw * qy - qz * qx)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    [roll, pitch, yaw]
}

/// A column's value: integers stay integers in both files.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    /// A count, sequence number, flag or state.
    Unsigned(u64),
    /// An integer that may be negative (-1: none).
    Signed(i64),
    /// A measurement; non-finite values are `null` in JSON.
    Float(f64),
}

impl Value {
    /// As a number (the typed reader's columns).
    pub fn as_f64(self) -> f64 {
        match self {
            Value::Unsigned(v) => v as f64,
            Value::Signed(v) => v as f64,
            Value::Float(v) => v,
        }
    }
}

impl std::fmt::Display for Value {
    /// The CSV text: Rust's shortest round-trip representation.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Value::Unsigned(v) => write!(f, "{v}"),
            Value::Signed(v) => write!(f, "{v}"),
            Value::Float(v) => write!(f, "{v}"),
        }
    }
}

/// What a column holds: a place in the record or in what is derived from it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Field {
    /// [`TickRecord::seq`].
    Seq,
    /// [`TickRecord::time`].
    Time,
    /// [`TickRecord::state`], as the wire's number.
    State,
    /// [`TickRecord::phase`].
    Phase,
    /// [`TickRecord::omega`].
    Omega,
    /// [`TickRecord::dmp_y`] of a leg's axis (0 x, 1 y, 2 z).
    DmpY(Leg, usize),
    /// [`TickRecord::dmp_g`].
    DmpG(Leg, usize),
    /// [`TickRecord::dmp_r`].
    DmpR(Leg, usize),
    /// [`TickRecord::foot_target`].
    Target(Leg, usize),
    /// [`TickRecord::q_des`] of a joint (wire order).
    QDes(usize),
    /// [`TickRecord::q`].
    Q(usize),
    /// [`TickRecord::contact`].
    Contact(Leg),
    /// [`TickRecord::foot_force`].
    Force(Leg),
    /// [`TickRecord::pelvis`] along an axis.
    Pelvis(usize),
    /// [`TickRecord::tilt`].
    Tilt,
    /// [`Derived::rpy`]: 0 roll, 1 pitch, 2 yaw.
    Attitude(usize),
    /// [`TickRecord::ik_flags`].
    IkFlags(Leg),
    /// [`TickRecord::lateness_ns`].
    Lateness,
    /// [`TickRecord::compute_ns`].
    Compute,
    /// [`TickRecord::adjust_foot`]: 0 left, 1 right, -1 none.
    AdjustFoot,
    /// [`TickRecord::adjust_g`]: 0 before, 1 after.
    AdjustG(usize),
    /// [`TickRecord::adjust_r`]: 0 before, 1 after.
    AdjustR(usize),
    /// [`TickRecord::ground`].
    Ground(Leg),
    /// [`TickRecord::body`].
    BodyShift,
    /// [`TickRecord::ridden_through`].
    RiddenThrough,
    /// [`TickRecord::link_gaps`].
    LinkGaps,
    /// [`TickRecord::safe_stops`].
    SafeStops,
    /// [`TickRecord::feedback`], column `k` of [`crate::feedback::TELEMETRY_COLUMNS`].
    Feedback(usize),
    /// [`Derived::feet_measured`].
    Measured(Leg, usize),
}

impl Field {
    /// The column's value in a record and what was derived from it.
    pub fn get(self, r: &TickRecord, d: &Derived) -> Value {
        use Value::{Float, Signed, Unsigned};
        match self {
            Field::Seq => Unsigned(r.seq),
            Field::Time => Float(r.time),
            Field::State => Unsigned(r.state.wire().into()),
            Field::Phase => Float(r.phase),
            Field::Omega => Float(r.omega),
            Field::DmpY(leg, k) => Float(r.dmp_y[leg][k]),
            Field::DmpG(leg, k) => Float(r.dmp_g[leg][k]),
            Field::DmpR(leg, k) => Float(r.dmp_r[leg][k]),
            Field::Target(leg, k) => Float(r.foot_target[leg][k]),
            Field::QDes(j) => Float(r.q_des[j]),
            Field::Q(j) => Float(r.q[j]),
            Field::Contact(leg) => Unsigned(r.contact[leg].into()),
            Field::Force(leg) => Float(r.foot_force[leg]),
            Field::Pelvis(k) => Float(r.pelvis[k]),
            Field::Tilt => Float(r.tilt),
            Field::Attitude(k) => Float(d.rpy[k]),
            Field::IkFlags(leg) => Unsigned(r.ik_flags[leg].into()),
            Field::Lateness => Unsigned(r.lateness_ns),
            Field::Compute => Unsigned(r.compute_ns),
            Field::AdjustFoot => Signed(r.adjust_foot.map_or(-1, |leg| leg.index() as i64)),
            Field::AdjustG(k) => Float(r.adjust_g[k]),
            Field::AdjustR(k) => Float(r.adjust_r[k]),
            Field::Ground(leg) => Float(r.ground[leg]),
            Field::BodyShift => Float(r.body),
            Field::RiddenThrough => Unsigned(r.ridden_through.into()),
            Field::LinkGaps => Unsigned(r.link_gaps),
            Field::SafeStops => Unsigned(r.safe_stops),
            Field::Feedback(k) => Float(r.feedback[k]),
            Field::Measured(leg, k) => Float(d.feet_measured[leg][k]),
        }
    }
}

/// One column of the record's files.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// What it holds.
    pub field: Field,
    /// Its CSV name (`dmp_y_left_x`).
    pub name: String,
    /// Its place in the MCAP message's JSON tree (`["dmp", "y", "left", "x"]`).
    pub path: Vec<&'static str>,
    /// Its unit (`m`, `rad`, `ns`, `1` for a count, flag or state).
    pub unit: &'static str,
    /// What it is, in words.
    pub doc: String,
    /// Whether a JSON reader should see a name beside the number (the controller state's).
    pub labelled: bool,
}

const AXES: [&str; 3] = ["x", "y", "z"];
const ATTITUDE: [&str; 3] = ["roll", "pitch", "yaw"];

/// Every column of a row, in file order.
pub fn columns() -> &'static [Column] {
    static COLUMNS: OnceLock<Vec<Column>> = OnceLock::new();
    COLUMNS.get_or_init(build_columns)
}

fn build_columns() -> Vec<Column> {
    let mut c = Vec::new();
    let mut col = |field, name: String, path: Vec<&'static str>, unit, doc: String| {
        c.push(Column {
            field,
            name,
            path,
            unit,
            doc,
            labelled: field == Field::State,
        });
    };
    col(
        Field::Seq,
        "seq".into(),
        vec!["seq"],
        "1",
        "sensor sequence number answered".into(),
    );
    col(
        Field::Time,
        "t".into(),
        vec!["t"],
        "s",
        "sensor time".into(),
    );
    col(
        Field::State,
        "state".into(),
        vec!["state"],
        "1",
        "controller state (ipc_schema::controller_state)".into(),
    );
    col(
        Field::Phase,
        "phase".into(),
        vec!["phase"],
        "rad",
        "left-leg oscillator phase phi".into(),
    );
    col(
        Field::Omega,
        "omega".into(),
        vec!["omega"],
        "rad/s",
        "oscillator frequency omega".into(),
    );
    type PerAxis = fn(Leg, usize) -> Field;
    let dmp: [(&'static str, PerAxis, &str); 3] = [
        ("y", Field::DmpY, "DMP output y"),
        ("g", Field::DmpG, "DMP offset g"),
        ("r", Field::DmpR, "DMP amplitude r"),
    ];
    for (key, field, doc) in dmp {
        for leg in Leg::BOTH {
            for (k, axis) in AXES.into_iter().enumerate() {
                col(
                    field(leg, k),
                    format!("dmp_{key}_{}_{axis}", leg.name()),
                    vec!["dmp", key, leg.name(), axis],
                    "m",
                    format!("{doc}, {} foot {axis} (hip frame)", leg.name()),
                );
            }
        }
    }
    for leg in Leg::BOTH {
        for (k, axis) in AXES.into_iter().enumerate() {
            col(
                Field::Target(leg, k),
                format!("target_{}_{axis}", leg.name()),
                vec!["foot_target", leg.name(), axis],
                "m",
                format!("foot target, {} foot {axis} (hip frame)", leg.name()),
            );
        }
    }
    type PerJoint = fn(usize) -> Field;
    let joints: [(&'static str, PerJoint, &str); 2] = [
        ("q_des", Field::QDes, "joint position setpoint"),
        ("q", Field::Q, "measured joint position"),
    ];
    for (key, field, doc) in joints {
        for (j, name) in JOINT_NAMES.into_iter().enumerate() {
            col(
                field(j),
                format!("{key}_{name}"),
                vec![key, name],
                "rad",
                format!("{doc}, {name}"),
            );
        }
    }
    for leg in Leg::BOTH {
        col(
            Field::Contact(leg),
            format!("contact_{}", leg.name()),
            vec!["contact", leg.name()],
            "1",
            format!("contact flag (0/1), {} foot", leg.name()),
        );
    }
    for leg in Leg::BOTH {
        col(
            Field::Force(leg),
            format!("force_{}", leg.name()),
            vec!["foot_force", leg.name()],
            "N",
            format!("normal foot force, {} foot", leg.name()),
        );
    }
    for (k, axis) in AXES.into_iter().enumerate() {
        col(
            Field::Pelvis(k),
            format!("pelvis_{axis}"),
            vec!["pelvis", axis],
            "m",
            format!("pelvis position {axis}, world"),
        );
    }
    col(
        Field::Tilt,
        "tilt".into(),
        vec!["tilt"],
        "rad",
        "torso tilt from vertical".into(),
    );
    for (k, angle) in ATTITUDE.into_iter().enumerate() {
        col(
            Field::Attitude(k),
            angle.into(),
            vec!["orientation", angle],
            "rad",
            format!("pelvis orientation, world (ZYX Euler angles): {angle}"),
        );
    }
    for leg in Leg::BOTH {
        col(
            Field::IkFlags(leg),
            format!("ik_flags_{}", leg.name()),
            vec!["ik_flags", leg.name()],
            "1",
            format!("IK flags (bits), {} leg", leg.name()),
        );
    }
    col(
        Field::Lateness,
        "lateness_ns".into(),
        vec!["lateness_ns"],
        "ns",
        "wake-up lateness (0 in lockstep)".into(),
    );
    col(
        Field::Compute,
        "compute_ns".into(),
        vec!["compute_ns"],
        "ns",
        "compute time of the previous tick".into(),
    );
    col(
        Field::AdjustFoot,
        "adjust_foot".into(),
        vec!["adjust", "foot"],
        "1",
        "foot whose Z DMP the ground adaptation adjusted at this tick (0 left, 1 right, -1 none)"
            .into(),
    );
    for (k, when) in ["old", "new"].into_iter().enumerate() {
        col(
            Field::AdjustG(k),
            format!("adjust_g_{when}"),
            vec!["adjust", if k == 0 { "g_old" } else { "g_new" }],
            "m",
            format!("the adjusted DMP's offset g, {when}"),
        );
    }
    for (k, when) in ["old", "new"].into_iter().enumerate() {
        col(
            Field::AdjustR(k),
            format!("adjust_r_{when}"),
            vec!["adjust", if k == 0 { "r_old" } else { "r_new" }],
            "m",
            format!("the adjusted DMP's amplitude r, {when}"),
        );
    }
    for leg in Leg::BOTH {
        col(
            Field::Ground(leg),
            format!("ground_{}", leg.name()),
            vec!["ground", leg.name()],
            "m",
            format!(
                "estimated ground height under the {} foot (from the nominal level)",
                leg.name()
            ),
        );
    }
    col(
        Field::BodyShift,
        "body_shift".into(),
        vec!["body_shift"],
        "m",
        "the body's shift towards the support's ground".into(),
    );
    col(
        Field::RiddenThrough,
        "ridden_through".into(),
        vec!["ridden_through"],
        "1",
        "1 if the tick ran on the last good sample inside a gap in the samples".into(),
    );
    col(
        Field::LinkGaps,
        "link_gaps".into(),
        vec!["link_gaps"],
        "1",
        "gaps in the sensor samples so far".into(),
    );
    col(
        Field::SafeStops,
        "safe_stops".into(),
        vec!["safe_stops"],
        "1",
        "safe stops so far".into(),
    );
    for (k, (name, unit)) in feedback::TELEMETRY_COLUMNS
        .into_iter()
        .zip(feedback::TELEMETRY_UNITS)
        .enumerate()
    {
        col(
            Field::Feedback(k),
            name.into(),
            vec!["feedback", name],
            unit,
            format!("balance feedback term {name} (0 when off)"),
        );
    }
    for leg in Leg::BOTH {
        for (k, axis) in AXES.into_iter().enumerate() {
            col(
                Field::Measured(leg, k),
                format!("measured_{}_{axis}", leg.name()),
                vec!["foot_measured", leg.name(), axis],
                "m",
                format!(
                    "{} foot {axis} from the measured joints (hip frame)",
                    leg.name()
                ),
            );
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// A record whose every field holds a value of its own (the struct literal names every
    /// field, so a new field must be added here, and then to the table for this test to pass).
    fn distinct() -> TickRecord {
        let mut n = 0.0;
        let mut next = || {
            n += 1.0;
            n + 0.5
        };
        TickRecord {
            seq: 1001,
            time: next(),
            state: ControllerState::SafeStop,
            phase: next(),
            omega: next(),
            dmp_y: PerLeg::from_fn(|_| [next(), next(), next()]),
            dmp_g: PerLeg::from_fn(|_| [next(), next(), next()]),
            dmp_r: PerLeg::from_fn(|_| [next(), next(), next()]),
            foot_target: PerLeg::from_fn(|_| [next(), next(), next()]),
            q_des: core::array::from_fn(|_| next()),
            q: core::array::from_fn(|_| next()),
            contact: PerLeg {
                left: 1002,
                right: 1003,
            },
            foot_force: PerLeg::from_fn(|_| next()),
            pelvis: [next(), next(), next()],
            tilt: next(),
            orientation: [1.0, 0.0, 0.0, 0.0],
            ik_flags: PerLeg {
                left: 1004,
                right: 1005,
            },
            adjust_foot: Some(Leg::Right),
            adjust_g: [next(), next()],
            adjust_r: [next(), next()],
            ground: PerLeg::from_fn(|_| next()),
            body: next(),
            feedback: core::array::from_fn(|_| next()),
            lateness_ns: 1006,
            compute_ns: 1007,
            ridden_through: 1008,
            link_gaps: 1009,
            safe_stops: 1010,
        }
    }

    #[test]
    fn every_field_of_the_record_has_a_column() {
        let r = distinct();
        let d = Derived::default();
        let seen: HashSet<u64> = columns()
            .iter()
            .map(|c| c.field.get(&r, &d).as_f64().to_bits())
            .collect();
        let mut stored = vec![r.time, r.phase, r.omega, r.tilt, r.body];
        stored.extend(
            [
                r.seq,
                r.lateness_ns,
                r.compute_ns,
                r.link_gaps,
                r.safe_stops,
            ]
            .map(|v| v as f64),
        );
        stored.push(f64::from(r.ridden_through));
        stored.extend(r.feedback);
        stored.extend(r.contact.into_array().map(f64::from));
        stored.extend(r.ik_flags.into_array().map(f64::from));
        stored.push(f64::from(r.state.wire()));
        stored.push(1.0); // the adjusted foot: right
        for feet in [r.dmp_y, r.dmp_g, r.dmp_r, r.foot_target] {
            stored.extend(feet.left.iter().chain(&feet.right));
        }
        stored.extend(r.q_des.iter().chain(&r.q).chain(&r.pelvis));
        stored.extend(
            r.foot_force
                .into_array()
                .iter()
                .chain(&r.ground.into_array()),
        );
        stored.extend(r.adjust_g.iter().chain(&r.adjust_r));
        for v in stored {
            assert!(seen.contains(&v.to_bits()), "{v} is in no column");
        }
    }

    #[test]
    fn names_and_paths_are_unique_and_groups_contiguous() {
        let cols = columns();
        let names: HashSet<&str> = cols.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names.len(), cols.len());
        let paths: HashSet<&Vec<&str>> = cols.iter().map(|c| &c.path).collect();
        assert_eq!(paths.len(), cols.len());
        // The MCAP writer streams the JSON tree in column order: every object's members must
        // be contiguous.
        for depth in 1..4 {
            let mut closed = HashSet::new();
            let mut current: Option<&[&str]> = None;
            for c in cols.iter().filter(|c| c.path.len() > depth) {
                let prefix = &c.path[..depth];
                if current != Some(prefix) {
                    assert!(closed.insert(prefix.to_vec()), "{prefix:?} is split");
                    current = Some(prefix);
                }
            }
        }
    }

    #[test]
    fn the_joint_columns_follow_the_wire() {
        let q: Vec<&str> = columns()
            .iter()
            .filter(|c| matches!(c.field, Field::Q(_)))
            .map(|c| c.path[1])
            .collect();
        assert_eq!(q, JOINT_NAMES);
    }
}
