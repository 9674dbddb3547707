//! The block layout of the unknowns: one owner for the global numbering of
//! u_I (FE nodes), u_II (particles) and λ (multiplier nodes).
//!
//! Rank r holds one contiguous range of global rows, `[first(r), first(r+1))`,
//! laid out as
//!
//! ```text
//!   [ FE dofs of r | particle dofs of r | multiplier dofs of r ]
//! ```
//!
//! node-interlaced with d components (dof = node·d + component within each
//! block). The FE nodes and the particles are numbered by their partitions
//! (contiguous per rank); multiplier node s belongs to the owner of FE node s
//! and the multipliers are ordered by that node's new id. A plain FE or plain
//! meshfree problem has one block per rank, so its global dof is simply
//! new·d + component.
//!
//! The layout hands out what the solver needs (DOLFINx `create_index_sets`
//! is the model): the u and λ row ranges of this rank for PCFIELDSPLIT, and
//! the numbering of the λ space and of the u space alone.
//!
//! The partitions are whole on every rank (issue 11), so there are no
//! ghost rows to hand out yet: every rank can number every dof.
use std::ops::Range;

use crate::partition::Partition;

/// The nodes one subdomain's partition gives this rank (its own rows, in
/// the subdomain's own numbering: dof = new·d + component).
#[derive(Clone, Debug)]
pub struct Layout {
    pub dim: usize,
    pub nodes: Range<usize>,
    pub n_global_nodes: usize,
}

impl Layout {
    /// The layout of any partitioned set of nodes (mesh nodes or particles).
    pub fn of(dim: usize, part: &Partition, rank: usize) -> Layout {
        Layout { dim, nodes: part.owned_nodes(rank), n_global_nodes: part.node_part.len() }
    }
    pub fn local_dofs(&self) -> usize {
        self.nodes.len() * self.dim
    }
    pub fn global_dofs(&self) -> usize {
        self.n_global_nodes * self.dim
    }
}

/// The global numbering of FE, particle and multiplier dofs over the ranks.
#[derive(Clone, Debug)]
pub struct BlockLayout {
    pub dim: usize,
    /// This rank.
    pub rank: usize,
    /// First new FE node of each rank (len ranks + 1).
    fe_start: Vec<usize>,
    /// First new particle of each rank (len ranks + 1).
    mf_start: Vec<usize>,
    /// First multiplier node of each rank (len ranks + 1).
    lm_start: Vec<usize>,
    /// First global row of each rank (len ranks + 1).
    base: Vec<usize>,
    /// The multiplier index (λ numbering) of band node k, k its position in
    /// the sorted list of band nodes.
    lm_of_band: Vec<usize>,
}

fn starts(part: Option<&Partition>, ranks: usize) -> Vec<usize> {
    part.map_or_else(|| vec![0; ranks + 1], |p| p.node_start.clone())
}

impl BlockLayout {
    /// The layout of a problem with FE nodes (`fe`), particles (`mf`) and
    /// multipliers on the FE nodes `band` (old ids, sorted), on `ranks` ranks.
    pub fn new(dim: usize, rank: usize, ranks: usize, fe: Option<&Partition>, mf: Option<&Partition>, band: &[u32]) -> BlockLayout {
        let fe_start = starts(fe, ranks);
        let mf_start = starts(mf, ranks);
        // multipliers, owned with their FE node, ordered by its new id
        let mut order: Vec<(usize, usize)> = match fe {
            Some(p) => band.iter().enumerate().map(|(k, &s)| (p.new_of_old[s as usize] as usize, k)).collect(),
            None => {
                assert!(band.is_empty(), "multipliers live on FE nodes");
                Vec::new()
            }
        };
        order.sort_unstable();
        let mut lm_of_band = vec![0; band.len()];
        let mut lm_start = vec![0; ranks + 1];
        for (q, &(p_new, k)) in order.iter().enumerate() {
            lm_of_band[k] = q;
            lm_start[owner(&fe_start, p_new) + 1] += 1;
        }
        for r in 0..ranks {
            lm_start[r + 1] += lm_start[r];
        }
        let mut base = vec![0; ranks + 1];
        for r in 0..ranks {
            let nodes = (fe_start[r + 1] - fe_start[r]) + (mf_start[r + 1] - mf_start[r]) + (lm_start[r + 1] - lm_start[r]);
            base[r + 1] = base[r] + nodes * dim;
        }
        BlockLayout { dim, rank, fe_start, mf_start, lm_start, base, lm_of_band }
    }

