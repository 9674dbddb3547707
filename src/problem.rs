//! The discretise and partition stages: a scene becomes a [`Problem`], one of
//! plain FE, plain meshfree or coupled, made of subdomains.
//!
//! - [`FeDomain`]: the P1 space on Ω_I (the mesh, its graph and its
//!   Dirichlet constraints) and its material.
//! - [`MfDomain`]: the EFG space on Ω_II (particles, cracks, background
//!   cells, MLS) with its material and the box faces that carry the scene's
//!   boundary conditions (Nitsche, tractions).
//! - [`Glue`]: what a coupled problem adds between the two (method.md §3–4):
//!   the overlap Ξ, the energy weights α_I + α_II = 1 and the mesh before the
//!   meshfree core was cut out of it. M, R, A_Ξ and the lumped W are
//!   integrated from it at assembly.
//!
//! A plain FE scene on more than one rank is made by parts: the partition
//! first, then each rank's part of the mesh (`fe_by_parts`). Every other
//! scene is built alike on every rank; once partitioned, each rank keeps
//! the cells of Ω_I's mesh it reads (those of its own nodes, and the cells
//! of Ξ holding its particles), the cell lists and graph of its own nodes,
//! and the cloud's particles it reads ([`Problem::keep_own`]), all by
//! natural ids (issue 11: the discretise stage still makes them whole).
use std::collections::HashSet;

use crate::constraints::{self, Constraint};
use crate::coupling::{self, Locator, Overlap};
use crate::crack::Cracks;
use crate::efg::{self, Background, Bc, Efg, Weight, FACES};
use crate::fe;
use crate::material::{Material, Materials, PerCell};
use crate::mesh::{self, Csr, Mesh};
use crate::mls::Mls;
use crate::parallel::Ctx;
use crate::particles::Cloud;
use crate::partition::{self, Partition};
use crate::scene::{Data, MeshSpec, MeshfreeSpec, PartitionStrategy, Scene, Weights};
use crate::springs::Spring;
use crate::Error;

/// The P1 subdomain Ω_I.
pub struct FeDomain {
    /// The mesh, cut to the cells this rank reads once partitioned
    /// ([`FeDomain::keep_own`]), or made as this rank's part
    /// (`fe_by_parts`).
    pub mesh: Mesh,
    /// The cells around each node, and the nodes sharing a cell (the
    /// pattern of K_I and METIS's graph): once partitioned (or made by
    /// parts), the rows of this rank's nodes only.
    pub node_cells: Csr,
    pub graph: Csr,
    /// Dirichlet constraints (natural node ids).
    pub constraints: Vec<Constraint>,
    /// The body's default material, and each cell's.
    pub material: Material,
    pub materials: PerCell,
    /// The springs on boundaries this mesh has.
    pub springs: Vec<Spring>,
    /// The FE cells this rank made in the discretise stage: the whole
    /// mesh's (a coupled scene's with its core), or its part's.
    pub cells_made: usize,
    /// The partition this rank's part of the mesh was made from, until the
    /// partition stage takes it: a mesh made by parts (`fe_by_parts`)
    /// comes after its partition.
    pub partition: Option<Partition>,
}

impl FeDomain {
    /// What holds the body: the Dirichlet constraints and the springs'
    /// components, and the nodes that normal springs hold along a direction.
    pub fn held(&self) -> (Vec<Constraint>, Vec<(u32, [f64; 3])>) {
        assert!(self.mesh.is_whole(), "the springs' facets are all read, before the mesh is cut to a rank's own");
        let (mut h, along) = crate::springs::held_fe(&self.mesh, &self.node_cells, &self.springs);
        h.extend_from_slice(&self.constraints);
        (h, along)
    }

    /// Once partitioned, keeps the `cells` and `nodes` this rank reads
    /// ([`Mesh::cut`]; [`cells_read`] and the post-process's), and
    /// the node → cell lists and the graph of its own nodes only.
    pub fn keep_own(&mut self, part: &Partition, rank: usize, (cells, nodes): (Vec<bool>, Vec<bool>)) {
        let own = |v: usize| part.node_part[v] as usize == rank;
        self.mesh = self.mesh.cut(&cells, &nodes);
        self.node_cells = self.node_cells.keep_rows(own);
        self.graph = self.graph.keep_rows(own);
    }
}

/// The cells (natural ids, marked) that `rank` reads of a whole `mesh` and
/// its nodes: the cells of its own nodes (K_I's rows are theirs, and so are
/// the rows of M, Mᵀ and Ξ's H¹ Gram that it assembles; R's band cells are
/// among them), and the nodes of the boundary facets with a node of its own
/// (a facet may outlive its cell where the core was cut out:
/// `coupling::reduce` keeps the facets whose nodes stay).
pub fn cells_read(mesh: &Mesh, node_cells: &Csr, part: &Partition, rank: usize) -> (Vec<bool>, Vec<bool>) {
    let own = |v: usize| part.node_part[v] as usize == rank;
    let mut cells = vec![false; mesh.n_cells()];
    // (its own nodes too: a Gmsh file may list a node no cell holds)
    let mut nodes = vec![false; mesh.n_nodes()];
    for v in part.owned_nodes(rank).map(|n| part.old_of_new[n] as usize) {
        node_cells.row(v).iter().for_each(|&c| cells[c as usize] = true);
        nodes[v] = true;
    }
    for f in (0..mesh.n_facets()).filter(|&f| mesh.facet(f).iter().any(|&v| own(v as usize))) {
        mesh.facet(f).iter().for_each(|&v| nodes[v as usize] = true);
    }
    (cells, nodes)
}

/// The EFG subdomain Ω_II.
pub struct MfDomain {
    pub spec: MeshfreeSpec,
    pub cloud: Cloud,
    pub cracks: Cracks,
    pub bg: Background,
    pub mls: Mls,
    /// Ω_II's default material (meshfree.E may change its E), and zones.
    pub material: Material,
    pub materials: Materials,
    /// Box faces held by Nitsche: (face, components, value).
    pub dirichlet: Vec<(usize, Vec<usize>, Data)>,
    /// Box faces with a traction: (face, traction).
    pub neumann: Vec<(usize, Data)>,
    /// Box faces on springs: (face, stiffness per unit area).
    pub springs: Vec<(usize, [f64; 3])>,
}

impl MfDomain {
    /// The particles, their supports and the background quadrature, in a line.
    pub fn describe(&self) -> String {
        format!(
            "{} particles, ρ ≤ {:.4} ({} × the local spacing), {} background cells × {}^{} Gauss points",
            self.cloud.len(),
            self.cloud.rho_max(),
            self.spec.dilatation,
            self.bg.n_cells(),
            self.spec.gauss,
            self.spec.dim
        )
    }

    pub fn efg(&self) -> Efg<'_> {
        Efg { mls: self.mls, cloud: &self.cloud, cracks: &self.cracks, bg: &self.bg }
    }

    /// The boundary data of the EFG terms, all weighted by `alpha` if given.
    pub fn bc<'a>(&'a self, scene: &'a Scene, alpha: Option<&'a Weight<'a>>) -> Bc<'a> {
        Bc {
            dirichlet: self.dirichlet.iter().map(|(f, c, v)| (*f, c.clone(), v)).collect(),
            neumann: self.neumann.iter().map(|(f, t)| (*f, t)).collect(),
            springs: self.springs.clone(),
            body_force: scene.body_force.as_ref(),
            thermal: scene.thermal.as_ref(),
            exact: scene.exact.as_ref(),
            material: &self.material,
            materials: &self.materials,
            nitsche: self.spec.nitsche,
            alpha,
        }
    }
}

