//! The post-process stage: from the solution, the fields each subdomain
//! writes (in natural numbering), the error against an exact solution, the
//! norms, the probes and, for a coupled problem, the glue's figures.
//!
//! - Ω_I: displacement and rank at the owned nodes; strain, stress, von
//!   Mises and rank on the owned cells.
//! - Ω_II: displacement u_h(x_i) (MLS has no Kronecker-delta property: the
//!   coefficients are not the values), stress and von Mises at the owned
//!   particles.
//! - Glue: λ and α_I at the FE nodes, α_II at the particles, the blended
//!   α_I u_I + α_II u_II at both, and the π reproduction check.
//!
//! Errors are weighted as the energy is: α_I on the FE side, α_II on the
//! meshfree side; since α_I + α_II = 1 the two parts add up to the norms
//! over the whole domain.
use serde::{Deserialize, Serialize};

use crate::assembly::system::System;
use crate::coupling::{self, Locator};
use crate::efg::{self, Workspace};
use crate::fe::{self, post::ErrorSums};
use crate::layout::BlockLayout;
use crate::output::{Center, Field, Grid, Kind, Topology};
use crate::parallel::Ctx;
use crate::petsc::{Int, Vector};
use crate::problem::{FeDomain, MfDomain, Parts, Problem};
use crate::scene::Scene;
use crate::Error;

#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct ErrorNorms {
    pub l2: f64,
    pub h1: f64,
    pub l2_relative: f64,
    pub h1_relative: f64,
}

impl ErrorNorms {
    /// NaN norms (a run that has no exact solution or failed).
    pub const NAN: ErrorNorms = ErrorNorms { l2: f64::NAN, h1: f64::NAN, l2_relative: f64::NAN, h1_relative: f64::NAN };
}

/// The displacement at a probe point of the scene.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Probe {
    pub point: [f64; 3],
    pub displacement: [f64; 3],
}

/// What the post-processing found.
pub struct Post {
    /// One grid per subdomain: the FE mesh first, then the particles.
    pub grids: Vec<Grid>,
    pub errors: Option<ErrorNorms>,
    pub u_max: f64,
    pub vm_max: f64,
    pub probes: Vec<Probe>,
    pub glue: Option<GlueFigures>,
    /// K_I, K_II and J at the tips of 2D cracks (none without a crack tip).
    pub fracture: Option<crate::fracture::Fracture>,
    /// The rows of x read from other ranks, summed over the ranks.
    pub ghost_rows: u64,
}

/// The glue's figures: the transfer operator's reproduction error and the
/// error of each side.
pub struct GlueFigures {
    pub pi_reproduction_error: f64,
    pub error_fe: Option<ErrorNorms>,
    pub error_mf: Option<ErrorNorms>,
}

/// The solution's values that this rank reads: its own rows, and the ghost
/// rows its fields, error sums and probes reach ([`needed`]), sorted by
/// global row; NaN for any other row.
struct Values<'a> {
    /// This rank's rows, from `layout.first()` on.
    own: Vec<f64>,
    /// The ghost rows (sorted) and their values.
    ghost_rows: Vec<Int>,
    ghost_vals: Vec<f64>,
    layout: &'a BlockLayout,
    parts: &'a Parts,
    scale: f64,
}

impl Values<'_> {
    /// The d values from global row g on (a node's components; a node's
    /// rows are all owned or all ghosts), zero-padded to 3.
    #[inline]
    fn node(&self, g: usize) -> [f64; 3] {
        let d = self.layout.dim;
        let at = |vals: &[f64], i: usize| -> [f64; 3] { std::array::from_fn(|c| if c < d { vals[i + c] } else { 0.0 }) };
        match self.layout.local(g) {
            Some(i) => at(&self.own, i),
            None => match self.ghost_rows.binary_search(&(g as Int)) {
                Ok(i) => at(&self.ghost_vals, i),
                Err(_) => std::array::from_fn(|c| if c < d { f64::NAN } else { 0.0 }),
            },
        }
    }
    fn fe(&self, v: u32) -> [f64; 3] {
        let p = self.parts.fe.as_ref().expect("FE").new_of_old[v as usize] as usize;
        self.node(self.layout.fe(p, 0))
    }
    fn mf(&self, i: u32) -> [f64; 3] {
        let a = self.parts.mf.as_ref().expect("MF").new_of_old[i as usize] as usize;
        self.node(self.layout.mf(a, 0))
    }
    /// λ on band node k, in the unscaled system's units.
    fn lm(&self, k: usize) -> [f64; 3] {
        self.node(self.layout.lm(k, 0)).map(|v| self.scale * v)
    }
    fn cell(&self, mesh: &crate::mesh::Mesh, c: usize) -> [[f64; 3]; 4] {
        let mut u = [[0.0; 3]; 4];
        for (k, &v) in mesh.cell(c).iter().enumerate() {
            u[k] = self.fe(v);
        }
        u
    }
}

