//! `femfree study scaling FILE --out DIR`: strong scaling, weak scaling and
//! cost against size from real runs, each its own `mpirun -n P femfree run`
//! (so this driver runs as one plain process, without mpirun), plus the
//! METIS partition quality of the largest scene for P parts up to 1024 and
//! the communication and load-imbalance model it implies.
//!
//! Outputs: `results.csv` (one row per run), `partition.csv` (one row per P),
//! `report.md`, `time_vs_ranks`, `time_vs_dofs`, `partition` (SVG and PNG).
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use serde::Deserialize;
use serde_json::{json, Value};

use super::{expand, loglog_slope, plot, slug, write_file, write_plot, StudyError};
use crate::partition;
use crate::summary::Summary;
use crate::Error;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScaling {
    title: Option<String>,
    /// Scene file, relative to the study file.
    scene: String,
    /// Rank counts for strong and weak scaling.
    ranks: Vec<usize>,
    /// Overrides of the fixed problem of strong scaling.
    #[serde(default)]
    strong: Vec<String>,
    /// Overrides of weak scaling, `{…}` evaluated with k = the rank count.
    #[serde(default)]
    weak: Vec<String>,
    /// Levels k of the cost-against-size series, and its overrides.
    #[serde(default)]
    sizes: Vec<f64>,
    #[serde(default)]
    size_set: Vec<String>,
    /// Ranks of the cost-against-size runs (default 1).
    size_ranks: Option<usize>,
    /// Part counts of the partition-quality table, and the overrides of the
    /// scene partitioned.
    #[serde(default)]
    parts: Vec<usize>,
    #[serde(default)]
    partition_set: Vec<String>,
    /// A coupled scene (FE + meshfree) whose FE and meshfree work are
    /// partitioned three ways for each P of `parts`, and its overrides.
    coupled_scene: Option<String>,
    #[serde(default)]
    coupled_set: Vec<String>,
}

/// One run (a CSV row).
#[derive(Clone, Debug)]
pub struct RunRow {
    /// The series (a bench: the variant).
    pub series: String,
    pub ranks: usize,
    pub level: f64,
    pub set: String,
    pub dofs: f64,
    pub iterations: f64,
    /// mesh, partition, assemble, setup, solve, output, total (s).
    pub t: [f64; 7],
    /// The assemble stage's parts: FE, glue (M, R), EFG, matrix (s).
    pub assembly: [f64; 4],
    /// FE nodes and particles of the run.
    pub nodes: f64,
    pub particles: f64,
    pub rss: f64,
    /// The relative L² error (NaN without an exact solution).
    pub l2_relative: f64,
    pub status: String,
}

/// Partition quality for P parts.
#[derive(Clone, Debug, serde::Serialize)]
pub struct PartRow {
    pub parts: usize,
    pub edge_cut: usize,
    pub imbalance: f64,
    pub halo_max: usize,
    pub halo_mean: f64,
    pub neighbours_max: usize,
}

/// One partition strategy of a coupled scene at P parts.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CoupledPartRow {
    pub parts: usize,
    /// "separate" (FE and particles each on their own, `coupling.partition
    /// = "separate"`), "joint, 1 constraint" (one graph, summed work) or "joint, 2
    /// constraints" (one graph, FE and meshfree work balanced each).
    pub strategy: &'static str,
    pub fe_imbalance: f64,
    pub mf_imbalance: f64,
    /// Edges of the joint graph (FE, particle and coupling edges) cut.
    pub edge_cut: usize,
    /// Nonzeros of R (FE node of Ξ, particle) whose two ends lie apart.
    pub coupling_cut: usize,
    pub coupling_edges: usize,
}

fn invalid(file: &Path, msg: String) -> Error {
    Error::from(StudyError::Invalid { path: file.to_path_buf(), msg })
}

