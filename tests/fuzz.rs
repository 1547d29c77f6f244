//! Bad input, fuzzed: the controller config parser, the demonstration CSV parser and the model
//! file loader, each fed a bounded number of mutants of a valid input by a seeded mutator
//! (byte flips, cut and spliced ranges, interesting tokens and numbers, shuffled lines).
//!
//! The property, for every case: no panic, and every refusal is the parser's own typed error
//! with a message. `FUZZ_CASES` (default 5000 per target) and `FUZZ_SEED` change the run; a
//! failing case is written under `target/fuzz-failures/` to be replayed.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use dmpwalk_core::dmp::{DmpParams, LearnedModel, PeriodSpec, Provenance};
use dmpwalk_core::gait::demo_csv::{read_demo, write_demo, DemoRequirements, Demonstration};
use dmpwalk_core::gait::pattern::{GaitParameters, ReferencePattern};
use dmpwalk_runtime::config::{Config, ConfigError};
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_tests::{config, repo_root};

/// SplitMix64: small, seedable, good enough to pick mutations.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }

    fn pick<'a, T>(&mut self, v: &'a [T]) -> &'a T {
        &v[self.below(v.len())]
    }
}

/// Tokens that parsers trip on.
const TOKENS: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "+inf",
    "1e309",
    "-1e309",
    "-0",
    "0",
    "1e-320",
    "-1",
    "18446744073709551616",
    "9223372036854775807",
    "0x1F",
    "1_000",
    "\"",
    "'",
    "=",
    "[",
    "]",
    "[[",
    "]]",
    "{",
    "}",
    ",",
    ".",
    "#",
    "\n",
    "\r\n",
    "\t",
    " ",
    "\u{0}",
    "é",
    "\u{feff}",
    "true",
    "false",
    "[gait]",
    "[[script]]",
    "[loop]",
    "t,left_x",
    ",,",
    "1.0.0",
    "e",
    "1e",
    "--",
    "\\",
    "\"\"\"",
];

/// Numbers for a whole-number swap.
const NUMBERS: &[&str] = &[
    "nan",
    "inf",
    "-inf",
    "1e309",
    "-1e9",
    "1e9",
    "0",
    "-0.0",
    "1e-300",
    "-1",
    "2",
    "100000",
    "0.5",
    "3.0",
    "4294967296",
    "-2147483649",
];

/// One to four random edits of `input`.
fn mutate(input: &[u8], rng: &mut Rng) -> Vec<u8> {
    let mut v = input.to_vec();
    for _ in 0..1 + rng.below(4) {
        let len = v.len();
        match rng.below(9) {
            // Flip a byte.
            0 if len > 0 => {
                let i = rng.below(len);
                v[i] = rng.next() as u8;
            }
            // Cut a range.
            1 if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(64)).min(len);
                v.drain(a..b);
            }
            // Insert a token.
            2 => {
                let i = rng.below(len + 1);
                let t = rng.pick(TOKENS).as_bytes();
                v.splice(i..i, t.iter().copied());
            }
            // Replace a number with another.
            3 => {
                let digits: Vec<usize> = (0..len).filter(|&i| v[i].is_ascii_digit()).collect();
                if let Some(&start) = digits.get(rng.below(digits.len())) {
                    let mut a = start;
                    while a > 0 && (v[a - 1].is_ascii_digit() || b".-+eE".contains(&v[a - 1])) {
                        a -= 1;
                    }
                    let mut b = start;
                    while b < len && (v[b].is_ascii_digit() || b".-+eE".contains(&v[b])) {
                        b += 1;
                    }
                    let n = rng.pick(NUMBERS).as_bytes();
                    v.splice(a..b, n.iter().copied());
                }
            }
            // Truncate.
            4 => {
                let i = rng.below(len + 1);
                v.truncate(i);
            }
            // Duplicate, drop or swap lines.
            5..=7 => {
                let text = String::from_utf8_lossy(&v).into_owned();
                let mut lines: Vec<&str> = text.split('\n').collect();
                let n = lines.len();
                let (i, j) = (rng.below(n), rng.below(n));
                match rng.below(3) {
                    0 => {
                        let l = lines[i];
                        lines.insert(j, l);
                    }
                    1 if n > 1 => {
                        lines.remove(i);
                    }
                    _ => lines.swap(i, j),
                }
                v = lines.join("\n").into_bytes();
            }
            // Splice in a copy of another range (repeated sections, keys).
            _ if len > 0 => {
                let a = rng.below(len);
                let b = (a + 1 + rng.below(200)).min(len);
                let chunk = v[a..b].to_vec();
                let i = rng.below(len + 1);
                v.splice(i..i, chunk);
            }
            _ => {}
        }
    }
    v
}

fn cases() -> usize {
    std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(5000)
}

