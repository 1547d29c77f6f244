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
//! and values is trimmed, as is one pair of double quotes around a field (quoted fields
//! containing commas are not supported: the data is numbers). Lines end with `\n` or `\r\n`; a
//! UTF-8 byte-order mark is skipped. Blank lines between samples and comments are refused, so a
//! data line's number is always its sample index + 2 ([`line_of_sample`]); that is how the
//! index-based
//! [`DemonstrationError`] (shared with in-memory demonstrations) becomes the line-based
//! [`DemoFormatError`].
//!
//! Writing uses Rust's shortest round-trip representation of each value, so a file read back
//! gives the same numbers bit for bit.

use std::fmt;
use std::io::{self, BufRead, BufReader, BufWriter, Read, Write};
use std::path::PathBuf;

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
    FieldCount {
        line: u64,
        expected: u64,
        found: u64,
    },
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
    /// Foot values that are empty or not finite, every one of them, in line order.
    #[error("{} with missing or non-finite values: {}", plural_rows(*.rows), describe(.values))]
    MissingValues {
        /// Number of rows concerned.
        rows: usize,
        /// Each value, in line order.
        values: Vec<MissingValue>,
    },
    /// Missing values that [`FillPolicy`] may not bridge.
    #[error("{column}, lines {first_line}-{last_line}: {reason}")]
    Unfillable {
        column: &'static str,
        first_line: u64,
        last_line: u64,
        reason: String,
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

/// A foot value that is empty or not a finite number.
#[derive(Debug, Clone, PartialEq)]
pub struct MissingValue {
    /// 1-based line.
    pub line: u64,
    /// Column name.
    pub column: &'static str,
    /// The text found (empty for a missing value).
    pub text: String,
}

/// Most values listed in a [`DemoFormatError::MissingValues`] message (all are in the error).
const LISTED_VALUES: usize = 10;

fn plural_rows(rows: usize) -> String {
    if rows == 1 {
        "1 row".into()
    } else {
        format!("{rows} rows")
    }
}

fn describe(values: &[MissingValue]) -> String {
    let mut parts: Vec<String> = values
        .iter()
        .take(LISTED_VALUES)
        .map(|v| {
            if v.text.is_empty() {
                format!("line {} {} empty", v.line, v.column)
            } else {
                format!("line {} {} = {}", v.line, v.column, v.text)
            }
        })
        .collect();
    if values.len() > LISTED_VALUES {
        parts.push(format!("and {} more", values.len() - LISTED_VALUES));
    }
    parts.join("; ")
}

/// How missing foot values (empty or non-finite) are treated when reading: refused (the
/// default, [`read_demo`]) or bridged ([`read_demo_filled`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FillPolicy {
    /// Longest run of consecutive missing values of one column that is bridged. Runs at the
    /// start or the end of the record are never bridged (nothing to interpolate from).
    pub max_gap_rows: usize,
}

impl FillPolicy {
    /// Gaps of up to 10 rows: 10 ms at 1 kHz, 100 ms at 100 Hz, a short dropout of a marker;
    /// a longer gap is a part of the movement that was not seen.
    pub const DEFAULT: Self = Self { max_gap_rows: 10 };
}

/// A run of missing values of one column that was bridged.
#[derive(Debug, Clone, PartialEq)]
pub struct FilledGap {
    pub column: &'static str,
    pub first_line: u64,
    pub last_line: u64,
}

impl fmt::Display for FilledGap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.first_line == self.last_line {
            write!(f, "{} on line {}", self.column, self.first_line)
        } else {
            write!(
                f,
                "{} on lines {}-{}",
                self.column, self.first_line, self.last_line
            )
        }
    }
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
    let values = std::iter::once((TIME_COLUMN, t)).chain(
        FootCoordinate::ALL
            .iter()
            .map(|&c| (c.column(), feet.get(c))),
    );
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

/// Reads a demonstration from CSV and checks it against `requirements`. Errors name the line
/// (1-based, header = 1) and, for a value, the column; every row with a missing or non-finite
/// foot value is listed ([`DemoFormatError::MissingValues`]).
pub fn read_demo<R: Read>(
    reader: R,
    requirements: &DemoRequirements,
) -> Result<Demonstration, DemoFormatError> {
    read_demo_filled(reader, requirements, None).map(|(demo, _)| demo)
}

