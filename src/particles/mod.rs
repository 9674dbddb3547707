//! The particle cloud χ of Ω_II: positions x_i, dilatations ρ_i, and the
//! k-d tree (kiddo) that finds the particles whose support holds a point.
//!
//! Clouds fill a box region as a regular lattice of spacing δ, a jittered
//! lattice (seeded: runs repeat; each particle's draws its own), a lattice clustered toward a point, or
//! come from a file (`x y [z]` per line). ρ_i = factor × δ (× the local
//! spacing ratio for a clustered cloud). Every rank makes the whole cloud;
//! once partitioned, each keeps the particles it reads ([`Cloud::cut`]).
use std::path::{Path, PathBuf};

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::kept::Kept;

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum ParticleError {
    #[error("particle file {path}: cannot read it ({source}); check `meshfree.file`")]
    Unreadable { path: PathBuf, source: std::io::Error },
    #[error("particle file {path}, line {line}: {msg}")]
    Syntax { path: PathBuf, line: usize, msg: String },
    #[error(
        "particle {index} at {pos:?} lies outside the meshfree region {min:?}..{max:?}; fix the file or `meshfree.min`/`meshfree.max`"
    )]
    Outside { index: usize, pos: [f64; 3], min: [f64; 3], max: [f64; 3] },
    #[error("the meshfree region {min:?}..{max:?} holds no particles; check `meshfree.spacing` or the particle file")]
    Empty { min: [f64; 3], max: [f64; 3] },
    #[error("particles {a} at {pos_a:?} and {b} at {pos_b:?} are {dist:.3e} apart, closer than {MIN_GAP} of their spacing ({min:.3e}): the stiffness would be singular; remove the duplicate (particle file) or check the placement")]
    TooClose { a: usize, b: usize, pos_a: [f64; 3], pos_b: [f64; 3], dist: f64, min: f64 },
}

/// Two particles closer than this fraction of their local spacing are an
/// error (a duplicate makes K_II singular).
pub const MIN_GAP: f64 = 1e-3;

/// How the particles are placed.
#[derive(Clone, Debug, PartialEq)]
pub enum Placement {
    Lattice,
    Jittered {
        amount: f64,
        seed: u64,
    },
    /// A lattice graded toward `center` in every coordinate: the spacing
    /// grows from δ_min at the center to `grading` × δ_min at the box's
    /// far side (mean δ); ρ_i = factor × the local spacing (the largest of
    /// the coordinates).
    Clustered {
        center: [f64; 3],
        grading: f64,
    },
    File(PathBuf),
}

/// Lattice intervals per direction for spacing δ: round(side / δ), at least 1.
pub fn lattice_counts(dim: usize, min: [f64; 3], max: [f64; 3], spacing: f64) -> Vec<usize> {
    (0..dim).map(|k| ((max[k] - min[k]) / spacing).round().max(1.0) as usize).collect()
}

/// The number of particles [`lattice`] places.
pub fn lattice_len(dim: usize, min: [f64; 3], max: [f64; 3], spacing: f64) -> usize {
    lattice_counts(dim, min, max, spacing).iter().map(|n| n + 1).product()
}

/// The lattice of spacing about δ on the box `min..max` (its corners and
/// faces included), x fastest.
pub fn lattice(dim: usize, min: [f64; 3], max: [f64; 3], spacing: f64) -> Vec<[f64; 3]> {
    let n = lattice_counts(dim, min, max, spacing);
    (0..lattice_len(dim, min, max, spacing)).map(|i| lattice_point(dim, min, max, &n, i)).collect()
}

/// Point `i` of the lattice with `n` intervals per direction on the box
/// `min..max` (x fastest), on its own.
pub fn lattice_point(dim: usize, min: [f64; 3], max: [f64; 3], n: &[usize], i: usize) -> [f64; 3] {
    debug_assert!(i < n.iter().map(|k| k + 1).product::<usize>(), "lattice point {i} of {n:?} intervals");
    let idx = [i % (n[0] + 1), (i / (n[0] + 1)) % (n[1] + 1), i / ((n[0] + 1) * (n[1] + 1))];
    let mut x = [0.0; 3];
    for a in 0..dim {
        x[a] = min[a] + (max[a] - min[a]) * idx[a] as f64 / n[a] as f64;
    }
    x
}

/// Point `i` of the jittered lattice (`n` intervals per direction) on its
/// own: the lattice point moved by up to ±amount/2 of the spacing in each
/// coordinate, but along the region's faces only on them. Its offsets are
/// its own draws, a hash of (seed, i, coordinate) (SplitMix64), not a
/// stream's, so any part of the cloud, made alone, is as in the whole.
pub fn jittered_point(dim: usize, min: [f64; 3], max: [f64; 3], n: &[usize], i: usize, amount: f64, seed: u64) -> [f64; 3] {
    let mut x = lattice_point(dim, min, max, n, i);
    for a in 0..dim {
        let h = (max[a] - min[a]) / n[a] as f64;
        if x[a] > min[a] + 1e-12 * h && x[a] < max[a] - 1e-12 * h {
            x[a] += amount * h * (unit_draw(seed, (i * 3 + a) as u64) - 0.5);
        }
    }
    x
}

