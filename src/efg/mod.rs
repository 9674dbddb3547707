//! Element-free Galerkin elasticity on the particle cloud (Ω_II).
//!
//! K_II and f_II are integrated on a background grid of cells with tensor
//! Gauss–Legendre rules (`meshfree.gauss` points per direction). With MLS
//! shape functions φ_I (no Kronecker-delta property), Dirichlet conditions are
//! imposed weakly by Nitsche's method, with M the diagonal mask of the held
//! components and β = α (λ + 2μ) / h (α = `meshfree.nitsche`, h the cell size):
//!
//!   a(u,v) += ∫_Γ_D −v·M σ(u)n − u·M σ(v)n + β u·M v,
//!   f(v)   += ∫_Γ_D −g·M σ(v)n + β g·M v  (− c ΔT v·M n with thermal strain),
//!
//! which is consistent (an exact solution satisfies it), so the patch test
//! holds up to the quadrature error. Tractions, body forces, thermal strain
//! (f(v) += ∫ c ΔT div v) and springs on a face (a(u,v) += ∫ k_i u_i v_i) as
//! for FE; each point takes the material of the zone it lies in.
//!
//! Owner computes: a rank integrates every quadrature point that sees one of
//! its particles, and keeps only its particles' rows, so nothing crosses
//! ranks. The pattern (particle pairs sharing a quadrature point) is computed
//! in a first pass, the values in a second.
use crate::crack::Cracks;
use crate::exact::Exact;
use crate::fe::quadrature::gauss_legendre;
use crate::layout::Layout;
use crate::material::Material;
use crate::mls::{Mls, MlsError, Neighbour, Shape};
use crate::particles::Cloud;
use crate::partition::Partition;
use crate::scene::Data;
use crate::sparse::{BlockPattern, LocalCsr};

/// The background integration grid over the meshfree region: one grid per
/// box of the region (a region placed around cracks far apart has several,
/// [`crate::scene::Patch`]), its cells numbered patch after patch.
#[derive(Clone, Debug)]
pub struct Background {
    pub dim: usize,
    grids: Vec<Grid>,
    /// The first cell of each grid, and the total at the end.
    first: Vec<usize>,
    gp: Vec<f64>,
    gw: Vec<f64>,
}

/// One box's grid; `faces[f]`: whether its face f takes the conditions of
/// the region's face f (every face of a lone box; of a patch, the faces on
/// the body's boundary).
#[derive(Clone, Debug)]
struct Grid {
    min: [f64; 3],
    max: [f64; 3],
    n: [usize; 3],
    faces: [bool; 6],
}

/// One box of a [`Background`]: min, max, the cells per direction, and
/// which of its faces take the region's conditions.
pub type GridBox<'a> = ([f64; 3], [f64; 3], &'a [usize], [bool; 6]);

/// The boundary names of the meshfree box, as for box meshes.
pub const FACES: [&str; 6] = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"];

