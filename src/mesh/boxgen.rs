//! Structured P1 meshes of boxes: made whole ([`box_mesh`]), or one rank's
//! part of it without the whole ([`BoxGrid::part`], with the node graph that
//! METIS cuts first: [`BoxGrid::graph`]).
//!
//! 2D: every quad is cut into two triangles along its (min, max) diagonal.
//! 3D: every hexahedron is cut into the six Kuhn tetrahedra around its main
//! diagonal, which is conforming across hexahedra; on each box face this is
//! again the 2D pattern. Boundaries: `xmin xmax ymin ymax (zmin zmax)`.
//! Natural node numbering: i + (nx+1)(j + (ny+1)k); natural cell numbering:
//! the quads/hexahedra in the same order, their 2 or 6 cells each in turn.
//! The first node of every cell is the lowest corner of its quad/hexahedron.
use super::{Csr, Cut, Mesh};
use crate::kept::Kept;

/// The six Kuhn tetrahedra of a hexahedron: the axes stepped along, in turn,
/// from its lowest corner to its highest.
const PERMS: [[usize; 3]; 6] = [[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]];

/// A box cut into `cells` quads/hexahedra, each into simplices: every
/// node, cell and facet from its natural id alone.
#[derive(Clone, Debug)]
pub struct BoxGrid {
    dim: usize,
    min: [f64; 3],
    max: [f64; 3],
    /// Quads/hexahedra per axis (0 for z in 2D).
    n: [usize; 3],
    /// Nodes per axis (1 for z in 2D).
    p: [usize; 3],
    /// Per cell of a quad/hexahedron, the corners it holds (bit a set: the
    /// corner one step along axis a), marked in a byte of 8 corners.
    corners: [u8; 6],
    /// The steps (Δi, Δj, Δk) from a node to the nodes it shares a cell
    /// with, in both directions.
    steps: Vec<[isize; 3]>,
}

impl BoxGrid {
    pub fn new(min: [f64; 3], max: [f64; 3], cells: &[usize]) -> BoxGrid {
        let dim = cells.len();
        assert!(dim == 2 || dim == 3, "box meshes are 2D or 3D");
        let n = [cells[0], cells[1], if dim == 3 { cells[2] } else { 0 }];
        let p = [n[0] + 1, n[1] + 1, if dim == 3 { n[2] + 1 } else { 1 }];
        // the cells of one quad/hexahedron, as corners: from `cell` itself
        let unit = BoxGrid {
            dim,
            min,
            max,
            n: [1, 1, (dim == 3) as usize],
            p: [2, 2, if dim == 3 { 2 } else { 1 }],
            corners: [0; 6],
            steps: Vec::new(),
        };
        let mut corners = [0u8; 6];
        let mut steps = Vec::new();
        for (s, held) in corners.iter_mut().enumerate().take(unit.per_cube()) {
            let nodes = &unit.cell(s)[..=dim];
            nodes.iter().for_each(|&v| *held |= 1 << v);
            for (&a, &b) in nodes.iter().flat_map(|a| nodes.iter().map(move |b| (a, b))).filter(|(a, b)| a != b) {
                let bit = |v: u32, k: usize| (v as isize >> k) & 1;
                let step = [bit(b, 0) - bit(a, 0), bit(b, 1) - bit(a, 1), bit(b, 2) - bit(a, 2)];
                if !steps.contains(&step) {
                    steps.push(step);
                }
            }
        }
        BoxGrid { dim, min, max, n, p, corners, steps }
    }

    pub fn n_nodes(&self) -> usize {
        self.p.iter().product()
    }

    /// Simplices per quad/hexahedron.
    fn per_cube(&self) -> usize {
        if self.dim == 2 {
            2
        } else {
            6
        }
    }

    pub fn n_cells(&self) -> usize {
        self.n[..self.dim].iter().product::<usize>() * self.per_cube()
    }

    fn id(&self, i: usize, j: usize, k: usize) -> u32 {
        (i + self.p[0] * (j + self.p[1] * k)) as u32
    }

