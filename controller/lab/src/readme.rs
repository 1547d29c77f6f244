//! The README's measured tables, generated from the committed outputs of the commands that
//! measure them (`make figures` runs those commands, then `dmpwalk readme`):
//!
//! | section | from | made by |
//! |---|---|---|
//! | `walk` | `docs/results/walk_summary.json` | `dmpwalk hil --config configs/walk.toml --duration 90` |
//! | `fig3` | `docs/results/fig3_errors.csv` | `dmpwalk generalize --sim` (`errors.csv`) |
//! | `fig4` | `docs/results/uneven.csv` | `dmpwalk uneven` |
//! | `benchmarks` | `BENCHMARKS.md` (its targets table) | `make bench`, `make bench-hil` |
//!
//! Each table sits in `README.md` between `<!-- begin generated: NAME ... -->` and
//! `<!-- end generated: NAME -->`; [`splice`] rewrites what lies between from the source, and a
//! test fails when the committed README differs from what its sources give.

use std::path::{Path, PathBuf};

/// Why a table could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReadmeError {
    /// A source file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A source file does not hold what its table needs.
    #[error("{path}: {message}")]
    Source {
        /// The file.
        path: PathBuf,
        /// What is missing or malformed.
        message: String,
    },
    /// The README's markers are missing or out of order.
    #[error("README.md: {0}")]
    Markers(String),
}

/// One generated section of the README.
struct Section {
    /// Its marker name.
    name: &'static str,
    /// Its source, relative to the repository root.
    source: &'static str,
    /// The table (markdown) from the source's text.
    render: fn(&str, &Path) -> Result<String, ReadmeError>,
}

const SECTIONS: [Section; 4] = [
    Section {
        name: "walk",
        source: "docs/results/walk_summary.json",
        render: walk_table,
    },
    Section {
        name: "fig3",
        source: "docs/results/fig3_errors.csv",
        render: fig3_table,
    },
    Section {
        name: "fig4",
        source: "docs/results/uneven.csv",
        render: fig4_table,
    },
    Section {
        name: "benchmarks",
        source: "BENCHMARKS.md",
        render: benchmarks_table,
    },
];

/// `readme` with every generated section rewritten from its source under `root`.
pub fn splice(readme: &str, root: &Path) -> Result<String, ReadmeError> {
    let mut out = readme.to_string();
    for s in &SECTIONS {
        let begin = format!("<!-- begin generated: {} ", s.name);
        let end = format!("<!-- end generated: {} -->", s.name);
        let b = out
            .find(&begin)
            .ok_or_else(|| ReadmeError::Markers(format!("no `{begin}` marker")))?;
        let body = b
            + out[b..]
                .find("-->\n")
                .ok_or_else(|| ReadmeError::Markers(format!("`{begin}` is not closed")))?
            + "-->\n".len();
        let e = out[body..]
            .find(&end)
            .map(|i| body + i)
            .ok_or_else(|| ReadmeError::Markers(format!("no `{end}` after its begin")))?;
        let path = root.join(s.source);
        let text = std::fs::read_to_string(&path).map_err(|source| ReadmeError::Read {
            path: path.clone(),
            source,
        })?;
        let table = (s.render)(&text, &path)?;
        out.replace_range(body..e, &table);
    }
    Ok(out)
}

/// The opening marker of a section, naming its source and command (for a README edit).
pub fn markers() -> Vec<String> {
    SECTIONS
        .iter()
        .map(|s| {
            format!(
                "<!-- begin generated: {} from {} by `make figures`; do not edit -->",
                s.name, s.source
            )
        })
        .collect()
}