impl Background {
    /// The grid of one box `min..max` with `cells` cells per direction.
    pub fn new(dim: usize, min: [f64; 3], max: [f64; 3], cells: &[usize], gauss: usize) -> Background {
        Background::patches(dim, &[(min, max, cells, [true; 6])], gauss)
    }
    /// The grids of several boxes, in order.
    pub fn patches(dim: usize, boxes: &[GridBox], gauss: usize) -> Background {
        let (gp, gw) = gauss_legendre(gauss);
        let mut first = vec![0];
        let grids: Vec<Grid> = boxes
            .iter()
            .map(|&(min, max, cells, faces)| {
                let mut n = [1; 3];
                n[..dim].copy_from_slice(&cells[..dim]);
                first.push(first.last().copied().unwrap_or(0) + n[0] * n[1] * n[2]);
                Grid { min, max, n, faces }
            })
            .collect();
        Background { dim, grids, first, gp, gw }
    }
    pub fn n_cells(&self) -> usize {
        *self.first.last().expect("one grid at least")
    }
    /// The grid of cell c and c's index in it.
    fn grid(&self, c: usize) -> (&Grid, usize) {
        let g = self.first.partition_point(|&f| f <= c) - 1;
        (&self.grids[g], c - self.first[g])
    }
    /// The center of cell c and the radius of the ball through its corners.
    pub fn cell_ball(&self, c: usize) -> ([f64; 3], f64) {
        let (g, c) = self.grid(c);
        let ijk = g.ijk(c);
        let mut center = [0.0; 3];
        let mut r2 = 0.0;
        for k in 0..self.dim {
            center[k] = g.min[k] + (ijk[k] as f64 + 0.5) * g.h(k);
            r2 += 0.25 * g.h(k) * g.h(k);
        }
        (center, r2.sqrt())
    }
    /// The smallest cell size of the grid that holds cell c (Nitsche's h).
    pub fn h_min(&self, c: usize) -> f64 {
        let (g, _) = self.grid(c);
        (0..self.dim).map(|k| g.h(k)).fold(f64::INFINITY, f64::min)
    }
    /// Marks the cells that meet the box lo..hi.
    pub fn mark_box(&self, lo: [f64; 3], hi: [f64; 3], mark: &mut [bool]) {
        for (g, &first) in self.grids.iter().zip(&self.first) {
            if (0..self.dim).any(|k| hi[k] < g.min[k] || lo[k] > g.max[k]) {
                continue;
            }
            let mut r = [(0usize, 0usize); 3];
            for k in 0..self.dim {
                let h = g.h(k);
                let a = ((lo[k] - g.min[k]) / h).floor().max(0.0) as usize;
                let b = (((hi[k] - g.min[k]) / h).floor() as isize).clamp(0, g.n[k] as isize - 1) as usize;
                r[k] = (a.min(g.n[k] - 1), b);
            }
            for k in r[2].0..=r[2].1 {
                for j in r[1].0..=r[1].1 {
                    for i in r[0].0..=r[0].1 {
                        mark[first + g.index([i, j, k])] = true;
                    }
                }
            }
        }
    }
    /// Gauss points of cell c (position, weight).
    pub fn volume_points(&self, c: usize, out: &mut Vec<([f64; 3], f64)>) {
        out.clear();
        let (grid, c) = self.grid(c);
        let ijk = grid.ijk(c);
        let g = self.gp.len();
        let nz = if self.dim == 3 { g } else { 1 };
        for q in 0..nz {
            for b in 0..g {
                for a in 0..g {
                    let idx = [a, b, q];
                    let mut x = [0.0; 3];
                    let mut w = 1.0;
                    for k in 0..self.dim {
                        let h = grid.h(k);
                        x[k] = grid.min[k] + h * (ijk[k] as f64 + self.gp[idx[k]]);
                        w *= h * self.gw[idx[k]];
                    }
                    out.push((x, w));
                }
            }
        }
    }
    /// Gauss points on face `f` (0..2d, as `FACES`) of cell c, if c lies on
    /// it and the face of its grid takes the region's conditions.
    pub fn face_points(&self, c: usize, f: usize, out: &mut Vec<([f64; 3], f64)>) -> bool {
        out.clear();
        let (grid, c) = self.grid(c);
        let ijk = grid.ijk(c);
        let axis = f / 2;
        let on = if f.is_multiple_of(2) { ijk[axis] == 0 } else { ijk[axis] == grid.n[axis] - 1 };
        if !on || !grid.faces[f] {
            return false;
        }
        let others: Vec<usize> = (0..self.dim).filter(|&k| k != axis).collect();
        let g = self.gp.len();
        let count = g.pow(others.len() as u32);
        for t in 0..count {
            let mut x = [0.0; 3];
            x[axis] = if f.is_multiple_of(2) { grid.min[axis] } else { grid.max[axis] };
            let mut w = 1.0;
            let mut rem = t;
            for &k in &others {
                let a = rem % g;
                rem /= g;
                let h = grid.h(k);
                x[k] = grid.min[k] + h * (ijk[k] as f64 + self.gp[a]);
                w *= h * self.gw[a];
            }
            out.push((x, w));
        }
        true
    }
}

impl Grid {
    fn h(&self, k: usize) -> f64 {
        (self.max[k] - self.min[k]) / self.n[k] as f64
    }
    fn ijk(&self, c: usize) -> [usize; 3] {
        [c % self.n[0], (c / self.n[0]) % self.n[1], c / (self.n[0] * self.n[1])]
    }
    fn index(&self, i: [usize; 3]) -> usize {
        i[0] + self.n[0] * (i[1] + self.n[1] * i[2])
    }
}

/// What a quadrature point integrates.
#[derive(Clone, Copy, Debug)]
enum Kind {
    Volume,
    /// Nitsche on face f, condition k of the scene.
    Dirichlet {
        f: usize,
        k: usize,
    },
    /// Traction on face f, condition k of the scene.
    Neumann {
        f: usize,
        k: usize,
    },
    /// Springs on face f, entry k of `Bc::springs`.
    Spring {
        k: usize,
    },
}

#[derive(Clone, Copy, Debug)]
struct Qp {
    x: [f64; 3],
    w: f64,
    kind: Kind,
    /// The background cell the point belongs to.
    cell: u32,
}

