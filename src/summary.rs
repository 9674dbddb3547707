//! `summary.json`: the figures of one run, for scripts and studies.
use serde::Serialize;

use crate::parallel::Ctx;
use crate::petsc::{MatStats, SolveReport};
use crate::scene::Scene;

#[derive(Clone, Copy, Debug, Serialize)]
pub struct ErrorNorms {
    pub l2: f64,
    pub h1: f64,
    pub l2_relative: f64,
    pub h1_relative: f64,
}

#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Times {
    pub mesh: f64,
    pub partition: f64,
    pub assemble: f64,
    pub solve_setup: f64,
    pub solve: f64,
    pub solve_phase: f64,
    pub output: f64,
    pub total: f64,
}

impl Times {
    /// Phase times (already max over ranks: mesh, partition, assemble, solve,
    /// output), the solver's own split and the run's start (collective).
    pub fn new(ctx: &Ctx, phases: [f64; 5], solve: crate::solve::SolveTimes, start: std::time::Instant) -> Times {
        Times {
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

#[derive(Debug, Serialize)]
pub struct Dofs {
    pub fe: usize,
    pub mf: usize,
    pub lm: usize,
    pub total: usize,
}

#[derive(Debug, Serialize)]
pub struct Memory {
    pub peak_rss_bytes_per_rank: Vec<f64>,
    pub peak_rss_bytes_max: f64,
    pub bytes_per_dof: f64,
    /// AIJ storage of K: 8 B value + 4 B column index per nonzero, plus row pointers.
    pub matrix_bytes: f64,
}

#[derive(Debug, Serialize)]
pub struct Norms {
    pub displacement_l2: f64,
    pub displacement_max: f64,
    pub von_mises_max: f64,
}

#[derive(Debug, Serialize)]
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
    pub solver: String,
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
    pub effects: Vec<&'static str>,
    /// Particles of the meshfree region (0 without one).
    pub particles: usize,
    /// Crack visibility tests, summed over ranks (0 for a scene without a crack).
    pub visibility_tests: u64,
    /// Quadrature points integrated, summed over ranks (meshfree).
    pub quadrature_points: u64,
    pub probes: Vec<Probe>,
    /// Coupled scenes: the figures of the glue.
    pub coupling: Option<CouplingFigures>,
}

/// The overlap, the transfer operator and the error on each side.
#[derive(Debug, Clone, Serialize)]
pub struct CouplingFigures {
    pub layers: usize,
    pub weights: crate::scene::Weights,
    pub partition: crate::scene::PartitionStrategy,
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
}

/// Iterations of the fieldsplit/Schur solve.
#[derive(Debug, Clone, Serialize)]
pub struct SaddleFigures {
    pub outer_iterations: usize,
    /// Total iterations of the u split's and the λ split's (Schur) solvers.
    pub split_iterations: Vec<usize>,
    pub split_iterations_per_outer: Vec<f64>,
    /// γ of the augmented Lagrangian.
    pub gamma: f64,
    pub matrix: &'static str,
}

/// The displacement at a probe point of the scene.
#[derive(Debug, Clone, Serialize)]
pub struct Probe {
    pub point: [f64; 3],
    pub displacement: [f64; 3],
}

/// Sizes of the discretisation, for the summary.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sizes {
    pub dim: usize,
    pub nodes: usize,
    pub cells: usize,
    pub particles: usize,
    pub fe_dofs: usize,
    pub mf_dofs: usize,
    pub edge_cut: usize,
    pub visibility_tests: u64,
    pub quadrature_points: u64,
}

pub struct Inputs<'a> {
    pub ctx: &'a Ctx,
    pub scene: &'a Scene,
    pub sizes: Sizes,
    pub probes: Vec<Probe>,
    pub effects: Vec<&'static str>,
    pub mat: MatStats,
    pub report: &'a SolveReport,
    pub times: Times,
    pub rss: Vec<f64>,
    pub errors: Option<ErrorNorms>,
    pub u_norm: f64,
    pub u_max: f64,
    pub vm_max: f64,
}

impl Summary {
    pub fn new(i: Inputs) -> Summary {
        let z = i.sizes;
        let fe = z.fe_dofs + z.mf_dofs;
        let max = i.rss.iter().copied().fold(0.0, f64::max);
        let total: f64 = i.rss.iter().sum();
        Summary {
            scene: i.scene.name.clone(),
            file: i.scene.path.display().to_string(),
            ranks: i.ctx.size,
            dim: z.dim,
            nodes: z.nodes,
            cells: z.cells,
            dofs: Dofs { fe: z.fe_dofs, mf: z.mf_dofs, lm: 0, total: fe },
            nnz: i.mat.nnz,
            mallocs: i.mat.mallocs,
            edge_cut: z.edge_cut,
            solver: format!("{:?}", i.scene.solver.preset).to_lowercase(),
            ksp_type: i.report.ksp_type.clone(),
            pc_type: i.report.pc_type.clone(),
            iterations: i.report.iterations,
            converged: i.report.converged,
            reason: i.report.reason.clone(),
            residual: i.report.residual,
            condition_estimate: i.report.condition(),
            time_s: i.times,
            memory: Memory {
                peak_rss_bytes_per_rank: i.rss,
                peak_rss_bytes_max: max,
                bytes_per_dof: total / fe as f64,
                matrix_bytes: i.mat.nnz * 12.0 + (fe + i.ctx.size) as f64 * 4.0,
            },
            norms: Norms { displacement_l2: i.u_norm, displacement_max: i.u_max, von_mises_max: i.vm_max },
            error: i.errors,
            effects: i.effects,
            particles: z.particles,
            visibility_tests: z.visibility_tests,
            quadrature_points: z.quadrature_points,
            probes: i.probes,
            coupling: None,
        }
    }
}
