//! Per-tick telemetry, handed out of the realtime loop through a preallocated lock-free
//! single-producer single-consumer ring to a writer thread that writes files.
//!
//! The loop never blocks or allocates for telemetry: [`TelemetrySink::push`] copies one
//! fixed-size record into the ring, and when the writer has fallen behind the record is dropped
//! and counted, not queued without bound.
//!
//! Files written into the output directory ([`TelemetryFormats`] picks them):
//! - `telemetry.mcap`: one JSON message per tick on the topic [`MCAP_TOPIC`], with a JSON
//!   Schema ([`MCAP_SCHEMA_NAME`]) so that Foxglove and PlotJuggler open it as it is; LZ4
//!   chunks; the log time is the sensor time, kept increasing across a restarted sim host;
//! - `telemetry.csv`: every field of every record (one row per tick);
//! - `feet_target.csv` and `feet_measured.csv`: the feet in the hip frame, commanded and measured
//!   (forward kinematics of the measured joint angles, computed here, off the loop), in the
//!   project's foot-trajectory columns `t,left_x,left_y,left_z,right_x,right_y,right_z`.
//!
//! [`read_mcap`] reads an MCAP file back (tests, tools).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Duration;

use ipc_schema::{JOINT_COUNT, JOINT_NAMES, LEG_JOINTS};
use rtrb::{Consumer, Producer, RingBuffer};
use serde::Serialize;

use dmpwalk_core::ik::{LegKinematics, Side};

/// The foot-trajectory CSV header used by every file of this project that holds feet positions.
pub const FEET_HEADER: &str = "t,left_x,left_y,left_z,right_x,right_y,right_z";

pub use dmpwalk_core::record::TickRecord;

/// Why telemetry could not be set up, written or read.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// A file could not be created or written.
    #[error("telemetry: cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The MCAP writer or reader refused.
    #[error("telemetry: {path}: MCAP: {source}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The MCAP library's error.
        source: mcap::McapError,
    },
}

/// The MCAP file's name in the output directory.
pub const MCAP_FILE: &str = "telemetry.mcap";
/// The topic of the per-tick messages.
pub const MCAP_TOPIC: &str = "/dmpwalk/tick";
/// The name of the messages' JSON Schema (versioned like the wire types).
pub const MCAP_SCHEMA_NAME: &str = "dmpwalk.TickRecord.v1";

/// Uncompressed size of an MCAP chunk (bytes).
const MCAP_CHUNK_SIZE: u64 = 4 << 20;

/// Which telemetry files the writer produces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TelemetryFormats {
    /// `telemetry.csv`, `feet_target.csv`, `feet_measured.csv`.
    pub csv: bool,
    /// `telemetry.mcap`.
    pub mcap: bool,
}

impl TelemetryFormats {
    /// CSV and MCAP.
    pub const ALL: Self = Self {
        csv: true,
        mcap: true,
    };
    /// The CSV files only (what the experiments read back).
    pub const CSV: Self = Self {
        csv: true,
        mcap: false,
    };
    /// `telemetry.mcap` only.
    pub const MCAP: Self = Self {
        csv: false,
        mcap: true,
    };
    /// No telemetry.
    pub const NONE: Self = Self {
        csv: false,
        mcap: false,
    };
}

impl Default for TelemetryFormats {
    fn default() -> Self {
        Self::ALL
    }
}

/// The loop's end of the ring.
pub struct TelemetrySink {
    producer: Producer<TickRecord>,
    /// Records dropped because the ring was full.
    pub dropped: u64,
    /// Records handed over.
    pub pushed: u64,
}

impl TelemetrySink {
    /// Hands one record to the writer, or drops and counts it if the ring is full.
    /// Allocation-free and wait-free.
    #[inline]
    pub fn push(&mut self, record: &TickRecord) {
        match self.producer.push(*record) {
            Ok(()) => self.pushed += 1,
            Err(_) => self.dropped += 1,
        }
    }
}

/// What the writer thread wrote.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct WriterReport {
    /// Records written.
    pub written: u64,
    /// The output directory.
    pub dir: PathBuf,
    /// The MCAP file, if one was written.
    pub mcap: Option<PathBuf>,
}

/// The writer thread; [`TelemetryWriter::finish`] waits for it after the sink is dropped.
pub struct TelemetryWriter {
    handle: JoinHandle<Result<WriterReport, TelemetryError>>,
}