/// A meshfree discretisation: MLS on a cloud, cracks, background grid.
pub struct Efg<'a> {
    pub mls: Mls,
    pub cloud: &'a Cloud,
    pub cracks: &'a Cracks,
    pub bg: &'a Background,
}

pub use crate::fe::Weight;

/// Boundary data of a meshfree scene, by face.
pub struct Bc<'a> {
    pub dirichlet: Vec<(usize, Vec<usize>, &'a Data)>,
    pub neumann: Vec<(usize, &'a Data)>,
    /// Faces on springs: (face, stiffness per unit area per component).
    pub springs: Vec<(usize, [f64; 3])>,
    pub body_force: Option<&'a Data>,
    pub thermal: Option<&'a crate::thermal::Thermal>,
    pub exact: Option<&'a Exact>,
    /// The default material (the exact solution's) and the zones.
    pub material: &'a Material,
    pub materials: &'a crate::material::Materials,
    pub nitsche: f64,
    /// Energy weight α_II(x) of all terms (coupled scenes); 1 if None.
    pub alpha: Option<&'a Weight<'a>>,
}

impl<'a> Bc<'a> {
    /// No boundary data, no load: the stiffness alone (benchmarks, tests).
    pub fn unloaded(material: &'a Material, materials: &'a crate::material::Materials, nitsche: f64) -> Bc<'a> {
        Bc {
            dirichlet: Vec::new(),
            neumann: Vec::new(),
            springs: Vec::new(),
            body_force: None,
            thermal: None,
            exact: None,
            material,
            materials,
            nitsche,
            alpha: None,
        }
    }
}

impl Efg<'_> {
    /// The particles that see x (k-d tree, then the cracks), with distances.
    pub fn neighbours(&self, x: &[f64; 3], ids: &mut Vec<u32>, out: &mut Vec<Neighbour>) {
        self.cloud.near(x, ids);
        out.clear();
        for &i in ids.iter() {
            self.seen_from(x, i, out);
        }
    }

    /// [`Efg::neighbours`] of x among `candidates`, a superset of the
    /// particles whose support holds x (those within a cell's ball + ρ_max,
    /// searched once for all the cell's points): the same neighbours.
    pub fn neighbours_among(&self, x: &[f64; 3], candidates: &[u32], out: &mut Vec<Neighbour>) {
        out.clear();
        for &i in candidates {
            if self.reaches(x, i) {
                self.seen_from(x, i, out);
            }
        }
    }

    /// Whether particle i's support holds x (a crack may still hide it).
    #[inline]
    fn reaches(&self, x: &[f64; 3], i: u32) -> bool {
        let (xi, rho) = (self.cloud.x(i), self.cloud.rho(i));
        (0..3).map(|k| (x[k] - xi[k]) * (x[k] - xi[k])).sum::<f64>() < rho * rho
    }

    /// How many of `candidates` hold x in their supports: at least the
    /// neighbours [`Efg::neighbours_among`] finds (a crack may hide some).
    fn within_reach(&self, x: &[f64; 3], candidates: &[u32]) -> usize {
        candidates.iter().filter(|&&i| self.reaches(x, i)).count()
    }

    /// Particle i as seen from x (its support holds x): pushed when the
    /// cracks let it see x within its support.
    #[inline]
    fn seen_from(&self, x: &[f64; 3], i: u32, out: &mut Vec<Neighbour>) {
        let xi = *self.cloud.x(i);
        let rho = self.cloud.rho(i);
        let seen = if self.cracks.is_empty() { Some(crate::mls::euclidean(x, &xi)) } else { self.cracks.distance(x, &xi) };
        if let Some((dist, grad_dist)) = seen {
            if dist < rho {
                out.push(Neighbour { index: i, pos: xi, rho, dist, grad_dist });
            }
        }
    }

    /// The nonzero shape functions at x as (particle, φ), the neighbours
    /// searched among `candidates` ([`Efg::neighbours_among`]) and φ alone
    /// computed ([`Mls::values`]).
    pub fn shape_values_among(
        &self,
        x: &[f64; 3],
        candidates: &[u32],
        ws: &mut Workspace,
        out: &mut Vec<(u32, f64)>,
    ) -> Result<(), MlsError> {
        self.neighbours_among(x, candidates, &mut ws.nbrs);
        self.mls.values(x, &ws.nbrs, &mut ws.shape)?;
        out.clear();
        out.extend(ws.nbrs.iter().zip(&ws.shape.phi).map(|(n, &p)| (n.index, p)));
        Ok(())
    }

    /// The nonzero shape functions at x as (particle, φ).
    pub fn shape_values(&self, x: &[f64; 3], ws: &mut Workspace, out: &mut Vec<(u32, f64)>) -> Result<(), MlsError> {
        self.neighbours(x, &mut ws.ids, &mut ws.nbrs);
        self.mls.shape(x, &ws.nbrs, &mut ws.shape)?;
        out.clear();
        out.extend(ws.nbrs.iter().zip(&ws.shape.phi).map(|(n, &p)| (n.index, p)));
        Ok(())
    }

    /// The nonzero shape functions at x with their gradients.
    pub fn shape_gradients(&self, x: &[f64; 3], ws: &mut Workspace, out: &mut Vec<(u32, f64, [f64; 3])>) -> Result<(), MlsError> {
        self.neighbours(x, &mut ws.ids, &mut ws.nbrs);
        self.mls.shape(x, &ws.nbrs, &mut ws.shape)?;
        out.clear();
        out.extend(ws.nbrs.iter().enumerate().map(|(n, nb)| (nb.index, ws.shape.phi[n], ws.shape.dphi[n])));
        Ok(())
    }

    /// u_h(x) and ∇u_h(x) from particle coefficients `u(i)`.
    pub fn evaluate(&self, x: &[f64; 3], u: impl Fn(u32) -> [f64; 3], ws: &mut Workspace) -> Result<([f64; 3], [[f64; 3]; 3]), MlsError> {
        self.neighbours(x, &mut ws.ids, &mut ws.nbrs);
        self.sum_at(x, u, ws)
    }

    /// [`Efg::evaluate`] with the neighbours searched among `candidates`
    /// ([`Efg::neighbours_among`]): the same value.
    pub fn evaluate_among(
        &self,
        x: &[f64; 3],
        candidates: &[u32],
        u: impl Fn(u32) -> [f64; 3],
        ws: &mut Workspace,
    ) -> Result<([f64; 3], [[f64; 3]; 3]), MlsError> {
        self.neighbours_among(x, candidates, &mut ws.nbrs);
        self.sum_at(x, u, ws)
    }

    /// u_h(x) and ∇u_h(x) over the neighbours in `ws`.
    fn sum_at(&self, x: &[f64; 3], u: impl Fn(u32) -> [f64; 3], ws: &mut Workspace) -> Result<([f64; 3], [[f64; 3]; 3]), MlsError> {
        self.mls.shape(x, &ws.nbrs, &mut ws.shape)?;
        let d = self.mls.dim;
        let mut val = [0.0; 3];
        let mut grad = [[0.0; 3]; 3];
        for (n, nb) in ws.nbrs.iter().enumerate() {
            let ui = u(nb.index);
            for i in 0..d {
                val[i] += ws.shape.phi[n] * ui[i];
                for j in 0..d {
                    grad[i][j] += ws.shape.dphi[n][j] * ui[i];
                }
            }
        }
        Ok((val, grad))
    }
}

