//! `femfree study bench FILE --out DIR`: time per phase that survives a
//! noisy machine. Each variant of a scene (its `--set` overrides, and
//! optionally another femfree build) runs `repeat` times as its own
//! `mpirun -n P femfree run`, the variants interleaved round by round so
//! that a slow spell of the machine falls on all of them alike. The report
//! gives each phase's median with its range, and each variant's time
//! against the baseline's two ways: the ratio of the medians, and the
//! median of the ratios within a round (paired runs, minutes apart).
//!
//! Outputs: `results.csv` (one row per run) and `report.md`. A finished run
//! whose parameters and binary are unchanged is kept (the study resumes).
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;
use serde_json::json;

use super::scaling::{run_one, runs_csv, RunRow};
use super::{slug, write_file, StudyError};
use crate::Error;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBench {
    title: Option<String>,
    /// Scene file, relative to the study file.
    scene: String,
    /// Ranks of every run.
    ranks: usize,
    /// Runs per variant.
    repeat: usize,
    /// The variant the others are measured against (default: the first).
    baseline: Option<String>,
    variant: Vec<RawVariant>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawVariant {
    name: String,
    /// Scene overrides, as `--set`.
    #[serde(default)]
    set: Vec<String>,
    /// Another femfree build (default: this one), relative to the study
    /// file's folder or absolute: an A/B comparison of two builds.
    binary: Option<String>,
}

/// The phases of the report, with their index in [`RunRow::t`] or, past 6,
/// in [`RunRow::assembly`] (+ 7).
const PHASES: [(&str, usize); 11] = [
    ("mesh", 0),
    ("partition", 1),
    ("assemble", 2),
    ("FE", 7),
    ("glue", 8),
    ("EFG", 9),
    ("matrix", 10),
    ("setup", 3),
    ("solve", 4),
    ("output", 5),
    ("total", 6),
];

fn invalid(file: &Path, msg: String) -> Error {
    Error::from(StudyError::Invalid { path: file.to_path_buf(), msg })
}

/// The median of finite values (NaN when there are none).
fn median(v: &[f64]) -> f64 {
    let mut v: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A build, named by its path, size and modification time: a rebuilt
/// binary is not the one a finished run measured.
fn fingerprint(exe: &Path) -> String {
    let m = std::fs::metadata(exe).ok();
    let size = m.as_ref().map_or(0, |m| m.len());
    let time = m.and_then(|m| m.modified().ok()).and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok()).map_or(0, |d| d.as_secs());
    format!("{} ({size} bytes, modified {time})", exe.display())
}

/// Runs the bench from one plain process.
/// Its rows: a run's series is its variant, its level the round.
pub fn run(file: &Path, out: &Path, quiet: bool) -> Result<Vec<RunRow>, Error> {
    let text = std::fs::read_to_string(file).map_err(|e| StudyError::Unreadable { path: file.to_path_buf(), msg: e.to_string() })?;
    let b: RawBench = super::parse_study(file, &text)?;
    if b.ranks == 0 {
        return Err(invalid(file, "ranks = 0: give the rank count of every run (≥ 1)".into()));
    }
    if b.repeat == 0 {
        return Err(invalid(file, "repeat = 0: give the runs per variant (≥ 1; 3 or 5 give a median)".into()));
    }
    if b.variant.is_empty() {
        return Err(invalid(file, "no [[variant]]: give at least one, e.g. [[variant]] name = \"default\"".into()));
    }
    // each variant's runs go to runs/<slug of its name>-<round>
    for (i, v) in b.variant.iter().enumerate() {
        if let Some(w) = b.variant[..i].iter().find(|w| slug(&w.name) == slug(&v.name)) {
            let why = if w.name == v.name { "is given twice".to_string() } else { format!("shares its folder name with \"{}\"", w.name) };
            return Err(invalid(file, format!("variant.name = \"{}\" {why}: give each variant a name of its own", v.name)));
        }
    }
    let baseline = b.baseline.clone().unwrap_or_else(|| b.variant[0].name.clone());
    if !b.variant.iter().any(|v| v.name == baseline) {
        let names: Vec<&str> = b.variant.iter().map(|v| v.name.as_str()).collect();
        return Err(invalid(file, format!("baseline = \"{baseline}\" is no variant's name: give one of {names:?}")));
    }
    let here = file.parent().unwrap_or(Path::new("."));
    let scene = here.join(&b.scene);
    let this = std::env::current_exe().map_err(|e| invalid(file, format!("cannot find the femfree binary: {e}")))?;
    let mut exes: Vec<PathBuf> = Vec::new();
    for v in &b.variant {
        let exe = v.binary.as_ref().map_or(this.clone(), |p| here.join(p));
        if !exe.is_file() {
            return Err(invalid(
                file,
                format!(
                    "variant \"{}\": binary = \"{}\" is not a file ({}): give the path of a femfree build",
                    v.name,
                    v.binary.as_deref().unwrap_or(""),
                    exe.display()
                ),
            ));
        }
        exes.push(exe);
    }
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| StudyError::Write { path: runs.clone(), msg: e.to_string() })?;
    let n = b.repeat * b.variant.len();
    let bar = super::Progress::new(n, !quiet);
    let mut done: Vec<RunRow> = Vec::with_capacity(n);
    let t0 = Instant::now();
    for round in 1..=b.repeat {
        for (v, exe) in b.variant.iter().zip(&exes) {
            let dir = runs.join(slug(&format!("{}-{round}", v.name)));
            let (s, status) = run_one(exe, &scene, b.ranks, &v.set, &dir, &json!(fingerprint(exe)))?;
            let row = super::scaling::row(&v.name, b.ranks, round as f64, &v.set, s.as_ref(), status);
            let i = done.len();
            let left = (n - i - 1) as f64 * t0.elapsed().as_secs_f64() / (i + 1) as f64;
            bar.step(i, &format!("{} round {round}: {:.2} s ({})", v.name, row.t[6], row.status), left);
            done.push(row);
        }
    }
    let title = b.title.clone().unwrap_or_else(|| format!("Bench of {}", b.scene));
    write_file(&out.join("results.csv"), runs_csv(&done))?;
    write_file(&out.join("report.md"), report(&title, file, &b, &exes, &baseline, &done))?;
    Ok(done)
}