/// The FE nodes and the particles whose values this rank's post-process
/// reads (natural numbering, marked):
/// - the nodes of its cells and its own nodes (cell fields, nodal fields);
/// - the particles whose supports hold its particles, and the FE nodes of
///   Ξ's cell around each of them (u_h and the blended field there);
/// - the particles whose supports hold its FE nodes of Ξ (the blended
///   field), and those reaching its background cells (the error sums);
/// - what the probes it evaluates reach;
/// - the particles whose supports reach its cells of the J domains' grids
///   ([`crate::fracture::Grids`]).
fn needed(ctx: &Ctx, scene: &Scene, problem: &Problem, parts: &Parts, reach: &Reach) -> (Vec<bool>, Vec<bool>) {
    let mut fe_need = vec![false; problem.fe().map_or(0, |f| f.mesh.n_nodes())];
    let mut mf_need = vec![false; problem.mf().map_or(0, |m| m.cloud.len())];
    let mut near = Vec::new();
    if let (Some(fe), Some(part)) = (problem.fe(), parts.fe.as_ref()) {
        for &c in &reach.fe_cells {
            fe.mesh.cell(c as usize).iter().for_each(|&n| fe_need[n as usize] = true);
        }
        part.owned_nodes(ctx.rank).for_each(|n| fe_need[part.old_of_new[n] as usize] = true);
    }
    if let (Some(mf), Some(part)) = (problem.mf(), parts.mf.as_ref()) {
        for (center, r) in reach.j_grids.iter().flat_map(|g| g.balls()) {
            mf.cloud.reaching(&center, r, &mut near);
            near.iter().for_each(|&i| mf_need[i as usize] = true);
        }
        for n in part.owned_nodes(ctx.rank) {
            mf.cloud.near(mf.cloud.x(part.old_of_new[n]), &mut near);
            near.iter().for_each(|&i| mf_need[i as usize] = true);
        }
        for &c in &reach.error_cells {
            let (center, r) = mf.bg.cell_ball(c);
            mf.cloud.reaching(&center, r, &mut near);
            near.iter().for_each(|&i| mf_need[i as usize] = true);
        }
    }
    if let (Problem::Coupled(c), Some(fe_part)) = (problem, parts.fe.as_ref()) {
        let (mesh, ov, cloud) = (&c.fe.mesh, &c.glue.ov, &c.mf.cloud);
        for n in fe_part.owned_nodes(ctx.rank) {
            let v = fe_part.old_of_new[n];
            if ov.alpha_fe[v as usize] < 1.0 && ov.nodes.binary_search(&v).is_ok() {
                cloud.near(mesh.x(v as usize), &mut near);
                near.iter().for_each(|&i| mf_need[i as usize] = true);
            }
        }
        for (cell, _) in reach.in_band.iter().filter_map(|&(_, at)| at) {
            mesh.cell(cell as usize).iter().for_each(|&v| fe_need[v as usize] = true);
        }
    }
    // (a probe in an FE cell lies in one of this rank's own cells, whose
    // nodes are marked above)
    for (k, at) in &reach.probes {
        if let (ProbeAt::Mls, Some(mf)) = (at, problem.mf()) {
            mf.cloud.near(&scene.probes[*k], &mut near);
            near.iter().for_each(|&i| mf_need[i as usize] = true);
        }
    }
    (fe_need, mf_need)
}

/// A cell holding a point, and the point's barycentric coordinates there.
type Located = (u32, [f64; 4]);

/// How a rank evaluates a probe point: by MLS, or in one of its FE cells.
enum ProbeAt {
    Mls,
    Cell(Located),
}