/// A number in [0, 1) from (seed, counter): SplitMix64's finaliser on
/// their combination, its top 53 bits.
fn unit_draw(seed: u64, counter: u64) -> f64 {
    let mut z = seed.wrapping_add(counter.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The particles, by natural id (their place in the whole cloud). A cloud
/// is whole until [`Cloud::cut`] keeps, on one rank, the particles that rank
/// reads (`Problem::particles_read` says which).
///
/// Every query answers in natural ids, sorted, so the answers do not depend
/// on the tree, and a cut cloud gives the same ones wherever it holds the
/// particles asked for.
pub struct Cloud {
    pub dim: usize,
    pub spacing: f64,
    /// The kept particles' positions and support radii, in natural order.
    pos: Vec<[f64; 3]>,
    rho: Vec<f64>,
    /// What a cut keeps (`None` while whole).
    kept: Option<Kept>,
    /// The particles of the whole cloud.
    total: usize,
    /// The largest support radius of the whole cloud.
    rho_max: f64,
    tree: ImmutableKdTree<f64, 3>,
}

impl Cloud {
    pub fn build(
        dim: usize,
        min: [f64; 3],
        max: [f64; 3],
        spacing: f64,
        factor: f64,
        placement: &Placement,
    ) -> Result<Cloud, ParticleError> {
        let pos = match placement {
            Placement::File(p) => read(p, dim, min, max)?,
            _ => {
                let n = lattice_counts(dim, min, max, spacing);
                let point = |i| match placement {
                    Placement::Jittered { amount, seed } => jittered_point(dim, min, max, &n, i, *amount, *seed),
                    _ => lattice_point(dim, min, max, &n, i),
                };
                (0..lattice_len(dim, min, max, spacing)).map(point).collect()
            }
        };
        if pos.is_empty() {
            return Err(ParticleError::Empty { min, max });
        }
        let (pos, rho) = match placement {
            Placement::Clustered { center, grading } => {
                let mut rho = Vec::with_capacity(pos.len());
                let pos = pos
                    .iter()
                    .map(|x| {
                        let mut y = *x;
                        let mut stretch = 0.0f64;
                        for a in 0..dim {
                            let (c, sl) = grade(x[a], min[a], max[a], center[a], *grading);
                            y[a] = c;
                            stretch = stretch.max(sl);
                        }
                        rho.push(factor * spacing * stretch);
                        y
                    })
                    .collect();
                (pos, rho)
            }
            _ => {
                let n = pos.len();
                (pos, vec![factor * spacing; n])
            }
        };
        let cloud = Cloud::whole(dim, spacing, pos, rho);
        cloud.check_gaps(factor)?;
        Ok(cloud)
    }

    /// A whole cloud of these particles.
    fn whole(dim: usize, spacing: f64, pos: Vec<[f64; 3]>, rho: Vec<f64>) -> Cloud {
        let rho_max = rho.iter().copied().fold(0.0, f64::max);
        let tree = ImmutableKdTree::new_from_slice(&pos);
        Cloud { dim, spacing, total: pos.len(), pos, rho, kept: None, rho_max, tree }
    }

    /// Refuses two particles closer than [`MIN_GAP`] of their local spacing
    /// (ρ / factor).
    fn check_gaps(&self, factor: f64) -> Result<(), ParticleError> {
        let mut near = Vec::new();
        for (a, x) in self.positions().iter().enumerate() {
            let min = MIN_GAP * self.rho[a] / factor;
            self.within(x, min, &mut near);
            if let Some(&b) = near.iter().find(|&&b| b as usize != a) {
                let (b, y) = (b as usize, self.pos[b as usize]);
                let dist = (0..3).map(|k| (x[k] - y[k]).powi(2)).sum::<f64>().sqrt();
                let (a, b) = (a.min(b), a.max(b));
                return Err(ParticleError::TooClose { a, b, pos_a: self.pos[a], pos_b: self.pos[b], dist, min });
            }
        }
        Ok(())
    }

    /// The particles of the whole cloud (natural ids run over 0..len).
    pub fn len(&self) -> usize {
        self.total
    }

    /// The particles kept here (all of them on a whole cloud).
    pub fn kept_len(&self) -> usize {
        self.pos.len()
    }

    /// Whether every particle is kept here (no [`Cloud::cut`]).
    pub fn is_whole(&self) -> bool {
        self.kept.is_none()
    }

    /// The place of particle `i` (natural id) among the kept ones.
    #[inline]
    fn local(&self, i: u32) -> usize {
        match &self.kept {
            None => i as usize,
            Some(k) => k
                .local(i as usize)
                .unwrap_or_else(|| panic!("particle {i} is read on a rank that does not keep it: the cut missed a reader")),
        }
    }

    /// The natural id of the kept particle at place `l`.
    #[inline]
    fn natural(&self, l: usize) -> u32 {
        self.kept.as_ref().map_or(l, |k| k.natural(l)) as u32
    }

    /// Particle i's position (natural id; a cut cloud must keep it).
    #[inline]
    pub fn x(&self, i: u32) -> &[f64; 3] {
        &self.pos[self.local(i)]
    }

    /// Particle i's support radius ρ_i (natural id; a cut cloud must keep it).
    #[inline]
    pub fn rho(&self, i: u32) -> f64 {
        self.rho[self.local(i)]
    }

    /// Every particle's position, by natural id: the whole cloud's only.
    pub fn positions(&self) -> &[[f64; 3]] {
        assert!(self.is_whole(), "all positions are read before the cloud is cut");
        &self.pos
    }

    /// The kept particles' natural ids, in order.
    pub fn kept(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.pos.len()).map(|l| self.natural(l))
    }

    /// The particles `keep` marks (natural ids), with the same ids: what
    /// one rank reads of a whole cloud. The largest support stays the whole
    /// cloud's.
    pub fn cut(&self, keep: &[bool]) -> Cloud {
        let kept = self.marked(keep);
        let (pos, rho) = self.gather(&kept);
        let tree = ImmutableKdTree::new_from_slice(&pos);
        Cloud { dim: self.dim, spacing: self.spacing, pos, rho, kept: Some(kept), total: self.total, rho_max: self.rho_max, tree }
    }

    /// The particles of several clouds (of boxes apart: a placed region's
    /// patches) as one, in order, checked for gaps; the spacing is the
    /// largest.
    pub fn join(parts: Vec<Cloud>, factor: f64) -> Result<Cloud, ParticleError> {
        let dim = parts.first().map_or(2, |c| c.dim);
        let spacing = parts.iter().map(|c| c.spacing).fold(0.0, f64::max);
        let (mut pos, mut rho) = (Vec::new(), Vec::new());
        for c in parts {
            assert!(c.is_whole(), "whole clouds are joined");
            pos.extend(c.pos);
            rho.extend(c.rho);
        }
        let cloud = Cloud::whole(dim, spacing, pos, rho);
        cloud.check_gaps(factor)?;
        Ok(cloud)
    }

    /// The particles `keep` marks, in order, with their supports (a region
    /// placed on a Gmsh mesh drops those no FE cell of Ω_II holds).
    /// The particles are numbered anew, 0.. in order: a new whole cloud.
    pub fn subset(&self, keep: &[bool]) -> Cloud {
        let (pos, rho) = self.gather(&self.marked(keep));
        Cloud::whole(self.dim, self.spacing, pos, rho)
    }

    /// The particles `keep` marks, of a whole cloud.
    fn marked(&self, keep: &[bool]) -> Kept {
        assert!(self.is_whole() && keep.len() == self.total, "a mark per particle of a whole cloud");
        Kept::of_marks(keep)
    }

    /// The positions and support radii of the `kept` particles of a whole
    /// cloud, in order.
    fn gather(&self, kept: &Kept) -> (Vec<[f64; 3]>, Vec<f64>) {
        (kept.ids().iter().map(|&i| self.pos[i as usize]).collect(), kept.ids().iter().map(|&i| self.rho[i as usize]).collect())
    }

    /// Whether the whole cloud has no particle.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// Particles within distance r of x (|x − x_i| < r), sorted, into `out`.
    pub fn within(&self, x: &[f64; 3], r: f64, out: &mut Vec<u32>) {
        out.clear();
        out.extend(
            self.tree
                .within_unsorted::<SquaredEuclidean>(x, r * r)
                .iter()
                .filter(|nb| nb.distance < r * r)
                .map(|nb| self.natural(nb.item as usize)),
        );
        out.sort_unstable();
    }

    /// Particles whose support may meet the ball (`center`, `r`): those
    /// within r + ρ_max of its center (a superset), sorted, into `out`.
    pub fn reaching(&self, center: &[f64; 3], r: f64, out: &mut Vec<u32>) {
        self.within(center, r + self.rho_max, out);
    }

    /// The particle nearest x; of particles equally near (a lattice cell's
    /// centre is as far from all its corners), the lowest id. The choice
    /// owns things across ranks (error cells, the J grids' cells, probes,
    /// the auxiliary spaces' nodes), so it must not depend on how a tree
    /// visits its points. A whole cloud's only: a cut cloud answers
    /// [`Cloud::nearest_within`].
    pub fn nearest(&self, x: &[f64; 3]) -> u32 {
        assert!(self.is_whole(), "a cut cloud answers Cloud::nearest_within");
        self.nearest_kept(x).0
    }

    /// The kept particle nearest x and its squared distance (ties: the
    /// lowest id).
    fn nearest_kept(&self, x: &[f64; 3]) -> (u32, f64) {
        let best = self.tree.nearest_one::<SquaredEuclidean>(x);
        // (a little beyond: the tree prunes by distances summed in another
        // order, which may exceed a tied point's own by an ulp; the minimum
        // below keeps the exact ties only)
        self.tree
            .within_unsorted::<SquaredEuclidean>(x, best.distance * (1.0 + 1e-12))
            .iter()
            .map(|nb| (nb.distance, self.natural(nb.item as usize)))
            .chain([(best.distance, self.natural(best.item as usize))])
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))
            .map(|(d2, i)| (i, d2))
            .expect("the nearest particle is among them")
    }

    /// The particle nearest x if it is no farther than `d` from x, on a
    /// whole or a cut cloud. On a cut cloud that keeps every particle within
    /// 2d of a rank's own particles, "the nearest particle is this rank's
    /// own" is answered exactly for every x with a particle within d: if
    /// the nearest p is own it is kept and nothing nearer is missing; if a
    /// kept own p lies within d while a missing q is nearer, q lies within
    /// 2d of p, so it is kept. (A point that some particle's support holds
    /// has one within ρ_max.)
    pub fn nearest_within(&self, x: &[f64; 3], d: f64) -> Option<u32> {
        let (i, d2) = self.nearest_kept(x);
        (d2 <= d * d).then_some(i)
    }

    /// The largest support radius.
    pub fn rho_max(&self) -> f64 {
        self.rho_max
    }

    /// Particles whose support holds x (|x − x_i| < ρ_i), sorted, into `out`.
    pub fn near(&self, x: &[f64; 3], out: &mut Vec<u32>) {
        out.clear();
        for nb in self.tree.within_unsorted::<SquaredEuclidean>(x, self.rho_max * self.rho_max) {
            let l = nb.item as usize;
            if nb.distance < self.rho[l] * self.rho[l] {
                out.push(self.natural(l));
            }
        }
        out.sort_unstable();
    }
}

