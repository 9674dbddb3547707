//! The pure meshfree pipeline (a scene with `[meshfree]` and no `[mesh]`):
//! particles → METIS partition of the particle graph (weighted by support
//! size) → EFG assembly of K_II, f_II (owner computes, pattern first) → KSP
//! → stresses at the particles, error norms, probes → HDF5 + XDMF + summary.
use std::time::Instant;

use crate::assembly::{self, Constraint, Layout};
use crate::crack::Cracks;
use crate::efg::{self, Background, Bc, Efg, Workspace, FACES};
use crate::mls::Mls;
use crate::parallel::Ctx;
use crate::particles::Cloud;
use crate::petsc::{Int, Matrix, Stage, Vector};
use crate::scene::Scene;
use crate::summary::{self, Summary};
use crate::{mesh, output, partition, Error, Progress, RunArgs};

fn face_id(name: &str, dim: usize, key: &str) -> Result<usize, Error> {
    FACES[..2 * dim].iter().position(|f| *f == name).ok_or_else(|| {
        Error::Mesh(mesh::MeshError::UnknownBoundary { key: key.to_string(), name: name.to_string(), known: FACES[..2 * dim].join(", ") })
    })
}

/// Boundary faces of the scene's conditions, and the floating-body check on
/// the particles that lie on the held faces.
fn boundary<'a>(scene: &'a Scene, cloud: &Cloud) -> Result<Bc<'a>, Error> {
    let mf = scene.meshfree.as_ref().expect("a meshfree scene");
    let d = mf.dim;
    let mut dirichlet = Vec::new();
    let mut held = Vec::new();
    for (k, c) in scene.dirichlet.iter().enumerate() {
        let f = face_id(&c.boundary, d, &format!("dirichlet[{k}].boundary"))?;
        let (axis, at) = (f / 2, if f % 2 == 0 { mf.min[f / 2] } else { mf.max[f / 2] });
        let tol = 1e-9 * (mf.max[axis] - mf.min[axis]);
        for (i, x) in cloud.pos.iter().enumerate() {
            if (x[axis] - at).abs() <= tol {
                held.extend(c.components.iter().map(|&comp| Constraint { node: i as u32, comp: comp as u8, value: 0.0 }));
            }
        }
        dirichlet.push((f, c.components.clone(), &c.value));
    }
    let free = assembly::free_rigid_modes_at(d, &cloud.pos, &held);
    if free > 0 {
        return Err(assembly::AssemblyError::Floating { free }.into());
    }
    let mut neumann = Vec::new();
    for (k, n) in scene.neumann.iter().enumerate() {
        neumann.push((face_id(&n.boundary, d, &format!("neumann[{k}].boundary"))?, &n.traction));
    }
    Ok(Bc {
        dirichlet,
        neumann,
        body_force: scene.body_force.as_ref(),
        exact: scene.exact.as_ref(),
        material: &scene.material,
        nitsche: mf.nitsche,
        alpha: None,
    })
}

