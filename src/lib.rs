//! femfree: finite elements coupled with a meshfree method through an L²
//! transfer operator, on PETSc and MPI.
//!
//! The data flow, in the order of the modules below and of [`run`]:
//!
//! scene (TOML) → mesh → METIS partition → assembly of K_I and f_I into
//! PETSc (pattern first) → KSP solve → post-processing → HDF5 + XDMF + summary.
//!
//! Coupled scenes (`run_coupled`) add the overlap, M and R and solve the
//! saddle point (`solve::saddle`); `study` sweeps whole runs.
//!
//! All `unsafe` code lives in [`petsc`].
#![deny(unsafe_code)]

pub mod petsc;

pub mod assembly;
pub mod coupling;
pub mod crack;
pub mod efg;
pub mod exact;
pub mod fe;
pub mod mesh;
pub mod mls;
pub mod output;
pub mod parallel;
pub mod particles;
pub mod partition;
pub(crate) mod run_coupled;
mod run_mf;
pub mod scene;
pub mod solve;
pub mod study;
pub mod summary;

use std::path::PathBuf;
use std::time::Instant;

use assembly::Layout;
use parallel::Ctx;
use petsc::{Int, Stage, Vector};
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
    Study(#[from] study::StudyError),
    #[error(transparent)]
    InfSup(#[from] study::infsup::InfSupError),
    #[error("{message}")]
    Agreed { rank: usize, message: String },
}

impl Error {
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
}

/// Rank-0 progress lines, one per phase, unless quiet.
pub(crate) struct Progress {
    pub(crate) on: bool,
    pub(crate) t: Instant,
}

impl Progress {
    pub(crate) fn phase(&mut self, ctx: &Ctx, name: &str, detail: impl FnOnce() -> String) -> f64 {
        let dt = ctx.max(self.t.elapsed().as_secs_f64());
        if self.on && ctx.rank == 0 {
            println!("femfree: {name:<10} {dt:8.3} s  {}", detail());
        }
        self.t = Instant::now();
        dt
    }
}

/// Reads and validates a scene and its mesh (collective, no PETSc).
pub fn prepare(ctx: &Ctx, args: &RunArgs) -> Result<(scene::Scene, mesh::Mesh), Error> {
    let scene = load_scene(ctx, args)?;
    let mesh = ctx.agree(build_mesh(&scene))?;
    Ok((scene, mesh))
}

/// Reads and validates the scene (collective, no PETSc).
pub fn load_scene(ctx: &Ctx, args: &RunArgs) -> Result<scene::Scene, Error> {
    let loaded = match &args.scene {
        Some(p) => scene::load(p, &args.set),
        None => scene::load_text(std::path::Path::new(scene::BUILTIN_PATH), scene::BUILTIN, &args.set),
    };
    let mut scene = ctx.agree(loaded.map_err(Error::from))?;
    if let Some(o) = &args.out {
        scene.output_dir = o.clone();
    }
    Ok(scene)
}

pub(crate) fn build_mesh(scene: &scene::Scene) -> Result<mesh::Mesh, Error> {
    let m = match scene.mesh.as_ref().expect("an FE scene") {
        scene::MeshSpec::Box { min, max, cells } => mesh::box_mesh(*min, *max, cells),
        scene::MeshSpec::Gmsh { file } => mesh::read_gmsh(file)?,
    };
    // Degenerate cells are found here, on every rank alike, not mid-assembly.
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    for c in 0..m.n_cells() {
        m.cell_coords(c, &mut x);
        if fe::p1_gradients(m.dim, &x, &mut g).is_none() {
            return Err(mesh::MeshError::Degenerate { cell: c, volume: 0.0 }.into());
        }
    }
    for (k, n) in scene.neumann.iter().enumerate() {
        m.boundary_id(&n.boundary, &format!("neumann[{k}].boundary"))?;
    }
    Ok(m)
}

/// The effects this scene simulates (only these run).
pub fn effects(scene: &scene::Scene) -> Vec<&'static str> {
    let mut e = vec![];
    if scene.mesh.is_some() {
        e.push("fe_elasticity");
    }
    if let Some(mf) = &scene.meshfree {
        e.push("mls_elasticity");
        e.push("nitsche_dirichlet");
        if matches!(mf.placement, particles::Placement::Jittered { .. }) {
            e.push("jittered_particles");
        }
    }
    if let Some(c) = &scene.coupling {
        e.push(match c.weights {
            scene::Weights::Ramp => "coupling_ramp",
            scene::Weights::Half => "coupling_half",
            scene::Weights::None => "coupling_unweighted",
        });
        e.retain(|x| *x != "nitsche_dirichlet");
    }
    for c in &scene.cracks {
        e.push(match c.criterion {
            crack::Criterion::Visibility => "crack_visibility",
            crack::Criterion::Diffraction => "crack_diffraction",
        });
    }
    if scene.body_force.is_some() {
        e.push("body_force");
    }
    if !scene.neumann.is_empty() {
        e.push("traction");
    }
    if scene.exact.is_some() {
        e.push("exact_error");
    }
    e
}