/// Where this rank's post-process looks, built once for its reads
/// (`needed`) and for the fields that read the values. It is planned after
/// the partition, before the cloud is cut ([`Reach::new`]): which rank
/// evaluates what goes by the particle nearest a point, and what it reads
/// decides what the rank keeps ([`Reach::reads`]).
pub struct Reach {
    /// This rank's FE cells.
    fe_cells: Vec<u32>,
    /// At each of this rank's particles (coupled; in the order of its
    /// rows): α_II, and where α_II < 1 the cell of Ξ holding it with the
    /// barycentric coordinates there (u_I for the blended field).
    in_band: Vec<(f64, Option<Located>)>,
    /// The probes (their index in the scene's list) this rank evaluates:
    /// one rank each ([`probes_at`]).
    probes: Vec<(usize, ProbeAt)>,
    /// The background cells whose error sums this rank adds: those whose
    /// centre's nearest particle it owns, so that their particles are
    /// mostly its own (round-robin cells would reach every particle).
    error_cells: Vec<usize>,
    /// The J domains' grids, where a crack has a tip or a front: their
    /// cells go by the owner of the particle nearest their centre too, in
    /// runs of equal work ([`crate::fracture::Grids`]).
    j_grids: Option<crate::fracture::Grids>,
    /// The FE nodes and the particles all this reads ([`needed`]), marked.
    fe_need: Vec<bool>,
    mf_need: Vec<bool>,
}

impl Reach {
    /// Marks in `keep` (natural ids) the FE cells this rank's post-process
    /// reads: its own, and the cells of Ξ holding its particles.
    pub fn cells_read(&self, keep: &mut [bool]) {
        self.fe_cells.iter().for_each(|&c| keep[c as usize] = true);
        self.in_band.iter().filter_map(|&(_, at)| at).for_each(|(c, _)| keep[c as usize] = true);
    }

    /// Whether `mesh` keeps every FE cell this rank's post-process reads (a
    /// mesh made by parts must: it is not cut again).
    pub fn cells_kept_by(&self, mesh: &crate::mesh::Mesh) -> bool {
        let band = self.in_band.iter().filter_map(|&(_, at)| at).map(|(c, _)| c);
        self.fe_cells.iter().copied().chain(band).all(|c| mesh.keeps_cell(c as usize))
    }

    /// Marks in `keep` (natural ids) the particles this rank's post-process
    /// reads (`needed`: their values, and so their positions and supports).
    pub fn reads(&self, keep: &mut [bool]) {
        keep.iter_mut().zip(&self.mf_need).for_each(|(k, &n)| *k |= n);
    }

    /// Collective: the J domains' scales are agreed by the ranks, and the
    /// probes given each to one rank (`probes_at`). The cloud is whole.
    pub fn new(ctx: &Ctx, scene: &Scene, problem: &Problem, parts: &Parts) -> Reach {
        let fe_cells = match (problem.fe(), parts.fe.as_ref()) {
            (Some(f), Some(p)) => crate::assembly::owned_cells(&f.mesh, p, ctx.rank),
            _ => Vec::new(),
        };
        let in_band = match (problem, parts.mf.as_ref()) {
            (Problem::Coupled(c), Some(part)) => {
                let (mesh, band) = (&c.fe.mesh, Locator::new(&c.fe.mesh, c.glue.ov.cells.clone()));
                let at = |x: &[f64; 3]| {
                    let a2 = c.glue.alpha_ii(x);
                    (a2, if a2 < 1.0 { band.find(mesh, x) } else { None })
                };
                part.owned_nodes(ctx.rank).map(|n| at(c.mf.cloud.x(part.old_of_new[n]))).collect()
            }
            _ => Vec::new(),
        };
        // the rank that owns the particle nearest a point
        let owner = |mf: &MfDomain, part: &crate::partition::Partition, x: &[f64; 3]| part.node_part[mf.cloud.nearest(x) as usize] as usize;
        let probes = probes_at(ctx, scene, problem, &fe_cells, |x| {
            let (mf, part) = (problem.mf().expect("MLS"), parts.mf.as_ref().expect("MF"));
            owner(mf, part, x) == ctx.rank
        });
        let error_cells = match (problem.mf(), parts.mf.as_ref()) {
            (Some(mf), Some(part)) if scene.exact.is_some() => {
                (0..mf.bg.n_cells()).filter(|&c| owner(mf, part, &mf.bg.cell_ball(c).0) == ctx.rank).collect()
            }
            _ => Vec::new(),
        };
        let j_grids = match (problem.mf(), parts.mf.as_ref()) {
            (Some(mf), Some(part)) if crate::fracture::applies(mf) => {
                Some(crate::fracture::Grids::new(ctx, mf, problem.glue(), |x| owner(mf, part, x)))
            }
            _ => None,
        };
        let mut reach = Reach { fe_cells, in_band, probes, error_cells, j_grids, fe_need: Vec::new(), mf_need: Vec::new() };
        (reach.fe_need, reach.mf_need) = needed(ctx, scene, problem, parts, &reach);
        reach
    }
}

