//! The coupled pipeline (a scene with a `[mesh]` and a `[meshfree]` box):
//! FE on Ω_I, EFG on Ω_II, glued on the overlap Ξ by Lagrange multipliers
//! (method.md §3–4):
//!
//!   [ K_I   0     Mᵀ ] [u_I ]   [f_I ]
//!   [ 0     K_II −Rᵀ ] [u_II] = [f_II]
//!   [ M    −R     0  ] [λ   ]   [0   ]
//!
//! with K_I, f_I weighted by α_I and K_II, f_II by α_II = 1 − α_I.
//! One block layout owns the offsets: rank r holds, contiguously, its FE
//! dofs, its particle dofs and its multiplier dofs (multiplier node s belongs
//! to the owner of FE node s). Each rank builds its own rows (owner computes)
//! and PETSc works on them in place. Where the meshfree box reaches the domain
//! boundary (a planar overlap), its faces there take the scene's conditions
//! (Nitsche, tractions), weighted by α_II. The saddle point is solved by MUMPS here;
//! the fieldsplit/Schur solver is issue 4's next step.
use std::time::Instant;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::assembly::{self, Layout};
use crate::coupling::{self, Overlap};
use crate::crack::Cracks;
use crate::efg::{self, Background, Bc, Efg, Workspace};
use crate::fe;
use crate::mesh::Mesh;
use crate::mls::Mls;
use crate::parallel::Ctx;
use crate::particles::Cloud;
use crate::partition::{self, Partition};
use crate::petsc::{Int, Matrix, Stage, Vector};
use crate::scene::{PartitionStrategy, Preset, Scene, Weights};
use crate::solve;
use crate::summary::{self, Summary};
use crate::{output, Error, Progress, RunArgs};

/// The FE mesh with the meshfree core removed, and the map back.
fn reduce(mesh: &Mesh, removed: &[bool]) -> Mesh {
    let mut map = vec![u32::MAX; mesh.n_nodes()];
    let mut coords = Vec::new();
    let mut cells = Vec::new();
    for c in (0..mesh.n_cells()).filter(|&c| !removed[c]) {
        for &v in mesh.cell(c) {
            if map[v as usize] == u32::MAX {
                map[v as usize] = coords.len() as u32;
                coords.push(mesh.coords[v as usize]);
            }
            cells.push(map[v as usize]);
        }
    }
    let mut facets = Vec::new();
    let mut facet_tags = Vec::new();
    for f in 0..mesh.n_facets() {
        if mesh.facet(f).iter().all(|&v| map[v as usize] != u32::MAX) {
            facets.extend(mesh.facet(f).iter().map(|&v| map[v as usize]));
            facet_tags.push(mesh.facet_tags[f]);
        }
    }
    Mesh { dim: mesh.dim, coords, cells, facets, facet_tags, boundary_names: mesh.boundary_names.clone() }
}

/// Finds the FE cell of the meshfree box that holds a point, to evaluate α_I.
struct Locator<'a> {
    mesh: &'a Mesh,
    cells: Vec<u32>,
    tree: ImmutableKdTree<f64, 3>,
    radius: f64,
}

