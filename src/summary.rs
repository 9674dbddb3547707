//! `summary.json`: the figures of one run, for scripts and studies.
use serde::{Deserialize, Serialize};

use crate::assembly::system::System;
use crate::effects::Effects;
use crate::layout::BlockLayout;
use crate::parallel::Ctx;
use crate::post::Post;
pub use crate::post::{ErrorNorms, Probe};
use crate::problem::{Parts, Problem};
use crate::scene::Scene;
use crate::solve::Solution;

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
pub struct Times {
    pub mesh: f64,
    pub partition: f64,
    pub assemble: f64,
    pub solve_setup: f64,
    pub solve: f64,
    pub solve_phase: f64,
    pub output: f64,
    pub total: f64,
    /// The assemble stage's parts (max over ranks; 0 where a part is
    /// absent): K_I, the glue (M, R, W, A_Ξ), K_II, the matrix (rows
    /// merged, PETSc matrix, Dirichlet rows).
    #[serde(default)]
    pub assemble_fe: f64,
    #[serde(default)]
    pub assemble_glue: f64,
    #[serde(default)]
    pub assemble_efg: f64,
    #[serde(default)]
    pub assemble_matrix: f64,
}

impl Times {
    /// mesh, partition, assemble, solve_setup, solve, output, total: the
    /// columns of the studies' tables.
    pub fn columns(&self) -> [f64; 7] {
        [self.mesh, self.partition, self.assemble, self.solve_setup, self.solve, self.output, self.total]
    }

    /// The assemble stage's parts: FE, glue, EFG, matrix.
    pub fn assembly_columns(&self) -> [f64; 4] {
        [self.assemble_fe, self.assemble_glue, self.assemble_efg, self.assemble_matrix]
    }