/// `femfree run`: the whole pipeline. Collective over `ctx`.
pub fn run(ctx: &Ctx, args: &RunArgs) -> Result<Summary, Error> {
    let t_total = Instant::now();
    let mut pr = Progress { on: !args.quiet, t: Instant::now() };
    let stages: Vec<Stage> = ["femfree mesh", "femfree partition", "femfree assemble", "femfree solve", "femfree output"]
        .iter()
        .map(|s| Stage::register(s))
        .collect::<Result<_, _>>()?;

    // scene → mesh (or → particles: a scene without a mesh is plain meshfree)
    let g = stages[0].enter()?;
    let scene = load_scene(ctx, args)?;
    ctx.agree(if ctx.rank == 0 { output::preflight(&scene.output_dir).map_err(Error::from) } else { Ok(()) })?;
    if scene.coupling.is_some() {
        drop(g);
        return run_coupled::run(ctx, args, scene, &stages, pr, t_total);
    }
    if scene.meshfree.is_some() {
        drop(g);
        return run_mf::run(ctx, args, scene, &stages, pr, t_total);
    }
    let mesh = ctx.agree(build_mesh(&scene))?;
    let constraints = ctx.agree(assembly::dirichlet_constraints(&scene, &mesh).map_err(Error::from))?;
    let node_cells = mesh.node_cells();
    let graph = mesh.node_graph(&node_cells);
    drop(g);
    let t_mesh = pr.phase(ctx, "mesh", || format!("{} nodes, {} cells ({}D)", mesh.n_nodes(), mesh.n_cells(), mesh.dim));

    // → partition
    let g = stages[1].enter()?;
    let part = ctx.agree(partition::partition(&mesh, &graph, &ctx.world).map_err(Error::from))?;
    let layout = Layout::new(&mesh, &part, ctx.rank);
    let cells = assembly::owned_cells(&part, ctx.rank);
    drop(g);
    let t_part = pr.phase(ctx, "partition", || format!("METIS, {} parts, edge cut {}", part.parts, part.edge_cut));

    // → assembly
    let g = stages[2].enter()?;
    let d = mesh.dim;
    let pattern = assembly::BlockPattern::new(&graph, &part, &layout);
    let mut a = assembly::assemble_stiffness(&mesh, &part, &layout, &pattern, &node_cells, &scene.material)?;
    let mut b = Vector::mpi(layout.local_dofs(), d)?;
    b.set_all(0.0)?;
    assembly::assemble_loads(&scene, &mesh, &node_cells, &part, ctx.rank, &cells, None, &mut b)?;
    let mut x = b.duplicate()?;
    let (rows, vals): (Vec<Int>, Vec<f64>) = constraints
        .iter()
        .filter(|c| layout.nodes.contains(&(part.new_of_old[c.node as usize] as usize)))
        .map(|c| ((part.new_of_old[c.node as usize] as usize * d + c.comp as usize) as Int, c.value))
        .unzip();
    apply_dirichlet(ctx, &mut a, &mut b, &mut x, &rows, &vals, layout.global_dofs())?;
    rigid_body_modes(&mut a, &b, &layout, &part, &mesh.coords)?;
    let mat_stats = a.stats()?;
    drop(g);
    let t_asm = pr
        .phase(ctx, "assemble", || format!("{} dofs, {:.0} nonzeros, {} mallocs", layout.global_dofs(), mat_stats.nnz, mat_stats.mallocs));

    // → solve
    let (report, st, t_solve) = solve_stage(ctx, args, &scene, stages[3], &mut pr, &a, &b, &mut x)?;

    // → post-processing and output
    let g = stages[4].enter()?;
    let mut need: Vec<u32> = cells.iter().flat_map(|&c| mesh.cell(c as usize).iter().copied()).collect();
    need.sort_unstable();
    need.dedup();
    let new_of_old = &part.new_of_old;
    let idx: Vec<Int> = need.iter().flat_map(|&n| (0..d).map(move |k| (new_of_old[n as usize] as usize * d + k) as Int)).collect();
    let vals = x.gather(&idx)?;
    let mut slot = vec![u32::MAX; mesh.n_nodes()];
    for (i, &n) in need.iter().enumerate() {
        slot[n as usize] = i as u32;
    }
    let cell_u = |c: usize| {
        let mut u = [[0.0; 3]; 4];
        for (a_, &n) in mesh.cell(c).iter().enumerate() {
            let s = slot[n as usize] as usize;
            u[a_][..d].copy_from_slice(&vals[s * d..(s + 1) * d]);
        }
        u
    };
    let cf = fe::post::cell_fields(&mesh, &cells, &scene.material, cell_u);
    let errors = scene.exact.as_ref().map(|e| {
        let s = fe::post::error_sums(&mesh, &cells, e, cell_u);
        let (l2, h1, el2, eh1) = (ctx.sum(s.l2).sqrt(), ctx.sum(s.h1).sqrt(), ctx.sum(s.exact_l2).sqrt(), ctx.sum(s.exact_h1).sqrt());
        summary::ErrorNorms { l2, h1, l2_relative: l2 / el2.max(f64::MIN_POSITIVE), h1_relative: h1 / eh1.max(f64::MIN_POSITIVE) }
    });
    let vm_max = ctx.max(cf.von_mises.iter().copied().fold(0.0, f64::max));

    let (nn, nc) = (mesh.n_nodes(), mesh.n_cells());
    let mut disp = Vector::mpi_global(3 * nn, 3)?;
    let mut nrank = Vector::mpi_global(nn, 1)?;
    let mut strain = Vector::mpi_global(6 * nc, 6)?;
    let mut stress = Vector::mpi_global(6 * nc, 6)?;
    let mut vm = Vector::mpi_global(nc, 1)?;
    let mut crank = Vector::mpi_global(nc, 1)?;
    {
        let mut di = Vec::with_capacity(layout.nodes.len() * 3);
        let mut dv = Vec::with_capacity(layout.nodes.len() * 3);
        x.with_local(|s| {
            for (i, new) in layout.nodes.clone().enumerate() {
                let old = part.old_of_new[new] as usize;
                for k in 0..3 {
                    di.push((old * 3 + k) as Int);
                    dv.push(if k < d { s[i * d + k] } else { 0.0 });
                }
            }
        })?;
        disp.set_values(&di, &dv, false)?;
        let ni: Vec<Int> = layout.nodes.clone().map(|new| part.old_of_new[new] as Int).collect();
        nrank.set_values(&ni, &vec![ctx.rank as f64; ni.len()], false)?;
        let ci6: Vec<Int> = cells.iter().flat_map(|&c| (0..6).map(move |k| (c as usize * 6 + k) as Int)).collect();
        strain.set_values(&ci6, &cf.strain.concat(), false)?;
        stress.set_values(&ci6, &cf.stress.concat(), false)?;
        let ci: Vec<Int> = cells.iter().map(|&c| c as Int).collect();
        vm.set_values(&ci, &cf.von_mises, false)?;
        crank.set_values(&ci, &vec![ctx.rank as f64; ci.len()], false)?;
        for v in [&mut disp, &mut nrank, &mut strain, &mut stress, &mut vm, &mut crank] {
            v.assemble()?;
        }
    }
    let u_norm = x.norm2()?;
    let u_max = x.norm_inf()?;
    let (staging, [h5, xdmf_path, summary_path]) = stage_outputs(ctx, &scene)?;
    let local = |v: &Vector| -> Result<(usize, Vec<f64>), Error> {
        let (lo, _) = v.ownership_range()?;
        let bs = if v.size()? == 3 * nn {
            3
        } else if v.size()? == 6 * nc && nc > 0 && v.size()? != nn {
            6
        } else {
            1
        };
        Ok((lo / bs, v.with_local(|s| s.to_vec())?))
    };
    let (d0, dl) = local(&disp)?;
    let (s0, sl) = local(&strain)?;
    let (_, tl) = local(&stress)?;
    let (v0, vl) = local(&vm)?;
    let (r0, rl) = local(&nrank)?;
    let (c0, cl) = local(&crank)?;
    let rl: Vec<i32> = rl.iter().map(|&v| v as i32).collect();
    let cl: Vec<i32> = cl.iter().map(|&v| v as i32).collect();
    let nch = output::chunk(nn, ctx);
    let cch = output::chunk(nc, ctx);
    let coords_l: Vec<f64> = mesh.coords[nch.clone()].iter().flat_map(|p| p.iter().copied()).collect();
    let k = d + 1;
    let topo_l: Vec<i32> = mesh.cells[cch.start * k..cch.end * k].iter().map(|&n| n as i32).collect();
    use output::Slab;
    let w = output::write_h5(
        ctx,
        &h5,
        &["geometry", "topology", "point", "cell"],
        &[
            Slab { name: "geometry/coordinates", global_rows: nn, width: 3, start: nch.start, data: &coords_l },
            Slab { name: "point/displacement", global_rows: nn, width: 3, start: d0, data: &dl },
            Slab { name: "cell/strain", global_rows: nc, width: 6, start: s0, data: &sl },
            Slab { name: "cell/stress", global_rows: nc, width: 6, start: s0, data: &tl },
            Slab { name: "cell/von_mises", global_rows: nc, width: 1, start: v0, data: &vl },
        ],
        &[
            Slab { name: "topology/cells", global_rows: nc, width: k, start: cch.start, data: &topo_l },
            Slab { name: "point/rank", global_rows: nn, width: 1, start: r0, data: &rl },
            Slab { name: "cell/rank", global_rows: nc, width: 1, start: c0, data: &cl },
        ],
    );
    ctx.agree(w.map_err(Error::from))?;
    drop(g);
    let t_out = pr.phase(ctx, "output", || format!("{}", scene.output_dir.display()));
    let rss = ctx.all_gather(parallel::peak_rss_bytes());
    let summary = Summary::new(summary::Inputs {
        ctx,
        scene: &scene,
        sizes: summary::Sizes {
            dim: mesh.dim,
            nodes: mesh.n_nodes(),
            cells: mesh.n_cells(),
            fe_dofs: layout.global_dofs(),
            edge_cut: part.edge_cut,
            ..Default::default()
        },
        probes: Vec::new(),
        effects: effects(&scene),
        mat: mat_stats,
        report: &report,
        times: summary::Times::new(ctx, [t_mesh, t_part, t_asm, t_solve, t_out], st, t_total),
        rss,
        errors,
        u_norm,
        u_max,
        vm_max,
    });
    finish(ctx, args, &scene, staging, &xdmf_path, output::xdmf(d, nn, nc), &summary_path, &summary)?;
    Ok(summary)
}