/// One `mpirun -n ranks femfree run` (or its finished folder, when it holds
/// the same parameters).
/// `build` names the binary in the parameters (null: not named).
pub(super) fn run_one(
    exe: &Path,
    scene: &Path,
    ranks: usize,
    sets: &[String],
    dir: &Path,
    build: &Value,
) -> Result<(Option<Summary>, String), Error> {
    let mut params = json!({ "scene": scene, "set": sets, "ranks": ranks });
    if !build.is_null() {
        params["build"] = build.clone();
    }
    let old = std::fs::read_to_string(dir.join("params.json")).ok().and_then(|t| serde_json::from_str::<Value>(&t).ok());
    if old.as_ref() == Some(&params) {
        if let Ok(s) = Summary::read(dir) {
            return Ok((Some(s), "resumed".into()));
        }
    }
    let _ = std::fs::remove_dir_all(dir);
    let mut cmd = Command::new("mpirun");
    cmd.args(["-n", &ranks.to_string(), "--oversubscribe", "--quiet"]).arg(exe).arg("run").arg(scene).args(["--quiet", "--out"]).arg(dir);
    for s in sets {
        cmd.args(["--set", s]);
    }
    // as root (CI), Open MPI needs both; harmless otherwise
    cmd.env("OMPI_ALLOW_RUN_AS_ROOT", "1").env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    let o = cmd.output().map_err(|e| StudyError::Invalid {
        path: scene.to_path_buf(),
        msg: format!("cannot start mpirun ({e}); install openmpi-bin, and run `femfree study scaling` or `bench` itself without mpirun"),
    })?;
    if !o.status.success() {
        let err = String::from_utf8_lossy(&o.stderr);
        let line = err.lines().find(|l| l.contains("error")).unwrap_or("see its output").to_string();
        return Ok((None, format!("failed: {line}")));
    }
    let s = Summary::read(dir).map_err(|e| StudyError::Write { path: dir.to_path_buf(), msg: format!("the run wrote no summary: {e}") })?;
    write_file(&dir.join("params.json"), serde_json::to_string_pretty(&params).expect("json"))?;
    Ok((Some(s), "ok".into()))
}

pub(super) fn row(series: &str, ranks: usize, level: f64, sets: &[String], v: Option<&Summary>, status: String) -> RunRow {
    RunRow {
        series: series.to_string(),
        ranks,
        level,
        set: sets.join(" "),
        dofs: v.map_or(f64::NAN, |s| s.dofs.total as f64),
        iterations: v.map_or(f64::NAN, |s| s.iterations as f64),
        t: v.map_or([f64::NAN; 7], |s| s.time_s.columns()),
        assembly: v.map_or([f64::NAN; 4], |s| s.time_s.assembly_columns()),
        nodes: v.map_or(f64::NAN, |s| s.nodes as f64),
        particles: v.map_or(f64::NAN, |s| s.particles as f64),
        rss: v.map_or(f64::NAN, |s| s.memory.peak_rss_bytes_max),
        l2_relative: v.and_then(|s| s.error.as_ref()).map_or(f64::NAN, |e| e.l2_relative),
        status,
    }
}

/// METIS on the scene's nodal graph for each P: edge cut, load imbalance
/// (max/mean nodes per part), halo (off-part neighbour nodes per part) and
/// neighbour parts.
fn partition_quality(scene: &crate::scene::Scene, parts: &[usize]) -> Result<(usize, Vec<PartRow>), Error> {
    let mesh = crate::problem::build_mesh(scene)?;
    let g = mesh.node_graph(&mesh.node_cells());
    let n = g.ptr.len() - 1;
    let mut out = Vec::new();
    for &p in parts.iter().filter(|&&p| p >= 2 && p <= n) {
        let part = partition::metis_kway(&g, 1, p, &[])?;
        let mut load = vec![0usize; p];
        let mut halo: Vec<std::collections::HashSet<u32>> = vec![Default::default(); p];
        let mut nbr: Vec<std::collections::HashSet<u32>> = vec![Default::default(); p];
        let mut cut = 0usize;
        for v in 0..n {
            let pv = part[v] as usize;
            load[pv] += 1;
            for &w in &g.idx[g.ptr[v]..g.ptr[v + 1]] {
                let pw = part[w as usize] as usize;
                if pw != pv {
                    cut += 1;
                    halo[pv].insert(w);
                    nbr[pv].insert(pw as u32);
                }
            }
        }
        let mean = n as f64 / p as f64;
        out.push(PartRow {
            parts: p,
            edge_cut: cut / 2,
            imbalance: *load.iter().max().unwrap_or(&0) as f64 / mean,
            halo_max: halo.iter().map(|h| h.len()).max().unwrap_or(0),
            halo_mean: halo.iter().map(|h| h.len()).sum::<usize>() as f64 / p as f64,
            neighbours_max: nbr.iter().map(|h| h.len()).max().unwrap_or(0),
        });
    }
    Ok((n, out))
}