/// The glue of a coupled problem: Ξ on the full mesh and on Ω_I's mesh, and
/// the energy weights.
pub struct Glue {
    /// Ξ on the mesh before the meshfree core was removed (the full mesh:
    /// not kept, [`read_mesh`] reads it again for the auxiliary space).
    pub ov_full: Overlap,
    /// Ξ on Ω_I's mesh: its cells, its (multiplier) nodes and α_I at nodes.
    pub ov: Overlap,
    pub weights: Weights,
    pub layers: usize,
    pub strategy: PartitionStrategy,
    /// How M and R are integrated (`coupling.transfer`).
    pub transfer: crate::scene::Transfer,
    /// The full mesh's cells in the meshfree box (core and Ξ) as a mesh of
    /// their own, each one's cell of the full mesh, α_I at their nodes, and
    /// their locator (α_I at a point).
    boxed: Mesh,
    boxed_cells: Vec<u32>,
    boxed_alpha: Vec<f64>,
    inner: Locator,
    band_full: HashSet<u32>,
    band: HashSet<u32>,
}

impl Glue {
    /// The multipliers' basis that `coupling.transfer` asks for.
    pub fn multipliers(&self) -> coupling::Multipliers {
        match self.transfer {
            crate::scene::Transfer::Dual => coupling::Multipliers::Dual,
            _ => coupling::Multipliers::Standard,
        }
    }

    /// α_I at a point of the meshfree box (1 outside it).
    pub fn alpha_i(&self, x: &[f64; 3]) -> f64 {
        match self.weights {
            Weights::None => 1.0,
            Weights::Half => match self.locate_in_box(x) {
                Some((c, _)) if self.band_full.contains(&c) => 0.5,
                Some(_) => 0.0,
                None => 1.0,
            },
            // (α_I is P1 on the box's cells: continuous across them)
            Weights::Ramp => match self.inner.find_continuous(&self.boxed, x) {
                Some((c, l)) => ramp_alpha_i(&self.boxed, &self.boxed_alpha, c, &l),
                None => 1.0,
            },
        }
    }

    /// The cell of the full mesh in the meshfree box (core or Ξ) holding x,
    /// and x's barycentric coordinates there.
    pub fn locate_in_box(&self, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        self.inner.find(&self.boxed, x).map(|(c, l)| (self.boxed_cells[c as usize], l))
    }

    /// The nodes of the meshfree core (the full mesh's nodes that no cell
    /// of Ω_I holds), each with its nearest neighbour's distance along the
    /// core's cells.
    pub fn core_nodes(&self) -> Vec<([f64; 3], f64)> {
        let n = self.boxed.n_nodes();
        let mut in_omega_i = vec![false; n];
        let mut h = vec![f64::INFINITY; n];
        for (k, &c) in self.boxed_cells.iter().enumerate() {
            let cell = self.boxed.cell(k);
            let kept = !self.ov_full.removed[c as usize];
            for (i, &a) in cell.iter().enumerate() {
                in_omega_i[a as usize] |= kept;
                for &b in &cell[i + 1..] {
                    let (xa, xb) = (self.boxed.x(a as usize), self.boxed.x(b as usize));
                    let d = (0..3).map(|j| (xa[j] - xb[j]).powi(2)).sum::<f64>().sqrt();
                    h[a as usize] = h[a as usize].min(d);
                    h[b as usize] = h[b as usize].min(d);
                }
            }
        }
        (0..n).filter(|&v| !in_omega_i[v]).map(|v| (*self.boxed.x(v), h[v])).collect()
    }

    /// α_II = 1 − α_I (1 without weighting).
    pub fn alpha_ii(&self, x: &[f64; 3]) -> f64 {
        match self.weights {
            Weights::None => 1.0,
            _ => 1.0 - self.alpha_i(x),
        }
    }

    /// α_I at barycentric coordinates `l` of cell c of Ω_I's mesh: the same
    /// value as [`Glue::alpha_i`] there, without a point search (at the
    /// centroid: the mean of the cell's nodes', the weight of its K_e).
    pub fn cell_alpha(&self, mesh: &Mesh, c: usize, l: &[f64]) -> f64 {
        match self.weights {
            Weights::None => 1.0,
            Weights::Half => {
                if self.band.contains(&(c as u32)) {
                    0.5
                } else {
                    1.0
                }
            }
            Weights::Ramp => mesh.cell(c).iter().zip(l).map(|(&v, l)| l * self.ov.alpha_fe[v as usize]).sum(),
        }
    }
}

/// FE and meshfree subdomains glued on Ξ.
pub struct Coupled {
    pub fe: FeDomain,
    pub mf: MfDomain,
    pub glue: Glue,
}

/// What a scene asks to solve.
// One value per run: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum Problem {
    Fe(FeDomain),
    Mf(MfDomain),
    Coupled(Box<Coupled>),
}

impl Problem {
    pub fn fe(&self) -> Option<&FeDomain> {
        match self {
            Problem::Fe(f) => Some(f),
            Problem::Mf(_) => None,
            Problem::Coupled(c) => Some(&c.fe),
        }
    }
    /// Once partitioned over more than one rank: Ω_I keeps the cells this
    /// rank reads and the rows of its own nodes ([`FeDomain::keep_own`]),
    /// and the cloud the particles this rank reads (`particles_read`); a
    /// mesh made by parts (`fe_by_parts`) is this rank's part already.
    /// `reach` is where the post-process will look, planned on the whole
    /// mesh and cloud (on a mesh made by parts, within it). Collective;
    /// gives the most FE cells and the most particles a rank keeps (None
    /// without a mesh, without a meshfree region, or on one rank).
    pub fn keep_own(&mut self, ctx: &Ctx, parts: &Parts, reach: &crate::post::Reach) -> (Option<usize>, Option<usize>) {
        if ctx.size == 1 {
            return (None, None);
        }
        let kept = parts.mf.as_ref().map(|_| {
            let keep = self.particles_read(ctx, parts, reach);
            let mf = match self {
                Problem::Fe(_) => unreachable!("a meshfree partition"),
                Problem::Mf(m) => m,
                Problem::Coupled(c) => &mut c.mf,
            };
            mf.cloud = mf.cloud.cut(&keep);
            ctx.max(mf.cloud.kept_len() as f64) as usize
        });
        let fe = match self {
            Problem::Fe(f) => Some(f),
            Problem::Mf(_) => None,
            Problem::Coupled(c) => Some(&mut c.fe),
        };
        let cells = fe.zip(parts.fe.as_ref()).map(|(fe, part)| {
            if fe.mesh.is_whole() {
                let (mut cells, nodes) = cells_read(&fe.mesh, &fe.node_cells, part, ctx.rank);
                reach.cells_read(&mut cells);
                fe.keep_own(part, ctx.rank, (cells, nodes));
            } else {
                // a part is not cut again: it holds what the post-process reads
                assert!(reach.cells_kept_by(&fe.mesh), "the post-process reads only cells of a part made by parts");
            }
            ctx.max(fe.mesh.n_kept_cells() as f64) as usize
        });
        (cells, kept)
    }

