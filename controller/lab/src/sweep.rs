//! The trial runner: a list of [`TrialSpec`]s run by a pool of `--jobs N` worker processes
//! (each `dmpwalk trial`), one progress bar, and one results file that every record is appended
//! to as its trial ends.
//!
//! # The results file
//! CSV, one row per trial, with the columns of [`RecordCore`] (trial key, spec hash, name,
//! status, error, the figures, digest, wall time, directory, log) followed by the sweep's
//! params, tags and measures ([`Columns`]). A row is written and flushed when its trial ends,
//! so an interrupted sweep (SIGINT, a crash, a lost node) keeps every finished trial; with
//! `resume` the trials whose spec hash is already in the file are skipped and the rest run, so
//! no finished trial runs twice. Tables and figures are computed from this file alone
//! ([`read_results`]).
//!
//! # Failures
//! A trial that fails (a refused sim config, a crash, no record) becomes an error row naming
//! its log, and the sweep goes on. SIGINT or SIGTERM stop the sweep: the running trials are
//! interrupted (they write no record), every finished row stays, and [`SweepError::Interrupted`]
//! says how many are left for `--resume`.

use std::collections::{BTreeSet, HashMap, VecDeque};
use std::io::Write;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Mutex};
use std::time::Duration;

use crate::trial::{RecordCore, Status, TrialRecord, TrialSpec, LOG_FILE, RECORD_FILE, SPEC_FILE};

/// How often a worker looks at its trial and at the stop flag.
const POLL: Duration = Duration::from_millis(20);

/// The journal of trial starts next to the results file (one line per start: key and name),
/// so a test, or a person, can see that no trial ran twice.
pub const JOURNAL_SUFFIX: &str = "journal";

/// Why a sweep failed.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// The sweep's specs are inconsistent.
    #[error("sweep: {0}")]
    Specs(String),
    /// The results file cannot be used.
    #[error("{path}: {message}")]
    Results {
        /// The results file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Writing failed.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The Ray cluster could not be reached (nothing was started or written).
    #[error("cannot reach the Ray cluster at {address}: {message}")]
    RayUnreachable {
        /// The `--ray` address.
        address: String,
        /// Why.
        message: String,
    },
    /// The Ray driver failed during the sweep (the trials it did not report are left for
    /// `--resume`).
    #[error("the Ray executor (cluster at {address}) failed: {message}")]
    RayDriver {
        /// The `--ray` address.
        address: String,
        /// What happened.
        message: String,
    },
    /// Stopped by SIGINT/SIGTERM.
    #[error(
        "interrupted: {finished} of {total} trials are in {results}; run again with --resume \
         to finish the other {left}"
    )]
    Interrupted {
        /// Rows in the results file.
        finished: usize,
        /// Trials of the sweep.
        total: usize,
        /// Not yet run.
        left: usize,
        /// The results file.
        results: PathBuf,
    },
}

impl SweepError {
    /// Whether the sweep was refused before any trial ran (its input or its cluster): a usage
    /// error, not a failed run.
    pub fn is_refusal(&self) -> bool {
        matches!(
            self,
            SweepError::Specs(_) | SweepError::Results { .. } | SweepError::RayUnreachable { .. }
        )
    }
}

/// Parses `--jobs`: a positive number of worker processes.
pub fn parse_jobs(text: &str) -> Result<NonZeroUsize, String> {
    let n: i64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a whole number (allowed: 1 or more)"))?;
    usize::try_from(n)
        .ok()
        .and_then(NonZeroUsize::new)
        .ok_or_else(|| format!("{n} worker processes (allowed: 1 or more)"))
}

/// The default `--jobs`: the number of cores. With more than one trial per two cores, the
/// trials' lockstep loops block on each other's wake-ups ([`lockstep_wait_for`]), so a
/// trial's two processes take turns on one core (each worker's trials pinned to its own) and
/// a worker per core fills the machine.
pub fn default_jobs() -> NonZeroUsize {
    std::thread::available_parallelism().unwrap_or(NonZeroUsize::MIN)
}

/// The columns after the fixed ones: every param, tag and measure name of the sweep's specs,
/// each group sorted.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Columns {
    /// Param names.
    pub params: Vec<String>,
    /// Tag names.
    pub tags: Vec<String>,
    /// Measure names.
    pub measures: Vec<String>,
}

