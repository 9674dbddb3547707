//! Stress intensity factors and J at the tips of 2D cracks, by the domain
//! form of the interaction integral (method.md §7; Moran & Shih 1987, Yau,
//! Wang & Corten 1980).
//!
//! In the tip's frame (x₁ along the crack's extension, x₂ normal to it) and
//! with a weight q that is 1 near the tip and 0 on the circle r = R:
//!
//!   J = ∫_A (σ_ij ∂u_i/∂x₁ − W δ_1j) ∂q/∂x_j dA,                W = ½ σ_ij ε_ij,
//!   I = ∫_A (σ_ij ∂u_i^aux/∂x₁ + σ_ij^aux ∂u_i/∂x₁ − σ_ik ε_ik^aux δ_1j) ∂q/∂x_j dA,
//!
//! with the auxiliary Williams field of unit K_I (then K_I = E' I / 2) or of
//! unit K_II (K_II = E' I / 2). The integrals run over a grid of Gauss
//! points in the tip's frame whose cell edges hold the crack faces, with the
//! MLS field, inside the disk r < R that lies in the region where α_II = 1
//! (the meshfree core: no FE field shares the energy there). R is shown at three sizes, 0.4, 0.6 and
//! 0.8 of the largest such disk: the integral does not depend on it, which
//! the report shows. The figures reported are the largest domain's.
use serde::{Deserialize, Serialize};

use crate::efg::Workspace;
pub use crate::exact::williams;
use crate::parallel::Ctx;
use crate::problem::{Glue, MfDomain};

/// The domain sizes, as fractions of the largest disk in the core.
pub const DOMAINS: [f64; 3] = [0.4, 0.6, 0.8];

/// What one domain gives.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct Domain {
    pub radius: f64,
    #[serde(rename = "K_I")]
    pub k_i: f64,
    #[serde(rename = "K_II")]
    pub k_ii: f64,
    #[serde(rename = "J")]
    pub j: f64,
}

/// The fracture figures of one crack tip.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Tip {
    pub crack: usize,
    pub position: [f64; 3],
    /// The unit direction the crack extends in at this tip.
    pub direction: [f64; 3],
    #[serde(rename = "K_I")]
    pub k_i: f64,
    #[serde(rename = "K_II")]
    pub k_ii: f64,
    /// 3D fronts only (not computed yet: None).
    #[serde(rename = "K_III")]
    pub k_iii: Option<f64>,
    #[serde(rename = "J")]
    pub j: f64,
    /// (K_I² + K_II²)/E': equal to J for a consistent field.
    #[serde(rename = "J_from_K")]
    pub j_from_k: f64,
    /// The three domains, smallest first; the figures above are the last's.
    pub domains: Vec<Domain>,
}

/// The fracture figures of a run.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Fracture {
    pub tips: Vec<Tip>,
    /// Crack growth (`[growth]`): every step's tips, the first step's first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub steps: Vec<crate::growth::Step>,
    /// Crack growth: each crack's polyline at the end.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub paths: Vec<Vec<[f64; 2]>>,
}

/// σ of a 2D displacement gradient (in-plane): λ tr ε I + 2μ ε.
fn stress(lam: f64, mu: f64, g: &[[f64; 2]; 2]) -> [[f64; 2]; 2] {
    let tr = g[0][0] + g[1][1];
    let mut s = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            s[i][j] = mu * (g[i][j] + g[j][i]) + if i == j { lam * tr } else { 0.0 };
        }
    }
    s
}

/// The interaction integrand with the auxiliary field (ga, sa) at a point.
fn interaction(s: &[[f64; 2]; 2], g: &[[f64; 2]; 2], sa: &[[f64; 2]; 2], ga: &[[f64; 2]; 2], dq: &[f64; 2]) -> f64 {
    let ea = |i: usize, k: usize| 0.5 * (ga[i][k] + ga[k][i]);
    let w: f64 = (0..2).flat_map(|i| (0..2).map(move |k| (i, k))).map(|(i, k)| s[i][k] * ea(i, k)).sum();
    (0..2).map(|j| ((0..2).map(|i| s[i][j] * ga[i][0] + sa[i][j] * g[i][0]).sum::<f64>() - if j == 0 { w } else { 0.0 }) * dq[j]).sum()
}

/// The J integrand at a point.
fn j_integrand(s: &[[f64; 2]; 2], g: &[[f64; 2]; 2], dq: &[f64; 2]) -> f64 {
    let w: f64 = 0.5 * (0..2).flat_map(|i| (0..2).map(move |k| (i, k))).map(|(i, k)| s[i][k] * 0.5 * (g[i][k] + g[k][i])).sum::<f64>();
    (0..2).map(|j| ((0..2).map(|i| s[i][j] * g[i][0]).sum::<f64>() - if j == 0 { w } else { 0.0 }) * dq[j]).sum()
}

