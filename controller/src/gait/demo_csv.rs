//! Demonstrations as time series and as CSV files.
//!
//! # The format
//! One header line, then one sample per line, comma-separated:
//!
//! ```text
//! t,left_x,left_y,left_z,right_x,right_y,right_z
//! 0,-0.1,0.09,-0.56,0.1,-0.09,-0.56
//! ```
//!
//! `t` in seconds, strictly increasing (it need not start at 0); the foot reference points (the
//! sole point below each ankle) in metres, in the hip frame: origin midway between the hip
//! centres, x forward, y left, z up. Every CSV this project writes for foot trajectories uses
//! these columns ([`DEMO_HEADER`]).
//!
//! Reading is by header name, so the column order is free. **Extra columns are ignored** (a
//! motion-capture export may carry frame numbers or markers); a misspelt required column is
//! still caught, as missing. A required column given twice is refused. Whitespace around names
//! and values is trimmed. Blank lines and comments are refused, so a data line's number is
//! always its sample index + 2 ([`line_of_sample`]); that is how the index-based
//! [`DemonstrationError`] (shared with in-memory demonstrations) becomes the line-based
//! [`DemoFormatError`].
//!
//! Writing uses Rust's shortest round-trip representation of each value, so a file read back
//! gives the same numbers bit for bit.

use std::fmt;
use std::fs::File;
use std::io::{self, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::pattern::{Feet, Leg};

/// The header of every foot-trajectory CSV, in the order the project writes it.
pub const DEMO_HEADER: [&str; 7] = [
    "t", "left_x", "left_y", "left_z", "right_x", "right_y", "right_z",
];

/// The time column's name.
pub const TIME_COLUMN: &str = "t";

/// Minimum samples [`DemoRequirements::default`] asks for: enough to fit a rhythmic DMP with a
/// handful of basis functions. Callers fitting N basis functions should ask for more than N.
pub const DEFAULT_MIN_SAMPLES: usize = 20;

/// The 1-based line of the sample with 0-based index `index` in a demonstration file
/// (the header is line 1).
pub const fn line_of_sample(index: usize) -> u64 {
    index as u64 + 2
}

/// One of the six foot coordinates, each learned by its own DMP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FootCoordinate {
    LeftX,
    LeftY,
    LeftZ,
    RightX,
    RightY,
    RightZ,
}

impl FootCoordinate {
    /// All six, in the column order of [`DEMO_HEADER`].
    pub const ALL: [FootCoordinate; 6] = [
        FootCoordinate::LeftX,
        FootCoordinate::LeftY,
        FootCoordinate::LeftZ,
        FootCoordinate::RightX,
        FootCoordinate::RightY,
        FootCoordinate::RightZ,
    ];

    /// The CSV column name.
    pub const fn column(self) -> &'static str {
        DEMO_HEADER[1 + self.index()]
    }

    /// Position in [`FootCoordinate::ALL`].
    pub const fn index(self) -> usize {
        match self.leg() {
            Leg::Left => self.axis(),
            Leg::Right => 3 + self.axis(),
        }
    }

    /// The foot this coordinate belongs to.
    pub const fn leg(self) -> Leg {
        match self {
            FootCoordinate::LeftX | FootCoordinate::LeftY | FootCoordinate::LeftZ => Leg::Left,
            _ => Leg::Right,
        }
    }

    /// The axis: 0 = x (forward), 1 = y (left), 2 = z (up).
    pub const fn axis(self) -> usize {
        match self {
            FootCoordinate::LeftX | FootCoordinate::RightX => 0,
            FootCoordinate::LeftY | FootCoordinate::RightY => 1,
            FootCoordinate::LeftZ | FootCoordinate::RightZ => 2,
        }
    }
}

impl fmt::Display for FootCoordinate {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.column())
    }
}