/// Attaches the rigid-body modes of this rank's nodes (or particles) as the
/// near-null space of `a`, whose rows follow `layout` (collective).
pub(crate) fn rigid_body_modes(
    a: &mut petsc::Matrix,
    like: &Vector,
    layout: &Layout,
    part: &partition::Partition,
    positions: &[[f64; 3]],
) -> Result<(), Error> {
    let d = layout.dim;
    let mut coords = like.duplicate()?;
    coords.with_local_mut(|s| {
        for (i, new) in layout.nodes.clone().enumerate() {
            let p = positions[part.old_of_new[new] as usize];
            s[i * d..(i + 1) * d].copy_from_slice(&p[..d]);
        }
    })?;
    a.set_rigid_body_near_null_space(&coords)?;
    Ok(())
}

/// Dirichlet values (global rows owned here) into x, then removed
/// symmetrically from A and b with the mean |diagonal| on their rows, which
/// keeps the matrix's scale for the preconditioner (collective).
pub(crate) fn apply_dirichlet(
    ctx: &Ctx,
    a: &mut petsc::Matrix,
    b: &mut Vector,
    x: &mut Vector,
    rows: &[Int],
    vals: &[f64],
    global_rows: usize,
) -> Result<(), Error> {
    x.set_values(rows, vals, false)?;
    x.assemble()?;
    let mut diag = b.duplicate()?;
    a.diagonal(&mut diag)?;
    let dsum = diag.with_local(|s| s.iter().map(|v| v.abs()).sum::<f64>())?;
    let dscale = (ctx.sum(dsum) / global_rows as f64).max(f64::MIN_POSITIVE);
    a.zero_rows_columns(rows, dscale, x, b)?;
    Ok(())
}

