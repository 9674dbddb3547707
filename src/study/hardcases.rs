//! `femfree study hardcases FILE`: the stability suite. Each case is a real
//! run with expectations. It must either stay stable or fail with the
//! expected clear message, never NaN and never a silent wrong answer:
//! - converged, with iterations under a bound;
//! - finite fields;
//! - optionally equal to a MUMPS solve of the same case (the oracle);
//! - optionally an error bound (patch test kept);
//! - optionally the same iterations and error as another case (units
//!   scaled);
//! - or, instead, a failure whose message holds a given text.
//!
//! Output: `results.csv` and `report.md` (case, iterations, error, oracle
//! difference, verdict).
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{make_dir, slug, write_file, StudyError};
use crate::parallel::Ctx;
use crate::summary::Summary;
use crate::{Error, RunArgs};

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSuite {
    title: Option<String>,
    case: Vec<RawCase>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawCase {
    name: String,
    scene: String,
    #[serde(default)]
    set: Vec<String>,
    /// Outer iterations allowed (default 1000).
    max_iterations: Option<usize>,
    /// Relative L² error allowed (scenes with an exact solution).
    max_l2: Option<f64>,
    /// Compare with MUMPS on the whole system (relative displacement).
    oracle: Option<f64>,
    /// The case whose iterations and error this one must repeat.
    same_as: Option<String>,
    /// The run must fail, its message holding this text.
    fails_with: Option<String>,
}

/// One case's outcome (a CSV row).
#[derive(Clone, Debug, serde::Serialize)]
pub struct Outcome {
    #[serde(rename = "case")]
    pub name: String,
    pub iterations: f64,
    /// σ_max/σ_min of the preconditioned operator (Krylov estimate).
    pub condition: f64,
    pub l2_rel: f64,
    pub oracle_diff: f64,
    pub verdict: String,
    pub ok: bool,
}

/// Runs the suite (collective); rank 0 writes its files. Returns the
/// outcomes; the caller fails when one is not ok.
pub fn run(ctx: &Ctx, file: &Path, out: &Path, quiet: bool, petsc: &[String]) -> Result<Vec<Outcome>, Error> {
    let text = std::fs::read_to_string(file).map_err(|e| StudyError::Unreadable { path: file.to_path_buf(), msg: e.to_string() });
    let text = ctx.agree(text.map_err(Error::from))?;
    let suite: RawSuite = ctx.agree(super::parse_study(file, &text).map_err(Error::from))?;
    let base = file.parent().unwrap_or(Path::new("."));
    let runs = out.join("runs");
    make_dir(ctx, &runs)?;
    let mut outcomes: Vec<Outcome> = Vec::new();
    let mut summaries: Vec<(String, Summary)> = Vec::new();
    let t0 = std::time::Instant::now();
    let bar = super::Progress::new(suite.case.len(), ctx.rank == 0 && !quiet);
    for (i, c) in suite.case.iter().enumerate() {
        let runner = Runner { ctx, scene: base.join(&c.scene), case: c, petsc };
        let dir = runs.join(slug(&c.name));
        let res = runner.solve(dir.clone(), &[])?;
        let (mut its, mut l2, mut od, mut cond) = (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
        let mut why: Vec<String> = Vec::new();
        match (&res, &c.fails_with) {
            (Err((kind, _)), Some(want)) if kind == want => {}
            (Err((kind, msg)), Some(want)) => why.push(format!("failed with {kind}, not {want}: {msg}")),
            (Err((_, msg)), None) => why.push(format!("failed: {msg}")),
            (Ok(_), Some(want)) => why.push(format!("ran, but should have failed with `{want}`")),
            (Ok(s), None) => {
                // the outer iterations of a coupled Schur solve, else the KSP's
                (its, cond, l2) = (s.iterations as f64, s.condition_estimate.unwrap_or(f64::NAN), s.l2_relative());
                why.extend(bounds(c, s));
                if let Some(tol) = c.oracle {
                    od = runner.oracle(&dir, &runs.join(format!("{}-mumps", slug(&c.name))), tol, &mut why)?;
                }
                if let Some(other) = &c.same_as {
                    why.extend(same_as(other, s, &summaries));
                }
            }
        }
        if let Ok(s) = &res {
            summaries.push((c.name.clone(), s.clone()));
        }
        let ok = why.is_empty();
        let verdict = if !ok {
            format!("FAILED: {}", why.join("; "))
        } else if c.fails_with.is_some() {
            "clear error".into()
        } else {
            "stable".into()
        };
        if ctx.rank == 0 && !quiet {
            // the cases differ in kind: the mean time per case so far
            let eta = t0.elapsed().as_secs_f64() / (i + 1) as f64 * (suite.case.len() - i - 1) as f64;
            bar.step(i, &format!("{}: {verdict}", c.name), eta);
        }
        outcomes.push(Outcome { name: c.name.clone(), iterations: its, condition: cond, l2_rel: l2, oracle_diff: od, verdict, ok });
    }
    let title = suite.title.clone().unwrap_or_else(|| "Hard cases".into());
    let w = if ctx.rank == 0 { write_report(&title, file, out, &outcomes).map_err(Error::from) } else { Ok(()) };
    ctx.agree(w)?;
    let failed = outcomes.iter().filter(|o| !o.ok).count();
    if failed > 0 {
        return Err(Error::from(StudyError::CasesFailed { failed, total: outcomes.len(), report: out.join("report.md") }));
    }
    Ok(outcomes)
}

/// Runs one case's scene (collective): its summary, or the kind and message
/// of an error every rank agreed on.
struct Runner<'a> {
    ctx: &'a Ctx,
    scene: PathBuf,
    case: &'a RawCase,
    petsc: &'a [String],
}

type Ran = Result<Summary, (String, String)>;

impl Runner<'_> {
    fn solve(&self, dir: PathBuf, extra: &[String]) -> Result<Ran, Error> {
        if self.ctx.rank == 0 && dir.exists() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        let mut set = self.case.set.clone();
        set.extend_from_slice(extra);
        let args =
            RunArgs { scene: Some(self.scene.clone()), out: Some(dir), set, quiet: true, petsc: self.petsc.to_vec(), max_memory: None };
        match crate::run(self.ctx, &args) {
            Ok(s) => Ok(Ok(s)),
            Err(e) if e.is_collective() => Ok(Err((e.kind(), e.to_string()))),
            Err(e) => Err(e),
        }
    }

    /// The same case by MUMPS: the relative displacement difference.
    fn oracle(&self, dir: &Path, odir: &Path, tol: f64, why: &mut Vec<String>) -> Result<f64, Error> {
        let ctx = self.ctx;
        match self.solve(odir.to_path_buf(), &["solver.preset=\"direct\"".to_string()])? {
            Ok(_) => {
                let d = if ctx.rank == 0 {
                    crate::displacement_difference(dir, odir, false).map(|d| d.0).map_err(Error::from)
                } else {
                    Ok(0.0)
                };
                let od = ctx.max(ctx.agree(d)?);
                if od.is_nan() || od > tol {
                    why.push(format!("differs from MUMPS by {od:.2e} > {tol:e}"));
                }
                Ok(od)
            }
            Err((_, msg)) => {
                why.push(format!("the MUMPS oracle failed: {msg}"));
                Ok(f64::NAN)
            }
        }
    }
}