/// ‖u − u_h‖², |u − u_h|²_H1 (and the exact solution's) over the Gauss points
/// of the background cells `cells`, optionally weighted by α(x).
pub fn error_sums(
    efg: &Efg,
    cells: impl Iterator<Item = usize>,
    exact: &Exact,
    coef: impl Fn(u32) -> [f64; 3] + Copy,
    weight: Option<&Weight>,
    ws: &mut Workspace,
) -> Result<crate::fe::post::ErrorSums, MlsError> {
    let d = efg.mls.dim;
    let mut e = crate::fe::post::ErrorSums::default();
    let (mut pts, mut candidates) = (Vec::new(), Vec::new());
    for c in cells {
        efg.bg.volume_points(c, &mut pts);
        // one search per cell for the particles whose support may meet it
        let mut searched = false;
        for &(p, w0) in &pts {
            let w = weight.map_or(w0, |a| w0 * a(&p));
            if w == 0.0 {
                // outside Ξ and the core (a box that cuts FE cells): no MLS there
                continue;
            }
            if !searched {
                let (center, radius) = efg.bg.cell_ball(c);
                efg.cloud.reaching(&center, radius, &mut candidates);
                searched = true;
            }
            let (uh, gh) = efg.evaluate_among(&p, &candidates, coef, ws)?;
            let (ue, ge) = exact.value_and_gradient(&p, d);
            for i in 0..d {
                e.l2 += w * (ue[i] - uh[i]).powi(2);
                e.exact_l2 += w * ue[i].powi(2);
                for j in 0..d {
                    e.h1 += w * (ge[i][j] - gh[i][j]).powi(2);
                    e.exact_h1 += w * ge[i][j].powi(2);
                }
            }
        }
    }
    Ok(e)
}

