//! The memory guard: before anything large is allocated, the size of a
//! scene is estimated from the scene file alone (cells, nodes, particles)
//! and checked against the memory each rank may use. A scene that does not
//! fit is one error line with the estimate, the limit and the key to change;
//! no allocation failure, OOM kill or backtrace.
//!
//! The model, per rank: the replicated geometry (every rank makes the whole
//! mesh and cloud, cut after the partition, but for a plain FE scene, made
//! by parts: issue 11 distributes them) plus this rank's share of
//! the matrices, the preconditioner and the vectors. Its constants are
//! measured peak RSS on this machine (README "What femfree refuses").
use std::path::Path;

use crate::scene::{MeshSpec, Scene};

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum MemoryError {
    #[error("the scene needs about {need} per rank ({what}), more than the {limit} available to each of the {ranks} rank(s) on this node ({source_of_limit}); {fix}, or run on more nodes, or raise the limit with --max-memory")]
    TooLarge { need: Bytes, limit: Bytes, ranks: usize, what: String, source_of_limit: &'static str, fix: String },
    #[error("--max-memory {0}: expected bytes with an optional unit, e.g. 8G, 512M or 1000000")]
    BadLimit(String),
}

/// A byte count shown in GiB or MiB.
#[derive(Debug, Clone, Copy)]
pub struct Bytes(pub f64);

impl std::fmt::Display for Bytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0 >= 1024f64.powi(3) {
            write!(f, "{:.1} GiB", self.0 / 1024f64.powi(3))
        } else {
            write!(f, "{:.0} MiB", self.0 / 1024f64.powi(2))
        }
    }
}

/// The size of a scene, from the scene file alone ([`size`]) or from the
/// built problem ([`built`]).
#[derive(Debug, Clone)]
pub struct Size {
    pub fe_nodes: f64,
    pub fe_cells: f64,
    pub particles: f64,
    /// The multiplier nodes (Ξ's FE nodes).
    pub band_nodes: f64,
    pub dim: usize,
    /// Bytes every rank holds (the mesh and the cloud, replicated).
    pub replicated: f64,
    /// Bytes shared out over the ranks (matrices, preconditioner, vectors).
    pub distributed: f64,
    /// The key that sets the size.
    pub key: &'static str,
}