    pub fn ranks(&self) -> usize {
        self.base.len() - 1
    }

    /// FE nodes, particles and multiplier nodes of rank r.
    pub fn nodes_of(&self, r: usize) -> [usize; 3] {
        [self.fe_start[r + 1] - self.fe_start[r], self.mf_start[r + 1] - self.mf_start[r], self.lm_start[r + 1] - self.lm_start[r]]
    }

    /// FE nodes, particles and multiplier nodes in all.
    pub fn total_nodes(&self) -> [usize; 3] {
        let r = self.ranks();
        [self.fe_start[r], self.mf_start[r], self.lm_start[r]]
    }

    /// FE, particle and multiplier dofs in all.
    pub fn total_dofs(&self) -> [usize; 3] {
        self.total_nodes().map(|n| n * self.dim)
    }

    /// Multiplier nodes owned by each rank.
    pub fn multipliers_per_rank(&self) -> Vec<usize> {
        (0..self.ranks()).map(|r| self.nodes_of(r)[2]).collect()
    }

    /// All rows.
    pub fn global_rows(&self) -> usize {
        self.base[self.ranks()]
    }

    /// This rank's first global row.
    pub fn first(&self) -> usize {
        self.base[self.rank]
    }

    /// This rank's rows.
    pub fn local_rows(&self) -> usize {
        self.base[self.rank + 1] - self.base[self.rank]
    }

    /// The local row of a global row, when this rank owns it.
    #[inline]
    pub fn local(&self, global: usize) -> Option<usize> {
        (global >= self.base[self.rank] && global < self.base[self.rank + 1]).then(|| global - self.base[self.rank])
    }

    /// Global row of component c of FE node `p_new` (partition numbering).
    #[inline]
    pub fn fe(&self, p_new: usize, c: usize) -> usize {
        let r = owner(&self.fe_start, p_new);
        self.base[r] + (p_new - self.fe_start[r]) * self.dim + c
    }

    /// Global row of component c of particle `a_new` (partition numbering).
    #[inline]
    pub fn mf(&self, a_new: usize, c: usize) -> usize {
        let r = owner(&self.mf_start, a_new);
        self.base[r] + (self.fe_start[r + 1] - self.fe_start[r] + a_new - self.mf_start[r]) * self.dim + c
    }

    /// Global row of component c of the multiplier on band node k (its
    /// position in the sorted band node list).
    #[inline]
    pub fn lm(&self, k: usize, c: usize) -> usize {
        let q = self.lm_of_band[k];
        let r = owner(&self.lm_start, q);
        let [nf, nm, _] = self.nodes_of(r);
        self.base[r] + (nf + nm + q - self.lm_start[r]) * self.dim + c
    }

    /// The index of that multiplier dof in the λ space alone (the Schur
    /// complement's numbering).
    #[inline]
    pub fn lm_space(&self, k: usize, c: usize) -> usize {
        self.lm_of_band[k] * self.dim + c
    }

    /// This rank's u rows (FE, then particles): global rows, for the u split.
    pub fn u_rows(&self) -> Range<usize> {
        let [nf, nm, _] = self.nodes_of(self.rank);
        self.first()..self.first() + (nf + nm) * self.dim
    }

    /// This rank's FE rows (they start its u rows).
    pub fn fe_rows(&self) -> Range<usize> {
        let nf = self.nodes_of(self.rank)[0];
        self.first()..self.first() + nf * self.dim
    }

    /// This rank's λ rows: global rows, for the λ split.
    pub fn lm_rows(&self) -> Range<usize> {
        self.u_rows().end..self.base[self.rank + 1]
    }

    /// This rank's first row in the u space alone (the u split's numbering).
    pub fn u_space_first(&self) -> usize {
        (self.fe_start[self.rank] + self.mf_start[self.rank]) * self.dim
    }

    /// Each rank's first row in the u space alone, and the u space's size
    /// last (len ranks + 1).
    pub fn u_space_starts(&self) -> Vec<usize> {
        (0..=self.ranks()).map(|r| (self.fe_start[r] + self.mf_start[r]) * self.dim).collect()
    }

    /// This rank's first row in the λ space alone.
    pub fn lm_space_first(&self) -> usize {
        self.lm_start[self.rank] * self.dim
    }