/// The solve phase of every pipeline: options, KSP, the progress line.
pub(crate) fn solve_stage(
    ctx: &Ctx,
    args: &RunArgs,
    scene: &scene::Scene,
    stage: Stage,
    pr: &mut Progress,
    a: &petsc::Matrix,
    b: &Vector,
    x: &mut Vector,
) -> Result<(petsc::SolveReport, solve::SolveTimes, f64), Error> {
    let g = stage.enter()?;
    parallel::injected_fault(ctx.rank)?;
    solve::configure(&scene.solver, &args.petsc)?;
    let (report, st) = solve::solve(a, b, x)?;
    drop(g);
    let t = pr.phase(ctx, "solve", || {
        format!(
            "{} iterations of {}/{}, {} (residual {:.2e})",
            report.iterations, report.ksp_type, report.pc_type, report.reason, report.residual
        )
    });
    Ok((report, st, t))
}

/// Starts the run's output folder: the staged names of `fields.h5`,
/// `fields.xdmf` and `summary.json` (collective).
pub(crate) fn stage_outputs(ctx: &Ctx, scene: &scene::Scene) -> Result<(output::Staging, [std::path::PathBuf; 3]), Error> {
    let mut staging = ctx.agree(output::Staging::begin(ctx, &scene.output_dir).map_err(Error::from))?;
    let parts = ["fields.h5", "fields.xdmf", "summary.json"].map(|n| staging.part(n));
    Ok((staging, parts))
}