    /// Phase times (already max over ranks: mesh, partition, assemble, solve,
    /// output), the solver's own split and the run's start (collective).
    pub fn new(
        ctx: &Ctx,
        phases: [f64; 5],
        assembly: crate::assembly::system::AssemblyTimes,
        solve: crate::solve::SolveTimes,
        start: std::time::Instant,
    ) -> Times {
        Times {
            assemble_fe: ctx.max(assembly.fe),
            assemble_glue: ctx.max(assembly.glue),
            assemble_efg: ctx.max(assembly.efg),
            assemble_matrix: ctx.max(assembly.matrix),
            mesh: phases[0],
            partition: phases[1],
            assemble: phases[2],
            solve_setup: ctx.max(solve.setup),
            solve: ctx.max(solve.solve),
            solve_phase: phases[3],
            output: phases[4],
            total: ctx.max(start.elapsed().as_secs_f64()),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Dofs {
    pub fe: usize,
    pub mf: usize,
    pub lm: usize,
    pub total: usize,
    /// The dofs of FE nodes held by Dirichlet conditions in every component,
    /// left out of the solved system (plain FE): it has total − held rows.
    #[serde(default)]
    pub held: usize,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Memory {
    pub peak_rss_bytes_per_rank: Vec<f64>,
    pub peak_rss_bytes_max: f64,
    pub bytes_per_dof: f64,
    /// AIJ storage of K: 8 B value + 4 B column index per nonzero, plus row pointers.
    pub matrix_bytes: f64,
    /// Resident memory when the summary was made (max over ranks): after a
    /// run in a long study, what the next run starts from.
    #[serde(default)]
    pub rss_bytes_now_max: f64,
    /// File descriptors open when the summary was made (max over ranks).
    #[serde(default)]
    pub open_files_max: usize,
    /// The peak resident size reached by the end of each phase (max over
    /// ranks): the phase where it last grows holds the peak.
    #[serde(default)]
    pub peak_by_phase: PhasePeaks,
}

/// Bytes per phase of a run (see [`Memory::peak_by_phase`]).
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct PhasePeaks {
    pub mesh: f64,
    pub partition: f64,
    pub assemble: f64,
    pub solve: f64,
    pub output: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Norms {
    pub displacement_l2: f64,
    pub displacement_max: f64,
    pub von_mises_max: f64,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub scene: String,
    pub file: String,
    pub ranks: usize,
    pub dim: usize,
    pub nodes: usize,
    pub cells: usize,
    pub dofs: Dofs,
    pub nnz: f64,
    pub mallocs: f64,
    pub edge_cut: usize,
    /// The solver preset (scene-file name).
    pub solver: String,
    /// Why femfree chose that preset, when the scene named none (coupled
    /// and 3D all-meshfree scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_chosen: Option<String>,
    pub ksp_type: String,
    pub pc_type: String,
    pub iterations: usize,
    pub converged: bool,
    pub reason: String,
    pub residual: f64,
    /// σ_max/σ_min of the preconditioned operator, estimated by the Krylov
    /// solver (absent for a direct solve).
    pub condition_estimate: Option<f64>,
    pub time_s: Times,
    pub memory: Memory,
    pub norms: Norms,
    pub error: Option<ErrorNorms>,
    pub effects: Vec<String>,
    /// Particles of the meshfree region (0 without one).
    pub particles: usize,
    /// The most particles one rank keeps: its own and those it reads (all
    /// of them on one rank; `Cloud::cut`).
    #[serde(default)]
    pub particles_kept_max: usize,
    /// The most FE cells one rank keeps: those around its own nodes and
    /// the cells of Ξ holding its particles (all of them on one rank;
    /// `Mesh::cut`; 0 without a mesh).
    #[serde(default)]
    pub cells_kept_max: usize,
    /// The most FE cells one rank made in the discretise stage: all of
    /// them, but for a plain FE scene's box on more than one rank, which
    /// each rank makes its part of (a Gmsh file is read whole on rank 0;
    /// 0 without a mesh).
    #[serde(default)]
    pub cells_made_max: usize,
    /// Crack visibility tests, summed over ranks (0 for a scene without a crack).
    pub visibility_tests: u64,
    /// Quadrature points integrated, summed over ranks (meshfree).
    pub quadrature_points: u64,
    /// Rows of the solution the post-process read from other ranks, summed
    /// over ranks (0 on one rank; x is never gathered whole).
    #[serde(default)]
    pub ghost_rows_read: u64,
    pub probes: Vec<Probe>,
    /// Coupled scenes: the figures of the glue.
    pub coupling: Option<CouplingFigures>,
    /// Scenes with a 2D crack tip: K_I, K_II and J at every tip.
    #[serde(default)]
    pub fracture: Option<crate::fracture::Fracture>,
    /// The meshfree region Ω_II, as named or as placed around the cracks.
    #[serde(default)]
    pub meshfree_region: Option<RegionFigures>,
}

/// The box Ω_II and its spacing; `placed` when femfree put it around the
/// cracks (`scene::place`), with the margin in FE cells of size `cell_size`.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct RegionFigures {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub spacing: f64,
    pub placed: bool,
    pub margin_cells: Option<f64>,
    pub cell_size: Option<f64>,
    /// A region placed around cracks far apart: its boxes (absent for one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub patches: Vec<PatchFigures>,
}

/// One box of a region made of several.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PatchFigures {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub spacing: f64,
}

/// The overlap, the transfer operator and the error on each side.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CouplingFigures {
    pub layers: usize,
    pub weights: crate::scene::Weights,
    pub partition: crate::scene::PartitionStrategy,
    /// How M and R were integrated (`coupling.transfer`).
    #[serde(default)]
    pub transfer: crate::scene::Transfer,
    pub overlap_cells: usize,
    pub multiplier_nodes: usize,
    /// Multiplier nodes each rank owns (a rank may own none of Ξ).
    pub multiplier_nodes_per_rank: Vec<usize>,
    /// max |π g − g| at the multiplier nodes for g = 1 and g = x_k.
    pub pi_reproduction_error: f64,
    pub error_fe: Option<ErrorNorms>,
    pub error_mf: Option<ErrorNorms>,
    /// The iterative saddle-point solve (preset "schur"); absent for MUMPS.
    pub saddle: Option<SaddleFigures>,
    /// The reduced system of the elimination (preset "eliminate"): its rows,
    /// the preconditioner's nonzeros, and the saddle point's residual at
    /// the recovered (u, λ).
    #[serde(default)]
    pub eliminated: Option<crate::solve::eliminate::Reduced>,
}

/// Iterations of the fieldsplit/Schur solve.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SaddleFigures {
    pub outer_iterations: usize,
    /// Total iterations of the u split's and the λ split's (Schur) solvers.
    pub split_iterations: Vec<usize>,
    pub split_iterations_per_outer: Vec<f64>,
    /// γ of the augmented Lagrangian.
    pub gamma: f64,
    pub matrix: String,
}

/// Everything a run's summary is made of.
pub struct Run<'a> {
    pub ctx: &'a Ctx,
    pub scene: &'a Scene,
    pub problem: &'a Problem,
    pub parts: &'a Parts,
    pub layout: &'a BlockLayout,
    pub system: &'a System,
    pub solution: &'a Solution,
    pub post: &'a Post,
    pub effects: &'a Effects,
    pub times: Times,
    pub peaks: PhasePeaks,
    /// ‖x‖₂ of the whole solution vector.
    pub u_norm: f64,
}

impl Summary {
    /// The relative L² error, NaN without an exact solution.
    pub fn l2_relative(&self) -> f64 {
        self.error.map_or(f64::NAN, |e| e.l2_relative)
    }

