//! The FE mesh T_h: conforming P1 simplices (triangles in 2D, tetrahedra in
//! 3D) with named boundary facets.
//!
//! Meshes are replicated on every rank (each rank assembles only the cells it
//! owns; see `partition`). Coordinates always carry three components, z = 0
//! in 2D, so output and XDMF treat both dimensions alike.
mod boxgen;
mod gmsh;

pub use boxgen::box_mesh;
pub use gmsh::read_gmsh;

use std::path::PathBuf;

/// Errors of the mesh stage.
#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum MeshError {
    #[error("mesh file {path}: cannot read it ({source}); check `mesh.file` in the scene")]
    Unreadable { path: PathBuf, source: std::io::Error },
    #[error("mesh file {path}, line {line}: {msg}")]
    Syntax { path: PathBuf, line: usize, msg: String },
    #[error("mesh file {path}: {msg}")]
    Content { path: PathBuf, msg: String },
    #[error("{key} = \"{name}\": the mesh has no boundary of that name; it has {known}")]
    UnknownBoundary { key: String, name: String, known: String },
    #[error("{key} = \"{name}\": the mesh has no physical group of cells of that name; it has {known}")]
    UnknownGroup { key: String, name: String, known: String },
    #[error("mesh: cell {cell} is degenerate (volume {volume:e}); fix the mesh")]
    Degenerate { cell: usize, volume: f64 },
}

/// A simplicial mesh with named boundary parts.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub dim: usize,
    pub coords: Vec<[f64; 3]>,
    /// `dim + 1` node ids per cell.
    pub cells: Vec<u32>,
    /// `dim` node ids per boundary facet.
    pub facets: Vec<u32>,
    /// Index into `boundary_names` of each facet.
    pub facet_tags: Vec<u32>,
    pub boundary_names: Vec<String>,
    /// Index into `group_names` of each cell's physical group (Gmsh), or
    /// `u32::MAX`; empty for a mesh without groups (a box).
    pub cell_groups: Vec<u32>,
    pub group_names: Vec<String>,
}

/// Compressed rows: the entries of row i are `idx[ptr[i]..ptr[i+1]]`.
#[derive(Clone, Debug)]
pub struct Csr {
    pub ptr: Vec<usize>,
    pub idx: Vec<u32>,
}

impl Csr {
    pub fn row(&self, i: usize) -> &[u32] {
        &self.idx[self.ptr[i]..self.ptr[i + 1]]
    }

    /// The rows i with `keep(i)`, the others left empty (same numbering).
    pub fn keep_rows(&self, keep: impl Fn(usize) -> bool) -> Csr {
        let n = self.ptr.len() - 1;
        let mut ptr = Vec::with_capacity(n + 1);
        ptr.push(0);
        let mut idx = Vec::new();
        for i in 0..n {
            if keep(i) {
                idx.extend_from_slice(self.row(i));
            }
            ptr.push(idx.len());
        }
        idx.shrink_to_fit();
        Csr { ptr, idx }
    }
}

impl Mesh {
    pub fn n_nodes(&self) -> usize {
        self.coords.len()
    }
    pub fn nodes_per_cell(&self) -> usize {
        self.dim + 1
    }
    pub fn n_cells(&self) -> usize {
        self.cells.len() / self.nodes_per_cell()
    }
    pub fn cell(&self, c: usize) -> &[u32] {
        let k = self.nodes_per_cell();
        &self.cells[c * k..(c + 1) * k]
    }
    pub fn n_facets(&self) -> usize {
        self.facet_tags.len()
    }
    pub fn facet(&self, f: usize) -> &[u32] {
        &self.facets[f * self.dim..(f + 1) * self.dim]
    }

    /// The id of a named boundary; `key` names the scene key for the error.
    pub fn boundary_id(&self, name: &str, key: &str) -> Result<u32, MeshError> {
        self.boundary_names.iter().position(|b| b == name).map(|i| i as u32).ok_or_else(|| MeshError::UnknownBoundary {
            key: key.to_string(),
            name: name.to_string(),
            known: if self.boundary_names.is_empty() {
                "none (give the Gmsh file physical groups for its boundaries)".to_string()
            } else {
                self.boundary_names.join(", ")
            },
        })
    }

    /// Node coordinates of cell c, as `dim + 1` points.
    pub fn cell_coords(&self, c: usize, out: &mut [[f64; 3]; 4]) {
        for (k, &n) in self.cell(c).iter().enumerate() {
            out[k] = self.coords[n as usize];
        }
    }