/// METIS on a coupled scene for each P, three ways (see
/// [`CoupledPartRow::strategy`]). The joint graph has the FE nodes, the
/// particles, and an edge for each nonzero of R (`femfree run` uses a
/// superset of R's pattern, found without evaluating φ); the work of an FE
/// node is 1, of a particle its neighbours + 1, as in `partition::joint`.
fn coupled_partition_quality(scene: &crate::scene::Scene, parts: &[usize]) -> Result<(usize, usize, Vec<CoupledPartRow>), Error> {
    use crate::efg::{self, Efg};
    let geo = crate::problem::geometry(scene)?;
    let mf = scene.meshfree.as_ref().expect("a coupled scene");
    let g_fe = geo.mesh.node_graph(&geo.mesh.node_cells());
    let (g_mf, w_mf) = efg::particle_graph(&geo.cloud);
    let efg = Efg {
        mls: crate::mls::Mls { dim: geo.mesh.dim, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond },
        cloud: &geo.cloud,
        cracks: &geo.cracks,
        bg: &geo.bg,
    };
    let mut pairs: Vec<(u32, u32)> = Vec::new();
    crate::coupling::for_each_r(
        &geo.mesh,
        &geo.ov,
        &efg,
        &crate::coupling::r_rule(geo.mesh.dim, mf.gauss),
        crate::coupling::Multipliers::Standard,
        |s, a, _| pairs.push((s, a)),
    )?;
    pairs.sort_unstable();
    pairs.dedup();
    let (n_fe, n_mf) = (g_fe.ptr.len() - 1, g_mf.ptr.len() - 1);
    // the graph and the weights of `partition::joint`: one per FE node, the
    // particle's neighbours + 1 (its stiffness row's nonzeros)
    let joint = partition::joint_graph(&g_fe, &g_mf, &pairs);
    let two = partition::joint_weights(n_fe, &w_mf);
    let w_fe: Vec<i32> = vec![1; n_fe];
    let summed: Vec<metis::Idx> = w_fe.iter().chain(&w_mf).copied().collect();
    let mut out = Vec::new();
    for &p in parts.iter().filter(|&&p| p >= 2 && p <= n_fe.min(n_mf)) {
        let separate = {
            let mut a = partition::metis_kway(&g_fe, 1, p, &w_fe)?;
            a.extend(partition::metis_kway(&g_mf, 1, p, &w_mf)?);
            a
        };
        for (strategy, part) in [
            ("separate", separate),
            ("joint, 1 constraint", partition::metis_kway(&joint, 1, p, &summed)?),
            ("joint, 2 constraints", partition::metis_kway(&joint, 2, p, &two)?),
        ] {
            let (mut lf, mut lm) = (vec![0f64; p], vec![0f64; p]);
            for v in 0..n_fe {
                lf[part[v] as usize] += w_fe[v] as f64;
            }
            for v in 0..n_mf {
                lm[part[n_fe + v] as usize] += w_mf[v] as f64;
            }
            let imb = |l: &[f64]| l.iter().copied().fold(0.0, f64::max) / (l.iter().sum::<f64>() / p as f64);
            let cut = (0..n_fe + n_mf).map(|v| joint.row(v).iter().filter(|&&w| part[w as usize] != part[v]).count()).sum::<usize>() / 2;
            let coupling_cut = pairs.iter().filter(|&&(s, a)| part[s as usize] != part[n_fe + a as usize]).count();
            out.push(CoupledPartRow {
                parts: p,
                strategy,
                fe_imbalance: imb(&lf),
                mf_imbalance: imb(&lm),
                edge_cut: cut,
                coupling_cut,
                coupling_edges: pairs.len(),
            });
        }
    }
    Ok((n_fe, n_mf, out))
}

