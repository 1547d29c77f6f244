//! Per-tick telemetry, handed out of the realtime loop through a preallocated lock-free
//! single-producer single-consumer ring to a writer thread that writes files.
//!
//! The loop never blocks or allocates for telemetry: [`TelemetrySink::push`] copies one
//! fixed-size record into the ring, and when the writer has fallen behind the record is dropped
//! and counted, not queued without bound.
//!
//! Files written into the output directory:
//! - `telemetry.csv`: every field of every record (one row per tick);
//! - `feet_target.csv` and `feet_measured.csv`: the feet in the hip frame, commanded and measured
//!   (forward kinematics of the measured joint angles, computed here, off the loop), in the
//!   project's foot-trajectory columns `t,left_x,left_y,left_z,right_x,right_y,right_z`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Duration;

use ipc_schema::{JOINT_COUNT, LEG_JOINTS};
use rtrb::{Consumer, Producer, RingBuffer};

use crate::ik::{LegKinematics, Side};

/// The foot-trajectory CSV header used by every file of this project that holds feet positions.
pub const FEET_HEADER: &str = "t,left_x,left_y,left_z,right_x,right_y,right_z";

/// One tick, as the loop saw it. Plain data, `Copy`: filled in place in the tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Sensor sequence number answered.
    pub seq: u64,
    /// Sensor time (s).
    pub time: f64,
    /// Controller state (`ipc_schema::controller_state`).
    pub state: u32,
    /// Left-leg oscillator phase φ (rad).
    pub phase: f64,
    /// Oscillator frequency ω (rad/s).
    pub omega: f64,
    /// The six DMPs' outputs y: left x, y, z, right x, y, z (m).
    pub dmp_y: [f64; 6],
    /// The six DMPs' offsets g (m).
    pub dmp_g: [f64; 6],
    /// The six DMPs' amplitudes r (m).
    pub dmp_r: [f64; 6],
    /// Foot targets in the hip frame, [left, right] (m).
    pub foot_target: [[f64; 3]; 2],
    /// Joint position setpoints (rad).
    pub q_des: [f64; JOINT_COUNT],
    /// Measured joint positions (rad).
    pub q: [f64; JOINT_COUNT],
    /// Contact flags, [left, right].
    pub contact: [u32; 2],
    /// Normal foot forces (N).
    pub foot_force: [f64; 2],
    /// Pelvis position, world (m).
    pub pelvis: [f64; 3],
    /// Torso tilt (rad).
    pub tilt: f64,
    /// Pelvis orientation, world from pelvis (w, x, y, z); the writer turns it into roll,
    /// pitch and yaw.
    pub orientation: [f64; 4],
    /// IK flags per leg (bits of `crate::ik::IkFlags`).
    pub ik_flags: [u16; 2],
    /// Wake-up lateness (ns; 0 in lockstep).
    pub lateness_ns: u64,
    /// Compute time of the previous tick (ns).
    pub compute_ns: u64,
}

impl TickRecord {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            seq: 0,
            time: 0.0,
            state: 0,
            phase: 0.0,
            omega: 0.0,
            dmp_y: [0.0; 6],
            dmp_g: [0.0; 6],
            dmp_r: [0.0; 6],
            foot_target: [[0.0; 3]; 2],
            q_des: [0.0; JOINT_COUNT],
            q: [0.0; JOINT_COUNT],
            contact: [0; 2],
            foot_force: [0.0; 2],
            pelvis: [0.0; 3],
            tilt: 0.0,
            orientation: [1.0, 0.0, 0.0, 0.0],
            ik_flags: [0; 2],
            lateness_ns: 0,
            compute_ns: 0,
        }
    }
}

/// Why telemetry could not be set up or written.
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

struct Files {
    all: BufWriter<File>,
    target: BufWriter<File>,
    measured: BufWriter<File>,
    dir: PathBuf,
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
    h
}

impl Files {
    fn open(dir: &Path) -> Result<Self, TelemetryError> {
        std::fs::create_dir_all(dir).map_err(|source| TelemetryError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let mut f = Files {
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

    fn write(&mut self, r: &TickRecord, kin: &LegKinematics) -> Result<(), TelemetryError> {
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
        let [qw, qx, qy, qz] = r.orientation;
        let roll = (2.0 * (qw * qx + qy * qz)).atan2(1.0 - 2.0 * (qx * qx + qy * qy));
        let pitch = (2.0 * (qw * qy - qz * qx)).clamp(-1.0, 1.0).asin();
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        writeln!(
            w,
            ",{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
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
            r.compute_ns
        )
        .map_err(&e)?;
        let [l, rt] = r.foot_target;
        writeln!(
            self.target,
            "{},{},{},{},{},{},{}",
            r.time, l[0], l[1], l[2], rt[0], rt[1], rt[2]
        )
        .map_err(io(&dir, "feet_target.csv"))?;
        let mut feet = [[0.0; 3]; 2];
        for side in Side::BOTH {
            let o = side.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| r.q[o + j]);
            feet[side.index()] = kin.fk(side, &q).sole;
        }
        let [l, rt] = feet;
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

/// Starts the writer thread into `dir` with a ring of `capacity` records (allocated here).
pub fn start(
    dir: &Path,
    kin: LegKinematics,
    capacity: usize,
) -> Result<(TelemetrySink, TelemetryWriter), TelemetryError> {
    let mut files = Files::open(dir)?;
    let (producer, mut consumer) = RingBuffer::<TickRecord>::new(capacity.max(16));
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
            files.flush()?;
            Ok(WriterReport {
                written,
                dir: files.dir.clone(),
            })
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::RobotModel;

    fn kin() -> LegKinematics {
        let robot =
            RobotModel::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/robot.toml"))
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
        let _ = std::fs::remove_dir_all(&dir);
    }
}