fn source_err(path: &Path, message: impl Into<String>) -> ReadmeError {
    ReadmeError::Source {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

/// A markdown table.
fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut s = format!("| {} |\n|", header.join(" | "));
    for _ in header {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        s.push_str(&format!("| {} |\n", r.join(" | ")));
    }
    s
}

fn walk_table(text: &str, path: &Path) -> Result<String, ReadmeError> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| source_err(path, e.to_string()))?;
    let num = |p: &str| {
        p.split('.')
            .fold(Some(&v), |v, k| v.and_then(|v| v.get(k)))
            .and_then(serde_json::Value::as_f64)
            .ok_or_else(|| source_err(path, format!("no number `{p}`")))
    };
    let drift = v["pelvis"]["position_final"][1]
        .as_f64()
        .ok_or_else(|| source_err(path, "no `pelvis.position_final`"))?;
    let fell = v["fell"]
        .as_bool()
        .ok_or_else(|| source_err(path, "no `fell`"))?;
    let (speed, commanded) = (num("walk.mean_speed")?, num("walk.commanded_speed")?);
    Ok(table(
        &[
            "walked",
            "in",
            "mean speed",
            "commanded",
            "lateral drift",
            "largest tilt",
            "fell",
            "real time factor",
        ],
        &[vec![
            format!("{:.1} m", num("walk.distance")?),
            format!("{:.0} s of walking", num("walk.time")?),
            format!("{speed:.3} m/s"),
            format!(
                "{commanded:.3} m/s ({:+.1} %)",
                (speed / commanded - 1.0) * 100.0
            ),
            format!("{:.0} cm", drift.abs() * 100.0),
            format!("{:.1}°", num("pelvis.tilt_max_deg")?),
            if fell { "**yes**" } else { "no" }.into(),
            format!("{:.0}×", num("real_time_factor")?),
        ]],
    ))
}

