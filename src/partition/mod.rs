//! METIS partition of the FE mesh over the ranks.
//!
//! The nodal graph (nodes sharing a cell) is cut into `size` parts with
//! `METIS_PartGraphKway` on rank 0 and broadcast, so every rank sees the same
//! partition. The graphs that only METIS reads (the particles', the joint
//! one) are made on rank 0 alone, and on one rank none is made. Nodes are
//! renumbered part by part (natural order inside a part), so rank r owns
//! the contiguous range `node_start[r]..node_start[r+1]`.
//! A cell belongs to the part of its first node (for box meshes, the lowest
//! corner of its quad/hexahedron, so all cells of one hexahedron stay together).
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;

use crate::mesh::{Csr, Mesh};

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum PartitionError {
    #[error("METIS could not partition the mesh into {parts} parts: {msg}")]
    Metis { parts: usize, msg: String },
    #[error("the mesh has {nodes} nodes, fewer than the {ranks} ranks; run on fewer ranks")]
    TooSmall { nodes: usize, ranks: usize },
}

#[derive(Clone, Debug)]
pub struct Partition {
    pub parts: usize,
    /// Part of each node (natural numbering).
    pub node_part: Vec<u32>,
    /// `new = new_of_old[natural]`, `natural = old_of_new[new]`.
    pub new_of_old: Vec<u32>,
    pub old_of_new: Vec<u32>,
    /// Rank r owns the new node ids `node_start[r]..node_start[r+1]`.
    pub node_start: Vec<usize>,
    /// Edges of the nodal graph cut by the partition.
    pub edge_cut: usize,
}

impl Partition {
    /// Whether `rank` owns FE cell c of `mesh`: the owner of its first node
    /// (so each cell has one owner, found from the node partition).
    pub fn owns_cell(&self, mesh: &Mesh, c: usize, rank: usize) -> bool {
        self.node_part[mesh.cell(c)[0] as usize] as usize == rank
    }
    pub fn owned_nodes(&self, rank: usize) -> std::ops::Range<usize> {
        self.node_start[rank]..self.node_start[rank + 1]
    }
}

/// Partitions the nodal graph of the FE mesh; collective over `comm`. The
/// graph is read on rank 0 alone.
pub fn partition(mesh: &Mesh, graph: &Csr, comm: &SimpleCommunicator) -> Result<Partition, PartitionError> {
    let parts = comm.size() as usize;
    one_graph(mesh.n_nodes(), comm, || cut_graph(graph, &[], parts))
}

/// Partitions a graph of `n` vertices into one part per rank, with METIS on
/// rank 0, broadcast; collective. `make` gives the graph and its vertex
/// weights (the work per vertex, or empty): it runs on rank 0 alone and
/// only on more than one rank, so no other rank ever holds the graph.
pub fn partition_graph(n: usize, make: impl FnOnce() -> (Csr, Vec<i32>), comm: &SimpleCommunicator) -> Result<Partition, PartitionError> {
    let parts = comm.size() as usize;
    one_graph(n, comm, || {
        let (graph, w) = make();
        cut_graph(&graph, &w, parts)
    })
}

/// The partition of one graph of `n` vertices that `cut` cuts on rank 0.
fn one_graph(
    n: usize,
    comm: &SimpleCommunicator,
    cut: impl FnOnce() -> Result<(Vec<u32>, [u64; 2]), PartitionError>,
) -> Result<Partition, PartitionError> {
    let parts = comm.size() as usize;
    if n < parts {
        return Err(PartitionError::TooSmall { nodes: n, ranks: parts });
    }
    let (node_part, cut) = on_root(comm, n, cut)?;
    Ok(from_parts(parts, node_part, cut[0] as usize))
}

/// METIS on one graph (one constraint, optional vertex weights): the parts
/// and the edge cut.
fn cut_graph(graph: &Csr, w: &[i32], parts: usize) -> Result<(Vec<u32>, [u64; 2]), PartitionError> {
    let w: Vec<metis::Idx> = w.iter().map(|&x| x.max(1) as metis::Idx).collect();
    let part = metis_kway(graph, 1, parts, &w)?;
    let cut = edge_cut(graph, &part);
    Ok((part, [cut, 0]))
}

/// What [`joint`] cuts besides the FE graph: the particle graph, the
/// particles' work (one weight each) and the coupled pairs (FE node,
/// particle).
pub struct JointGraphs {
    pub p_graph: Csr,
    pub p_work: Vec<i32>,
    pub pairs: Vec<(u32, u32)>,
}

/// Partitions the FE nodes and the `n_p` particles together (collective):
/// one graph of the FE nodal graph, the particle graph and an edge per
/// coupled pair (FE node, particle), with two METIS constraints, the FE
/// nodes' count and the particles' work, so both assembly phases balance
/// and the glue between the two stays on few ranks. `make` gives the
/// particles' graphs; like the FE graph, it is used on rank 0 alone.
pub fn joint(
    mesh: &Mesh,
    fe_graph: &Csr,
    n_p: usize,
    make: impl FnOnce() -> JointGraphs,
    comm: &SimpleCommunicator,
) -> Result<(Partition, Partition), PartitionError> {
    let parts = comm.size() as usize;
    let n_fe = mesh.n_nodes();
    if n_fe.min(n_p) < parts {
        return Err(PartitionError::TooSmall { nodes: n_fe.min(n_p), ranks: parts });
    }
    let (all, cut) = on_root(comm, n_fe + n_p, || {
        let JointGraphs { p_graph, p_work, pairs } = make();
        let joint = joint_graph(fe_graph, &p_graph, &pairs);
        drop(pairs);
        let all = metis_kway(&joint, 2, parts, &joint_weights(n_fe, &p_work))?;
        drop(joint);
        let cut = [edge_cut(fe_graph, &all[..n_fe]), edge_cut(&p_graph, &all[n_fe..])];
        Ok((all, cut))
    })?;
    let fe = from_parts(parts, all[..n_fe].to_vec(), cut[0] as usize);
    Ok((fe, from_parts(parts, all[n_fe..].to_vec(), cut[1] as usize)))
}

