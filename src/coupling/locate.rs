//! Point location in a set of P1 cells: which cell holds x, and x's
//! barycentric coordinates there (to evaluate α_I, u_I at a particle, or a
//! probe).
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::fe;
use crate::mesh::Mesh;

/// A k-d tree of the centers of some cells of a mesh, with each cell's
/// barycentric map and a grid of buckets when the locator answers many
/// queries.
pub struct Locator {
    cells: Vec<u32>,
    tree: ImmutableKdTree<f64, 3>,
    radius: f64,
    /// Per cell, x₀ then the gradients of λ₁..λ_d (λ_a = g_a·(x − x₀)),
    /// NaN for a degenerate cell; empty for [`Locator::for_few_queries`].
    maps: Vec<[f64; 12]>,
    /// The cells whose bounding boxes meet each bucket (None for
    /// [`Locator::for_few_queries`]).
    buckets: Option<Buckets>,
}

/// A bucket's side over that of a cube of one cell's volume. On a box
/// mesh, Kuhn tetrahedra (a sixth of a cube of side h) then meet about 7
/// buckets of side 1.1 h each, and a bucket holds about 56 of them;
/// triangles (half a square) about 3 buckets of 1.4 h, a bucket about 12.
/// Half the side would take 3.2 times the entries (the memory) for 0.4
/// times the cells tried in 3D, 2.0 and 0.5 times in 2D.
const BUCKET_SIDE: f64 = 2.0;

/// The most bucket entries a cell may take on average (Kuhn tetrahedra
/// take about 7), and the most cells a bucket may hold (about 56), for the
/// buckets to be kept ([`Buckets::new`]).
const MAX_ENTRIES: usize = 32;
const MAX_PER_BUCKET: usize = 512;

/// The least barycentric coordinate of x in a bucket's cell above which
/// that cell is the answer: no other cell then holds x, not even by
/// round-off (at a point on a face two cells may both give +1e-16, where
/// the k-d tree's search decides).
const INSIDE: f64 = 1e-9;

/// A uniform grid over the cells' bounding box, a bucket per
/// [`BUCKET_SIDE`]^d cells' volume:
/// bucket b holds the cells (indices into `Locator::cells`)
/// `index[start[b]..start[b + 1]]`, those whose bounding boxes, widened by
/// the reach, meet it.
struct Buckets {
    grid: Grid,
    start: Vec<u32>,
    index: Vec<u32>,
    /// The cells' bounding box widened by [`REACH`] times the widest cell's
    /// extent: no cell holds a point outside it, even to the search's
    /// round-off ([`Locator::find`]).
    reach: ([f64; 3], [f64; 3]),
}

/// The widening of [`Buckets::reach`], over the widest cell's extent. A
/// point whose least barycentric coordinate in a cell is −ε or more lies in
/// the cell's bounding box widened by (d + 1) ε times its extent; the
/// search takes −1e-9, so 4e-9 would do.
const REACH: f64 = 1e-6;

/// The buckets' grid: `n` along each axis from `lo`, `per` a unit length
/// (0 along an axis the cells do not extend along).
struct Grid {
    lo: [f64; 3],
    per: [f64; 3],
    n: [usize; 3],
}

