//! `femfree study convergence FILE --out DIR`: what accuracy costs in time.
//!
//! A study file names series (a scene and its `--set` overrides, written with
//! `{…}` expressions in the refinement level k) and the levels to run. Every
//! run is a real solve, in this MPI job, one after the other; each writes its
//! own output folder under `DIR/runs/`. Then rank 0 writes
//!
//! - `DIR/results.csv`: one row per run, every parameter and every figure;
//! - `DIR/report.md`: the table, the observed rates per series, the Pareto
//!   front of error against time, and the cheapest run reaching each target;
//! - `DIR/error_vs_dofs.svg`, `DIR/error_vs_time.svg`, and each as `.png`.
//!
//! A run whose folder already holds its `summary.json` and the same
//! parameters (`params.json`) is not redone: an interrupted study resumes.
pub mod bench;
pub mod hardcases;
pub mod infsup;
pub mod plot;
pub mod scaling;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Value};

use crate::parallel::Ctx;
use crate::summary::{ErrorNorms, Summary};
use crate::{Error, RunArgs};

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum StudyError {
    #[error("cannot read the study file {path}: {msg}")]
    Unreadable { path: PathBuf, msg: String },
    #[error("{path}: {msg}; see configs/studies/README.md")]
    Invalid { path: PathBuf, msg: String },
    #[error("study {path}, line {line}: {msg}; see configs/studies/README.md")]
    Syntax { path: PathBuf, line: usize, msg: String },
    #[error("{path}: series `{series}`, set `{set}`: {msg}")]
    Expression { path: PathBuf, series: String, set: String, msg: String },
    #[error("cannot write {path}: {msg}")]
    Write { path: PathBuf, msg: String },
    #[error("{failed} of {total} hard cases failed; see {report}")]
    CasesFailed { failed: usize, total: usize, report: PathBuf },
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStudy {
    title: Option<String>,
    levels: Vec<f64>,
    /// Target relative L² errors for the "cheapest run" table (default: the
    /// decades the runs span).
    targets: Option<Vec<f64>>,
    /// The inf-sup study's eigensolver (default `auto`).
    method: Option<infsup::Method>,
    series: Vec<RawSeries>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSeries {
    label: String,
    /// Scene file, relative to the study file.
    scene: String,
    #[serde(default)]
    set: Vec<String>,
    /// Top-level tables removed from the scene before `set` applies (e.g.
    /// `["meshfree", "coupling"]` turns a coupled scene into plain FE).
    #[serde(default)]
    remove: Vec<String>,
}

/// One run's figures (a CSV row).
#[derive(Clone, Debug)]
pub struct Row {
    pub series: String,
    pub level: f64,
    pub set: String,
    pub dim: f64,
    pub dofs: f64,
    pub dofs_fe: f64,
    pub dofs_mf: f64,
    pub dofs_lm: f64,
    pub iterations: f64,
    /// σ_max/σ_min of the preconditioned operator (Krylov estimate).
    pub condition: f64,
    pub l2_rel: f64,
    pub h1_rel: f64,
    pub l2_fe_rel: f64,
    pub l2_mf_rel: f64,
    pub t: [f64; 7],
    pub rss: f64,
    pub status: String,
}

/// Evaluates `{…}` in a `--set` template: an expression in k, e.g.
/// `{16*k}`, `{0.0625/k}`, `{1/(20*k+1)}`, `{1e-3*k^2}`, by fasteval: f64
/// throughout and the fastest of the parsers measured (README "Crates").
fn expand(template: &str, k: f64) -> Result<String, String> {
    let mut out = String::new();
    let mut rest = template;
    while let Some(i) = rest.find('{') {
        out += &rest[..i];
        let j = rest[i..].find('}').ok_or("an unclosed `{`")? + i;
        let v = eval_in_k(&rest[i + 1..j], k)?;
        out += &if v.fract() == 0.0 && v.abs() < 1e15 { format!("{}", v as i64) } else { format!("{v:?}") };
        rest = &rest[j + 1..];
    }
    Ok(out + rest)
}

/// One expression in k: finite, or an error naming the expression.
fn eval_in_k(text: &str, k: f64) -> Result<f64, String> {
    if let Some(p) = crate::expr::glued_number(text) {
        return Err(format!("`{text}`: a number glued to `{}` at position {p}; write `*` between them", &text[p..p + 1]));
    }
    let mut vars = |name: &str, _: Vec<f64>| (name == "k").then_some(k);
    match fasteval::ez_eval(text, &mut vars) {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(format!("`{text}` is {v} at k = {k}")),
        Err(fasteval::Error::Undefined(name)) => Err(format!("`{text}`: unknown `{name}` (the only variable is k)")),
        Err(e) => Err(format!("`{text}`: {e:?}")),
    }
}

fn row_of(series: &str, level: f64, set: &[String], s: Option<&Summary>, status: String) -> Row {
    let n = |f: fn(&Summary) -> f64| s.map_or(f64::NAN, f);
    let side = |f: fn(&crate::summary::CouplingFigures) -> Option<ErrorNorms>| {
        s.and_then(|s| s.coupling.as_ref()).and_then(f).map_or(f64::NAN, |e| e.l2_relative)
    };
    Row {
        series: series.to_string(),
        level,
        set: set.join(" "),
        dim: n(|s| s.dim as f64),
        dofs: n(|s| s.dofs.total as f64),
        dofs_fe: n(|s| s.dofs.fe as f64),
        dofs_mf: n(|s| s.dofs.mf as f64),
        dofs_lm: n(|s| s.dofs.lm as f64),
        iterations: n(|s| s.iterations as f64),
        condition: n(|s| s.condition_estimate.unwrap_or(f64::NAN)),
        l2_rel: n(|s| s.l2_relative()),
        h1_rel: n(|s| s.error.map_or(f64::NAN, |e| e.h1_relative)),
        l2_fe_rel: side(|c| c.error_fe),
        l2_mf_rel: side(|c| c.error_mf),
        t: s.map_or([f64::NAN; 7], |s| s.time_s.columns()),
        rss: n(|s| s.memory.peak_rss_bytes_max),
        status,
    }
}

/// Writes `text` to `path` through a temporary name.
fn write_file(path: &Path, text: impl AsRef<[u8]>) -> Result<(), StudyError> {
    let tmp = path.with_extension(format!("{}.part", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| StudyError::Write { path: path.to_path_buf(), msg: e.to_string() })
}

/// Writes a plot as `NAME.svg` and, rasterised, `NAME.png` (`path` names
/// the SVG).
fn write_plot(path: &Path, svg: &str) -> Result<(), StudyError> {
    write_file(path, svg)?;
    let png = path.with_extension("png");
    let bytes = plot::png(svg).map_err(|e| StudyError::Write { path: png.clone(), msg: e.to_string() })?;
    write_file(&png, bytes)
}

type Plan = Vec<(String, f64, PathBuf, Vec<String>)>;

/// Reads a study file and expands every run's overrides, before any solve
/// (collective: every rank reads it).
fn plan(ctx: &Ctx, file: &Path) -> Result<(RawStudy, Plan), Error> {
    let text = std::fs::read_to_string(file).map_err(|e| StudyError::Unreadable { path: file.to_path_buf(), msg: e.to_string() });
    let text = ctx.agree(text.map_err(Error::from))?;
    let invalid = |msg: String| StudyError::Invalid { path: file.to_path_buf(), msg };
    let st: RawStudy = ctx.agree(parse_study(file, &text).map_err(Error::from))?;
    let bad = if st.levels.is_empty() || st.levels.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
        Some(format!("levels = {:?}: give one or more positive refinement levels", st.levels))
    } else if st.series.is_empty() {
        Some("no [[series]]: give at least one scene to run".into())
    } else {
        None
    };
    ctx.agree(bad.map_or(Ok(()), |m| Err(Error::from(invalid(m)))))?;
    let base = file.parent().unwrap_or(Path::new("."));
    let mut plan = Vec::new();
    for s in &st.series {
        let scene = base.join(&s.scene);
        for &k in &st.levels {
            // the tables go first: a series may drop one and set keys of it anew
            let mut sets: Vec<String> = s.remove.iter().map(|r| format!("!{r}")).collect();
            for t in &s.set {
                let e = expand(t, k).map_err(|msg| StudyError::Expression {
                    path: file.to_path_buf(),
                    series: s.label.clone(),
                    set: t.clone(),
                    msg,
                });
                sets.push(ctx.agree(e.map_err(Error::from))?);
            }
            plan.push((s.label.clone(), k, scene.clone(), sets));
        }
    }
    // every run's scene must load before any solve: a run that cannot
    // start ends the study here, with its error
    for (label, k, scene, sets) in &plan {
        let r = crate::scene::load(scene, sets).map(|_| ()).map_err(|e| Error::from(invalid(format!("series `{label}`, k = {k}: {e}"))));
        ctx.agree(r)?;
    }
    Ok((st, plan))
}

/// A series label as a file name: letters, digits, `-` and `.` kept, the
/// rest `_`.
fn slug(label: &str) -> String {
    label.chars().map(|c| if c.is_alphanumeric() || c == '-' || c == '.' { c } else { '_' }).collect()
}

/// The progress of a study on rank 0: an indicatif bar on a terminal,
/// else one line per finished run (logs and CI). The ETA is ours ([`eta`]:
/// each series' own cost growth), not indicatif's linear one.
pub(super) struct Progress {
    bar: Option<indicatif::ProgressBar>,
}

impl Progress {
    pub(super) fn new(n: usize, on: bool) -> Progress {
        let bar = on.then(|| {
            let b = indicatif::ProgressBar::new(n as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template("study: [{bar:24}] {pos}/{len} {msg}")
                    .expect("a valid template")
                    .progress_chars("#>-"),
            );
            b
        });
        Progress { bar }
    }

    /// Run i (from 0) of the study finished: `what` it gave; `eta` seconds left.
    pub(super) fn step(&self, i: usize, what: &str, eta: f64) {
        let Some(b) = &self.bar else { return };
        b.set_position(i as u64 + 1);
        let elapsed = b.elapsed().as_secs_f64();
        if b.is_hidden() {
            eprintln!("study: {}/{} {what}; elapsed {elapsed:.0} s, ETA {eta:.0} s", i + 1, b.length().unwrap_or(0));
        } else {
            b.println(format!("study: {what}"));
            b.set_message(format!("elapsed {elapsed:.0} s, ETA {eta:.0} s"));
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// The time left in a sweep. Each run left is predicted from its own series
/// by the power law in k through that series' last two finished runs (the
/// cost of a refinement sweep grows with k); from its one finished run; or,
/// with none, from the mean of all finished runs. `done`: (series, k,
/// seconds) of the runs solved so far (not resumed ones).
pub(super) fn eta(done: &[(String, f64, f64)], left: &[(String, f64)]) -> f64 {
    let mean = if done.is_empty() { 0.0 } else { done.iter().map(|d| d.2).sum::<f64>() / done.len() as f64 };
    left.iter()
        .map(|(series, k)| {
            let mine: Vec<&(String, f64, f64)> = done.iter().filter(|d| &d.0 == series).collect();
            match mine[..] {
                [.., a, b] if b.1 > a.1 && a.1 > 0.0 && a.2 > 0.0 && b.2 > 0.0 => {
                    let p = (b.2 / a.2).ln() / (b.1 / a.1).ln();
                    b.2 * (k / b.1).powf(p.clamp(0.0, 6.0))
                }
                [.., b] => b.2,
                [] => mean,
            }
        })
        .sum()
}

/// Runs the study (collective); rank 0 writes its files.
pub fn convergence(ctx: &Ctx, file: &Path, out: &Path, quiet: bool, petsc: &[String]) -> Result<Vec<Row>, Error> {
    let (st, plan) = plan(ctx, file)?;
    let runs_dir = out.join("runs");
    make_dir(ctx, &runs_dir)?;
    let bar = Progress::new(plan.len(), ctx.rank == 0 && !quiet);
    let (mut rows, mut timed) = (Vec::new(), Vec::new());
    for (i, (label, k, scene, sets)) in plan.iter().enumerate() {
        let dir = runs_dir.join(format!("{}-k{k}", slug(label)));
        let params = json!({ "scene": scene, "set": sets });
        let done = std::fs::read_to_string(dir.join("params.json")).ok().and_then(|t| serde_json::from_str::<Value>(&t).ok())
            == Some(params.clone())
            && dir.join("summary.json").exists();
        // rank 0 decides, so that all ranks take the same branch
        let done = ctx.sum(if ctx.rank == 0 && done { 1.0 } else { 0.0 }) > 0.0;
        let t_run = Instant::now();
        let (summary, status) = if done {
            (Summary::read(&dir).ok(), "resumed".to_string())
        } else {
            if ctx.rank == 0 && dir.exists() {
                let _ = std::fs::remove_dir_all(&dir);
            }
            let args = RunArgs {
                scene: Some(scene.clone()),
                out: Some(dir.clone()),
                set: sets.clone(),
                quiet: true,
                petsc: petsc.to_vec(),
                max_memory: None,
            };
            match crate::run(ctx, &args) {
                Ok(s) => {
                    if ctx.rank == 0 {
                        ctx_write(&dir.join("params.json"), &serde_json::to_string_pretty(&params).expect("json"))?;
                    }
                    timed.push((label.clone(), *k, t_run.elapsed().as_secs_f64()));
                    (Some(s), "ok".to_string())
                }
                // a diverged solve is a result of the study, recorded; a run
                // that cannot start (a missing or invalid scene) ends it
                Err(e) if e.kind() == "solve.Diverged" => (None, format!("failed: {e}")),
                Err(e) => return Err(e),
            }
        };
        let row = row_of(label, *k, sets, summary.as_ref(), status);
        if ctx.rank == 0 && !quiet {
            let left: Vec<(String, f64)> = plan[i + 1..].iter().map(|p| (p.0.clone(), p.1)).collect();
            let eta = eta(&timed, &left);
            let what = format!("{label} k={k}: {:.0} DOF, L² {:.3e}, {:.2} s ({})", row.dofs, row.l2_rel, row.t[6], row.status);
            bar.step(i, &what, eta);
        }
        rows.push(row);
    }
    if ctx.rank == 0 {
        let title = st.title.clone().unwrap_or_else(|| "Accuracy against time".into());
        let w = (|| -> Result<(), StudyError> {
            write_file(&out.join("results.csv"), csv(&rows))?;
            write_file(&out.join("report.md"), report(&title, file, &rows, st.targets.as_deref()))?;
            let (by_dofs, by_time) = plots(&title, &rows);
            write_plot(&out.join("error_vs_dofs.svg"), &by_dofs)?;
            if rows.iter().any(|r| r.condition.is_finite()) {
                write_plot(&out.join("condition_vs_dofs.svg"), &condition_plot(&title, &rows))?;
            }
            write_plot(&out.join("error_vs_time.svg"), &by_time)
        })();
        ctx.agree(w.map_err(Error::from))?;
    } else {
        ctx.agree(Ok(()))?;
    }
    Ok(rows)
}

/// One inf-sup test (a CSV row).
#[derive(Clone, Debug)]
pub struct InfSupRow {
    pub series: String,
    pub level: f64,
    pub set: String,
    pub r: infsup::InfSup,
    pub seconds: f64,
    pub status: String,
}

/// `femfree study infsup`: β_h for every run of the plan (computed on rank
/// 0, dense), then results.csv, report.md and beta_vs_h.svg. Finished tests
/// (`runs/<series>-k<level>.json` with the same parameters) are reused.
pub fn infsup(ctx: &Ctx, file: &Path, out: &Path, quiet: bool) -> Result<Vec<InfSupRow>, Error> {
    let (st, plan) = plan(ctx, file)?;
    let runs_dir = out.join("runs");
    make_dir(ctx, &runs_dir)?;
    let bar = Progress::new(plan.len(), ctx.rank == 0 && !quiet);
    let (mut rows, mut timed) = (Vec::new(), Vec::new());
    let method = st.method.unwrap_or(infsup::Method::Auto);
    for (i, (label, k, scene_path, sets)) in plan.iter().enumerate() {
        let file_json = runs_dir.join(format!("{}-k{k}.json", slug(label)));
        let params = json!({ "scene": scene_path, "set": sets, "method": method });
        let r = if ctx.rank == 0 {
            let t = Instant::now();
            let old = std::fs::read_to_string(&file_json).ok().and_then(|t| serde_json::from_str::<Value>(&t).ok());
            // a record with the same parameters that still reads is reused
            let done = old.filter(|o| o["params"] == params).and_then(|o| {
                let r: infsup::InfSup = serde_json::from_value(o["result"].clone()).ok()?;
                Some((r, o["seconds"].as_f64()?))
            });
            match done {
                Some((r, secs)) => Ok((r, secs, "resumed".to_string())),
                None => (|| {
                    let scene = crate::scene::load(scene_path, sets)?;
                    if scene.coupling.is_none() {
                        return Err(Error::from(StudyError::Invalid {
                            path: file.to_path_buf(),
                            msg: format!("series `{label}`: the inf-sup test needs a coupled scene ([mesh], [meshfree] and [coupling])"),
                        }));
                    }
                    let r = match infsup::compute(&scene, method) {
                        Ok(r) => r,
                        // a degenerate Gram or an unconverged eigensolver is a
                        // result of the study: recorded (not kept for resuming)
                        Err(Error::InfSup(e)) => return Ok((infsup::InfSup::failed(), t.elapsed().as_secs_f64(), format!("failed: {e}"))),
                        Err(e) => return Err(e),
                    };
                    let secs = t.elapsed().as_secs_f64();
                    let rec = json!({ "params": params, "result": r, "seconds": secs });
                    ctx_write(&file_json, &serde_json::to_string_pretty(&rec).expect("json"))?;
                    Ok((r, secs, "ok".to_string()))
                })(),
            }
        } else {
            Ok((infsup::InfSup::default(), 0.0, String::new()))
        };
        let (r, seconds, status) = ctx.agree(r)?;
        if status == "ok" {
            timed.push((label.clone(), *k, seconds));
        }
        if ctx.rank == 0 && !quiet {
            let left: Vec<(String, f64)> = plan[i + 1..].iter().map(|p| (p.0.clone(), p.1)).collect();
            let eta = eta(&timed, &left);
            let what = format!(
                "{label} k={k}: {} multipliers, β {:.4}, β_dual {:.4}, β_L² {:.4}, β_coll {:.4}, β_mf {:.4}, {seconds:.2} s ({status})",
                r.n_lm, r.beta, r.beta_dual, r.beta_l2, r.beta_collocation, r.beta_meshfree
            );
            bar.step(i, &what, eta);
        }
        rows.push(InfSupRow { series: label.clone(), level: *k, set: sets.join(" "), r, seconds, status });
    }
    let w = if ctx.rank == 0 {
        let title = st.title.clone().unwrap_or_else(|| "The discrete inf-sup constant".into());
        (|| -> Result<(), StudyError> {
            write_file(&out.join("results.csv"), infsup_csv(&rows))?;
            write_file(&out.join("report.md"), infsup_report(&title, file, &rows))?;
            write_plot(&out.join("beta_vs_h.svg"), &infsup_plot(&title, &rows))
        })()
        .map_err(Error::from)
    } else {
        Ok(())
    };
    ctx.agree(w)?;
    Ok(rows)
}

/// One row of an inf-sup study's results.csv.
#[derive(serde::Serialize)]
struct InfSupRecord<'a> {
    series: &'a str,
    level: f64,
    set: &'a str,
    h: f64,
    delta: f64,
    delta_over_h: f64,
    n_fe: usize,
    n_mf: usize,
    n_lm: usize,
    n_lm_mf: usize,
    method: &'a str,
    beta: f64,
    kappa: f64,
    beta_l2: f64,
    beta_collocation: f64,
    beta_meshfree: f64,
    beta_fe_half: f64,
    beta_meshfree_fe_half: f64,
    beta_dual: f64,
    iterations: usize,
    seconds: f64,
    status: &'a str,
}

fn infsup_csv(rows: &[InfSupRow]) -> String {
    csv_table(rows.iter().map(|r| {
        let x = &r.r;
        InfSupRecord {
            series: &r.series,
            level: r.level,
            set: &r.set,
            h: x.h,
            delta: x.delta,
            delta_over_h: x.delta / x.h,
            n_fe: x.n_fe,
            n_mf: x.n_mf,
            n_lm: x.n_lm,
            n_lm_mf: x.n_lm_mf,
            method: &x.method,
            beta: x.beta,
            kappa: x.kappa,
            beta_l2: x.beta_l2,
            beta_collocation: x.beta_collocation,
            beta_meshfree: x.beta_meshfree,
            beta_fe_half: x.beta_fe_half,
            beta_meshfree_fe_half: x.beta_meshfree_fe_half,
            beta_dual: x.beta_dual,
            iterations: x.iterations,
            seconds: r.seconds,
            status: &r.status,
        }
    }))
}

/// Least-squares slope of log y against log x.
pub fn loglog_slope(p: &[(f64, f64)]) -> f64 {
    let q: Vec<(f64, f64)> = p.iter().filter(|(x, y)| *x > 0.0 && *y > 0.0).map(|(x, y)| (x.ln(), y.ln())).collect();
    let n = q.len() as f64;
    if q.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = (q.iter().map(|p| p.0).sum::<f64>() / n, q.iter().map(|p| p.1).sum::<f64>() / n);
    let sxy: f64 = q.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = q.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

/// The couplings of the inf-sup study: label and field.
type Field = fn(&infsup::InfSup) -> f64;
const INFSUP_VARIANTS: [(&str, Field); 7] = [
    ("paper", |x| x.beta),
    ("L²", |x| x.beta_l2),
    ("collocation", |x| x.beta_collocation),
    ("meshfree side", |x| x.beta_meshfree),
    ("paper, FE half", |x| x.beta_fe_half),
    ("meshfree side, FE half", |x| x.beta_meshfree_fe_half),
    ("dual", |x| x.beta_dual),
];

fn infsup_report(title: &str, file: &Path, rows: &[InfSupRow]) -> String {
    let mut s = format!(
        "# {title}\n\nStudy file `{}`; {} tests. β_h = √σ_min of B X_V⁻¹ Bᵀ m = σ X_M m (method.md §5), one displacement component, dense or by Lanczos (column \"how\"; steps in brackets). \"paper\": the multipliers of the FE basis on Ξ in the (H¹(Ξ))' norm; κ = σ_max/σ_min, the condition number of the Schur complement preconditioned by X_M; \"L²\": the same in the L² norm; \"collocation\": u_I = u_II pointwise at the multiplier nodes; \"meshfree side\": multipliers from the MLS shape functions of the particles in Ξ (λ_mf of them); \"FE half\": the sup over the FE space alone, the constraint the coarse side must carry; \"dual\": the dual multipliers μ_s = (d + 2) ψ_s − 1 (`coupling.transfer = \"dual\"`, M diagonal), (H¹(Ξ))' norm.\n\n",
        file.display(),
        rows.len()
    );
    s += "| series | k | h | δ/h | FE / MLS / λ / λ_mf | β paper | κ | β L² | β collocation | β meshfree side | β paper, FE half | β meshfree side, FE half | β dual | how | s |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for r in rows {
        let x = &r.r;
        let how = if x.iterations > 0 { format!("{} ({})", x.method, x.iterations) } else { x.method.clone() };
        s += &format!(
            "| {} | {} | {:.4} | {:.3} | {} / {} / {} / {} | {:.4} | {:.2} | {:.4} | {:.4} | {:.4} | {:.4} | {:.2e} | {:.4} | {how} | {:.2} |\n",
            r.series,
            r.level,
            x.h,
            x.delta / x.h,
            x.n_fe,
            x.n_mf,
            x.n_lm,
            x.n_lm_mf,
            x.beta,
            x.kappa,
            x.beta_l2,
            x.beta_collocation,
            x.beta_meshfree,
            x.beta_fe_half,
            x.beta_meshfree_fe_half,
            x.beta_dual,
            r.seconds
        );
    }
    s += "\n## Slopes of log β against log h (0: flat, 1: β ∝ h)\n\n| series | paper | L² | collocation | meshfree side | paper, FE half | meshfree side, FE half | dual | paper β min / max |\n|---|---|---|---|---|---|---|---|---|\n";
    for n in series_names(rows.iter().map(|r| &r.series)) {
        let sel: Vec<&InfSupRow> = rows.iter().filter(|r| r.series == n).collect();
        let sl = |f: fn(&infsup::InfSup) -> f64| loglog_slope(&sel.iter().map(|r| (r.r.h, f(&r.r))).collect::<Vec<_>>());
        let (lo, hi) = sel.iter().fold((f64::INFINITY, 0.0f64), |(a, b), r| (a.min(r.r.beta), b.max(r.r.beta)));
        let slopes: Vec<String> = INFSUP_VARIANTS.iter().map(|(_, f)| format!("{:.2}", sl(*f))).collect();
        s += &format!("| {n} | {} | {lo:.4} / {hi:.4} |\n", slopes.join(" | "));
    }
    s += "\nPlot: `beta_vs_h.svg` and `.png`. Every figure: `results.csv`.\n";
    s
}

fn infsup_plot(title: &str, rows: &[InfSupRow]) -> String {
    let names = series_names(rows.iter().map(|r| &r.series));
    let labels: Vec<String> = names.iter().flat_map(|n| INFSUP_VARIANTS.iter().map(move |(v, _)| format!("{n}: {v}"))).collect();
    let mut series = Vec::new();
    for (i, n) in names.iter().enumerate() {
        let sel: Vec<&InfSupRow> = rows.iter().filter(|r| &r.series == n).collect();
        for (j, (_, f)) in INFSUP_VARIANTS.iter().enumerate() {
            series.push(plot::Series {
                label: &labels[INFSUP_VARIANTS.len() * i + j],
                points: sel.iter().map(|r| (r.r.h, f(&r.r))).collect(),
                // colour by coupling, line style by series
                style: Some((j, i)),
            });
        }
    }
    plot::loglog(title, "mesh size h on Ξ", "β_h", &series, &[])
}

fn ctx_write(path: &Path, text: &str) -> Result<(), Error> {
    write_file(path, text).map_err(Error::from)
}

/// A CSV table of serde records (csv crate): strings quoted, numbers not.
pub(super) fn csv_table<R: serde::Serialize>(records: impl IntoIterator<Item = R>) -> String {
    let mut w = ::csv::WriterBuilder::new().quote_style(::csv::QuoteStyle::NonNumeric).from_writer(Vec::new());
    for r in records {
        w.serialize(r).expect("a study record serialises");
    }
    String::from_utf8(w.into_inner().expect("in memory")).expect("utf-8")
}

/// One row of a convergence study's results.csv.
#[derive(serde::Serialize)]
struct RowRecord<'a> {
    series: &'a str,
    level: f64,
    set: &'a str,
    dim: f64,
    dofs: f64,
    dofs_fe: f64,
    dofs_mf: f64,
    dofs_lm: f64,
    iterations: f64,
    condition: f64,
    l2_rel: f64,
    h1_rel: f64,
    l2_fe_rel: f64,
    l2_mf_rel: f64,
    t_mesh: f64,
    t_partition: f64,
    t_assemble: f64,
    t_setup: f64,
    t_solve: f64,
    t_output: f64,
    t_total: f64,
    peak_rss_bytes: f64,
    status: &'a str,
    pareto: bool,
}

fn csv(rows: &[Row]) -> String {
    let front = pareto(rows);
    csv_table(rows.iter().enumerate().map(|(i, r)| {
        let [t_mesh, t_partition, t_assemble, t_setup, t_solve, t_output, t_total] = r.t;
        RowRecord {
            series: &r.series,
            level: r.level,
            set: &r.set,
            dim: r.dim,
            dofs: r.dofs,
            dofs_fe: r.dofs_fe,
            dofs_mf: r.dofs_mf,
            dofs_lm: r.dofs_lm,
            iterations: r.iterations,
            condition: r.condition,
            l2_rel: r.l2_rel,
            h1_rel: r.h1_rel,
            l2_fe_rel: r.l2_fe_rel,
            l2_mf_rel: r.l2_mf_rel,
            t_mesh,
            t_partition,
            t_assemble,
            t_setup,
            t_solve,
            t_output,
            t_total,
            peak_rss_bytes: r.rss,
            status: &r.status,
            pareto: front.contains(&i),
        }
    }))
}

/// Indices of the runs no other run beats in both error and time.
pub fn pareto(rows: &[Row]) -> Vec<usize> {
    let ok = |r: &Row| r.l2_rel.is_finite() && r.t[6].is_finite();
    (0..rows.len())
        .filter(|&i| ok(&rows[i]))
        .filter(|&i| {
            !rows.iter().any(|o| {
                ok(o) && o.l2_rel <= rows[i].l2_rel && o.t[6] <= rows[i].t[6] && (o.l2_rel < rows[i].l2_rel || o.t[6] < rows[i].t[6])
            })
        })
        .collect()
}

/// Observed L² rates in h between consecutive levels of a series:
/// −d Δlog e / Δlog N.
pub fn rates(rows: &[Row], series: &str) -> Vec<f64> {
    let s: Vec<&Row> = rows.iter().filter(|r| r.series == series && r.l2_rel.is_finite()).collect();
    s.windows(2).map(|w| -w[0].dim * (w[1].l2_rel / w[0].l2_rel).ln() / (w[1].dofs / w[0].dofs).ln()).collect()
}

/// The distinct labels, in order of first appearance.
fn series_names<'a>(labels: impl IntoIterator<Item = &'a String>) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for l in labels {
        if !v.contains(l) {
            v.push(l.clone());
        }
    }
    v
}

/// A study file's TOML, read into `T`: a syntax error or a bad key is one
/// line with the file and the line number.
pub(super) fn parse_study<T: serde::de::DeserializeOwned>(file: &Path, text: &str) -> Result<T, StudyError> {
    toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(0, |s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        let msg = e.message().trim().lines().collect::<Vec<_>>().join("; ");
        StudyError::Syntax { path: file.to_path_buf(), line, msg }
    })
}

