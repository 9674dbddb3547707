//! The FE mesh T_h: conforming P1 simplices (triangles in 2D, tetrahedra in
//! 3D) with named boundary facets.
//!
//! A plain FE scene on more than one rank has its mesh made by parts: a
//! box's part made by each rank ([`BoxGrid::part`]), a Gmsh file's read
//! on rank 0 and cut there ([`Mesh::scatter`]). Otherwise every rank holds
//! the whole mesh (a box made on each, a Gmsh file read on rank 0 and
//! sent: [`Mesh::broadcast`]) and, once partitioned, keeps the cells it
//! reads and their nodes ([`Mesh::cut`]), by natural ids. Coordinates
//! always carry three components, z = 0 in 2D, so output and XDMF treat
//! both dimensions alike.
mod boxgen;
mod gmsh;

pub use boxgen::{box_mesh, BoxGrid};
pub use gmsh::read_gmsh;

use std::path::PathBuf;

use crate::kept::Kept;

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

/// A simplicial mesh with named boundary parts, its nodes and cells by
/// natural id (their place in the whole mesh). A mesh is whole until
/// [`Mesh::cut`] keeps, on one rank, the cells that rank reads
/// (`problem::cells_read` and the post-process say which) and their
/// nodes, or it is made as such a part ([`BoxGrid::part`],
/// [`Mesh::scatter`]); [`Mesh::x`] and [`Mesh::cell`] then panic on a node
/// or cell not kept, and [`Mesh::cell_ids`] lists the kept cells.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub dim: usize,
    /// The kept nodes' coordinates, in natural order.
    coords: Vec<[f64; 3]>,
    /// `dim + 1` natural node ids per kept cell, in natural order.
    cells: Vec<u32>,
    /// What a cut keeps (`None` while whole).
    kept: Option<Box<Cut>>,
    /// `dim` node ids per boundary facet (of a cut mesh: those whose nodes
    /// it keeps).
    pub facets: Vec<u32>,
    /// Index into `boundary_names` of each facet.
    pub facet_tags: Vec<u32>,
    pub boundary_names: Vec<String>,
    /// Index into `group_names` of each cell's physical group (Gmsh), or
    /// `u32::MAX`, by natural cell id (not cut); empty for a mesh without
    /// groups (a box).
    pub cell_groups: Vec<u32>,
    pub group_names: Vec<String>,
}

/// The cells and nodes (flags by natural id) that a rank keeps of a whole
/// mesh, per rank ([`Mesh::scatter`]).
pub type Marks<'a> = &'a dyn Fn(usize) -> (Vec<bool>, Vec<bool>);

/// The nodes and cells a cut mesh keeps.
#[derive(Clone, Debug)]
struct Cut {
    nodes: Kept,
    cells: Kept,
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
    /// A whole mesh of `coords` and `cells` (`dim + 1` node ids each),
    /// without facets or groups.
    pub fn new(dim: usize, coords: Vec<[f64; 3]>, cells: Vec<u32>) -> Mesh {
        Mesh {
            dim,
            coords,
            cells,
            kept: None,
            facets: Vec::new(),
            facet_tags: Vec::new(),
            boundary_names: Vec::new(),
            cell_groups: Vec::new(),
            group_names: Vec::new(),
        }
    }

    /// Rank 0's whole mesh `root` on every rank (collective): rank 0 sends
    /// it, the others receive it (their `root` is `None`).
    pub fn broadcast(ctx: &crate::parallel::Ctx, root: Option<Mesh>) -> Mesh {
        assert_eq!(root.is_some(), ctx.rank == 0, "rank 0 alone holds the mesh it sends");
        let mut m = root.unwrap_or_else(|| Mesh::new(0, Vec::new(), Vec::new()));
        assert!(m.is_whole(), "a whole mesh is sent");
        let mut sizes = vec![m.dim as u64, m.coords.len() as u64];
        ctx.broadcast_vec(&mut sizes);
        m.dim = sizes[0] as usize;
        m.coords.resize(sizes[1] as usize, [0.0; 3]);
        ctx.broadcast_slice(m.coords.as_flattened_mut());
        ctx.broadcast_vec(&mut m.cells);
        ctx.broadcast_vec(&mut m.facets);
        ctx.broadcast_vec(&mut m.facet_tags);
        ctx.broadcast_strings(&mut m.boundary_names);
        ctx.broadcast_vec(&mut m.cell_groups);
        ctx.broadcast_strings(&mut m.group_names);
        m
    }