/// The model's constants: peak RSS measured on this machine (README "What
/// femfree refuses"), per dof of each subdomain, by dimension.
/// A process's own footprint (PETSc, MPI, HDF5 and their buffers).
const BASE: f64 = 130.0 * 1024.0 * 1024.0;
/// Every rank makes the whole mesh and cloud, cut after the partition
/// (issue 11 distributes them), but for a plain FE scene on more than one
/// rank, whose mesh is made by parts: its share is then distributed.
const REPLICATED_PER_NODE: f64 = 100.0;
const REPLICATED_PER_PARTICLE: f64 = 500.0;
/// Per FE dof of the distributed solve: K_I (AIJ), BoomerAMG, CG vectors
/// (fe_cube 48³: 604 MiB on 1 rank; fe_plate_2d 512 × 256: 229 MiB).
const FE_PER_DOF: [f64; 2] = [400.0, 1_500.0];
/// Per meshfree dof of an all-meshfree scene, fitted to peaks on 2 ranks
/// (README "What femfree refuses"). One MUMPS factorisation (`"direct"`)
/// fills faster than linearly, as the coupled meshfree block's does: in 3D
/// × √n (n its dofs) × the dilatation/2.2 (`mf_cube_3d` at 2.2, 6 591 to
/// 36 501 dofs: 458 MiB to 4.51 GiB per rank; predicted 0.97–1.47 times
/// the peak, the widest miss at 1/16, where MUMPS's fill dips), in 2D ×
/// ∛n × (dilatation/2.5)² (`mf_plate_2d` at 2.5, 40 602 to 328 328 dofs:
/// 420 MiB to 4.52 GiB; 0.99–1.22). The iterative presets hold K_II, the
/// preconditioner and the Krylov vectors: linear in n, × the dilatation²
/// (3D `"aux"` and CG + AMG at 1/16 to 1/22, 362 to 854 MiB per rank at
/// 2.2 and 2.5: 1.06–1.32; 2D CG + AMG, 26 k to 328 k dofs, 220 MiB to
/// 1.91 GiB: 1.03–1.28). On 1 rank MUMPS takes less than twice its 2-rank peak per
/// rank (1.27 GiB against 1 001 MiB at 1/16), so the model over-counts it
/// there.
const MF_DIRECT: [f64; 2] = [500.0, 1_567.0];
const MF_ITERATIVE: [f64; 2] = [11_500.0, 45_000.0];
/// A coupled 2D problem that MUMPS factors (the saddle point, `"direct"`,
/// the default in 2D up to 75 000 particles, or the meshfree + Ξ block,
/// `"schur"`): bytes per meshfree dof = this · (meshfree dofs)^⅓ ·
/// (dilatation / 1.6)², the factor's fill growing with the problem and
/// with the support, and [`LM_COUPLED_2D`] per multiplier dof, the fill
/// that a wide band adds. Fitted to coupled_mms_2d on 2 ranks (the largest
/// rank's peak; README "Large coupled runs, nineteenth part"), the model
/// against the measured peak:
///
/// | runs | model / peak |
/// |---|---|
/// | `"direct"`, 2 layers, dilatation 2.5, K = 8, 16, 20, 24, 32 | 1.23, 0.91, 0.98, 0.85, 0.96 |
/// | the same at 1.6, K = 16, 20, 24, 32 | 1.12, 1.28, 1.20, 1.08 |
/// | 2K layers at 2.5: `"direct"` K = 16, 24; `"schur"` K = 16 | 1.04, 0.95; 0.88 |
///
/// The 450 before, with no multiplier term, fitted before the saddle
/// point was built in place, gave 1.6 to 2.2 times the 2-layer peaks (8.9
/// GiB per rank at K = 32 against 4.14 GiB); 230 without the multiplier
/// term gave 0.64 times the wide bands' peaks.
const MF_COUPLED_2D: f64 = 185.0;
const LM_COUPLED_2D: f64 = 90_000.0;
/// In 3D that factor's fill grows faster than linearly (nested dissection:
/// per dof ∝ √n) and with the support (∝ dilatation^1.2 here): bytes per
/// meshfree dof = this · √(meshfree dofs) · (dilatation / 1.6)^1.2. Fitted
/// to coupled_mms_3d on 2 ranks, peak per rank measured against the model:
/// K = 3 at 1.6 0.77 against 0.76 GiB, K = 4 at 1.6 2.19 against 2.15 GiB,
/// K = 4 at 2.2 3.10 against 3.05 GiB (README "What femfree refuses").
const MF_COUPLED_3D: f64 = 2_400.0;
/// A coupled problem solved without a factorisation (`"schur_amg"`,
/// `"schur_aux"`; in 3D `"eliminate"` takes the same model without
/// [`krylov`]'s basis, not fitted to it: the large benchmark 1.46 GiB per
/// rank against the model's 1.63, since the twenty-ninth part holds its
/// preconditioner's matrix once), per FE
/// dof, per meshfree dof at dilatation 1.6 and per
/// multiplier dof: the saddle point with A_γ in place of A, its blocks as a
/// MatNest (B stored once, Bᵀ its transpose), the auxiliary space's matrix
/// (hypre's own) and hierarchy, and the EFG shape functions. A meshfree
/// dof's share grows as its support's volume, (dilatation / 1.6)^d; a
/// multiplier's is its row of B and its CᵀC entries in the FE rows. In 3D
/// fitted, with [`krylov`], to six peaks per rank on 2 ranks, all within
/// 1.5 %: coupled_large_3d at dilatation 1.6, 1.4 and 1.3 with 9 and with 3
/// layers (2243, 2013, 1937 and 1951, 1774, 1645 MiB: README "Large coupled
/// runs", tenth and twelfth parts); the model before, without the
/// dilatation and the multipliers, was 30 % over at 1.3 and 3 layers. Not
/// fitted: coupled_mms_3d at K = 4 384 against 284 MiB, at K = 3 243
/// against 149 MiB (the safe side, as before). In 2D fitted to
/// coupled_mms_2d at dilatation 1.6 and k = 8 before A_γ was built in place
/// (0.21 GB; 186 against 112 MiB now; no multiplier term): the guard errs
/// on the safe side there (2D `"eliminate"` has a model of its own:
/// [`ELIMINATE_2D`]).
const FE_COUPLED_AMG_PER_DOF: [f64; 2] = [1_500.0, 1_385.0];
const MF_COUPLED_AMG_PER_DOF: [f64; 2] = [4_000.0, 13_940.0];
const LM_COUPLED_AMG_PER_DOF: [f64; 2] = [0.0, 9_820.0];