/// What the caller claims about a demonstration's periodicity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum PeriodClaim {
    /// Nothing; only the sample count is checked.
    #[default]
    Unknown,
    /// The recording lasts at least this many seconds (one gait period).
    AtLeast { period: f64 },
    /// The recording is exactly one period, closed: its last sample repeats its first (as
    /// [`crate::gait::ReferencePattern::sample`] writes one period). Every foot coordinate's
    /// first and last values must agree within `tolerance` metres.
    ExactlyOne { tolerance: f64 },
}

/// What a demonstration must satisfy beyond being a valid time series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoRequirements {
    /// Fewest samples accepted (at least [`Demonstration::MIN_SAMPLES`] in any case).
    pub min_samples: usize,
    /// The periodicity claim to check.
    pub period: PeriodClaim,
}

impl Default for DemoRequirements {
    fn default() -> Self {
        DemoRequirements {
            min_samples: DEFAULT_MIN_SAMPLES,
            period: PeriodClaim::Unknown,
        }
    }
}

/// A refused demonstration, located by 0-based sample index.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemonstrationError {
    #[error("demonstration has {time} time stamps but {feet} foot samples")]
    LengthMismatch { time: usize, feet: usize },
    #[error("sample {index}: column {column} is {value}, not a finite number")]
    NonFinite {
        index: usize,
        column: &'static str,
        value: f64,
    },
    #[error(
        "sample {index}: time {current} s does not increase (the sample before is at {previous} s)"
    )]
    NonIncreasingTime {
        index: usize,
        previous: f64,
        current: f64,
    },
    #[error("demonstration has {found} samples, fewer than the {minimum} required")]
    TooFewSamples { found: usize, minimum: usize },
    #[error("demonstration lasts {duration} s, less than the declared period of {period} s")]
    ShorterThanPeriod { duration: f64, period: f64 },
    #[error(
        "demonstration declared to be exactly one period does not close: column {column} is \
         {first} m at the first sample and {last} m at the last (sample {last_index}), a gap of \
         {gap} m, more than the tolerance of {tolerance} m"
    )]
    NotPeriodic {
        column: &'static str,
        first: f64,
        last: f64,
        gap: f64,
        tolerance: f64,
        last_index: usize,
    },
    #[error("invalid requirement: {what} = {value}")]
    InvalidRequirement { what: &'static str, value: f64 },
}

/// A refused demonstration file's content, located by 1-based line (the header is line 1).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemoFormatError {
    #[error("the file is empty; expected the header {}", DEMO_HEADER.join(","))]
    Empty,
    #[error(
        "line 1: missing column(s) {}; the header must contain {}",
        .missing.join(", "),
        DEMO_HEADER.join(",")
    )]
    MissingColumns { missing: Vec<&'static str> },
    #[error("line 1: column {column} appears more than once")]
    DuplicateColumn { column: &'static str },
    #[error("line {line}: {found} fields, but the header has {expected}")]
    FieldCount { line: u64, expected: u64, found: u64 },
    #[error("line {line}: blank line; a demonstration has exactly one sample per line")]
    BlankLine { line: u64 },
    #[error("line {line}, column {column}: cannot read {text:?} as a number")]
    Unparsable {
        line: u64,
        column: &'static str,
        text: String,
    },
    #[error("line {line}, column {column}: {value} is not a finite number")]
    NonFinite {
        line: u64,
        column: &'static str,
        value: f64,
    },
    #[error("line {line}: time {current} s does not increase (line {} has {previous} s)", .line - 1)]
    NonIncreasingTime {
        line: u64,
        previous: f64,
        current: f64,
    },
    #[error("{found} samples, fewer than the {minimum} required")]
    TooFewSamples { found: usize, minimum: usize },
    #[error("the samples last {duration} s, less than the declared period of {period} s")]
    ShorterThanPeriod { duration: f64, period: f64 },
    #[error(
        "declared to be exactly one period but does not close: column {column} is {first} m on \
         line 2 and {last} m on line {last_line}, a gap of {gap} m, more than the tolerance of \
         {tolerance} m"
    )]
    NotPeriodic {
        column: &'static str,
        first: f64,
        last: f64,
        gap: f64,
        tolerance: f64,
        last_line: u64,
    },
    #[error("invalid requirement: {what} = {value}")]
    InvalidRequirement { what: &'static str, value: f64 },
    #[error("line {line}: {message}")]
    Malformed { line: u64, message: String },
}

