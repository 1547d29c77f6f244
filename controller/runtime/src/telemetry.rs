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
//! - `telemetry.csv`: every column of every record (one row per tick);
//! - `feet_target.csv` and `feet_measured.csv`: the feet in the hip frame, commanded and measured
//!   (forward kinematics of the measured joint angles, computed here, off the loop), in the
//!   project's foot-trajectory columns `t,left_x,left_y,left_z,right_x,right_y,right_z`.
//!
//! Both files hold the same columns, generated from the one table of
//! [`dmpwalk_core::record::columns`]: the CSV header and rows, the MCAP JSON Schema and messages.
//! [`TelemetryCsv`] reads a `telemetry.csv` back by [`Field`]; [`read_mcap`] reads an MCAP file.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;
use std::time::Duration;

use ipc_schema::controller_state_name;
use rtrb::{Consumer, Producer, RingBuffer};

use dmpwalk_core::gait::demo_csv::DEMO_HEADER;
use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::leg::Leg;
pub use dmpwalk_core::record::{columns, Column, Derived, Field, TickRecord, Value};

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
    /// A telemetry CSV could not be read back.
    #[error("telemetry: {path}: {message}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// What is wrong (the line and column of a bad value).
        message: String,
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
/// The name of the messages' JSON Schema (versioned like the wire types; v2 added the ground
/// adaptation's columns and the measured feet to both files).
pub const MCAP_SCHEMA_NAME: &str = "dmpwalk.TickRecord.v2";

/// Write buffer of each telemetry file (bytes): a second of CSV rows, so the writer makes a
/// few large writes a second instead of one per row.
const FILE_BUFFER: usize = 1 << 20;

/// The smallest telemetry ring (records): a smaller one would drop records while the writer
/// sleeps its period (`WRITER_PERIOD`, 5 ticks); 16 hold three periods' ticks.
const MIN_RING_CAPACITY: usize = 16;

/// Initial size of the buffer one JSON message is written into (bytes): a message is about
/// 5 kB, so it never grows after the first.
const MESSAGE_BUFFER: usize = 8192;
/// How long the writer sleeps when the ring is empty: 5 records at 1 kHz, well inside the ring.
const WRITER_PERIOD: Duration = Duration::from_millis(5);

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
        .map(|f| BufWriter::with_capacity(FILE_BUFFER, f))
        .map_err(|source| TelemetryError::Io { path, source })
}

fn io(dir: &Path, name: &str) -> impl Fn(std::io::Error) -> TelemetryError {
    let path = dir.join(name);
    move |source| TelemetryError::Io {
        path: path.clone(),
        source,
    }
}