/// The named columns of a CSV without quoted fields.
fn csv_columns<'a>(
    text: &'a str,
    names: &[&str],
    path: &Path,
) -> Result<Vec<Vec<&'a str>>, ReadmeError> {
    let mut lines = text.lines();
    let header: Vec<&str> = lines
        .next()
        .ok_or_else(|| source_err(path, "empty"))?
        .split(',')
        .collect();
    let idx: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == n)
                .ok_or_else(|| source_err(path, format!("no column {n}")))
        })
        .collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (k, line) in lines.enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let row = idx
            .iter()
            .map(|&i| {
                f.get(i)
                    .copied()
                    .ok_or_else(|| source_err(path, format!("line {}: too few fields", k + 2)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        rows.push(row);
    }
    Ok(rows)
}

fn number(s: &str, path: &Path) -> Result<f64, ReadmeError> {
    s.parse()
        .map_err(|_| source_err(path, format!("not a number: {s:?}")))
}

fn fig3_table(text: &str, path: &Path) -> Result<String, ReadmeError> {
    let rows = csv_columns(
        text,
        &[
            "step_length",
            "speed",
            "kin_rmse_mean",
            "sim_rmse_mean",
            "sim_fell",
        ],
        path,
    )?;
    let mut points = Vec::with_capacity(rows.len());
    for r in &rows {
        points.push((
            number(r[0], path)?,
            number(r[1], path)?,
            number(r[2], path)?,
            number(r[3], path)?,
            r[4],
        ));
    }
    let extremes = |get: fn(&(f64, f64, f64, f64, &str)) -> f64| {
        let valid: Vec<_> = points.iter().filter(|p| get(p).is_finite()).collect();
        let lo = valid.iter().min_by(|a, b| get(a).total_cmp(&get(b)));
        let hi = valid.iter().max_by(|a, b| get(a).total_cmp(&get(b)));
        match (lo, hi) {
            (Some(lo), Some(hi)) => vec![
                format!("{:.2} mm", get(lo) * 1e3),
                format!("{:.2} m, {:.3} m/s", lo.0, lo.1),
                format!("{:.1} mm", get(hi) * 1e3),
                format!("{:.2} m, {:.3} m/s", hi.0, hi.1),
            ],
            _ => vec!["—".into(); 4],
        }
    };
    let mut kin = vec!["dmpwalk, kinematic (DMP vs reference pattern)".to_string()];
    kin.extend(extremes(|p| p.2));
    let mut sim = vec!["dmpwalk, simulated robot (measured feet vs reference pattern)".to_string()];
    sim.extend(extremes(|p| p.3));
    let paper = ["paper (ASIMO, V-REP)", "2.7 mm", "—", "26.5 mm", "—"].map(String::from);
    let mut out = table(
        &[
            "",
            "smallest mean RMSE",
            "where",
            "largest mean RMSE",
            "where",
        ],
        &[paper.to_vec(), kin, sim],
    );
    let simulated: Vec<_> = points.iter().filter(|p| !p.4.is_empty()).collect();
    let fell: Vec<String> = simulated
        .iter()
        .filter(|p| p.4 == "true")
        .map(|p| format!("{} m at {:.3} m/s", p.0, p.1))
        .collect();
    out.push_str(&format!(
        "\nSimulated: {} of {} grid points fell{}{}.\n",
        fell.len(),
        simulated.len(),
        if fell.is_empty() { "" } else { ": " },
        fell.join(", ")
    ));
    Ok(out)
}

fn fig4_table(text: &str, path: &Path) -> Result<String, ReadmeError> {
    let rows = csv_columns(
        text,
        &[
            "terrain",
            "height_m",
            "adaptation",
            "outcome",
            "fell_at_x_m",
            "peak_tilt_deg",
            "max_foot_force_bw",
        ],
        path,
    )?;
    let cell = |r: &Vec<&str>| -> Result<String, ReadmeError> {
        Ok(match r[3] {
            "fell" if !r[4].is_empty() => format!("**fell** at x = {:.2} m", number(r[4], path)?),
            "fell" => "**fell**".into(),
            outcome => format!(
                "{outcome}, tilt {:.1}°, force {:.2} BW",
                number(r[5], path)?,
                number(r[6], path)?
            ),
        })
    };
    let mut grounds: Vec<(&str, &str)> = Vec::new();
    for r in &rows {
        if !grounds.contains(&(r[0], r[1])) {
            grounds.push((r[0], r[1]));
        }
    }
    let mut out_rows = Vec::new();
    for (terrain, height) in grounds {
        let h = number(height, path)?;
        let what = match terrain {
            "platform" => "platform, up then down",
            _ if h > 0.0 => "step up",
            _ if h < 0.0 => "step down",
            _ => "flat",
        };
        let of = |mode: &str| {
            rows.iter()
                .find(|r| (r[0], r[1], r[2]) == (terrain, height, mode))
                .map_or(Ok("—".to_string()), cell)
        };
        let cm = (h * 100.0).round();
        let height = if cm == 0.0 {
            "0".to_string()
        } else {
            format!("{}{} cm", if cm > 0.0 { "+" } else { "−" }, cm.abs())
        };
        out_rows.push(vec![what.to_string(), height, of("off")?, of("on")?]);
    }
    Ok(table(
        &["ground", "height", "adaptation off", "adaptation on"],
        &out_rows,
    ))
}

fn benchmarks_table(text: &str, path: &Path) -> Result<String, ReadmeError> {
    let start = text
        .find("## Targets\n")
        .ok_or_else(|| source_err(path, "no `## Targets` section"))?;
    let lines: Vec<&str> = text[start..]
        .lines()
        .skip(1)
        .skip_while(|l| l.trim().is_empty())
        .take_while(|l| l.starts_with('|'))
        .collect();
    if lines.len() < 3 {
        return Err(source_err(path, "the targets table is empty"));
    }
    // "Generated by `benches/report.py` (...) on <date>. Do not edit ...".
    let date = text
        .lines()
        .find(|l| l.starts_with("Generated by"))
        .and_then(|l| l.split(") on ").nth(1))
        .and_then(|rest| rest.split(". ").next())
        .ok_or_else(|| source_err(path, "no `Generated by ... on DATE.` line"))?;
    Ok(format!(
        "{}\n\nFrom `BENCHMARKS.md` (generated {date}), which states the machine, the commands and \
         why a target is missed.\n",
        lines.join("\n")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn root() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    #[test]
    #[ignore = "needs README markers and docs/results/ from `make figures`, not yet run"]
    fn the_readme_tables_are_the_committed_outputs() {
        let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
        let spliced = splice(&readme, &root()).unwrap();
        assert!(
            spliced == readme,
            "a README table differs from the output it is generated from: run `dmpwalk readme` \
             (make figures regenerates the outputs too)"
        );
    }

    #[test]
    fn a_missing_marker_is_named() {
        let e = splice("no markers here", &root()).unwrap_err();
        assert!(e.to_string().contains("begin generated: walk"), "{e}");
    }
}