/// The radius of the largest disk around `tip` inside the meshfree box
/// and, in a coupled problem, inside the core (α_II = 1 at every Gauss point).
fn largest_disk(ctx: &Ctx, mf: &MfDomain, glue: Option<&Glue>, tip: &[f64; 3]) -> f64 {
    let d = |x: &[f64; 3]| (x[0] - tip[0]).hypot(x[1] - tip[1]);
    let mut r = (0..2).map(|k| (tip[k] - mf.spec.min[k]).min(mf.spec.max[k] - tip[k])).fold(f64::INFINITY, f64::min);
    if let Some(g) = glue {
        let mut pts = Vec::new();
        for c in (0..mf.bg.n_cells()).filter(|c| c % ctx.size == ctx.rank) {
            mf.bg.volume_points(c, &mut pts);
            for (x, _) in &pts {
                if d(x) < r && g.alpha_ii(x) < 1.0 - 1e-12 {
                    r = d(x);
                }
            }
        }
    }
    -ctx.max(-r)
}

/// The integration grid over [−R, R]² in the tip's frame: cells per side
/// (even, so that the crack faces x₂ = 0 are cell edges: the integrand is
/// smooth inside every cell) and Gauss points per direction.
const GRID: usize = 32;
const GAUSS: usize = 4;

/// ∇q in the tip's frame for the domain of radius R: q = 1 for r ≤ R/2,
/// then the C¹ step 1 − 3t² + 2t³ (t = 2r/R − 1) to 0 at r = R. ∇q vanishes
/// near the tip, so the r^(−1/2) stresses there do not enter the integral.
fn q_gradient(x1: f64, x2: f64, r: f64, big_r: f64) -> [f64; 2] {
    if r <= 0.5 * big_r || r >= big_r {
        return [0.0; 2];
    }
    let t = (r - 0.5 * big_r) / (0.5 * big_r);
    let dqdr = 6.0 * t * (t - 1.0) / (0.5 * big_r);
    [dqdr * x1 / r, dqdr * x2 / r]
}

/// The MLS field's gradient and stress in the tip's frame, and both
/// auxiliary fields', at one point.
struct Fields {
    g: [[f64; 2]; 2],
    s: [[f64; 2]; 2],
    g1: [[f64; 2]; 2],
    s1: [[f64; 2]; 2],
    g2: [[f64; 2]; 2],
    s2: [[f64; 2]; 2],
}

impl Fields {
    fn at(gg: &[[f64; 3]; 3], e1: &[f64; 3], lam: f64, mu: f64, kappa: f64, x1: f64, x2: f64) -> Fields {
        // the gradient in the tip's frame: Q G Qᵀ, Q's rows e1, e2
        let q = [[e1[0], e1[1]], [-e1[1], e1[0]]];
        let mut g = [[0.0; 2]; 2];
        for a in 0..2 {
            for b in 0..2 {
                g[a][b] = (0..2).flat_map(|i| (0..2).map(move |j| (i, j))).map(|(i, j)| q[a][i] * gg[i][j] * q[b][j]).sum();
            }
        }
        let (_, g1) = williams(1.0, 0.0, mu, kappa, x1, x2);
        let (_, g2) = williams(0.0, 1.0, mu, kappa, x1, x2);
        Fields { s: stress(lam, mu, &g), g, s1: stress(lam, mu, &g1), g1, s2: stress(lam, mu, &g2), g2 }
    }
}

/// Whether a meshfree region has a 2D crack tip (the fracture figures run
/// only then).
pub fn applies(mf: &MfDomain) -> bool {
    mf.spec.dim == 2 && mf.cracks.list.iter().any(|c| !c.tip_frames().is_empty())
}