/// A phase's time of a run.
fn phase(r: &RunRow, j: usize) -> f64 {
    if j < 7 {
        r.t[j]
    } else {
        r.assembly[j - 7]
    }
}

/// A variant's runs that finished.
fn ok<'a>(runs: &'a [RunRow], name: &str) -> Vec<&'a RunRow> {
    runs.iter().filter(|r| r.series == name && !r.status.starts_with("failed")).collect()
}

/// The median of variant `name`'s phase `j`.
fn phase_median(runs: &[RunRow], name: &str, j: usize) -> f64 {
    median(&ok(runs, name).iter().map(|r| phase(r, j)).collect::<Vec<_>>())
}

/// The median over rounds of (variant's total) / (baseline's total) in the
/// same round.
fn paired_ratio(runs: &[RunRow], name: &str, baseline: &str, j: usize) -> f64 {
    let base = ok(runs, baseline);
    let r: Vec<f64> =
        ok(runs, name).iter().filter_map(|a| base.iter().find(|b| b.level == a.level).map(|b| phase(a, j) / phase(b, j))).collect();
    median(&r)
}

fn report(title: &str, file: &Path, b: &RawBench, exes: &[PathBuf], baseline: &str, runs: &[RunRow]) -> String {
    let mut s = format!(
        "# {title}\n\nStudy file `{}`: `{}` on {} rank(s), {} run(s) per variant, the variants interleaved round by round. Times are wall-clock seconds, the maximum over ranks (FE, glue, EFG and matrix are the assemble phase's parts); each cell is the median over the variant's runs (every run is in `results.csv`: its `series` is the variant, its `level` the round).\n\n",
        file.display(),
        b.scene,
        b.ranks,
        b.repeat
    );
    s += "| variant | runs | DOF | iterations |";
    for (p, _) in PHASES {
        s += &format!(" {p} |");
    }
    s += " peak RSS / rank | L² rel |\n|---|---|---|---|";
    s += &"---|".repeat(PHASES.len() + 2);
    s += "\n";
    for v in &b.variant {
        let mine = ok(runs, &v.name);
        let med = |f: &dyn Fn(&RunRow) -> f64| median(&mine.iter().map(|r| f(r)).collect::<Vec<_>>());
        s += &format!("| {} | {}/{} | {:.0} | {} |", v.name, mine.len(), b.repeat, med(&|r| r.dofs), iterations(&mine));
        for (_, j) in PHASES {
            s += &format!(" {} |", secs(phase_median(runs, &v.name, j)));
        }
        s += &format!(" {:.0} MiB | {:.4e} |\n", med(&|r| r.rss) / (1u64 << 20) as f64, med(&|r| r.l2_relative));
    }
    s += &format!("\n## Against the baseline, \"{baseline}\"\n\n| variant | total: ratio of medians | total: median of paired ratios | solve: ratio of medians | total: range | spread (max − min) / median |\n|---|---|---|---|---|---|\n");
    for v in &b.variant {
        let mine = ok(runs, &v.name);
        let totals: Vec<f64> = mine.iter().map(|r| r.t[6]).collect();
        let (lo, hi) = totals.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), &t| (a.min(t), z.max(t)));
        let m = median(&totals);
        s += &format!(
            "| {} | {:.2}× | {:.2}× | {:.2}× | {}–{} s | {:.0} % |\n",
            v.name,
            m / phase_median(runs, baseline, 6),
            paired_ratio(runs, &v.name, baseline, 6),
            phase_median(runs, &v.name, 4) / phase_median(runs, baseline, 4),
            secs(lo),
            secs(hi),
            100.0 * (hi - lo) / m
        );
    }
    s += "\nVariants:\n\n";
    for (v, exe) in b.variant.iter().zip(exes) {
        let set = if v.set.is_empty() {
            "the scene as it is".to_string()
        } else {
            v.set.iter().map(|x| format!("`--set '{x}'`")).collect::<Vec<_>>().join(" ")
        };
        s += &format!("- **{}**: {set}; binary `{}`\n", v.name, exe.display());
    }
    let failed: Vec<&RunRow> = runs.iter().filter(|r| r.status.starts_with("failed")).collect();
    if !failed.is_empty() {
        s += "\nFailed runs:\n\n";
        for f in failed {
            s += &format!("- {} round {}: {}\n", f.series, f.level, f.status);
        }
    }
    s + "\nFiles: `results.csv` (every run), `runs/` (each run's output folder).\n"
}

/// Seconds to three significant digits (at least two decimals).
fn secs(t: f64) -> String {
    if !t.is_finite() {
        return "–".into();
    }
    let digits = if t >= 100.0 {
        1
    } else if t >= 1.0 {
        2
    } else {
        3
    };
    format!("{t:.digits$}")
}

/// The iteration count of a variant's runs: one number when they agree,
/// else their range.
fn iterations(runs: &[&RunRow]) -> String {
    let it: Vec<f64> = runs.iter().map(|r| r.iterations).filter(|x| x.is_finite()).collect();
    let (lo, hi) = it.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, z), &t| (a.min(t), z.max(t)));
    match it.len() {
        0 => "–".into(),
        _ if lo == hi => format!("{lo:.0}"),
        _ => format!("{lo:.0}–{hi:.0}"),
    }
}

#[cfg(test)]
mod tests {
    use super::median;

    #[test]
    fn the_median_of_odd_and_even_counts_skips_what_is_not_finite() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[f64::NAN, 5.0]), 5.0);
        assert!(median(&[]).is_nan());
    }
}