impl Columns {
    /// The union over `specs`.
    pub fn of(specs: &[TrialSpec]) -> Self {
        let mut p = BTreeSet::new();
        let mut t = BTreeSet::new();
        let mut m = BTreeSet::new();
        for s in specs {
            p.extend(s.params.keys().cloned());
            t.extend(s.tags.keys().cloned());
            m.extend(s.analysis.measures().iter().map(|x| x.to_string()));
        }
        Columns {
            params: p.into_iter().collect(),
            tags: t.into_iter().collect(),
            measures: m.into_iter().collect(),
        }
    }

    /// The whole header: the fixed columns, then params, tags, measures.
    pub fn header(&self) -> Vec<String> {
        let mut h = core_header();
        h.extend(self.params.iter().cloned());
        h.extend(self.tags.iter().cloned());
        h.extend(self.measures.iter().cloned());
        h
    }

    fn check(&self) -> Result<(), String> {
        let mut seen: BTreeSet<String> = BTreeSet::new();
        for c in self.header() {
            if !seen.insert(c.clone()) {
                return Err(format!(
                    "column {c:?} appears twice (a param, tag or measure has the name of \
                     another column)"
                ));
            }
        }
        Ok(())
    }
}

/// The fixed columns, named by [`RecordCore`]'s fields (its serde names: one definition).
pub fn core_header() -> Vec<String> {
    let spec = crate::trial::TrialSpec {
        version: crate::trial::SPEC_VERSION,
        name: "x".into(),
        controller: crate::trial::ControllerSpec {
            file: PathBuf::new(),
            toml: String::new(),
            overrides: Default::default(),
        },
        sim: crate::trial::SimSpec {
            toml: String::new(),
        },
        duration: 1.0,
        seed: 0,
        telemetry: crate::trial::TelemetryWanted::None,
        analysis: crate::trial::Analysis::Walk { cross_x: None },
        params: Default::default(),
        tags: Default::default(),
    };
    let core = TrialRecord::new(&spec, Path::new("")).core;
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(&core).expect("the record core serialises");
    let bytes = w.into_inner().expect("an in-memory writer");
    let mut r = csv::Reader::from_reader(bytes.as_slice());
    r.headers()
        .expect("the header just written")
        .iter()
        .map(str::to_string)
        .collect()
}

/// One row of the results file.
fn row(record: &TrialRecord, columns: &Columns) -> Vec<String> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.serialize(&record.core)
        .expect("the record core serialises");
    let bytes = w.into_inner().expect("an in-memory writer");
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(bytes.as_slice());
    let mut out: Vec<String> = r
        .records()
        .next()
        .and_then(Result::ok)
        .map(|rec| rec.iter().map(str::to_string).collect())
        .unwrap_or_default();
    for p in &columns.params {
        out.push(record.params.get(p).map(f64::to_string).unwrap_or_default());
    }
    for t in &columns.tags {
        out.push(record.tags.get(t).cloned().unwrap_or_default());
    }
    for m in &columns.measures {
        out.push(
            record
                .measures
                .get(m)
                .copied()
                .flatten()
                .map(|v| v.to_string())
                .unwrap_or_default(),
        );
    }
    out
}