impl TelemetryWriter {
    /// Waits for the writer to drain the ring and close its files.
    pub fn finish(self) -> Result<WriterReport, TelemetryError> {
        self.handle.join().unwrap_or_else(|_| {
            Err(TelemetryError::Io {
                path: PathBuf::new(),
                source: std::io::Error::other("telemetry writer panicked"),
            })
        })
    }
}

fn create(dir: &Path, name: &str) -> Result<BufWriter<File>, TelemetryError> {
    let path = dir.join(name);
    File::create(&path)
        .map(|f| BufWriter::with_capacity(1 << 20, f))
        .map_err(|source| TelemetryError::Io { path, source })
}

fn io(dir: &Path, name: &str) -> impl Fn(std::io::Error) -> TelemetryError {
    let path = dir.join(name);
    move |source| TelemetryError::Io {
        path: path.clone(),
        source,
    }
}

fn all_header() -> String {
    let mut h = String::from("seq,t,state,phase,omega");
    for k in ["y", "g", "r"] {
        for c in [
            "left_x", "left_y", "left_z", "right_x", "right_y", "right_z",
        ] {
            h.push_str(&format!(",dmp_{k}_{c}"));
        }
    }
    for side in ["left", "right"] {
        for c in ["x", "y", "z"] {
            h.push_str(&format!(",target_{side}_{c}"));
        }
    }
    for prefix in ["q_des", "q"] {
        for n in ipc_schema::JOINT_NAMES {
            h.push_str(&format!(",{prefix}_{n}"));
        }
    }
    h.push_str(
        ",contact_left,contact_right,force_left,force_right,pelvis_x,pelvis_y,pelvis_z,tilt",
    );
    h.push_str(",roll,pitch,yaw");
    h.push_str(",ik_flags_left,ik_flags_right,lateness_ns,compute_ns");
    h.push_str(",adjust_foot,adjust_g_old,adjust_g_new,adjust_r_old,adjust_r_new");
    h.push_str(",ground_left,ground_right,body_shift");
    h.push_str(",ridden_through,link_gaps,safe_stops");
    for c in dmpwalk_core::feedback::TELEMETRY_COLUMNS {
        h.push(',');
        h.push_str(c);
    }
    h
}

/// Roll, pitch, yaw (rad, ZYX) of the unit quaternion (w, x, y, z).
fn roll_pitch_yaw(q: &[f64; 4]) -> [f64; 3] {
    let [qw, qx, qy, qz] = *q;
    let roll = (2.0 * (qw * qx + qy * qz)).atan2(1.0 - 2.0 * (qx * qx + qy * qy));
    let pitch = (2.0 * (qw * qy - qz * qx)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
    [roll, pitch, yaw]
}

/// What the writer derives from a record off the loop.
struct Derived {
    feet_measured: [[f64; 3]; 2],
    rpy: [f64; 3],
}

impl Derived {
    fn of(r: &TickRecord, kin: &LegKinematics) -> Self {
        let mut feet = [[0.0; 3]; 2];
        for side in Side::BOTH {
            let o = side.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| r.q[o + j]);
            feet[side.index()] = kin.fk(side, &q).sole;
        }
        Self {
            feet_measured: feet,
            rpy: roll_pitch_yaw(&r.orientation),
        }
    }
}

struct CsvFiles {
    all: BufWriter<File>,
    target: BufWriter<File>,
    measured: BufWriter<File>,
    dir: PathBuf,
}

impl CsvFiles {
    fn open(dir: &Path) -> Result<Self, TelemetryError> {
        let mut f = CsvFiles {
            all: create(dir, "telemetry.csv")?,
            target: create(dir, "feet_target.csv")?,
            measured: create(dir, "feet_measured.csv")?,
            dir: dir.to_path_buf(),
        };
        writeln!(f.all, "{}", all_header()).map_err(io(dir, "telemetry.csv"))?;
        writeln!(f.target, "{FEET_HEADER}").map_err(io(dir, "feet_target.csv"))?;
        writeln!(f.measured, "{FEET_HEADER}").map_err(io(dir, "feet_measured.csv"))?;
        Ok(f)
    }