impl Buckets {
    /// The buckets of `cells`, or None where they would not pay: more than
    /// [`MAX_ENTRIES`] entries a cell (cells far from cube-shaped) or more
    /// than [`MAX_PER_BUCKET`] cells in a bucket (cells of very different
    /// sizes); the k-d tree answers then.
    fn new(mesh: &Mesh, cells: &[u32]) -> Option<Buckets> {
        let (d, k) = (mesh.dim, mesh.nodes_per_cell());
        // cell c's bounding box (computed again in each pass, not kept)
        let bounds = |c: u32| -> ([f64; 3], [f64; 3]) {
            let mut x = [[0.0; 3]; 4];
            mesh.cell_coords(c as usize, &mut x);
            let lo = std::array::from_fn(|j| x[..k].iter().map(|p| p[j]).fold(f64::INFINITY, f64::min));
            let hi = std::array::from_fn(|j| x[..k].iter().map(|p| p[j]).fold(f64::NEG_INFINITY, f64::max));
            (lo, hi)
        };
        let (mut lo, mut hi, mut extent) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3], 0.0f64);
        for (l, h) in cells.iter().map(|&c| bounds(c)) {
            (0..3).for_each(|j| (lo[j], hi[j], extent) = (lo[j].min(l[j]), hi[j].max(h[j]), extent.max(h[j] - l[j])));
        }
        // each cell's box widened as the reach, so that a bucket holds every
        // cell the search would take for its points
        let widen = REACH * extent;
        let reach = (lo.map(|t| t - widen), hi.map(|t| t + widen));
        // the axes the cells extend along (not a flat set's normal)
        let widest = (0..d).map(|j| hi[j] - lo[j]).fold(0.0, f64::max);
        let spans: Vec<usize> = (0..d).filter(|&j| hi[j] - lo[j] > 1e-12 * widest).collect();
        if spans.is_empty() {
            return None;
        }
        // a bucket's side: BUCKET_SIDE times the side of a cube holding one
        // cell's share of the box, at most about a bucket per cell
        let volume: f64 = spans.iter().map(|&j| hi[j] - lo[j]).product();
        let mut side = BUCKET_SIDE * (volume / cells.len() as f64).powf(1.0 / spans.len() as f64);
        let along = |side: f64| -> [usize; 3] {
            std::array::from_fn(|j| if spans.contains(&j) { ((hi[j] - lo[j]) / side).ceil().clamp(1.0, 1e6) as usize } else { 1 })
        };
        let mut n = along(side);
        while n.iter().product::<usize>() > cells.len() + 1 {
            side *= 1.25;
            n = along(side);
        }
        let per: [f64; 3] = std::array::from_fn(|j| if spans.contains(&j) { n[j] as f64 / (hi[j] - lo[j]) } else { 0.0 });
        let grid = Grid { lo, per, n };
        let range = |c: u32| -> [(usize, usize); 3] {
            let (l, h) = bounds(c);
            std::array::from_fn(|j| (grid.axis(j, l[j] - widen), grid.axis(j, h[j] + widen)))
        };
        // counts; each bucket's end; the cells filled in backwards, so that
        // each bucket lists its cells in order and `ends` ends as the starts
        let mut ends = vec![0usize; n[0] * n[1] * n[2]];
        for &c in cells {
            grid.each(&range(c), |i| ends[i] += 1);
        }
        if ends.iter().any(|&e| e > MAX_PER_BUCKET) {
            return None;
        }
        for i in 1..ends.len() {
            ends[i] += ends[i - 1];
        }
        let entries = ends.last().copied().unwrap_or(0);
        if entries > MAX_ENTRIES * cells.len() || entries > u32::MAX as usize {
            return None;
        }
        let mut index = vec![0u32; entries];
        for (at, &c) in cells.iter().enumerate().rev() {
            grid.each(&range(c), |i| {
                ends[i] -= 1;
                index[ends[i]] = at as u32;
            });
        }
        let start = ends.into_iter().chain([entries]).map(|e| e as u32).collect();
        Some(Buckets { grid, start, index, reach })
    }

    /// Whether x lies beyond the reach: in none of the cells.
    #[inline]
    fn beyond(&self, x: &[f64; 3]) -> bool {
        (0..3).any(|j| x[j] < self.reach.0[j] || x[j] > self.reach.1[j])
    }

    /// The cells (indices into `Locator::cells`) whose bounding boxes,
    /// widened as the reach, may hold x: none beyond the reach.
    #[inline]
    fn at(&self, x: &[f64; 3]) -> &[u32] {
        let g = &self.grid;
        if self.beyond(x) {
            return &[];
        }
        let b = (g.axis(2, x[2]) * g.n[1] + g.axis(1, x[1])) * g.n[0] + g.axis(0, x[0]);
        &self.index[self.start[b] as usize..self.start[b + 1] as usize]
    }
}

impl Grid {
    /// The bucket along axis j holding coordinate t (clamped to the grid).
    #[inline]
    fn axis(&self, j: usize, t: f64) -> usize {
        (((t - self.lo[j]) * self.per[j]).max(0.0) as usize).min(self.n[j] - 1)
    }

    /// Calls `f` with every bucket of the ranges along the three axes.
    fn each(&self, r: &[(usize, usize); 3], mut f: impl FnMut(usize)) {
        for k in r[2].0..=r[2].1 {
            for j in r[1].0..=r[1].1 {
                for i in r[0].0..=r[0].1 {
                    f((k * self.n[1] + j) * self.n[0] + i);
                }
            }
        }
    }
}