/// The feet columns of `feet_target.csv` or `feet_measured.csv`, after `t`.
fn feet_fields(of: fn(Leg, usize) -> Field) -> [Field; 6] {
    core::array::from_fn(|i| of(Leg::BOTH[i / 3], i % 3))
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
        writeln!(f.all, "{}", csv_header()).map_err(io(dir, "telemetry.csv"))?;
        let feet_header = DEMO_HEADER.join(",");
        writeln!(f.target, "{feet_header}").map_err(io(dir, "feet_target.csv"))?;
        writeln!(f.measured, "{feet_header}").map_err(io(dir, "feet_measured.csv"))?;
        Ok(f)
    }

    fn write(&mut self, r: &TickRecord, d: &Derived) -> Result<(), TelemetryError> {
        let dir = self.dir.clone();
        write_csv_row(&mut self.all, columns().iter().map(|c| c.field), r, d)
            .map_err(io(&dir, "telemetry.csv"))?;
        for (w, of, name) in [
            (
                &mut self.target,
                Field::Target as fn(Leg, usize) -> Field,
                "feet_target.csv",
            ),
            (&mut self.measured, Field::Measured, "feet_measured.csv"),
        ] {
            let fields = core::iter::once(Field::Time).chain(feet_fields(of));
            write_csv_row(w, fields, r, d).map_err(io(&dir, name))?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<(), TelemetryError> {
        let dir = self.dir.clone();
        self.all.flush().map_err(io(&dir, "telemetry.csv"))?;
        self.target.flush().map_err(io(&dir, "feet_target.csv"))?;
        self.measured.flush().map_err(io(&dir, "feet_measured.csv"))
    }
}

/// The header of `telemetry.csv`: every column's name.
pub fn csv_header() -> String {
    let names: Vec<&str> = columns().iter().map(|c| c.name.as_str()).collect();
    names.join(",")
}

fn write_csv_row(
    w: &mut impl Write,
    fields: impl Iterator<Item = Field>,
    r: &TickRecord,
    d: &Derived,
) -> std::io::Result<()> {
    for (i, field) in fields.enumerate() {
        if i > 0 {
            w.write_all(b",")?;
        }
        write!(w, "{}", field.get(r, d))?;
    }
    w.write_all(b"\n")
}

// ---- MCAP ---------------------------------------------------------------------------------

/// Appends one value as JSON: integers as integers, non-finite floats as `null`.
fn push_json_value(buf: &mut Vec<u8>, v: Value) {
    match v {
        Value::Unsigned(x) => {
            let _ = write!(buf, "{x}");
        }
        Value::Signed(x) => {
            let _ = write!(buf, "{x}");
        }
        Value::Float(x) if x.is_finite() => {
            // serde_json writes the shortest representation that reads back exactly.
            let _ = serde_json::to_writer(&mut *buf, &x);
        }
        Value::Float(_) => buf.extend_from_slice(b"null"),
    }
}

/// Deepest nesting of a column's JSON path (`dmp.y.left.x`).
const MAX_PATH: usize = 4;

/// One MCAP message: the record as a JSON tree of the columns' paths, written straight into
/// `buf` (the columns keep each object's members together, so one pass opens and closes them).
pub fn tick_message(buf: &mut Vec<u8>, r: &TickRecord, d: &Derived) {
    let mut open: [&str; MAX_PATH] = [""; MAX_PATH];
    let mut depth = 0;
    // Whether the object open at each level has a member yet (level 0: the message).
    let mut has_member = [false; MAX_PATH + 1];
    buf.push(b'{');
    for c in columns() {
        let (parents, key) = c.path.split_at(c.path.len() - 1);
        let common = open[..depth]
            .iter()
            .zip(parents)
            .take_while(|(a, b)| a == b)
            .count();
        for _ in common..depth {
            buf.push(b'}');
        }
        depth = common;
        for p in &parents[common..] {
            if has_member[depth] {
                buf.push(b',');
            }
            has_member[depth] = true;
            let _ = write!(buf, "\"{p}\":{{");
            open[depth] = p;
            depth += 1;
            has_member[depth] = false;
        }
        if has_member[depth] {
            buf.push(b',');
        }
        has_member[depth] = true;
        let v = c.field.get(r, d);
        let _ = write!(buf, "\"{}\":", key[0]);
        push_json_value(buf, v);
        if c.labelled {
            let name = match v {
                Value::Unsigned(x) => u32::try_from(x).map_or("unknown", controller_state_name),
                Value::Signed(_) | Value::Float(_) => "unknown",
            };
            let _ = write!(buf, ",\"{}_name\":\"{name}\"", key[0]);
        }
    }
    for _ in 0..depth {
        buf.push(b'}');
    }
    buf.push(b'}');
}

/// The JSON Schema (draft 2020-12) of the messages, from the same columns.
pub fn tick_json_schema() -> serde_json::Value {
    use serde_json::{json, Map, Value as Json};
    fn object(d: &str) -> Json {
        json!({"type": "object", "description": d, "properties": Map::new(), "required": []})
    }
    fn insert(node: &mut Json, key: &str, value: Json) {
        node["required"]
            .as_array_mut()
            .expect("an object node")
            .push(json!(key));
        node["properties"][key] = value;
    }
    let mut root = object("One tick of the dmpwalk controller. Non-finite values appear as null.");
    for c in columns() {
        let (parents, key) = c.path.split_at(c.path.len() - 1);
        let mut node = &mut root;
        for p in parents {
            if node["properties"].get(*p).is_none() {
                insert(node, p, object(p));
            }
            node = &mut node["properties"][*p];
        }
        let kind = match c.field.get(&TickRecord::zeroed(), &Derived::default()) {
            Value::Float(_) => "number",
            Value::Unsigned(_) | Value::Signed(_) => "integer",
        };
        let doc = format!("{} ({})", c.doc, c.unit);
        insert(node, key[0], json!({"type": kind, "description": doc}));
        if c.labelled {
            let name = format!("{}_name", key[0]);
            insert(
                node,
                &name,
                json!({"type": "string", "description": format!("{}, in words", c.doc)}),
            );
        }
    }
    root["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
    root["title"] = json!(MCAP_SCHEMA_NAME);
    root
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
            buf: Vec::with_capacity(MESSAGE_BUFFER),
            path,
        })
    }

    fn write(&mut self, r: &TickRecord, d: &Derived) -> Result<(), TelemetryError> {
        self.buf.clear();
        tick_message(&mut self.buf, r, d);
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
    let (mut producer, mut consumer) =
        RingBuffer::<TickRecord>::new(capacity.max(MIN_RING_CAPACITY));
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
                std::thread::sleep(WRITER_PERIOD);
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

/// Columns of a `telemetry.csv` read back, by [`Field`].
#[derive(Debug, Clone)]
pub struct TelemetryCsv {
    fields: Vec<Field>,
    columns: Vec<Vec<f64>>,
}

impl TelemetryCsv {
    /// Reads the `fields` columns of the telemetry CSV at `path`, line by line (the files are
    /// tens of MB); an error names the file, and the line and column of a bad value.
    pub fn read(path: &Path, fields: &[Field]) -> Result<Self, TelemetryError> {
        let err = |message: String| TelemetryError::Csv {
            path: path.to_path_buf(),
            message,
        };
        let file = File::open(path).map_err(|source| TelemetryError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut lines = std::io::BufReader::new(file).lines();
        let header = lines
            .next()
            .ok_or_else(|| err("empty".into()))?
            .map_err(|e| err(e.to_string()))?;
        let header: Vec<&str> = header.split(',').collect();
        let mut names = Vec::with_capacity(fields.len());
        let mut index = Vec::with_capacity(fields.len());
        for field in fields {
            let name = columns()
                .iter()
                .find(|c| c.field == *field)
                .map(|c| c.name.as_str())
                .ok_or_else(|| err(format!("{field:?} is no column of the record")))?;
            let i = header
                .iter()
                .position(|h| *h == name)
                .ok_or_else(|| err(format!("no column {name}")))?;
            names.push(name);
            index.push(i);
        }
        let mut columns = vec![Vec::new(); fields.len()];
        for (n, line) in lines.enumerate() {
            let line = line.map_err(|e| err(e.to_string()))?;
            let values: Vec<&str> = line.split(',').collect();
            for (c, &i) in index.iter().enumerate() {
                let v = values
                    .get(i)
                    .and_then(|f| f.parse::<f64>().ok())
                    .ok_or_else(|| err(format!("line {}: bad {}", n + 2, names[c])))?;
                columns[c].push(v);
            }
        }
        Ok(Self {
            fields: fields.to_vec(),
            columns,
        })
    }

    /// One of the columns read (empty if it was not asked for).
    pub fn column(&self, field: Field) -> &[f64] {
        self.fields
            .iter()
            .position(|f| *f == field)
            .map_or(&[], |i| &self.columns[i])
    }

    /// Rows read.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, Vec::len)
    }

    /// Whether no row was read.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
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
        assert_eq!(lines.next(), Some(DEMO_HEADER.join(",").as_str()));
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
            r.state = dmpwalk_core::state::ControllerState::Walk;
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
        } else if value.is_u64() || value.is_i64() {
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
        let mut buf = Vec::new();
        tick_message(&mut buf, &r, &d);
        let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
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

    #[test]
    fn both_files_hold_every_column_with_the_same_values() {
        let dir = scratch("columns");
        let (mut sink, writer) = start(&dir, kin(), 64).unwrap();
        let mut r = TickRecord::zeroed();
        r.seq = 3;
        r.time = 0.25;
        r.adjust_foot = Some(Leg::Right);
        r.adjust_g = [-0.5, -0.48];
        r.ground.right = 0.02;
        r.body = 0.01;
        r.q[3] = 0.7;
        sink.push(&r);
        drop(sink);
        writer.finish().unwrap();
        let d = Derived::of(&r, &kin());
        let fields: Vec<Field> = columns().iter().map(|c| c.field).collect();
        let csv = TelemetryCsv::read(&dir.join("telemetry.csv"), &fields).unwrap();
        assert_eq!(csv.len(), 1);
        let mut messages = Vec::new();
        read_mcap(&dir.join(MCAP_FILE), |m| {
            messages.push(serde_json::from_slice::<serde_json::Value>(m.data).unwrap())
        })
        .unwrap();
        assert_eq!(messages.len(), 1);
        for c in columns() {
            let want = c.field.get(&r, &d).as_f64();
            assert_eq!(csv.column(c.field)[0], want, "csv {}", c.name);
            let mut v = &messages[0];
            for p in &c.path {
                v = &v[*p];
            }
            assert_eq!(v.as_f64(), Some(want), "mcap {}", c.path.join("."));
        }
        assert_eq!(messages[0]["adjust"]["foot"], 1);
        assert_eq!(messages[0]["state_name"], "waiting");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
