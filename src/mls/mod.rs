//! Moving Least Squares shape functions φ_i (Ω_II), after method.md §2.
//!
//! With the basis shifted and scaled about the evaluation point x̄ (held fixed
//! while differentiating), p_i = p((x_i − x̄)/s) and p(x̄) = p(0) = e_1:
//!
//!   A = Σ_i w_i p_i p_iᵀ,  γ = A⁻¹ p(x̄),  φ_i = w_i p_iᵀ γ,
//!   ∂_k γ = A⁻¹ (∂_k p − (∂_k A) γ),  ∂_k A = Σ_j ∂_k w_j p_j p_jᵀ,
//!   ∂_k φ_i = ∂_k w_i p_iᵀ γ + w_i p_iᵀ ∂_k γ
//!
//! (the paper's eq. (27) misprints pᵀ(x_i) for p(x)ᵀ). A is factorised with
//! faer's Cholesky at every evaluation point and its 1-norm condition is
//! checked: a singular or ill-conditioned A is an error naming the point, the
//! neighbour count and rcond — never a silent inverse.
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{MatMut, MatRef, Par};

/// Kernel w(r), r = distance / ρ, compactly supported on [0, 1].
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Weight {
    Cubic,
    Quartic,
    Wendland,
}

impl Weight {
    /// (w(r), w'(r)); zero outside the support.
    #[inline]
    pub fn eval(self, r: f64) -> (f64, f64) {
        if r >= 1.0 {
            return (0.0, 0.0);
        }
        match self {
            Weight::Cubic if r <= 0.5 => (2.0 / 3.0 - 4.0 * r * r + 4.0 * r * r * r, -8.0 * r + 12.0 * r * r),
            Weight::Cubic => (4.0 / 3.0 - 4.0 * r + 4.0 * r * r - 4.0 / 3.0 * r * r * r, -4.0 + 8.0 * r - 4.0 * r * r),
            Weight::Quartic => (1.0 - 6.0 * r * r + 8.0 * r.powi(3) - 3.0 * r.powi(4), -12.0 * r + 24.0 * r * r - 12.0 * r.powi(3)),
            Weight::Wendland => ((1.0 - r).powi(4) * (4.0 * r + 1.0), -20.0 * r * (1.0 - r).powi(3)),
        }
    }
}

/// Polynomial degree of the basis.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Basis {
    Linear,
    Quadratic,
}

impl Basis {
    pub fn size(self, dim: usize) -> usize {
        match (self, dim) {
            (Basis::Linear, d) => d + 1,
            (Basis::Quadratic, 2) => 6,
            (Basis::Quadratic, _) => 10,
        }
    }

    /// p(y) into `out` (length `size`).
    #[inline]
    fn eval(self, dim: usize, y: &[f64; 3], out: &mut [f64]) {
        out[0] = 1.0;
        out[1..=dim].copy_from_slice(&y[..dim]);
        if self == Basis::Quadratic {
            let mut k = dim + 1;
            for a in 0..dim {
                for b in a..dim {
                    out[k] = y[a] * y[b];
                    k += 1;
                }
            }
        }
    }
}

/// One particle seen from the evaluation point: its position, dilatation and
/// the (possibly crack-modified) distance with its gradient in x.
#[derive(Clone, Copy, Debug)]
pub struct Neighbour {
    pub index: u32,
    pub pos: [f64; 3],
    pub rho: f64,
    pub dist: f64,
    pub grad_dist: [f64; 3],
}

#[derive(Debug, Clone, thiserror::Error, strum::IntoStaticStr)]
pub enum MlsError {
    #[error("MLS moment matrix is singular at {point:?}: {neighbours} particle(s) in its support, rcond {rcond:.1e} (needs {needed} not on one line/plane and rcond ≥ {min_rcond:.0e}); raise `meshfree.dilatation` (the support radius factor)")]
    SingularMoment { point: [f64; 3], neighbours: usize, rcond: f64, needed: usize, min_rcond: f64 },
}

/// The approximation: dimension, kernel, basis and the conditioning floor.
#[derive(Clone, Copy, Debug)]
pub struct Mls {
    pub dim: usize,
    pub weight: Weight,
    pub basis: Basis,
    pub min_rcond: f64,
}

/// Shape functions and gradients at one point, in the neighbours' order;
/// reused from point to point: no allocation once warm (faer factorises in
/// place on stack arrays, with its scratch memory kept here).
#[derive(Default)]
pub struct Shape {
    pub phi: Vec<f64>,
    pub dphi: Vec<[f64; 3]>,
    p: Vec<f64>,
    w: Vec<f64>,
    dw: Vec<[f64; 3]>,
    scratch: Option<MemBuffer>,
}