/// Makes `dir` on rank 0 (collective: every rank learns the outcome).
fn make_dir(ctx: &Ctx, dir: &Path) -> Result<(), Error> {
    let mk = if ctx.rank == 0 {
        std::fs::create_dir_all(dir).map_err(|e| Error::from(StudyError::Write { path: dir.to_path_buf(), msg: e.to_string() }))
    } else {
        Ok(())
    };
    ctx.agree(mk)
}

fn report(title: &str, file: &Path, rows: &[Row], targets: Option<&[f64]>) -> String {
    let front = pareto(rows);
    let mut s = format!(
        "# {title}\n\nStudy file `{}`; {} runs. Relative errors against the exact solution over the whole domain (coupled runs: the α_I-weighted FE error and the α_II-weighted meshfree error add up, as α_I + α_II = 1); \"L² on Ω_II\" is the meshfree part alone, relative to the exact solution's α_II-weighted norm; times are wall-clock, maximum over ranks. ★ marks the Pareto front (no run is both more accurate and cheaper).\n\n",
        file.display(),
        rows.len()
    );
    let failed: Vec<&Row> = rows.iter().filter(|r| r.status.starts_with("failed")).collect();
    if !failed.is_empty() {
        s += &format!(
            "**{} of {} runs did not converge** (their figures are NaN):

",
            failed.len(),
            rows.len()
        );
        for r in &failed {
            s += &format!(
                "- {} k = {}: {}
",
                r.series, r.level, r.status
            );
        }
        s += "
";
    }
    s += "| series | k | DOF (FE / MLS / λ) | iterations | κ est. | L² rel | H¹ rel | L² on Ω_II | assemble s | solve s | total s | |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for (i, r) in rows.iter().enumerate() {
        s += &format!(
            "| {} | {} | {} ({} / {} / {}) | {} | {} | {:.3e} | {:.3e} | {} | {:.3} | {:.3} | {:.3} | {} |\n",
            r.series,
            r.level,
            r.dofs,
            r.dofs_fe,
            r.dofs_mf,
            r.dofs_lm,
            r.iterations,
            if r.condition.is_finite() { format!("{:.3}", r.condition) } else { "–".into() },
            r.l2_rel,
            r.h1_rel,
            if r.l2_mf_rel.is_finite() { format!("{:.3e}", r.l2_mf_rel) } else { "–".into() },
            r.t[2],
            r.t[3] + r.t[4],
            r.t[6],
            if front.contains(&i) {
                "★"
            } else if r.status.starts_with("failed") {
                &r.status
            } else {
                ""
            }
        );
    }
    s += "\n## Observed L² rates (in h, from DOFs)\n\n| series | rates |\n|---|---|\n";
    for n in series_names(rows.iter().map(|r| &r.series)) {
        let r: Vec<String> = rates(rows, &n).iter().map(|x| format!("{x:.2}")).collect();
        s += &format!("| {n} | {} |\n", r.join(", "));
    }
    if rows.iter().any(|r| r.condition.is_finite()) {
        s += "\n## Condition estimates\n\nκ est. is σ_max/σ_min of the preconditioned operator, from the Krylov solver's Hessenberg (GMRES) or Lanczos (CG) matrix of the solve (KSPComputeExtremeSingularValues): a lower bound on κ that is close when the solve took many iterations. Fitted κ ∝ h^−q, h ∝ DOF^(−1/d):\n\n| series | κ first … last | q |\n|---|---|---|\n";
        for n in series_names(rows.iter().map(|r| &r.series)) {
            let sel: Vec<&Row> = rows.iter().filter(|r| r.series == n && r.condition.is_finite()).collect();
            if let (Some(a), Some(b)) = (sel.first(), sel.last()) {
                let p = loglog_slope(&sel.iter().map(|r| (r.dofs, r.condition)).collect::<Vec<_>>());
                s += &format!("| {n} | {:.3} … {:.3} | {:.2} |\n", a.condition, b.condition, p * a.dim);
            }
        }
    }
    let errs: Vec<f64> = rows.iter().map(|r| r.l2_rel).filter(|e| e.is_finite() && *e > 0.0).collect();
    let targets: Vec<f64> = match targets {
        Some(t) => t.to_vec(),
        None => {
            let (lo, hi) = (errs.iter().copied().fold(f64::INFINITY, f64::min), errs.iter().copied().fold(0.0, f64::max));
            if errs.is_empty() {
                Vec::new()
            } else {
                (lo.log10().ceil() as i32..=hi.log10().floor() as i32).rev().map(|e| 10f64.powi(e)).collect()
            }
        }
    };
    s += "\n## The cheapest run reaching each target error\n\n| target L² rel | run | DOF | total s |\n|---|---|---|---|\n";
    for t in targets {
        let best = rows.iter().filter(|r| r.l2_rel <= t && r.t[6].is_finite()).min_by(|a, b| a.t[6].total_cmp(&b.t[6]));
        s += &match best {
            Some(r) => format!("| {t:.0e} | {} k = {} | {} | {:.3} |\n", r.series, r.level, r.dofs, r.t[6]),
            None => format!("| {t:.0e} | none reaches it | | |\n"),
        };
    }
    s += "\nPlots: `error_vs_dofs` and `error_vs_time` (`.svg`, `.png`); `condition_vs_dofs` when a solver gave estimates. Every figure: `results.csv`.\n";
    s
}