/// The elimination in 2D (`"eliminate"`: the SPD system left, CG +
/// BoomerAMG), as (the process's own bytes, per FE dof, per meshfree dof
/// at dilatation 1.6), with [`REPLICATED_PER_NODE`] and
/// [`REPLICATED_PER_PARTICLE`]: fitted to 14 peaks per rank of
/// `coupled_mms_2d` (δ = h, dilatation 1.6), on 2 ranks at k = 16 to 64
/// with the meshfree box a sixteenth, a quarter and 9/16 of the plate, and
/// on 1 rank at four of them (95 to 917 MiB per rank). The model gives
/// 0.92–1.09 of them, and 0.99 and 0.98 at dilatation 1.3 and 1.8 (README
/// "Large coupled runs, twenty-ninth part"); the factorisation-free
/// constants above, fitted in 3D, gave 1.16–2.16. Its own process share is
/// a third of [`BASE`]'s, which the fits of the other routes keep.
const ELIMINATE_2D: (f64, f64, f64) = (45.0 * 1024.0 * 1024.0, 610.0, 3_870.0);

/// `"schur_patch"`'s block smoother, per patch and per particle in a
/// patch, at dilatation 1.6: the patch's dense factor, and this rank's and
/// the ghost rows of the patches restricted to them (`solve/patch.rs`). A
/// particle's share grows as its support's volume, as its row does. Fitted
/// to `coupled_mms_3d` on 16³ cells, 2 layers, 2 ranks, the peak per rank
/// above `"schur_aux"`'s at δ/h = 1, 0.8, 2/3, 0.57 (16, 30, 43 and 75
/// MiB: 48–224 KB per patch, about linear in its particles; PCASM's, the
/// sweep before, took 68, 88, 148 and 236 MiB). A Gmsh mesh's cell size is
/// not known from the scene file: its patches are taken as at δ/h =
/// [`crate::scene::PATCH_SPACING`], the finest the route is chosen for in
/// 3D (in 2D any δ/h takes it: a 2D Gmsh scene's finer cloud is
/// under-counted there). In 2D a particle's rows are narrower: the sweep's
/// own bytes (its factors and restricted rows, counted in the sweep) on
/// `coupled_mms_2d`,
/// 2 layers, 2 ranks, were 20 KB per patch at δ = h/2 and dilatation 2.5
/// (8 385 patches at 120 k dofs, and 33 153 at 470 k: 14 KB), 32 KB at δ =
/// h/3 and 11 KB at dilatation 1.6 (the 3D constants gave 315 KB, and the
/// model 3.8 times the measured peak at 470 k dofs).
const PATCH_PER_NODE: [f64; 2] = [10.0 * 1024.0, 8.0 * 1024.0];
const PATCH_PER_PARTICLE: [f64; 2] = [0.32 * 1024.0, 10.0 * 1024.0];

/// The patches of `"schur_patch"` and the particles within h of each, for
/// the scene's finest patch of particles: one per FE node of Ξ, and, where
/// the supports are wide (dilatation above
/// [`crate::scene::AMG_DILATATION`]), one per node of the core too (about
/// the particles × (δ/h)^d nodes in the box, Ξ's included). In 3D, below
/// [`crate::solve::aux::OUTER_SPACING`] and where
/// [`crate::solve::aux::widens_outer`], the outer layer of Ξ's nodes (one
/// of layers + 1) has patches of [`crate::solve::aux::OUTER_RADIUS`] times h.
fn patches(scene: &Scene, dim: usize, particles: f64, band_nodes: f64) -> (f64, f64) {
    let (Some(mf), Some(cp)) = (&scene.meshfree, &scene.coupling) else { return (0.0, 0.0) };
    let ratio = match &scene.mesh {
        Some(MeshSpec::Box { min, max, cells }) => crate::scene::finest_on_box(mf, *min, *max, cells),
        _ => crate::scene::PATCH_SPACING,
    };
    let ball = if dim == 3 { 4.0 / 3.0 * std::f64::consts::PI } else { std::f64::consts::PI };
    let per_node = 1.0 / ratio.powi(dim as i32);
    let wide = mf.dilatation > crate::scene::AMG_DILATATION;
    let nodes = if wide { band_nodes.max(particles / per_node) } else { band_nodes };
    let outer = crate::solve::aux::widens_outer(dim, cp.weights, mf.dilatation, !scene.cracks.is_empty())
        && ratio < crate::solve::aux::OUTER_SPACING;
    let layers = cp.layers as f64;
    let mean = if outer { 1.0 + (crate::solve::aux::OUTER_RADIUS.powi(3) - 1.0) / (layers + 1.0) } else { 1.0 };
    (nodes, ball * per_node * mean)
}