    /// Node v's grid indices (i, j, k).
    fn at(&self, v: usize) -> [usize; 3] {
        [v % self.p[0], (v / self.p[0]) % self.p[1], v / (self.p[0] * self.p[1])]
    }

    /// The position of node v.
    pub fn x(&self, v: usize) -> [f64; 3] {
        let at = self.at(v);
        let t = |d: usize| {
            if self.n[d] == 0 {
                self.min[d]
            } else {
                self.min[d] + (self.max[d] - self.min[d]) * at[d] as f64 / self.n[d] as f64
            }
        };
        [t(0), t(1), if self.dim == 3 { t(2) } else { 0.0 }]
    }

    /// The `dim + 1` nodes of cell c (the first `dim + 1` entries).
    pub fn cell(&self, c: usize) -> [u32; 4] {
        let (q, s) = (c / self.per_cube(), c % self.per_cube());
        let (i, j, k) = (q % self.n[0], (q / self.n[0]) % self.n[1], q / (self.n[0] * self.n[1].max(1)));
        if self.dim == 2 {
            let (a, b, c, d) = (self.id(i, j, 0), self.id(i + 1, j, 0), self.id(i + 1, j + 1, 0), self.id(i, j + 1, 0));
            return if s == 0 { [a, b, c, 0] } else { [a, c, d, 0] };
        }
        let mut v = [i, j, k];
        let mut out = [self.id(i, j, k), 0, 0, self.id(i + 1, j + 1, k + 1)];
        for (slot, &axis) in PERMS[s][..2].iter().enumerate() {
            v[axis] += 1;
            out[1 + slot] = self.id(v[0], v[1], v[2]);
        }
        out
    }

    /// The centroid of cell c, as [`Mesh::centroid`] computes it.
    pub fn centroid(&self, c: usize) -> [f64; 3] {
        let nodes = &self.cell(c)[..=self.dim];
        let mut x = [0.0; 3];
        for &n in nodes {
            let y = self.x(n as usize);
            for k in 0..3 {
                x[k] += y[k] / nodes.len() as f64;
            }
        }
        x
    }

    /// The cells around node v, increasing (a row of [`Mesh::node_cells`]).
    pub fn cells_around(&self, v: usize, out: &mut Vec<u32>) {
        out.clear();
        let at = self.at(v);
        // the quads/hexahedra with v as a corner, in increasing order
        let span = |d: usize| if d < self.dim { at[d].saturating_sub(1)..at[d].min(self.n[d] - 1) + 1 } else { 0..1 };
        let per = self.per_cube();
        for k in span(2) {
            for j in span(1) {
                for i in span(0) {
                    let q = i + self.n[0] * (j + self.n[1] * k);
                    // v's corner of this quad/hexahedron
                    let corner = (at[0] - i) | (at[1] - j) << 1 | (at[2] - k) << 2;
                    out.extend((0..per).filter(|&s| self.corners[s] >> corner & 1 == 1).map(|s| (q * per + s) as u32));
                }
            }
        }
    }

    /// The nodes sharing a cell with each node, itself left out, sorted:
    /// [`Mesh::node_graph`] of the whole mesh, without the mesh.
    pub fn graph(&self) -> Csr {
        let mut ptr = Vec::with_capacity(self.n_nodes() + 1);
        ptr.push(0);
        let mut idx = Vec::with_capacity(self.n_nodes() * self.steps.len());
        let mut row = Vec::new();
        for v in 0..self.n_nodes() {
            let at = self.at(v);
            row.clear();
            for s in &self.steps {
                let w: [isize; 3] = std::array::from_fn(|d| at[d] as isize + s[d]);
                if (0..3).all(|d| w[d] >= 0 && w[d] < self.p[d] as isize) {
                    row.push(self.id(w[0] as usize, w[1] as usize, w[2] as usize));
                }
            }
            row.sort_unstable();
            idx.extend_from_slice(&row);
            ptr.push(idx.len());
        }
        Csr { ptr, idx }
    }