impl Mls {
    /// φ_i(x) and ∇φ_i(x) for the given neighbours of x.
    pub fn shape(&self, x: &[f64; 3], nbrs: &[Neighbour], out: &mut Shape) -> Result<(), MlsError> {
        let d = self.dim;
        let m = self.basis.size(d);
        let n = nbrs.len();
        out.phi.resize(n, 0.0);
        out.dphi.resize(n, [0.0; 3]);
        out.p.resize(n * m, 0.0);
        out.w.resize(n, 0.0);
        out.dw.resize(n, [0.0; 3]);
        let singular = |rcond: f64| MlsError::SingularMoment { point: *x, neighbours: n, rcond, needed: m, min_rcond: self.min_rcond };
        if n < m {
            return Err(singular(0.0));
        }
        let s = nbrs.iter().map(|b| b.rho).sum::<f64>() / n as f64;
        let (a, da) = self.moments(x, nbrs, s, out);
        let invb = self.checked_inverse(x, n, &a, out)?;
        let inv = |r: usize, c: usize| invb[c * m + r];
        // γ = A⁻¹ e_1; ∂_k γ = A⁻¹ (e_{1+k}/s − ∂_k A γ)
        let mut gamma = [0.0; 10];
        for r in 0..m {
            gamma[r] = inv(r, 0);
        }
        let mut dgamma = [[0.0; 10]; 3];
        for k in 0..d {
            let mut rhs = [0.0; 10];
            for r in 0..m {
                rhs[r] = -(0..m).map(|c| da[k][r * m + c] * gamma[c]).sum::<f64>();
            }
            rhs[1 + k] += 1.0 / s;
            for r in 0..m {
                dgamma[k][r] = (0..m).map(|c| inv(r, c) * rhs[c]).sum();
            }
        }
        for i in 0..n {
            let pi = &out.p[i * m..(i + 1) * m];
            let pg: f64 = (0..m).map(|r| pi[r] * gamma[r]).sum();
            out.phi[i] = out.w[i] * pg;
            let mut g = [0.0; 3];
            for k in 0..d {
                let pdg: f64 = (0..m).map(|r| pi[r] * dgamma[k][r]).sum();
                g[k] = out.dw[i][k] * pg + out.w[i] * pdg;
            }
            out.dphi[i] = g;
        }
        Ok(())
    }

    /// φ_i(x) alone, into `out.phi` (`out.dphi` is left as it was): the
    /// moments without their gradients, for integrals of φ (R). The same
    /// arithmetic as [`Mls::shape`]'s φ, so the values are the same bits.
    pub fn values(&self, x: &[f64; 3], nbrs: &[Neighbour], out: &mut Shape) -> Result<(), MlsError> {
        let d = self.dim;
        let m = self.basis.size(d);
        let n = nbrs.len();
        out.phi.resize(n, 0.0);
        out.p.resize(n * m, 0.0);
        out.w.resize(n, 0.0);
        let singular = |rcond: f64| MlsError::SingularMoment { point: *x, neighbours: n, rcond, needed: m, min_rcond: self.min_rcond };
        if n < m {
            return Err(singular(0.0));
        }
        let s = nbrs.iter().map(|b| b.rho).sum::<f64>() / n as f64;
        let mut a = [0.0; 100];
        for (i, nb) in nbrs.iter().enumerate() {
            let mut y = [0.0; 3];
            for k in 0..d {
                y[k] = (nb.pos[k] - x[k]) / s;
            }
            let pi = &mut out.p[i * m..(i + 1) * m];
            self.basis.eval(d, &y, pi);
            let w = self.weight.eval(nb.dist / nb.rho).0;
            out.w[i] = w;
            for r in 0..m {
                for c in r..m {
                    a[r * m + c] += w * (pi[r] * pi[c]);
                }
            }
        }
        for r in 0..m {
            for c in 0..r {
                a[r * m + c] = a[c * m + r];
            }
        }
        let invb = self.checked_inverse(x, n, &a, out)?;
        let inv = |r: usize, c: usize| invb[c * m + r];
        let mut gamma = [0.0; 10];
        for r in 0..m {
            gamma[r] = inv(r, 0);
        }
        for i in 0..n {
            let pi = &out.p[i * m..(i + 1) * m];
            let pg: f64 = (0..m).map(|r| pi[r] * gamma[r]).sum();
            out.phi[i] = out.w[i] * pg;
        }
        Ok(())
    }