/// The probes this rank evaluates (collective, one reduction for all): one
/// inside the meshfree region ([`by_mls`]) by the owner of the particle
/// nearest it (`mine`); one elsewhere by the rank whose own FE cells hold
/// it deepest (the least barycentric coordinate largest: on a face between
/// two ranks' cells either side, as round-off gives it, and the lowest rank
/// where they are equal bit for bit; P1 is continuous there); none outside
/// both (NaN).
fn probes_at(ctx: &Ctx, scene: &Scene, problem: &Problem, fe_cells: &[u32], mine: impl Fn(&[f64; 3]) -> bool) -> Vec<(usize, ProbeAt)> {
    let mut out = Vec::new();
    if scene.probes.is_empty() {
        return out;
    }
    let (fe, n) = (problem.fe(), scene.probes.len());
    let mls: Vec<bool> = scene.probes.iter().map(|p| by_mls(problem, p)).collect();
    let own = fe.filter(|_| mls.contains(&false)).map(|f| Locator::for_few_queries(&f.mesh, fe_cells.to_vec()));
    // per rank and FE probe, the depth of the cell holding it (−∞: none;
    // the other ranks' slots 0, summed)
    let mut depth = vec![0.0; ctx.size * n];
    let mut found = vec![None; n];
    for (k, p) in scene.probes.iter().enumerate() {
        if mls[k] {
            if mine(p) {
                out.push((k, ProbeAt::Mls));
            }
            continue;
        }
        let (Some(f), Some(own)) = (fe, &own) else { continue };
        found[k] = own.find(&f.mesh, p);
        depth[ctx.rank * n + k] =
            found[k].map_or(f64::NEG_INFINITY, |(_, l)| l[..=f.mesh.dim].iter().copied().fold(f64::INFINITY, f64::min));
    }
    let depth = ctx.sum_vec(&depth);
    for (k, at) in found.into_iter().enumerate() {
        let all = (0..ctx.size).map(|r| depth[r * n + k]);
        let best = all.clone().fold(f64::NEG_INFINITY, f64::max);
        if let Some(at) = at.filter(|_| all.clone().position(|x| x == best) == Some(ctx.rank)) {
            out.push((k, ProbeAt::Cell(at)));
        }
    }
    out
}

/// Whether a probe point is evaluated by MLS: anywhere in a meshfree
/// problem; in a coupled one inside the box, in a cell of Ξ or of the core
/// (a box placed on a Gmsh mesh cuts cells: those stay FE).
fn by_mls(problem: &Problem, p: &[f64; 3]) -> bool {
    problem.mf().is_some_and(|m| {
        problem.fe().is_none()
            || (m.spec.patches.iter().any(|b| (0..m.spec.dim).all(|k| p[k] > b.min[k] && p[k] < b.max[k]))
                && problem.glue().is_none_or(|g| g.locate_in_box(p).is_some()))
    })
}

/// This rank's rows of x, and the ghost rows [`needed`] names, from their
/// owners (collective): x is never gathered whole.
fn read_rows<'a>(x: &Vector, parts: &'a Parts, layout: &'a BlockLayout, sys: &System, reach: &Reach) -> Result<Values<'a>, Error> {
    let d = layout.dim;
    let (fe_need, mf_need) = (&reach.fe_need, &reach.mf_need);
    let mut idx: Vec<Int> = Vec::new();
    let mut rows = |need: &[bool], row: &dyn Fn(usize, usize) -> usize| {
        for n in need.iter().enumerate().filter(|&(_, &k)| k).map(|(n, _)| n) {
            idx.extend((0..d).map(|c| row(n, c)).filter(|&g| layout.local(g).is_none()).map(|g| g as Int));
        }
    };
    if let Some(p) = parts.fe.as_ref() {
        rows(fe_need, &|n, c| layout.fe(p.new_of_old[n] as usize, c));
    }
    if let Some(p) = parts.mf.as_ref() {
        rows(mf_need, &|n, c| layout.mf(p.new_of_old[n] as usize, c));
    }
    idx.sort_unstable();
    let ghost_vals = x.gather(&idx)?;
    let own = x.with_local(|own| own.to_vec())?;
    Ok(Values { own, ghost_rows: idx, ghost_vals, layout, parts, scale: sys.glue.as_ref().map_or(1.0, |g| g.scale) })
}

/// Σ over the ranks, as norms.
pub fn norms(ctx: &Ctx, e: &ErrorSums) -> ErrorNorms {
    let (l2, h1, el2, eh1) = (ctx.sum(e.l2).sqrt(), ctx.sum(e.h1).sqrt(), ctx.sum(e.exact_l2).sqrt(), ctx.sum(e.exact_h1).sqrt());
    ErrorNorms { l2, h1, l2_relative: l2 / el2.max(f64::MIN_POSITIVE), h1_relative: h1 / eh1.max(f64::MIN_POSITIVE) }
}