/// Reads a results file: its columns and every record, in file order.
pub fn read_results(path: &Path) -> Result<(Vec<String>, Vec<TrialRecord>), SweepError> {
    let err = |message: String| SweepError::Results {
        path: path.to_path_buf(),
        message,
    };
    let mut r = csv::Reader::from_path(path).map_err(|e| err(e.to_string()))?;
    let header: Vec<String> = r
        .headers()
        .map_err(|e| err(e.to_string()))?
        .iter()
        .map(str::to_string)
        .collect();
    let core = core_header();
    if header.len() < core.len() || header[..core.len()] != core[..] {
        return Err(err(format!(
            "not a results file: the header does not start with {}",
            core.join(",")
        )));
    }
    let core_rec = csv::StringRecord::from(core.clone());
    let mut records = Vec::new();
    for (i, rec) in r.records().enumerate() {
        let line = i + 2;
        let rec = rec.map_err(|e| err(format!("line {line}: {e}")))?;
        if rec.len() != header.len() {
            return Err(err(format!(
                "line {line}: {} fields, the header has {}",
                rec.len(),
                header.len()
            )));
        }
        let head = csv::StringRecord::from_iter(rec.iter().take(core.len()));
        let c: RecordCore = head
            .deserialize(Some(&core_rec))
            .map_err(|e| err(format!("line {line}: {e}")))?;
        records.push((c, rec));
    }
    // The extra columns are params, tags or measures; which is which the sweep knows, a
    // reader of the file alone does not: numbers that parse go to both params and measures,
    // text to tags (see [`Columns`] for the writer's split).
    let out = records
        .into_iter()
        .map(|(core_fields, rec)| {
            let mut t = TrialRecord {
                core: core_fields,
                params: Default::default(),
                tags: Default::default(),
                measures: Default::default(),
            };
            for (name, value) in header.iter().zip(rec.iter()).skip(core.len()) {
                if value.is_empty() {
                    t.measures.insert(name.clone(), None);
                } else if let Ok(v) = value.parse::<f64>() {
                    t.params.insert(name.clone(), v);
                    t.measures.insert(name.clone(), Some(v));
                } else {
                    t.tags.insert(name.clone(), value.to_string());
                }
            }
            t
        })
        .collect();
    Ok((header, out))
}

/// Reads a list of specs: a JSON array, or JSON lines (one spec per line; blank lines and
/// lines starting with `#` skipped). Each is checked; an error names the file and the entry.
pub fn load_specs(file: &Path) -> Result<Vec<TrialSpec>, SweepError> {
    let err = |message: String| SweepError::Results {
        path: file.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(file).map_err(|e| err(format!("cannot read: {e}")))?;
    let specs: Vec<TrialSpec> = if text.trim_start().starts_with('[') {
        serde_json::from_str(&text).map_err(|e| err(e.to_string()))?
    } else {
        let mut v = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            v.push(serde_json::from_str(l).map_err(|e| err(format!("line {}: {e}", i + 1)))?);
        }
        v
    };
    if specs.is_empty() {
        return Err(err("holds no trial specs".into()));
    }
    for (i, s) in specs.iter().enumerate() {
        s.check()
            .map_err(|e| err(format!("entry {}: {e}", i + 1)))?;
    }
    Ok(specs)
}

/// A sweep's settings.
#[derive(Debug, Clone)]
pub struct SweepOptions {
    /// The results file (CSV).
    pub results: PathBuf,
    /// Each trial runs in `trials_dir/<name>/`.
    pub trials_dir: PathBuf,
    /// Worker processes of the local pool.
    pub jobs: NonZeroUsize,
    /// Run the trials as tasks on the Ray cluster at this address (`HOST:PORT` of its head, or
    /// `auto`) instead of the local pool ([`crate::ray`]).
    pub ray: Option<String>,
    /// Skip the trials already in the results file (same spec hash); without it the file is
    /// started afresh.
    pub resume: bool,
    /// Service-name prefix; trial i uses `<prefix>-<i>`.
    pub prefix: String,
    /// The `dmpwalk` binary that runs `trial`.
    pub exe: PathBuf,
    /// The progress bar's label.
    pub label: String,
}

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// One record per spec, in spec order (from this run or an earlier one).
    pub records: Vec<TrialRecord>,
    /// Trials run now.
    pub ran: usize,
    /// Trials skipped (already recorded).
    pub skipped: usize,
}

impl SweepReport {
    /// The error records.
    pub fn errors(&self) -> impl Iterator<Item = &TrialRecord> {
        self.records
            .iter()
            .filter(|r| r.core.status == Status::Error)
    }

    /// One line per error record for the operator: the trial's name, its error and its log.
    pub fn error_lines(&self) -> Vec<String> {
        self.errors()
            .map(|r| {
                format!(
                    "{}: {} (log {})",
                    r.core.name,
                    r.core.error,
                    r.core.log.display()
                )
            })
            .collect()
    }
}