/// Reused buffers for neighbour search and shape functions.
#[derive(Default)]
pub struct Workspace {
    ids: Vec<u32>,
    nbrs: Vec<Neighbour>,
    shape: Shape,
}

/// This rank's rows of K_II and f_II, and what it cost.
pub struct MfLocal {
    pub k: LocalCsr,
    pub f: Vec<f64>,
    pub quadrature_points: usize,
    pub pattern_nnz: usize,
    /// Seconds spent in: neighbour search and pattern, shape functions (both
    /// pass 1), and adding the values into the rows (pass 2).
    pub seconds: [f64; 3],
    /// Values added into the rows (Σ over points of owned × all neighbours × d²).
    pub values_added: u64,
}

fn outward(f: usize) -> [f64; 3] {
    let mut n = [0.0; 3];
    n[f / 2] = if f.is_multiple_of(2) { -1.0 } else { 1.0 };
    n
}

/// The quadrature points of the background cells that see one of this
/// rank's particles: volume points, and face points of the held faces
/// (Nitsche) and of the loaded faces (tractions).
fn quadrature_points(efg: &Efg, bc: &Bc, part: &Partition, layout: &Layout) -> Vec<Qp> {
    let bg = efg.bg;
    let mark = cells_seeing(efg, part, layout.nodes.clone());
    let mut qps: Vec<Qp> = Vec::new();
    let mut buf = Vec::new();
    for c in (0..bg.n_cells()).filter(|&c| mark[c]) {
        bg.volume_points(c, &mut buf);
        qps.extend(buf.iter().map(|&(x, w)| Qp { x, w, kind: Kind::Volume, cell: c as u32 }));
        for (k, (f, _, _)) in bc.dirichlet.iter().enumerate() {
            if bg.face_points(c, *f, &mut buf) {
                qps.extend(buf.iter().map(|&(x, w)| Qp { x, w, kind: Kind::Dirichlet { f: *f, k }, cell: c as u32 }));
            }
        }
        for (k, (f, _)) in bc.neumann.iter().enumerate() {
            if bg.face_points(c, *f, &mut buf) {
                qps.extend(buf.iter().map(|&(x, w)| Qp { x, w, kind: Kind::Neumann { f: *f, k }, cell: c as u32 }));
            }
        }
        for (k, (f, _)) in bc.springs.iter().enumerate() {
            if bg.face_points(c, *f, &mut buf) {
                qps.extend(buf.iter().map(|&(x, w)| Qp { x, w, kind: Kind::Spring { k }, cell: c as u32 }));
            }
        }
    }
    // α_II weights the whole energy, volume and boundary terms alike; a
    // point where it vanishes (outside Ξ and the core: a box that cuts FE
    // cells) adds nothing, and its MLS is not evaluated
    if let Some(alpha) = bc.alpha {
        qps.retain_mut(|q| {
            q.w *= alpha(&q.x);
            q.w != 0.0
        });
    }
    qps.shrink_to_fit();
    qps
}

/// The background cells that meet the support box of one of the particles
/// `nodes` (partition numbering), marked: where their rows' points lie.
fn cells_seeing(efg: &Efg, part: &Partition, nodes: std::ops::Range<usize>) -> Vec<bool> {
    let (bg, cloud) = (efg.bg, efg.cloud);
    let mut mark = vec![false; bg.n_cells()];
    for new in nodes {
        let i = part.old_of_new[new];
        let (x, r) = (*cloud.x(i), cloud.rho(i));
        bg.mark_box([x[0] - r, x[1] - r, x[2] - r], [x[0] + r, x[1] + r, x[2] + r], &mut mark);
    }
    mark
}

/// Marks in `keep` (natural ids) the particles that [`assemble`] reads on
/// `rank`: those that may reach the background cells its particles see.
pub fn reads(efg: &Efg, part: &Partition, rank: usize, keep: &mut [bool]) {
    let mut candidates = Vec::new();
    let mark = cells_seeing(efg, part, part.owned_nodes(rank));
    for c in (0..efg.bg.n_cells()).filter(|&c| mark[c]) {
        let (center, radius) = efg.bg.cell_ball(c);
        efg.cloud.reaching(&center, radius, &mut candidates);
        candidates.iter().for_each(|&i| keep[i as usize] = true);
    }
}

/// Pass 1: every point's neighbours with their shape functions and
/// gradients (`lists[lptr[q]..lptr[q+1]]`, and `phi`, `dphi` alike), and
/// for each owned particle the points that see it, as (point, position in
/// the point's list), in point order.
struct Points {
    lists: Vec<u32>,
    lptr: Vec<usize>,
    phi: Vec<f64>,
    dphi: Vec<[f64; 3]>,
    seen: Vec<Vec<(u32, u32)>>,
    /// Seconds in the shape functions (the rest of pass 1 is search).
    shape_seconds: f64,
}