    /// The particles this rank reads (natural ids, marked; on the whole
    /// cloud): its own, and those within 2ρ_max of them, so that which
    /// particle is nearest a point is decided on this rank as on the whole
    /// cloud ([`Cloud::nearest_within`]); and what each later stage reads:
    /// the EFG rows' points ([`efg::reads`]), the glue's band cells and
    /// rows ([`coupling::reads`]), the patches ([`crate::solve::aux::reads`])
    /// and the post-process ([`crate::post::Reach::reads`]).
    fn particles_read(&self, ctx: &Ctx, parts: &Parts, reach: &crate::post::Reach) -> Vec<bool> {
        let (mf, part) = (self.mf().expect("meshfree"), parts.mf.as_ref().expect("MF"));
        let cloud = &mf.cloud;
        let mut keep = vec![false; cloud.len()];
        let mut near = Vec::new();
        for a in part.owned_nodes(ctx.rank).map(|n| part.old_of_new[n]) {
            cloud.within(cloud.x(a), 2.0 * cloud.rho_max() * (1.0 + 1e-9), &mut near);
            near.iter().for_each(|&b| keep[b as usize] = true);
        }
        efg::reads(&mf.efg(), part, ctx.rank, &mut keep);
        if let Problem::Coupled(c) = self {
            let fe_part = parts.fe.as_ref().expect("FE");
            coupling::reads(&c.fe.mesh, &c.fe.node_cells, &c.glue.ov, fe_part, ctx.rank, cloud, &mut keep);
            crate::solve::aux::reads(c, parts, ctx.rank, &mut keep);
        }
        reach.reads(&mut keep);
        keep
    }
    pub fn mf(&self) -> Option<&MfDomain> {
        match self {
            Problem::Fe(_) => None,
            Problem::Mf(m) => Some(m),
            Problem::Coupled(c) => Some(&c.mf),
        }
    }
    pub fn glue(&self) -> Option<&Glue> {
        match self {
            Problem::Coupled(c) => Some(&c.glue),
            _ => None,
        }
    }
    pub fn dim(&self) -> usize {
        self.fe().map_or_else(|| self.mf().expect("a subdomain").spec.dim, |f| f.mesh.dim)
    }
    /// The multiplier nodes (FE node ids of Ξ, sorted); empty without glue.
    pub fn band_nodes(&self) -> &[u32] {
        self.glue().map_or(&[], |g| &g.ov.nodes)
    }

    /// One line on what was built, for the progress output.
    pub fn describe(&self) -> String {
        match self {
            Problem::Fe(f) => format!("{} nodes, {} cells ({}D)", f.mesh.n_nodes(), f.mesh.n_cells(), f.mesh.dim),
            Problem::Mf(m) => m.describe(),
            Problem::Coupled(c) => format!(
                "{} FE nodes, {} cells ({} in Ξ, {} removed); {} particles{}",
                c.fe.mesh.n_nodes(),
                c.fe.mesh.n_cells(),
                c.glue.ov.cells.len(),
                c.glue.ov_full.removed.iter().filter(|&&r| r).count(),
                c.mf.cloud.len(),
                c.mf.spec.placed.map_or(String::new(), |p| {
                    format!(
                        "; meshfree region placed around the cracks: {} ({} FE cells of {:.4} around them), δ = {:.5}",
                        c.mf.spec.boxes_text(),
                        p.margin_cells,
                        p.cell_size,
                        c.mf.spec.spacing
                    )
                })
            ),
        }
    }
}

/// The discretise stage: the scene's subdomains and glue, checked
/// (collective: every rank builds and checks the same problem, but a plain
/// FE scene on more than one rank, made by parts).
pub fn discretise(ctx: &Ctx, scene: &Scene) -> Result<Problem, Error> {
    match (&scene.mesh, &scene.meshfree, &scene.coupling) {
        (Some(_), Some(_), Some(_)) => {
            let full = read_mesh(ctx, scene)?;
            ctx.agree(coupled(scene, full).map(|c| Problem::Coupled(Box::new(c))))
        }
        (None, Some(_), _) => ctx.agree(meshfree_alone(scene).map(Problem::Mf)),
        // plain FE on more than one rank: no rank makes the whole mesh
        (Some(_), ..) if ctx.size > 1 => Ok(Problem::Fe(fe_by_parts(ctx, scene)?)),
        _ => {
            let mesh = read_mesh(ctx, scene)?;
            ctx.agree((|| {
                let fe = fe_domain(scene, mesh, scene)?;
                let (held, along) = fe.held();
                constraints::held(fe.mesh.dim, fe.mesh.coords(), &held, &along)?;
                Ok(Problem::Fe(fe))
            })())
        }
    }
}

/// The scene's mesh, checked, on every rank (collective): a Gmsh file is
/// read and checked on rank 0 alone and sent to the others; a box is made
/// on every rank. (Before it, every rank still reads a Gmsh file's header
/// counts for the memory guard, and the whole file where the scene's
/// validation needs its cell size or places a region.)
pub fn read_mesh(ctx: &Ctx, scene: &Scene) -> Result<Mesh, Error> {
    match scene.mesh.as_ref().expect("an FE scene") {
        MeshSpec::Box { .. } => ctx.agree(build_mesh(scene)),
        MeshSpec::Gmsh { .. } => {
            let root = ctx.agree(if ctx.rank == 0 { build_mesh(scene).map(Some) } else { Ok(None) })?;
            Ok(Mesh::broadcast(ctx, root))
        }
    }
}

/// The scene's mesh, checked: no degenerate cell, every Neumann boundary
/// known (serial: [`read_mesh`] is the collective read).
pub fn build_mesh(scene: &Scene) -> Result<Mesh, Error> {
    let m = match scene.mesh.as_ref().expect("an FE scene") {
        MeshSpec::Box { min, max, cells } => mesh::box_mesh(*min, *max, cells),
        MeshSpec::Gmsh { file } => {
            let m = mesh::read_gmsh(file)?;
            scene.check_expressions_at(m.dim, m.coords())?;
            m
        }
    };
    check_mesh(scene, &m)?;
    Ok(m)
}

/// The checks of [`build_mesh`] on the cells `m` keeps (a rank's part:
/// the ranks' parts hold every cell).
fn check_mesh(scene: &Scene, m: &Mesh) -> Result<(), Error> {
    // Degenerate cells are found here (for a Gmsh mesh on rank 0, whose
    // verdict the ranks agree on), not mid-assembly.
    if let Some(cell) = first_degenerate(m) {
        return Err(mesh::MeshError::Degenerate { cell, volume: 0.0 }.into());
    }
    check_boundaries(scene, m)
}

/// Every boundary the scene's tractions and springs name exists, and each
/// spring gives one stiffness or one per component.
fn check_boundaries(scene: &Scene, m: &Mesh) -> Result<(), Error> {
    for (k, n) in scene.neumann.iter().enumerate() {
        m.boundary_id(&n.boundary, &format!("neumann[{k}].boundary"))?;
    }
    for (k, s) in scene.springs.iter().enumerate() {
        m.boundary_id(&s.boundary, &format!("spring[{k}].boundary"))?;
        if s.given != 0 && s.given != m.dim {
            let why = format!("the mesh is {}D: give one number, or {}, one per component", m.dim, m.dim);
            return Err(scene_error(scene, &format!("spring[{k}].stiffness"), format!("{:?}", &s.stiffness[..s.given]), why));
        }
    }
    Ok(())
}

