//! femfree: finite elements coupled with a meshfree method through an L²
//! transfer operator, on PETSc and MPI.
//!
//! One pipeline runs every scene; [`run`] reads as its stages:
//!
//! scene (TOML) → discretise ([`problem`]: plain FE, plain meshfree, or both
//! glued on the overlap Ξ) → partition (METIS) → block layout ([`layout`])
//! → assemble ([`assembly::system`]: K_I, K_II, M, R into PETSc, pattern
//! first) → solve ([`solve`]: KSP; for the saddle point fieldsplit/Schur, or the
//! constraint eliminated and CG on the SPD system left)
//! → post-process ([`post`]) → write ([`output`]: HDF5 + XDMF) → summary.
//!
//! `study` sweeps whole runs. All `unsafe` code lives in [`petsc`].
#![deny(unsafe_code)]

pub mod petsc;

// in the order data flows: the scene, the subdomains' pieces, the
// discretisation, partition and layout, assembly, solve, output, studies
pub mod parallel;
pub mod kept;
pub mod expr;
pub mod scene;
pub mod material;
pub mod thermal;
pub mod springs;
pub mod mesh;
pub mod particles;
pub mod crack;
pub mod exact;
pub mod fe;
pub mod mls;
pub mod sparse;
pub mod constraints;
pub mod partition;
pub mod layout;
pub mod efg;
pub mod coupling;
pub mod problem;
pub mod memory;
pub mod effects;
pub mod assembly;
pub mod solve;
pub mod fracture;
pub mod growth;
pub mod post;
pub mod output;
pub mod summary;
pub mod study;

use std::path::PathBuf;
use std::time::Instant;

use effects::Effects;
use layout::BlockLayout;
use parallel::Ctx;
use petsc::Stage;
use summary::Summary;

