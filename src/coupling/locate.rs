//! Point location in a set of P1 cells: which cell holds x, and x's
//! barycentric coordinates there (to evaluate α_I, u_I at a particle, or a
//! probe).
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::fe;
use crate::mesh::Mesh;

/// A k-d tree of the centers of some cells of a mesh, with each cell's
/// barycentric map when the locator answers many queries.
pub struct Locator {
    cells: Vec<u32>,
    tree: ImmutableKdTree<f64, 3>,
    radius: f64,
    /// Per cell, x₀ then the gradients of λ₁..λ_d (λ_a = g_a·(x − x₀)),
    /// NaN for a degenerate cell; empty for [`Locator::for_few_queries`].
    maps: Vec<[f64; 12]>,
}

impl Locator {
    /// A locator for many queries (a quadrature point or a particle each):
    /// the cells' barycentric maps are computed once, 96 bytes a cell.
    pub fn new(mesh: &Mesh, cells: Vec<u32>) -> Locator {
        let mut l = Locator::for_few_queries(mesh, cells);
        l.maps = l.cells.iter().map(|&c| barycentric_map(mesh, c)).collect();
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
        Locator { tree: ImmutableKdTree::new_from_slice(&cent), cells, radius: radius * 1.000001, maps: Vec::new() }
    }

    /// The cell of `mesh` (the one given to [`Locator::new`]) holding x, and
    /// x's barycentric coordinates in it.
    ///
    /// The cell whose center is nearest x is tried first: when x lies
    /// strictly inside it, no other cell holds x and the search of all the
    /// cells within reach would pick it too (most points: it is the cost of
    /// α at every quadrature point of Ω_II).
    pub fn find(&self, mesh: &Mesh, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        if self.cells.is_empty() {
            return None;
        }
        let first = self.tree.nearest_one::<SquaredEuclidean>(x).item as usize;
        match self.barycentric(mesh, first, x) {
            Some((worst, l)) if worst > 0.0 => return Some((self.cells[first], l)),
            None => return None,
            _ => {}
        }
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