/// The lowest id of a degenerate cell among those `m` keeps.
fn first_degenerate(m: &Mesh) -> Option<usize> {
    let mut x = [[0.0; 3]; 4];
    let mut g = [[0.0; 3]; 4];
    m.cell_ids().find(|&c| {
        m.cell_coords(c, &mut x);
        fe::p1_gradients(m.dim, &x, &mut g).is_none()
    })
}

/// Ω_I of a plain FE scene on more than one rank, made by parts
/// (collective): each rank gets the cells around its own nodes and their
/// nodes, which is what [`Problem::keep_own`] would keep of the whole mesh
/// (a plain FE scene's post-process reads its own cells only), from a box
/// ([`box_part`]) or a Gmsh file ([`gmsh_part`]). The Dirichlet conditions
/// of each rank's own nodes are gathered on every rank, and whether they
/// hold the body is decided on the ranks' Gram matrices of the rigid
/// modes, summed. Only rank 0 ever holds a whole mesh: a Gmsh file's.
fn fe_by_parts(ctx: &Ctx, scene: &Scene) -> Result<FeDomain, Error> {
    let grid = match scene.mesh.as_ref().expect("an FE scene") {
        MeshSpec::Box { min, max, cells } => Some(mesh::BoxGrid::new(*min, *max, cells)),
        MeshSpec::Gmsh { .. } => None,
    };
    let Made { mesh, materials, part, cells_made } = match &grid {
        Some(grid) => box_part(ctx, scene, grid)?,
        None => gmsh_part(ctx, scene)?,
    };
    let own = |v: usize| part.node_part[v] as usize == ctx.rank;
    // the conditions of each rank's own nodes, on every rank
    let anywhere = |any: bool| ctx.max(f64::from(u8::from(any))) > 0.0;
    let mine = ctx.agree(constraints::dirichlet_at(scene, &mesh, |v| own(v as usize), anywhere).map_err(Error::from))?;
    let materials = match (materials, &grid) {
        (Some(m), _) => m,
        (None, Some(grid)) => ctx.agree(cell_materials(scene, &mesh, |c| (grid.centroid(c), None)))?,
        (None, None) => unreachable!("a Gmsh mesh's part comes with its materials"),
    };
    let packed: Vec<f64> = mine.iter().flat_map(|c| [c.node as f64, c.comp as f64, c.value]).collect();
    let mut all: Vec<Constraint> =
        ctx.all_gather_vec(&packed).chunks_exact(3).map(|c| Constraint { node: c[0] as u32, comp: c[1] as u8, value: c[2] }).collect();
    all.sort_by_key(|c| (c.node, c.comp));
    let node_cells = mesh.node_cells_where(own);
    let graph = mesh.node_graph(&node_cells);
    // the springs on boundaries with facets on some rank's part
    let here: Vec<f64> = scene.springs.iter().map(|s| f64::from(u8::from(has_facets(&mesh, &s.boundary)))).collect();
    let springs: Vec<Spring> = scene.springs.iter().zip(ctx.max_vec(&here)).filter(|&(_, n)| n > 0.0).map(|(s, _)| s.clone()).collect();
    // what holds the body: the rows of each rank's own nodes, about the
    // centre of every node's box
    let (mut held, mut along) = crate::springs::held_fe(&mesh, &node_cells, &springs);
    held.retain(|k| own(k.node as usize));
    along.retain(|&(v, _)| own(v as usize));
    held.extend(mine);
    let (lo, hi) = mesh::bounds_of(part.owned_nodes(ctx.rank).map(|n| mesh.x(part.old_of_new[n] as usize)));
    let far = ctx.max_vec(&[-lo[0], -lo[1], -lo[2], hi[0], hi[1], hi[2]]);
    let bounds = ([-far[0], -far[1], -far[2]], [far[3], far[4], far[5]]);
    let gram = ctx.sum_vec(&constraints::rigid_gram(mesh.dim, bounds, |v| *mesh.x(v as usize), &held, &along));
    ctx.agree(match constraints::free_of_gram(mesh.dim, &gram) {
        0 => Ok(()),
        free => Err(constraints::ConstraintError::Floating { free }.into()),
    })?;
    Ok(FeDomain {
        mesh,
        node_cells,
        graph,
        constraints: all,
        material: scene.material,
        materials,
        springs,
        cells_made,
        partition: Some(part),
    })
}

/// A rank's part of the mesh, as [`box_part`] and [`gmsh_part`] make it.
struct Made {
    mesh: Mesh,
    /// The cells' materials where they were decided on the whole mesh
    /// (None: the caller decides them, after the Dirichlet conditions'
    /// checks, in the order of the errors on one rank).
    materials: Option<PerCell>,
    /// The partition the part was made from.
    part: Partition,
    /// The cells this rank made (read, on rank 0, for a Gmsh file).
    cells_made: usize,
}

/// A box's part (collective): METIS cuts the box's node graph, made from
/// the grid on rank 0 alone ([`mesh::BoxGrid::graph`]); each rank then
/// makes the cells around its own nodes and their nodes
/// ([`mesh::BoxGrid::part`]) and checks them as [`check_mesh`] does (a
/// degenerate cell reported by the lowest id of all). No rank makes the
/// whole mesh.
fn box_part(ctx: &Ctx, scene: &Scene, grid: &mesh::BoxGrid) -> Result<Made, Error> {
    let part = ctx.agree(partition::partition_graph(grid.n_nodes(), || (grid.graph(), Vec::new()), &ctx.world).map_err(Error::from))?;
    let mut cells = vec![false; grid.n_cells()];
    let mut around = Vec::new();
    for v in part.owned_nodes(ctx.rank).map(|n| part.old_of_new[n] as usize) {
        grid.cells_around(v, &mut around);
        around.iter().for_each(|&c| cells[c as usize] = true);
    }
    let mesh = grid.part(&cells, &(0..grid.n_nodes()).map(|v| part.node_part[v] as usize == ctx.rank).collect::<Vec<_>>());
    drop(cells);
    let first = -ctx.max(-first_degenerate(&mesh).map_or(f64::INFINITY, |c| c as f64));
    if first.is_finite() {
        return Err(Error::from(mesh::MeshError::Degenerate { cell: first as usize, volume: 0.0 }).agreed(ctx));
    }
    ctx.agree(check_boundaries(scene, &mesh))?;
    Ok(Made { cells_made: mesh.n_kept_cells(), mesh, materials: None, part })
}