    fn write(&mut self, r: &TickRecord, d: &Derived) -> Result<(), TelemetryError> {
        let dir = self.dir.clone();
        let w = &mut self.all;
        let e = io(&dir, "telemetry.csv");
        write!(
            w,
            "{},{},{},{},{}",
            r.seq, r.time, r.state, r.phase, r.omega
        )
        .map_err(&e)?;
        for v in r.dmp_y.iter().chain(&r.dmp_g).chain(&r.dmp_r) {
            write!(w, ",{v}").map_err(&e)?;
        }
        for v in r.foot_target.iter().flatten() {
            write!(w, ",{v}").map_err(&e)?;
        }
        for v in r.q_des.iter().chain(&r.q) {
            write!(w, ",{v}").map_err(&e)?;
        }
        let [roll, pitch, yaw] = d.rpy;
        write!(
            w,
            ",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.contact[0],
            r.contact[1],
            r.foot_force[0],
            r.foot_force[1],
            r.pelvis[0],
            r.pelvis[1],
            r.pelvis[2],
            r.tilt,
            roll,
            pitch,
            yaw,
            r.ik_flags[0],
            r.ik_flags[1],
            r.lateness_ns,
            r.compute_ns,
            r.adjust_foot,
            r.adjust_g[0],
            r.adjust_g[1],
            r.adjust_r[0],
            r.adjust_r[1],
            r.ground[0],
            r.ground[1],
            r.body,
            r.ridden_through,
            r.link_gaps,
            r.safe_stops
        )
        .map_err(&e)?;
        for v in &r.feedback {
            write!(w, ",{v}").map_err(&e)?;
        }
        writeln!(w).map_err(&e)?;
        let [l, rt] = r.foot_target;
        writeln!(
            self.target,
            "{},{},{},{},{},{},{}",
            r.time, l[0], l[1], l[2], rt[0], rt[1], rt[2]
        )
        .map_err(io(&dir, "feet_target.csv"))?;
        let [l, rt] = d.feet_measured;
        writeln!(
            self.measured,
            "{},{},{},{},{},{},{}",
            r.time, l[0], l[1], l[2], rt[0], rt[1], rt[2]
        )
        .map_err(io(&dir, "feet_measured.csv"))?;
        Ok(())
    }

    fn flush(&mut self) -> Result<(), TelemetryError> {
        let dir = self.dir.clone();
        self.all.flush().map_err(io(&dir, "telemetry.csv"))?;
        self.target.flush().map_err(io(&dir, "feet_target.csv"))?;
        self.measured.flush().map_err(io(&dir, "feet_measured.csv"))
    }
}

// ---- MCAP ---------------------------------------------------------------------------------

/// A point or vector with named axes (m).
#[derive(Serialize)]
struct Xyz {
    x: f64,
    y: f64,
    z: f64,
}

impl From<[f64; 3]> for Xyz {
    fn from([x, y, z]: [f64; 3]) -> Self {
        Self { x, y, z }
    }
}

/// Both feet.
#[derive(Serialize)]
struct Feet {
    left: Xyz,
    right: Xyz,
}

impl Feet {
    fn of(v: &[[f64; 3]; 2]) -> Self {
        Self {
            left: v[0].into(),
            right: v[1].into(),
        }
    }

    fn of6(v: &[f64; 6]) -> Self {
        Self {
            left: [v[0], v[1], v[2]].into(),
            right: [v[3], v[4], v[5]].into(),
        }
    }
}

#[derive(Serialize)]
struct LeftRight<T> {
    left: T,
    right: T,
}

impl<T: Copy> LeftRight<T> {
    fn of(v: &[T; 2]) -> Self {
        Self {
            left: v[0],
            right: v[1],
        }
    }
}

#[derive(Serialize)]
struct Dmp {
    y: Feet,
    g: Feet,
    r: Feet,
}

#[derive(Serialize)]
struct Rpy {
    roll: f64,
    pitch: f64,
    yaw: f64,
}

/// Twelve joint values as an object keyed by the wire's joint names.
struct Joints<'a>(&'a [f64; JOINT_COUNT]);

impl Serialize for Joints<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut m = s.serialize_map(Some(JOINT_COUNT))?;
        for (name, v) in JOINT_NAMES.iter().zip(self.0) {
            m.serialize_entry(name, v)?;
        }
        m.end()
    }
}