/// Writes the XDMF and the summary (rank 0), renames every part into place
/// and reports (collective).
pub(crate) fn finish(
    ctx: &Ctx,
    args: &RunArgs,
    scene: &scene::Scene,
    staging: output::Staging,
    xdmf_path: &std::path::Path,
    xdmf: String,
    summary_path: &std::path::Path,
    summary: &Summary,
) -> Result<(), Error> {
    let res = if ctx.rank == 0 {
        std::fs::write(xdmf_path, xdmf)
            .and_then(|_| std::fs::write(summary_path, serde_json::to_string_pretty(summary).expect("summary serialises")))
            .map_err(|e| output::OutputError::Write { path: scene.output_dir.clone(), msg: e.to_string() })
            .and_then(|_| staging.commit())
    } else {
        staging.commit()
    };
    ctx.agree(res.map_err(Error::from))?;
    if !args.quiet && ctx.rank == 0 {
        if let Some(e) = &summary.error {
            println!(
                "femfree: error      L2 {:.6e} (relative {:.3e}), H1 {:.6e} (relative {:.3e})",
                e.l2, e.l2_relative, e.h1, e.h1_relative
            );
        }
        println!("femfree: wrote {}/fields.xdmf (open it in ParaView) and summary.json", scene.output_dir.display());
    }
    Ok(())
}

/// `femfree check`: validates the scene and mesh, prints sizes and a memory
/// estimate, solves nothing (no PETSc).
pub fn check(ctx: &Ctx, args: &RunArgs) -> Result<(), Error> {
    let scene = load_scene(ctx, args)?;
    ctx.agree(if ctx.rank == 0 { output::preflight(&scene.output_dir).map_err(Error::from) } else { Ok(()) })?;
    if scene.meshfree.is_some() && scene.mesh.is_none() {
        return run_mf::check(ctx, &scene);
    }
    let mesh = ctx.agree(build_mesh(&scene))?;
    ctx.agree(assembly::dirichlet_constraints(&scene, &mesh).map(|_| ()).map_err(Error::from))?;
    let nc = mesh.node_cells();
    let graph = mesh.node_graph(&nc);
    let d = mesh.dim;
    let dofs = mesh.n_nodes() * d;
    let nnz = (graph.idx.len() + mesh.n_nodes()) * d * d;
    // AIJ: 8 B value + 4 B column per nonzero; BoomerAMG hierarchy and CG
    // vectors measured at about 2.5× the matrix on these meshes.
    let matrix = nnz as f64 * 12.0;
    let estimate = matrix * 3.5 + dofs as f64 * 8.0 * 12.0 + mesh.coords.len() as f64 * 24.0 + mesh.cells.len() as f64 * 8.0;
    if ctx.rank == 0 {
        println!("scene      {} ({})", scene.name, scene.path.display());
        println!("mesh       {}D, {} nodes, {} cells, boundaries: {}", d, mesh.n_nodes(), mesh.n_cells(), mesh.boundary_names.join(", "));
        println!("dofs       fe {dofs}, mf 0, lm 0, total {dofs}");
        println!("nonzeros   {nnz} ({:.1} per row)", nnz as f64 / dofs as f64);
        println!(
            "memory     about {:.1} MiB in all ({:.0} B per dof), {:.1} MiB per rank on {} rank(s)",
            estimate / 1048576.0,
            estimate / dofs as f64,
            estimate / 1048576.0 / ctx.size as f64,
            ctx.size
        );
        println!("solver     {:?} (rtol {:e}, max_it {})", scene.solver.preset, scene.solver.rtol, scene.solver.max_it);
        println!("effects    {}", effects(&scene).join(", "));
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
    let mut worst: Option<(f64, f64, usize, &'static str)> = None;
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
        if print {
            println!("{name}: relative difference {:.3e} (max abs {maxabs:.3e}, {} values)", diff / norm, ua.len());
        }
        if name != "point/lambda" && worst.is_none_or(|w| diff / norm > w.0) {
            worst = Some((diff / norm, maxabs, ua.len(), name));
        }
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