/// Runs every spec not yet recorded, `jobs` at a time, appending each record to the results
/// file as it ends.
pub fn run_sweep(specs: &[TrialSpec], opts: &SweepOptions) -> Result<SweepReport, SweepError> {
    let mut names = BTreeSet::new();
    for s in specs {
        s.check().map_err(|e| SweepError::Specs(e.to_string()))?;
        if !names.insert(s.name.as_str()) {
            return Err(SweepError::Specs(format!(
                "two trials are named {:?}",
                s.name
            )));
        }
    }
    let columns = Columns::of(specs);
    columns.check().map_err(SweepError::Specs)?;
    let header = columns.header();
    let hashes: Vec<String> = specs.iter().map(TrialSpec::hash).collect();
    let index_of: HashMap<&str, usize> = hashes
        .iter()
        .enumerate()
        .map(|(i, h)| (h.as_str(), i))
        .collect();
    let mut done: Vec<Option<TrialRecord>> = vec![None; specs.len()];
    let results = &opts.results;
    let resuming = opts.resume && results.exists();
    if resuming {
        let (have, records) = read_results(results)?;
        if have != header {
            return Err(SweepError::Results {
                path: results.clone(),
                message: format!(
                    "its columns differ from this sweep's ({} against {}): not the same \
                     experiment; use another output directory",
                    have.join(","),
                    header.join(",")
                ),
            });
        }
        for r in records {
            match index_of.get(r.core.spec_hash.as_str()) {
                Some(&i) => done[i] = Some(complete(r, &specs[i])),
                None => {
                    return Err(SweepError::Results {
                        path: results.clone(),
                        message: format!(
                            "holds trial {:?} (spec hash {}) that is not in this sweep: the \
                             config changed; use another output directory",
                            r.core.name, r.core.spec_hash
                        ),
                    })
                }
            }
        }
    }
    let todo: VecDeque<usize> = (0..specs.len()).filter(|&i| done[i].is_none()).collect();
    // The cluster answers before the results file (or its directory) is touched: a refused
    // address leaves everything as it was.
    let driver = match (&opts.ray, todo.front()) {
        (Some(address), Some(&first)) => Some(crate::ray::Driver::connect(
            address,
            &crate::ray::driver_python(&specs[first])?,
        )?),
        _ => None,
    };
    if let Some(dir) = results.parent() {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(resuming)
        .write(true)
        .truncate(!resuming)
        .open(results)
        .map_err(io(results))?;
    // Every row is flushed to the file as it is written: an interrupted sweep keeps it.
    let mut writer = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(file);
    let mut append = |fields: &[String]| -> Result<(), SweepError> {
        writer.write_record(fields).map_err(|e| SweepError::Io {
            path: results.clone(),
            source: e.into(),
        })?;
        writer.flush().map_err(io(results))
    };
    if !resuming {
        append(&header)?;
    }
    let skipped = done.iter().filter(|d| d.is_some()).count();
    let journal_path = journal(results);
    let journal = Mutex::new(
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&journal_path)
            .map_err(io(&journal_path))?,
    );
    let bar = indicatif::ProgressBar::new(specs.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_prefix(opts.label.clone());
    bar.set_position(skipped as u64);
    let stop = dmpwalk_runtime::signals::termination_flag();
    let (tx, rx) = mpsc::channel::<(usize, TrialRecord)>();
    let mut ran = 0;
    let mut failure: Option<SweepError> = None;
    let mut executor_failure: Option<SweepError> = None;
    let local_workers = if driver.is_some() {
        0
    } else {
        opts.jobs.get().min(specs.len().max(1))
    };
    let wait = lockstep_wait_for(local_workers);
    let cores = worker_cores(wait, local_workers);
    let ray_todo: Vec<usize> = todo.iter().copied().collect();
    let queue = Mutex::new(todo);
    std::thread::scope(|scope| {
        let ray = driver.map(|d| {
            if let Ok(mut j) = journal.lock() {
                // The cluster starts them as it has CPUs; the journal says when they were
                // handed over.
                for &i in &ray_todo {
                    let _ = writeln!(j, "start {} {}", specs[i].key(), specs[i].name);
                }
            }
            let tx = tx.clone();
            let stop = &stop;
            let ray_todo = &ray_todo;
            scope.spawn(move || {
                d.run(
                    specs,
                    ray_todo,
                    &opts.trials_dir,
                    &opts.prefix,
                    &opts.exe,
                    &tx,
                    stop,
                )
            })
        });
        for w in 0..local_workers {
            let tx = tx.clone();
            let (queue, stop, journal) = (&queue, &stop, &journal);
            let core = cores.as_ref().map(|c| c[w % c.len()]);
            scope.spawn(move || loop {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let Some(i) = queue.lock().ok().and_then(|mut q| q.pop_front()) else {
                    return;
                };
                let spec = &specs[i];
                if let Ok(mut j) = journal.lock() {
                    let _ = writeln!(j, "start {} {}", spec.key(), spec.name);
                }
                let prefix = format!("{}-{i}", opts.prefix);
                let run = Worker { wait, core };
                if let Some(r) = run_one(spec, &opts.trials_dir, &prefix, &opts.exe, run, stop) {
                    if tx.send((i, r)).is_err() {
                        return;
                    }
                }
            });
        }
        drop(tx);
        for (i, r) in rx {
            bar.set_message(format!("{} {}", r.core.name, outcome_word(&r)));
            if failure.is_none() {
                if let Err(e) = append(&row(&r, &columns)) {
                    // Nothing more can be recorded: stop the other trials.
                    stop.store(true, Ordering::Relaxed);
                    failure = Some(e);
                }
            }
            done[i] = Some(r);
            ran += 1;
            bar.inc(1);
        }
        if let Some(handle) = ray {
            executor_failure = match handle.join() {
                Ok(result) => result.err(),
                Err(_) => Some(SweepError::Specs(
                    "the Ray executor's thread panicked".into(),
                )),
            };
        }
    });
    if let Some(e) = failure.or(executor_failure) {
        bar.abandon();
        return Err(e);
    }
    let finished = done.iter().filter(|d| d.is_some()).count();
    if finished < specs.len() {
        bar.abandon();
        return Err(SweepError::Interrupted {
            finished,
            total: specs.len(),
            left: specs.len() - finished,
            results: results.clone(),
        });
    }
    bar.finish();
    // The tables are computed from the file: read back what was written.
    let (_, rows) = read_results(results)?;
    let mut by_hash: HashMap<String, TrialRecord> = rows
        .into_iter()
        .map(|r| (r.core.spec_hash.clone(), r))
        .collect();
    let mut records = Vec::with_capacity(specs.len());
    for (spec, hash) in specs.iter().zip(&hashes) {
        let r = by_hash.remove(hash).ok_or_else(|| SweepError::Results {
            path: results.clone(),
            message: format!("trial {:?} ran but its row is missing", spec.name),
        })?;
        records.push(complete(r, spec));
    }
    Ok(SweepReport {
        records,
        ran,
        skipped,
    })
}

/// The journal file of a results file.
pub fn journal(results: &Path) -> PathBuf {
    results.with_extension(JOURNAL_SUFFIX)
}

fn outcome_word(r: &TrialRecord) -> &'static str {
    match (r.core.status, r.core.fell, r.core.crossed) {
        (Status::Error, ..) => "error",
        (_, Some(true), _) => "fell",
        (_, _, Some(true)) => "crossed",
        _ => "done",
    }
}

