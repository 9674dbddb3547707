//! The discrete inf-sup constant β_h of the coupling (method.md §5), by the
//! Chapelle–Bathe test, dense (small problems):
//!
//! ```text
//! X_V = blkdiag(G_I, G_II),  G = ∫ ∇v·∇w + L⁻² v w       (material-free H¹ Gram)
//! A_Ξ = ∫_Ξ ∇ψ·∇ψ + L⁻² ψψ,  X_M = M_Ξ A_Ξ⁻¹ M_Ξ          ((H¹(Ξ))' Gram)
//! B X_V⁻¹ Bᵀ m = σ X_M m,    β_h = √σ_min,   B = [M  −R]
//! ```
//!
//! The operators act on each displacement component alike, so one scalar
//! component gives β. Beside the paper's multiplier norm, two contrasts:
//! the L² norm of λ (X_M = M_Ξ, β ∝ h expected), and pointwise collocation
//! (u_I(x_s) = u_II(x_s) at the multiplier nodes, weighted by the lumped
//! mass, in the paper's norm).
use faer::linalg::solvers::Solve;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par, Side};

use crate::coupling;
use crate::efg::{Efg, Workspace};
use crate::mls::Mls;
use crate::run_coupled::{geometry, Geometry};
use crate::scene::Scene;
use crate::Error;