/// As [`read_demo`], bridging missing foot values under `fill`: each run of a column's missing
/// values (at most `max_gap_rows` long, not at either end of the record) is interpolated in time
/// by a natural cubic spline through the column's valid samples. Returns the runs bridged, so
/// that nothing is filled silently. A missing or non-finite time stamp is always refused.
pub fn read_demo_filled<R: Read>(
    reader: R,
    requirements: &DemoRequirements,
    fill: Option<FillPolicy>,
) -> Result<(Demonstration, Vec<FilledGap>), DemoFormatError> {
    let mut lines = Lines::new(reader);
    let Some(header) = lines.next_line()? else {
        return Err(DemoFormatError::Empty);
    };
    let header = header.strip_prefix('\u{feff}').unwrap_or(&header);
    if header.trim().is_empty() {
        return Err(DemoFormatError::Empty);
    }
    let names: Vec<&str> = header.split(',').map(field).collect();
    // Field position of each of the seven required columns.
    let mut positions = [0usize; 7];
    let mut missing = Vec::new();
    for (slot, &name) in positions.iter_mut().zip(&DEMO_HEADER) {
        let mut found = names.iter().enumerate().filter(|(_, h)| **h == name);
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
    let mut absent: Vec<MissingValue> = Vec::new();
    let mut blank_since = None;
    while let Some(text) = lines.next_line()? {
        let line = lines.number;
        if text.trim().is_empty() {
            blank_since.get_or_insert(line);
            continue;
        }
        if let Some(blank) = blank_since {
            // Only trailing blank lines are harmless; inner ones would shift the line numbers.
            return Err(DemoFormatError::BlankLine { line: blank });
        }
        let fields: Vec<&str> = text.split(',').map(field).collect();
        if fields.len() != names.len() {
            return Err(DemoFormatError::FieldCount {
                line,
                expected: names.len() as u64,
                found: fields.len() as u64,
            });
        }
        let mut values = [0.0; 7];
        for (k, ((value, &position), &name)) in values
            .iter_mut()
            .zip(&positions)
            .zip(&DEMO_HEADER)
            .enumerate()
        {
            let text = fields[position];
            let parsed: Option<f64> = if text.is_empty() {
                None
            } else {
                Some(text.parse().map_err(|_| DemoFormatError::Unparsable {
                    line,
                    column: name,
                    text: text.to_owned(),
                })?)
            };
            match parsed {
                Some(v) if v.is_finite() || k == 0 => *value = v,
                // The time column is checked with the sample below (never filled).
                None if k == 0 => {
                    return Err(DemoFormatError::Unparsable {
                        line,
                        column: name,
                        text: String::new(),
                    })
                }
                _ => {
                    *value = f64::NAN;
                    absent.push(MissingValue {
                        line,
                        column: name,
                        text: text.to_owned(),
                    });
                }
            }
        }
        let sample = Feet {
            left: [values[1], values[2], values[3]],
            right: [values[4], values[5], values[6]],
        };
        let index = time.len();
        debug_assert_eq!(line_of_sample(index), line);
        check_time(index, time.last().copied(), values[0])?;
        time.push(values[0]);
        feet.push(sample);
    }

    let filled = match (absent.is_empty(), fill) {
        (true, _) => Vec::new(),
        (false, None) => {
            let mut rows: Vec<u64> = absent.iter().map(|v| v.line).collect();
            rows.dedup();
            return Err(DemoFormatError::MissingValues {
                rows: rows.len(),
                values: absent,
            });
        }
        (false, Some(policy)) => bridge(&time, &mut feet, policy)?,
    };
    if time.len() < Demonstration::MIN_SAMPLES {
        return Err(DemoFormatError::TooFewSamples {
            found: time.len(),
            minimum: requirements.min_samples.max(Demonstration::MIN_SAMPLES),
        });
    }
    let demo = Demonstration { time, feet };
    demo.check(requirements)?;
    Ok((demo, filled))
}

/// Checks one sample's time: finite, above the previous one.
fn check_time(index: usize, previous: Option<f64>, t: f64) -> Result<(), DemonstrationError> {
    if !t.is_finite() {
        return Err(DemonstrationError::NonFinite {
            index,
            column: TIME_COLUMN,
            value: t,
        });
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

/// Bridges every run of missing (NaN) foot values under `policy`; see [`read_demo_filled`].
fn bridge(
    time: &[f64],
    feet: &mut [Feet],
    policy: FillPolicy,
) -> Result<Vec<FilledGap>, DemoFormatError> {
    let n = feet.len();
    let mut filled = Vec::new();
    for c in FootCoordinate::ALL {
        let values: Vec<f64> = feet.iter().map(|f| f.get(c)).collect();
        let mut runs = Vec::new();
        let mut i = 0;
        while i < n {
            if values[i].is_nan() {
                let start = i;
                while i < n && values[i].is_nan() {
                    i += 1;
                }
                runs.push((start, i));
            } else {
                i += 1;
            }
        }
        if runs.is_empty() {
            continue;
        }
        let refuse = |(a, b): (usize, usize), reason: String| DemoFormatError::Unfillable {
            column: c.column(),
            first_line: line_of_sample(a),
            last_line: line_of_sample(b - 1),
            reason,
        };
        for &(a, b) in &runs {
            if a == 0 || b == n {
                return Err(refuse(
                    (a, b),
                    "missing at the start or the end of the record, where there is nothing to \
                     interpolate from; cut those rows off"
                        .into(),
                ));
            }
            if b - a > policy.max_gap_rows {
                return Err(refuse(
                    (a, b),
                    format!(
                        "{} missing rows in a row, more than the {} that may be bridged",
                        b - a,
                        policy.max_gap_rows
                    ),
                ));
            }
        }
        let (known_t, known_v): (Vec<f64>, Vec<f64>) = time
            .iter()
            .zip(&values)
            .filter(|(_, v)| !v.is_nan())
            .map(|(&t, &v)| (t, v))
            .unzip();
        let spline = crate::dmp::spline::NaturalSpline::new(&known_t, &known_v);
        let mut hint = 0;
        for &(a, b) in &runs {
            for (k, f) in feet.iter_mut().enumerate().take(b).skip(a) {
                f.set(c, spline.eval(time[k], &mut hint));
            }
            filled.push(FilledGap {
                column: c.column(),
                first_line: line_of_sample(a),
                last_line: line_of_sample(b - 1),
            });
        }
    }
    filled.sort_by_key(|g| g.first_line);
    Ok(filled)
}

/// A field without surrounding whitespace and one pair of surrounding double quotes.
fn field(raw: &str) -> &str {
    let trimmed = raw.trim();
    trimmed
        .strip_prefix('"')
        .and_then(|f| f.strip_suffix('"'))
        .map_or(trimmed, str::trim)
}

/// Lines of a text stream with their 1-based numbers; `\n` or `\r\n` endings.
struct Lines<R> {
    reader: BufReader<R>,
    buffer: Vec<u8>,
    number: u64,
}

impl<R: Read> Lines<R> {
    fn new(reader: R) -> Self {
        Lines {
            reader: BufReader::new(reader),
            buffer: Vec::new(),
            number: 0,
        }
    }

    /// The next line without its ending, or `None` at the end of the stream.
    fn next_line(&mut self) -> Result<Option<String>, DemoFormatError> {
        self.buffer.clear();
        let line = self.number + 1;
        let read = self
            .reader
            .read_until(b'\n', &mut self.buffer)
            .map_err(|e| DemoFormatError::Malformed {
                line,
                message: format!("read error: {e}"),
            })?;
        if read == 0 {
            return Ok(None);
        }
        self.number = line;
        if self.buffer.last() == Some(&b'\n') {
            self.buffer.pop();
            if self.buffer.last() == Some(&b'\r') {
                self.buffer.pop();
            }
        }
        match std::str::from_utf8(&self.buffer) {
            Ok(text) => Ok(Some(text.to_owned())),
            Err(_) => Err(DemoFormatError::Malformed {
                line,
                message: "not UTF-8 text".into(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::pattern::{GaitParameters, ReferencePattern};

    const HEADER: &str = "t,left_x,left_y,left_z,right_x,right_y,right_z";

    /// A valid file body of `n` samples, one line each, after the header.
    fn rows(n: usize) -> Vec<String> {
        (0..n)
            .map(|i| {
                let t = i as f64 * 0.01;
                format!("{t},{},0.09,-0.56,{},-0.09,-0.56", 0.1 * t, -0.1 * t)
            })
            .collect()
    }

    fn file(header: &str, rows: &[String]) -> String {
        let mut text = String::from(header);
        text.push('\n');
        for row in rows {
            text.push_str(row);
            text.push('\n');
        }
        text
    }

    fn lenient() -> DemoRequirements {
        DemoRequirements {
            min_samples: 2,
            period: PeriodClaim::Unknown,
        }
    }

    fn read(text: &str, requirements: &DemoRequirements) -> Result<Demonstration, DemoFormatError> {
        read_demo(text.as_bytes(), requirements)
    }

    fn one_period(tolerance: f64) -> DemoRequirements {
        DemoRequirements {
            period: PeriodClaim::ExactlyOne { tolerance },
            ..DemoRequirements::default()
        }
    }

    #[test]
    fn a_generated_demonstration_round_trips_bit_for_bit() {
        let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
        let demo = pattern.sample(200.0, 1).unwrap();
        let mut bytes = Vec::new();
        write_demo(&mut bytes, &demo).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        assert!(text.starts_with("t,left_x,left_y,left_z,right_x,right_y,right_z\n"));
        assert_eq!(text.lines().count(), demo.len() + 1);
        let back = read(&text, &one_period(1e-9)).unwrap();
        assert_eq!(back, demo);
        // Tiny and huge values keep their bits too.
        let odd = Demonstration::new(
            vec![0.0, 1e-300, 1.0],
            vec![
                Feet {
                    left: [1e-17, -3.3e20, 0.1],
                    right: [f64::MIN_POSITIVE, 0.0, -0.0],
                };
                3
            ],
        )
        .unwrap();
        let mut bytes = Vec::new();
        write_demo(&mut bytes, &odd).unwrap();
        assert_eq!(read_demo(bytes.as_slice(), &lenient()).unwrap(), odd);
    }

    #[test]
    fn an_external_file_loads_by_header_in_any_order_with_extra_columns() {
        let text = "frame, right_z ,right_y,right_x,marker,left_z,left_y,left_x,t\n\
                    0,-0.56,-0.09,0.10,a,-0.56,0.09,-0.10,0.0\n\
                    1,-0.55,-0.08,0.05,b,-0.54,0.08,-0.05,0.01\r\n\
                    2,-0.56,-0.09,0.00,c,-0.56,0.09,0.00,0.02\n";
        let demo = read(text, &lenient()).unwrap();
        assert_eq!(demo.time(), &[0.0, 0.01, 0.02]);
        assert_eq!(demo.feet()[1].left, [-0.05, 0.08, -0.54]);
        assert_eq!(demo.feet()[1].right, [0.05, -0.08, -0.55]);
        let right_x: Vec<f64> = demo.coordinate(FootCoordinate::RightX).collect();
        assert_eq!(right_x, [0.10, 0.05, 0.00]);
    }

    #[test]
    fn missing_columns_are_named() {
        let text = file("t,left_x,left_y,right_y,right_z", &[]);
        let error = read(&text, &lenient()).unwrap_err();
        assert_eq!(
            error,
            DemoFormatError::MissingColumns {
                missing: vec!["left_z", "right_x"]
            }
        );
        assert!(error
            .to_string()
            .starts_with("line 1: missing column(s) left_z, right_x"));
        // Case matters: a mis-cased column is missing, not silently matched.
        let text = file(&HEADER.replace("left_x", "Left_X"), &rows(3));
        assert!(matches!(
            read(&text, &lenient()),
            Err(DemoFormatError::MissingColumns { missing }) if missing == ["left_x"]
        ));
        assert_eq!(read("", &lenient()), Err(DemoFormatError::Empty));
        let duplicated = file(&format!("{HEADER},left_y"), &[]);
        assert_eq!(
            read(&duplicated, &lenient()),
            Err(DemoFormatError::DuplicateColumn { column: "left_y" })
        );
    }

    #[test]
    fn an_unparsable_number_names_line_and_column() {
        let mut body = rows(5);
        body[2] = "0.02,0.002,abc,-0.56,-0.002,-0.09,-0.56".into();
        let error = read(&file(HEADER, &body), &lenient()).unwrap_err();
        assert_eq!(
            error,
            DemoFormatError::Unparsable {
                line: 4,
                column: "left_y",
                text: "abc".into()
            }
        );
        assert_eq!(
            error.to_string(),
            "line 4, column left_y: cannot read \"abc\" as a number"
        );
        body[2] = "0.02,0.002,0.09,,-0.002,-0.09,-0.56".into();
        match read(&file(HEADER, &body), &lenient()) {
            Err(DemoFormatError::MissingValues { rows: 1, values }) => {
                assert_eq!(
                    values,
                    vec![MissingValue {
                        line: 4,
                        column: "left_z",
                        text: String::new()
                    }]
                );
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn nan_and_infinity_name_line_and_column() {
        for (text, column) in [
            ("NaN", "right_z"),
            ("inf", "right_z"),
            ("-infinity", "right_z"),
        ] {
            let mut body = rows(4);
            body[1] = format!("0.01,0.001,0.09,-0.56,-0.001,-0.09,{text}");
            match read(&file(HEADER, &body), &lenient()) {
                Err(DemoFormatError::MissingValues { rows: 1, values }) => {
                    assert_eq!((values[0].line, values[0].column), (3, column));
                    assert_eq!(values[0].text, text);
                }
                other => panic!("{text}: {other:?}"),
            }
        }
        let mut body = rows(4);
        body[3] = "nan,0,0.09,-0.56,0,-0.09,-0.56".into();
        assert!(matches!(
            read(&file(HEADER, &body), &lenient()),
            Err(DemoFormatError::NonFinite {
                line: 5,
                column: "t",
                ..
            })
        ));
    }

    #[test]
    fn time_must_increase_strictly() {
        let mut body = rows(6);
        body.swap(2, 3);
        let error = read(&file(HEADER, &body), &lenient()).unwrap_err();
        assert_eq!(
            error,
            DemoFormatError::NonIncreasingTime {
                line: 5,
                previous: 0.03,
                current: 0.02
            }
        );
        assert!(error
            .to_string()
            .starts_with("line 5: time 0.02 s does not increase (line 4"));
        let mut body = rows(6);
        body[4] = body[3].clone();
        assert!(matches!(
            read(&file(HEADER, &body), &lenient()),
            Err(DemoFormatError::NonIncreasingTime { line: 6, .. })
        ));
    }

    #[test]
    fn short_recordings_are_refused() {
        let text = file(HEADER, &rows(10));
        assert_eq!(
            read(&text, &DemoRequirements::default()),
            Err(DemoFormatError::TooFewSamples {
                found: 10,
                minimum: DEFAULT_MIN_SAMPLES
            })
        );
        assert!(matches!(
            read(&file(HEADER, &rows(1)), &lenient()),
            Err(DemoFormatError::TooFewSamples {
                found: 1,
                minimum: 2
            })
        ));
        assert!(matches!(
            read(&file(HEADER, &[]), &lenient()),
            Err(DemoFormatError::TooFewSamples { found: 0, .. })
        ));
        // 30 samples at 10 ms last 0.29 s: not a 1.4 s gait cycle.
        let requirements = DemoRequirements {
            period: PeriodClaim::AtLeast { period: 1.4 },
            ..DemoRequirements::default()
        };
        match read(&file(HEADER, &rows(30)), &requirements) {
            Err(DemoFormatError::ShorterThanPeriod { duration, period }) => {
                assert!((duration - 0.29).abs() < 1e-12 && period == 1.4);
            }
            other => panic!("{other:?}"),
        }
        assert!(read(&file(HEADER, &rows(30)), &DemoRequirements::default()).is_ok());
    }

    #[test]
    fn a_declared_single_period_must_close() {
        let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
        let demo = pattern.sample(100.0, 1).unwrap();
        assert!(demo.check(&one_period(1e-9)).is_ok());
        // Drop the closing sample: the curve stops one interval short, and X moves most.
        let open = Demonstration::new(
            demo.time()[..demo.len() - 1].to_vec(),
            demo.feet()[..demo.len() - 1].to_vec(),
        )
        .unwrap();
        let mut bytes = Vec::new();
        write_demo(&mut bytes, &open).unwrap();
        let error = read_demo(bytes.as_slice(), &one_period(1e-3)).unwrap_err();
        match &error {
            DemoFormatError::NotPeriodic {
                column,
                first,
                last,
                gap,
                tolerance,
                last_line,
            } => {
                assert!(column.ends_with("_x"), "{column}");
                assert!((gap - (first - last).abs()).abs() < 1e-15 && *gap > 1e-3);
                assert_eq!(
                    (*tolerance, *last_line),
                    (1e-3, line_of_sample(open.len() - 1))
                );
            }
            other => panic!("{other:?}"),
        }
        assert!(error.to_string().contains("a gap of"));
        assert!(read_demo(bytes.as_slice(), &one_period(0.1)).is_ok());
        assert!(matches!(
            open.check(&one_period(f64::NAN)),
            Err(DemonstrationError::InvalidRequirement { .. })
        ));
    }

    #[test]
    fn malformed_rows_name_their_line() {
        let mut body = rows(5);
        body[3] = "0.03,0,0.09,-0.56,0,-0.09".into();
        assert_eq!(
            read(&file(HEADER, &body), &lenient()),
            Err(DemoFormatError::FieldCount {
                line: 5,
                expected: 7,
                found: 6
            })
        );
        let mut text = file(HEADER, &rows(3));
        text.insert(HEADER.len() + 1, '\n');
        assert_eq!(
            read(&text, &lenient()),
            Err(DemoFormatError::BlankLine { line: 2 })
        );
        let mut text = file(HEADER, &rows(4));
        let third = text.match_indices('\n').nth(2).unwrap().0;
        text.insert_str(third + 1, "  \n");
        assert_eq!(
            read(&text, &lenient()),
            Err(DemoFormatError::BlankLine { line: 4 })
        );
        // A trailing blank line shifts no sample and is accepted.
        let text = file(HEADER, &rows(3)) + "\n";
        assert_eq!(read(&text, &lenient()).unwrap().len(), 3);
        // Windows line endings, a byte-order mark and a quoted header count lines the same way.
        let quoted = HEADER
            .split(',')
            .map(|h| format!("\"{h}\""))
            .collect::<Vec<_>>()
            .join(",");
        let mut body = rows(5);
        body[3] = "0.03,x,0.09,-0.56,0,-0.09,-0.56".into();
        let text = format!("\u{feff}{}", file(&quoted, &body).replace('\n', "\r\n"));
        assert!(matches!(
            read(&text, &lenient()),
            Err(DemoFormatError::Unparsable {
                line: 5,
                column: "left_x",
                ..
            })
        ));
        let mut bytes = file(HEADER, &rows(3)).into_bytes();
        let second_row = HEADER.len() + 1 + rows(3)[0].len() + 1;
        bytes[second_row] = 0xff;
        assert!(matches!(
            read_demo(bytes.as_slice(), &lenient()),
            Err(DemoFormatError::Malformed { line: 3, .. })
        ));
    }

    #[test]
    fn sample_errors_map_to_lines() {
        assert_eq!(line_of_sample(0), 2);
        let error = Demonstration::new(vec![0.0, 0.1, 0.1], vec![Feet::default(); 3]).unwrap_err();
        assert_eq!(
            error,
            DemonstrationError::NonIncreasingTime {
                index: 2,
                previous: 0.1,
                current: 0.1
            }
        );
        assert!(matches!(
            DemoFormatError::from(error),
            DemoFormatError::NonIncreasingTime { line: 4, .. }
        ));
        let mut feet = vec![Feet::default(); 3];
        feet[1].right[1] = f64::NAN;
        assert!(matches!(
            Demonstration::new(vec![0.0, 0.1, 0.2], feet),
            Err(DemonstrationError::NonFinite {
                index: 1,
                column: "right_y",
                ..
            })
        ));
        assert_eq!(
            Demonstration::new(vec![0.0], vec![Feet::default(); 2]),
            Err(DemonstrationError::LengthMismatch { time: 1, feet: 2 })
        );
    }

    #[test]
    fn coordinates_name_their_columns() {
        let names: Vec<&str> = FootCoordinate::ALL.iter().map(|c| c.column()).collect();
        assert_eq!(names, DEMO_HEADER[1..]);
        for (i, c) in FootCoordinate::ALL.iter().enumerate() {
            assert_eq!(c.index(), i);
        }
        let feet = Feet {
            left: [1.0, 2.0, 3.0],
            right: [4.0, 5.0, 6.0],
        };
        let values: Vec<f64> = FootCoordinate::ALL.iter().map(|&c| feet.get(c)).collect();
        assert_eq!(values, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn every_row_with_a_missing_value_is_listed() {
        let mut body = rows(30);
        body[4] = "0.04,NaN,0.09,-0.56,-0.004,-0.09,-0.56".into();
        body[5] = "0.05,,0.09,-0.56,-0.005,,-0.56".into();
        body[20] = "0.2,0.02,0.09,inf,-0.02,-0.09,-0.56".into();
        let error = read(&file(HEADER, &body), &lenient()).unwrap_err();
        let DemoFormatError::MissingValues { rows, values } = &error else {
            panic!("{error:?}")
        };
        assert_eq!(*rows, 3);
        let at: Vec<(u64, &str)> = values.iter().map(|v| (v.line, v.column)).collect();
        assert_eq!(
            at,
            [(6, "left_x"), (7, "left_x"), (7, "right_y"), (22, "left_z")]
        );
        assert_eq!(
            error.to_string(),
            "3 rows with missing or non-finite values: line 6 left_x = NaN; line 7 left_x \
             empty; line 7 right_y empty; line 22 left_z = inf"
        );
    }

    #[test]
    fn fill_bridges_short_gaps_and_says_which() {
        // A smooth curve with a 3-row gap and a 1-row gap: the spline puts the values back to
        // within its interpolation error.
        let curve = |t: f64| 0.1 * (3.0 * t).sin();
        let mut body: Vec<String> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.01;
                format!("{t},{},0.09,-0.56,{},-0.09,-0.56", curve(t), -curve(t))
            })
            .collect();
        for i in [50, 51, 52] {
            let t = i as f64 * 0.01;
            body[i] = format!("{t},,0.09,-0.56,{},-0.09,-0.56", -curve(t));
        }
        body[120] = format!("1.2,{},0.09,-0.56,nan,-0.09,-0.56", curve(1.2));
        let text = file(HEADER, &body);
        assert!(matches!(
            read(&text, &lenient()),
            Err(DemoFormatError::MissingValues { rows: 4, .. })
        ));
        let (demo, filled) =
            read_demo_filled(text.as_bytes(), &lenient(), Some(FillPolicy::DEFAULT)).unwrap();
        assert_eq!(
            filled,
            vec![
                FilledGap {
                    column: "left_x",
                    first_line: 52,
                    last_line: 54
                },
                FilledGap {
                    column: "right_x",
                    first_line: 122,
                    last_line: 122
                }
            ]
        );
        assert_eq!(filled[0].to_string(), "left_x on lines 52-54");
        for i in [50, 51, 52] {
            let t = demo.time()[i];
            assert!((demo.feet()[i].left[0] - curve(t)).abs() < 1e-6);
        }
        assert!((demo.feet()[120].right[0] + curve(1.2)).abs() < 1e-6);
        // A gap too long, or at an end, is refused with its lines.
        let long = FillPolicy { max_gap_rows: 2 };
        assert!(matches!(
            read_demo_filled(text.as_bytes(), &lenient(), Some(long)),
            Err(DemoFormatError::Unfillable {
                column: "left_x",
                first_line: 52,
                last_line: 54,
                ..
            })
        ));
        body[0] = "0,,0.09,-0.56,0,-0.09,-0.56".into();
        assert!(matches!(
            read_demo_filled(
                file(HEADER, &body).as_bytes(),
                &lenient(),
                Some(FillPolicy::DEFAULT)
            ),
            Err(DemoFormatError::Unfillable { first_line: 2, .. })
        ));
        // The time column is never filled.
        body[0] = ",0,0.09,-0.56,0,-0.09,-0.56".into();
        assert!(matches!(
            read_demo_filled(
                file(HEADER, &body).as_bytes(),
                &lenient(),
                Some(FillPolicy::DEFAULT)
            ),
            Err(DemoFormatError::Unparsable {
                line: 2,
                column: "t",
                ..
            })
        ));
    }
}