fn plots(title: &str, rows: &[Row]) -> (String, String) {
    let names = series_names(rows.iter().map(|r| &r.series));
    let by = |x: &dyn Fn(&Row) -> f64| -> Vec<plot::Series> {
        names
            .iter()
            .map(|n| plot::Series {
                label: n,
                points: rows.iter().filter(|r| &r.series == n).map(|r| (x(r), r.l2_rel)).collect(),
                style: None,
            })
            .collect()
    };
    let front: Vec<(f64, f64)> = pareto(rows).iter().map(|&i| (rows[i].t[6], rows[i].l2_rel)).collect();
    (
        plot::loglog(title, "degrees of freedom", "relative L² error", &by(&|r| r.dofs), &[]),
        plot::loglog(title, "wall time of the run (s)", "relative L² error", &by(&|r| r.t[6]), &front),
    )
}

fn condition_plot(title: &str, rows: &[Row]) -> String {
    let names = series_names(rows.iter().map(|r| &r.series));
    let series: Vec<plot::Series> = names
        .iter()
        .map(|n| plot::Series {
            label: n,
            points: rows.iter().filter(|r| &r.series == n && r.condition.is_finite()).map(|r| (r.dofs, r.condition)).collect(),
            style: None,
        })
        .filter(|s| !s.points.is_empty())
        .collect();
    plot::loglog(title, "degrees of freedom", "condition estimate σ_max/σ_min", &series, &[])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_templates_are_evaluated_in_k() {
        assert_eq!(expand("mesh.cells=[{16*k},{8*k}]", 2.0).unwrap(), "mesh.cells=[32,16]");
        assert_eq!(expand("meshfree.spacing={0.0625/k}", 4.0).unwrap(), "meshfree.spacing=0.015625");
        assert_eq!(expand("s={1/(20*k+1)}", 1.0).unwrap(), format!("s={:?}", 1.0 / 21.0));
        assert_eq!(expand("a={-2*(k-1)} b={k}", 3.0).unwrap(), "a=-4 b=3");
        assert_eq!(expand("no template", 3.0).unwrap(), "no template");
        // f64 throughout, scientific notation
        assert_eq!(expand("a={1/4} b={1e-3*k}", 2.0).unwrap(), "a=0.25 b=0.002");
        let e = expand("{16*x}", 1.0).unwrap_err();
        assert!(e.contains("`16*x`") && e.contains("x") && e.contains("only variable is k"), "{e}");
        assert!(expand("{(k+1}", 1.0).unwrap_err().contains("`(k+1`"));
        assert!(expand("{2k}", 1.0).unwrap_err().contains("write `*`"));
        assert!(expand("{1/(k-1)}", 1.0).unwrap_err().contains("is inf at k = 1"));
        assert!(expand("{k", 1.0).unwrap_err().contains("unclosed"));
    }

    #[test]
    fn the_eta_follows_each_series_cost_growth() {
        let s = |n: &str| n.to_string();
        // series a: 1 s at k = 1, 4 s at k = 2 (time ∝ k²): k = 4 takes 16 s
        let done = [(s("a"), 1.0, 1.0), (s("a"), 2.0, 4.0), (s("b"), 1.0, 3.0)];
        assert!((eta(&done, &[(s("a"), 4.0)]) - 16.0).abs() < 1e-9);
        // one finished run of its series: that run's time; none: the mean
        assert!((eta(&done, &[(s("b"), 2.0)]) - 3.0).abs() < 1e-9);
        assert!((eta(&done, &[(s("c"), 1.0)]) - 8.0 / 3.0).abs() < 1e-9);
        assert_eq!(eta(&[], &[(s("a"), 1.0)]), 0.0);
    }

    #[test]
    fn the_pareto_front_keeps_the_runs_nothing_beats() {
        let row = |e: f64, t: f64| Row {
            series: "s".into(),
            level: 1.0,
            set: String::new(),
            dim: 2.0,
            dofs: 1.0,
            dofs_fe: 0.0,
            dofs_mf: 0.0,
            dofs_lm: 0.0,
            iterations: 1.0,
            condition: f64::NAN,
            l2_rel: e,
            h1_rel: e,
            l2_fe_rel: f64::NAN,
            l2_mf_rel: f64::NAN,
            t: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, t],
            rss: 0.0,
            status: "ok".into(),
        };
        let rows = vec![row(1e-2, 1.0), row(1e-3, 2.0), row(2e-3, 3.0), row(1e-4, 10.0), row(f64::NAN, 0.1)];
        assert_eq!(pareto(&rows), vec![0, 1, 3]);
    }
}