/// One MCAP message: the record with named fields (what a plotting tool shows as a tree).
#[derive(Serialize)]
struct TickMessage<'a> {
    seq: u64,
    t: f64,
    state: u32,
    state_name: &'static str,
    phase: f64,
    omega: f64,
    dmp: Dmp,
    foot_target: Feet,
    foot_measured: Feet,
    q_des: Joints<'a>,
    q: Joints<'a>,
    contact: LeftRight<u32>,
    foot_force: LeftRight<f64>,
    pelvis: Xyz,
    tilt: f64,
    orientation: Rpy,
    ik_flags: LeftRight<u16>,
    lateness_ns: u64,
    compute_ns: u64,
    ridden_through: u32,
    link_gaps: u64,
    safe_stops: u64,
}

impl<'a> TickMessage<'a> {
    fn of(r: &'a TickRecord, d: &Derived) -> Self {
        Self {
            seq: r.seq,
            t: r.time,
            state: r.state,
            state_name: ipc_schema::controller_state_name(r.state),
            phase: r.phase,
            omega: r.omega,
            dmp: Dmp {
                y: Feet::of6(&r.dmp_y),
                g: Feet::of6(&r.dmp_g),
                r: Feet::of6(&r.dmp_r),
            },
            foot_target: Feet::of(&r.foot_target),
            foot_measured: Feet::of(&d.feet_measured),
            q_des: Joints(&r.q_des),
            q: Joints(&r.q),
            contact: LeftRight::of(&r.contact),
            foot_force: LeftRight::of(&r.foot_force),
            pelvis: r.pelvis.into(),
            tilt: r.tilt,
            orientation: Rpy {
                roll: d.rpy[0],
                pitch: d.rpy[1],
                yaw: d.rpy[2],
            },
            ik_flags: LeftRight::of(&r.ik_flags),
            lateness_ns: r.lateness_ns,
            compute_ns: r.compute_ns,
            ridden_through: r.ridden_through,
            link_gaps: r.link_gaps,
            safe_stops: r.safe_stops,
        }
    }
}