fn points(efg: &Efg, part: &Partition, layout: &Layout, qps: &[Qp]) -> Result<Points, MlsError> {
    let mut ws = Workspace::default();
    let mut p = Points {
        lists: Vec::new(),
        lptr: vec![0],
        phi: Vec::new(),
        dphi: Vec::new(),
        seen: vec![Vec::new(); layout.nodes.len()],
        shape_seconds: 0.0,
    };
    // the points come cell by cell: one search per cell for the particles
    // whose support may meet it
    let (mut cell, mut candidates) = (u32::MAX, Vec::new());
    // the lists' length, reserved once: grown by doubling, their capacity
    // held up to twice it (2D, 606 k dofs: the peak per rank 613 → 478 MiB)
    let mut bound = 0;
    for q in qps {
        if q.cell != cell {
            cell = q.cell;
            let (center, radius) = efg.bg.cell_ball(cell as usize);
            efg.cloud.reaching(&center, radius, &mut candidates);
        }
        bound += efg.within_reach(&q.x, &candidates);
    }
    p.lists.reserve_exact(bound);
    p.phi.reserve_exact(bound);
    p.dphi.reserve_exact(bound);
    cell = u32::MAX;
    for (qi, q) in qps.iter().enumerate() {
        if q.cell != cell {
            cell = q.cell;
            let (center, radius) = efg.bg.cell_ball(cell as usize);
            efg.cloud.reaching(&center, radius, &mut candidates);
        }
        efg.neighbours_among(&q.x, &candidates, &mut ws.nbrs);
        let ts = std::time::Instant::now();
        efg.mls.shape(&q.x, &ws.nbrs, &mut ws.shape)?;
        p.shape_seconds += ts.elapsed().as_secs_f64();
        for (a, nb) in ws.nbrs.iter().enumerate() {
            let new = part.new_of_old[nb.index as usize] as usize;
            if layout.nodes.contains(&new) {
                p.seen[new - layout.nodes.start].push((qi as u32, a as u32));
            }
        }
        p.lists.extend(ws.nbrs.iter().map(|n| n.index));
        p.lptr.push(p.lists.len());
        p.phi.extend_from_slice(&ws.shape.phi);
        p.dphi.extend_from_slice(&ws.shape.dphi);
    }
    Ok(p)
}

/// The block pattern of the owned rows: row r holds the union of the lists
/// of the points that see its particle (stamped, then sorted).
fn pattern(efg: &Efg, part: &Partition, layout: &Layout, pts: &Points) -> BlockPattern {
    let mut stamp = vec![u32::MAX; efg.cloud.len()];
    let mut ptr = vec![0usize];
    let mut cols: Vec<u32> = Vec::new();
    for (r, seen) in pts.seen.iter().enumerate() {
        let start = cols.len();
        let me = (layout.nodes.start + r) as u32;
        cols.push(me);
        stamp[part.old_of_new[me as usize] as usize] = r as u32;
        for &(qi, _) in seen {
            for &j in &pts.lists[pts.lptr[qi as usize]..pts.lptr[qi as usize + 1]] {
                if stamp[j as usize] != r as u32 {
                    stamp[j as usize] = r as u32;
                    cols.push(part.new_of_old[j as usize]);
                }
            }
        }
        cols[start..].sort_unstable();
        ptr.push(cols.len());
    }
    BlockPattern { ptr, cols }
}

