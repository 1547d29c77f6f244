//! dmpwalk's wire: the iceoryx2 payloads exchanged by the controller, the sim host (or a robot's
//! hardware interface) and the operator tools, and the service names they meet on.
//!
//! Every payload is `#[repr(C)]`, derives `ZeroCopySend` (with the `iceoryx2` feature) and
//! carries an explicit, versioned type name (`"dmpwalk.<Type>.v<N>"`): iceoryx2 matches
//! publishers and subscribers on the service name *and* the payload's type name, size and
//! alignment, so a peer built against another version of this crate is refused when it opens the
//! service, not at the first strange value. A change to any payload bumps [`SCHEMA_VERSION`] and
//! the `.vN` suffix of the changed types.
//!
//! The Python sim host uses a ctypes mirror, `sim_host/src/sim_host/wire.py`, generated from the
//! layout tables here ([`python_module`]); tests fail if the committed file differs from the
//! generator's output or if any size, alignment, field offset or type name differs.
//!
//! | module | what |
//! |---|---|
//! | this crate's root | the payloads ([`SensorSample`], [`CommandSample`], the operator's [`GaitRequest`] and [`GaitReply`], [`ControllerStatus`]), their enums as `u32` constants, [`SCHEMA_VERSION`] |
//! | [`services`] | the service names the processes meet on, from one prefix |
//! | `layout` | each payload's layout table, the source of [`python_module`] and [`schema_json`] |
//!
//! ```
//! use ipc_schema::{SensorSample, services::ServiceNames};
//! let names = ServiceNames::new("dmpwalk").unwrap();
//! assert_eq!(names.sensor(), "dmpwalk/sensor");
//! let sample = SensorSample::zeroed();
//! assert_eq!(sample.seq, 0);
//! ```
//!
//! Without the `iceoryx2` feature the payloads are the same plain `#[repr(C)]` structs with no
//! dependency at all: the controller's pure core (`dmpwalk-core`) computes on them, and only the
//! runtime, which sends them, turns the feature on.

#[cfg(feature = "iceoryx2")]
pub use iceoryx2::prelude::ZeroCopySend;

mod layout;
pub mod services;

pub use layout::{python_module, schema_json, FieldLayout, StructLayout, WireType};

/// Version of the wire schema as a whole; the `.vN` suffixes of the type names follow it.
pub const SCHEMA_VERSION: u32 = 2;

/// Number of actuated joints: 6 per leg.
pub const JOINT_COUNT: usize = 12;
/// Joints per leg.
pub const LEG_JOINTS: usize = 6;

/// The fixed joint order of every joint array on the wire: left leg, then right leg; within a
/// leg hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll.
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "left_hip_yaw",
    "left_hip_roll",
    "left_hip_pitch",
    "left_knee",
    "left_ankle_pitch",
    "left_ankle_roll",
    "right_hip_yaw",
    "right_hip_roll",
    "right_hip_pitch",
    "right_knee",
    "right_ankle_pitch",
    "right_ankle_roll",
];

/// Index of the left foot in every per-foot array.
pub const LEFT: usize = 0;
/// Index of the right foot in every per-foot array.
pub const RIGHT: usize = 1;