    /// The summary of a finished run (collective: sums and gathers).
    pub fn new(r: Run) -> Summary {
        let ctx = r.ctx;
        let [fe, mf, lm] = r.layout.total_dofs();
        let rss = ctx.all_gather(crate::parallel::peak_rss_bytes());
        let max = rss.iter().copied().fold(0.0, f64::max);
        let total: f64 = rss.iter().sum();
        let (report, mat) = (&r.solution.report, &r.system.stats);
        let mesh = r.problem.fe().map(|f| &f.mesh);
        let mfd = r.problem.mf();
        let visibility = mfd.map_or(0.0, |m| ctx.sum(m.cracks.tests() as f64)) as u64;
        Summary {
            scene: r.scene.name.clone(),
            file: r.scene.path.display().to_string(),
            ranks: ctx.size,
            dim: r.problem.dim(),
            nodes: mesh.map_or(0, |m| m.n_nodes()),
            cells: mesh.map_or(0, |m| m.n_cells()),
            dofs: Dofs { fe, mf, lm, total: r.layout.global_rows(), held: r.system.held },
            nnz: mat.nnz,
            mallocs: mat.mallocs,
            edge_cut: r.parts.edge_cut(),
            solver: r.scene.solver.preset.name().to_string(),
            solver_chosen: r.scene.solver.chosen.map(str::to_string),
            ksp_type: report.ksp_type.clone(),
            pc_type: report.pc_type.clone(),
            iterations: report.iterations,
            converged: report.converged,
            reason: report.reason.clone(),
            residual: report.residual,
            condition_estimate: report.condition(),
            time_s: r.times,
            memory: Memory {
                peak_rss_bytes_per_rank: rss,
                peak_rss_bytes_max: max,
                bytes_per_dof: total / (fe + mf) as f64,
                matrix_bytes: mat.nnz * 12.0 + (fe + mf + ctx.size) as f64 * 4.0,
                rss_bytes_now_max: ctx.max(crate::parallel::rss_bytes()),
                open_files_max: ctx.max(crate::parallel::open_files() as f64) as usize,
                peak_by_phase: r.peaks,
            },
            norms: Norms { displacement_l2: r.u_norm, displacement_max: r.post.u_max, von_mises_max: r.post.vm_max },
            error: r.post.errors,
            effects: r.effects.names(),
            particles: mfd.map_or(0, |m| m.cloud.len()),
            particles_kept_max: ctx.max(mfd.map_or(0, |m| m.cloud.kept_len()) as f64) as usize,
            cells_kept_max: ctx.max(mesh.map_or(0, |m| m.n_kept_cells()) as f64) as usize,
            cells_made_max: ctx.max(r.problem.fe().map_or(0, |f| f.cells_made) as f64) as usize,
            visibility_tests: visibility,
            quadrature_points: r.system.quadrature_points,
            ghost_rows_read: r.post.ghost_rows,
            probes: r.post.probes.clone(),
            fracture: r.post.fracture.clone(),
            meshfree_region: mfd.map(|m| RegionFigures {
                min: m.spec.min[..m.spec.dim].to_vec(),
                max: m.spec.max[..m.spec.dim].to_vec(),
                spacing: m.spec.spacing,
                placed: m.spec.placed.is_some(),
                margin_cells: m.spec.placed.map(|p| p.margin_cells),
                cell_size: m.spec.placed.map(|p| p.cell_size),
                patches: match &m.spec.patches[..] {
                    [_] => Vec::new(),
                    ps => ps
                        .iter()
                        .map(|p| PatchFigures { min: p.min[..m.spec.dim].to_vec(), max: p.max[..m.spec.dim].to_vec(), spacing: p.spacing })
                        .collect(),
                },
            }),
            coupling: r.problem.glue().map(|g| {
                let fig = r.post.glue.as_ref().expect("coupled");
                CouplingFigures {
                    layers: g.layers,
                    weights: g.weights,
                    partition: g.strategy,
                    transfer: g.transfer,
                    overlap_cells: g.ov.cells.len(),
                    multiplier_nodes: g.ov.nodes.len(),
                    multiplier_nodes_per_rank: r.layout.multipliers_per_rank(),
                    pi_reproduction_error: fig.pi_reproduction_error,
                    error_fe: fig.error_fe,
                    error_mf: fig.error_mf,
                    saddle: r.solution.saddle.as_ref().map(|s| SaddleFigures {
                        outer_iterations: s.outer.iterations,
                        split_iterations: s.split_iterations.clone(),
                        split_iterations_per_outer: s
                            .split_iterations
                            .iter()
                            .map(|&n| n as f64 / s.outer.iterations.max(1) as f64)
                            .collect(),
                        gamma: s.gamma * r.system.glue.as_ref().map_or(1.0, |g| g.scale),
                        matrix: s.matrix.to_string(),
                    }),
                    eliminated: r.solution.reduced,
                }
            }),
        }
    }

    /// Reads a finished run's `summary.json`.
    pub fn read(dir: &std::path::Path) -> Result<Summary, crate::output::OutputError> {
        let path = dir.join("summary.json");
        let err = |msg: String| crate::output::OutputError::Read { path: path.clone(), msg };
        let text = std::fs::read_to_string(&path).map_err(|e| err(e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| err(e.to_string()))
    }
}