impl From<DemonstrationError> for DemoFormatError {
    /// Locates an index-based error in the file: sample `i` is on line `i + 2`.
    fn from(error: DemonstrationError) -> Self {
        match error {
            DemonstrationError::LengthMismatch { time, feet } => DemoFormatError::Malformed {
                line: line_of_sample(time.min(feet)),
                message: format!("{time} time stamps but {feet} foot samples"),
            },
            DemonstrationError::NonFinite {
                index,
                column,
                value,
            } => DemoFormatError::NonFinite {
                line: line_of_sample(index),
                column,
                value,
            },
            DemonstrationError::NonIncreasingTime {
                index,
                previous,
                current,
            } => DemoFormatError::NonIncreasingTime {
                line: line_of_sample(index),
                previous,
                current,
            },
            DemonstrationError::TooFewSamples { found, minimum } => {
                DemoFormatError::TooFewSamples { found, minimum }
            }
            DemonstrationError::ShorterThanPeriod { duration, period } => {
                DemoFormatError::ShorterThanPeriod { duration, period }
            }
            DemonstrationError::NotPeriodic {
                column,
                first,
                last,
                gap,
                tolerance,
                last_index,
            } => DemoFormatError::NotPeriodic {
                column,
                first,
                last,
                gap,
                tolerance,
                last_line: line_of_sample(last_index),
            },
            DemonstrationError::InvalidRequirement { what, value } => {
                DemoFormatError::InvalidRequirement { what, value }
            }
        }
    }
}

/// A demonstration file that could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum DemoFileError {
    #[error("demonstration file {}: {error}", .path.display())]
    Io { path: PathBuf, error: io::Error },
    #[error("demonstration file {}: {error}", .path.display())]
    Format {
        path: PathBuf,
        error: DemoFormatError,
    },
}

/// A demonstration: both feet in the hip frame, sampled at strictly increasing finite times.
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    time: Vec<f64>,
    feet: Vec<Feet>,
}

impl Demonstration {
    /// Fewest samples any demonstration has (it needs a duration).
    pub const MIN_SAMPLES: usize = 2;

    /// Validates a time series: equal lengths, at least [`Self::MIN_SAMPLES`] samples, every
    /// value finite, time strictly increasing.
    pub fn new(time: Vec<f64>, feet: Vec<Feet>) -> Result<Self, DemonstrationError> {
        if time.len() != feet.len() {
            return Err(DemonstrationError::LengthMismatch {
                time: time.len(),
                feet: feet.len(),
            });
        }
        for (index, (&t, sample)) in time.iter().zip(&feet).enumerate() {
            let previous = index.checked_sub(1).map(|i| time[i]);
            check_sample(index, previous, t, sample)?;
        }
        if time.len() < Self::MIN_SAMPLES {
            return Err(DemonstrationError::TooFewSamples {
                found: time.len(),
                minimum: Self::MIN_SAMPLES,
            });
        }
        Ok(Demonstration { time, feet })
    }

    /// For producers whose samples are valid by construction.
    pub(crate) fn from_trusted(time: Vec<f64>, feet: Vec<Feet>) -> Self {
        debug_assert!(Demonstration::new(time.clone(), feet.clone()).is_ok());
        Demonstration { time, feet }
    }

    /// Sample times, s.
    pub fn time(&self) -> &[f64] {
        &self.time
    }

    /// Both feet at each sample, hip frame, m.
    pub fn feet(&self) -> &[Feet] {
        &self.feet
    }

    /// Number of samples (at least [`Self::MIN_SAMPLES`]).
    pub fn len(&self) -> usize {
        self.time.len()
    }