/// A Gmsh mesh's part (collective): rank 0 alone reads and checks the
/// whole mesh (the Dirichlet conditions' names and components before the
/// cells' materials, as on one rank), finds the materials and has METIS
/// cut its node graph, then cuts each rank's part ([`cells_read`]) and
/// sends it ([`Mesh::scatter`]).
fn gmsh_part(ctx: &Ctx, scene: &Scene) -> Result<Made, Error> {
    let read = || {
        let m = build_mesh(scene)?;
        constraints::dirichlet_at(scene, &m, |_| false, |any| any)?;
        let materials = cell_materials(scene, &m, |c| (m.centroid(c), m.group_of(c)))?;
        let node_cells = m.node_cells();
        Ok(Some((m, node_cells, materials)))
    };
    let root = ctx.agree(if ctx.rank == 0 { read() } else { Ok(None) })?;
    let mut n = vec![root.as_ref().map_or(0, |(m, _, _)| m.n_nodes() as u64)];
    ctx.broadcast_vec(&mut n);
    let graph = || root.as_ref().map(|(m, nc, _)| (m.node_graph(nc), Vec::new())).expect("rank 0 holds the mesh");
    let part = ctx.agree(partition::partition_graph(n[0] as usize, graph, &ctx.world).map_err(Error::from))?;
    let mut materials = root.as_ref().map_or_else(|| PerCell::new(&scene.materials(), 0, 0, |_| ([0.0; 3], None)), |(_, _, p)| p.clone());
    ctx.broadcast_vec(&mut materials.of_cell);
    let marks = |r: usize| root.as_ref().map(|(m, nc, _)| cells_read(m, nc, &part, r)).expect("rank 0 holds the mesh");
    let mesh = Mesh::scatter(ctx, root.as_ref().map(|(m, _, _)| (m, &marks as mesh::Marks)));
    let cells_made = root.as_ref().map_or(mesh.n_kept_cells(), |(m, _, _)| m.n_cells());
    Ok(Made { mesh, materials: Some(materials), part, cells_made })
}

/// Whether `mesh` holds a facet of the boundary `name` (of a cut mesh:
/// among those it keeps).
fn has_facets(mesh: &Mesh, name: &str) -> bool {
    mesh.boundary_id(name, "").is_ok_and(|t| mesh.facet_tags.contains(&t))
}

fn scene_error(scene: &Scene, key: &str, value: String, why: String) -> Error {
    crate::scene::SceneError::Invalid { path: scene.path.clone(), key: key.to_string(), value, why }.into()
}

/// Ω_I on `mesh`, with the Dirichlet conditions of `bcs` (the scene, or the
/// part of it that the FE side of a coupled scene still has).
fn fe_domain(scene: &Scene, mesh: Mesh, bcs: &Scene) -> Result<FeDomain, Error> {
    let constraints = constraints::dirichlet_constraints(bcs, &mesh)?;
    let node_cells = mesh.node_cells();
    let graph = mesh.node_graph(&node_cells);
    let materials = cell_materials(scene, &mesh, |c| (mesh.centroid(c), mesh.group_of(c)))?;
    // a boundary the mesh no longer has (inside a meshfree box) has its springs on the MLS side
    let springs = bcs.springs.iter().filter(|s| has_facets(&mesh, &s.boundary)).cloned().collect();
    let cells_made = mesh.n_kept_cells();
    Ok(FeDomain { mesh, node_cells, graph, constraints, material: scene.material, materials, springs, cells_made, partition: None })
}

/// Each of the mesh's cells' material, by its centroid and group (`cell`,
/// for every cell of the whole mesh), checked: a zone's group must exist,
/// and a zone must hold a cell or lie (partly) in the meshfree region.
fn cell_materials<'g>(scene: &Scene, mesh: &'g Mesh, cell: impl Fn(usize) -> ([f64; 3], Option<&'g str>)) -> Result<PerCell, Error> {
    for (k, z) in scene.zones.iter().enumerate() {
        if let crate::material::Place::Group(g) = &z.place {
            if !mesh.group_names.contains(g) {
                let known = if mesh.group_names.is_empty() { "none".to_string() } else { mesh.group_names.join(", ") };
                return Err(mesh::MeshError::UnknownGroup { key: format!("material.zone[{k}].group"), name: g.clone(), known }.into());
            }
        }
    }
    let materials = PerCell::new(&scene.materials(), mesh.dim, mesh.n_cells(), cell);
    // a zone must hold a cell, or lie (partly) in the meshfree region, whose points it then holds
    let mut held = vec![false; scene.zones.len()];
    for &z in materials.of_cell.iter().filter(|&&z| z > 0) {
        held[z as usize - 1] = true;
    }
    for (k, z) in scene.zones.iter().enumerate() {
        let in_mf = |mf: &MeshfreeSpec| match &z.place {
            crate::material::Place::Box { min, max } => {
                mf.patches.iter().any(|p| (0..mesh.dim).all(|i| max[i] > p.min[i] && min[i] < p.max[i]))
            }
            crate::material::Place::Group(_) => false,
        };
        if !held[k] && !scene.meshfree.as_ref().is_some_and(in_mf) {
            let why = "no cell's centroid lies in it (it is thinner than a cell, or outside the mesh): widen it or drop it".to_string();
            return Err(scene_error(scene, &format!("material.zone[{k}]"), format!("{:?}", z.place), why));
        }
    }
    Ok(materials)
}

/// Whether face f (as `FACES`) of the box `min..max` lies on the same face
/// of the body's box `lo..hi`.
fn on_body_face((lo, hi): ([f64; 3], [f64; 3]), (min, max): ([f64; 3], [f64; 3]), f: usize) -> bool {
    let k = f / 2;
    if f.is_multiple_of(2) {
        (min[k] - lo[k]).abs() < 1e-12
    } else {
        (max[k] - hi[k]).abs() < 1e-12
    }
}

fn face_id(name: &str, dim: usize, key: &str) -> Result<usize, Error> {
    FACES[..2 * dim].iter().position(|f| *f == name).ok_or_else(|| {
        Error::Mesh(mesh::MeshError::UnknownBoundary { key: key.to_string(), name: name.to_string(), known: FACES[..2 * dim].join(", ") })
    })
}

/// The particles, cracks and background cells of `[meshfree]`: one box, or
/// a placed region's patches, each with its lattice and grid; a patch's
/// face takes the region's conditions where it lies on the face of the
/// body's box `body` (every face of the box of a meshfree scene, `None`).
fn mf_parts(scene: &Scene, body: Option<([f64; 3], [f64; 3])>) -> Result<(Cloud, Cracks, Background, Mls), Error> {
    let mf = scene.meshfree.as_ref().expect("a meshfree scene");
    let mut clouds = Vec::new();
    for p in &mf.patches {
        clouds.push(Cloud::build(mf.dim, p.min, p.max, p.spacing, mf.dilatation, &mf.placement)?);
    }
    let cloud = if clouds.len() == 1 { clouds.remove(0) } else { Cloud::join(clouds, mf.dilatation)? };
    let cracks = Cracks::new(scene.cracks.clone());
    cracks.check_particles(cloud.positions(), mf.spacing)?;
    let faces = |p: &crate::scene::Patch| match body {
        None => [true; 6],
        Some(body) => std::array::from_fn(|f| f < 2 * mf.dim && on_body_face(body, (p.min, p.max), f)),
    };
    let grids: Vec<_> = mf.patches.iter().map(|p| (p.min, p.max, &p.cells[..], faces(p))).collect();
    let bg = Background::patches(mf.dim, &grids, mf.gauss);
    let mls = Mls { dim: mf.dim, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond };
    Ok((cloud, cracks, bg, mls))
}

/// The particles on the box faces with Dirichlet data or springs, as
/// constraints of their components (`node` = the particle).
fn held_particles(
    spec: &MeshfreeSpec,
    cloud: &Cloud,
    dirichlet: &[(usize, Vec<usize>, Data)],
    springs: &[(usize, [f64; 3])],
) -> Vec<Constraint> {
    let mut held = Vec::new();
    let sprung = springs.iter().map(|(f, k)| (*f, (0..spec.dim).filter(|&i| k[i] > 0.0).collect::<Vec<_>>()));
    for (f, comps) in dirichlet.iter().map(|(f, c, _)| (*f, c.clone())).chain(sprung) {
        let comps = &comps;
        // the face f of the region's box: a patch's particles there are held
        let (axis, at) = (f / 2, if f % 2 == 0 { spec.min[f / 2] } else { spec.max[f / 2] });
        let tol = 1e-9 * (spec.max[axis] - spec.min[axis]);
        for (i, x) in cloud.positions().iter().enumerate() {
            if (x[axis] - at).abs() <= tol {
                held.extend(comps.iter().map(|&comp| Constraint { node: i as u32, comp: comp as u8, value: 0.0 }));
            }
        }
    }
    held
}