impl<'a> Locator<'a> {
    fn new(mesh: &'a Mesh, cells: Vec<u32>) -> Locator<'a> {
        let mut radius: f64 = 0.0;
        let cent: Vec<[f64; 3]> = cells
            .iter()
            .map(|&c| {
                let nodes = mesh.cell(c as usize);
                let mut m = [0.0; 3];
                for &v in nodes {
                    for k in 0..3 {
                        m[k] += mesh.coords[v as usize][k] / nodes.len() as f64;
                    }
                }
                for &v in nodes {
                    let x = mesh.coords[v as usize];
                    radius = radius.max(((x[0] - m[0]).powi(2) + (x[1] - m[1]).powi(2) + (x[2] - m[2]).powi(2)).sqrt());
                }
                m
            })
            .collect();
        Locator { mesh, tree: ImmutableKdTree::new_from_slice(&cent), cells, radius: radius * 1.000001 }
    }

    /// The cell holding x and x's barycentric coordinates in it.
    fn find(&self, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        let d = self.mesh.dim;
        let mut best: Option<(f64, u32, [f64; 4])> = None;
        let mut xs = [[0.0; 3]; 4];
        let mut g = [[0.0; 3]; 4];
        for nb in self.tree.within_unsorted::<SquaredEuclidean>(x, self.radius * self.radius) {
            let c = self.cells[nb.item as usize];
            self.mesh.cell_coords(c as usize, &mut xs);
            fe::p1_gradients(d, &xs, &mut g)?;
            let mut l = [0.0; 4];
            for a in 1..=d {
                l[a] = (0..d).map(|k| g[a][k] * (x[k] - xs[0][k])).sum();
            }
            l[0] = 1.0 - l[1..=d].iter().sum::<f64>();
            let worst = l[..=d].iter().copied().fold(f64::INFINITY, f64::min);
            if best.is_none_or(|b| worst > b.0) {
                best = Some((worst, c, l));
            }
        }
        best.filter(|b| b.0 > -1e-9).map(|b| (b.1, b.2))
    }
}

/// Rows being built: (column, value) per local scalar row, merged at the end.
struct RowSet {
    rows: Vec<Vec<(Int, f64)>>,
}

impl RowSet {
    fn add(&mut self, r: usize, c: Int, v: f64) {
        self.rows[r].push((c, v));
    }
    fn into_csr(self) -> (Vec<Int>, Vec<Int>, Vec<f64>) {
        let mut rowptr = vec![0 as Int];
        let (mut cols, mut vals) = (Vec::new(), Vec::new());
        for mut row in self.rows {
            row.sort_unstable_by_key(|e| e.0);
            let start = cols.len();
            for (c, v) in row {
                if cols.len() > start && *cols.last().expect("non-empty") == c {
                    *vals.last_mut().expect("non-empty") += v;
                } else {
                    cols.push(c);
                    vals.push(v);
                }
            }
            rowptr.push(cols.len() as Int);
        }
        (rowptr, cols, vals)
    }
}

/// The global numbering of the three fields.
struct Blocks {
    d: usize,
    base: Vec<usize>,
    n_fe: Vec<usize>,
    fe_start: Vec<usize>,
    mf_start: Vec<usize>,
    /// Global dof of component 0 of band node k (position in `ov.nodes`).
    lm: Vec<usize>,
}

impl Blocks {
    fn fe(&self, fe_part: &Partition, p_new: usize, c: usize) -> Int {
        let r = fe_part.node_part[fe_part.old_of_new[p_new] as usize] as usize;
        (self.base[r] + (p_new - self.fe_start[r]) * self.d + c) as Int
    }
    fn mf(&self, mf_part: &Partition, a_new: usize, c: usize) -> Int {
        let r = mf_part.node_part[mf_part.old_of_new[a_new] as usize] as usize;
        (self.base[r] + self.n_fe[r] * self.d + (a_new - self.mf_start[r]) * self.d + c) as Int
    }
}

/// The coupled discretisation's geometry, the same on every rank: the full
/// mesh and its Ξ, the FE mesh of Ω_I (the meshfree core removed) and its Ξ,
/// the particles, the cracks and the background cells.
pub(crate) struct Geometry {
    pub full: Mesh,
    pub ov_full: Overlap,
    pub mesh: Mesh,
    pub ov: Overlap,
    pub cloud: Cloud,
    pub cracks: Cracks,
    pub bg: Background,
}

/// The center of a cell's nodes and the largest distance from it to a node
/// (a ball holding the cell).
fn cell_ball(mesh: &Mesh, c: u32, x: &mut [[f64; 3]; 4]) -> ([f64; 3], f64) {
    mesh.cell_coords(c as usize, x);
    let n = mesh.nodes_per_cell();
    let center: [f64; 3] = std::array::from_fn(|k| x[..n].iter().map(|p| p[k]).sum::<f64>() / n as f64);
    let radius = x[..n].iter().map(|p| (0..3).map(|k| (p[k] - center[k]).powi(2)).sum::<f64>().sqrt()).fold(0.0, f64::max);
    (center, radius)
}

/// Builds [`Geometry`] and checks it: the box inside the mesh, Ξ not empty,
/// no crack cutting Ξ, no particle on a crack.
pub(crate) fn geometry(scene: &Scene) -> Result<Geometry, Error> {
    let mf = scene.meshfree.as_ref().expect("coupled");
    let cp = scene.coupling.as_ref().expect("coupled");
    let d = mf.dim;
    let full = crate::build_mesh(scene)?;
    let (lo, hi) = full.bounds();
    if (0..d).any(|k| mf.min[k] < lo[k] - 1e-12 || mf.max[k] > hi[k] + 1e-12) {
        return Err(Error::Coupling(coupling::CouplingError::OutsideMesh { min: mf.min, max: mf.max }));
    }
    let ov_full = coupling::overlap(&full, &full.node_cells(), mf.min, mf.max, cp.layers)?;
    let mesh = reduce(&full, &ov_full.removed);
    let ov = coupling::overlap(&mesh, &mesh.node_cells(), mf.min, mf.max, cp.layers)?;
    let cloud = Cloud::build(d, mf.min, mf.max, mf.spacing, mf.dilatation, &mf.placement)?;
    let cracks = Cracks::new(scene.cracks.clone());
    cracks.check_particles(&cloud.pos, mf.spacing)?;
    coupling::check_cracks(&mesh, &ov, &cracks)?;
    let bg = Background::new(d, mf.min, mf.max, &mf.cells, mf.gauss);
    Ok(Geometry { full, ov_full, mesh, ov, cloud, cracks, bg })
}

pub(crate) fn run(ctx: &Ctx, args: &RunArgs, scene: Scene, stages: &[Stage], mut pr: Progress, t_total: Instant) -> Result<Summary, Error> {
    let mf = scene.meshfree.clone().expect("coupled");
    let cp = scene.coupling.expect("coupled");
    let d = mf.dim;
    let g = stages[0].enter()?;
    let Geometry { full, ov_full, mesh, ov, cloud, cracks, bg } = ctx.agree(geometry(&scene))?;
    let (lo, hi) = full.bounds();
    let node_cells = mesh.node_cells();
    // FE Dirichlet data on the boundaries the FE mesh still has (a boundary
    // wholly inside the meshfree box is held by Nitsche on the MLS side)
    let fe_scene = Scene {
        dirichlet: scene
            .dirichlet
            .iter()
            .filter(|c| mesh.boundary_id(&c.boundary, "").is_ok_and(|t| mesh.facet_tags.contains(&t)))
            .cloned()
            .collect(),
        ..scene.clone()
    };
    let constraints = ctx.agree(assembly::dirichlet_constraints(&fe_scene, &mesh).map_err(Error::from))?;
    let graph = mesh.node_graph(&node_cells);
    let efg =
        Efg { mls: Mls { dim: d, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond }, cloud: &cloud, cracks: &cracks, bg: &bg };
    // α_I at a point of the meshfree box, from the full mesh's cells inside it
    let inner: Vec<u32> =
        (0..full.n_cells() as u32).filter(|&c| ov_full.removed[c as usize] || ov_full.cells.binary_search(&c).is_ok()).collect();
    let band_full: std::collections::HashSet<u32> = ov_full.cells.iter().copied().collect();
    let loc = Locator::new(&full, inner);
    let alpha_i = |x: &[f64; 3]| -> f64 {
        match cp.weights {
            Weights::None => 1.0,
            Weights::Half => match loc.find(x) {
                Some((c, _)) if band_full.contains(&c) => 0.5,
                Some(_) => 0.0,
                None => 1.0,
            },
            Weights::Ramp => match loc.find(x) {
                Some((c, l)) => full.cell(c as usize).iter().zip(&l).map(|(&v, w)| w * ov_full.alpha_fe[v as usize]).sum(),
                None => 1.0,
            },
        }
    };
    let alpha_ii = |x: &[f64; 3]| -> f64 {
        match cp.weights {
            Weights::None => 1.0,
            _ => 1.0 - alpha_i(x),
        }
    };
    drop(g);
    let t_mesh = pr.phase(ctx, "mesh", || {
        format!(
            "{} FE nodes, {} cells ({} in Ξ, {} removed); {} particles",
            mesh.n_nodes(),
            mesh.n_cells(),
            ov.cells.len(),
            full.n_cells() - mesh.n_cells(),
            cloud.len()
        )
    });

    let g = stages[1].enter()?;
    let (pgraph, pw) = efg::particle_graph(&cloud);
    let (fe_part, mf_part) = match cp.partition {
        PartitionStrategy::Separate => {
            let fe = ctx.agree(partition::partition(&mesh, &graph, &ctx.world).map_err(Error::from))?;
            (fe, ctx.agree(partition::partition_graph(&pgraph, Some(&pw), &ctx.world).map_err(Error::from))?)
        }
        PartitionStrategy::Joint => {
            // the couplings of R: the nodes of a band cell and the particles
            // whose support may meet it (circumradius + ρ_max of its center)
            let mut pairs = Vec::new();
            let (mut near, mut x) = (Vec::new(), [[0.0; 3]; 4]);
            for &c in &ov.cells {
                let (center, radius) = cell_ball(&mesh, c, &mut x);
                cloud.within(&center, radius + cloud.rho_max(), &mut near);
                for &s in mesh.cell(c as usize) {
                    pairs.extend(near.iter().map(|&a| (s, a)));
                }
            }
            pairs.sort_unstable();
            pairs.dedup();
            ctx.agree(partition::joint(&mesh, &graph, &pgraph, &pw, &pairs, &ctx.world).map_err(Error::from))?
        }
    };
    let fe_layout = Layout::new(&mesh, &fe_part, ctx.rank);
    let mf_layout = Layout::of(d, &mf_part, ctx.rank);
    // multiplier nodes, owned with their FE node, ordered by its new id
    let size = ctx.size;
    let mut lm_order: Vec<(usize, usize)> =
        ov.nodes.iter().enumerate().map(|(k, &s)| (fe_part.new_of_old[s as usize] as usize, k)).collect();
    lm_order.sort_unstable();
    let owner_fe = |p_new: usize| (0..size).find(|&r| fe_part.node_start[r + 1] > p_new).expect("in range");
    let mut n_lm = vec![0usize; size];
    for &(p, _) in &lm_order {
        n_lm[owner_fe(p)] += 1;
    }
    let n_fe: Vec<usize> = (0..size).map(|r| fe_part.node_start[r + 1] - fe_part.node_start[r]).collect();
    let n_mf: Vec<usize> = (0..size).map(|r| mf_part.node_start[r + 1] - mf_part.node_start[r]).collect();
    let mut base = vec![0usize; size + 1];
    for r in 0..size {
        base[r + 1] = base[r] + (n_fe[r] + n_mf[r] + n_lm[r]) * d;
    }
    let mut lm = vec![0usize; ov.nodes.len()];
    let mut seen = vec![0usize; size];
    for &(p, k) in &lm_order {
        let r = owner_fe(p);
        lm[k] = base[r] + (n_fe[r] + n_mf[r] + seen[r]) * d;
        seen[r] += 1;
    }
    let bl = Blocks {
        d,
        base: base.clone(),
        n_fe: n_fe.clone(),
        fe_start: fe_part.node_start.clone(),
        mf_start: mf_part.node_start.clone(),
        lm,
    };
    let me = ctx.rank;
    let local_rows = (n_fe[me] + n_mf[me] + n_lm[me]) * d;
    let row_of = |global: Int| -> Option<usize> {
        let g = global as usize;
        (g >= base[me] && g < base[me + 1]).then(|| g - base[me])
    };
    drop(g);
    let t_part = pr.phase(ctx, "partition", || {
        format!("METIS ({:?}): FE edge cut {}, particle edge cut {}", cp.partition, fe_part.edge_cut, mf_part.edge_cut).to_lowercase()
    });

    let g = stages[2].enter()?;
    let m = &scene.material;
    let mut rs = RowSet { rows: vec![Vec::new(); local_rows] };
    let mut rhs = vec![0.0; local_rows];
    let band: std::collections::HashSet<u32> = ov.cells.iter().copied().collect();
    let cell_alpha = |c: usize| -> f64 {
        match cp.weights {
            Weights::None => 1.0,
            Weights::Half => {
                if band.contains(&(c as u32)) {
                    0.5
                } else {
                    1.0
                }
            }
            Weights::Ramp => mesh.cell(c).iter().map(|&v| ov.alpha_fe[v as usize]).sum::<f64>() / (d + 1) as f64,
        }
    };
    // K_I (α-weighted) and f_I, rows of the owned FE nodes
    let nd = (d + 1) * d;
    let mut ke = vec![0.0; nd * nd];
    let mut xs = [[0.0; 3]; 4];
    let fe_cells: Vec<u32> = (0..mesh.n_cells() as u32)
        .filter(|&c| mesh.cell(c as usize).iter().any(|&v| fe_layout.nodes.contains(&(fe_part.new_of_old[v as usize] as usize))))
        .collect();
    for &c in &fe_cells {
        let c = c as usize;
        mesh.cell_coords(c, &mut xs);
        fe::p1_stiffness(d, m, &xs, &mut ke).ok_or(crate::mesh::MeshError::Degenerate { cell: c, volume: 0.0 })?;
        let al = cell_alpha(c);
        let nodes = mesh.cell(c);
        let ids: Vec<usize> = nodes.iter().map(|&v| fe_part.new_of_old[v as usize] as usize).collect();
        for a in 0..=d {
            for i in 0..d {
                let Some(r) = row_of(bl.fe(&fe_part, ids[a], i)) else { continue };
                for b in 0..=d {
                    for j in 0..d {
                        rs.add(r, bl.fe(&fe_part, ids[b], j), al * ke[(a * d + i) * nd + b * d + j]);
                    }
                }
            }
        }
    }
    // f_I: body force and tractions, weighted by α_I
    {
        let mut b = Vector::mpi(fe_layout.local_dofs(), d)?;
        b.set_all(0.0)?;
        let owned_cells = assembly::owned_cells(&fe_part, me);
        assembly::assemble_loads(&scene, &mesh, &node_cells, &fe_part, me, &owned_cells, Some(&alpha_i), &mut b)?;
        b.with_local(|s| {
            for (k, v) in s.iter().enumerate() {
                let p_new = fe_layout.nodes.start + k / d;
                let r = row_of(bl.fe(&fe_part, p_new, k % d)).expect("own row");
                rhs[r] += v;
            }
        })?;
    }
    // M (exact P1 mass on Ξ): rows of owned FE nodes (Mᵀ) and owned multipliers (M)
    let pos = |v: u32| ov.nodes.binary_search(&v).expect("band node");
    let u_rows = (n_fe[me] + n_mf[me]) * d;
    // the constraint rows scaled by E/h² so that both block rows have the
    // stiffness's units (λ = scale · the unknowns of its rows): residual
    // norms then weigh both, and units drop out of the iteration counts
    let h_band = coupling::band_h(&mesh, &ov);
    let scale = m.young / (h_band * h_band);
    // Ω_II may be stiffer or softer (meshfree.E): its own material
    let m_ii = crate::fe::Material::new(mf.young.unwrap_or(m.young), m.poisson, m.plane_stress);
    let m_ii = &m_ii;
    // the Schur preconditioner's stiffness: S ~ (1/E_I + 1/E_II) M A⁻¹ M / 2
    let e_schur = 2.0 * m.young * m_ii.young / (m.young + m_ii.young);
    // the lumped multiplier mass ∫ψ_s on the owned multiplier rows (Schur preconditioner)
    let mut lumped = vec![0.0; n_lm[me] * d];
    // the scalar M and R as assembled, kept for the π reproduction check
    let (mut m_xi, mut r_xi) = (coupling::Rows::new(ov.nodes.len()), coupling::Rows::new(ov.nodes.len()));
    coupling::for_each_m(&mesh, &ov, |s, p, v| {
        m_xi.add(pos(s), pos(p) as u32, v);
        let pn = fe_part.new_of_old[p as usize] as usize;
        for i in 0..d {
            let lm_row = (bl.lm[pos(s)] + i) as Int;
            let fe_col = bl.fe(&fe_part, pn, i);
            if let Some(r) = row_of(lm_row) {
                rs.add(r, fe_col, scale * v);
                lumped[r - u_rows] += scale * v;
            }
            if let Some(r) = row_of(fe_col) {
                rs.add(r, lm_row, scale * v);
            }
        }
    });
    // −R and −Rᵀ on the band: rows of owned multipliers and owned particles;
    // φ is rational and δ may be below h: the rule follows meshfree.gauss.
    // Each rank integrates only the band cells that reach its rows: a node
    // it owns (its multiplier rows), or an owned particle whose support may
    // meet the cell (within the cell's circumradius + ρ_max of its center)
    let my_band: Vec<u32> = {
        let mut near = Vec::new();
        let mut x = [[0.0; 3]; 4];
        ov.cells
            .iter()
            .copied()
            .filter(|&c| {
                let cell = mesh.cell(c as usize);
                if cell.iter().any(|&v| fe_part.node_part[v as usize] as usize == me) {
                    return true;
                }
                let (center, radius) = cell_ball(&mesh, c, &mut x);
                cloud.within(&center, radius + cloud.rho_max(), &mut near);
                near.iter().any(|&a| mf_part.node_part[a as usize] as usize == me)
            })
            .collect()
    };
    let r_res = coupling::for_each_r_on(&mesh, &my_band, &efg, mf.gauss.max(3), |s, a, v| {
        r_xi.add(pos(s), a, v);
        let an = mf_part.new_of_old[a as usize] as usize;
        for i in 0..d {
            let lm_row = (bl.lm[pos(s)] + i) as Int;
            let mf_col = bl.mf(&mf_part, an, i);
            if let Some(r) = row_of(lm_row) {
                rs.add(r, mf_col, -scale * v);
            }
            if let Some(r) = row_of(mf_col) {
                rs.add(r, lm_row, -scale * v);
            }
        }
    });
    ctx.agree(r_res.map_err(Error::from))?;
    // K_II, f_II (α_II-weighted), rows of the owned particles
    // the meshfree box's faces on the domain boundary take the scene's conditions there
    let on_face = |f: usize| {
        let k = f / 2;
        if f.is_multiple_of(2) {
            (mf.min[k] - lo[k]).abs() < 1e-12
        } else {
            (mf.max[k] - hi[k]).abs() < 1e-12
        }
    };
    let face_of = |name: &str| efg::FACES[..2 * d].iter().position(|f| *f == name).filter(|&f| on_face(f));
    let bc = Bc {
        dirichlet: scene.dirichlet.iter().filter_map(|c| face_of(&c.boundary).map(|f| (f, c.components.clone(), &c.value))).collect(),
        neumann: scene.neumann.iter().filter_map(|c| face_of(&c.boundary).map(|f| (f, &c.traction))).collect(),
        body_force: scene.body_force.as_ref(),
        exact: scene.exact.as_ref(),
        material: m_ii,
        nitsche: mf.nitsche,
        alpha: Some(&alpha_ii),
    };
    let local = ctx.agree(efg::assemble(&efg, &bc, &mf_part, &mf_layout).map_err(Error::from))?;
    for r in 0..mf_layout.local_dofs() {
        let a_new = mf_layout.nodes.start + r / d;
        let row = row_of(bl.mf(&mf_part, a_new, r % d)).expect("own row");
        for k in local.k.rowptr[r] as usize..local.k.rowptr[r + 1] as usize {
            let col = local.k.cols[k] as usize;
            rs.add(row, bl.mf(&mf_part, col / d, col % d), local.k.vals[k]);
        }
        rhs[row] += local.f[r];
    }
    let (rowptr, cols, vals) = rs.into_csr();
    let mut a = Matrix::aij_in_place(base[me], d, rowptr, cols, vals)?;
    a.assemble()?;
    let mut b = Vector::mpi(local_rows, d)?;
    b.with_local_mut(|s| s.copy_from_slice(&rhs))?;
    let mut x = b.duplicate()?;
    let (drows, dvals): (Vec<Int>, Vec<f64>) = constraints
        .iter()
        .filter_map(|c| {
            let pn = fe_part.new_of_old[c.node as usize] as usize;
            let gi = bl.fe(&fe_part, pn, c.comp as usize);
            row_of(gi).map(|_| (gi, c.value))
        })
        .unzip();
    crate::apply_dirichlet(ctx, &mut a, &mut b, &mut x, &drows, &dvals, base[size])?;
    let mat_stats = a.stats()?;
    drop(g);
    let n_lm_total: usize = n_lm.iter().sum();
    let t_asm = pr.phase(ctx, "assemble", || {
        format!(
            "{} dofs (FE {}, MLS {}, λ {}), {:.0} nonzeros",
            base[size],
            mesh.n_nodes() * d,
            cloud.len() * d,
            n_lm_total * d,
            mat_stats.nnz
        )
    });

    let (report, st, t_solve, saddle) = if scene.solver.preset == Preset::Schur {
        // the λ space alone (the Schur complement's rows): E·A_Ξ, A_Ξ the H¹(Ξ) Gram
        let lm_first: Vec<usize> = (0..=size).map(|r| n_lm[..r].iter().sum::<usize>() * d).collect();
        let lm_space = |k: usize, i: usize| -> Int {
            let g = bl.lm[k] + i;
            let r = (0..size).find(|&r| base[r + 1] > g).expect("in range");
            (lm_first[r] + g - base[r] - (n_fe[r] + n_mf[r]) * d) as Int
        };
        let mut ax = RowSet { rows: vec![Vec::new(); n_lm[me] * d] };
        let l = coupling::band_diameter(&mesh, &ov);
        coupling::for_each_h1(&mesh, &ov, l, |s, p, v| {
            let (ks, kp) = (pos(s), pos(p));
            for i in 0..d {
                if let Some(r) = row_of((bl.lm[ks] + i) as Int) {
                    ax.add(r - u_rows, lm_space(kp, i), e_schur * v);
                }
            }
        });
        let mut u_coords: Vec<[f64; 3]> = fe_layout.nodes.clone().map(|n| mesh.coords[fe_part.old_of_new[n] as usize]).collect();
        u_coords.extend(mf_layout.nodes.clone().map(|n| cloud.pos[mf_part.old_of_new[n] as usize]));
        let spec = solve::saddle::Saddle {
            dim: d,
            first: base[me],
            n_u: u_rows,
            u_first: (0..me).map(|r| (n_fe[r] + n_mf[r]) * d).sum(),
            n_fe: n_fe[me] * d,
            band_fe_rows: {
                let mut r: Vec<usize> = ov
                    .nodes
                    .iter()
                    .filter_map(|&v| {
                        let pn = fe_part.new_of_old[v as usize] as usize;
                        fe_layout.nodes.contains(&pn).then(|| (pn - fe_layout.nodes.start) * d)
                    })
                    .flat_map(|r0| r0..r0 + d)
                    .collect();
                r.sort_unstable();
                r
            },
            n_lm: n_lm[me] * d,
            lm_first: lm_first[me],
            u_coords: &u_coords,
            lumped: &lumped,
            a_xi: ax.into_csr(),
            // γ = augment · E/h² in the unscaled system
            gamma: scene.solver.augment,
            nest: scene.solver.nest,
        };
        let g = stages[3].enter()?;
        crate::parallel::injected_fault(ctx.rank)?;
        solve::configure(&scene.solver, &args.petsc)?;
        let (rep, st) = solve::saddle::solve(&a, &b, &mut x, spec)?;
        drop(g);
        let t = pr.phase(ctx, "solve", || {
            format!(
                "{} iterations of {}/{} ({} inner: {:?}), {} (residual {:.2e})",
                rep.outer.iterations,
                rep.outer.ksp_type,
                rep.outer.pc_type,
                rep.matrix,
                rep.split_iterations,
                rep.outer.reason,
                rep.outer.residual
            )
        });
        (rep.outer.clone(), st, t, Some(rep))
    } else {
        let (r, st, t) = crate::solve_stage(ctx, args, &scene, stages[3], &mut pr, &a, &b, &mut x)?;
        (r, st, t, None)
    };

    // post-processing: all values on every rank (mesh and cloud are replicated)
    let g = stages[4].enter()?;
    let all: Vec<Int> = (0..base[size] as Int).collect();
    let xs_all = x.gather(&all)?;
    let u_fe = |v: usize| -> [f64; 3] {
        let pn = fe_part.new_of_old[v] as usize;
        let mut u = [0.0; 3];
        for c in 0..d {
            u[c] = xs_all[bl.fe(&fe_part, pn, c) as usize];
        }
        u
    };
    let coef = |i: u32| -> [f64; 3] {
        let an = mf_part.new_of_old[i as usize] as usize;
        let mut u = [0.0; 3];
        for c in 0..d {
            u[c] = xs_all[bl.mf(&mf_part, an, c) as usize];
        }
        u
    };
    let lam_at = |k: usize| -> [f64; 3] {
        let mut u = [0.0; 3];
        for c in 0..d {
            u[c] = scale * xs_all[bl.lm[k] + c];
        }
        u
    };
    let cells_mine: Vec<u32> = assembly::owned_cells(&fe_part, me);
    let cell_u = |c: usize| {
        let mut u = [[0.0; 3]; 4];
        for (k, &v) in mesh.cell(c).iter().enumerate() {
            u[k] = u_fe(v as usize);
        }
        u
    };
    let cf = fe::post::cell_fields(&mesh, &cells_mine, m, cell_u);
    // errors: FE on Ω_I, MLS on Ω_II, each weighted by its α (the energy's split)
    let mut ws = Workspace::default();
    let post = (|| -> Result<_, Error> {
        let mut e_fe = fe::post::ErrorSums::default();
        let mut e_mf = fe::post::ErrorSums::default();
        if let Some(ex) = &scene.exact {
            e_fe = fe::post::error_sums(&mesh, &cells_mine, ex, cell_u);
            // α_II-weighted, as the energy is
            e_mf = efg::error_sums(&efg, (0..bg.n_cells()).filter(|c| c % size == me), ex, coef, Some(&alpha_ii), &mut ws)?;
        }
        let mut owned = Vec::new();
        for new in mf_layout.nodes.clone() {
            let i = mf_part.old_of_new[new];
            let (u, gg) = efg.evaluate(&cloud.pos[i as usize], coef, &mut ws)?;
            let s = m_ii.stress_of_gradient(&gg, d);
            owned.push((i, u, [s[0][0], s[0][1], s[0][2], s[1][1], s[1][2], s[2][2]], fe::von_mises(&s)));
        }
        let mut probes = Vec::new();
        if me == 0 {
            for p in &scene.probes {
                let u = if (0..d).all(|k| p[k] > mf.min[k] && p[k] < mf.max[k]) {
                    efg.evaluate(p, coef, &mut ws)?.0
                } else {
                    let l = Locator::new(&mesh, (0..mesh.n_cells() as u32).collect());
                    match l.find(p) {
                        Some((c, bw)) => {
                            let mut u = [0.0; 3];
                            for (k, &v) in mesh.cell(c as usize).iter().enumerate() {
                                let uv = u_fe(v as usize);
                                for q in 0..3 {
                                    u[q] += bw[k] * uv[q];
                                }
                            }
                            u
                        }
                        None => [f64::NAN; 3],
                    }
                };
                probes.push(summary::Probe { point: *p, displacement: u });
            }
        }
        Ok((e_fe, e_mf, owned, probes))
    })();
    let (e_fe, e_mf, owned, probes) = ctx.agree(post)?;
    // π reproduction: the L² projection of the MLS interpolant of 1 and x_k.
    // Each rank holds the complete rows of R of its own multipliers: R u is
    // summed over the ranks, M⁻¹ applied on rank 0
    let mut pi_err: f64 = 0.0;
    for field in 0..=d {
        let gf = |x: &[f64; 3]| if field == 0 { 1.0 } else { x[field - 1] };
        let u: Vec<f64> = cloud.pos.iter().map(gf).collect();
        let mine: Vec<f64> = ov
            .nodes
            .iter()
            .zip(&r_xi.rows)
            .map(|(&s, row)| {
                let own = fe_part.node_part[s as usize] as usize == me;
                if own {
                    row.iter().map(|&(a, v)| v * u[a as usize]).sum()
                } else {
                    0.0
                }
            })
            .collect();
        let ru = ctx.sum_vec(&mine);
        if me == 0 {
            let pu = coupling::project(&m_xi, ru, 1e-15);
            pi_err = ov.nodes.iter().zip(&pu).map(|(&s, v)| (v - gf(&mesh.coords[s as usize])).abs()).fold(pi_err, f64::max);
        }
    }
    let norms = |e: &fe::post::ErrorSums| {
        let (l2, h1, el2, eh1) = (ctx.sum(e.l2).sqrt(), ctx.sum(e.h1).sqrt(), ctx.sum(e.exact_l2).sqrt(), ctx.sum(e.exact_h1).sqrt());
        summary::ErrorNorms { l2, h1, l2_relative: l2 / el2.max(f64::MIN_POSITIVE), h1_relative: h1 / eh1.max(f64::MIN_POSITIVE) }
    };
    let (err_fe, err_mf) = (norms(&e_fe), norms(&e_mf));
    // the whole domain's error: α_I + α_II = 1, so the two weighted parts add
    // up to the norms over Ω (error and exact solution alike)
    let exact_norm = |l2: bool| {
        let part = |e: &fe::post::ErrorSums| if l2 { e.exact_l2 } else { e.exact_h1 };
        (ctx.sum(part(&e_fe)) + ctx.sum(part(&e_mf))).sqrt().max(f64::MIN_POSITIVE)
    };
    let errors = scene.exact.as_ref().map(|_| {
        let (l2, h1) = (err_fe.l2.hypot(err_mf.l2), err_fe.h1.hypot(err_mf.h1));
        summary::ErrorNorms { l2, h1, l2_relative: l2 / exact_norm(true), h1_relative: h1 / exact_norm(false) }
    });
    let vm_max = ctx.max(cf.von_mises.iter().chain(owned.iter().map(|o| &o.3)).copied().fold(0.0, f64::max));

    // output: the FE grid (with λ and α_I) and the particles, natural order
    let (nn, nc, np) = (mesh.n_nodes(), mesh.n_cells(), cloud.len());
    let (staging, [h5, xdmf_path, summary_path]) = crate::stage_outputs(ctx, &scene)?;
    let nch = output::chunk(nn, ctx);
    let cch = output::chunk(nc, ctx);
    let pch = output::chunk(np, ctx);
    let mut lam_node = vec![[0.0; 3]; nn];
    for (k, &s) in ov.nodes.iter().enumerate() {
        lam_node[s as usize] = lam_at(k);
    }
    let coords_l: Vec<f64> = mesh.coords[nch.clone()].iter().flat_map(|p| p.iter().copied()).collect();
    let disp_l: Vec<f64> = nch.clone().flat_map(u_fe).collect();
    let lam_l: Vec<f64> = nch.clone().flat_map(|v| lam_node[v]).collect();
    let alpha_l: Vec<f64> = nch.clone().map(|v| ov.alpha_fe[v]).collect();
    let rank_l: Vec<i32> = nch.clone().map(|v| fe_part.node_part[v] as i32).collect();
    let k1 = d + 1;
    let topo_l: Vec<i32> = mesh.cells[cch.start * k1..cch.end * k1].iter().map(|&n| n as i32).collect();
    // cell fields come from the cells' owners: recompute the chunk here (replicated data)
    let cch_cells: Vec<u32> = cch.clone().map(|c| c as u32).collect();
    let cfc = fe::post::cell_fields(&mesh, &cch_cells, m, cell_u);
    let strain_l: Vec<f64> = cfc.strain.concat();
    let stress_l: Vec<f64> = cfc.stress.concat();
    let crank_l: Vec<i32> = cch.clone().map(|c| fe_part.cell_part[c] as i32).collect();
    let pcoords_l: Vec<f64> = cloud.pos[pch.clone()].iter().flat_map(|p| p.iter().copied()).collect();
    let mut pws = Workspace::default();
    let pev = (|| -> Result<Vec<f64>, crate::mls::MlsError> {
        let mut v = Vec::new();
        for i in pch.clone() {
            v.extend(efg.evaluate(&cloud.pos[i], coef, &mut pws)?.0);
        }
        Ok(v)
    })();
    let pdisp_l = ctx.agree(pev.map_err(Error::from))?;
    // the blended displacement α_I u_I + α_II u_II: at the FE nodes (u_II
    // by MLS on Ξ) and at the particles (u_I by the FE cell of Ξ holding them)
    let band_loc = Locator::new(&mesh, ov.cells.clone());
    type Blended = (Vec<f64>, Vec<f64>, Vec<f64>);
    let bl_ev = (|| -> Result<Blended, crate::mls::MlsError> {
        let mut fe_b = Vec::with_capacity(nch.len() * 3);
        for v in nch.clone() {
            let (a, ui) = (ov.alpha_fe[v], u_fe(v));
            let uii =
                if a < 1.0 && ov.nodes.binary_search(&(v as u32)).is_ok() { efg.evaluate(&mesh.coords[v], coef, &mut pws)?.0 } else { ui };
            fe_b.extend((0..3).map(|k| a * ui[k] + (1.0 - a) * uii[k]));
        }
        let (mut p_a, mut p_b) = (Vec::with_capacity(pch.len()), Vec::with_capacity(pch.len() * 3));
        for (j, i) in pch.clone().enumerate() {
            let x = &cloud.pos[i];
            let a2 = alpha_ii(x);
            let uii = [pdisp_l[3 * j], pdisp_l[3 * j + 1], pdisp_l[3 * j + 2]];
            let ui = match band_loc.find(x) {
                Some((c, bw)) if a2 < 1.0 => {
                    let mut u = [0.0; 3];
                    for (k, &v) in mesh.cell(c as usize).iter().enumerate() {
                        let uv = u_fe(v as usize);
                        for q in 0..3 {
                            u[q] += bw[k] * uv[q];
                        }
                    }
                    u
                }
                _ => uii,
            };
            p_a.push(a2);
            p_b.extend((0..3).map(|k| (1.0 - a2) * ui[k] + a2 * uii[k]));
        }
        Ok((fe_b, p_a, p_b))
    })();
    let (blend_l, palpha_l, pblend_l) = ctx.agree(bl_ev.map_err(Error::from))?;
    let prank_l: Vec<i32> = pch.clone().map(|i| mf_part.node_part[i] as i32).collect();
    use output::Slab;
    let w = output::write_h5(
        ctx,
        &h5,
        &["geometry", "topology", "point", "cell", "particles"],
        &[
            Slab { name: "geometry/coordinates", global_rows: nn, width: 3, start: nch.start, data: &coords_l },
            Slab { name: "point/displacement", global_rows: nn, width: 3, start: nch.start, data: &disp_l },
            Slab { name: "point/lambda", global_rows: nn, width: 3, start: nch.start, data: &lam_l },
            Slab { name: "point/alpha", global_rows: nn, width: 1, start: nch.start, data: &alpha_l },
            Slab { name: "point/blended", global_rows: nn, width: 3, start: nch.start, data: &blend_l },
            Slab { name: "cell/strain", global_rows: nc, width: 6, start: cch.start, data: &strain_l },
            Slab { name: "cell/stress", global_rows: nc, width: 6, start: cch.start, data: &stress_l },
            Slab { name: "cell/von_mises", global_rows: nc, width: 1, start: cch.start, data: &cfc.von_mises },
            Slab { name: "particles/coordinates", global_rows: np, width: 3, start: pch.start, data: &pcoords_l },
            Slab { name: "particles/displacement", global_rows: np, width: 3, start: pch.start, data: &pdisp_l },
            Slab { name: "particles/alpha", global_rows: np, width: 1, start: pch.start, data: &palpha_l },
            Slab { name: "particles/blended", global_rows: np, width: 3, start: pch.start, data: &pblend_l },
        ],
        &[
            Slab { name: "topology/cells", global_rows: nc, width: k1, start: cch.start, data: &topo_l },
            Slab { name: "point/rank", global_rows: nn, width: 1, start: nch.start, data: &rank_l },
            Slab { name: "cell/rank", global_rows: nc, width: 1, start: cch.start, data: &crank_l },
            Slab { name: "particles/rank", global_rows: np, width: 1, start: pch.start, data: &prank_l },
        ],
    );
    ctx.agree(w.map_err(Error::from))?;
    drop(g);
    let t_out = pr.phase(ctx, "output", || format!("{}", scene.output_dir.display()));
    let rss = ctx.all_gather(crate::parallel::peak_rss_bytes());
    let u_norm = x.norm2()?;
    let mut summary = Summary::new(summary::Inputs {
        ctx,
        scene: &scene,
        sizes: summary::Sizes {
            dim: d,
            nodes: nn,
            cells: nc,
            particles: np,
            fe_dofs: nn * d,
            mf_dofs: np * d,
            edge_cut: fe_part.edge_cut + mf_part.edge_cut,
            visibility_tests: ctx.sum(cracks.tests() as f64) as u64,
            quadrature_points: ctx.sum(local.quadrature_points as f64) as u64,
        },
        probes,
        effects: crate::effects(&scene),
        mat: mat_stats,
        report: &report,
        times: summary::Times::new(ctx, [t_mesh, t_part, t_asm, t_solve, t_out], st, t_total),
        rss,
        errors,
        u_norm,
        u_max: ctx.max(disp_l.iter().chain(&pdisp_l).fold(0.0f64, |a, b| a.max(b.abs()))),
        vm_max,
    });
    summary.dofs.lm = n_lm_total * d;
    summary.dofs.total = base[size];
    summary.coupling = Some(summary::CouplingFigures {
        layers: cp.layers,
        weights: cp.weights,
        partition: cp.partition,
        overlap_cells: ov.cells.len(),
        multiplier_nodes: ov.nodes.len(),
        multiplier_nodes_per_rank: n_lm.clone(),
        pi_reproduction_error: pi_err,
        error_fe: scene.exact.as_ref().map(|_| err_fe),
        error_mf: scene.exact.as_ref().map(|_| err_mf),
        saddle: saddle.map(|r| summary::SaddleFigures {
            outer_iterations: r.outer.iterations,
            split_iterations: r.split_iterations.clone(),
            split_iterations_per_outer: r.split_iterations.iter().map(|&n| n as f64 / r.outer.iterations.max(1) as f64).collect(),
            gamma: r.gamma * scale,
            matrix: r.matrix,
        }),
    });
    crate::finish(ctx, args, &scene, staging, &xdmf_path, output::xdmf_coupled(d, nn, nc, np), &summary_path, &summary)?;
    Ok(summary)
}