    /// Each rank's first row in the reduced space of the dual elimination
    /// (solve/eliminate.rs), its size last (len ranks + 1): a rank's u rows
    /// but the FE rows of its multiplier nodes (u_I = π u_II there), its FE
    /// rows first, then its particles.
    pub fn reduced_starts(&self) -> Vec<usize> {
        let mut s = vec![0; self.ranks() + 1];
        for r in 0..self.ranks() {
            let [nf, nm, nl] = self.nodes_of(r);
            s[r + 1] = s[r] + (nf + nm - nl) * self.dim;
        }
        s
    }

    /// The reduced index of global row `g` when it is a particle's (its
    /// rank's particles follow its FE rows that the elimination keeps);
    /// None for an FE or λ row. `starts`: [`BlockLayout::reduced_starts`].
    #[inline]
    pub fn reduced_mf(&self, starts: &[usize], g: usize) -> Option<usize> {
        let r = owner(&self.base, g);
        let [nf, nm, nl] = self.nodes_of(r);
        let off = g - self.base[r];
        (off >= nf * self.dim && off < (nf + nm) * self.dim).then(|| starts[r] + off - nl * self.dim)
    }
}

/// Where a global row of the block system lies: in the u space (FE nodes
/// and particles) or in the λ space, with its index there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Space {
    U(usize),
    Lm(usize),
}

impl BlockLayout {
    /// The u-space or λ-space index of global row `g` (both numberings are
    /// increasing in g within their space).
    #[inline]
    pub fn space(&self, g: usize) -> Space {
        let r = owner(&self.base, g);
        let (off, [nf, nm, _]) = (g - self.base[r], self.nodes_of(r));
        let n_u = (nf + nm) * self.dim;
        if off < n_u {
            Space::U((self.fe_start[r] + self.mf_start[r]) * self.dim + off)
        } else {
            Space::Lm(self.lm_start[r] * self.dim + off - n_u)
        }
    }
}