    /// A⁻¹ of the moment matrix `a` at x (n neighbours), refused when the
    /// factorisation fails or its 1-norm rcond is below `min_rcond`.
    fn checked_inverse(&self, x: &[f64; 3], n: usize, a: &[f64; 100], out: &mut Shape) -> Result<[f64; 100], MlsError> {
        let m = self.basis.size(self.dim);
        let singular = |rcond: f64| MlsError::SingularMoment { point: *x, neighbours: n, rcond, needed: m, min_rcond: self.min_rcond };
        let invb = inverse(a, m, out).ok_or_else(|| singular(0.0))?;
        let norm1 = |f: &dyn Fn(usize, usize) -> f64| (0..m).map(|c| (0..m).map(|r| f(r, c).abs()).sum::<f64>()).fold(0.0, f64::max);
        let rcond = 1.0 / (norm1(&|r, c| a[r * m + c]) * norm1(&|r, c| invb[c * m + r]));
        if rcond.is_nan() || rcond < self.min_rcond {
            return Err(singular(rcond));
        }
        Ok(invb)
    }

    /// The moment matrix A and its gradient ∂_k A at x (m × m, column-major,
    /// symmetric), with the shifted and scaled basis p_i and the weights w_i,
    /// ∇w_i of the neighbours left in `out`.
    #[inline(always)]
    fn moments(&self, x: &[f64; 3], nbrs: &[Neighbour], s: f64, out: &mut Shape) -> ([f64; 100], [[f64; 100]; 3]) {
        let d = self.dim;
        let m = self.basis.size(d);
        let mut a = [0.0; 100];
        let mut da = [[0.0; 100]; 3];
        for (i, nb) in nbrs.iter().enumerate() {
            let mut y = [0.0; 3];
            for k in 0..d {
                y[k] = (nb.pos[k] - x[k]) / s;
            }
            let pi = &mut out.p[i * m..(i + 1) * m];
            self.basis.eval(d, &y, pi);
            let (w, dwdr) = self.weight.eval(nb.dist / nb.rho);
            out.w[i] = w;
            for k in 0..d {
                out.dw[i][k] = dwdr / nb.rho * nb.grad_dist[k];
            }
            for r in 0..m {
                for c in r..m {
                    let pp = pi[r] * pi[c];
                    a[r * m + c] += w * pp;
                    for k in 0..d {
                        da[k][r * m + c] += out.dw[i][k] * pp;
                    }
                }
            }
        }
        for r in 0..m {
            for c in 0..r {
                a[r * m + c] = a[c * m + r];
                for k in 0..d {
                    da[k][r * m + c] = da[k][c * m + r];
                }
            }
        }
        (a, da)
    }
}

/// A⁻¹ of the m × m SPD moment matrix (column-major, both halves): faer's
/// Cholesky in place, then A⁻¹ = L⁻ᵀ L⁻¹ (lower half, mirrored). None when
/// the factorisation fails.
#[inline(always)]
fn inverse(a: &[f64; 100], m: usize, out: &mut Shape) -> Option<[f64; 100]> {
    let scratch = out.scratch.get_or_insert_with(|| {
        MemBuffer::new(
            llt::factor::cholesky_in_place_scratch::<f64>(10, Par::Seq, Default::default())
                .or(llt::inverse::inverse_scratch::<f64>(10, Par::Seq)),
        )
    });
    let stack = MemStack::new(scratch);
    let mut l = [0.0; 100];
    l[..m * m].copy_from_slice(&a[..m * m]);
    let lm = MatMut::from_column_major_slice_mut(&mut l[..m * m], m, m);
    let reg = llt::factor::LltRegularization { dynamic_regularization_delta: 0.0, dynamic_regularization_epsilon: 0.0 };
    llt::factor::cholesky_in_place(lm, reg, Par::Seq, stack, Default::default()).ok()?;
    let mut invb = [0.0; 100];
    llt::inverse::inverse(
        MatMut::from_column_major_slice_mut(&mut invb[..m * m], m, m),
        MatRef::from_column_major_slice(&l[..m * m], m, m),
        Par::Seq,
        stack,
    );
    for c in 0..m {
        for r in 0..c {
            invb[c * m + r] = invb[r * m + c];
        }
    }
    Some(invb)
}

/// Euclidean distance from particle x_i to x and its gradient in x.
#[inline]
pub fn euclidean(x: &[f64; 3], xi: &[f64; 3]) -> (f64, [f64; 3]) {
    let v = [x[0] - xi[0], x[1] - xi[1], x[2] - xi[2]];
    let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if r == 0.0 {
        (0.0, [0.0; 3])
    } else {
        (r, [v[0] / r, v[1] / r, v[2] / r])
    }
}
