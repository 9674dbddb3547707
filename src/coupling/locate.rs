//! Point location in a set of P1 cells: which cell holds x, and x's
//! barycentric coordinates there (to evaluate α_I, u_I at a particle, or a
//! probe).
use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::fe;
use crate::mesh::Mesh;

/// A k-d tree of the centers of some cells of a mesh.
pub struct Locator {
    cells: Vec<u32>,
    tree: ImmutableKdTree<f64, 3>,
    radius: f64,
}

impl Locator {
    pub fn new(mesh: &Mesh, cells: Vec<u32>) -> Locator {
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
        Locator { tree: ImmutableKdTree::new_from_slice(&cent), cells, radius: radius * 1.000001 }
    }

    /// The cell of `mesh` (the one given to [`Locator::new`]) holding x, and
    /// x's barycentric coordinates in it.
    pub fn find(&self, mesh: &Mesh, x: &[f64; 3]) -> Option<(u32, [f64; 4])> {
        let d = mesh.dim;
        let mut best: Option<(f64, u32, [f64; 4])> = None;
        let mut xs = [[0.0; 3]; 4];
        let mut g = [[0.0; 3]; 4];
        for nb in self.tree.within_unsorted::<SquaredEuclidean>(x, self.radius * self.radius) {
            let c = self.cells[nb.item as usize];
            mesh.cell_coords(c as usize, &mut xs);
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