/// The JSON Schema (draft 2020-12) of [`TickMessage`]; a test keeps the two in step.
pub fn tick_json_schema() -> serde_json::Value {
    use serde_json::{json, Map, Value};
    let num = |d: &str| json!({"type": "number", "description": d});
    let int = |d: &str| json!({"type": "integer", "description": d});
    let object = |props: Vec<(&str, Value)>, d: &str| {
        let required: Vec<&str> = props.iter().map(|(k, _)| *k).collect();
        let mut m = Map::new();
        for (k, v) in props {
            m.insert(k.to_string(), v);
        }
        json!({"type": "object", "description": d, "properties": m, "required": required})
    };
    let xyz = |d: &str| object(vec![("x", num("m")), ("y", num("m")), ("z", num("m"))], d);
    let feet = |d: &str| {
        object(
            vec![("left", xyz("left foot")), ("right", xyz("right foot"))],
            d,
        )
    };
    let lr = |v: fn(&str) -> Value, d: &str| object(vec![("left", v(d)), ("right", v(d))], d);
    let joints = |d: &str| object(JOINT_NAMES.iter().map(|n| (*n, num("rad"))).collect(), d);
    let mut schema = object(
        vec![
            ("seq", int("sensor sequence number answered")),
            ("t", num("sensor time (s)")),
            (
                "state",
                int("controller state (ipc_schema::controller_state)"),
            ),
            (
                "state_name",
                json!({"type": "string", "description": "controller state, in words"}),
            ),
            ("phase", num("left-leg oscillator phase phi (rad)")),
            ("omega", num("oscillator frequency omega (rad/s)")),
            (
                "dmp",
                object(
                    vec![
                        ("y", feet("DMP outputs y (m)")),
                        ("g", feet("DMP offsets g (m)")),
                        ("r", feet("DMP amplitudes r (m)")),
                    ],
                    "the six DMPs, per foot and axis (hip frame)",
                ),
            ),
            ("foot_target", feet("foot targets in the hip frame (m)")),
            (
                "foot_measured",
                feet("feet in the hip frame from the measured joints (m)"),
            ),
            ("q_des", joints("joint position setpoints (rad)")),
            ("q", joints("measured joint positions (rad)")),
            (
                "contact",
                lr(
                    |d| json!({"type": "integer", "description": d}),
                    "contact flag (0/1)",
                ),
            ),
            (
                "foot_force",
                lr(
                    |d| json!({"type": "number", "description": d}),
                    "normal foot force (N)",
                ),
            ),
            ("pelvis", xyz("pelvis position, world (m)")),
            ("tilt", num("torso tilt from vertical (rad)")),
            (
                "orientation",
                object(
                    vec![
                        ("roll", num("rad")),
                        ("pitch", num("rad")),
                        ("yaw", num("rad")),
                    ],
                    "pelvis orientation, world (ZYX Euler angles)",
                ),
            ),
            (
                "ik_flags",
                lr(
                    |d| json!({"type": "integer", "description": d}),
                    "IK flags (bits)",
                ),
            ),
            ("lateness_ns", int("wake-up lateness (ns; 0 in lockstep)")),
            ("compute_ns", int("compute time of the previous tick (ns)")),
            (
                "ridden_through",
                int("1 if the tick ran on the last good sample inside a gap in the samples"),
            ),
            ("link_gaps", int("gaps in the sensor samples so far")),
            ("safe_stops", int("safe stops so far")),
        ],
        "One tick of the dmpwalk controller. Non-finite values appear as null.",
    );
    schema["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
    schema["title"] = json!(MCAP_SCHEMA_NAME);
    schema
}

/// Log time that keeps increasing when the sensor time restarts (a new sim host).
#[derive(Debug, Default)]
struct SessionClock {
    offset: f64,
    last: Option<f64>,
}

impl SessionClock {
    /// The log time (ns) of a record with sensor time `t` (s).
    fn log_time_ns(&mut self, t: f64) -> u64 {
        let t = if t.is_finite() { t } else { 0.0 };
        if let Some(last) = self.last {
            if t < last {
                // The sensor clock restarted: continue one millisecond after the last record.
                self.offset += last - t + 1e-3;
            }
        }
        self.last = Some(t);
        ((self.offset + t).max(0.0) * 1e9).round() as u64
    }
}

struct McapFile {
    writer: mcap::Writer<BufWriter<File>>,
    channel: u16,
    sequence: u32,
    clock: SessionClock,
    buf: Vec<u8>,
    path: PathBuf,
}

impl McapFile {
    fn open(dir: &Path) -> Result<Self, TelemetryError> {
        let path = dir.join(MCAP_FILE);
        let err = |source| TelemetryError::Mcap {
            path: path.clone(),
            source,
        };
        let file = create(dir, MCAP_FILE)?;
        let mut writer = mcap::WriteOptions::new()
            // LZ4, compressed on this (the writer's) thread: zstd's better ratio (about 1.5x
            // smaller files) costs several times the CPU, which in lockstep the loop's two
            // processes feel on a two-core machine.
            .compression(Some(mcap::Compression::Lz4))
            // 4 MiB chunks (about 1.3 s of ticks): few chunk-index entries kept for the
            // summary, so a long run's writer barely grows.
            .chunk_size(Some(MCAP_CHUNK_SIZE))
            .profile("")
            .create(file)
            .map_err(err)?;
        let schema = serde_json::to_vec(&tick_json_schema()).expect("a JSON value serialises");
        let schema_id = writer
            .add_schema(MCAP_SCHEMA_NAME, "jsonschema", &schema)
            .map_err(err)?;
        let channel = writer
            .add_channel(schema_id, MCAP_TOPIC, "json", &BTreeMap::new())
            .map_err(err)?;
        let meta = mcap::records::Metadata {
            name: "dmpwalk".into(),
            metadata: BTreeMap::from([
                ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
                (
                    "frames".to_string(),
                    "feet and DMPs in the hip frame; pelvis in the world frame".to_string(),
                ),
                (
                    "log_time".to_string(),
                    "sensor time, continued across a restarted sim host".to_string(),
                ),
            ]),
        };
        writer.write_metadata(&meta).map_err(err)?;
        Ok(Self {
            writer,
            channel,
            sequence: 0,
            clock: SessionClock::default(),
            buf: Vec::with_capacity(8192),
            path,
        })
    }

    fn write(&mut self, r: &TickRecord, d: &Derived) -> Result<(), TelemetryError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, &TickMessage::of(r, d)).map_err(|e| {
            TelemetryError::Io {
                path: self.path.clone(),
                source: std::io::Error::other(e),
            }
        })?;
        let t = self.clock.log_time_ns(r.time);
        let header = mcap::records::MessageHeader {
            channel_id: self.channel,
            sequence: self.sequence,
            log_time: t,
            publish_time: t,
        };
        self.sequence = self.sequence.wrapping_add(1);
        let err = |source| TelemetryError::Mcap {
            path: self.path.clone(),
            source,
        };
        self.writer
            .write_to_known_channel(&header, &self.buf)
            .map_err(err)?;
        if self.sequence == 1 {
            // Close the first chunk at once: the compressor's buffers are allocated now, at the
            // start, rather than a few seconds into the run.
            self.writer.flush().map_err(err)?;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<PathBuf, TelemetryError> {
        let err = |source| TelemetryError::Mcap {
            path: self.path.clone(),
            source,
        };
        self.writer.finish().map_err(err)?;
        let mut file = self.writer.into_inner();
        file.flush().map_err(|source| TelemetryError::Io {
            path: self.path.clone(),
            source,
        })?;
        Ok(self.path)
    }
}

struct Files {
    csv: Option<CsvFiles>,
    mcap: Option<McapFile>,
    dir: PathBuf,
}

impl Files {
    fn open(dir: &Path, formats: TelemetryFormats) -> Result<Self, TelemetryError> {
        std::fs::create_dir_all(dir).map_err(|source| TelemetryError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        Ok(Files {
            csv: formats.csv.then(|| CsvFiles::open(dir)).transpose()?,
            mcap: formats.mcap.then(|| McapFile::open(dir)).transpose()?,
            dir: dir.to_path_buf(),
        })
    }

    fn write(&mut self, r: &TickRecord, kin: &LegKinematics) -> Result<(), TelemetryError> {
        let d = Derived::of(r, kin);
        if let Some(c) = &mut self.csv {
            c.write(r, &d)?;
        }
        if let Some(m) = &mut self.mcap {
            m.write(r, &d)?;
        }
        Ok(())
    }

    fn finish(self) -> Result<Option<PathBuf>, TelemetryError> {
        if let Some(mut c) = self.csv {
            c.flush()?;
        }
        self.mcap.map(McapFile::finish).transpose()
    }
}

fn drain(
    consumer: &mut Consumer<TickRecord>,
    files: &mut Files,
    kin: &LegKinematics,
    written: &mut u64,
) -> Result<(), TelemetryError> {
    while let Ok(r) = consumer.pop() {
        files.write(&r, kin)?;
        *written += 1;
    }
    Ok(())
}

/// Starts the writer thread into `dir` with a ring of `capacity` records (allocated here),
/// writing every format ([`TelemetryFormats::ALL`]).
pub fn start(
    dir: &Path,
    kin: LegKinematics,
    capacity: usize,
) -> Result<(TelemetrySink, TelemetryWriter), TelemetryError> {
    start_with(dir, kin, capacity, TelemetryFormats::ALL)
}

/// [`start`] with a choice of files.
pub fn start_with(
    dir: &Path,
    kin: LegKinematics,
    capacity: usize,
    formats: TelemetryFormats,
) -> Result<(TelemetrySink, TelemetryWriter), TelemetryError> {
    let mut files = Files::open(dir, formats)?;
    let (mut producer, mut consumer) = RingBuffer::<TickRecord>::new(capacity.max(16));
    // Touch every slot once now: the loop's first pass through the ring then takes no page
    // faults, and the memory is resident from the start instead of growing for `capacity`
    // ticks.
    while producer.push(TickRecord::zeroed()).is_ok() {}
    while consumer.pop().is_ok() {}
    let handle = std::thread::Builder::new()
        .name("telemetry".into())
        .spawn(move || {
            let mut written = 0u64;
            loop {
                drain(&mut consumer, &mut files, &kin, &mut written)?;
                if consumer.is_abandoned() {
                    drain(&mut consumer, &mut files, &kin, &mut written)?;
                    break;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            let dir = files.dir.clone();
            let mcap = files.finish()?;
            Ok(WriterReport { written, dir, mcap })
        })
        .map_err(|source| TelemetryError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
    Ok((
        TelemetrySink {
            producer,
            dropped: 0,
            pushed: 0,
        },
        TelemetryWriter { handle },
    ))
}

/// Reads the named columns of a telemetry CSV (`telemetry.csv`), line by line (the files are
/// tens of MB); the error names the file, and the line and column of a bad value.
pub fn read_csv_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, String> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = std::io::BufReader::new(file).lines();
    let header = lines
        .next()
        .ok_or_else(|| format!("{}: empty", path.display()))?
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let header: Vec<&str> = header.split(',').collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| format!("{}: no column {n}", path.display()))
        })
        .collect::<Result<_, _>>()?;
    let mut cols = vec![Vec::new(); names.len()];
    for (ln, line) in lines.enumerate() {
        let line = line.map_err(|e| format!("{}: {e}", path.display()))?;
        let fields: Vec<&str> = line.split(',').collect();
        for (c, &i) in idx.iter().enumerate() {
            let v = fields
                .get(i)
                .and_then(|f| f.parse::<f64>().ok())
                .ok_or_else(|| format!("{}: line {}: bad {}", path.display(), ln + 2, names[c]))?;
            cols[c].push(v);
        }
    }
    Ok(cols)
}

/// One message of an MCAP file, as [`read_mcap`] hands it over.
#[derive(Debug)]
pub struct McapMessage<'a> {
    /// The topic.
    pub topic: &'a str,
    /// The message encoding ("json").
    pub message_encoding: &'a str,
    /// The schema's name and encoding, if the channel has one.
    pub schema: Option<(&'a str, &'a str)>,
    /// The schema's data.
    pub schema_data: &'a [u8],
    /// Log time (ns).
    pub log_time: u64,
    /// The message bytes.
    pub data: &'a [u8],
}