/// Right-preconditioned GMRES keeps one vector per outer iteration, up to
/// its restart (300 in 2D, [`crate::solve::RESTART_3D`] in 3D). The outer
/// count is not flat in h: about 1.5 n^{1/3} for "schur_amg" (66, 73 and
/// 162 at 59 k, 135 k and 1.28 M dofs in 3D, upper factorisation, joint
/// partition). The elimination's CG keeps a few vectors only, so it has
/// no such term: the model then gives 1.12 of the large benchmark's peak
/// (1.63 against 1.46 GiB per rank); 2D has a model of its own
/// ([`ELIMINATE_2D`]).
fn krylov(dofs: f64, dim: usize) -> f64 {
    let restart = if dim == 3 { crate::solve::RESTART_3D as f64 } else { 300.0 };
    8.0 * dofs * (1.5 * dofs.cbrt()).min(restart)
}

/// Estimates the size of `scene` without building it.
pub fn size(scene: &Scene) -> Size {
    let (mut fe_nodes, mut fe_cells, mut dim) = (0.0, 0.0, 2);
    match &scene.mesh {
        Some(MeshSpec::Box { cells, .. }) => {
            dim = cells.len();
            fe_nodes = cells.iter().map(|&c| c as f64 + 1.0).product();
            fe_cells = cells.iter().map(|&c| c as f64).product::<f64>() * if dim == 3 { 6.0 } else { 2.0 };
        }
        Some(MeshSpec::Gmsh { file }) => {
            let (nodes, cells, file_dim) = gmsh_counts(file);
            (fe_nodes, fe_cells) = (nodes, cells);
            dim = scene.dim.or(file_dim).unwrap_or(3);
        }
        None => {}
    }
    let (mut particles, mut band_nodes) = (0.0, 0.0);
    if let Some(mf) = &scene.meshfree {
        dim = mf.dim;
        particles = match &mf.placement {
            crate::particles::Placement::File(p) => std::fs::read_to_string(p).map_or(0.0, |t| t.lines().count() as f64),
            _ => mf.lattice_particles() as f64,
        };
        band_nodes = match (&scene.coupling, &scene.mesh) {
            (None, _) => 0.0,
            // Ξ is the box's outer `layers` cells: its nodes are the box's
            // but those of the core's interior (exact on the node planes,
            // a few % over off them)
            (Some(c), Some(MeshSpec::Box { min, max, cells })) => mf
                .boxes()
                .iter()
                .map(|(lo, hi)| {
                    let n = |k: usize| ((hi[k] - lo[k]) * cells[k] as f64 / (max[k] - min[k])).round();
                    let all: f64 = (0..dim).map(|k| n(k) + 1.0).product();
                    let core: f64 = (0..dim).map(|k| (n(k) - 2.0 * c.layers as f64 - 1.0).max(0.0)).product();
                    all - core
                })
                .sum(),
            // unknown before the mesh is read: a tenth of its nodes
            (Some(_), _) => 0.1 * fe_nodes,
        };
    }
    model(scene, fe_nodes, fe_cells, particles, band_nodes, dim)
}

/// [`size`] with the counts of the built problem (`femfree check`): a
/// placed region's particles after those no FE cell holds are dropped, the
/// FE nodes after the meshfree core's cells are cut out.
pub fn built(scene: &Scene, problem: &crate::problem::Problem) -> Size {
    let (mut fe_nodes, mut fe_cells, mut particles) = (0.0, 0.0, 0.0);
    if let Some(fe) = problem.fe() {
        (fe_nodes, fe_cells) = (fe.mesh.n_nodes() as f64, fe.mesh.n_cells() as f64);
    }
    if let Some(mf) = problem.mf() {
        particles = mf.cloud.len() as f64;
    }
    let band_nodes = problem.glue().map_or(0.0, |g| g.ov.nodes.len() as f64);
    model(scene, fe_nodes, fe_cells, particles, band_nodes, problem.dim())
}