/// A record read back from the results file gets the spec's params, tags and measure names
/// (the file alone cannot tell a numeric tag from a param).
pub(crate) fn complete(mut r: TrialRecord, spec: &TrialSpec) -> TrialRecord {
    let measures = spec.analysis.measures();
    r.measures.retain(|k, _| measures.contains(&k.as_str()));
    r.params = spec.params.clone();
    r.tags = spec.tags.clone();
    r
}

/// How the trials of a pool of `jobs` workers wait in lockstep: spinning while each trial has
/// two cores (a controller and a sim host, each on its own, the fastest), blocking on wake-ups
/// once they share them (spinning processes would take the cores their peers need). Measured
/// on 2 cores (BENCHMARKS.md §7).
pub fn lockstep_wait_for(jobs: usize) -> dmpwalk_runtime::control_loop::LockstepWait {
    use dmpwalk_runtime::control_loop::LockstepWait;
    let cores = std::thread::available_parallelism().map_or(1, NonZeroUsize::get);
    if 2 * jobs > cores {
        LockstepWait::Block
    } else {
        LockstepWait::Poll
    }
}

/// How a local worker runs its trials.
#[derive(Debug, Clone, Copy)]
struct Worker {
    /// How the trial's lockstep loop waits.
    wait: dmpwalk_runtime::control_loop::LockstepWait,
    /// The core its trials are pinned to (both processes), if any.
    core: Option<usize>,
}