/// The post-process stage (collective).
pub fn post_process(
    ctx: &Ctx,
    scene: &Scene,
    problem: &Problem,
    parts: &Parts,
    layout: &BlockLayout,
    sys: &System,
    x: &Vector,
    reach: &Reach,
) -> Result<Post, Error> {
    let vals = read_rows(x, parts, layout, sys, reach)?;
    let mut grids = Vec::new();
    let (mut e_fe, mut e_mf) = (None, None);
    let (mut u_max, mut vm_max) = (0.0f64, 0.0f64);
    if let Some(fe) = problem.fe() {
        let (grid, e, um, vm) = fe_fields(ctx, scene, problem, fe, parts, &vals, reach)?;
        grids.push(grid);
        (e_fe, u_max, vm_max) = (e, um, vm);
    }
    if let Some(mf) = problem.mf() {
        let (grid, e, um, vm) = ctx.agree(mf_fields(ctx, scene, problem, mf, parts, &vals, reach))?;
        grids.push(grid);
        e_mf = e;
        (u_max, vm_max) = (u_max.max(um), vm_max.max(vm));
    }
    let errors = scene.exact.as_ref().map(|_| {
        let zero = ErrorSums::default();
        let (f, m) = (e_fe.as_ref().unwrap_or(&zero), e_mf.as_ref().unwrap_or(&zero));
        let both = ErrorSums { l2: f.l2 + m.l2, h1: f.h1 + m.h1, exact_l2: f.exact_l2 + m.exact_l2, exact_h1: f.exact_h1 + m.exact_h1 };
        match (&e_fe, &e_mf) {
            (Some(_), Some(_)) => {
                // the whole domain's error: the two weighted parts add up
                let (nf, nm) = (norms(ctx, f), norms(ctx, m));
                let (l2, h1) = (nf.l2.hypot(nm.l2), nf.h1.hypot(nm.h1));
                let ex = |a: f64, b: f64| (ctx.sum(a) + ctx.sum(b)).sqrt().max(f64::MIN_POSITIVE);
                ErrorNorms { l2, h1, l2_relative: l2 / ex(f.exact_l2, m.exact_l2), h1_relative: h1 / ex(f.exact_h1, m.exact_h1) }
            }
            _ => norms(ctx, &both),
        }
    });
    let glue = match problem {
        Problem::Coupled(c) => Some(GlueFigures {
            pi_reproduction_error: ctx.agree(pi_reproduction(ctx, c, parts, sys))?,
            error_fe: e_fe.as_ref().map(|e| norms(ctx, e)),
            error_mf: e_mf.as_ref().map(|e| norms(ctx, e)),
        }),
        _ => None,
    };
    let probes = probes(ctx, scene, problem, &vals, reach)?;
    // stress intensity factors only where a crack has a 2D tip or a 3D front
    let fracture = match (problem.mf(), &reach.j_grids) {
        (Some(mf), Some(grids)) => Some(ctx.agree(crate::fracture::tips(ctx, mf, grids, scene.thermal.as_ref(), |i| vals.mf(i)))?),
        _ => None,
    };
    let ghost_rows = ctx.sum(vals.ghost_rows.len() as f64) as u64;
    Ok(Post { grids, errors, u_max: ctx.max(u_max), vm_max: ctx.max(vm_max), probes, glue, fracture, ghost_rows })
}