/// The model on given counts; the key that sets the size is the particle
/// spacing where the particles outnumber the FE nodes.
fn model(scene: &Scene, fe_nodes: f64, fe_cells: f64, particles: f64, band_nodes: f64, dim: usize) -> Size {
    let key = if scene.meshfree.is_some() && (scene.mesh.is_none() || particles > fe_nodes) {
        "meshfree.spacing"
    } else if matches!(scene.mesh, Some(MeshSpec::Gmsh { .. })) {
        "mesh.file"
    } else {
        "mesh.cells"
    };
    let (d, i) = (dim as f64, usize::from(dim == 3));
    // (a plain FE scene's mesh, made by parts, is shared out: below)
    let by_parts = scene.meshfree.is_none();
    let held = if by_parts { 0.0 } else { fe_nodes * REPLICATED_PER_NODE } + particles * REPLICATED_PER_PARTICLE;
    let replicated = BASE + held;
    if scene.coupling.is_some() && scene.solver.preset.is_factorisation_free() {
        let (fe, mf, lm) = (fe_nodes * d, particles * d, band_nodes * d);
        let support = scene.meshfree.as_ref().map_or(1.0, |m| (m.dilatation / 1.6).powi(dim as i32));
        if scene.solver.preset == crate::scene::Preset::Eliminate && dim == 2 {
            let (base, per_fe, per_mf) = ELIMINATE_2D;
            let distributed = fe * per_fe + mf * per_mf * support;
            return Size { fe_nodes, fe_cells, particles, band_nodes, dim, replicated: base + held, distributed, key };
        }
        let patches = if scene.solver.preset == crate::scene::Preset::SchurPatch {
            let (nodes, each) = patches(scene, dim, particles, band_nodes);
            nodes * (PATCH_PER_NODE[i] + PATCH_PER_PARTICLE[i] * each * support)
        } else {
            0.0
        };
        let distributed = fe * FE_COUPLED_AMG_PER_DOF[i]
            + mf * MF_COUPLED_AMG_PER_DOF[i] * support
            + lm * LM_COUPLED_AMG_PER_DOF[i]
            + if scene.solver.preset.is_schur() { krylov(fe + mf + lm, dim) } else { 0.0 }
            + patches;
        return Size { fe_nodes, fe_cells, particles, band_nodes, dim, replicated, distributed, key };
    }
    // (per meshfree dof, per multiplier dof)
    let (mf_per_dof, lm_per_dof) = match (&scene.meshfree, scene.coupling.is_some(), dim) {
        (Some(mf), true, 3) => (MF_COUPLED_3D * (particles * d).sqrt() * (mf.dilatation / 1.6).powf(1.2), 0.0),
        (Some(mf), true, _) => (MF_COUPLED_2D * (particles * d).cbrt() * (mf.dilatation / 1.6).powi(2), LM_COUPLED_2D),
        (Some(mf), false, _) => {
            // the rows' width: the dilatation over the fits' (2.2 in 3D, 2.5 in 2D)
            let w = mf.dilatation / if dim == 3 { 2.2 } else { 2.5 };
            let per_dof = match (scene.solver.preset, dim) {
                (crate::scene::Preset::Direct, 3) => MF_DIRECT[i] * (particles * d).sqrt() * w,
                (crate::scene::Preset::Direct, _) => MF_DIRECT[i] * (particles * d).cbrt() * w.powi(2),
                _ => MF_ITERATIVE[i] * w.powi(2),
            };
            (per_dof, 0.0)
        }
        // (no particles)
        (None, ..) => (0.0, 0.0),
    };
    let parts = if by_parts { fe_nodes * REPLICATED_PER_NODE } else { 0.0 };
    let distributed = fe_nodes * d * FE_PER_DOF[i] + particles * d * mf_per_dof + band_nodes * d * lm_per_dof + parts;
    Size { fe_nodes, fe_cells, particles, band_nodes, dim, replicated, distributed, key }
}

impl Size {
    /// Bytes on each of `ranks` ranks.
    pub fn per_rank(&self, ranks: usize) -> f64 {
        self.replicated + self.distributed / ranks as f64
    }
}

/// Nodes and elements from a Gmsh 4.1 file's section headers (0 if unread).
fn gmsh_counts(path: &Path) -> (f64, f64, Option<usize>) {
    use std::io::BufRead;
    let Ok(file) = std::fs::File::open(path) else { return (0.0, 0.0, None) };
    // line by line, up to the $Elements header (the last section it reads)
    let mut lines = std::io::BufReader::new(file).lines().map_while(Result::ok);
    let (mut nodes, mut elems, mut dim) = (0.0, 0.0, None);
    while let Some(l) = lines.next() {
        let nth = |l: Option<String>, n: usize| l.and_then(|h| h.split_whitespace().nth(n).and_then(|t| t.parse::<f64>().ok()));
        match l.trim() {
            "$Nodes" => nodes = nth(lines.next(), 1).unwrap_or(0.0),
            "$Elements" => {
                elems = nth(lines.next(), 1).unwrap_or(0.0);
                break;
            }
            // the entity counts: points, curves, surfaces, volumes
            "$Entities" => dim = nth(lines.next(), 3).map(|volumes| if volumes > 0.0 { 3 } else { 2 }),
            _ => {}
        }
    }
    (nodes, elems, dim)
}