/// What a run that should stay stable broke: finiteness, the iteration and
/// error bounds.
fn bounds(c: &RawCase, s: &Summary) -> Vec<String> {
    let mut why = Vec::new();
    let (its, l2) = (s.iterations as f64, s.l2_relative());
    if !(s.norms.displacement_l2.is_finite() && s.norms.displacement_max.is_finite()) {
        why.push("non-finite displacement".into());
    }
    if its > c.max_iterations.unwrap_or(1000) as f64 {
        why.push(format!("{its} iterations > {}", c.max_iterations.unwrap_or(1000)));
    }
    if let Some(m) = c.max_l2 {
        if l2.is_nan() || l2 > m {
            why.push(format!("L² error {l2:.3e} > {m:e}"));
        }
    }
    why
}

/// A case that must match an earlier one (`same_as`): iterations within 2,
/// L² error to 1e-6.
fn same_as(other: &str, s: &Summary, earlier: &[(String, Summary)]) -> Vec<String> {
    let (its, l2) = (s.iterations as f64, s.l2_relative());
    let Some((_, o)) = earlier.iter().find(|(n, _)| n == other) else {
        return vec![format!("same_as = `{other}`: no earlier case of that name")];
    };
    let (oi, ol2) = (o.iterations as f64, o.l2_relative());
    let mut why = Vec::new();
    if (oi - its).abs() > 2.0 {
        why.push(format!("{its} iterations against {oi} for `{other}`"));
    }
    let d = (l2 - ol2).abs();
    if d.is_nan() || d > 1e-6 * ol2.abs() {
        why.push(format!("L² error {l2:.6e} against {ol2:.6e} for `{other}`"));
    }
    why
}

/// results.csv and report.md (rank 0).
fn write_report(title: &str, file: &Path, out: &Path, outcomes: &[Outcome]) -> Result<(), StudyError> {
    let mut md = format!(
        "# {title}\n\nSuite `{}`: {} of {} cases pass. Each case stays stable (converged, iterations bounded, finite, equal to MUMPS where an oracle is asked for, error bounded where given) or fails with the expected kind of error.\n\nThe condition column is σ_max/σ_min of the preconditioned operator, estimated by the outer Krylov solver.\n\n| case | iterations | condition | L² rel | vs MUMPS | verdict |\n|---|---|---|---|---|---|\n",
        file.display(),
        outcomes.iter().filter(|o| o.ok).count(),
        outcomes.len()
    );
    let f = |x: f64| if x.is_nan() { "–".to_string() } else { format!("{x:.3e}") };
    for o in outcomes {
        let its = if o.iterations.is_nan() { "–".to_string() } else { format!("{}", o.iterations) };
        md += &format!("| {} | {its} | {} | {} | {} | {} |\n", o.name, f(o.condition), f(o.l2_rel), f(o.oracle_diff), o.verdict);
    }
    write_file(&out.join("results.csv"), super::csv_table(outcomes))?;
    write_file(&out.join("report.md"), &md)
}