pub(crate) fn run(ctx: &Ctx, args: &RunArgs, scene: Scene, stages: &[Stage], mut pr: Progress, t_total: Instant) -> Result<Summary, Error> {
    let mf = scene.meshfree.clone().expect("a meshfree scene");
    let d = mf.dim;
    let g = stages[0].enter()?;
    let cloud = ctx.agree(Cloud::build(d, mf.min, mf.max, mf.spacing, mf.dilatation, &mf.placement).map_err(Error::from))?;
    let cracks = Cracks::new(scene.cracks.clone());
    ctx.agree(cracks.check_particles(&cloud.pos, mf.spacing).map_err(Error::from))?;
    let bg = Background::new(d, mf.min, mf.max, &mf.cells, mf.gauss);
    let bc = ctx.agree(boundary(&scene, &cloud))?;
    let efg =
        Efg { mls: Mls { dim: d, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond }, cloud: &cloud, cracks: &cracks, bg: &bg };
    drop(g);
    let t_mesh = pr.phase(ctx, "particles", || {
        format!(
            "{} particles, ρ ≤ {:.3} ({} × the local spacing), {} background cells × {}^{d} points",
            cloud.len(),
            cloud.rho_max(),
            mf.dilatation,
            bg.n_cells(),
            mf.gauss
        )
    });

    let g = stages[1].enter()?;
    let (graph, weights) = efg::particle_graph(&cloud);
    let part = ctx.agree(partition::partition_graph(&graph, Some(&weights), &ctx.world).map_err(Error::from))?;
    let layout = Layout::of(d, &part, ctx.rank);
    drop(g);
    let t_part = pr.phase(ctx, "partition", || format!("METIS on the particle graph, {} parts, edge cut {}", part.parts, part.edge_cut));

    let g = stages[2].enter()?;
    let local = ctx.agree(efg::assemble(&efg, &bc, &part, &layout).map_err(Error::from))?;
    let qp_total = ctx.sum(local.quadrature_points as f64) as u64;
    let mut a = Matrix::aij_in_place(layout.nodes.start * d, d, local.k.rowptr, local.k.cols, local.k.vals)?;
    a.assemble()?;
    let mut b = Vector::mpi(layout.local_dofs(), d)?;
    b.with_local_mut(|s| s.copy_from_slice(&local.f))?;
    let mut x = b.duplicate()?;
    crate::rigid_body_modes(&mut a, &b, &layout, &part, &cloud.pos)?;
    let mat_stats = a.stats()?;
    drop(g);
    let t_asm = pr.phase(ctx, "assemble", || {
        format!(
            "{} dofs, {:.0} nonzeros ({:.0} per row), {} quadrature points",
            layout.global_dofs(),
            mat_stats.nnz,
            mat_stats.nnz / layout.global_dofs() as f64,
            qp_total
        )
    });

    let (report, st, t_solve) = crate::solve_stage(ctx, args, &scene, stages[3], &mut pr, &a, &b, &mut x)?;

    // post-processing: the cloud is replicated, so every rank takes all coefficients
    let g = stages[4].enter()?;
    let n = cloud.len();
    let all: Vec<Int> = (0..n).flat_map(|i| (0..d).map(move |k| (i * d + k) as Int)).collect();
    let coef_new = x.gather(&all)?;
    let coef = |i: u32| {
        let s = part.new_of_old[i as usize] as usize * d;
        let mut u = [0.0; 3];
        u[..d].copy_from_slice(&coef_new[s..s + d]);
        u
    };
    let m = &scene.material;
    let mut ws = Workspace::default();
    let post = (|| -> Result<_, crate::mls::MlsError> {
        let mut owned = Vec::with_capacity(layout.nodes.len());
        for new in layout.nodes.clone() {
            let i = part.old_of_new[new];
            let (u, gr) = efg.evaluate(&cloud.pos[i as usize], coef, &mut ws)?;
            let s = m.stress_of_gradient(&gr, d);
            owned.push((i, u, [s[0][0], s[0][1], s[0][2], s[1][1], s[1][2], s[2][2]], crate::fe::von_mises(&s)));
        }
        let errs = match &scene.exact {
            Some(ex) => efg::error_sums(&efg, (0..bg.n_cells()).filter(|c| c % ctx.size == ctx.rank), ex, coef, None, &mut ws)?,
            None => crate::fe::post::ErrorSums::default(),
        };
        let mut probes = Vec::new();
        if ctx.rank == 0 {
            for p in &scene.probes {
                probes.push(summary::Probe { point: *p, displacement: efg.evaluate(p, coef, &mut ws)?.0 });
            }
        }
        Ok((owned, errs, probes))
    })();
    let (owned, errs, probes) = ctx.agree(post.map_err(Error::from))?;
    let errors = scene.exact.as_ref().map(|_| {
        let (l2, h1, el2, eh1) =
            (ctx.sum(errs.l2).sqrt(), ctx.sum(errs.h1).sqrt(), ctx.sum(errs.exact_l2).sqrt(), ctx.sum(errs.exact_h1).sqrt());
        summary::ErrorNorms { l2, h1, l2_relative: l2 / el2.max(f64::MIN_POSITIVE), h1_relative: h1 / eh1.max(f64::MIN_POSITIVE) }
    });
    let vm_max = ctx.max(owned.iter().map(|o| o.3).fold(0.0, f64::max));
    let visibility_tests = ctx.sum(cracks.tests() as f64) as u64;

    // natural-order fields, written in parallel
    let mut disp = Vector::mpi_global(3 * n, 3)?;
    let mut stress = Vector::mpi_global(6 * n, 6)?;
    let mut vm = Vector::mpi_global(n, 1)?;
    let mut rank = Vector::mpi_global(n, 1)?;
    let i3: Vec<Int> = owned.iter().flat_map(|o| (0..3).map(move |k| (o.0 as usize * 3 + k) as Int)).collect();
    disp.set_values(&i3, &owned.iter().flat_map(|o| o.1).collect::<Vec<_>>(), false)?;
    let i6: Vec<Int> = owned.iter().flat_map(|o| (0..6).map(move |k| (o.0 as usize * 6 + k) as Int)).collect();
    stress.set_values(&i6, &owned.iter().flat_map(|o| o.2).collect::<Vec<_>>(), false)?;
    let i1: Vec<Int> = owned.iter().map(|o| o.0 as Int).collect();
    vm.set_values(&i1, &owned.iter().map(|o| o.3).collect::<Vec<_>>(), false)?;
    rank.set_values(&i1, &vec![ctx.rank as f64; i1.len()], false)?;
    for v in [&mut disp, &mut stress, &mut vm, &mut rank] {
        v.assemble()?;
    }
    let u_norm = x.norm2()?;
    let u_max = disp.norm_inf()?;
    let (staging, [h5, xdmf_path, summary_path]) = crate::stage_outputs(ctx, &scene)?;
    let (d0, _) = disp.ownership_range()?;
    let (v0, _) = vm.ownership_range()?;
    let dl = disp.with_local(|s| s.to_vec())?;
    let sl = stress.with_local(|s| s.to_vec())?;
    let vl = vm.with_local(|s| s.to_vec())?;
    let rl: Vec<i32> = rank.with_local(|s| s.iter().map(|&v| v as i32).collect())?;
    let ch = output::chunk(n, ctx);
    let cl: Vec<f64> = cloud.pos[ch.clone()].iter().flat_map(|p| p.iter().copied()).collect();
    use output::Slab;
    let w = output::write_h5(
        ctx,
        &h5,
        &["particles"],
        &[
            Slab { name: "particles/coordinates", global_rows: n, width: 3, start: ch.start, data: &cl },
            Slab { name: "particles/displacement", global_rows: n, width: 3, start: d0 / 3, data: &dl },
            Slab { name: "particles/stress", global_rows: n, width: 6, start: d0 / 3, data: &sl },
            Slab { name: "particles/von_mises", global_rows: n, width: 1, start: v0, data: &vl },
        ],
        &[Slab { name: "particles/rank", global_rows: n, width: 1, start: v0, data: &rl }],
    );
    ctx.agree(w.map_err(Error::from))?;
    drop(g);
    let t_out = pr.phase(ctx, "output", || format!("{}", scene.output_dir.display()));
    let rss = ctx.all_gather(crate::parallel::peak_rss_bytes());
    let summary = Summary::new(summary::Inputs {
        ctx,
        scene: &scene,
        sizes: summary::Sizes {
            dim: d,
            particles: n,
            mf_dofs: layout.global_dofs(),
            edge_cut: part.edge_cut,
            visibility_tests,
            quadrature_points: qp_total,
            ..Default::default()
        },
        probes,
        effects: crate::effects(&scene),
        mat: mat_stats,
        report: &report,
        times: summary::Times::new(ctx, [t_mesh, t_part, t_asm, t_solve, t_out], st, t_total),
        rss,
        errors,
        u_norm,
        u_max,
        vm_max,
    });
    crate::finish(ctx, args, &scene, staging, &xdmf_path, output::xdmf_particles(n), &summary_path, &summary)?;
    Ok(summary)
}