    /// Each rank's part of rank 0's whole mesh (collective): rank 0 cuts the
    /// cells and nodes that `marks(r)` marks for each rank r ([`Mesh::cut`])
    /// and sends them to r; every rank gets its own part. The parts carry
    /// no cell groups (by natural id of the whole mesh, they stay on rank
    /// 0, which decides what they decide: the cells' materials).
    pub fn scatter(ctx: &crate::parallel::Ctx, root: Option<(&Mesh, Marks)>) -> Mesh {
        assert_eq!(root.is_some(), ctx.rank == 0, "rank 0 alone holds the mesh it cuts");
        let (mut boundary_names, mut group_names) =
            root.map_or((Vec::new(), Vec::new()), |(m, _)| (m.boundary_names.clone(), m.group_names.clone()));
        ctx.broadcast_strings(&mut boundary_names);
        ctx.broadcast_strings(&mut group_names);
        let mut mine = match root {
            Some((whole, marks)) => {
                for r in 1..ctx.size {
                    let (cells, nodes) = marks(r);
                    let part = whole.cut(&cells, &nodes);
                    let kept = part.kept.as_ref().expect("cut");
                    ctx.send_vec(r, &[part.dim as u64, kept.nodes.total() as u64, kept.cells.total() as u64]);
                    ctx.send_vec(r, part.coords.as_flattened());
                    for v in [&part.cells, kept.nodes.ids(), kept.cells.ids(), &part.facets, &part.facet_tags] {
                        ctx.send_vec(r, v);
                    }
                }
                let (cells, nodes) = marks(0);
                whole.cut(&cells, &nodes)
            }
            None => {
                let sizes: Vec<u64> = ctx.receive_vec(0);
                let coords: Vec<f64> = ctx.receive_vec(0);
                let mut ids = (0..5).map(|_| ctx.receive_vec::<u32>(0));
                let (cells, node_ids, cell_ids) = (ids.next().unwrap(), ids.next().unwrap(), ids.next().unwrap());
                let (facets, facet_tags) = (ids.next().unwrap(), ids.next().unwrap());
                let cut = Cut { nodes: Kept::of_ids(node_ids, sizes[1] as usize), cells: Kept::of_ids(cell_ids, sizes[2] as usize) };
                let coords = coords.chunks_exact(3).map(|x| [x[0], x[1], x[2]]).collect();
                Mesh { kept: Some(Box::new(cut)), facets, facet_tags, ..Mesh::new(sizes[0] as usize, coords, cells) }
            }
        };
        (mine.boundary_names, mine.group_names, mine.cell_groups) = (boundary_names, group_names, Vec::new());
        mine
    }

    /// The nodes of the whole mesh.
    pub fn n_nodes(&self) -> usize {
        self.kept.as_ref().map_or(self.coords.len(), |k| k.nodes.total())
    }
    pub fn nodes_per_cell(&self) -> usize {
        self.dim + 1
    }
    /// The cells of the whole mesh.
    pub fn n_cells(&self) -> usize {
        self.kept.as_ref().map_or(self.cells.len() / self.nodes_per_cell(), |k| k.cells.total())
    }
    /// Whether the mesh is whole (not [`Mesh::cut`]).
    pub fn is_whole(&self) -> bool {
        self.kept.is_none()
    }

    /// The natural node ids of cell c (natural id; it must be kept).
    #[inline]
    pub fn cell(&self, c: usize) -> &[u32] {
        let k = self.nodes_per_cell();
        let l = match &self.kept {
            None => c,
            Some(kept) => kept.cells.local(c).unwrap_or_else(|| panic!("cell {c} is not kept on this rank (FeDomain::cells_read)")),
        };
        &self.cells[l * k..(l + 1) * k]
    }

    /// The position of node n (natural id; it must be kept).
    #[inline]
    pub fn x(&self, n: usize) -> &[f64; 3] {
        match &self.kept {
            None => &self.coords[n],
            Some(kept) => {
                &self.coords[kept.nodes.local(n).unwrap_or_else(|| panic!("node {n} is not kept on this rank (FeDomain::cells_read)"))]
            }
        }
    }