/// The graph of [`joint`]: FE nodes 0..n_fe, then the particles, with the
/// edges of both graphs and one per coupled pair (FE node, particle).
pub fn joint_graph(fe_graph: &Csr, p_graph: &Csr, pairs: &[(u32, u32)]) -> Csr {
    let (n_fe, n_p) = (fe_graph.ptr.len() - 1, p_graph.ptr.len() - 1);
    let mut adj: Vec<Vec<u32>> = (0..n_fe).map(|v| fe_graph.row(v).to_vec()).collect();
    adj.extend((0..n_p).map(|v| p_graph.row(v).iter().map(|&w| w + n_fe as u32).collect()));
    for &(s, a) in pairs {
        adj[s as usize].push(a + n_fe as u32);
        adj[n_fe + a as usize].push(s);
    }
    let mut ptr = vec![0usize];
    let mut idx = Vec::new();
    for mut a in adj {
        a.sort_unstable();
        a.dedup();
        idx.extend_from_slice(&a);
        ptr.push(idx.len());
    }
    Csr { ptr, idx }
}

/// The two-constraint weights of [`joint`] (METIS layout, ncon per vertex):
/// (1, 0) per FE node, (0, work) per particle.
pub fn joint_weights(n_fe: usize, p_work: &[i32]) -> Vec<metis::Idx> {
    std::iter::repeat_n([1, 0], n_fe).chain(p_work.iter().map(|&x| [0, x.max(1) as metis::Idx])).flatten().collect()
}

/// METIS k-way of `graph` into `parts` (serial), `ncon` constraints with
/// weights `w` (ncon per vertex, or none).
pub fn metis_kway(graph: &Csr, ncon: usize, parts: usize, w: &[metis::Idx]) -> Result<Vec<u32>, PartitionError> {
    let xadj: Vec<metis::Idx> = graph.ptr.iter().map(|&p| p as metis::Idx).collect();
    let adjncy: Vec<metis::Idx> = graph.idx.iter().map(|&p| p as metis::Idx).collect();
    let mut part = vec![0 as metis::Idx; graph.ptr.len() - 1];
    metis::Graph::new(ncon as metis::Idx, parts as metis::Idx, &xadj, &adjncy)
        .map_err(|e| e.to_string())
        .and_then(|g| {
            let g = if w.is_empty() { g } else { g.set_vwgt(w) };
            g.part_kway(&mut part).map_err(|e| e.to_string())
        })
        .map_err(|msg| PartitionError::Metis { parts, msg })?;
    Ok(part.into_iter().map(|p| p as u32).collect())
}

/// `cut` on rank 0 (the parts of the `n` vertices and up to two edge
/// cuts), broadcast; collective. On one rank nothing is cut: every vertex
/// is in part 0 and `cut` does not run.
fn on_root(
    comm: &SimpleCommunicator,
    n: usize,
    cut: impl FnOnce() -> Result<(Vec<u32>, [u64; 2]), PartitionError>,
) -> Result<(Vec<u32>, [u64; 2]), PartitionError> {
    let parts = comm.size() as usize;
    let (mut node_part, mut cuts) = (vec![0u32; n], [0u64; 2]);
    let mut status: i32 = 0;
    let mut msg = String::new();
    if parts > 1 && comm.rank() == 0 {
        match cut() {
            Ok((p, c)) => {
                assert_eq!(p.len(), n, "a part for every vertex");
                (node_part, cuts) = (p, c);
            }
            Err(PartitionError::Metis { msg: m, .. }) => {
                status = 1;
                msg = m;
            }
            Err(e) => {
                status = 1;
                msg = e.to_string();
            }
        }
    }
    let root = comm.process_at_rank(0);
    root.broadcast_into(&mut status);
    if status != 0 {
        return Err(PartitionError::Metis { parts, msg: if msg.is_empty() { "see rank 0".into() } else { msg } });
    }
    if parts > 1 {
        root.broadcast_into(&mut node_part[..]);
        root.broadcast_into(&mut cuts[..]);
    }
    Ok((node_part, cuts))
}

/// The edges of `graph` whose ends lie in different parts.
fn edge_cut(graph: &Csr, node_part: &[u32]) -> u64 {
    let mut cut = 0;
    for a in 0..node_part.len() {
        cut += graph.row(a).iter().filter(|&&b| (b as usize) > a && node_part[a] != node_part[b as usize]).count() as u64;
    }
    cut
}

/// The partition into `parts` given the part of each vertex (and the edge
/// cut, counted by whoever held the graph): vertices renumbered part by
/// part.
pub fn from_parts(parts: usize, node_part: Vec<u32>, edge_cut: usize) -> Partition {
    let n = node_part.len();
    let mut count = vec![0usize; parts + 1];
    for &p in &node_part {
        count[p as usize + 1] += 1;
    }
    for r in 0..parts {
        count[r + 1] += count[r];
    }
    let node_start = count.clone();
    let mut fill = count;
    let mut new_of_old = vec![0u32; n];
    let mut old_of_new = vec![0u32; n];
    for (old, &p) in node_part.iter().enumerate() {
        let new = fill[p as usize];
        fill[p as usize] += 1;
        new_of_old[old] = new as u32;
        old_of_new[new] = old as u32;
    }
    Partition { parts, node_part, new_of_old, old_of_new, node_start, edge_cut }
}