impl Locator {
    /// A locator for many queries (a quadrature point or a particle each):
    /// the cells' barycentric maps (96 bytes a cell) and the buckets (3 to 7
    /// entries of 4 bytes a cell) are made once.
    pub fn new(mesh: &Mesh, cells: Vec<u32>) -> Locator {
        let mut l = Locator::for_few_queries(mesh, cells);
        l.maps = l.cells.iter().map(|&c| barycentric_map(mesh, c)).collect();
        // (a degenerate cell: the k-d tree, which refuses it as before)
        if !l.cells.is_empty() && l.maps.iter().all(|m| !m[0].is_nan()) {
            l.buckets = Buckets::new(mesh, &l.cells);
        }
        l
    }

    /// A locator without the barycentric maps, each computed when a query
    /// meets its cell (a rank's own cells for a few probes).
    pub fn for_few_queries(mesh: &Mesh, cells: Vec<u32>) -> Locator {
        let mut radius: f64 = 0.0;
        let mut x = [[0.0; 3]; 4];
        let cent: Vec<[f64; 3]> = cells
            .iter()
            .map(|&c| {
                let (m, r) = super::cell_ball(mesh, c, &mut x);
                radius = radius.max(r);
                m
            })
            .collect();
        Locator { tree: ImmutableKdTree::new_from_slice(&cent), cells, radius: radius * 1.000001, maps: Vec::new(), buckets: None }
    }

    /// The cell of `mesh` (the one given to [`Locator::new`]) holding x, and
    /// x's barycentric coordinates in it.
    ///
    /// A cell in which x's least barycentric coordinate exceeds `INSIDE`
    /// is the only one that holds x, even by round-off, and the search of
    /// all the cells within reach picks it: so the cells of x's bucket are
    /// tried first (every cell that holds x is in it; most points: it is
    /// the cost of α at every quadrature point of Ω_II). A point outside
    /// the cells' bounding box, widened by `REACH`, is in none of them (the
    /// quadrature points of Ω_I's boundary, for α_I there). Otherwise the
    /// cell whose center is nearest x is tried, then the search (a point on
    /// a face or outside every cell). A non-finite x is in none.
    pub fn find(&self, mesh: &Mesh, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        if self.cells.is_empty() || !x.iter().all(|t| t.is_finite()) {
            return None;
        }
        if let Some(b) = self.buckets.as_ref() {
            // (the FE quadrature points of the boundary, away from the box)
            if b.beyond(x) {
                return None;
            }
            for &i in b.at(x) {
                if let Some((_, l)) = self.barycentric(mesh, i as usize, x).filter(|(worst, _)| *worst > INSIDE) {
                    return Some((self.cells[i as usize], l));
                }
            }
        }
        let first = self.tree.nearest_one::<SquaredEuclidean>(x).item as usize;
        match self.barycentric(mesh, first, x) {
            Some((worst, l)) if worst > 0.0 => return Some((self.cells[first], l)),
            None => return None,
            _ => {}
        }
        self.search(mesh, x)
    }

    /// A cell of `mesh` holding x, and x's barycentric coordinates in it,
    /// for a field continuous across the cells (P1 on a conforming mesh):
    /// at a point on a face, the cell [`Locator::find`] takes or another
    /// that holds x, whose value is the same to round-off. It is the cell
    /// of x's bucket in which x's least barycentric coordinate is largest
    /// (the first in the bucket's order), if that exceeds the search's
    /// −1e-9: the k-d tree is not asked for the points on a face (on Kuhn
    /// triangles, the Gauss points of the squares along the diagonals).
    /// It is `find` where there are no buckets.
    pub fn find_continuous(&self, mesh: &Mesh, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        let Some(b) = self.buckets.as_ref().filter(|_| x.iter().all(|t| t.is_finite())) else {
            return self.find(mesh, x);
        };
        let mut best: Option<(f64, u32, [f64; 4])> = None;
        for &i in b.at(x) {
            if let Some((worst, l)) = self.barycentric(mesh, i as usize, x) {
                if worst > INSIDE {
                    return Some((self.cells[i as usize], l));
                }
                if best.is_none_or(|b| worst > b.0) {
                    best = Some((worst, self.cells[i as usize], l));
                }
            }
        }
        best.filter(|b| b.0 > -1e-9).map(|b| (b.1, b.2))
    }