    /// Always false: a demonstration has at least two samples.
    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }

    /// Time from the first to the last sample, s.
    pub fn duration(&self) -> f64 {
        self.time[self.time.len() - 1] - self.time[0]
    }

    /// One foot coordinate's values, sample by sample.
    pub fn coordinate(&self, coordinate: FootCoordinate) -> impl Iterator<Item = f64> + '_ {
        self.feet.iter().map(move |f| f.get(coordinate))
    }

    /// Checks the caller's requirements: sample count, then the periodicity claim.
    pub fn check(&self, requirements: &DemoRequirements) -> Result<(), DemonstrationError> {
        let minimum = requirements.min_samples.max(Self::MIN_SAMPLES);
        if self.len() < minimum {
            return Err(DemonstrationError::TooFewSamples {
                found: self.len(),
                minimum,
            });
        }
        match requirements.period {
            PeriodClaim::Unknown => Ok(()),
            PeriodClaim::AtLeast { period } => {
                if !(period.is_finite() && period > 0.0) {
                    return Err(DemonstrationError::InvalidRequirement {
                        what: "period",
                        value: period,
                    });
                }
                let duration = self.duration();
                // Relative slack for a duration written as a sum of rounded intervals.
                if duration < period * (1.0 - 1e-9) {
                    return Err(DemonstrationError::ShorterThanPeriod { duration, period });
                }
                Ok(())
            }
            PeriodClaim::ExactlyOne { tolerance } => {
                if !(tolerance.is_finite() && tolerance >= 0.0) {
                    return Err(DemonstrationError::InvalidRequirement {
                        what: "periodicity tolerance",
                        value: tolerance,
                    });
                }
                let last_index = self.len() - 1;
                let (first, last) = (&self.feet[0], &self.feet[last_index]);
                let worst = FootCoordinate::ALL
                    .iter()
                    .map(|&c| (c, first.get(c), last.get(c)))
                    .max_by(|a, b| (a.1 - a.2).abs().total_cmp(&(b.1 - b.2).abs()));
                match worst {
                    Some((c, first, last)) if (first - last).abs() > tolerance => {
                        Err(DemonstrationError::NotPeriodic {
                            column: c.column(),
                            first,
                            last,
                            gap: (first - last).abs(),
                            tolerance,
                            last_index,
                        })
                    }
                    _ => Ok(()),
                }
            }
        }
    }
}

/// Checks one sample: finite values, time above the previous one.
fn check_sample(
    index: usize,
    previous: Option<f64>,
    t: f64,
    feet: &Feet,
) -> Result<(), DemonstrationError> {
    let values = std::iter::once((TIME_COLUMN, t))
        .chain(FootCoordinate::ALL.iter().map(|&c| (c.column(), feet.get(c))));
    for (column, value) in values {
        if !value.is_finite() {
            return Err(DemonstrationError::NonFinite {
                index,
                column,
                value,
            });
        }
    }
    match previous {
        Some(previous) if t <= previous => Err(DemonstrationError::NonIncreasingTime {
            index,
            previous,
            current: t,
        }),
        _ => Ok(()),
    }
}