/// Runs the scaling study from one plain process.
pub fn run(file: &Path, out: &Path, quiet: bool) -> Result<(Vec<RunRow>, Vec<PartRow>), Error> {
    let text = std::fs::read_to_string(file).map_err(|e| StudyError::Unreadable { path: file.to_path_buf(), msg: e.to_string() })?;
    let st: RawScaling = super::parse_study(file, &text)?;
    if st.ranks.is_empty() || st.ranks.contains(&0) {
        return Err(invalid(file, format!("ranks = {:?}: give rank counts ≥ 1", st.ranks)));
    }
    let scene = file.parent().unwrap_or(Path::new(".")).join(&st.scene);
    let exe = std::env::current_exe().map_err(|e| invalid(file, format!("cannot find the femfree binary: {e}")))?;
    let runs = out.join("runs");
    std::fs::create_dir_all(&runs).map_err(|e| StudyError::Write { path: runs.clone(), msg: e.to_string() })?;
    let ex = |t: &[String], k: f64| -> Result<Vec<String>, Error> {
        t.iter().map(|s| expand(s, k).map_err(|m| invalid(file, format!("`{s}`: {m}")))).collect()
    };
    // the plan: (series, ranks, level, sets)
    let mut plan: Vec<(&'static str, usize, f64, Vec<String>)> = Vec::new();
    for &p in &st.ranks {
        plan.push(("strong", p, 1.0, ex(&st.strong, 1.0)?));
    }
    if !st.weak.is_empty() {
        for &p in &st.ranks {
            plan.push(("weak", p, p as f64, ex(&st.weak, p as f64)?));
        }
    }
    for &k in &st.sizes {
        plan.push(("size", st.size_ranks.unwrap_or(1), k, ex(&st.size_set, k)?));
    }
    let bar = super::Progress::new(plan.len(), !quiet);
    let (mut rows, mut timed) = (Vec::new(), Vec::new());
    for (i, (series, p, k, sets)) in plan.iter().enumerate() {
        let dir = runs.join(slug(&format!("{series}-p{p}-k{k}")));
        let t_run = Instant::now();
        let (v, status) = run_one(&exe, &scene, *p, sets, &dir, &Value::Null)?;
        let r = row(series, *p, *k, sets, v.as_ref(), status);
        if r.status == "ok" {
            timed.push((format!("{series}-{p}"), *k, t_run.elapsed().as_secs_f64()));
        }
        let left: Vec<(String, f64)> = plan[i + 1..].iter().map(|q| (format!("{}-{}", q.0, q.1), q.2)).collect();
        let what = format!("{series} on {p} ranks, k={k}: {:.0} DOF, {:.2} s ({})", r.dofs, r.t[6], r.status);
        bar.step(i, &what, super::eta(&timed, &left));
        rows.push(r);
    }
    let parts = if st.parts.is_empty() {
        (0, Vec::new())
    } else {
        let sc = crate::scene::load(&scene, &ex(&st.partition_set, 1.0)?)?;
        if sc.mesh.is_none() {
            return Err(invalid(file, "the partition-quality table needs a scene with a [mesh]".into()));
        }
        partition_quality(&sc, &st.parts)?
    };
    let coupled = match &st.coupled_scene {
        None => None,
        Some(c) => {
            let path = file.parent().unwrap_or(Path::new(".")).join(c);
            let sc = crate::scene::load(&path, &ex(&st.coupled_set, 1.0)?)?;
            if sc.coupling.is_none() {
                return Err(invalid(file, format!("coupled_scene = \"{c}\" has no [coupling]: give a coupled scene")));
            }
            Some(coupled_partition_quality(&sc, &st.parts)?)
        }
    };
    let title = st.title.clone().unwrap_or_else(|| "Scaling".into());
    write_file(&out.join("results.csv"), runs_csv(&rows))?;
    write_file(&out.join("partition.csv"), parts_csv(&parts.1))?;
    let mut rep = report(&title, file, &rows, parts.0, &parts.1);
    if let Some((n_fe, n_mf, c)) = &coupled {
        write_file(&out.join("partition_coupled.csv"), coupled_csv(c))?;
        rep += &coupled_report(*n_fe, *n_mf, c);
    }
    write_file(&out.join("report.md"), rep)?;
    let (a, b, c) = plots(&title, &rows, &parts.1);
    write_plot(&out.join("time_vs_ranks.svg"), &a)?;
    write_plot(&out.join("time_vs_dofs.svg"), &b)?;
    write_plot(&out.join("partition.svg"), &c)?;
    Ok((rows, parts.1))
}

/// One run of a scaling study (results.csv).
#[derive(serde::Serialize)]
struct RunRecord<'a> {
    series: &'a str,
    ranks: usize,
    level: f64,
    set: &'a str,
    dofs: f64,
    iterations: f64,
    t_mesh: f64,
    t_partition: f64,
    t_assemble: f64,
    t_assemble_fe: f64,
    t_glue: f64,
    t_assemble_efg: f64,
    t_matrix: f64,
    t_setup: f64,
    t_solve: f64,
    t_output: f64,
    t_total: f64,
    peak_rss_bytes: f64,
    l2_relative: f64,
    status: &'a str,
}