/// The rank whose range of `start` holds `i`.
#[inline]
fn owner(start: &[usize], i: usize) -> usize {
    start.partition_point(|&s| s <= i) - 1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A partition of n nodes (new = old) with the given counts per rank.
    fn part(counts: &[usize]) -> Partition {
        let n: usize = counts.iter().sum();
        let mut node_start = vec![0];
        let mut node_part = Vec::new();
        for (r, &c) in counts.iter().enumerate() {
            node_start.push(node_start[r] + c);
            node_part.extend(std::iter::repeat_n(r as u32, c));
        }
        Partition {
            parts: counts.len(),
            node_part,
            new_of_old: (0..n as u32).collect(),
            old_of_new: (0..n as u32).collect(),
            node_start,
            edge_cut: 0,
        }
    }

    // Requirement: every dof of the three blocks has exactly one global row,
    // each rank's rows are contiguous and ordered FE | particles | λ.
    #[test]
    fn every_dof_has_one_row_and_each_rank_is_contiguous_fe_mf_lm() {
        let (fe, mf) = (part(&[3, 2]), part(&[1, 4]));
        let band = [1u32, 2, 3, 4];
        let d = 2;
        let l0 = BlockLayout::new(d, 0, 2, Some(&fe), Some(&mf), &band);
        let l1 = BlockLayout::new(d, 1, 2, Some(&fe), Some(&mf), &band);
        assert_eq!(l0.total_nodes(), [5, 5, 4]);
        assert_eq!(l0.multipliers_per_rank(), vec![2, 2]);
        assert_eq!(l0.global_rows(), 28);
        let mut seen = vec![0; 28];
        for l in [&l0, &l1] {
            for c in 0..d {
                for p in 0..5 {
                    seen[l.fe(p, c)] += 1;
                    seen[l.mf(p, c)] += 1;
                }
                for k in 0..4 {
                    seen[l.lm(k, c)] += 1;
                }
            }
        }
        // both ranks number the same way: each dof counted twice
        assert!(seen.iter().all(|&s| s == 2), "{seen:?}");
        assert_eq!(l0.fe_rows(), 0..6);
        assert_eq!(l0.u_rows(), 0..8);
        assert_eq!(l0.lm_rows(), 8..12);
        assert_eq!(l1.first(), 12);
        assert_eq!(l1.u_rows(), 12..24);
        assert_eq!(l1.lm_rows(), 24..28);
        // rank 1's rows: its FE nodes 3, 4, then particles 1..4, then λ on nodes 3, 4
        assert_eq!(l1.fe(3, 0), 12);
        assert_eq!(l1.mf(1, 0), 16);
        assert_eq!(l1.lm(2, 0), 24);
        assert_eq!(l1.local(24), Some(12));
        assert_eq!(l1.local(11), None);
        assert_eq!((l1.u_space_first(), l1.lm_space_first()), (8, 4));
        assert_eq!(l1.lm_space(3, 1), 7);
        // the u and λ spaces: each rank's u rows, then its λ rows, in order
        let (mut u, mut lm) = (Vec::new(), Vec::new());
        for g in 0..28 {
            match l1.space(g) {
                Space::U(j) => u.push(j),
                Space::Lm(j) => lm.push(j),
            }
        }
        assert_eq!((u, lm), ((0..20).collect(), (0..8).collect()));
        assert_eq!((l1.space(12), l1.space(24)), (Space::U(8), Space::Lm(4)));
        for k in 0..4 {
            assert_eq!(l1.space(l1.lm(k, 1)), Space::Lm(l1.lm_space(k, 1)));
        }
        // the reduced space: each rank's u rows less its multiplier nodes'
        // FE rows; a particle's row after its rank's kept FE rows
        let starts = l1.reduced_starts();
        assert_eq!(starts, vec![0, 4, 12]);
        assert_eq!(l1.reduced_mf(&starts, l0.mf(0, 1)), Some(3));
        assert_eq!(l1.reduced_mf(&starts, l1.mf(1, 0)), Some(4));
        assert_eq!(l1.reduced_mf(&starts, l1.mf(4, 1)), Some(11));
        assert_eq!(l1.reduced_mf(&starts, l1.fe(3, 0)), None);
        assert_eq!(l1.reduced_mf(&starts, l1.lm(2, 0)), None);
        // a rank with no multipliers and one with no particles
        let (fe3, mf3) = (part(&[2, 2, 1]), part(&[0, 3, 1]));
        let l = BlockLayout::new(1, 0, 3, Some(&fe3), Some(&mf3), &[2, 3]);
        assert_eq!(l.multipliers_per_rank(), vec![0, 2, 0]);
        let starts = l.reduced_starts();
        assert_eq!(starts, vec![0, 2, 5, 7]);
        assert_eq!((0..3).map(|a| l.reduced_mf(&starts, l.mf(a, 0))).collect::<Vec<_>>(), vec![Some(2), Some(3), Some(4)]);
        assert_eq!(l.reduced_mf(&starts, l.mf(3, 0)), Some(6));
        assert_eq!(l.reduced_mf(&starts, l.fe(4, 0)), None);
    }

    // Requirement: a plain FE problem numbers dof = new·d + component.
    #[test]
    fn a_plain_fe_layout_is_node_interlaced() {
        let fe = part(&[4, 3, 5]);
        let l = BlockLayout::new(3, 2, 3, Some(&fe), None, &[]);
        assert_eq!(l.global_rows(), 36);
        assert_eq!((l.first(), l.local_rows()), (21, 15));
        for p in 0..12 {
            for c in 0..3 {
                assert_eq!(l.fe(p, c), p * 3 + c);
            }
        }
        assert!(l.lm_rows().is_empty());
        assert_eq!(l.total_dofs(), [36, 0, 0]);
    }

    // Requirement: multipliers follow the owner of their FE node, in the
    // order of its new id, even when the partition renumbers the nodes.
    #[test]
    fn multipliers_follow_their_fe_node_owner() {
        let mut fe = part(&[2, 2]);
        // old 0 → new 3, old 3 → new 0
        fe.new_of_old = vec![3, 1, 2, 0];
        fe.old_of_new = vec![3, 1, 2, 0];
        let band = [0u32, 1];
        let l = BlockLayout::new(1, 0, 2, Some(&fe), None, &band);
        // old 1 (new 1, rank 0) is the first multiplier; old 0 (new 3, rank 1) the second
        assert_eq!(l.multipliers_per_rank(), vec![1, 1]);
        assert_eq!(l.lm_space(1, 0), 0);
        assert_eq!(l.lm_space(0, 0), 1);
        assert_eq!(l.lm(1, 0), 2);
        assert_eq!(l.lm(0, 0), 5);
    }
}