/// A value in its shortest round-trip form, with an exponent when plain notation would be long.
struct Number(f64);

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let magnitude = self.0.abs();
        if self.0 == 0.0 || (1e-5..1e15).contains(&magnitude) {
            write!(f, "{}", self.0)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

/// Writes a demonstration as CSV (header [`DEMO_HEADER`], one sample per line).
pub fn write_demo<W: Write>(writer: W, demo: &Demonstration) -> io::Result<()> {
    let mut out = BufWriter::new(writer);
    writeln!(out, "{}", DEMO_HEADER.join(","))?;
    for (&t, feet) in demo.time.iter().zip(&demo.feet) {
        write!(out, "{}", Number(t))?;
        for c in FootCoordinate::ALL {
            write!(out, ",{}", Number(feet.get(c)))?;
        }
        writeln!(out)?;
    }
    out.flush()
}

/// Writes a demonstration to a CSV file, replacing it.
pub fn write_demo_file(path: impl AsRef<Path>, demo: &Demonstration) -> Result<(), DemoFileError> {
    let path = path.as_ref();
    let io_error = |error| DemoFileError::Io {
        path: path.to_path_buf(),
        error,
    };
    let file = File::create(path).map_err(io_error)?;
    write_demo(file, demo).map_err(io_error)
}

/// Reads a demonstration from CSV and checks it against `requirements`. Errors name the line
/// (1-based, header = 1) and, for a value, the column.
pub fn read_demo<R: Read>(
    reader: R,
    requirements: &DemoRequirements,
) -> Result<Demonstration, DemoFormatError> {
    let mut csv = csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(reader);
    let header = csv.headers().map_err(|e| malformed(&e, 1))?.clone();
    if header.iter().all(str::is_empty) {
        return Err(DemoFormatError::Empty);
    }
    // Field position of each of the seven required columns.
    let mut positions = [0usize; 7];
    let mut missing = Vec::new();
    for (slot, &name) in positions.iter_mut().zip(&DEMO_HEADER) {
        let mut found = header.iter().enumerate().filter(|(_, h)| *h == name);
        match (found.next(), found.next()) {
            (Some((i, _)), None) => *slot = i,
            (Some(_), Some(_)) => return Err(DemoFormatError::DuplicateColumn { column: name }),
            (None, _) => missing.push(name),
        }
    }
    if !missing.is_empty() {
        return Err(DemoFormatError::MissingColumns { missing });
    }

    let mut time = Vec::new();
    let mut feet = Vec::new();
    let mut record = csv::StringRecord::new();
    loop {
        let index = time.len();
        let line = line_of_sample(index);
        match csv.read_record(&mut record) {
            Ok(false) => break,
            Ok(true) => {}
            Err(e) => return Err(csv_error(&e, line)),
        }
        let found_line = record.position().map_or(line, |p| p.line());
        if found_line != line {
            return Err(DemoFormatError::BlankLine { line });
        }
        let mut values = [0.0; 7];
        for ((value, &field), &name) in values.iter_mut().zip(&positions).zip(&DEMO_HEADER) {
            let text = record.get(field).unwrap_or("");
            *value = text.parse().map_err(|_| DemoFormatError::Unparsable {
                line,
                column: name,
                text: text.to_owned(),
            })?;
        }
        let sample = Feet {
            left: [values[1], values[2], values[3]],
            right: [values[4], values[5], values[6]],
        };
        check_sample(index, time.last().copied(), values[0], &sample)?;
        time.push(values[0]);
        feet.push(sample);
    }

    if time.len() < Demonstration::MIN_SAMPLES {
        return Err(DemoFormatError::TooFewSamples {
            found: time.len(),
            minimum: requirements.min_samples.max(Demonstration::MIN_SAMPLES),
        });
    }
    let demo = Demonstration { time, feet };
    demo.check(requirements)?;
    Ok(demo)
}

/// Reads a demonstration from a CSV file (see [`read_demo`]).
pub fn read_demo_file(
    path: impl AsRef<Path>,
    requirements: &DemoRequirements,
) -> Result<Demonstration, DemoFileError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|error| DemoFileError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    read_demo(file, requirements).map_err(|error| DemoFileError::Format {
        path: path.to_path_buf(),
        error,
    })
}

fn csv_error(error: &csv::Error, line: u64) -> DemoFormatError {
    match error.kind() {
        csv::ErrorKind::UnequalLengths {
            pos,
            expected_len,
            len,
        } => DemoFormatError::FieldCount {
            line: pos.as_ref().map_or(line, |p| p.line()),
            expected: *expected_len,
            found: *len,
        },
        _ => malformed(error, line),
    }
}

fn malformed(error: &csv::Error, line: u64) -> DemoFormatError {
    let line = error.position().map_or(line, |p| p.line());
    DemoFormatError::Malformed {
        line,
        message: error.to_string(),
    }
}