/// A meshfree scene: every boundary is a face of the box; the particles on
/// the held faces must hold the body.
fn meshfree_alone(scene: &Scene) -> Result<MfDomain, Error> {
    let spec = scene.meshfree.clone().expect("a meshfree scene");
    let d = spec.dim;
    let (cloud, cracks, bg, mls) = mf_parts(scene, None)?;
    let mut dirichlet = Vec::new();
    for (k, c) in scene.dirichlet.iter().enumerate() {
        let f = face_id(&c.boundary, d, &format!("dirichlet[{k}].boundary"))?;
        dirichlet.push((f, constraints::components(c, k, d)?, c.value.clone()));
    }
    let mut springs = Vec::new();
    for (k, s) in scene.springs.iter().enumerate() {
        let f = face_id(&s.boundary, d, &format!("spring[{k}].boundary"))?;
        springs.push((f, s.on_axis(f / 2)));
    }
    constraints::held(d, cloud.positions(), &held_particles(&spec, &cloud, &dirichlet, &springs), &[])?;
    let mut neumann = Vec::new();
    for (k, n) in scene.neumann.iter().enumerate() {
        neumann.push((face_id(&n.boundary, d, &format!("neumann[{k}].boundary"))?, n.traction.clone()));
    }
    Ok(MfDomain { spec, cloud, cracks, bg, mls, material: scene.material, materials: scene.materials(), dirichlet, neumann, springs })
}

/// A coupled scene's geometry: the full mesh and its Ξ, Ω_I's mesh (the
/// meshfree core removed) and its Ξ, the particles, cracks and background
/// cells; checked: the box inside the mesh, Ξ not empty, no crack cutting
/// Ξ, no particle on a crack.
pub struct Geometry {
    pub full: Mesh,
    pub ov_full: Overlap,
    pub mesh: Mesh,
    pub ov: Overlap,
    pub cloud: Cloud,
    pub cracks: Cracks,
    pub bg: Background,
    pub mls: Mls,
    /// The full mesh's cells in the meshfree box (core and Ξ), and their locator.
    pub inner: Vec<u32>,
    pub inner_at: Locator,
}

/// Builds and checks a coupled scene's [`Geometry`] (serial: the inf-sup
/// and scaling studies use it without the rest of the problem).
pub fn geometry(scene: &Scene) -> Result<Geometry, Error> {
    geometry_on(scene, build_mesh(scene)?)
}

/// A coupled scene's [`Geometry`] on its mesh `full`, as read.
fn geometry_on(scene: &Scene, full: Mesh) -> Result<Geometry, Error> {
    let spec = scene.meshfree.as_ref().expect("coupled");
    let cp = scene.coupling.expect("coupled");
    let d = spec.dim;
    let (lo, hi) = full.bounds();
    if (0..d).any(|k| spec.min[k] < lo[k] - 1e-12 || spec.max[k] > hi[k] + 1e-12) {
        return Err(Error::Coupling(coupling::CouplingError::OutsideMesh { min: spec.min, max: spec.max }));
    }
    let boxes = spec.boxes();
    let ov_full = coupling::overlap_of_boxes(&full, &full.node_cells(), &boxes, cp.layers)?;
    let mesh = coupling::reduce(&full, &ov_full.removed);
    let ov = coupling::overlap_of_boxes(&mesh, &mesh.node_cells(), &boxes, cp.layers)?;
    let (mut cloud, cracks, bg, mls) = mf_parts(scene, Some((lo, hi)))?;
    let inner = inner_cells(&ov_full);
    let inner_at = Locator::new(&full, inner.clone());
    if placed_on_gmsh(scene) {
        // a box placed on a Gmsh mesh cuts cells: its lattice particles
        // whose supports hold no quadrature point with α_II > 0 would have
        // empty rows, and are dropped
        let keep = energetic_particles(&full, (&ov_full, &inner_at), cp.weights, &bg, &cloud);
        if keep.iter().any(|&k| !k) {
            cloud = cloud.subset(&keep);
        }
        if cloud.is_empty() {
            return Err(Error::Particles(crate::particles::ParticleError::Empty { min: spec.min, max: spec.max }));
        }
    }
    coupling::check_cracks(&mesh, &ov, &cracks)?;
    Ok(Geometry { full, ov_full, mesh, ov, cloud, cracks, bg, mls, inner, inner_at })
}

/// A coupled scene: its geometry, Ω_I's Dirichlet conditions, the box
/// faces on the domain boundary and the glue.
fn coupled(scene: &Scene, full: Mesh) -> Result<Coupled, Error> {
    let spec = scene.meshfree.clone().expect("coupled");
    let cp = scene.coupling.expect("coupled");
    let d = spec.dim;
    let Geometry { full, ov_full, mesh, ov, cloud, cracks, bg, mls, inner, inner_at } = geometry_on(scene, full)?;
    let (lo, hi) = full.bounds();
    // FE Dirichlet data on the boundaries the FE mesh still has (a boundary
    // wholly inside the meshfree box is held by Nitsche on the MLS side)
    let fe_bcs = Scene {
        dirichlet: scene
            .dirichlet
            .iter()
            .filter(|c| mesh.boundary_id(&c.boundary, "").is_ok_and(|t| mesh.facet_tags.contains(&t)))
            .cloned()
            .collect(),
        ..scene.clone()
    };
    let fe = FeDomain { cells_made: full.n_cells(), ..fe_domain(scene, mesh, &fe_bcs)? };
    // the box's faces on the domain boundary take the scene's conditions
    // there (a patch's faces, where they lie on the body's: mf_parts)
    let face_of = |name: &str| FACES[..2 * d].iter().position(|f| *f == name).filter(|&f| on_body_face((lo, hi), (spec.min, spec.max), f));
    check_conditions_kept(scene, &full, &ov_full, &face_of, (spec.min, spec.max))?;
    let mut dirichlet = Vec::new();
    for (k, c) in scene.dirichlet.iter().enumerate() {
        if let Some(f) = face_of(&c.boundary) {
            dirichlet.push((f, constraints::components(c, k, d)?, c.value.clone()));
        }
    }
    let neumann = scene.neumann.iter().filter_map(|c| face_of(&c.boundary).map(|f| (f, c.traction.clone()))).collect();
    let springs: Vec<_> = scene.springs.iter().filter_map(|s| face_of(&s.boundary).map(|f| (f, s.on_axis(f / 2)))).collect();
    // the FE and the meshfree side's held dofs together hold the body (Ξ glues them)
    let mut coords = fe.mesh.coords().to_vec();
    let (mut held, along) = fe.held();
    let n = coords.len() as u32;
    coords.extend_from_slice(cloud.positions());
    held.extend(held_particles(&spec, &cloud, &dirichlet, &springs).into_iter().map(|c| Constraint { node: c.node + n, ..c }));
    constraints::held(d, &coords, &held, &along)?;
    // Ω_II may be stiffer or softer (meshfree.E): its own material
    let m = scene.material;
    let material = Material::new(spec.young.unwrap_or(m.young), m.poisson, m.plane_stress).with_expansion(m.expansion);
    let materials = Materials { default: material, ..scene.materials() };
    let mf = MfDomain { spec, cloud, cracks, bg, mls, material, materials, dirichlet, neumann, springs };
    if !placed_on_gmsh(scene) {
        // (a region placed on a Gmsh mesh kept only such particles: geometry)
        check_particles_held(&full, &inner, &inner_at, &mf.cloud)?;
    }
    // the box's cells of the full mesh, on their own, find α_I at a point
    // (Glue::alpha_i); the full mesh is not kept
    drop(inner_at);
    let mut outside = vec![true; full.n_cells()];
    inner.iter().for_each(|&c| outside[c as usize] = false);
    let boxed = coupling::reduce(&full, &outside);
    // a boxed cell's nodes are its full cell's, in the same order
    let mut boxed_alpha = vec![0.0; boxed.n_nodes()];
    for (k, &c) in inner.iter().enumerate() {
        for (&b, &v) in boxed.cell(k).iter().zip(full.cell(c as usize)) {
            boxed_alpha[b as usize] = ov_full.alpha_fe[v as usize];
        }
    }
    drop(full);
    let glue = Glue {
        inner: Locator::new(&boxed, (0..boxed.n_cells() as u32).collect()),
        boxed,
        boxed_cells: inner,
        boxed_alpha,
        band_full: ov_full.cells.iter().copied().collect(),
        band: ov.cells.iter().copied().collect(),
        ov_full,
        ov,
        weights: cp.weights,
        layers: cp.layers,
        strategy: cp.partition,
        transfer: cp.transfer,
    };
    Ok(Coupled { fe, mf, glue })
}