/// The cores the local workers' trials are pinned to, worker `w` on `cores[w % len]`: when the
/// trials block on wake-ups, a trial's two processes take turns, and on one core a wake-up
/// hands that core straight to the woken process instead of waking another core (measured on
/// 2 cores: BENCHMARKS.md §7). None when they poll (each process wants its own core) or the
/// process's CPU set cannot be read.
fn worker_cores(
    wait: dmpwalk_runtime::control_loop::LockstepWait,
    workers: usize,
) -> Option<Vec<usize>> {
    if wait != dmpwalk_runtime::control_loop::LockstepWait::Block || workers == 0 {
        return None;
    }
    // SAFETY: sched_getaffinity writes the calling process's CPU set into `set`, which is
    // a plain bit set of the size passed.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    let ok =
        unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if ok != 0 {
        return None;
    }
    let cpus: Vec<usize> = (0..libc::CPU_SETSIZE as usize)
        // SAFETY: CPU_ISSET reads a bit of the set within CPU_SETSIZE.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect();
    (!cpus.is_empty()).then_some(cpus)
}

/// Runs one trial as a `dmpwalk trial` process; None when it was interrupted.
fn run_one(
    spec: &TrialSpec,
    trials_dir: &Path,
    prefix: &str,
    exe: &Path,
    worker: Worker,
    stop: &AtomicBool,
) -> Option<TrialRecord> {
    let wait = worker.wait;
    let dir = trials_dir.join(&spec.name);
    let log = dir.join(LOG_FILE);
    let fail = |message: String| {
        let mut r = TrialRecord::error(spec, &dir, message);
        r.core.log = log.clone();
        Some(r)
    };
    if let Err(e) = std::fs::create_dir_all(&dir) {
        return fail(format!("cannot create {}: {e}", dir.display()));
    }
    let spec_path = dir.join(SPEC_FILE);
    let record_path = dir.join(RECORD_FILE);
    let _ = std::fs::remove_file(&record_path);
    let text = serde_json::to_string_pretty(spec).expect("a spec serialises");
    if let Err(e) = std::fs::write(&spec_path, text + "\n") {
        return fail(format!("cannot write {}: {e}", spec_path.display()));
    }
    let log_file = match std::fs::File::create(&log) {
        Ok(f) => f,
        Err(e) => return fail(format!("cannot create {}: {e}", log.display())),
    };
    let err_file = match log_file.try_clone() {
        Ok(f) => f,
        Err(e) => return fail(format!("cannot share {}: {e}", log.display())),
    };
    let mut cmd = Command::new(exe);
    cmd.arg("trial")
        .arg("--spec")
        .arg(&spec_path)
        .arg("--out")
        .arg(&dir)
        .arg("--service-prefix")
        .arg(prefix)
        .arg("--lockstep-wait")
        .arg(wait.as_str())
        .stdin(Stdio::null())
        .stdout(log_file)
        .stderr(err_file);
    own_group_dying_with_parent(&mut cmd);
    if let Some(core) = worker.core {
        pin_to_core(&mut cmd, core);
    }
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => return fail(format!("cannot start {} trial: {e}", exe.display())),
    };
    let mut signalled = false;
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status,
            Ok(None) => {}
            Err(e) => return fail(format!("waiting for the trial: {e}")),
        }
        if stop.load(Ordering::Relaxed) && !signalled {
            // SAFETY: a signal to our own child's pid.
            unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            signalled = true;
        }
        std::thread::sleep(POLL);
    };
    if signalled {
        return None;
    }
    let record = std::fs::read_to_string(&record_path).ok();
    Some(record_of(
        spec,
        &dir,
        log,
        status.code(),
        &status.to_string(),
        record,
    ))
}