/// Ω_I's grid, its error sums (α_I-weighted when coupled), max |u| and max
/// von Mises of this rank.
fn fe_fields(
    ctx: &Ctx,
    scene: &Scene,
    problem: &Problem,
    fe: &FeDomain,
    parts: &Parts,
    vals: &Values,
    reach: &Reach,
) -> Result<(Grid, Option<ErrorSums>, f64, f64), Error> {
    let (mesh, d) = (&fe.mesh, fe.mesh.dim);
    let part = parts.fe.as_ref().expect("FE");
    let cells = reach.fe_cells.as_slice();
    let nodes: Vec<u32> = part.owned_nodes(ctx.rank).map(|n| part.old_of_new[n]).collect();
    let cell_u = |c: usize| vals.cell(mesh, c);
    let (cf, errors) = fe::post::cell_fields(mesh, cells, &fe.materials, scene.thermal.as_ref(), scene.exact.as_ref(), cell_u);
    let u: Vec<[f64; 3]> = nodes.iter().map(|&v| vals.fe(v)).collect();
    let u_max = u.iter().flat_map(|u| u[..d].iter()).fold(0.0f64, |a, b| a.max(b.abs()));
    let vm_max = cf.von_mises.iter().copied().fold(0.0, f64::max);
    let (nn, nc) = (mesh.n_nodes(), mesh.n_cells());
    let rank = vec![ctx.rank as f64; nodes.len().max(cells.len())];
    let mut fields = vec![
        Field::natural(ctx, "displacement", "point/displacement", Center::Node, Kind::Vector, nn, &nodes, u.as_flattened()),
        Field::natural_i32(ctx, "node_rank", "point/rank", Center::Node, nn, &nodes, &rank[..nodes.len()]),
        Field::natural(ctx, "strain", "cell/strain", Center::Cell, Kind::Tensor6, nc, cells, cf.strain.as_flattened()),
        Field::natural(ctx, "stress", "cell/stress", Center::Cell, Kind::Tensor6, nc, cells, cf.stress.as_flattened()),
        Field::natural(ctx, "von_mises", "cell/von_mises", Center::Cell, Kind::Scalar, nc, cells, &cf.von_mises),
        Field::natural_i32(ctx, "cell_rank", "cell/rank", Center::Cell, nc, cells, &rank[..cells.len()]),
    ];
    if let Problem::Coupled(c) = problem {
        // λ and α_I at the FE nodes, and the blended α_I u_I + α_II u_II (u_II by MLS on Ξ)
        let ov = &c.glue.ov;
        let lam: Vec<[f64; 3]> = nodes.iter().map(|v| ov.nodes.binary_search(v).map_or([0.0; 3], |k| vals.lm(k))).collect();
        let alpha: Vec<f64> = nodes.iter().map(|&v| ov.alpha_fe[v as usize]).collect();
        let (efg, mut ws) = (c.mf.efg(), Workspace::default());
        let mut blended = Vec::with_capacity(nodes.len());
        let r: Result<(), Error> = nodes.iter().zip(&u).zip(&alpha).try_for_each(|((&v, ui), &a)| {
            let uii = if a < 1.0 && ov.nodes.binary_search(&v).is_ok() {
                efg.evaluate(mesh.x(v as usize), |i| vals.mf(i), &mut ws)?.0
            } else {
                *ui
            };
            blended.push(std::array::from_fn::<f64, 3, _>(|k| a * ui[k] + (1.0 - a) * uii[k]));
            Ok(())
        });
        ctx.agree(r)?;
        fields.push(Field::natural(ctx, "lambda", "point/lambda", Center::Node, Kind::Vector, nn, &nodes, lam.as_flattened()));
        fields.push(Field::natural(ctx, "alpha_fe", "point/alpha", Center::Node, Kind::Scalar, nn, &nodes, &alpha));
        fields.push(Field::natural(ctx, "blended", "point/blended", Center::Node, Kind::Vector, nn, &nodes, blended.as_flattened()));
    }
    // the geometry and the topology from this rank's own nodes and cells,
    // as the fields (each list freed once sent)
    let topology = {
        let conn: Vec<u32> = cells.iter().flat_map(|&c| mesh.cell(c as usize).iter().copied()).collect();
        Topology::natural(ctx, d, nc, cells, &conn)
    };
    let geometry = {
        let coords: Vec<[f64; 3]> = nodes.iter().map(|&v| *mesh.x(v as usize)).collect();
        Field::natural(ctx, "coordinates", "geometry/coordinates", Center::Node, Kind::Vector, nn, &nodes, coords.as_flattened())
    };
    let grid = Grid { name: "fe", topology, geometry, fields };
    Ok((grid, errors, u_max, vm_max))
}