    /// Every node's position, in natural order: a whole mesh only.
    pub fn coords(&self) -> &[[f64; 3]] {
        assert!(self.is_whole(), "all the nodes of a mesh cut to a rank's own");
        &self.coords
    }

    /// The cells kept (all of a whole mesh).
    pub fn n_kept_cells(&self) -> usize {
        self.cells.len() / self.nodes_per_cell()
    }

    /// Whether cell c (natural id) is kept (every cell of a whole mesh).
    pub fn keeps_cell(&self, c: usize) -> bool {
        self.kept.as_ref().is_none_or(|k| k.cells.local(c).is_some())
    }

    /// Whether node n (natural id) is kept (every node of a whole mesh).
    pub fn keeps_node(&self, n: usize) -> bool {
        self.kept.as_ref().is_none_or(|k| k.nodes.local(n).is_some())
    }

    /// The kept cells' natural ids, in order (all of a whole mesh).
    pub fn cell_ids(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n_kept_cells()).map(move |l| self.kept.as_ref().map_or(l, |k| k.cells.natural(l)))
    }

    /// The kept nodes' natural ids, in order (all of a whole mesh).
    pub fn node_ids(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.coords.len()).map(move |l| self.kept.as_ref().map_or(l, |k| k.nodes.natural(l)))
    }

    /// The cells marked in `cells` (natural ids, a flag per cell of the
    /// whole mesh), their nodes and the nodes marked in `nodes` (a flag per
    /// node), by natural ids; the facets whose nodes it keeps. The mesh
    /// must be whole.
    pub fn cut(&self, cells: &[bool], nodes: &[bool]) -> Mesh {
        assert!(
            self.is_whole() && cells.len() == self.n_cells() && nodes.len() == self.n_nodes(),
            "a whole mesh, a flag per cell and node"
        );
        let cells = Kept::of_marks(cells);
        let mut node_kept = nodes.to_vec();
        let mut kept_cells = Vec::with_capacity(cells.ids().len() * self.nodes_per_cell());
        for &c in cells.ids() {
            kept_cells.extend_from_slice(self.cell(c as usize));
            self.cell(c as usize).iter().for_each(|&v| node_kept[v as usize] = true);
        }
        let nodes = Kept::of_marks(&node_kept);
        let coords = nodes.ids().iter().map(|&v| self.coords[v as usize]).collect();
        let (mut facets, mut facet_tags) = (Vec::new(), Vec::new());
        for f in (0..self.n_facets()).filter(|&f| self.facet(f).iter().all(|&v| node_kept[v as usize])) {
            facets.extend_from_slice(self.facet(f));
            facet_tags.push(self.facet_tags[f]);
        }
        Mesh {
            dim: self.dim,
            coords,
            cells: kept_cells,
            kept: Some(Box::new(Cut { nodes, cells })),
            facets,
            facet_tags,
            boundary_names: self.boundary_names.clone(),
            cell_groups: self.cell_groups.clone(),
            group_names: self.group_names.clone(),
        }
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
            out[k] = *self.x(n as usize);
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
        for (c, nodes) in self.cell_ids().zip(self.cells.chunks_exact(k)) {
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
        let p: Vec<[f64; 3]> = nodes.iter().map(|&n| *self.x(n as usize)).collect();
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
            if dot(nrm, sub(*self.x(inner as usize), p[0])) > 0.0 {
                nrm = [-nrm[0], -nrm[1], -nrm[2]];
            }
        }
        let l = dot(nrm, nrm).sqrt();
        [nrm[0] / l, nrm[1] / l, nrm[2] / l]
    }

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
                x[k] += self.x(n as usize)[k] / nodes.len() as f64;
            }
        }
        x
    }

    /// The box that holds every node: a whole mesh only.
    pub fn bounds(&self) -> ([f64; 3], [f64; 3]) {
        assert!(self.is_whole(), "the bounds of a whole mesh");
        bounds_of(&self.coords)
    }
}

/// The box that holds `points` (empty: lo = +∞, hi = −∞).
pub fn bounds_of<'a>(points: impl IntoIterator<Item = &'a [f64; 3]>) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for x in points {
        for k in 0..3 {
            lo[k] = lo[k].min(x[k]);
            hi[k] = hi[k].max(x[k]);
        }
    }
    (lo, hi)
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