macro_rules! wire_structs {
    ($(
        $(#[doc = $doc:literal])*
        #[type_name($tn:literal)]
        pub struct $name:ident {
            $(
                $(#[doc = $fdoc:literal])*
                pub $field:ident : $ty:ty,
            )*
        }
    )*) => {
        $(
            $(#[doc = $doc])*
            #[derive(Debug, Clone, Copy, PartialEq)]
            #[cfg_attr(feature = "iceoryx2", derive(ZeroCopySend), type_name($tn))]
            #[repr(C)]
            pub struct $name {
                $(
                    $(#[doc = $fdoc])*
                    pub $field: $ty,
                )*
            }

            impl $name {
                /// The versioned type name iceoryx2 matches on (and the Python mirror returns).
                pub const TYPE_NAME: &'static str = $tn;

                /// Every field zero (`false`, 0, 0.0).
                pub const fn zeroed() -> Self {
                    // SAFETY: every field is an integer, a float or an array or struct of them,
                    // for which the all-zero bit pattern is a valid value.
                    unsafe { core::mem::zeroed() }
                }

                /// The type's layout as the Rust compiler laid it out.
                pub fn layout() -> StructLayout {
                    StructLayout {
                        name: stringify!($name),
                        type_name: $tn,
                        size: core::mem::size_of::<$name>(),
                        align: core::mem::align_of::<$name>(),
                        doc: concat!($($doc, "\n"),*),
                        fields: vec![$(
                            FieldLayout {
                                name: stringify!($field),
                                offset: core::mem::offset_of!($name, $field),
                                size: core::mem::size_of::<$ty>(),
                                ctype: <$ty as WireType>::ctype(),
                                doc: concat!($($fdoc, "\n"),*),
                            },
                        )*],
                    }
                }
            }

            impl WireType for $name {
                fn ctype() -> String {
                    stringify!($name).to_string()
                }
            }
        )*

        /// The layouts of every wire type, in dependency order (nested types first).
        pub fn all_layouts() -> Vec<StructLayout> {
            vec![$($name::layout()),*]
        }
    };
}

macro_rules! wire_consts {
    ($(
        $(#[doc = $doc:literal])*
        pub mod $module:ident {
            $(
                $(#[doc = $cdoc:literal])*
                $cname:ident = $value:literal;
            )*
        }
    )*) => {
        $(
            $(#[doc = $doc])*
            pub mod $module {
                $(
                    $(#[doc = $cdoc])*
                    pub const $cname: u32 = $value;
                )*
            }
        )*

        /// Every constant group of the wire, for the Python mirror: (module, [(name, value)]).
        pub fn all_constants() -> Vec<(&'static str, Vec<(&'static str, u32)>)> {
            vec![$((stringify!($module), vec![$((stringify!($cname), $value)),*])),*]
        }
    };
}

wire_structs! {
    /// Gait task variables: what a user asks of the walk.
    #[type_name("dmpwalk.TaskVariables.v2")]
    pub struct TaskVariables {
        /// Step length: forward distance between consecutive footholds (m).
        pub step_length: f64,
        /// Forward walking speed (m/s).
        pub speed: f64,
        /// Swing foot clearance: peak lift above the stance sole (m).
        pub clearance: f64,
        /// Hip height: height of the pelvis origin above the stance sole (m).
        pub hip_height: f64,
    }

    /// One sample of the robot's sensors, published by the sim host (or the hardware interface)
    /// once per physics step / control period.
    #[type_name("dmpwalk.SensorSample.v2")]
    pub struct SensorSample {
        /// Tick sequence number: 0 for the first sample after start, +1 per physics step.
        pub seq: u64,
        /// Sequence number of the command applied during the step that produced this sample
        /// (`u64::MAX` if none has been applied yet).
        pub applied_cmd_seq: u64,
        /// Simulated (or hardware) time at this sample (s).
        pub time: f64,
        /// Joint positions in `JOINT_NAMES` order (rad).
        pub q: [f64; 12],
        /// Joint velocities (rad/s).
        pub qd: [f64; 12],
        /// Joint torques applied during the last step (N·m).
        pub tau: [f64; 12],
        /// Pelvis origin in the world frame (m). Ground truth from the simulator, for analysis
        /// and tests; a robot would fill in its state estimate.
        pub pelvis_position: [f64; 3],
        /// Pelvis orientation, world from pelvis, as a unit quaternion (w, x, y, z).
        pub pelvis_orientation: [f64; 4],
        /// Pelvis linear velocity in the world frame (m/s), ground truth like the position.
        pub pelvis_velocity: [f64; 3],
        /// IMU angular velocity in the pelvis frame (rad/s).
        pub imu_angular_velocity: [f64; 3],
        /// IMU specific force (accelerometer) in the pelvis frame (m/s²).
        pub imu_acceleration: [f64; 3],
        /// Normal contact force under each foot, [left, right] (N).
        pub foot_force: [f64; 2],
        /// 1 while the foot is in contact (debounced), else 0.
        pub foot_contact: [u32; 2],
        /// Number of touchdowns of each foot since start: the impact flag rises once per
        /// touchdown as an increment, so a controller that misses samples misses no impact.
        pub touchdown_count: [u32; 2],
        /// `seq` of the sample at which each foot last touched down (`u64::MAX` if never).
        pub touchdown_seq: [u64; 2],
        /// Normal force on each sole's four corner load cells, [left: front-left, front-right,
        /// rear-left, rear-right, right: the same] (N). The contact forces under a sole are
        /// shared among its corners bilinearly by where they act, so the sum is the sole's
        /// normal force and the force-weighted corner positions give its centre of pressure.
        pub foot_corner_force: [f64; 8],
        /// External force applied to the pelvis during the step that produced this sample
        /// (world frame, N): a disturbance the sim host injects (a push), zero otherwise.
        /// Ground truth for telemetry and analysis; a controller must not use it.
        pub disturbance_force: [f64; 3],
        /// Sim host state bits: see `sensor_status`.
        pub status: u32,
        /// `SCHEMA_VERSION` of the publisher.
        pub schema_version: u32,
    }

    /// Joint servo command from the controller, one per sensor sample it answers.
    ///
    /// The servo law applied by the sim host (or drives) per joint is
    /// `torque = kp·(q_des − q) + kd·(qd_des − qd)`, clipped to the joint's torque limit.
    #[type_name("dmpwalk.CommandSample.v2")]
    pub struct CommandSample {
        /// `seq` of the sensor sample this command answers.
        pub seq: u64,
        /// One of `command_mode`.
        pub mode: u32,
        /// `SCHEMA_VERSION` of the publisher.
        pub schema_version: u32,
        /// Joint position setpoints (rad).
        pub q_des: [f64; 12],
        /// Joint velocity setpoints (rad/s).
        pub qd_des: [f64; 12],
        /// Position gains (N·m/rad).
        pub kp: [f64; 12],
        /// Velocity gains (N·m·s/rad).
        pub kd: [f64; 12],
    }

    /// An operator's request to a running controller (request-response service `gait`).
    #[type_name("dmpwalk.GaitRequest.v2")]
    pub struct GaitRequest {
        /// Caller-chosen id, echoed in the reply.
        pub id: u64,
        /// One of `gait_request_kind`.
        pub kind: u32,
        /// Which fields of `targets` are set: bits of `task_field`.
        pub fields: u32,
        /// Requested task variables (only the fields named in `fields` are read).
        pub targets: TaskVariables,
    }

    /// The controller's answer to a `GaitRequest`.
    #[type_name("dmpwalk.GaitReply.v2")]
    pub struct GaitReply {
        /// The request's id.
        pub id: u64,
        /// 1 if accepted, 0 if refused.
        pub accepted: u32,
        /// One of `refusal` (0 when accepted).
        pub reason: u32,
        /// The offending field (a bit of `task_field`), 0 if none.
        pub field: u32,
        /// The controller's state when it answered (one of `controller_state`): what a
        /// `WRONG_STATE` refusal was refused in.
        pub state: u32,
        /// The offending value, and the allowed range [lo, hi].
        pub value: f64,
        /// Lower end of the allowed range.
        pub lo: f64,
        /// Upper end of the allowed range.
        pub hi: f64,
    }

    /// The controller's live state, published a few tens of times a second (service `status`).
    #[type_name("dmpwalk.ControllerStatus.v2")]
    pub struct ControllerStatus {
        /// Controller ticks since start.
        pub ticks: u64,
        /// Ticks missed (overruns skipped in realtime mode).
        pub missed_ticks: u64,
        /// Sensor samples rejected (non-finite, out of range, bad sequence).
        pub rejected_samples: u64,
        /// Telemetry records dropped because the writer fell behind.
        pub telemetry_dropped: u64,
        /// Time of the last sensor sample (s).
        pub time: f64,
        /// One of `controller_state`.
        pub state: u32,
        /// 1 while fresh sensor samples arrive, 0 when the link is lost.
        pub sim_link: u32,
        /// Phase φ of the left leg's oscillator (rad, [0, 2π)).
        pub phase: f64,
        /// Oscillator frequency ω (rad/s).
        pub omega: f64,
        /// Task variables in effect now (after the DMP filters).
        pub current: TaskVariables,
        /// Task variables the walk is converging to.
        pub target: TaskVariables,
        /// Wake-up lateness percentiles and maximum (ns): p50, p99, p99.9, max.
        pub lateness_ns: [u64; 4],
        /// Compute time per tick (ns): p50, p99, p99.9, max.
        pub compute_ns: [u64; 4],
        /// Pelvis height (m) and torso tilt from vertical (rad) from the last sample.
        pub pelvis_height: f64,
        /// Torso tilt from vertical (rad).
        pub tilt: f64,
        /// Gaps in the sensor stream (no fresh sample for more than one period) since start.
        pub link_gaps: u64,
        /// Ticks run on the last good estimate while samples were missing (ridden through).
        pub ridden_through_ticks: u64,
        /// Safe stops since start (link gaps past the ride-through bound, faults).
        pub safe_stops: u64,
        /// Why the last safe stop happened: one of `safe_stop_reason` (0: none yet).
        pub safe_stop_reason: u32,
        /// Padding, always 0.
        pub reserved: u32,
    }
}

wire_consts! {
    /// The settings both sides open the sensor and command services with (iceoryx2 refuses a
    /// peer whose settings are incompatible with the service's creator).
    pub mod service_config {
        /// Publishers per service: the regular one plus one for tools and fault-injection tests.
        MAX_PUBLISHERS = 2;
        /// Subscribers per service: the peer plus monitors.
        MAX_SUBSCRIBERS = 4;
        /// Samples a subscriber buffers; the oldest is overwritten when full (safe overflow).
        SUBSCRIBER_BUFFER_SIZE = 4;
        /// Nodes that may open a service.
        MAX_NODES = 8;
    }

    /// Values of [`CommandSample::mode`].
    pub mod command_mode {
        /// Joints damped only: `torque = −kd·qd` (kp and the setpoints are ignored).
        DAMP = 0;
        /// Servo to `q_des` with `qd_des` as velocity reference: the normal mode.
        ACTIVE = 1;
        /// Servo to `q_des` with zero velocity reference: holding a pose.
        HOLD = 2;
    }

    /// Bits of [`SensorSample::status`].
    pub mod sensor_status {
        /// The sim host has put the joints into its damping hold (no fresh command).
        DAMPING_HOLD = 1;
        /// The sim host paces itself by the wall clock (realtime mode) rather than in lockstep.
        REALTIME = 2;
    }

    /// Values of [`GaitRequest::kind`].
    pub mod gait_request_kind {
        /// Start walking (ramp the amplitudes up from stance).
        START = 1;
        /// Stop walking (ramp down, end in double support).
        STOP = 2;
        /// Change the target task variables named in `fields`.
        SET = 3;
    }

    /// Bits of [`GaitRequest::fields`] and values of [`GaitReply::field`].
    pub mod task_field {
        /// `step_length`
        STEP_LENGTH = 1;
        /// `speed`
        SPEED = 2;
        /// `clearance`
        CLEARANCE = 4;
        /// `hip_height`
        HIP_HEIGHT = 8;
        /// Every field.
        ALL = 15;
    }

    /// Values of [`GaitReply::reason`].
    pub mod refusal {
        /// Accepted.
        NONE = 0;
        /// A value is NaN or infinite.
        NOT_FINITE = 1;
        /// A value is outside its allowed range (`lo`, `hi` in the reply).
        OUT_OF_RANGE = 2;
        /// The request kind is unknown.
        UNKNOWN_KIND = 3;
        /// The request is not possible in the controller's current state (e.g. no sim link).
        WRONG_STATE = 4;
        /// The combination of values is not feasible (e.g. step too long for the speed).
        INFEASIBLE = 5;
    }

    /// Values of [`ControllerStatus::safe_stop_reason`].
    pub mod safe_stop_reason {
        /// No safe stop yet.
        NONE = 0;
        /// The sensor stream stopped for longer than the ride-through bound.
        LINK_GAP = 1;
        /// A swing foot found no ground within the ground adaptation's search depth.
        NO_GROUND = 2;
        /// The DMPs refused a step (non-finite state).
        DMP_FAULT = 3;
    }

    /// Values of [`ControllerStatus::state`].
    pub mod controller_state {
        /// Waiting for the first sensor sample.
        WAITING = 0;
        /// Moving from the initial pose into the standing pose.
        STAND_UP = 1;
        /// Standing.
        STAND = 2;
        /// Walking amplitudes ramping up.
        START = 3;
        /// Walking.
        WALK = 4;
        /// Walking amplitudes ramping down.
        STOP = 5;
        /// Sensor link lost: no motion targets sent.
        LINK_LOST = 6;
        /// Safe stop after a fault.
        SAFE_STOP = 7;
    }
}

/// A short lower-case name for a [`controller_state`] value.
pub fn controller_state_name(state: u32) -> &'static str {
    use controller_state::*;
    match state {
        WAITING => "waiting",
        STAND_UP => "stand-up",
        STAND => "stand",
        START => "start",
        WALK => "walk",
        STOP => "stop",
        LINK_LOST => "link-lost",
        SAFE_STOP => "safe-stop",
        _ => "unknown",
    }
}

/// A short lower-case name for a [`safe_stop_reason`] value.
pub fn safe_stop_reason_name(reason: u32) -> &'static str {
    use safe_stop_reason::*;
    match reason {
        NONE => "none",
        LINK_GAP => "link-gap",
        NO_GROUND => "no-ground",
        DMP_FAULT => "dmp-fault",
        _ => "unknown",
    }
}

const _: () = assert!(
    task_field::ALL
        == task_field::STEP_LENGTH
            | task_field::SPEED
            | task_field::CLEARANCE
            | task_field::HIP_HEIGHT
);

const _: () = assert!(core::mem::size_of::<SensorSample>() == 584);
const _: () = assert!(core::mem::size_of::<CommandSample>() == 400);

impl TaskVariables {
    /// The value of one field, by its `task_field` bit.
    pub fn get(&self, field: u32) -> Option<f64> {
        match field {
            task_field::STEP_LENGTH => Some(self.step_length),
            task_field::SPEED => Some(self.speed),
            task_field::CLEARANCE => Some(self.clearance),
            task_field::HIP_HEIGHT => Some(self.hip_height),
            _ => None,
        }
    }

    /// The field's name, by its `task_field` bit.
    pub fn field_name(field: u32) -> &'static str {
        match field {
            task_field::STEP_LENGTH => "step_length",
            task_field::SPEED => "speed",
            task_field::CLEARANCE => "clearance",
            task_field::HIP_HEIGHT => "hip_height",
            _ => "unknown",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_versioned_and_unique() {
        let layouts = all_layouts();
        let mut names: Vec<_> = layouts.iter().map(|l| l.type_name).collect();
        for n in &names {
            assert!(n.starts_with("dmpwalk."), "{n}");
            assert!(n.ends_with(&format!(".v{SCHEMA_VERSION}")), "{n}");
        }
        names.sort();
        names.dedup();
        assert_eq!(names.len(), layouts.len());
    }

    #[test]
    fn layouts_have_no_hidden_padding() {
        // Implicit padding would be uninitialised bytes on the wire and a trap for the mirror.
        for l in all_layouts() {
            let mut end = 0;
            for f in &l.fields {
                assert_eq!(f.offset, end, "{}.{} leaves a gap", l.name, f.name);
                end = f.offset + f.size;
            }
            assert_eq!(end, l.size, "{} has tail padding", l.name);
        }
    }

    #[test]
    fn generated_python_mirror_is_committed() {
        let committed = include_str!("../../sim_host/src/sim_host/wire.py");
        assert!(
            committed == python_module(),
            "sim_host/src/sim_host/wire.py is stale: regenerate it with `make wire` \
             (dmpwalk schema --python > sim_host/src/sim_host/wire.py)"
        );
    }
}