/// Ω_II's grid, its error sums (α_II-weighted when coupled), max |u_h| and
/// max von Mises of this rank.
fn mf_fields(
    ctx: &Ctx,
    scene: &Scene,
    problem: &Problem,
    mf: &MfDomain,
    parts: &Parts,
    vals: &Values,
    reach: &Reach,
) -> Result<(Grid, Option<ErrorSums>, f64, f64), Error> {
    let d = mf.spec.dim;
    let part = parts.mf.as_ref().expect("MF");
    let (efg, mut ws) = (mf.efg(), Workspace::default());
    let coef = |i: u32| vals.mf(i);
    let glue = problem.glue();
    let alpha_ii = |x: &[f64; 3]| glue.map_or(1.0, |g| g.alpha_ii(x));
    let own: Vec<u32> = part.owned_nodes(ctx.rank).map(|n| part.old_of_new[n]).collect();
    // the MLS at this rank's particles and quadrature points; an error on
    // one rank is agreed before the fields are written (collective)
    let local = (|| -> Result<_, Error> {
        crate::parallel::injected_fault(ctx.rank, "post")?;
        let (mut u, mut stress, mut vm) = (Vec::with_capacity(own.len()), Vec::new(), Vec::new());
        for &i in &own {
            let x = mf.cloud.x(i);
            let (ui, g) = efg.evaluate(x, coef, &mut ws)?;
            let s = mf.materials.at(x, d).stress_with_temperature(&g, d, crate::thermal::dt(scene.thermal.as_ref(), x));
            u.push(ui);
            stress.push([s[0][0], s[0][1], s[0][2], s[1][1], s[1][2], s[2][2]]);
            vm.push(fe::von_mises(&s));
        }
        let errors = match &scene.exact {
            Some(ex) => {
                let w: Option<&efg::Weight> = if glue.is_some() { Some(&alpha_ii) } else { None };
                Some(efg::error_sums(&efg, reach.error_cells.iter().copied(), ex, coef, w, &mut ws)?)
            }
            None => None,
        };
        Ok((u, stress, vm, errors))
    })();
    let (u, stress, vm, errors) = ctx.agree(local)?;
    let u_max = u.iter().flat_map(|u| u[..d].iter()).fold(0.0f64, |a, b| a.max(b.abs()));
    let vm_max = vm.iter().copied().fold(0.0, f64::max);
    let n = mf.cloud.len();
    let rank = vec![ctx.rank as f64; own.len()];
    let mut fields =
        vec![Field::natural(ctx, "displacement", "particles/displacement", Center::Node, Kind::Vector, n, &own, u.as_flattened())];
    match problem {
        Problem::Coupled(c) => {
            // α_II and the blended field at the particles (u_I by the FE cell of Ξ holding them)
            let mesh = &c.fe.mesh;
            let mut alpha = Vec::with_capacity(own.len());
            let mut blended = Vec::with_capacity(own.len());
            for (&(a2, at), uii) in reach.in_band.iter().zip(&u) {
                let ui = match at {
                    Some((cell, bw)) => {
                        let uc = vals.cell(mesh, cell as usize);
                        std::array::from_fn(|q| (0..=d).map(|k| bw[k] * uc[k][q]).sum())
                    }
                    None => *uii,
                };
                alpha.push(a2);
                blended.push(std::array::from_fn::<f64, 3, _>(|k| (1.0 - a2) * ui[k] + a2 * uii[k]));
            }
            fields.push(Field::natural_i32(ctx, "particle_rank", "particles/rank", Center::Node, n, &own, &rank));
            fields.push(Field::natural(ctx, "alpha_mf", "particles/alpha", Center::Node, Kind::Scalar, n, &own, &alpha));
            fields.push(Field::natural(ctx, "blended", "particles/blended", Center::Node, Kind::Vector, n, &own, blended.as_flattened()));
        }
        _ => {
            fields.push(Field::natural(ctx, "stress", "particles/stress", Center::Node, Kind::Tensor6, n, &own, stress.as_flattened()));
            fields.push(Field::natural(ctx, "von_mises", "particles/von_mises", Center::Node, Kind::Scalar, n, &own, &vm));
            fields.push(Field::natural_i32(ctx, "particle_rank", "particles/rank", Center::Node, n, &own, &rank));
        }
    }
    let geometry = {
        let coords: Vec<[f64; 3]> = own.iter().map(|&i| *mf.cloud.x(i)).collect();
        Field::natural(ctx, "coordinates", "particles/coordinates", Center::Node, Kind::Vector, n, &own, coords.as_flattened())
    };
    let grid = Grid { name: "particles", topology: Topology::Points(n), geometry, fields };
    Ok((grid, errors, u_max, vm_max))
}