/// One row per run (a bench's too: its series is the variant, its level
/// the round).
pub(super) fn runs_csv(rows: &[RunRow]) -> String {
    super::csv_table(rows.iter().map(|r| {
        let [t_mesh, t_partition, t_assemble, t_setup, t_solve, t_output, t_total] = r.t;
        let [t_assemble_fe, t_glue, t_assemble_efg, t_matrix] = r.assembly;
        RunRecord {
            series: &r.series,
            ranks: r.ranks,
            level: r.level,
            set: &r.set,
            dofs: r.dofs,
            iterations: r.iterations,
            t_mesh,
            t_partition,
            t_assemble,
            t_assemble_fe,
            t_glue,
            t_assemble_efg,
            t_matrix,
            t_setup,
            t_solve,
            t_output,
            t_total,
            peak_rss_bytes: r.rss,
            l2_relative: r.l2_relative,
            status: &r.status,
        }
    }))
}

fn parts_csv(p: &[PartRow]) -> String {
    super::csv_table(p)
}

/// The model of a large machine: per iteration, compute ∝ the largest part
/// (t_node per node, from the 1-rank strong run), plus a halo exchange per
/// SpMV of α per neighbour and β per byte (d = 3 doubles per halo node).
const ALPHA: f64 = 2e-6;
const BETA: f64 = 1e-9;

fn coupled_csv(rows: &[CoupledPartRow]) -> String {
    super::csv_table(rows)
}

fn coupled_report(n_fe: usize, n_mf: usize, rows: &[CoupledPartRow]) -> String {
    let mut s = format!(
        "\n## Partition of a coupled scene: FE and meshfree work ({n_fe} FE nodes, {n_mf} particles, {} nonzeros of R)\n\nThe FE assembly and the meshfree assembly are separate phases, so each must balance on its own. \"separate\": METIS on the FE graph and on the particle graph, each alone (`coupling.partition = \"separate\"`, the default of `femfree run`): both balance, but the two partitions know nothing of each other, so almost every nonzero of R couples two ranks. \"joint, 1 constraint\": one graph of FE nodes, particles and R's nonzeros, summed work: R stays local but a part may get all its work from one phase. \"joint, 2 constraints\": the same graph, FE and meshfree work balanced each (METIS multi-constraint): both phases balance and R stays local (`coupling.partition = \"joint\"`, which builds its graph from a superset of R's pattern). Work: 1 per FE node, the stiffness row's nonzeros per particle.\n\n| P | strategy | FE load max/mean | meshfree load max/mean | edge cut | R nonzeros cut |\n|---|---|---|---|---|---|\n",
        rows.first().map(|r| r.coupling_edges).unwrap_or(0)
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.3} | {:.3} | {} | {} ({:.0} %) |\n",
            r.parts,
            r.strategy,
            r.fe_imbalance,
            r.mf_imbalance,
            r.edge_cut,
            r.coupling_cut,
            100.0 * r.coupling_cut as f64 / r.coupling_edges.max(1) as f64
        );
    }
    s + "\nFile: `partition_coupled.csv`.\n"
}