/// Assembles this rank's rows (pure Rust: call through `Ctx::agree`, since a
/// singular moment matrix may show on one rank only).
///
/// Row by row, like K_I: each owned particle's d rows stay in cache while
/// the points that see it add to them, and a neighbour's slot in the row is
/// one lookup (the row's columns stamped first), not a search.
pub fn assemble(efg: &Efg, bc: &Bc, part: &Partition, layout: &Layout) -> Result<MfLocal, MlsError> {
    let d = efg.mls.dim;
    let qps = quadrature_points(efg, bc, part, layout);
    let t1 = std::time::Instant::now();
    let pts = points(efg, part, layout, &qps)?;
    let pattern = pattern(efg, part, layout, &pts);
    let t_pass1 = t1.elapsed().as_secs_f64() - pts.shape_seconds;
    let ta = std::time::Instant::now();
    let mut values_added = 0u64;
    // pass 2: values
    let data: Vec<[f64; 3]> = qps.iter().map(|q| point_data(bc, q, d)).collect();
    // c ΔT at the volume points and on the held faces (thermal strain)
    let thermal: Vec<f64> = match bc.thermal {
        Some(th) => qps
            .iter()
            .map(|q| match q.kind {
                Kind::Volume | Kind::Dirichlet { .. } => bc.materials.at(&q.x, d).thermal_modulus(d) * th.dt(&q.x),
                _ => 0.0,
            })
            .collect(),
        None => Vec::new(),
    };
    // λ, μ and Nitsche's β of each point's material (one lookup per point)
    let elastic: Vec<[f64; 3]> = qps
        .iter()
        .map(|q| {
            let m = bc.materials.at(&q.x, d);
            let (lam, mu) = (m.lambda_eff(), m.mu);
            [lam, mu, bc.nitsche * (lam + 2.0 * mu) / efg.bg.h_min(q.cell as usize)]
        })
        .collect();
    let mut vals = vec![0.0; pattern.nnz(d)];
    let mut f = vec![0.0; layout.local_dofs()];
    let mut slot_of = vec![u32::MAX; efg.cloud.len()];
    let mut slots: Vec<usize> = Vec::new();
    for (r, seen) in pts.seen.iter().enumerate() {
        let (p0, p1) = (pattern.ptr[r], pattern.ptr[r + 1]);
        for (k, &c) in pattern.cols[p0..p1].iter().enumerate() {
            slot_of[part.old_of_new[c as usize] as usize] = k as u32;
        }
        let (row_vals, row_f) = (&mut vals[d * d * p0..d * d * p1], &mut f[r * d..(r + 1) * d]);
        for &(qi, a) in seen {
            let (l0, l1) = (pts.lptr[qi as usize], pts.lptr[qi as usize + 1]);
            let q = &qps[qi as usize];
            slots.clear();
            slots.extend(pts.lists[l0..l1].iter().map(|&j| slot_of[j as usize] as usize));
            values_added += (slots.len() * d * d) as u64;
            let [lam, mu, beta] = elastic[qi as usize];
            let th = thermal.get(qi as usize).copied().unwrap_or(0.0);
            let pt = Point {
                // (α_II is in the weight: quadrature_points)
                w: q.w,
                data: data[qi as usize],
                thermal: th,
                phi: &pts.phi[l0..l1],
                g: &pts.dphi[l0..l1],
                lam,
                mu,
                beta,
            };
            let row = Row { vals: &mut *row_vals, width: (p1 - p0) * d, slots: &slots, f: &mut *row_f };
            add_point(bc, &pt, q.kind, a as usize, d, row);
        }
    }
    Ok(MfLocal {
        pattern_nnz: vals.len(),
        k: pattern.into_csr(d, vals),
        f,
        quadrature_points: qps.len(),
        seconds: [t_pass1, pts.shape_seconds, ta.elapsed().as_secs_f64()],
        values_added,
    })
}

/// A quadrature point's data: weight (α_II included), load data (see
/// [`point_data`]), c ΔT, shape functions and gradients of its neighbours,
/// the material and Nitsche's β.
struct Point<'a> {
    w: f64,
    data: [f64; 3],
    thermal: f64,
    phi: &'a [f64],
    g: &'a [[f64; 3]],
    lam: f64,
    mu: f64,
    beta: f64,
}

/// The row of particle a at one point: its values (d rows of `width`), the
/// slot of each neighbour in it, and its d entries of f.
struct Row<'a> {
    vals: &'a mut [f64],
    width: usize,
    slots: &'a [usize],
    f: &'a mut [f64],
}