/// The graded coordinate of lattice coordinate `x` in [lo, hi], clustered
/// toward `c`, and the local spacing ratio ds/dx. On each side of c,
/// t ∈ [0, 1] maps to t (1 + a t) / (1 + a) with a = (g − 1)/2: the spacing
/// ratio is 1/(1 + a) at c and (1 + 2a)/(1 + a) at t = 1, g apart. The
/// ends and c stay in place.
fn grade(x: f64, lo: f64, hi: f64, c: f64, g: f64) -> (f64, f64) {
    let a = (g - 1.0) / 2.0;
    let side = if x >= c { hi - c } else { c - lo };
    if side <= 0.0 {
        return (x, 1.0);
    }
    let t = ((x - c) / side).abs();
    let s = t * (1.0 + a * t) / (1.0 + a);
    (c + (x - c).signum() * s * side, (1.0 + 2.0 * a * t) / (1.0 + a))
}

fn read(path: &Path, dim: usize, min: [f64; 3], max: [f64; 3]) -> Result<Vec<[f64; 3]>, ParticleError> {
    let text = std::fs::read_to_string(path).map_err(|source| ParticleError::Unreadable { path: path.to_path_buf(), source })?;
    let mut pos = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let v: Result<Vec<f64>, _> =
            l.split(|c: char| c == ',' || c.is_whitespace()).filter(|t| !t.is_empty()).map(|t| t.parse::<f64>()).collect();
        let v = v.map_err(|_| ParticleError::Syntax {
            path: path.to_path_buf(),
            line: i + 1,
            msg: format!("expected {dim} numbers, found `{l}`"),
        })?;
        if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
            return Err(ParticleError::Syntax {
                path: path.to_path_buf(),
                line: i + 1,
                msg: format!("coordinate {bad} is not a finite number"),
            });
        }
        if v.len() != dim {
            return Err(ParticleError::Syntax {
                path: path.to_path_buf(),
                line: i + 1,
                msg: format!("expected {dim} numbers, found {}", v.len()),
            });
        }
        let mut x = [0.0; 3];
        x[..dim].copy_from_slice(&v);
        let tol = 1e-12 * (0..dim).map(|k| max[k] - min[k]).fold(0.0, f64::max);
        if (0..dim).any(|k| x[k] < min[k] - tol || x[k] > max[k] + tol) {
            return Err(ParticleError::Outside { index: pos.len(), pos: x, min, max });
        }
        pos.push(x);
    }
    Ok(pos)
}