/// max |π g − g| at the multiplier nodes for g = 1 and g = x_k: the L²
/// projection of the MLS interpolant of each (collective). Each rank holds
/// the complete rows of R and M of its own multipliers. With M diagonal
/// (W: the dual multipliers, the interpolation) each rank applies W⁻¹ to
/// its own rows; otherwise R g is summed over the ranks, M's rows sent to
/// rank 0, which applies M⁻¹ (Ξ whole on one rank, for this check alone),
/// and π g is summed back. Each rank measures it at its own multipliers.
fn pi_reproduction(ctx: &Ctx, c: &crate::problem::Coupled, parts: &Parts, sys: &System) -> Result<f64, Error> {
    let g = sys.glue.as_ref().expect("coupled");
    let (mesh, ov, cloud) = (&c.fe.mesh, &c.glue.ov, &c.mf.cloud);
    let fe_part = parts.fe.as_ref().expect("FE");
    let gf = |field: usize, x: &[f64; 3]| if field == 0 { 1.0 } else { x[field - 1] };
    let own = |s: u32| fe_part.node_part[s as usize] as usize == ctx.rank;
    // R g for every g, one after the other, in one sum over the ranks
    let mut mine = Vec::with_capacity((mesh.dim + 1) * ov.nodes.len());
    for field in 0..=mesh.dim {
        mine.extend(ov.nodes.iter().zip(&g.r_xi.rows).map(|(&s, row)| {
            if own(s) {
                row.iter().map(|&(a, v)| v * gf(field, cloud.x(a))).sum()
            } else {
                0.0
            }
        }));
    }
    let n = ov.nodes.len().max(1);
    let pu = if c.glue.transfer.m_diagonal() {
        // W⁻¹ on this rank's own rows (the others' are left at 0)
        let own_rows = ov.nodes.iter().zip(&g.m_xi.rows).cycle();
        mine.iter().zip(own_rows).map(|(v, (&s, w))| if own(s) { v / w[0].1 } else { 0.0 }).collect::<Vec<f64>>()
    } else {
        let ru = ctx.sum_vec(&mine);
        // M's own rows to rank 0, as (row, column, value), to be factored
        // once for the d + 1 projections
        let mut to = vec![Vec::new(); ctx.size];
        for (k, row) in g.m_xi.rows.iter().enumerate().filter(|&(k, _)| own(ov.nodes[k])) {
            to[0].extend(row.iter().flat_map(|&(p, v)| [k as f64, p as f64, v]));
        }
        let from = ctx.exchange(&to);
        let solved = if ctx.rank == 0 {
            let mut m = crate::sparse::Rows::new(ov.nodes.len());
            from.chunks_exact(3).for_each(|e| m.push(e[0] as usize, e[1] as usize, e[2]));
            let llt = m.cholesky().ok_or(coupling::CouplingError::MassNotSpd { nodes: ov.nodes.len() });
            llt.map(|llt| ru.chunks(n).flat_map(|b| llt.solve(b.to_vec())).collect::<Vec<f64>>())
        } else {
            Ok(vec![0.0; ru.len()])
        };
        ctx.sum_vec(&ctx.agree(solved.map_err(Error::from))?)
    };
    let mut err = 0.0f64;
    for (field, pu) in pu.chunks(n).enumerate() {
        let at_own = ov.nodes.iter().zip(pu).filter(|&(&s, _)| own(s));
        err = at_own.map(|(&s, v)| (v - gf(field, mesh.x(s as usize))).abs()).fold(err, f64::max);
    }
    Ok(ctx.max(err))
}

/// The displacement at the scene's probe points, on every rank
/// (collective): each by the rank [`probes_at`] gives it, by MLS inside the
/// meshfree region, else by the FE cell holding the point; NaN outside
/// both. An error on one rank is agreed before the values are summed.
fn probes(ctx: &Ctx, scene: &Scene, problem: &Problem, vals: &Values, reach: &Reach) -> Result<Vec<Probe>, Error> {
    if scene.probes.is_empty() {
        return Ok(Vec::new());
    }
    // per probe u and 1 where this rank evaluated it, 0 elsewhere
    let local = (|| -> Result<Vec<f64>, Error> {
        let mut mine = vec![0.0; 4 * scene.probes.len()];
        let mut ws = Workspace::default();
        for (k, at) in &reach.probes {
            let p = &scene.probes[*k];
            let u: [f64; 3] = match (at, problem.mf(), problem.fe()) {
                (ProbeAt::Mls, Some(m), _) => m.efg().evaluate(p, |i| vals.mf(i), &mut ws)?.0,
                (ProbeAt::Cell((c, bw)), _, Some(f)) => {
                    let uc = vals.cell(&f.mesh, *c as usize);
                    std::array::from_fn(|q| (0..=f.mesh.dim).map(|a| bw[a] * uc[a][q]).sum())
                }
                _ => unreachable!("a probe is evaluated where its domain is"),
            };
            mine[4 * k..4 * k + 4].copy_from_slice(&[u[0], u[1], u[2], 1.0]);
        }
        Ok(mine)
    })();
    let all = ctx.sum_vec(&ctx.agree(local)?);
    Ok(scene
        .probes
        .iter()
        .zip(all.chunks_exact(4))
        .map(|(p, v)| Probe { point: *p, displacement: if v[3] == 0.0 { [f64::NAN; 3] } else { [v[0], v[1], v[2]] } })
        .collect())
}