/// β_h of one discretisation, with its sizes.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct InfSup {
    pub h: f64,
    pub delta: f64,
    pub n_fe: usize,
    pub n_mf: usize,
    pub n_lm: usize,
    /// The paper's multipliers in the (H¹(Ξ))' norm.
    pub beta: f64,
    /// The same multipliers in the L² norm.
    pub beta_l2: f64,
    /// Pointwise collocation at the multiplier nodes, (H¹(Ξ))' norm.
    pub beta_collocation: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum InfSupError {
    #[error("a Gram matrix of the inf-sup test is not positive definite ({which}): the discretisation is degenerate")]
    NotSpd { which: &'static str },
    #[error("the eigenvalue solver failed ({which})")]
    Eigen { which: &'static str },
}

fn llt(a: &Mat<f64>, which: &'static str) -> Result<faer::linalg::solvers::Llt<f64>, InfSupError> {
    a.llt(Side::Lower).map_err(|_| InfSupError::NotSpd { which })
}

/// σ_min of S m = σ X m (both SPD), by X = L Lᵀ and the eigenvalues of
/// L⁻¹ S L⁻ᵀ.
fn sigma_min(s: &Mat<f64>, x: &Mat<f64>, which: &'static str) -> Result<f64, InfSupError> {
    let l = llt(x, which)?;
    let mut y = s.clone();
    solve_lower_triangular_in_place(l.L(), y.as_mut(), Par::Seq);
    let mut c = y.transpose().to_owned();
    solve_lower_triangular_in_place(l.L(), c.as_mut(), Par::Seq);
    let ev = c.self_adjoint_eigenvalues(Side::Lower).map_err(|_| InfSupError::Eigen { which })?;
    Ok(ev.first().copied().unwrap_or(f64::NAN))
}

/// B X_V⁻¹ Bᵀ = B_I G_I⁻¹ B_Iᵀ + B_II G_II⁻¹ B_IIᵀ.
fn schur(b_i: &Mat<f64>, g_i: &faer::linalg::solvers::Llt<f64>, b_ii: &Mat<f64>, g_ii: &faer::linalg::solvers::Llt<f64>) -> Mat<f64> {
    let zi = g_i.solve(b_i.transpose().to_owned());
    let zii = g_ii.solve(b_ii.transpose().to_owned());
    b_i * zi + b_ii * zii
}

/// β_h of a coupled scene (serial: call on one rank).
pub fn compute(scene: &Scene) -> Result<InfSup, Error> {
    let Geometry { mesh, ov, cloud, cracks, bg, .. } = geometry(scene)?;
    let mf = scene.meshfree.as_ref().expect("a coupled scene");
    let d = mesh.dim;
    let efg =
        Efg { mls: Mls { dim: d, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond }, cloud: &cloud, cracks: &cracks, bg: &bg };
    let l = coupling::band_diameter(&mesh, &ov);
    let il2 = 1.0 / (l * l);
    let (n_i, n_p, n_l) = (mesh.n_nodes(), cloud.len(), ov.nodes.len());
    // G_I: P1 H¹ Gram on Ω_I
    let mut g_i = Mat::<f64>::zeros(n_i, n_i);
    coupling::for_each_p1(&mesh, 0..mesh.n_cells() as u32, 1.0, il2, |p, q, v| g_i[(p as usize, q as usize)] += v);
    // G_II: MLS H¹ Gram on the meshfree box, background-cell quadrature
    let mut g_ii = Mat::<f64>::zeros(n_p, n_p);
    let (mut ws, mut pts, mut sh) = (Workspace::default(), Vec::new(), Vec::new());
    for c in 0..bg.n_cells() {
        bg.volume_points(c, &mut pts);
        for &(p, w) in &pts {
            efg.shape_gradients(&p, &mut ws, &mut sh)?;
            for &(a, pa, ga) in &sh {
                for &(b, pb, gb) in &sh {
                    g_ii[(a as usize, b as usize)] += w * ((0..d).map(|i| ga[i] * gb[i]).sum::<f64>() + il2 * pa * pb);
                }
            }
        }
    }
    // M (Ξ nodes × FE nodes), M_Ξ, R, A_Ξ, the lumped mass W
    let m_xi = coupling::mass(&mesh, &ov);
    let r = coupling::coupling(&mesh, &ov, &efg, mf.gauss.max(3))?;
    let pos = |v: u32| ov.nodes.binary_search(&v).expect("a band node");
    let (mut b_i, mut mxi, mut b_ii) = (Mat::<f64>::zeros(n_l, n_i), Mat::<f64>::zeros(n_l, n_l), Mat::<f64>::zeros(n_l, n_p));
    let mut w = vec![0.0; n_l];
    for (s, row) in m_xi.rows.iter().enumerate() {
        for &(c, v) in row {
            mxi[(s, c as usize)] += v;
            b_i[(s, ov.nodes[c as usize] as usize)] += v;
            w[s] += v;
        }
    }
    for (s, row) in r.rows.iter().enumerate() {
        for &(a, v) in row {
            b_ii[(s, a as usize)] -= v;
        }
    }
    let mut a_xi = Mat::<f64>::zeros(n_l, n_l);
    coupling::for_each_h1(&mesh, &ov, l, |s, p, v| a_xi[(pos(s), pos(p))] += v);
    let (fi, fii) = (llt(&g_i, "G_I")?, llt(&g_ii, "G_II")?);
    let a = llt(&a_xi, "A_Ξ")?;
    let x_h1 = &mxi * a.solve(mxi.clone());
    let s = schur(&b_i, &fi, &b_ii, &fii);
    let beta = sigma_min(&s, &x_h1, "paper")?.max(0.0).sqrt();
    let beta_l2 = sigma_min(&s, &mxi, "L²")?.max(0.0).sqrt();
    // collocation: W_s (u_I(x_s) − u_II(x_s))
    let (mut c_i, mut c_ii) = (Mat::<f64>::zeros(n_l, n_i), Mat::<f64>::zeros(n_l, n_p));
    let mut vals = Vec::new();
    for (s, &node) in ov.nodes.iter().enumerate() {
        c_i[(s, node as usize)] = w[s];
        efg.shape_values(&mesh.coords[node as usize], &mut ws, &mut vals)?;
        for &(a, phi) in &vals {
            c_ii[(s, a as usize)] = -w[s] * phi;
        }
    }
    let sc = schur(&c_i, &fi, &c_ii, &fii);
    let beta_collocation = sigma_min(&sc, &x_h1, "collocation")?.max(0.0).sqrt();
    Ok(InfSup { h: coupling::band_h(&mesh, &ov), delta: mf.spacing, n_fe: n_i, n_mf: n_p, n_lm: n_l, beta, beta_l2, beta_collocation })
}