/// The memory this rank may use: `--max-memory` if given, else the smaller
/// of the cgroup's free memory and the machine's MemAvailable, shared by the
/// `ranks_here` ranks on this node. With its source.
pub fn limit(max_memory: Option<f64>, ranks_here: usize) -> (f64, &'static str) {
    if let Some(m) = max_memory {
        return (m, "--max-memory");
    }
    let avail = meminfo_available();
    let cgroup = cgroup_free();
    let (total, src) = match (avail, cgroup) {
        (Some(a), Some(c)) if c < a => (c, "the cgroup's memory.max"),
        (Some(a), _) => (a, "MemAvailable"),
        (None, Some(c)) => (c, "the cgroup's memory.max"),
        (None, None) => (f64::INFINITY, "unknown"),
    };
    (total / ranks_here.max(1) as f64, src)
}

fn meminfo_available() -> Option<f64> {
    let t = std::fs::read_to_string("/proc/meminfo").ok()?;
    let l = t.lines().find(|l| l.starts_with("MemAvailable:"))?;
    Some(l.split_whitespace().nth(1)?.parse::<f64>().ok()? * 1024.0)
}

fn cgroup_free() -> Option<f64> {
    let max: f64 = std::fs::read_to_string("/sys/fs/cgroup/memory.max").ok()?.trim().parse().ok()?;
    let cur: f64 = std::fs::read_to_string("/sys/fs/cgroup/memory.current").ok().and_then(|t| t.trim().parse().ok()).unwrap_or(0.0);
    Some((max - cur).max(0.0))
}

/// Parses `--max-memory`: bytes, or a number with K, M, G or T (powers of 1024).
pub fn parse_bytes(text: &str) -> Result<f64, MemoryError> {
    let t = text.trim();
    let (num, mult) = match t.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('K') => (&t[..t.len() - 1], 1024f64),
        Some('M') => (&t[..t.len() - 1], 1024f64.powi(2)),
        Some('G') => (&t[..t.len() - 1], 1024f64.powi(3)),
        Some('T') => (&t[..t.len() - 1], 1024f64.powi(4)),
        _ => (t, 1.0),
    };
    match num.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v * mult),
        _ => Err(MemoryError::BadLimit(text.to_string())),
    }
}

/// Refuses a scene whose estimate per rank exceeds the limit.
pub fn guard(size: &Size, ranks: usize, ranks_here: usize, max_memory: Option<f64>) -> Result<(), MemoryError> {
    let need = size.per_rank(ranks);
    let (limit, source_of_limit) = limit(max_memory, ranks_here);
    if need <= limit {
        return Ok(());
    }
    let what = match (size.fe_nodes > 0.0, size.particles > 0.0) {
        (true, true) => format!("{:.3e} FE nodes and {:.3e} particles", size.fe_nodes, size.particles),
        (true, false) => format!("{:.3e} FE nodes, {:.3e} cells", size.fe_nodes, size.fe_cells),
        _ => format!("{:.3e} particles", size.particles),
    };
    let fix = match size.key {
        "meshfree.spacing" => "raise `meshfree.spacing`".to_string(),
        "mesh.file" => "use a coarser `mesh.file`".to_string(),
        _ => "lower `mesh.cells`".to_string(),
    };
    Err(MemoryError::TooLarge { need: Bytes(need), limit: Bytes(limit), ranks, what, source_of_limit, fix })
}

#[cfg(test)]
mod tests {
    use super::*;

    // Requirement: --max-memory takes bytes and binary units, and refuses the rest.
    #[test]
    fn byte_counts_parse_with_units() {
        assert_eq!(parse_bytes("1000").unwrap(), 1000.0);
        assert_eq!(parse_bytes("8G").unwrap(), 8.0 * 1024f64.powi(3));
        assert_eq!(parse_bytes("512m").unwrap(), 512.0 * 1024f64.powi(2));
        assert!(parse_bytes("lots").is_err() && parse_bytes("-1G").is_err() && parse_bytes("nanG").is_err());
    }
}