/// Reads every message of an MCAP file in order, handing each to `visit`; returns the count.
pub fn read_mcap(
    path: &Path,
    mut visit: impl FnMut(&McapMessage<'_>),
) -> Result<u64, TelemetryError> {
    let bytes = std::fs::read(path).map_err(|source| TelemetryError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let stream = mcap::MessageStream::new(&bytes).map_err(|source| TelemetryError::Mcap {
        path: path.to_path_buf(),
        source,
    })?;
    let mut n = 0;
    for m in stream {
        let m = m.map_err(|source| TelemetryError::Mcap {
            path: path.to_path_buf(),
            source,
        })?;
        let schema = m.channel.schema.as_deref();
        visit(&McapMessage {
            topic: &m.channel.topic,
            message_encoding: &m.channel.message_encoding,
            schema: schema.map(|s| (s.name.as_str(), s.encoding.as_str())),
            schema_data: schema.map_or(&[][..], |s| &s.data[..]),
            log_time: m.log_time,
            data: &m.data,
        });
        n += 1;
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::files::LoadFile;
    use dmpwalk_core::robot::RobotModel;

    fn kin() -> LegKinematics {
        let robot = RobotModel::load(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/robot.toml"),
        )
        .unwrap();
        LegKinematics::new(&robot)
    }

    #[test]
    fn records_reach_the_files_and_overflow_is_counted() {
        let dir = std::env::temp_dir().join(format!("dmpwalk-telemetry-{}", std::process::id()));
        let (mut sink, writer) = start(&dir, kin(), 16).unwrap();
        let mut r = TickRecord::zeroed();
        // Faster than the writer can drain (it sleeps 5 ms between passes): some are dropped.
        for k in 0..1000u64 {
            r.seq = k;
            r.time = k as f64 * 1e-3;
            sink.push(&r);
        }
        let (pushed, dropped) = (sink.pushed, sink.dropped);
        assert_eq!(pushed + dropped, 1000);
        assert!(
            dropped > 0,
            "a 16-slot ring cannot take 1000 records at once"
        );
        drop(sink);
        let report = writer.finish().unwrap();
        assert_eq!(report.written, pushed);
        let measured = std::fs::read_to_string(dir.join("feet_measured.csv")).unwrap();
        let mut lines = measured.lines();
        assert_eq!(lines.next(), Some(FEET_HEADER));
        assert_eq!(lines.count() as u64, pushed);
        // Straight legs (q = 0): the sole is straight below each hip.
        let first = measured.lines().nth(1).unwrap();
        let v: Vec<f64> = first.split(',').map(|x| x.parse().unwrap()).collect();
        assert!(
            (v[2] - 0.09).abs() < 1e-12 && (v[3] + 0.67).abs() < 1e-12,
            "{first}"
        );
        let all = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
        let header_cols = all.lines().next().unwrap().split(',').count();
        let row_cols = all.lines().nth(1).unwrap().split(',').count();
        assert_eq!(header_cols, row_cols);
        // The MCAP file holds exactly the records written, too.
        let n = read_mcap(&dir.join(MCAP_FILE), |_| {}).unwrap();
        assert_eq!(n, pushed);
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn scratch(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("dmpwalk-telemetry-{name}-{}", std::process::id()))
    }

    #[test]
    fn mcap_reads_back_with_its_schema_and_increasing_log_time() {
        let dir = scratch("mcap");
        let formats = TelemetryFormats {
            csv: false,
            mcap: true,
        };
        let (mut sink, writer) = start_with(&dir, kin(), 4096, formats).unwrap();
        let mut r = TickRecord::zeroed();
        for k in 0..1000u64 {
            r.seq = k;
            // A sim host restarted at k = 600: its clock starts again from 0.
            r.time = if k < 600 { k } else { k - 600 } as f64 * 1e-3;
            r.state = ipc_schema::controller_state::WALK;
            r.q_des[3] = k as f64 * 1e-4;
            r.q[9] = if k == 7 { f64::NAN } else { 0.1 };
            sink.push(&r);
        }
        assert_eq!((sink.pushed, sink.dropped), (1000, 0));
        drop(sink);
        let report = writer.finish().unwrap();
        assert_eq!(report.written, 1000);
        assert!(!dir.join("telemetry.csv").exists());
        let path = report.mcap.unwrap();
        let mut seqs = Vec::new();
        let mut last_log = None;
        let n = read_mcap(&path, |m| {
            assert_eq!(m.topic, MCAP_TOPIC);
            assert_eq!(m.message_encoding, "json");
            assert_eq!(m.schema, Some((MCAP_SCHEMA_NAME, "jsonschema")));
            let schema: serde_json::Value = serde_json::from_slice(m.schema_data).unwrap();
            assert_eq!(schema["title"], MCAP_SCHEMA_NAME);
            let v: serde_json::Value = serde_json::from_slice(m.data).unwrap();
            let seq = v["seq"].as_u64().unwrap();
            assert_eq!(v["state_name"], "walk");
            let q3 = v["q_des"]["left_knee"].as_f64().unwrap();
            assert!((q3 - seq as f64 * 1e-4).abs() < 1e-15);
            if seq == 7 {
                // Non-finite values are null in JSON.
                assert!(v["q"]["right_knee"].is_null(), "{v}");
            }
            if let Some(l) = last_log {
                assert!(
                    m.log_time > l,
                    "log time must increase: {l} then {}",
                    m.log_time
                );
            }
            last_log = Some(m.log_time);
            seqs.push(seq);
        })
        .unwrap();
        assert_eq!(n, 1000);
        assert_eq!(seqs, (0..1000).collect::<Vec<_>>());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Every key of a message is in the schema, and every schema property is in the message.
    fn same_shape(path: &str, value: &serde_json::Value, schema: &serde_json::Value) {
        if let Some(obj) = value.as_object() {
            assert_eq!(schema["type"], "object", "{path}");
            let props = schema["properties"].as_object().unwrap();
            let mut a: Vec<&String> = obj.keys().collect();
            let mut b: Vec<&String> = props.keys().collect();
            a.sort();
            b.sort();
            assert_eq!(a, b, "{path}");
            for (k, v) in obj {
                same_shape(&format!("{path}.{k}"), v, &props[k]);
            }
        } else if value.is_string() {
            assert_eq!(schema["type"], "string", "{path}");
        } else if value.is_u64() {
            let t = schema["type"].as_str().unwrap();
            assert!(t == "integer" || t == "number", "{path}: {t}");
        } else {
            assert_eq!(schema["type"], "number", "{path}");
        }
    }

    #[test]
    fn schema_describes_the_messages() {
        let mut r = TickRecord::zeroed();
        r.phase = 0.5;
        let d = Derived::of(&r, &kin());
        let v = serde_json::to_value(TickMessage::of(&r, &d)).unwrap();
        same_shape("", &v, &tick_json_schema());
    }

    #[test]
    fn session_clock_continues_across_restarts() {
        let mut c = SessionClock::default();
        assert_eq!(c.log_time_ns(0.5), 500_000_000);
        assert_eq!(c.log_time_ns(0.501), 501_000_000);
        // Restart at 0: one millisecond after the last.
        assert_eq!(c.log_time_ns(0.0), 502_000_000);
        assert_eq!(c.log_time_ns(0.001), 503_000_000);
        assert_eq!(c.log_time_ns(f64::NAN), 503_000_000 + 1_000_000);
    }
}