    /// The cell within reach of x in which x's least barycentric coordinate
    /// is largest, if x is inside it (to round-off); None where a
    /// degenerate cell is within reach.
    fn search(&self, mesh: &Mesh, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        let mut best: Option<(f64, u32, [f64; 4])> = None;
        for nb in self.tree.within_unsorted::<SquaredEuclidean>(x, self.radius * self.radius) {
            let (worst, l) = self.barycentric(mesh, nb.item as usize, x)?;
            if best.is_none_or(|b| worst > b.0) {
                best = Some((worst, self.cells[nb.item as usize], l));
            }
        }
        best.filter(|b| b.0 > -1e-9).map(|b| (b.1, b.2))
    }

    /// x's barycentric coordinates in the i-th cell and the least of them;
    /// None for a degenerate cell.
    #[inline]
    fn barycentric(&self, mesh: &Mesh, i: usize, x: &[f64; 3]) -> Option<(f64, [f64; 4])> {
        let d = mesh.dim;
        let m = self.maps.get(i).copied().unwrap_or_else(|| barycentric_map(mesh, self.cells[i]));
        if m[0].is_nan() {
            return None;
        }
        let mut l = [0.0; 4];
        for a in 1..=d {
            l[a] = (0..d).map(|k| m[3 + 3 * (a - 1) + k] * (x[k] - m[k])).sum();
        }
        l[0] = 1.0 - l[1..=d].iter().sum::<f64>();
        Some((l[..=d].iter().copied().fold(f64::INFINITY, f64::min), l))
    }
}