/// Every failure of a run. `Agreed` is an error that all ranks know about
/// (see [`Ctx::agree`]); the others may be local to one rank.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Scene(#[from] scene::SceneError),
    #[error(transparent)]
    Mesh(#[from] mesh::MeshError),
    #[error(transparent)]
    Partition(#[from] partition::PartitionError),
    #[error(transparent)]
    Constraints(#[from] constraints::ConstraintError),
    #[error(transparent)]
    Memory(#[from] memory::MemoryError),
    #[error(transparent)]
    Assembly(#[from] assembly::AssemblyError),
    #[error(transparent)]
    Solve(#[from] solve::SolveError),
    #[error(transparent)]
    Output(#[from] output::OutputError),
    #[error(transparent)]
    Petsc(#[from] petsc::PetscError),
    #[error(transparent)]
    Particles(#[from] particles::ParticleError),
    #[error(transparent)]
    Mls(#[from] mls::MlsError),
    #[error(transparent)]
    Coupling(#[from] coupling::CouplingError),
    #[error(transparent)]
    Crack(#[from] crack::CrackError),
    #[error(transparent)]
    Growth(#[from] growth::GrowthError),
    #[error(transparent)]
    Study(#[from] study::StudyError),
    #[error(transparent)]
    InfSup(#[from] study::infsup::InfSupError),
    /// An error of `rank` that every rank now holds: its [`Error::kind`]
    /// and its message.
    #[error("{message}")]
    Agreed { rank: usize, kind: String, message: String },
    /// A failure injected by the tests of failure handling (`FEMFREE_FAULT`).
    #[error("{0}")]
    Injected(String),
}

impl Error {
    /// What went wrong, as `stage.Variant` (e.g. `mls.SingularMoment`,
    /// `coupling.CrackInOverlap`): kept when the ranks agree on an error, so
    /// callers match kinds, not message text.
    pub fn kind(&self) -> String {
        fn k<'a, E>(stage: &str, e: &'a E) -> String
        where
            &'a E: Into<&'static str>,
        {
            format!("{stage}.{}", e.into())
        }
        match self {
            Error::Scene(e) => k("scene", e),
            Error::Mesh(e)
            | Error::Assembly(assembly::AssemblyError::Mesh(e))
            | Error::Constraints(constraints::ConstraintError::Mesh(e)) => k("mesh", e),
            Error::Constraints(e) => k("constraints", e),
            Error::Memory(e) => k("memory", e),
            Error::Partition(e) => k("partition", e),
            Error::Assembly(assembly::AssemblyError::Petsc(_)) | Error::Solve(solve::SolveError::Petsc(_)) | Error::Petsc(_) => {
                "petsc".into()
            }
            Error::Solve(e) => k("solve", e),
            Error::Output(e) => k("output", e),
            Error::Particles(e) => k("particles", e),
            Error::Mls(e) | Error::Coupling(coupling::CouplingError::Mls(e)) => k("mls", e),
            Error::Coupling(e) => k("coupling", e),
            Error::Crack(e) => k("crack", e),
            Error::Growth(e) => k("growth", e),
            Error::Study(e) => k("study", e),
            Error::InfSup(e) => k("infsup", e),
            Error::Agreed { kind, .. } => kind.clone(),
            Error::Injected(_) => "injected".into(),
        }
    }

    /// The error as agreed by all ranks (collective): for an error that every
    /// rank raises alike, such as a bad command-line value.
    pub fn agreed(self, ctx: &Ctx) -> Error {
        ctx.agree::<()>(Err(self)).expect_err("an error stays an error")
    }

    /// True when every rank holds this error, so rank 0 may report it alone
    /// and all ranks exit normally; otherwise the job must be aborted.
    pub fn is_collective(&self) -> bool {
        matches!(
            self,
            Error::Agreed { .. } | Error::Solve(solve::SolveError::Diverged { .. }) | Error::Study(study::StudyError::CasesFailed { .. })
        )
    }
}

/// What `femfree run` was asked to do.
#[derive(Clone, Debug, Default)]
pub struct RunArgs {
    /// The scene file; `None` runs the built-in default scene.
    pub scene: Option<PathBuf>,
    pub out: Option<PathBuf>,
    pub set: Vec<String>,
    pub quiet: bool,
    /// PETSc options from the command line, inserted last so they win.
    pub petsc: Vec<String>,
    /// The memory each rank may use (bytes), instead of what the machine
    /// says (`--max-memory`).
    pub max_memory: Option<f64>,
}

/// The five phases of a run: PETSc log stages (`-log_view`), progress
/// lines on rank 0 and the summary's times.
pub(crate) struct Clock<'a> {
    ctx: &'a Ctx,
    on: bool,
    stages: Vec<Stage>,
    start: Instant,
    times: [f64; 5],
    peaks: [f64; 5],
}

/// The run's phases, in order.
#[derive(Clone, Copy)]
pub(crate) enum Phase {
    Mesh,
    Partition,
    Assemble,
    Solve,
    Output,
}

impl<'a> Clock<'a> {
    pub(crate) fn start(ctx: &'a Ctx, on: bool) -> Result<Clock<'a>, Error> {
        let stages = ["femfree mesh", "femfree partition", "femfree assemble", "femfree solve", "femfree output"]
            .iter()
            .map(|s| Stage::register(s))
            .collect::<Result<_, _>>()?;
        Ok(Clock { ctx, on, stages, start: Instant::now(), times: [0.0; 5], peaks: [0.0; 5] })
    }

    /// Runs one phase inside its log stage; its time is the max over ranks,
    /// and rank 0 prints `name`, the time and `detail` of the result.
    pub(crate) fn phase<T>(
        &mut self,
        p: Phase,
        name: &str,
        f: impl FnOnce() -> Result<T, Error>,
        detail: impl FnOnce(&T) -> String,
    ) -> Result<T, Error> {
        let t0 = Instant::now();
        let g = self.stages[p as usize].enter()?;
        let r = f()?;
        drop(g);
        let dt = self.ctx.max(t0.elapsed().as_secs_f64());
        self.times[p as usize] += dt;
        let peak = self.ctx.max(parallel::peak_rss_bytes());
        self.peaks[p as usize] = peak;
        // the freed heap back to the system: the next phase's large
        // arrays are fresh mappings that could not reuse it
        petsc::release_free_heap();
        if self.on && self.ctx.rank == 0 {
            println!("femfree: {name:<10} {dt:8.3} s  {}  [peak {}]", detail(&r), memory::Bytes(peak));
        }
        Ok(r)
    }

    pub(crate) fn times(&self, assembly: assembly::system::AssemblyTimes, solve: solve::SolveTimes) -> summary::Times {
        summary::Times::new(self.ctx, self.times, assembly, solve, self.start)
    }

    /// The peak resident size reached by the end of each phase (max over
    /// ranks): the phase where it last grows holds the run's peak.
    pub(crate) fn peaks(&self) -> summary::PhasePeaks {
        let [mesh, partition, assemble, solve, output] = self.peaks;
        summary::PhasePeaks { mesh, partition, assemble, solve, output }
    }
}

/// Reads and validates the scene (collective, no PETSc), and checks that
/// its output folder can be written.
pub fn load_scene(ctx: &Ctx, args: &RunArgs) -> Result<scene::Scene, Error> {
    let loaded = match &args.scene {
        Some(p) => scene::load(p, &args.set),
        None => scene::load_text(std::path::Path::new(scene::BUILTIN_PATH), scene::BUILTIN, &args.set),
    };
    let mut scene = ctx.agree(loaded.map_err(Error::from))?;
    if let Some(o) = &args.out {
        scene.output_dir = o.clone();
    }
    ctx.agree(if ctx.rank == 0 { output::preflight(&scene.output_dir).map_err(Error::from) } else { Ok(()) })?;
    // the memory guard, before anything large is allocated
    let size = memory::size(&scene);
    ctx.agree(memory::guard(&size, ctx.size, ctx.ranks_on_node(), args.max_memory).map_err(Error::from))?;
    Ok(scene)
}

/// `femfree run`: the whole pipeline, for any scene; a scene with
/// `[growth]` runs it once per growth step ([`growth`]). Collective over `ctx`.
pub fn run(ctx: &Ctx, args: &RunArgs) -> Result<Summary, Error> {
    let scene = load_scene(ctx, args)?;
    match scene.growth {
        Some(_) => growth::grow(ctx, args, &scene),
        None => run_once(ctx, args, scene),
    }
}

/// One pass of the pipeline over `scene` (loaded from `args` by [`load_scene`]).
pub(crate) fn run_once(ctx: &Ctx, args: &RunArgs, mut scene: scene::Scene) -> Result<Summary, Error> {
    let mut clock = Clock::start(ctx, !args.quiet)?;
    let mut fx = Effects::default();
    let mut problem = clock.phase(Phase::Mesh, "discretise", || problem::discretise(ctx, &scene), |p| p.describe())?;
    let chosen = scene.solver.preset;
    ctx.agree(problem::settle_solver(&mut scene, &problem).map_err(Error::from))?;
    if scene.solver.preset != chosen {
        // the route without the elimination may take more (in 2D one
        // factorisation): the guard again, on the built counts
        let size = memory::built(&scene, &problem);
        ctx.agree(memory::guard(&size, ctx.size, ctx.ranks_on_node(), args.max_memory).map_err(Error::from))?;
    }
    // the parts (a mesh made by parts brings its own); where the
    // post-process will look, planned on the whole mesh and cloud (on a
    // mesh made by parts, within the part); then each rank keeps the FE
    // cells and the particles it reads
    let (parts, reach, _) = clock.phase(
        Phase::Partition,
        "partition",
        || {
            let parts = problem::partition(ctx, &mut problem)?;
            let said = parts.describe(&problem);
            let reach = post::Reach::new(ctx, &scene, &problem, &parts);
            let (cells, particles) = problem.keep_own(ctx, &parts, &reach);
            let kept = |n: Option<usize>, what: &str| n.map_or(String::new(), |n| format!("; at most {n} {what} kept on a rank"));
            Ok((parts, reach, format!("{said}{}{}", kept(cells, "cells"), kept(particles, "particles"))))
        },
        |(_, _, said)| said.clone(),
    )?;
    let layout = BlockLayout::new(problem.dim(), ctx.rank, ctx.size, parts.fe.as_ref(), parts.mf.as_ref(), problem.band_nodes());
    let mut system = clock.phase(
        Phase::Assemble,
        "assemble",
        || assembly::system::assemble(ctx, &scene, &problem, &parts, &layout, &mut fx),
        |s| describe_system(&layout, s),
    )?;
    let solution = clock.phase(
        Phase::Solve,
        "solve",
        || {
            parallel::injected_fault(ctx.rank, "solve")?;
            solve::solve_problem(ctx, &scene, &args.petsc, &problem, &parts, &layout, &mut system)
        },
        |s| s.describe(),
    )?;
    let (post, files) = clock.phase(
        Phase::Output,
        "output",
        || {
            let post = post::post_process(ctx, &scene, &problem, &parts, &layout, &system, &system.x, &reach)?;
            let files = output::write(ctx, &scene.output_dir, &post.grids)?;
            Ok((post, files))
        },
        |(p, _)| format!("{}, {} rows of x read from other ranks", scene.output_dir.display(), p.ghost_rows),
    )?;
    if scene.exact.is_some() {
        fx.add("exact_error");
    }
    if post.fracture.is_some() {
        fx.add("stress_intensity");
    }
    let u_norm = system.x.norm2()?;
    let times = clock.times(system.times, solution.times);
    let summary = Summary::new(summary::Run {
        ctx,
        scene: &scene,
        problem: &problem,
        parts: &parts,
        layout: &layout,
        system: &system,
        solution: &solution,
        post: &post,
        effects: &fx,
        times,
        peaks: clock.peaks(),
        u_norm,
    });
    ctx.agree(files.commit(ctx, &summary).map_err(Error::from))?;
    if !args.quiet && ctx.rank == 0 {
        if let Some(e) = &summary.error {
            println!(
                "femfree: error      L2 {:.6e} (relative {:.3e}), H1 {:.6e} (relative {:.3e})",
                e.l2, e.l2_relative, e.h1, e.h1_relative
            );
        }
        for t in summary.fracture.iter().flat_map(|f| &f.tips) {
            let k3 = t.k_iii.map(|k| format!(", K_III {k:.6e}")).unwrap_or_default();
            let at = if t.k_iii.is_some() { &t.position[..] } else { &t.position[..2] };
            println!(
                "femfree: tip        crack[{}] at {:?}: K_I {:.6e}, K_II {:.6e}{k3}, J {:.6e} (from K {:.6e})",
                t.crack, at, t.k_i, t.k_ii, t.j, t.j_from_k
            );
        }
        println!("femfree: wrote {}/fields.xdmf (open it in ParaView) and summary.json", scene.output_dir.display());
    }
    Ok(summary)
}

/// The assembly's progress line.
fn describe_system(layout: &BlockLayout, s: &assembly::system::System) -> String {
    let [fe, mf, lm] = layout.total_dofs();
    let n = layout.global_rows();
    let mut t = format!("{n} dofs");
    if [fe, mf, lm].iter().filter(|&&x| x > 0).count() > 1 {
        t += &format!(" (FE {fe}, MLS {mf}, λ {lm})");
    }
    if s.held > 0 {
        t += &format!(", {} held by Dirichlet conditions and left out", s.held);
    }
    t += &format!(", {:.0} nonzeros ({:.0} per row), {} mallocs", s.stats.nnz, s.stats.nnz / (n - s.held).max(1) as f64, s.stats.mallocs);
    if s.quadrature_points > 0 {
        t += &format!(", {} quadrature points", s.quadrature_points);
    }
    let a = &s.times;
    if a.glue > 0.0 || a.efg > 0.0 {
        t += &format!("; rank 0: FE {:.2} s, glue {:.2} s, EFG {:.2} s, matrix {:.2} s", a.fe, a.glue, a.efg, a.matrix);
    }
    t
}

/// `femfree check`: the memory guard, then the discretise, partition and
/// layout stages without solving (no PETSc): the scene, its sizes as
/// `femfree run` will report them, its nonzeros and its memory per rank.
pub fn check(ctx: &Ctx, args: &RunArgs) -> Result<(), Error> {
    let mut scene = load_scene(ctx, args)?;
    let mut problem = problem::discretise(ctx, &scene)?;
    ctx.agree(problem::settle_solver(&mut scene, &problem).map_err(Error::from))?;
    if let Some(mf) = problem.mf() {
        // every quadrature point's moment matrix, the cells split over the ranks
        ctx.agree(problem::check_moments(ctx, mf, problem.glue()).map_err(Error::from))?;
    }
    let parts = problem::partition(ctx, &mut problem)?;
    let layout = BlockLayout::new(problem.dim(), ctx.rank, ctx.size, parts.fe.as_ref(), parts.mf.as_ref(), problem.band_nodes());
    let nnz = problem::nonzeros(ctx, &problem, &layout);
    let (size, (limit, src)) = (memory::built(&scene, &problem), memory::limit(args.max_memory, ctx.ranks_on_node()));
    if ctx.rank == 0 {
        let [fe, mf, lm] = layout.total_dofs();
        let total = layout.global_rows();
        println!("scene      {} ({})", scene.name, scene.path.display());
        if let Some(f) = problem.fe() {
            let m = &f.mesh;
            println!("mesh       {}D, {} nodes, {} cells, boundaries: {}", m.dim, m.n_nodes(), m.n_cells(), m.boundary_names.join(", "));
        }
        if let Some(m) = problem.mf() {
            println!("meshfree   {}D, {}", m.spec.dim, m.describe());
            if let Some(p) = m.spec.placed {
                println!(
                    "region     placed around the cracks: {}, {} FE cells of {:.4} around them, δ = {:.5}",
                    m.spec.boxes_text(),
                    p.margin_cells,
                    p.cell_size,
                    m.spec.spacing
                );
            }
            println!("cracks     {}", m.cracks.list.len());
        }
        if let Some(g) = problem.glue() {
            println!("overlap    {} cells of Ξ ({} layers), {} multiplier nodes", g.ov.cells.len(), g.layers, g.ov.nodes.len());
        }
        if let Some(g) = scene.growth {
            println!("growth     {} steps of {} (each a run like this one, the region placed anew)", g.steps, g.increment);
        }
        println!("dofs       fe {fe}, mf {mf}, lm {lm}, total {total}");
        println!(
            "memory     about {} peak per rank on {} rank(s) (the guard's model on the built counts), {} available per rank ({src})",
            memory::Bytes(size.per_rank(ctx.size)),
            ctx.size,
            memory::Bytes(limit)
        );
        println!("nonzeros   about {nnz} ({:.1} per row)", nnz as f64 / total as f64);
        let why = scene.solver.chosen.map(|w| format!("; chosen by femfree: {w}")).unwrap_or_default();
        println!("solver     {} (rtol {:e}, max_it {}{why})", scene.solver.preset.name(), scene.solver.rtol, scene.solver.max_it);
        let mut fx = assembly::system::terms(&scene, &problem);
        if scene.exact.is_some() {
            fx.add("exact_error");
        }
        if problem.mf().is_some_and(fracture::applies) {
            fx.add("stress_intensity");
        }
        println!("effects    {}", fx.names().join(", "));
        println!("output     {}", scene.output_dir.display());
        println!("ok");
    }
    Ok(())
}

/// The largest relative difference between two finished runs' displacement
/// fields (FE nodes and particles, whichever both wrote), with its max abs,
/// size and field; the multipliers are printed when `print`, not judged: at
/// nodes where both sides hold a Dirichlet condition they are not unique
/// (README).
pub fn displacement_difference(
    a: &std::path::Path,
    b: &std::path::Path,
    print: bool,
) -> Result<(f64, f64, usize, &'static str), output::OutputError> {
    for dir in [a, b] {
        if !dir.join("fields.h5").is_file() {
            let why = if dir.is_dir() { "holds no fields.h5: not a finished run" } else { "does not exist" };
            return Err(output::OutputError::Read {
                path: dir.to_path_buf(),
                msg: format!("{why}; give two output folders of `femfree run`"),
            });
        }
    }
    let mut worst: Option<(f64, f64, usize, &'static str)> = None;
    let mut lines = Vec::new();
    for name in ["point/displacement", "particles/displacement", "point/lambda"] {
        let (fa, fb) = (a.join("fields.h5"), b.join("fields.h5"));
        let (Ok(ua), Ok(ub)) = (output::read_f64(&fa, name), output::read_f64(&fb, name)) else { continue };
        if ua.len() != ub.len() {
            return Err(output::OutputError::Differs {
                a: a.to_path_buf(),
                b: b.to_path_buf(),
                msg: format!("{name}: {} values against {}: not the same discretisation", ub.len(), ua.len()),
            });
        }
        let diff = ua.iter().zip(&ub).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt();
        let norm = ua.iter().map(|x| x * x).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
        let maxabs = ua.iter().zip(&ub).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
        lines.push(format!("{name}: relative difference {:.3e} (max abs {maxabs:.3e}, {} values)", diff / norm, ua.len()));
        if name != "point/lambda" && worst.is_none_or(|w| diff / norm > w.0) {
            worst = Some((diff / norm, maxabs, ua.len(), name));
        }
    }
    // one line per field when there are several; the verdict line follows
    if print && lines.len() > 1 {
        lines.iter().for_each(|l| println!("{l}"));
    }
    worst.ok_or_else(|| output::OutputError::Differs {
        a: a.to_path_buf(),
        b: b.to_path_buf(),
        msg: "no displacement field in both fields.h5".into(),
    })
}

/// `femfree compare`: relative difference of the displacement of two runs.
pub fn compare(ctx: &Ctx, a: &std::path::Path, b: &std::path::Path, tol: f64) -> Result<(), Error> {
    let r = if ctx.rank == 0 {
        displacement_difference(a, b, true).and_then(|(rel, maxabs, n, name)| {
            println!("relative difference {rel:.3e} (max abs {maxabs:.3e}, {n} values, {name})");
            if rel > tol {
                return Err(output::OutputError::Differs {
                    a: a.to_path_buf(),
                    b: b.to_path_buf(),
                    msg: format!("{name} differs by {rel:.3e} relative, above --tol {tol:e}"),
                });
            }
            Ok(())
        })
    } else {
        Ok(())
    };
    ctx.agree(r.map_err(Error::from))
}