    /// Cells around each node.
    pub fn node_cells(&self) -> Csr {
        self.node_cells_where(|_| true)
    }

    /// Cells around each node n with `keep(n)`; the other nodes' rows are
    /// empty (a rank's own nodes, without the whole mesh's lists).
    pub fn node_cells_where(&self, keep: impl Fn(usize) -> bool) -> Csr {
        let k = self.nodes_per_cell();
        let kept: Vec<bool> = (0..self.n_nodes()).map(keep).collect();
        let mut ptr = vec![0usize; self.n_nodes() + 1];
        for &n in self.cells.iter().filter(|&&n| kept[n as usize]) {
            ptr[n as usize + 1] += 1;
        }
        for i in 0..self.n_nodes() {
            ptr[i + 1] += ptr[i];
        }
        let mut fill = ptr.clone();
        let mut idx = vec![0u32; ptr[self.n_nodes()]];
        for (c, nodes) in self.cells.chunks_exact(k).enumerate() {
            for &n in nodes.iter().filter(|&&n| kept[n as usize]) {
                idx[fill[n as usize]] = c as u32;
                fill[n as usize] += 1;
            }
        }
        Csr { ptr, idx }
    }

    /// Nodes sharing a cell with each node (the node itself excluded),
    /// sorted; the rows of the nodes that `node_cells` leaves empty are
    /// empty.
    pub fn node_graph(&self, node_cells: &Csr) -> Csr {
        let mut ptr = Vec::with_capacity(self.n_nodes() + 1);
        ptr.push(0);
        let mut idx = Vec::new();
        let mut stamp = vec![u32::MAX; self.n_nodes()];
        let mut row = Vec::new();
        for n in 0..self.n_nodes() {
            row.clear();
            stamp[n] = n as u32;
            for &c in node_cells.row(n) {
                for &m in self.cell(c as usize) {
                    if stamp[m as usize] != n as u32 {
                        stamp[m as usize] = n as u32;
                        row.push(m);
                    }
                }
            }
            row.sort_unstable();
            idx.extend_from_slice(&row);
            ptr.push(idx.len());
        }
        Csr { ptr, idx }
    }

    /// Unit outward normal of boundary facet f, oriented away from the cell
    /// that holds it.
    pub fn facet_normal(&self, f: usize, node_cells: &Csr) -> [f64; 3] {
        let nodes = self.facet(f);
        let p: Vec<[f64; 3]> = nodes.iter().map(|&n| self.coords[n as usize]).collect();
        let mut nrm = if self.dim == 2 {
            let t = sub(p[1], p[0]);
            [t[1], -t[0], 0.0]
        } else {
            cross(sub(p[1], p[0]), sub(p[2], p[0]))
        };
        // The cell containing all facet nodes; its remaining node is inside.
        // (It is listed at each of them; `node_cells` may keep some nodes' rows only.)
        let holds = |c: u32| nodes.iter().all(|n| self.cell(c as usize).contains(n));
        let cell = nodes.iter().find_map(|&n| node_cells.row(n as usize).iter().copied().find(|&c| holds(c)));
        if let Some(c) = cell {
            let inner = self.cell(c as usize).iter().find(|n| !nodes.contains(n)).copied().expect("a cell has one node off each facet");
            if dot(nrm, sub(self.coords[inner as usize], p[0])) > 0.0 {
                nrm = [-nrm[0], -nrm[1], -nrm[2]];
            }
        }
        let l = dot(nrm, nrm).sqrt();
        [nrm[0] / l, nrm[1] / l, nrm[2] / l]
    }

    /// Bounding box (min, max).
    /// The name of cell c's physical group, if it has one.
    pub fn group_of(&self, c: usize) -> Option<&str> {
        self.cell_groups.get(c).and_then(|&g| self.group_names.get(g as usize)).map(|s| s.as_str())
    }

    /// The centroid of cell c.
    pub fn centroid(&self, c: usize) -> [f64; 3] {
        let nodes = self.cell(c);
        let mut x = [0.0; 3];
        for &n in nodes {
            for k in 0..3 {
                x[k] += self.coords[n as usize][k] / nodes.len() as f64;
            }
        }
        x
    }

    /// The box that holds every node.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for x in &self.coords {
            for k in 0..3 {
                lo[k] = lo[k].min(x[k]);
                hi[k] = hi[k].max(x[k]);
            }
        }
        (lo, hi)
    }
}

pub fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