/// K_I, K_II and J at every tip of the 2D cracks of Ω_II (collective), in
/// the material at the tip; a domain that reaches another material is an
/// error.
pub fn tips(ctx: &Ctx, mf: &MfDomain, glue: Option<&Glue>, coef: impl Fn(u32) -> [f64; 3] + Copy) -> Result<Fracture, crate::Error> {
    let (efg, mut ws) = (mf.efg(), Workspace::default());
    let (gp, gw) = crate::fe::quadrature::gauss_legendre(GAUSS);
    let mut out = Vec::new();
    for (index, crack) in mf.cracks.list.iter().enumerate() {
        for (tip, e1) in crack.tip_frames() {
            let m = *mf.materials.at(&tip, 2);
            let (lam, mu) = (m.lambda_eff(), m.mu);
            let (kappa, e_prime) = if m.plane_stress {
                ((3.0 - m.poisson) / (1.0 + m.poisson), m.young)
            } else {
                (3.0 - 4.0 * m.poisson, m.young / (1.0 - m.poisson * m.poisson))
            };
            let mut mixed = 0.0;
            let big = largest_disk(ctx, mf, glue, &tip);
            let radii = DOMAINS.map(|f| f * big);
            let (rmax, h) = (radii[2], 2.0 * radii[2] / GRID as f64);
            // per domain: I (mode I aux), I (mode II aux), J
            let mut sums = [0.0; 9];
            for cell in (0..GRID * GRID).filter(|c| c % ctx.size == ctx.rank) {
                let (ci, cj) = ((cell % GRID) as f64, (cell / GRID) as f64);
                for (a, wa) in gp.iter().zip(&gw) {
                    for (b, wb) in gp.iter().zip(&gw) {
                        let (x1, x2) = (-rmax + h * (ci + a), -rmax + h * (cj + b));
                        let r = x1.hypot(x2);
                        if r >= rmax || r <= 0.5 * radii[0] {
                            continue;
                        }
                        let x = [tip[0] + x1 * e1[0] - x2 * e1[1], tip[1] + x1 * e1[1] + x2 * e1[0], 0.0];
                        if !mf.materials.zones.is_empty() && *mf.materials.at(&x, 2) != m {
                            mixed = 1.0;
                        }
                        let (_, gg) = efg.evaluate(&x, coef, &mut ws)?;
                        let p = Fields::at(&gg, &e1, lam, mu, kappa, x1, x2);
                        for (k, &rr) in radii.iter().enumerate() {
                            let dq = q_gradient(x1, x2, r, rr);
                            if dq == [0.0; 2] {
                                continue;
                            }
                            let w = h * h * wa * wb;
                            sums[3 * k] += w * interaction(&p.s, &p.g, &p.s1, &p.g1, &dq);
                            sums[3 * k + 1] += w * interaction(&p.s, &p.g, &p.s2, &p.g2, &dq);
                            sums[3 * k + 2] += w * j_integrand(&p.s, &p.g, &dq);
                        }
                    }
                }
            }
            let sums = ctx.sum_vec(&sums);
            if ctx.sum(mixed) > 0.0 {
                return Err(crate::crack::CrackError::MixedTipDomain { index, tip: [tip[0], tip[1]], radius: rmax }.into());
            }
            let domains: Vec<Domain> = (0..3)
                .map(|k| Domain {
                    radius: radii[k],
                    k_i: e_prime * sums[3 * k] / 2.0,
                    k_ii: e_prime * sums[3 * k + 1] / 2.0,
                    j: sums[3 * k + 2],
                })
                .collect();
            let last = domains[2];
            out.push(Tip {
                crack: index,
                position: tip,
                direction: e1,
                k_i: last.k_i,
                k_ii: last.k_ii,
                k_iii: None,
                j: last.j,
                j_from_k: (last.k_i * last.k_i + last.k_ii * last.k_ii) / e_prime,
                domains,
            });
        }
    }
    Ok(Fracture { tips: out, steps: Vec::new(), paths: Vec::new() })
}

#[cfg(test)]
mod tests {
    use super::*;

    // Requirement: the auxiliary fields' gradients are those of their
    // displacements (finite differences), for both modes.
    #[test]
    fn williams_gradients_match_finite_differences() {
        let (mu, kappa) = (384.6, 1.8);
        for (k1, k2) in [(1.0, 0.0), (0.0, 1.0), (0.7, -0.4)] {
            for (x1, x2) in [(0.3, 0.2), (-0.2, 0.1), (-0.3, -0.05), (0.01, -0.4)] {
                let (_, g) = williams(k1, k2, mu, kappa, x1, x2);
                let h = 1e-6;
                for j in 0..2 {
                    let (p, m) = if j == 0 { ((x1 + h, x2), (x1 - h, x2)) } else { ((x1, x2 + h), (x1, x2 - h)) };
                    let (up, _) = williams(k1, k2, mu, kappa, p.0, p.1);
                    let (um, _) = williams(k1, k2, mu, kappa, m.0, m.1);
                    for i in 0..2 {
                        let fd = (up[i] - um[i]) / (2.0 * h);
                        assert!(
                            (fd - g[i][j]).abs() < 1e-6 * (1.0 + g[i][j].abs()),
                            "K=({k1},{k2}) at ({x1},{x2}): ∂u{i}/∂x{j} {} against {fd}",
                            g[i][j]
                        );
                    }
                }
            }
        }
    }
}