fn seed(target: &str) -> u64 {
    let base: u64 = std::env::var("FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x00d3_9a1c);
    target
        .bytes()
        .fold(base, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

fn failure_path(target: &str, case: usize) -> PathBuf {
    let dir = repo_root().join("target/fuzz-failures");
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{target}-{case}.bin"))
}

/// Runs `check` on `cases()` mutants of each seed input; `check` returns the error message of a
/// refusal (None if accepted). A panic fails the test after saving the input.
fn fuzz(target: &str, seeds: &[Vec<u8>], check: impl Fn(&[u8]) -> Option<String>) {
    for s in seeds {
        assert!(check(s).is_none(), "{target}: a seed input is refused");
    }
    let mut rng = Rng(seed(target));
    let (mut accepted, mut refused) = (0usize, 0usize);
    let n = cases();
    // Keep the panic message off the output unless a case fails.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut failure = None;
    for case in 0..n {
        let which = rng.below(seeds.len());
        let input = mutate(&seeds[which], &mut rng);
        match catch_unwind(AssertUnwindSafe(|| check(&input))) {
            Ok(None) => accepted += 1,
            Ok(Some(message)) => {
                assert!(!message.trim().is_empty(), "{target}: empty error message");
                refused += 1;
            }
            Err(p) => {
                let path = failure_path(target, case);
                std::fs::write(&path, &input).unwrap();
                let why = p
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_default();
                failure = Some(format!(
                    "{target}: case {case} panicked ({why}); input saved to {}",
                    path.display()
                ));
                break;
            }
        }
    }
    std::panic::set_hook(hook);
    if let Some(f) = failure {
        panic!("{f}");
    }
    println!("{target}: {n} mutants, {accepted} accepted, {refused} refused with a typed error");
    assert_eq!(accepted + refused, n);
    assert!(
        refused > n / 4,
        "{target}: the mutator barely changes anything"
    );
}

#[test]
fn fuzz_controller_config_parser() {
    let file = config("stand.toml");
    let seeds: Vec<Vec<u8>> = ["stand.toml", "walk.toml"]
        .iter()
        .map(|f| std::fs::read(config(f)).unwrap())
        .collect();
    fuzz("config", &seeds, |bytes| {
        let text = String::from_utf8_lossy(bytes);
        match Config::from_toml_str(&text, &file) {
            Ok(c) => {
                // What the loop trusts holds for anything accepted.
                assert!(c.period() > 0.0 && c.period().is_finite());
                assert!(c.daemon.stop_timeout_s.is_finite());
                None
            }
            Err(e) => {
                let m = e.to_string();
                // Every error names the file (the operator must know which).
                assert!(m.contains("stand.toml"), "{m}");
                match e {
                    ConfigError::Read { .. } => panic!("a parse read a file it should not"),
                    ConfigError::Parse { .. }
                    | ConfigError::OutOfRange { .. }
                    | ConfigError::Task { .. }
                    | ConfigError::MissingFile { .. } => Some(m),
                }
            }
        }
    });
}

fn demonstration() -> Demonstration {
    let robot = dmpwalk_core::robot::RobotModel::load(config("robot.toml")).unwrap();
    let hip = 0.56;
    let params = GaitParameters {
        step_length: 0.2,
        step_width: 0.18,
        hip_height: hip,
        clearance: 0.04,
        step_period: 0.7,
        double_support_fraction: 0.0,
        com_height: hip + robot.com_height_above_hip(hip),
    };
    ReferencePattern::new(params)
        .unwrap()
        .sample(200.0, 1)
        .unwrap()
}

#[test]
fn fuzz_demonstration_csv_parser() {
    let mut csv = Vec::new();
    write_demo(&mut csv, &demonstration()).unwrap();
    let req = DemoRequirements::default();
    fuzz("demo-csv", &[csv], |bytes| match read_demo(bytes, &req) {
        Ok(d) => {
            assert!(d.len() >= 2);
            assert!(d.duration().is_finite());
            None
        }
        Err(e) => Some(e.to_string()),
    });
}

#[test]
fn fuzz_model_file_loader() {
    let learned = dmpwalk_core::gait::learned::learn_gait(
        &demonstration(),
        &DmpParams::with_basis_count(15),
        PeriodSpec::SinglePeriod,
        Provenance {
            source: "fuzz seed".into(),
            created: "tests/fuzz.rs".into(),
        },
    )
    .unwrap();
    let text = learned.to_toml_string().unwrap();
    let robot = dmpwalk_core::robot::RobotModel::load(config("robot.toml")).unwrap();
    let com = robot.com_height_above_hip(0.56);
    fuzz("model", &[text.into_bytes()], |bytes| {
        let text = String::from_utf8_lossy(bytes);
        match LearnedModel::from_toml_str(&text) {
            // An accepted model is one the gait can be built from, or refuse with its own error.
            Ok(m) => match dmpwalk_core::gait::learned::LearnedGait::new(m, com) {
                Ok(_) => None,
                Err(e) => Some(e.to_string()),
            },
            Err(e) => Some(e.to_string()),
        }
    });
}

#[test]
fn mutator_is_deterministic_per_seed() {
    let input = b"a = 1.5\nb = [1, 2]\n";
    let run = |s| {
        let mut r = Rng(s);
        (0..20).map(|_| mutate(input, &mut r)).collect::<Vec<_>>()
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}
