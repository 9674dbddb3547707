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

/// A bucket's side over that of a cube of one cell's volume. Kuhn
/// tetrahedra (a sixth of a cube of side h) then meet about 7 buckets of
/// side 1.1 h each, and a bucket holds about 50 of them; triangles (half a
/// square) about 3 buckets of 1.4 h, a bucket about 12. Half the side
/// would take 3.3 times the entries (the memory) for 0.4 times the cells
/// tried.
const BUCKET_SIDE: f64 = 2.0;

/// A uniform grid over the cells' bounding box, a bucket per
/// [`BUCKET_SIDE`]^d cells' volume:
/// bucket b holds the cells (indices into `Locator::cells`)
/// `index[start[b]..start[b + 1]]`, those whose bounding boxes meet it.
struct Buckets {
    lo: [f64; 3],
    /// Buckets per unit length, along each axis.
    per: [f64; 3],
    n: [usize; 3],
    start: Vec<u32>,
    index: Vec<u32>,
}

impl Buckets {
    fn new(mesh: &Mesh, cells: &[u32]) -> Buckets {
        let (d, k) = (mesh.dim, mesh.nodes_per_cell());
        // cell c's bounding box (computed again in each pass, not kept)
        let bounds = |c: u32| -> ([f64; 3], [f64; 3]) {
            let mut x = [[0.0; 3]; 4];
            mesh.cell_coords(c as usize, &mut x);
            let lo = std::array::from_fn(|j| x[..k].iter().map(|p| p[j]).fold(f64::INFINITY, f64::min));
            let hi = std::array::from_fn(|j| x[..k].iter().map(|p| p[j]).fold(f64::NEG_INFINITY, f64::max));
            (lo, hi)
        };
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for (l, h) in cells.iter().map(|&c| bounds(c)) {
            (0..3).for_each(|j| (lo[j], hi[j]) = (lo[j].min(l[j]), hi[j].max(h[j])));
        }
        // a bucket's side: BUCKET_SIDE times the side of a cube holding one
        // cell's share of the box
        let volume: f64 = (0..d).map(|j| (hi[j] - lo[j]).max(f64::MIN_POSITIVE)).product();
        let side = BUCKET_SIDE * (volume / cells.len() as f64).powf(1.0 / d as f64);
        let n: [usize; 3] = std::array::from_fn(|j| if j < d { (((hi[j] - lo[j]) / side).ceil() as usize).clamp(1, 1 << 20) } else { 1 });
        let per: [f64; 3] = std::array::from_fn(|j| if j < d && hi[j] > lo[j] { n[j] as f64 / (hi[j] - lo[j]) } else { 0.0 });
        let mut b = Buckets { lo, per, n, start: vec![0; n[0] * n[1] * n[2] + 1], index: Vec::new() };
        let range = |b: &Buckets, c: u32| -> [(usize, usize); 3] {
            let (l, h) = bounds(c);
            std::array::from_fn(|j| (b.axis(j, l[j]), b.axis(j, h[j])))
        };
        // counts, then each bucket's end, then the cells filled in backwards
        // (so that each bucket lists its cells in order and `start` ends as
        // each one's start)
        let mut start = std::mem::take(&mut b.start);
        for &c in cells {
            b.each(&range(&b, c), |i| start[i + 1] += 1);
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut index = vec![0u32; start[start.len() - 1] as usize];
        for (at, &c) in cells.iter().enumerate().rev() {
            b.each(&range(&b, c), |i| {
                start[i + 1] -= 1;
                index[start[i + 1] as usize] = at as u32;
            });
        }
        // (start[i + 1] is now bucket i's start: shift back by one)
        start.remove(0);
        start.push(index.len() as u32);
        Buckets { start, index, ..b }
    }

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

    /// The cells (indices into `Locator::cells`) whose bounding boxes may
    /// hold x: none outside the grid.
    #[inline]
    fn at(&self, x: &[f64; 3]) -> &[u32] {
        let outside = (0..3).any(|j| self.per[j] > 0.0 && (x[j] < self.lo[j] || (x[j] - self.lo[j]) * self.per[j] > self.n[j] as f64));
        if outside {
            return &[];
        }
        let b = (self.axis(2, x[2]) * self.n[1] + self.axis(1, x[1])) * self.n[0] + self.axis(0, x[0]);
        &self.index[self.start[b] as usize..self.start[b + 1] as usize]
    }
}

impl Locator {
    /// A locator for many queries (a quadrature point or a particle each):
    /// the cells' barycentric maps (96 bytes a cell) and the buckets (3 to 7
    /// entries of 4 bytes a cell) are made once.
    pub fn new(mesh: &Mesh, cells: Vec<u32>) -> Locator {
        let mut l = Locator::for_few_queries(mesh, cells);
        l.maps = l.cells.iter().map(|&c| barycentric_map(mesh, c)).collect();
        if !l.cells.is_empty() {
            l.buckets = Some(Buckets::new(mesh, &l.cells));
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
    /// A cell that holds x strictly inside is the only one that holds it,
    /// and the search of all the cells within reach picks it: so the cells
    /// of x's bucket are tried first (most points: it is the cost of α at
    /// every quadrature point of Ω_II), or, without buckets, the cell whose
    /// center is nearest x. Only a point on a face, or outside every cell,
    /// takes the search.
    pub fn find(&self, mesh: &Mesh, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        if self.cells.is_empty() {
            return None;
        }
        if let Some(b) = &self.buckets {
            let mut degenerate = false;
            for &i in b.at(x) {
                match self.barycentric(mesh, i as usize, x) {
                    Some((worst, l)) if worst > 0.0 => return Some((self.cells[i as usize], l)),
                    Some(_) => {}
                    None => {
                        degenerate = true;
                        break;
                    }
                }
            }
            // no cell holds x strictly inside (every cell that holds x is
            // in its bucket); a degenerate cell among them: the way
            // without buckets
            if !degenerate {
                return self.search(mesh, x);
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