/// A condition on a boundary whose facets the meshfree core cuts away
/// would be lost there: Ω_I's mesh drops those facets, and the MLS side
/// holds conditions only on the faces of its box (Nitsche), when the
/// boundary has a face's name and its dropped facets lie on that face. On a
/// box mesh that always holds; on a Gmsh mesh, a region reaching a held or
/// loaded boundary elsewhere is refused.
fn check_conditions_kept(
    scene: &Scene,
    full: &Mesh,
    ov_full: &Overlap,
    face_of: &dyn Fn(&str) -> Option<usize>,
    (min, max): ([f64; 3], [f64; 3]),
) -> Result<(), Error> {
    let kept = coupling::kept_nodes(full, &ov_full.removed);
    let d = full.dim;
    let tol = 1e-9 * (0..d).map(|k| max[k] - min[k]).fold(0.0, f64::max);
    let named = scene.dirichlet.iter().enumerate().map(|(k, c)| (format!("dirichlet[{k}].boundary"), &c.boundary));
    let named = named.chain(scene.neumann.iter().enumerate().map(|(k, c)| (format!("neumann[{k}].boundary"), &c.boundary)));
    let named = named.chain(scene.springs.iter().enumerate().map(|(k, c)| (format!("spring[{k}].boundary"), &c.boundary)));
    for (key, name) in named {
        let Ok(tag) = full.boundary_id(name, &key) else { continue };
        let face = face_of(name);
        for f in (0..full.n_facets()).filter(|&f| full.facet_tags[f] == tag) {
            let nodes = full.facet(f);
            if nodes.iter().all(|&v| kept[v as usize] != u32::MAX) {
                continue;
            }
            let on_face = face.is_some_and(|face| {
                let (k, at) = (face / 2, if face % 2 == 0 { min[face / 2] } else { max[face / 2] });
                nodes.iter().all(|&v| (full.x(v as usize)[k] - at).abs() <= tol)
            });
            if !on_face {
                let at = *full.x(nodes[0] as usize);
                return Err(coupling::CouplingError::ConditionInCore { key, boundary: name.clone(), at }.into());
            }
        }
    }
    Ok(())
}

/// Every particle's energy weight α_II must be positive somewhere in its
/// support, else its rows are empty and the system singular. That happens
/// when the box's faces cut through FE cells (an unstructured mesh): the
/// cells they cut stay in Ω_I with α_I = 1, and a particle near a face may
/// see only them. A particle is held when it lies in a cell of Ξ or of the
/// core, or one of their nodes lies in its support.
fn check_particles_held(full: &Mesh, inner: &[u32], inner_at: &Locator, cloud: &Cloud) -> Result<(), Error> {
    let mut held = vec![false; cloud.len()];
    let mut ids = Vec::new();
    let mut seen = vec![false; full.n_nodes()];
    for &c in inner {
        for &v in full.cell(c as usize) {
            if !std::mem::replace(&mut seen[v as usize], true) {
                cloud.near(full.x(v as usize), &mut ids);
                for &i in &ids {
                    held[i as usize] = true;
                }
            }
        }
    }
    let pos = cloud.positions();
    match (0..cloud.len()).find(|&i| !held[i] && inner_at.find(full, &pos[i]).is_none()) {
        Some(i) => Err(coupling::CouplingError::ParticleOutsideOverlap { particle: i, at: pos[i] }.into()),
        None => Ok(()),
    }
}

/// The ramp's α_I at barycentric coordinates `l` of cell c of the full mesh
/// (the P1 interpolant of the nodes' α_I).
fn ramp_alpha_i(mesh: &Mesh, alpha_fe: &[f64], c: u32, l: &[f64; 4]) -> f64 {
    mesh.cell(c as usize).iter().zip(l).map(|(&v, w)| w * alpha_fe[v as usize]).sum()
}

/// Whether femfree placed the meshfree region on a Gmsh mesh (its box then
/// cuts cells: [`energetic_particles`]).
fn placed_on_gmsh(scene: &Scene) -> bool {
    scene.meshfree.as_ref().is_some_and(|m| m.placed.is_some()) && matches!(scene.mesh, Some(MeshSpec::Gmsh { .. }))
}

/// The cells of the full mesh in Ω_II: the core and Ξ.
fn inner_cells(ov_full: &Overlap) -> Vec<u32> {
    let n = ov_full.removed.len() as u32;
    (0..n).filter(|&c| ov_full.removed[c as usize] || ov_full.cells.binary_search(&c).is_ok()).collect()
}

/// Per particle: whether its support holds a background quadrature point
/// where α_II > 0 (in a cell of Ξ or of the core, off Ξ's outer boundary
/// for ramp weights), so that its row of K_II is not empty.
fn energetic_particles(full: &Mesh, (ov_full, at): (&Overlap, &Locator), weights: Weights, bg: &Background, cloud: &Cloud) -> Vec<bool> {
    let mut keep = vec![false; cloud.len()];
    let (mut pts, mut ids) = (Vec::new(), Vec::new());
    for c in 0..bg.n_cells() {
        bg.volume_points(c, &mut pts);
        for (p, _) in &pts {
            let Some((cell, l)) = at.find(full, p) else { continue };
            let alpha_ii = match weights {
                Weights::Ramp => 1.0 - ramp_alpha_i(full, &ov_full.alpha_fe, cell, &l),
                Weights::Half | Weights::None => 1.0,
            };
            if alpha_ii > 1e-12 {
                cloud.near(p, &mut ids);
                for &i in &ids {
                    keep[i as usize] = true;
                }
            }
        }
    }
    keep
}

