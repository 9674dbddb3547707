//! P1 Lagrange elasticity on simplices (Ω_I): element stiffness K_e, loads,
//! strains and stresses. Vector fields are interlaced: dof = node·d + component.
//!
//! With λ_a the barycentric coordinates (basis ψ_a) and constant gradients:
//!
//!   K_e[(a,i),(b,j)] = |T| ( λ ∂_iψ_a ∂_jψ_b + μ (δ_ij ∇ψ_a·∇ψ_b + ∂_jψ_a ∂_iψ_b) )
//!
//! λ is the effective Lamé constant (plane stress: 2λμ/(λ+2μ)).
pub mod post;
pub mod quadrature;

pub use crate::material::Material;

/// A weight function of position (the energy weights α_I, α_II).
pub type Weight<'a> = dyn Fn(&[f64; 3]) -> f64 + 'a;
/// An energy weight in cell c at barycentric coordinates l: `w(c, l)`.
pub type CellWeight<'a> = dyn Fn(usize, &[f64]) -> f64 + 'a;
/// An energy weight both ways: in a cell, and at a point.
pub type Weights<'a> = (&'a CellWeight<'a>, &'a Weight<'a>);

/// Gradients of the barycentric basis of a simplex and its measure.
/// Returns `None` for a degenerate cell.
#[inline]
pub fn p1_gradients(dim: usize, x: &[[f64; 3]; 4], grads: &mut [[f64; 3]; 4]) -> Option<f64> {
    if dim == 2 {
        let (a, b) = ([x[1][0] - x[0][0], x[1][1] - x[0][1]], [x[2][0] - x[0][0], x[2][1] - x[0][1]]);
        let det = a[0] * b[1] - a[1] * b[0];
        if det.abs() <= f64::MIN_POSITIVE * 1e10 {
            return None;
        }
        let inv = 1.0 / det;
        // J = [a b] (columns); ∇ψ_1 = row 0 of J⁻¹, ∇ψ_2 = row 1.
        grads[1] = [b[1] * inv, -b[0] * inv, 0.0];
        grads[2] = [-a[1] * inv, a[0] * inv, 0.0];
        grads[0] = [-grads[1][0] - grads[2][0], -grads[1][1] - grads[2][1], 0.0];
        Some(0.5 * det.abs())
    } else {
        let e = |k: usize| [x[k][0] - x[0][0], x[k][1] - x[0][1], x[k][2] - x[0][2]];
        let (a, b, c) = (e(1), e(2), e(3));
        let bc = crate::mesh::cross(b, c);
        let det = crate::mesh::dot(a, bc);
        if det.abs() <= f64::MIN_POSITIVE * 1e10 {
            return None;
        }
        let inv = 1.0 / det;
        let ca = crate::mesh::cross(c, a);
        let ab = crate::mesh::cross(a, b);
        // Rows of J⁻¹ are (b×c, c×a, a×b)/det.
        for k in 0..3 {
            grads[1][k] = bc[k] * inv;
            grads[2][k] = ca[k] * inv;
            grads[3][k] = ab[k] * inv;
            grads[0][k] = -(grads[1][k] + grads[2][k] + grads[3][k]);
        }
        Some(det.abs() / 6.0)
    }
}

/// The element stiffness, row-major ((d+1)d)², interlaced. Returns the
/// measure, `None` if degenerate.
#[inline]
pub fn p1_stiffness(dim: usize, m: &Material, x: &[[f64; 3]; 4], ke: &mut [f64]) -> Option<f64> {
    let mut g = [[0.0; 3]; 4];
    let vol = p1_gradients(dim, x, &mut g)?;
    match dim {
        2 => p1_stiffness_d::<2>(m, &g, vol, ke),
        _ => p1_stiffness_d::<3>(m, &g, vol, ke),
    }
    Some(vol)
}

#[inline(always)]
fn p1_stiffness_d<const D: usize>(m: &Material, g: &[[f64; 3]; 4], vol: f64, ke: &mut [f64]) {
    let nd = (D + 1) * D;
    for a in 0..=D {
        p1_stiffness_rows::<D>(m, g, vol, a, &mut ke[a * D * nd..(a + 1) * D * nd]);
    }
}

/// The d rows of K_e that belong to node `a` (row-major d × (d+1)d), from
/// the gradients and measure of the cell, by the shared elasticity kernel.
#[inline(always)]
pub fn p1_stiffness_rows<const D: usize>(m: &Material, g: &[[f64; 3]; 4], vol: f64, a: usize, out: &mut [f64]) {
    let nd = (D + 1) * D;
    let (lam, mu) = (m.lambda_eff() * vol, m.mu * vol);
    let out = &mut out[..D * nd];
    for b in 0..=D {
        crate::material::elastic_block::<D>(lam, mu, &g[a], &g[b], |i, j, v| out[i * nd + b * D + j] = v);
    }
}

/// Constant displacement gradient of a P1 field on a cell: G_ij = Σ_a u_a,i ∂_jψ_a.
pub fn p1_displacement_gradient(dim: usize, grads: &[[f64; 3]; 4], u: &[[f64; 3]; 4]) -> [[f64; 3]; 3] {
    let mut gr = [[0.0; 3]; 3];
    for a in 0..=dim {
        for i in 0..dim {
            for j in 0..dim {
                gr[i][j] += u[a][i] * grads[a][j];
            }
        }
    }
    gr
}

/// Von Mises equivalent stress.
pub fn von_mises(s: &[[f64; 3]; 3]) -> f64 {
    let d = |a: f64, b: f64| (a - b) * (a - b);
    (0.5 * (d(s[0][0], s[1][1]) + d(s[1][1], s[2][2]) + d(s[2][2], s[0][0]))
        + 3.0 * (s[0][1] * s[0][1] + s[1][2] * s[1][2] + s[0][2] * s[0][2]))
        .sqrt()
}