/// Cell c's barycentric map: x₀ then the gradients of λ₁..λ₃ (λ_a =
/// g_a·(x − x₀)); NaN for a degenerate cell.
fn barycentric_map(mesh: &Mesh, c: u32) -> [f64; 12] {
    let (mut xs, mut g) = ([[0.0; 3]; 4], [[0.0; 3]; 4]);
    mesh.cell_coords(c as usize, &mut xs);
    match fe::p1_gradients(mesh.dim, &xs, &mut g) {
        Some(_) => std::array::from_fn(|i| if i < 3 { xs[0][i] } else { g[1 + (i - 3) / 3][(i - 3) % 3] }),
        None => [f64::NAN; 12],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box mesh of `cells` over the unit square or cube with its interior
    /// nodes moved by up to 15 % of a cell (deterministic), so that points
    /// on the faces round differently in the cells that share them.
    fn moved(cells: &[usize]) -> Mesh {
        let d = cells.len();
        let m = crate::mesh::box_mesh([0.0; 3], std::array::from_fn(|j| if j < d { 1.0 } else { 0.0 }), cells);
        let mut seed = 7u64;
        let mut rand = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let coords = m
            .coords()
            .iter()
            .map(|x| {
                let inner = (0..d).all(|j| x[j] > 1e-12 && x[j] < 1.0 - 1e-12);
                std::array::from_fn(|j| if j < d && inner { x[j] + 0.3 * rand() / cells[j] as f64 } else { x[j] })
            })
            .collect();
        let flat = (0..m.n_cells()).flat_map(|c| m.cell(c).to_vec()).collect();
        Mesh::new(d, coords, flat)
    }

    // Every cell that holds a point (to round-off) is in the point's bucket,
    // and the buckets give the k-d tree's answer: at random points, at the
    // nodes, the edges' midpoints and the faces' centroids (where two cells
    // may both round inside), and outside; on moved meshes in 2D and 3D.
    #[test]
    fn the_buckets_hold_every_cell_that_holds_a_point_and_find_the_searchs_cell() {
        for cells in [vec![12usize, 7], vec![5, 4, 6]] {
            let m = moved(&cells);
            let d = m.dim;
            let all: Vec<u32> = (0..m.n_cells() as u32).collect();
            let (fast, slow) = (Locator::new(&m, all.clone()), Locator::for_few_queries(&m, all.clone()));
            let b = fast.buckets.as_ref().expect("buckets on a box mesh");
            let mut points: Vec<[f64; 3]> = (0..2000)
                .map(|i| std::array::from_fn(|j| if j < d { ((i * 7919 + j * 104729) % 1201) as f64 / 1000.0 - 0.1 } else { 0.0 }))
                .collect();
            points.extend(m.coords().iter().copied());
            // the nodes moved by round-off and more, along each axis: about
            // the cells' bounding box, just inside, on and outside REACH
            for x in m.coords() {
                for t in [1e-11, 1e-9, 1e-7, 1e-6, 1e-5] {
                    for j in 0..d {
                        for s in [-t, t] {
                            let mut y = *x;
                            y[j] += s;
                            points.push(y);
                        }
                    }
                }
            }
            let beyond = points.iter().filter(|x| b.beyond(x)).count();
            assert!(beyond > 0, "{d}D: points beyond the reach are tried");
            for c in 0..m.n_cells() {
                let cell = m.cell(c);
                let x = |a: u32| *m.x(a as usize);
                for (i, &a) in cell.iter().enumerate() {
                    for &p in &cell[i + 1..] {
                        points.push(std::array::from_fn(|k| 0.5 * (x(a)[k] + x(p)[k])));
                    }
                    // the centroid of the face opposite a
                    let face: Vec<u32> = cell.iter().copied().filter(|&v| v != a).collect();
                    points.push(std::array::from_fn(|k| face.iter().map(|&v| x(v)[k]).sum::<f64>() / face.len() as f64));
                }
            }
            let (mut holders, mut twice, mut other) = (0, 0, 0);
            for x in &points {
                let held: Vec<usize> = (0..all.len()).filter(|&i| fast.barycentric(&m, i, x).is_some_and(|(w, _)| w >= -1e-12)).collect();
                assert!(held.iter().all(|i| b.at(x).contains(&(*i as u32))), "{d}D at {x:?}: {held:?} not all in the bucket");
                holders += held.len();
                twice += usize::from(held.iter().filter(|&&i| fast.barycentric(&m, i, x).is_some_and(|(w, _)| w > 0.0)).count() > 1);
                let found = fast.find(&m, x);
                assert_eq!(found, slow.find(&m, x), "{d}D at {x:?}");
                // a cell for a continuous field: found where `find` finds
                // one, holding x, and the same P1 field's value to round-off
                let any = fast.find_continuous(&m, x);
                assert_eq!(any.is_some(), found.is_some(), "{d}D at {x:?}: {any:?} against {found:?}");
                if let (Some((a, la)), Some((c, lc))) = (any, found) {
                    let field = |c: u32, l: &[f64; 4]| {
                        m.cell(c as usize).iter().zip(l).map(|(&v, l)| l * (1.0 + m.x(v as usize).iter().sum::<f64>())).sum::<f64>()
                    };
                    assert!((field(a, &la) - field(c, &lc)).abs() < 1e-14, "{d}D at {x:?}: cells {a} and {c}");
                    other += usize::from(a != c);
                }
            }
            // points held by more than one cell, some inside two by round-off
            assert!(holders > points.len() && twice > 0, "{d}D: {holders} holders of {} points, {twice} inside two", points.len());
            // (on faces the two may take different cells)
            assert!(other > 0, "{d}D: find_continuous took find's cell at every point");
        }
    }

    // Without buckets where they would not pay: a degenerate cell (the
    // k-d tree refuses it as before) and cells of very different sizes.
    #[test]
    fn no_buckets_for_a_degenerate_cell_or_cells_of_very_different_sizes() {
        let m = Mesh::new(2, vec![[0.0; 3], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 1.0, 0.0]], vec![0, 1, 3, 0, 1, 2]);
        assert!(Locator::new(&m, vec![0, 1]).buckets.is_none());
        assert!(Locator::new(&m, vec![0]).buckets.is_some());
        // a fine grid beside one large triangle: the large one's bucket
        // share holds the fine cells
        let fine = crate::mesh::box_mesh([0.0; 3], [0.01, 0.01, 0.0], &[40, 40]);
        let mut coords = fine.coords().to_vec();
        let n = coords.len() as u32;
        coords.extend([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [0.0, 100.0, 0.0]]);
        let mut flat: Vec<u32> = (0..fine.n_cells()).flat_map(|c| fine.cell(c).to_vec()).collect();
        flat.extend([n, n + 1, n + 2]);
        let both = Mesh::new(2, coords, flat);
        assert!(Locator::new(&both, (0..both.n_cells() as u32).collect()).buckets.is_none());
    }
}