fn report(title: &str, file: &Path, rows: &[RunRow], nodes: usize, parts: &[PartRow]) -> String {
    let mut s = format!(
        "# {title}\n\nStudy file `{}`. Each run is `mpirun -n P femfree run`; times are wall-clock, maximum over ranks.\n\n",
        file.display()
    );
    let names = ["mesh", "partition", "assemble", "setup", "solve", "output", "total"];
    for (series, head) in [("strong", "Strong scaling (fixed problem)"), ("weak", "Weak scaling (problem ∝ ranks)")] {
        let sel: Vec<&RunRow> = rows.iter().filter(|r| r.series == series).collect();
        if sel.is_empty() {
            continue;
        }
        s += &format!("## {head}\n\n| ranks | DOF | iterations | assemble s | setup s | solve s | total s | speed-up (total) | efficiency | peak RSS / rank |\n|---|---|---|---|---|---|---|---|---|---|\n");
        let t1 = sel[0].t[6];
        for r in &sel {
            let (sp, eff) = if series == "strong" { (t1 / r.t[6], t1 / r.t[6] / r.ranks as f64) } else { (f64::NAN, t1 / r.t[6]) };
            s += &format!(
                "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.2} | {:.0} MB |\n",
                r.ranks,
                r.dofs,
                r.iterations,
                r.t[2],
                r.t[3],
                r.t[4],
                r.t[6],
                if sp.is_nan() { "–".into() } else { format!("{sp:.2}×") },
                eff,
                r.rss / 1e6
            );
        }
        s += "\n";
        if sel.iter().any(|r| r.assembly[1] > 0.0 || r.assembly[2] > 0.0) {
            s += &phase_table(&sel);
        }
    }
    let size: Vec<&RunRow> = rows.iter().filter(|r| r.series == "size").collect();
    if !size.is_empty() {
        s += "## Cost against size\n\n| DOF | iterations | assemble s | setup s | solve s | total s |\n|---|---|---|---|---|---|\n";
        for r in &size {
            s += &format!("| {} | {} | {:.4} | {:.4} | {:.4} | {:.4} |\n", r.dofs, r.iterations, r.t[2], r.t[3], r.t[4], r.t[6]);
        }
        let span = size.last().map(|r| r.dofs).unwrap_or(1.0) / size[0].dofs.max(1.0);
        s += &format!("\nFitted exponents p in time ∝ N^p (over {:.1} decades of DOFs):\n\n| phase | p |\n|---|---|\n", span.log10());
        for (j, n) in names.iter().enumerate() {
            let p = loglog_slope(&size.iter().map(|r| (r.dofs, r.t[j])).collect::<Vec<_>>());
            s += &format!("| {n} | {p:.2} |\n");
        }
        s += "\n";
    }
    if !parts.is_empty() {
        // time per node and iteration of the solve, from the 1-rank strong run
        let base = rows.iter().find(|r| r.series == "strong" && r.ranks == 1);
        let t_node = base.map(|r| r.t[4] / (r.iterations.max(1.0) * r.dofs / 3.0)).unwrap_or(f64::NAN);
        s += &format!(
            "## Partition quality (METIS, {nodes} nodes) and the model it implies\n\nModel per solver iteration on P ranks: compute = t_node × (largest part), t_node = {t_node:.2e} s from the 1-rank strong run; communication = one halo exchange per SpMV, α = {ALPHA:e} s per neighbour + β = {BETA:e} s per byte (3 doubles per halo node). Efficiency = (compute on 1 rank / P) / (compute + communication).\n\n| P | edge cut | load max/mean | halo max | halo mean | neighbours max | model efficiency |\n|---|---|---|---|---|---|---|\n"
        );
        for r in parts {
            let compute = t_node * r.imbalance * nodes as f64 / r.parts as f64;
            let comm = ALPHA * r.neighbours_max as f64 + BETA * 24.0 * r.halo_max as f64;
            let eff = (t_node * nodes as f64 / r.parts as f64) / (compute + comm);
            s += &format!(
                "| {} | {} | {:.3} | {} | {:.1} | {} | {:.2} |\n",
                r.parts, r.edge_cut, r.imbalance, r.halo_max, r.halo_mean, r.neighbours_max, eff
            );
        }
        s += "\nThe halo grows like (N/P)^((d−1)/d) while the work per part falls like N/P: past the P where the two meet, more ranks stop paying (the efficiency column).\n";
    }
    s += "\nFiles: `results.csv`, `partition.csv`, `time_vs_ranks`, `time_vs_dofs`, `partition` (`.svg`, `.png`).\n";
    s
}