/// The partitions of a problem's FE nodes and particles.
pub struct Parts {
    pub fe: Option<Partition>,
    pub mf: Option<Partition>,
}

impl Parts {
    pub fn edge_cut(&self) -> usize {
        self.fe.as_ref().map_or(0, |p| p.edge_cut) + self.mf.as_ref().map_or(0, |p| p.edge_cut)
    }
    pub fn describe(&self, problem: &Problem) -> String {
        let ec = |p: &Option<Partition>| p.as_ref().map_or(0, |p| p.edge_cut);
        match problem {
            Problem::Fe(_) => format!("METIS, {} parts, edge cut {}", self.fe.as_ref().map_or(0, |p| p.parts), ec(&self.fe)),
            Problem::Mf(_) => {
                format!("METIS on the particle graph, {} parts, edge cut {}", self.mf.as_ref().map_or(0, |p| p.parts), ec(&self.mf))
            }
            Problem::Coupled(c) => {
                format!("METIS ({:?}): FE edge cut {}, particle edge cut {}", c.glue.strategy, ec(&self.fe), ec(&self.mf)).to_lowercase()
            }
        }
    }
}

/// The elimination (`"eliminate"`) cannot hold where Ξ's FE nodes carry
/// a Dirichlet condition (u_I is given there, not π u_II): a scene whose
/// solver femfree chose gets the route without it after all
/// ([`crate::scene::held_overlap_route`]: `"schur_aux"` in 3D, one
/// factorisation or `"schur_patch"` in 2D), which takes the same transfer;
/// a scene that names `"eliminate"` is refused, before anything
/// is assembled. The constraints are whole on every rank here, so every
/// rank settles alike.
pub fn settle_solver(scene: &mut Scene, problem: &Problem) -> Result<(), crate::solve::SolveError> {
    let Problem::Coupled(c) = problem else { return Ok(()) };
    if scene.solver.preset != crate::scene::Preset::Eliminate {
        return Ok(());
    }
    let Some(k) = c.fe.constraints.iter().find(|k| c.glue.ov.nodes.binary_search(&k.node).is_ok()) else { return Ok(()) };
    if scene.solver.chosen.is_none() {
        return Err(crate::solve::SolveError::HeldOnOverlap { at: *c.fe.mesh.x(k.node as usize), comp: k.comp });
    }
    let (preset, why) = crate::scene::held_overlap_route(problem.dim(), &c.mf.spec);
    scene.solver.preset = preset;
    scene.solver.chosen = Some(why);
    Ok(())
}

/// The partition stage (collective): METIS on the FE graph, on the particle
/// graph weighted by support size, or on both jointly; for a mesh made by
/// parts, the partition it was made from.
pub fn partition(ctx: &Ctx, problem: &mut Problem) -> Result<Parts, Error> {
    let fe_alone = |f: &FeDomain| ctx.agree(partition::partition(&f.mesh, &f.graph, &ctx.world).map_err(Error::from));
    let mf_alone = |m: &MfDomain| {
        ctx.agree(partition::partition_graph(m.cloud.len(), || efg::particle_graph(&m.cloud), &ctx.world).map_err(Error::from))
    };
    if let Problem::Fe(FeDomain { partition: made @ Some(_), .. }) = problem {
        return Ok(Parts { fe: made.take(), mf: None });
    }
    Ok(match problem {
        Problem::Fe(f) => Parts { fe: Some(fe_alone(f)?), mf: None },
        Problem::Mf(m) => Parts { fe: None, mf: Some(mf_alone(m)?) },
        // one rank: one part either way, without the joint graph's pairs
        Problem::Coupled(c) if c.glue.strategy == PartitionStrategy::Separate || ctx.size == 1 => {
            Parts { fe: Some(fe_alone(&c.fe)?), mf: Some(mf_alone(&c.mf)?) }
        }
        Problem::Coupled(c) => {
            // the particles' graphs on rank 0 alone
            let make = || {
                let (p_graph, p_work) = efg::particle_graph(&c.mf.cloud);
                partition::JointGraphs { p_graph, p_work, pairs: coupling::r_pairs(&c.fe.mesh, &c.glue.ov, &c.mf.cloud) }
            };
            let (fe, mf) = ctx.agree(partition::joint(&c.fe.mesh, &c.fe.graph, c.mf.cloud.len(), make, &ctx.world).map_err(Error::from))?;
            Parts { fe: Some(fe), mf: Some(mf) }
        }
    })
}

/// The moment matrix at every quadrature point of the background cells of
/// this rank's share (cells c with c mod ranks = rank): what `femfree
/// check` verifies before anything is assembled.
pub fn check_moments(ctx: &Ctx, mf: &MfDomain, glue: Option<&Glue>) -> Result<usize, crate::mls::MlsError> {
    let efg = mf.efg();
    let mut ws = efg::Workspace::default();
    let mut pts = Vec::new();
    let mut count = 0;
    for c in (0..mf.bg.n_cells()).filter(|c| c % ctx.size == ctx.rank) {
        mf.bg.volume_points(c, &mut pts);
        // (the assembly skips the points where α_II vanishes)
        for (p, _) in pts.iter().filter(|(p, _)| glue.is_none_or(|g| g.alpha_ii(p) != 0.0)) {
            efg.evaluate(p, |_| [0.0; 3], &mut ws)?;
            count += 1;
        }
    }
    Ok(count)
}

/// The nonzeros of a problem's whole matrix, from its discretisation:
/// K_I from the mesh graph, K_II from the particle graph (EFG couples
/// particles up to 2ρ apart: about 2^d × the support), M from Ξ's graph and
/// R from the particles within reach of each multiplier node.
pub fn nonzeros(ctx: &Ctx, problem: &Problem, layout: &crate::layout::BlockLayout) -> usize {
    let d = layout.dim;
    let mut nnz = 0;
    if let Some(f) = problem.fe() {
        // (a mesh made by parts has its own nodes' rows of the graph, collective)
        let graph = if f.mesh.is_whole() { f.graph.idx.len() } else { ctx.sum(f.graph.idx.len() as f64) as usize };
        nnz += (graph + f.mesh.n_nodes()) * d * d;
    }
    if let Some(m) = problem.mf() {
        let (graph, _) = efg::particle_graph(&m.cloud);
        nnz += (graph.idx.len() + m.cloud.len()) * d * d * (1usize << d);
    }
    if let Some(g) = problem.glue() {
        let f = problem.fe().expect("coupled");
        let m = problem.mf().expect("coupled");
        // R_sa reaches the particles whose support meets ψ_s's (radius h),
        // or, by nodal quadrature, holds x_s; M is diagonal then and with
        // dual multipliers
        let nodal = g.transfer == crate::scene::Transfer::Interpolation;
        let diagonal = g.transfer.m_diagonal();
        let h = if nodal { 0.0 } else { g.ov.h };
        let mut near = Vec::new();
        let r: usize =
            g.ov.nodes
                .iter()
                .map(|&s| {
                    m.cloud.reaching(f.mesh.x(s as usize), h, &mut near);
                    near.len()
                })
                .sum();
        let band_graph: usize = g.ov.nodes.iter().map(|&s| if diagonal { 1 } else { f.graph.row(s as usize).len() + 1 }).sum();
        // M and Mᵀ, R and Rᵀ, d per node pair
        nnz += 2 * (band_graph + r) * d;
    }
    nnz
}