/// `femfree check` for a meshfree scene: particles, supports, boundary data
/// and the moment matrix at every quadrature point of rank 0's share; sizes
/// and a memory estimate. No PETSc.
pub(crate) fn check(ctx: &Ctx, scene: &Scene) -> Result<(), Error> {
    let mf = scene.meshfree.as_ref().expect("a meshfree scene");
    let d = mf.dim;
    let cloud = ctx.agree(Cloud::build(d, mf.min, mf.max, mf.spacing, mf.dilatation, &mf.placement).map_err(Error::from))?;
    ctx.agree(boundary(scene, &cloud).map(|_| ()))?;
    let cracks = Cracks::new(scene.cracks.clone());
    ctx.agree(cracks.check_particles(&cloud.pos, mf.spacing).map_err(Error::from))?;
    let bg = Background::new(d, mf.min, mf.max, &mf.cells, mf.gauss);
    let efg =
        Efg { mls: Mls { dim: d, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond }, cloud: &cloud, cracks: &cracks, bg: &bg };
    // every quadrature point's moment matrix, the cells split over the ranks
    let mut ws = Workspace::default();
    let mut pts = Vec::new();
    let mut support = 0usize;
    let mut count = 0usize;
    let r = (|| {
        for c in (0..bg.n_cells()).filter(|c| c % ctx.size == ctx.rank) {
            bg.volume_points(c, &mut pts);
            for (p, _) in &pts {
                efg.evaluate(p, |_| [0.0; 3], &mut ws)?;
                count += 1;
            }
        }
        Ok::<(), crate::mls::MlsError>(())
    })();
    ctx.agree(r.map_err(Error::from))?;
    let (graph, _) = efg::particle_graph(&cloud);
    support += graph.idx.len() + cloud.len();
    let dofs = cloud.len() * d;
    // the matrix couples particles up to 2ρ apart: about 2^d × the support
    let nnz = support * d * d * (1usize << d);
    let estimate = nnz as f64 * 12.0 * 3.5 + dofs as f64 * 8.0 * 12.0;
    if ctx.rank == 0 {
        println!("scene      {} ({})", scene.name, scene.path.display());
        println!(
            "meshfree   {d}D, {} particles, ρ ≤ {:.4} ({} × the local spacing), {:.1} particles per support",
            cloud.len(),
            cloud.rho_max(),
            mf.dilatation,
            support as f64 / cloud.len() as f64
        );
        println!(
            "quadrature {} background cells × {}^{d} Gauss points; moment matrices checked at {} points on rank 0",
            bg.n_cells(),
            mf.gauss,
            count
        );
        println!("cracks     {}", scene.cracks.len());
        println!("dofs       fe 0, mf {dofs}, lm 0, total {dofs}");
        println!("nonzeros   about {nnz} ({:.0} per row)", nnz as f64 / dofs as f64);
        println!(
            "memory     about {:.1} MiB in all, {:.1} MiB per rank on {} rank(s)",
            estimate / 1048576.0,
            estimate / 1048576.0 / ctx.size as f64,
            ctx.size
        );
        println!("effects    {}", crate::effects(scene).join(", "));
        println!("output     {}", scene.output_dir.display());
        println!("ok");
    }
    Ok(())
}