    /// Every boundary facet with all its nodes `kept`, in order: its nodes
    /// and its boundary (as [`BoxGrid::names`]).
    fn facets(&self, kept: impl Fn(u32) -> bool) -> (Vec<u32>, Vec<u32>) {
        let (mut facets, mut tags) = (Vec::new(), Vec::new());
        let n = self.n;
        let mut add = |f: &[u32], t: u32| {
            if f.iter().all(|&v| kept(v)) {
                facets.extend_from_slice(f);
                tags.push(t);
            }
        };
        if self.dim == 2 {
            for j in 0..n[1] {
                add(&[self.id(0, j, 0), self.id(0, j + 1, 0)], 0);
                add(&[self.id(n[0], j, 0), self.id(n[0], j + 1, 0)], 1);
            }
            for i in 0..n[0] {
                add(&[self.id(i, 0, 0), self.id(i + 1, 0, 0)], 2);
                add(&[self.id(i, n[1], 0), self.id(i + 1, n[1], 0)], 3);
            }
            return (facets, tags);
        }
        // Face (axis a fixed at index s): local axes (b, c); the two triangles
        // share the diagonal from the face's lowest to its highest corner.
        for (a, b, c) in [(0usize, 1usize, 2usize), (1, 0, 2), (2, 0, 1)] {
            for (side, s) in [(0u32, 0usize), (1, n[a])] {
                for q in 0..n[c] {
                    for p in 0..n[b] {
                        let at = |pb: usize, qc: usize| {
                            let mut v = [0; 3];
                            v[a] = s;
                            v[b] = pb;
                            v[c] = qc;
                            self.id(v[0], v[1], v[2])
                        };
                        let t = 2 * a as u32 + side;
                        add(&[at(p, q), at(p + 1, q), at(p + 1, q + 1)], t);
                        add(&[at(p, q), at(p, q + 1), at(p + 1, q + 1)], t);
                    }
                }
            }
        }
        (facets, tags)
    }

    fn names(&self) -> Vec<String> {
        ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"][..2 * self.dim].iter().map(|s| s.to_string()).collect()
    }

    /// The whole mesh.
    pub fn whole(&self) -> Mesh {
        let coords = (0..self.n_nodes()).map(|v| self.x(v)).collect();
        let cells = (0..self.n_cells()).flat_map(|c| self.cell(c).into_iter().take(self.dim + 1)).collect();
        let (facets, facet_tags) = self.facets(|_| true);
        Mesh { facets, facet_tags, boundary_names: self.names(), ..Mesh::new(self.dim, coords, cells) }
    }

    /// The whole mesh's [`Mesh::cut`] to the cells marked in `cells`, their
    /// nodes and the nodes marked in `nodes`, made without the whole: what
    /// one rank keeps of a box.
    pub fn part(&self, cells: &[bool], nodes: &[bool]) -> Mesh {
        assert!(cells.len() == self.n_cells() && nodes.len() == self.n_nodes(), "a flag per cell and node");
        let cells = Kept::of_marks(cells);
        let mut node_kept = nodes.to_vec();
        let mut kept_cells = Vec::with_capacity(cells.ids().len() * (self.dim + 1));
        for &c in cells.ids() {
            let nodes = &self.cell(c as usize)[..=self.dim];
            kept_cells.extend_from_slice(nodes);
            nodes.iter().for_each(|&v| node_kept[v as usize] = true);
        }
        let nodes = Kept::of_marks(&node_kept);
        let coords = nodes.ids().iter().map(|&v| self.x(v as usize)).collect();
        let (facets, facet_tags) = self.facets(|v| node_kept[v as usize]);
        Mesh {
            facets,
            facet_tags,
            boundary_names: self.names(),
            kept: Some(Box::new(Cut { nodes, cells })),
            ..Mesh::new(self.dim, coords, kept_cells)
        }
    }
}

/// The whole box mesh of `min..max` in `cells` quads/hexahedra per axis.
pub fn box_mesh(min: [f64; 3], max: [f64; 3], cells: &[usize]) -> Mesh {
    BoxGrid::new(min, max, cells).whole()
}
