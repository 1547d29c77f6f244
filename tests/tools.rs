//! The offline tools end to end: `dmpwalk demo`, `learn`, `rollout`, `plot` and `generalize`
//! write what they document; bad demonstrations are refused with line numbers.

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use dmpwalk_tests::{dmpwalk_bin, repo_root, run_bounded, Scratch};

fn dmpwalk(args: &[&str]) -> dmpwalk_tests::Output {
    let mut cmd = Command::new(dmpwalk_bin());
    cmd.args(args).current_dir(repo_root());
    run_bounded(cmd, Duration::from_secs(120))
}

fn is_png(path: &std::path::Path) -> bool {
    std::fs::read(path)
        .map(|b| b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n"))
        .unwrap_or(false)
}

#[test]
fn demo_learn_rollout_plot() {
    let dir = Scratch::new("tools");
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let o = dmpwalk(&["demo", "--out", &p("demo.csv")]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let demo = std::fs::read_to_string(p("demo.csv")).unwrap();
    assert_eq!(
        demo.lines().next(),
        Some("t,left_x,left_y,left_z,right_x,right_y,right_z")
    );
    let o = dmpwalk(&["learn", "--demo", &p("demo.csv"), "--out", &p("model.toml")]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let model = std::fs::read_to_string(p("model.toml")).unwrap();
    assert!(model.starts_with("format_version = 2"), "{model}");
    let o = dmpwalk(&[
        "rollout",
        "--model",
        &p("model.toml"),
        "--step-length",
        "0.25",
        "--periods",
        "2",
        "--out",
        &p("traj.csv"),
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(o.stdout.contains("step 0.2500 m"), "{}", o.stdout);
    let traj = std::fs::read_to_string(p("traj.csv")).unwrap();
    assert_eq!(traj.lines().next(), demo.lines().next());
    assert!(traj.lines().count() > 2000);
    let o = dmpwalk(&[
        "plot",
        "--demo",
        &p("demo.csv"),
        "--traj",
        &p("traj.csv"),
        "--out",
        &p("fig.png"),
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(is_png(&dir.path().join("fig.png")));
}

#[test]
fn bad_demonstrations_name_the_line() {
    let dir = Scratch::new("baddemo");
    let path = dir.path().join("bad.csv");
    let good = "t,left_x,left_y,left_z,right_x,right_y,right_z\n";
    let mut text = String::from(good);
    for i in 0..200 {
        let t = i as f64 * 0.01;
        let v = if i == 57 {
            "NaN".to_string()
        } else {
            format!("{}", (t * 3.0).sin() * 0.1)
        };
        text.push_str(&format!("{t},{v},0.09,-0.56,0,-0.09,-0.56\n"));
    }
    std::fs::write(&path, text).unwrap();
    let out = dir.path().join("m.toml");
    let o = dmpwalk(&[
        "learn",
        "--demo",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    // Sample 57 is on line 59 (the header is line 1).
    assert!(
        o.stderr.contains("59") && o.stderr.contains("left_x"),
        "{}",
        o.stderr
    );
    assert!(
        !out.exists(),
        "a refused demonstration must not leave a model behind"
    );
    std::fs::write(&path, "t,left_x,left_y\n0,0,0\n").unwrap();
    let o = dmpwalk(&[
        "learn",
        "--demo",
        path.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("right_z"),
        "missing columns should be named: {}",
        o.stderr
    );
}

#[test]
fn generalize_writes_errors_figure_and_summary() {
    let dir = Scratch::new("gen");
    let o = dmpwalk(&["generalize", "--out", dir.path().to_str().unwrap()]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let csv = std::fs::read_to_string(dir.path().join("errors.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some(
            "step_length,speed,step_period,kin_rmse_left,kin_rmse_right,kin_rmse_mean,\
             sim_rmse_left,sim_rmse_right,sim_rmse_mean,sim_fell,sim_speed"
        )
    );
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 25, "the default grid is 5 x 5");
    // The base point reproduces its own demonstration within 1 mm.
    let base = rows
        .iter()
        .find(|r| r[0] == "0.2" && r[1] == "0.2857")
        .expect("base point");
    assert!(base[5].parse::<f64>().unwrap() < 1e-3, "{base:?}");
    assert!(is_png(&dir.path().join("fig3.png")));
    let summary = std::fs::read_to_string(dir.path().join("summary.md")).unwrap();
    assert!(
        summary.contains("2.7 mm") && summary.contains("26.5 mm"),
        "{summary}"
    );
    assert!(summary.contains("**Metric.**"));
}

/// FNV-1a of a file's bytes.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[test]
fn three_closed_cycles_learn_their_period_and_step() {
    // Issue 14: `demo --periods 3` used to be learned as one 4 s cycle.
    let dir = Scratch::new("cycles3");
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let o = dmpwalk(&[
        "demo",
        "--step-length",
        "0.2",
        "--speed",
        "0.3",
        "--periods",
        "3",
        "--out",
        &p("demo.csv"),
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let o = dmpwalk(&["learn", "--demo", &p("demo.csv"), "--out", &p("model.toml")]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(o.stdout.contains("period 1.3333 s"), "{}", o.stdout);
    assert!(o.stdout.contains("3.00 cycles"), "{}", o.stdout);
    assert!(o.stdout.contains("3 whole cycles"), "{}", o.stdout);
    assert!(o.stdout.contains("step 0.2000 m"), "{}", o.stdout);
}

#[test]
fn a_version_1_model_still_loads_and_one_demonstration_is_todays_model() {
    // The fixture was learned by e19569c (format version 1) from the committed demonstration.
    let dir = Scratch::new("v1");
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let fixture = repo_root().join("tests/fixtures/model_v1.toml");
    let o = dmpwalk(&[
        "learn",
        "--demo",
        "tests/fixtures/demo_base_200hz.csv",
        "--out",
        &p("model.toml"),
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let old = std::fs::read_to_string(&fixture).unwrap();
    let new = std::fs::read_to_string(p("model.toml")).unwrap();
    assert!(new.starts_with("format_version = 2\n"), "{new}");
    assert_eq!(
        new.replacen("format_version = 2", "format_version = 1", 1),
        old,
        "one demonstration must give the same model file but for the version"
    );
    // The version-1 file rolls out as e19569c rolled it out, bit for bit (FNV-1a of the CSV
    // written by e19569c's `rollout` with these arguments).
    let o = dmpwalk(&[
        "rollout",
        "--model",
        fixture.to_str().unwrap(),
        "--step-length",
        "0.25",
        "--speed",
        "0.33",
        "--periods",
        "2",
        "--out",
        &p("traj.csv"),
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let traj = std::fs::read(p("traj.csv")).unwrap();
    assert_eq!(fnv1a(&traj), 0xc4d2_27b2_a0cc_d3a1, "{} bytes", traj.len());
}

/// Runs `bin` with `args` in `dir`.
fn run_in(bin: &Path, dir: &Path, args: &[&str]) -> dmpwalk_tests::Output {
    let mut cmd = Command::new(bin);
    cmd.args(args).current_dir(dir);
    run_bounded(cmd, Duration::from_secs(120))
}

/// demo, learn, rollout and plot with `bin`, run in `dir` (outside the checkout): the robot
/// comes from --robot, --config or the model's provenance, and without any the error says what
/// to pass.
fn tools_work_in(bin: &Path, dir: &Path) {
    assert!(!dir.join("configs/robot.toml").exists());
    let robot = repo_root().join("configs/robot.toml");
    let robot = robot.to_str().unwrap();
    let config = repo_root().join("configs/walk.toml");
    let run = |args: &[&str]| run_in(bin, dir, args);

    let o = run(&["demo", "--out", "demo.csv"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("--robot FILE") && o.stderr.contains("--config FILE"),
        "{}",
        o.stderr
    );
    assert!(!dir.join("demo.csv").exists());
    let o = run(&["demo", "--robot", robot, "--out", "demo.csv"]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let o = run(&[
        "demo",
        "--config",
        config.to_str().unwrap(),
        "--out",
        "demo_config.csv",
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert_eq!(
        std::fs::read(dir.join("demo.csv")).unwrap(),
        std::fs::read(dir.join("demo_config.csv")).unwrap(),
        "walk.toml names the same robot"
    );

    // A model learned without a robot records none: rollout says what to pass.
    let o = run(&["learn", "--demo", "demo.csv", "--out", "plain.toml"]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let o = run(&["rollout", "--model", "plain.toml", "--out", "traj.csv"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("--robot FILE") && o.stderr.contains("plain.toml records no robot"),
        "{}",
        o.stderr
    );
    let o = run(&[
        "rollout",
        "--model",
        "plain.toml",
        "--robot",
        robot,
        "--out",
        "traj.csv",
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let explicit = std::fs::read(dir.join("traj.csv")).unwrap();

    // Learned with --robot, the model finds its robot by itself.
    let o = run(&[
        "learn",
        "--demo",
        "demo.csv",
        "--robot",
        robot,
        "--out",
        "model.toml",
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let text = std::fs::read_to_string(dir.join("model.toml")).unwrap();
    assert!(text.contains("robot = "), "{text}");
    let o = run(&["rollout", "--model", "model.toml", "--out", "traj.csv"]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert_eq!(std::fs::read(dir.join("traj.csv")).unwrap(), explicit);

    // A recorded robot that is gone is named, not replaced by another.
    let gone = text.replacen(
        &format!(
            "robot = \"{}\"",
            std::fs::canonicalize(robot).unwrap().display()
        ),
        "robot = \"moved/robot.toml\"",
        1,
    );
    assert_ne!(gone, text);
    std::fs::write(dir.join("gone.toml"), gone).unwrap();
    let o = run(&["rollout", "--model", "gone.toml", "--out", "gone.csv"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("moved/robot.toml") && o.stderr.contains("--robot FILE"),
        "{}",
        o.stderr
    );

    // Outside the checkout there is no configs/walk.toml: the Python environment is named by a
    // controller config's `[sim] python`, and its absence is an error naming the config.
    let o = run(&[
        "plot", "--demo", "demo.csv", "--traj", "traj.csv", "--out", "fig.png",
    ]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("configs/walk.toml"), "{}", o.stderr);
    assert!(!dir.join("fig.png").exists());
    let o = run(&[
        "plot",
        "--demo",
        "demo.csv",
        "--traj",
        "traj.csv",
        "--config",
        config.to_str().unwrap(),
        "--out",
        "fig.png",
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(is_png(&dir.join("fig.png")));
    assert!(dir.join("fig.spec.json").exists());
}

#[test]
fn the_tools_work_from_a_directory_outside_the_checkout() {
    let dir = Scratch::outside_checkout("anydir");
    tools_work_in(&dmpwalk_bin(), dir.path());
}

#[test]
#[ignore = "cargo install may rebuild the binary in the shared target directory: run by `make test-install`"]
fn an_installed_binary_works_outside_the_checkout() {
    // `cargo install` into a temporary root, reusing this build's target directory: right after
    // `cargo build --release --workspace` it is a copy, but after a build with another feature
    // set it compiles the binary again (about 80 s) and replaces target/release/dmpwalk, which
    // the other cross-process tests run; so it is kept out of `make test`.
    let dir = Scratch::outside_checkout("installed");
    let root = dir.path().join("root");
    let work = dir.path().join("work");
    std::fs::create_dir_all(&work).unwrap();
    let cargo = std::env::var_os("CARGO").expect("CARGO is set by cargo test");
    let target = dmpwalk_bin()
        .parent()
        .and_then(Path::parent)
        .unwrap()
        .to_path_buf();
    let mut cmd = Command::new(cargo);
    cmd.current_dir(repo_root())
        .args([
            "install",
            "--path",
            "controller/cli",
            "--locked",
            "--offline",
            "--root",
        ])
        .arg(&root)
        .arg("--target-dir")
        .arg(&target);
    let o = run_bounded(cmd, Duration::from_secs(600));
    assert_eq!(o.code(), 0, "{}", o.stderr);
    tools_work_in(&root.join("bin/dmpwalk"), &work);
}

/// `text` (a demonstration CSV) with column `col` (0 = t) emptied on the 1-based `lines`.
fn blank(text: &str, col: usize, lines: std::ops::RangeInclusive<usize>) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if lines.contains(&(i + 1)) {
                let mut f: Vec<&str> = l.split(',').collect();
                f[col] = "";
                f.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

#[test]
fn fill_bridges_short_gaps_and_names_what_it_refuses() {
    let dir = Scratch::new("fill");
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let o = dmpwalk(&["demo", "--rate", "200", "--out", &p("demo.csv")]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let clean = std::fs::read_to_string(p("demo.csv")).unwrap();
    let (csv_path, model_path) = (p("gappy.csv"), p("m.toml"));
    let learn = |csv: &str, extra: &[&str]| {
        std::fs::write(&csv_path, csv).unwrap();
        let _ = std::fs::remove_file(&model_path);
        let mut args = vec!["learn", "--demo", &csv_path, "--out", &model_path];
        args.extend_from_slice(extra);
        dmpwalk(&args)
    };
    // left_x (column 1) missing on lines 59-61, right_z (column 6) on line 100.
    let gappy = blank(&blank(&clean, 1, 59..=61), 6, 100..=100);
    let o = learn(&gappy, &[]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(
        o.stderr.contains("line 59 left_x empty") && o.stderr.contains("line 100 right_z empty"),
        "{}",
        o.stderr
    );
    assert!(!dir.path().join("m.toml").exists());
    let o = learn(&gappy, &["--fill"]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(
        o.stdout
            .contains("bridged by --fill: left_x on lines 59-61, right_z on line 100"),
        "{}",
        o.stdout
    );
    // The bridged record learns the clean record's gait (the spline is exact to well under a
    // millimetre on a smooth 200 Hz walk).
    assert!(o.stdout.contains("step 0.2000 m"), "{}", o.stdout);
    // A gap longer than the limit is refused with its lines; a larger limit bridges it.
    let long = blank(&clean, 2, 200..=214);
    let o = learn(&long, &["--fill"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("left_y, lines 200-214"), "{}", o.stderr);
    assert!(!dir.path().join("m.toml").exists());
    let o = learn(&long, &["--fill", "15"]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(o.stdout.contains("left_y on lines 200-214"), "{}", o.stdout);
    // Nothing to interpolate from at the record's ends; a time stamp is never filled.
    let o = learn(&blank(&clean, 3, 2..=3), &["--fill"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("left_z, lines 2-3"), "{}", o.stderr);
    let o = learn(&blank(&clean, 0, 50..=50), &["--fill"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("line 50"), "{}", o.stderr);
    let o = learn(&gappy, &["--fill", "0"]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("--fill 0"), "{}", o.stderr);
}

#[test]
fn several_demonstrations_make_one_version_2_model() {
    let dir = Scratch::new("several");
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    // The base gait and step periods of 0.5 s and 1.0 s at one step length.
    for (name, speed) in [("a.csv", "0.2857"), ("b.csv", "0.4"), ("c.csv", "0.2")] {
        let o = dmpwalk(&["demo", "--speed", speed, "--out", &p(name)]);
        assert_eq!(o.code(), 0, "{}", o.stderr);
    }
    let (a, b, c) = (p("a.csv"), p("b.csv"), p("c.csv"));
    let o = dmpwalk(&[
        "learn",
        "--demo",
        &a,
        "--demo",
        &b,
        "--demo",
        &c,
        "--out",
        &p("m.toml"),
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert!(
        o.stdout.contains("each of 3 demonstrations"),
        "{}",
        o.stdout
    );
    assert!(
        o.stdout.contains("regressed on: 1, ln(T/T0), ln(T/T0)^2"),
        "{}",
        o.stdout
    );
    let text = std::fs::read_to_string(p("m.toml")).unwrap();
    assert!(text.starts_with("format_version = 2\n"), "{text}");
    assert_eq!(text.matches("[[demonstration]]").count(), 3, "{text}");
    // The model rolls out at each demonstration's gait.
    for speed in ["0.2857", "0.4", "0.2"] {
        let o = dmpwalk(&[
            "rollout",
            "--model",
            &p("m.toml"),
            "--speed",
            speed,
            "--out",
            &p("r.csv"),
        ]);
        assert_eq!(o.code(), 0, "{}", o.stderr);
        assert!(o.stdout.contains(&format!("speed {speed}")), "{}", o.stdout);
    }
    // 1 to 5 demonstrations, periods one per demonstration or none.
    let many: Vec<&str> = std::iter::repeat_n(["--demo", a.as_str()], 6)
        .flatten()
        .collect();
    let mut args = vec!["learn"];
    args.extend(many);
    let out = p("six.toml");
    args.extend(["--out", &out]);
    let o = dmpwalk(&args);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("6 demonstrations"), "{}", o.stderr);
    let o = dmpwalk(&[
        "learn", "--demo", &a, "--demo", &b, "--period", "1.4", "--out", &out,
    ]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("1 --period for 2 --demo"), "{}", o.stderr);
    assert!(!dir.path().join("six.toml").exists());
    // A bad second demonstration is named, and nothing is written.
    std::fs::write(p("bad.csv"), "t,left_x\n0,0\n").unwrap();
    let o = dmpwalk(&[
        "learn",
        "--demo",
        &a,
        "--demo",
        &p("bad.csv"),
        "--out",
        &out,
    ]);
    assert_eq!(o.code(), 2, "{}", o.stderr);
    assert!(o.stderr.contains("bad.csv"), "{}", o.stderr);
    assert!(!dir.path().join("six.toml").exists());
}

#[test]
fn generalize_puts_a_three_demonstration_grid_beside_the_single_one() {
    // Issue 14.4: the base gait and step periods of 0.270 s and 1.813 s at the base step
    // length; target: the largest mean error over the grid <= 5 mm, the base point <= 1 mm.
    let dir = Scratch::new("gen3");
    let p = |name: &str| dir.path().join(name).to_str().unwrap().to_string();
    let mut learn = vec!["learn".to_string()];
    for (name, speed) in [
        ("a.csv", "0.2857"),
        ("b.csv", "0.7407"),
        ("c.csv", "0.1103"),
    ] {
        let o = dmpwalk(&["demo", "--speed", speed, "--out", &p(name)]);
        assert_eq!(o.code(), 0, "{}", o.stderr);
        learn.extend(["--demo".to_string(), p(name)]);
    }
    learn.extend(["--out".to_string(), p("three.toml")]);
    let learn: Vec<&str> = learn.iter().map(String::as_str).collect();
    let o = dmpwalk(&learn);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let out = p("out");
    let o = dmpwalk(&["generalize", "--out", &out, "--model", &p("three.toml")]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let out = dir.path().join("out");
    // The single demonstration's errors.csv is the default one, byte for byte.
    let plain = p("plain");
    let o = dmpwalk(&["generalize", "--out", &plain]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    assert_eq!(
        std::fs::read(out.join("errors.csv")).unwrap(),
        std::fs::read(dir.path().join("plain/errors.csv")).unwrap()
    );
    let csv = std::fs::read_to_string(out.join("errors_model.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').take(6).map(|x| x.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 25);
    let worst = rows.iter().map(|r| r[5]).fold(0.0, f64::max);
    let base = rows
        .iter()
        .find(|r| r[0] == 0.2 && r[1] == 0.2857)
        .expect("base point");
    assert!(worst <= 5e-3, "largest mean error {worst}");
    assert!(base[5] <= 1e-3, "base point {}", base[5]);
    assert!(is_png(&out.join("fig3_model.png")));
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("## Beside it: three.toml (3 demonstrations)")
            && summary.contains("| one demonstration (the base gait) |")
            && summary.contains("**Per cell**"),
        "{summary}"
    );
    println!(
        "three demonstrations: largest mean error {:.2} mm",
        1e3 * worst
    );
    // The simulated grid beside the single one (issue 14.4), on one grid point whose step
    // period (0.467 s) no demonstration has: both walked in lockstep HIL, the model's with the
    // controller's `[gait] model` set to it (its own trials: other digests).
    let configs = repo_root().join("configs");
    let committed = std::fs::read_to_string(configs.join("generalize.toml")).unwrap();
    let one_point = committed
        .replace(
            "robot = \"robot.toml\"",
            &format!("robot = {:?}", configs.join("robot.toml")),
        )
        .replace(
            "sim_controller = \"walk.toml\"",
            &format!("sim_controller = {:?}", configs.join("walk.toml")),
        )
        .replace(
            "step_lengths = [0.10, 0.15, 0.20, 0.25, 0.30]",
            "step_lengths = [0.20]",
        )
        .replace(
            "speeds = [0.1428, 0.2143, 0.2857, 0.3571, 0.4286]",
            "speeds = [0.4286]",
        )
        .replace("sim_walk_seconds = 12.0", "sim_walk_seconds = 4.0");
    assert!(one_point.contains("speeds = [0.4286]") && one_point.contains("= 4.0"));
    std::fs::write(p("one_point.toml"), one_point).unwrap();
    let o = dmpwalk(&[
        "generalize",
        "--config",
        &p("one_point.toml"),
        "--out",
        &p("sim"),
        "--sim",
        "--model",
        &p("three.toml"),
        "--jobs",
        "1",
    ]);
    assert_eq!(o.code(), 0, "{}", o.stderr);
    let sim = dir.path().join("sim");
    let digest = |file: &str| {
        let text = std::fs::read_to_string(sim.join(file)).unwrap();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = header.iter().position(|h| *h == "digest").unwrap();
        let row: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
        assert!(lines.next().is_none(), "{file}: one grid point, one row");
        row[col].clone()
    };
    let (one, three) = (digest("results.csv"), digest("results_model.csv"));
    assert!(
        !one.is_empty() && !three.is_empty() && one != three,
        "{one} {three}"
    );
    for file in ["errors.csv", "errors_model.csv"] {
        let text = std::fs::read_to_string(sim.join(file)).unwrap();
        let row: Vec<&str> = text.lines().nth(1).unwrap().split(',').collect();
        // sim_rmse_mean, sim_fell: walked, and tracked to within a few centimetres.
        let rmse: f64 = row[8].parse().unwrap();
        assert_eq!(row[9], "false", "{file}: {text}");
        assert!(rmse.is_finite() && rmse < 0.05, "{file}: {text}");
    }
    let summary = std::fs::read_to_string(sim.join("summary.md")).unwrap();
    assert!(
        summary.contains("**Simulated robot with three.toml (3 demonstrations)**")
            && summary.contains("1 of 1 grid points walked"),
        "{summary}"
    );
    // walk.toml has no [feedback]: the simulated walk is labelled as what it was.
    assert!(
        summary.contains("**Simulated robot** (open loop, no balance feedback): 0 of 1"),
        "{summary}"
    );
}