/// The record of a trial that ended by itself: its `record.json` text (None: there was none),
/// checked against its spec, or an error record naming its log. `exit` describes the exit
/// status (`code`) in words.
pub(crate) fn record_of(
    spec: &TrialSpec,
    dir: &Path,
    log: PathBuf,
    code: Option<i32>,
    exit: &str,
    record: Option<String>,
) -> TrialRecord {
    let fail = |message: String| {
        let mut r = TrialRecord::error(spec, dir, message);
        r.core.log = log.clone();
        r
    };
    if code == Some(crate::trial::EXIT_INTERRUPTED) {
        // Interrupted from outside the runner (someone signalled the trial): not a result.
        return fail(format!(
            "the trial was interrupted by a signal sent to it ({exit}); see {}",
            log.display()
        ));
    }
    let record_path = dir.join(RECORD_FILE);
    let Some(text) = record else {
        return fail(format!(
            "the trial exited ({exit}) without a record; see {}",
            log.display()
        ));
    };
    match serde_json::from_str::<TrialRecord>(&text) {
        Ok(mut r) if r.core.spec_hash == spec.hash() => {
            r.core.log = log;
            r
        }
        Ok(r) => fail(format!(
            "{} is for spec hash {}, not {}",
            record_path.display(),
            r.core.spec_hash,
            spec.hash()
        )),
        Err(e) => fail(format!("{}: {e}", record_path.display())),
    }
}

/// A child in its own process group (a terminal's ^C reaches the runner only, which stops its
/// children itself and so knows which were cut short) that gets SIGTERM when the runner dies.
pub(crate) fn own_group_dying_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    cmd.process_group(0);
    // SAFETY: prctl is async-signal-safe and touches no memory of the parent.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Runs `cmd` (and the processes it starts, which inherit it) on `core` only.
fn pin_to_core(cmd: &mut Command, core: usize) {
    use std::os::unix::process::CommandExt;
    // SAFETY: sched_setaffinity is async-signal-safe; the set is built on the child's stack.
    unsafe {
        cmd.pre_exec(move || {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(core, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> SweepError + '_ {
    move |source| SweepError::Io {
        path: path.to_path_buf(),
        source,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocking_workers_are_pinned_to_the_process_s_cores_and_polling_ones_are_not() {
        use dmpwalk_runtime::control_loop::LockstepWait;
        assert_eq!(worker_cores(LockstepWait::Poll, 2), None);
        assert_eq!(worker_cores(LockstepWait::Block, 0), None);
        let cores = worker_cores(LockstepWait::Block, 2).expect("this process's CPU set");
        assert!(!cores.is_empty());
        assert!(cores.windows(2).all(|w| w[0] < w[1]), "{cores:?}");
    }

    #[test]
    fn jobs_must_be_positive() {
        assert_eq!(parse_jobs("2").unwrap().get(), 2);
        for bad in ["0", "-1", "x", ""] {
            let e = parse_jobs(bad).unwrap_err();
            assert!(e.contains("allowed: 1 or more"), "{bad}: {e}");
        }
    }

    #[test]
    fn rows_read_back_as_written() {
        let mut spec = crate::trial::tests::spec("t1");
        spec.tags
            .insert("note".into(), "a, \"quoted\"\nline".into());
        let columns = Columns::of(std::slice::from_ref(&spec));
        let mut r = TrialRecord::error(&spec, Path::new("/d"), "bad, \"x\"\ny".into());
        r.core.distance_m = Some(0.1 + 0.2);
        r.core.fell = Some(false);
        r.measures.insert("omega_span".into(), Some(1e-17));
        let dir = std::env::temp_dir().join(format!("sweep-rows-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("results.csv");
        let mut w = csv::Writer::from_path(&path).unwrap();
        w.write_record(columns.header()).unwrap();
        w.write_record(row(&r, &columns)).unwrap();
        drop(w);
        let (header, back) = read_results(&path).unwrap();
        assert_eq!(header, columns.header());
        let back = complete(back[0].clone(), &spec);
        assert_eq!(back, r);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_name_clash_between_columns_is_refused() {
        let mut spec = crate::trial::tests::spec("t1");
        spec.params.insert("digest".into(), 1.0);
        let e = Columns::of(&[spec]).check().unwrap_err();
        assert!(e.contains("digest"), "{e}");
    }
}