/// Time per phase of a meshfree or coupled series, with the assemble stage
/// split: FE assembly, EFG assembly, the glue (M, R, W, A_Ξ) and the
/// matrix (rows merged, PETSc), each the maximum over ranks.
fn phase_table(sel: &[&RunRow]) -> String {
    let mut s = String::from(
        "Time per phase (s, maximum over ranks; the assemble stage split into FE, EFG, glue and matrix):\n\n| ranks | DOF | FE assembly | EFG assembly | glue (M, R) | matrix | setup | solve | output | total | peak RSS / rank |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in sel {
        let [fe, glue, efg, matrix] = r.assembly;
        s += &format!(
            "| {} | {} | {fe:.3} | {efg:.3} | {glue:.3} | {matrix:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} MB |\n",
            r.ranks,
            r.dofs,
            r.t[3],
            r.t[4],
            r.t[5],
            r.t[6],
            r.rss / 1e6
        );
    }
    // the measured work per FE node and per particle (the first run, which
    // is the 1-rank one of the series): the vertex weights of a partition
    if let Some(r) = sel.first().filter(|r| r.nodes > 0.0 && r.particles > 0.0) {
        let (fe, mf) = (r.assembly[0] / r.nodes, (r.assembly[1] + r.assembly[2]) / r.particles);
        s += &format!(
            "\nMeasured on {} rank(s): FE assembly {:.2} µs per FE node, EFG + glue {:.1} µs per particle ({:.0}× an FE node). `coupling.partition = \"joint\"` balances the two phases as two METIS constraints, so their ratio does not enter its weights; within the particles the weight is each one's neighbours + 1 (its row's work).\n",
            r.ranks,
            fe * 1e6,
            mf * 1e6,
            mf / fe
        );
    }
    s + "\n"
}

fn plots(title: &str, rows: &[RunRow], parts: &[PartRow]) -> (String, String, String) {
    let names = ["assemble", "setup", "solve", "total"];
    let idx = [2usize, 3, 4, 6];
    let strong: Vec<&RunRow> = rows.iter().filter(|r| r.series == "strong").collect();
    let size: Vec<&RunRow> = rows.iter().filter(|r| r.series == "size").collect();
    let mk = |sel: &[&RunRow], x: &dyn Fn(&RunRow) -> f64| -> Vec<plot::Series> {
        names
            .iter()
            .zip(idx)
            .map(|(n, j)| plot::Series { label: n, points: sel.iter().map(|r| (x(r), r.t[j])).collect(), style: None })
            .collect()
    };
    let a = plot::loglog(title, "ranks", "time (s)", &mk(&strong, &|r| r.ranks as f64), &[]);
    let b = plot::loglog(title, "degrees of freedom", "time (s)", &mk(&size, &|r| r.dofs), &[]);
    let c = plot::loglog(
        title,
        "parts P",
        "count",
        &[
            plot::Series { label: "edge cut", points: parts.iter().map(|r| (r.parts as f64, r.edge_cut as f64)).collect(), style: None },
            plot::Series { label: "halo max", points: parts.iter().map(|r| (r.parts as f64, r.halo_max as f64)).collect(), style: None },
        ],
        &[],
    );
    (a, b, c)
}