/// Adds one point's terms to row a: the volume term and body force, Nitsche's
/// terms on a held face, or a traction.
fn add_point(bc: &Bc, p: &Point, kind: Kind, a: usize, d: usize, row: Row) {
    let (phi, g, w) = (p.phi, p.g, p.w);
    let nn = row.slots.len();
    // traction of φ_J e_j on a face with normal n: t(J,j)_k
    let trac = |jn: usize, j: usize, n: &[f64; 3], k: usize| -> f64 {
        let gn: f64 = (0..d).map(|l| g[jn][l] * n[l]).sum();
        p.lam * g[jn][j] * n[k] + p.mu * (if k == j { gn } else { 0.0 } + n[j] * g[jn][k])
    };
    match kind {
        Kind::Volume => {
            match d {
                2 => add_volume::<2>(row.vals, row.width, row.slots, g, a, w, p.lam, p.mu),
                _ => add_volume::<3>(row.vals, row.width, row.slots, g, a, w, p.lam, p.mu),
            }
            if bc.body_force.is_some() {
                for i in 0..d {
                    row.f[i] += w * phi[a] * p.data[i];
                }
            }
            if p.thermal != 0.0 {
                for i in 0..d {
                    row.f[i] += w * p.thermal * g[a][i];
                }
            }
        }
        Kind::Spring { k } => {
            let ks = bc.springs[k].1;
            for b in 0..nn {
                for i in 0..d {
                    row.vals[i * row.width + row.slots[b] * d + i] += w * ks[i] * phi[a] * phi[b];
                }
            }
        }
        Kind::Dirichlet { f: face, k } => {
            let n = outward(face);
            let comps = &bc.dirichlet[k].1;
            let mask: [f64; 3] = [0, 1, 2].map(|c| if comps.contains(&c) { 1.0 } else { 0.0 });
            for b in 0..nn {
                for i in 0..d {
                    let dst = i * row.width + row.slots[b] * d;
                    for j in 0..d {
                        let mut v = -phi[a] * mask[i] * trac(b, j, &n, i) - phi[b] * mask[j] * trac(a, i, &n, j);
                        if i == j {
                            v += p.beta * phi[a] * phi[b] * mask[i];
                        }
                        row.vals[dst + j] += w * v;
                    }
                }
            }
            // the consistency term takes the whole traction, σ(u)n − c ΔT n
            let gv = p.data;
            for i in 0..d {
                let tg: f64 = (0..d).map(|kk| trac(a, i, &n, kk) * mask[kk] * gv[kk]).sum();
                row.f[i] += w * (-tg + p.beta * phi[a] * mask[i] * gv[i] - p.thermal * phi[a] * mask[i] * n[i]);
            }
        }
        Kind::Neumann { .. } => {
            for i in 0..d {
                row.f[i] += w * phi[a] * p.data[i];
            }
        }
    }
}

/// A point's load data, evaluated once for all the rows it adds to: the
/// body force at a volume point, the held displacement on a held face, the
/// traction on a loaded face.
fn point_data(bc: &Bc, q: &Qp, d: usize) -> [f64; 3] {
    let m = bc.material;
    match q.kind {
        Kind::Volume => bc.body_force.map_or([0.0; 3], |bf| bf.at(bc.exact, &q.x, |e, x| e.body_force(x, d, m))),
        Kind::Dirichlet { k, .. } => bc.dirichlet[k].2.at(bc.exact, &q.x, |e, x| e.displacement(x, d)),
        Kind::Spring { .. } => [0.0; 3],
        Kind::Neumann { f: face, k } => {
            let n = outward(face);
            bc.neumann[k].1.at(bc.exact, &q.x, |e, x| {
                let s = e.stress_with_temperature(x, d, m, bc.thermal);
                [0, 1, 2].map(|i| (0..d).map(|j| s[i][j] * n[j]).sum())
            })
        }
    }
}

/// w K_ab for one point: row particle a against every neighbour b (slot =
/// its position in a's row), by the shared elasticity kernel.
#[inline(always)]
fn add_volume<const D: usize>(row_vals: &mut [f64], width: usize, slots: &[usize], g: &[[f64; 3]], a: usize, w: f64, lam: f64, mu: f64) {
    let mut it = row_vals.chunks_exact_mut(width);
    let mut rows: [&mut [f64]; D] = std::array::from_fn(|_| it.next().expect("d rows"));
    let (wl, wm, ga) = (w * lam, w * mu, &g[a]);
    for (gb, &slot) in g.iter().zip(slots) {
        let mut dst: [&mut [f64]; D] = rows.each_mut().map(|r| &mut r[slot * D..slot * D + D]);
        crate::material::elastic_block::<D>(wl, wm, ga, gb, |i, j, v| dst[i][j] += v);
    }
}

/// The particle graph for METIS: i ~ j when one lies in the other's support;
/// vertex weights = support sizes (the work of a particle's rows).
pub fn particle_graph(cloud: &Cloud) -> (crate::mesh::Csr, Vec<i32>) {
    let n = cloud.len();
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut ids = Vec::new();
    for i in 0..n {
        cloud.near(&cloud.positions()[i], &mut ids);
        for &j in &ids {
            if j as usize != i {
                adj[i].push(j);
                adj[j as usize].push(i as u32);
            }
        }
    }
    let mut ptr = vec![0usize];
    let mut idx = Vec::new();
    let mut w = Vec::with_capacity(n);
    for mut a in adj {
        a.sort_unstable();
        a.dedup();
        w.push(a.len() as i32 + 1);
        idx.extend_from_slice(&a);
        ptr.push(idx.len());
    }
    (crate::mesh::Csr { ptr, idx }, w)
}
