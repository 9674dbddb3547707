//! The discrete inf-sup constant β_h of the coupling (method.md §5), by the
//! Chapelle–Bathe test:
//!
//! ```text
//! X_V = blkdiag(G_I, G_II),  G = ∫ ∇v·∇w + L⁻² v w       (material-free H¹ Gram)
//! A_Ξ = ∫_Ξ ∇ψ·∇ψ + L⁻² ψψ,  X_M = M_Ξ A_Ξ⁻¹ M_Ξ          ((H¹(Ξ))' Gram)
//! S m = σ X_M m,  S = B X_V⁻¹ Bᵀ,  β_h = √σ_min,   B = [M  −R]
//! ```
//!
//! The operators act on each displacement component alike, so one scalar
//! component gives β. Beside the paper's multipliers, three contrasts:
//! - the L² norm of λ (X_M = M_Ξ; β ∝ h expected);
//! - pointwise collocation, u_I(x_s) = u_II(x_s) at the multiplier nodes,
//!   weighted by the lumped mass, in the paper's norm;
//! - multipliers taken from the finer side: λ in the span of the MLS shape
//!   functions of the particles in Ξ (those carrying at least half their
//!   particle volume, (local spacing)^d, there), B = [∫_Ξ φ ψ  −∫_Ξ φ φ], in the (H¹(Ξ))'
//!   norm of that space, X = M_φ A_φ⁻¹ M_φ;
//! - the paper's and the meshfree-side multipliers against the FE half
//!   alone (S = B_I G_I⁻¹ B_Iᵀ): the constraint the coarse side must meet;
//! - the dual multipliers μ_s = (d + 2) ψ_s − 1 (`coupling.transfer =
//!   "dual"`): B = [W  −R_μ], in the (H¹(Ξ))' norm, X = W A_Ξ⁻¹ W.
//!
//! Two eigensolvers: dense (all eigenvalues; small problems) and Lanczos on
//! X⁻¹S in the X inner product with full reorthogonalisation, every operator
//! applied through sparse Cholesky factors (G_I, G_II, M, A), for the
//! problems a dense solve cannot hold. Both give σ_max as well, so
//! κ = σ_max/σ_min is the condition number of the Schur complement
//! preconditioned by the norm's Gram (the ideal form of the solver's Schur
//! preconditioner, method.md §6).
use faer::linalg::solvers::Solve;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, Par, Side};

use crate::coupling::{self, Rows};
use crate::efg::{Efg, Workspace};
use crate::mls::Mls;
use crate::problem::{geometry, Geometry};
use crate::scene::Scene;
use crate::Error;

/// Which eigensolver.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    Dense,
    Lanczos,
    /// Dense up to [`DENSE_MAX`] displacement unknowns, Lanczos above.
    Auto,
}

/// The largest n_FE + n_MLS the `auto` method solves densely.
pub const DENSE_MAX: usize = 4000;

/// β_h of one discretisation, with its sizes.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct InfSup {
    pub h: f64,
    pub delta: f64,
    pub n_fe: usize,
    pub n_mf: usize,
    pub n_lm: usize,
    /// Multipliers of the meshfree-side variant (particles in Ξ).
    pub n_lm_mf: usize,
    /// "dense" or "lanczos".
    pub method: String,
    /// The paper's multipliers in the (H¹(Ξ))' norm.
    #[serde(deserialize_with = "nan_for_null")]
    pub beta: f64,
    /// κ = σ_max/σ_min of X_M⁻¹S for the paper's multipliers.
    #[serde(deserialize_with = "nan_for_null")]
    pub kappa: f64,
    /// The same multipliers in the L² norm.
    #[serde(deserialize_with = "nan_for_null")]
    pub beta_l2: f64,
    /// Pointwise collocation at the multiplier nodes, (H¹(Ξ))' norm.
    #[serde(deserialize_with = "nan_for_null")]
    pub beta_collocation: f64,
    /// Multipliers from the meshfree side, (H¹(Ξ))' norm of the MLS space.
    #[serde(deserialize_with = "nan_for_null")]
    pub beta_meshfree: f64,
    /// The paper's multipliers against the FE half alone (sup over V_I).
    #[serde(deserialize_with = "nan_for_null")]
    pub beta_fe_half: f64,
    /// The meshfree-side multipliers against the FE half alone: 0 when they
    /// outnumber the FE nodes of Ξ (the coarse side cannot carry them).
    #[serde(deserialize_with = "nan_for_null")]
    pub beta_meshfree_fe_half: f64,
    /// The dual multipliers (`coupling.transfer = "dual"`: M = W, R by
    /// μ_s), (H¹(Ξ))' norm.
    #[serde(default = "nan", deserialize_with = "nan_for_null")]
    pub beta_dual: f64,
    /// Lanczos steps, the most over the variants (0 when dense).
    pub iterations: usize,
}

impl InfSup {
    /// The record of a test whose eigensolve failed: every figure NaN.
    pub fn failed() -> InfSup {
        let nan = f64::NAN;
        InfSup {
            h: nan,
            delta: nan,
            method: "failed".into(),
            beta: nan,
            kappa: nan,
            beta_l2: nan,
            beta_collocation: nan,
            beta_meshfree: nan,
            beta_fe_half: nan,
            beta_meshfree_fe_half: nan,
            beta_dual: nan,
            ..Default::default()
        }
    }
}

/// NaN: a field an older record lacks (serde's default).
fn nan() -> f64 {
    f64::NAN
}

/// JSON has no NaN (serde_json writes null): read null back as NaN, so a
/// record with a variant that had no multipliers still resumes.
fn nan_for_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    <Option<f64> as serde::Deserialize>::deserialize(d).map(|v| v.unwrap_or(f64::NAN))
}

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum InfSupError {
    #[error("a Gram matrix of the inf-sup test is not positive definite ({which}): the discretisation is degenerate")]
    NotSpd { which: &'static str },
    #[error("the eigenvalue solver failed ({which})")]
    Eigen { which: &'static str },
    #[error("Lanczos did not converge in {steps} steps ({which}): the Ritz residual is {residual:.1e} of σ")]
    NotConverged { which: &'static str, steps: usize, residual: f64 },
}

/// A multiplier norm: X = M (L²) or X = M A⁻¹ M (dual of H¹ on Ξ).
enum Norm<'a> {
    L2 { m: &'a Rows },
    Dual { m: &'a Rows, a: &'a Rows },
}

/// One coupling: B = [B_I  B_II] and the norm of its multipliers; with
/// `fe_only`, the sup runs over the FE half alone (S = B_I G_I⁻¹ B_Iᵀ).
struct Variant<'a> {
    name: &'static str,
    b_i: &'a Rows,
    b_ii: &'a Rows,
    norm: Norm<'a>,
    fe_only: bool,
}

/// The extreme eigenvalues of S m = σ X m, and the Lanczos steps taken.
struct Extremes {
    min: f64,
    max: f64,
    steps: usize,
}

fn dense(a: &Rows, n: usize) -> Mat<f64> {
    let mut m = Mat::<f64>::zeros(a.rows.len(), n);
    for (r, row) in a.rows.iter().enumerate() {
        for &(c, v) in row {
            m[(r, c as usize)] += v;
        }
    }
    m
}

fn llt(a: &Mat<f64>, which: &'static str) -> Result<faer::linalg::solvers::Llt<f64>, InfSupError> {
    a.llt(Side::Lower).map_err(|_| InfSupError::NotSpd { which })
}

/// The dense test: all eigenvalues of L⁻¹ S L⁻ᵀ, X = L Lᵀ.
fn dense_extremes(v: &Variant, g_i: &Mat<f64>, g_ii: &Mat<f64>) -> Result<Extremes, InfSupError> {
    let (n_i, n_p) = (g_i.nrows(), g_ii.nrows());
    let (b_i, b_ii) = (dense(v.b_i, n_i), dense(v.b_ii, n_p));
    let zi = llt(g_i, "G_I")?.solve(b_i.transpose().to_owned());
    let zii = llt(g_ii, "G_II")?.solve(b_ii.transpose().to_owned());
    let s = if v.fe_only { &b_i * zi } else { &b_i * zi + &b_ii * zii };
    let n_l = v.b_i.rows.len();
    let x = match &v.norm {
        Norm::L2 { m } => dense(m, n_l),
        Norm::Dual { m, a } => {
            let m = dense(m, n_l);
            &m * llt(&dense(a, n_l), v.name)?.solve(m.clone())
        }
    };
    let l = llt(&x, v.name)?;
    let mut y = s;
    solve_lower_triangular_in_place(l.L(), y.as_mut(), Par::Seq);
    let mut c = y.transpose().to_owned();
    solve_lower_triangular_in_place(l.L(), c.as_mut(), Par::Seq);
    let ev = c.self_adjoint_eigenvalues(Side::Lower).map_err(|_| InfSupError::Eigen { which: v.name })?;
    Ok(Extremes { min: ev.first().copied().unwrap_or(f64::NAN), max: ev.last().copied().unwrap_or(f64::NAN), steps: 0 })
}

/// A quadrature weight and the (particle, φ, ∇φ) of the point.
type PointShapes = (f64, Vec<(u32, f64, [f64; 3])>);

/// A dense block over the particles one cell's points touch: entries are
/// summed locally and merged into the global rows once per cell (a global
/// insertion per point pair would dominate the test's cost).
struct Block {
    slot: Vec<u32>,
    ids: Vec<u32>,
    vals: Vec<f64>,
}

impl Block {
    fn new(n: usize) -> Block {
        Block { slot: vec![u32::MAX; n], ids: Vec::new(), vals: Vec::new() }
    }
    /// Starts a cell over the particles of `shapes`.
    fn begin<'s>(&mut self, shapes: impl Iterator<Item = &'s (u32, f64, [f64; 3])>) {
        for &(a, ..) in shapes {
            if self.slot[a as usize] == u32::MAX {
                self.slot[a as usize] = self.ids.len() as u32;
                self.ids.push(a);
            }
        }
        self.vals.clear();
        self.vals.resize(self.ids.len() * self.ids.len(), 0.0);
    }
    fn add(&mut self, a: u32, b: u32, v: f64) {
        let n = self.ids.len();
        self.vals[self.slot[a as usize] as usize * n + self.slot[b as usize] as usize] += v;
    }
    /// Merges the block into `out`: row `row(a)` and column `col(b)` of each
    /// entry, skipped where either is None; then clears the cell.
    fn flush(&mut self, out: &mut Rows, row: impl Fn(u32) -> Option<u32>, col: impl Fn(u32) -> Option<u32>) {
        let n = self.ids.len();
        let mut order: Vec<(u32, usize)> = self.ids.iter().enumerate().filter_map(|(i, &b)| col(b).map(|c| (c, i))).collect();
        order.sort_unstable();
        let mut buf = Vec::with_capacity(order.len());
        for (i, &a) in self.ids.iter().enumerate() {
            if let Some(r) = row(a) {
                buf.clear();
                buf.extend(order.iter().map(|&(c, j)| (c, self.vals[i * n + j])).filter(|e| e.1 != 0.0));
                out.add_sorted(r as usize, &buf);
            }
        }
    }
    fn end(&mut self) {
        for &a in &self.ids {
            self.slot[a as usize] = u32::MAX;
        }
        self.ids.clear();
    }
}

/// A sparse Cholesky factor of a Gram matrix (or the inf-sup test's error).
struct Factor(crate::sparse::Cholesky);

impl Factor {
    fn new(a: &Rows, which: &'static str) -> Result<Factor, InfSupError> {
        a.cholesky().map(Factor).ok_or(InfSupError::NotSpd { which })
    }
    fn solve(&self, x: Vec<f64>) -> Vec<f64> {
        self.0.solve(x)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Lanczos on X⁻¹S, self-adjoint in the X inner product, with full
/// reorthogonalisation, until both extreme Ritz values have a residual
/// ‖X⁻¹S y − θ y‖_X below `tol` θ.
/// The sparse Cholesky factors of the Gram matrices, each computed once.
struct Factors<'a>(Vec<(&'a Rows, Factor)>);

impl<'a> Factors<'a> {
    fn new(mats: &[(&'a Rows, &'static str)]) -> Result<Factors<'a>, InfSupError> {
        let mut f: Vec<(&'a Rows, Factor)> = Vec::new();
        for &(m, which) in mats {
            // an empty Gram (a variant without multipliers) is never applied
            if !m.rows.is_empty() && !f.iter().any(|(r, _)| std::ptr::eq(*r, m)) {
                f.push((m, Factor::new(m, which)?));
            }
        }
        Ok(Factors(f))
    }
    fn get(&self, m: &Rows) -> &Factor {
        &self.0.iter().find(|(r, _)| std::ptr::eq(*r, m)).expect("factored up front").1
    }
}

fn lanczos_extremes(v: &Variant, fs: &Factors, g: (&Rows, &Rows), tol: f64, max_steps: usize) -> Result<Extremes, InfSupError> {
    let (g_i, g_ii) = (fs.get(g.0), fs.get(g.1));
    let (n_i, n_p) = (g.0.rows.len(), g.1.rows.len());
    let n = v.b_i.rows.len();
    if n == 0 {
        return Ok(Extremes { min: f64::NAN, max: f64::NAN, steps: 0 });
    }
    let s = |q: &[f64]| -> Vec<f64> {
        let a = v.b_i.mul(&g_i.solve(v.b_i.mul_t(q, n_i)));
        if v.fe_only {
            return a;
        }
        let b = v.b_ii.mul(&g_ii.solve(v.b_ii.mul_t(q, n_p)));
        a.iter().zip(&b).map(|(x, y)| x + y).collect()
    };
    let (m_rows, a) = match &v.norm {
        Norm::L2 { m } => (*m, None),
        Norm::Dual { m, a } => (*m, Some((*a, fs.get(a)))),
    };
    let m = fs.get(m_rows);
    // X q and X⁻¹ r
    let x_of = |q: &[f64]| match &a {
        None => m_rows.mul(q),
        Some((_, fa)) => m_rows.mul(&fa.solve(m_rows.mul(q))),
    };
    let x_inv = |r: Vec<f64>| match &a {
        None => m.solve(r),
        Some((ar, _)) => m.solve(ar.mul(&m.solve(r))),
    };
    // a deterministic start with every component present
    let mut q: Vec<f64> = (0..n).map(|i| 1.0 + 0.5 * ((i as f64 * 0.618_033_988_75).fract() - 0.5)).collect();
    let mut z = x_of(&q);
    let nrm = dot(&q, &z).sqrt();
    q.iter_mut().for_each(|e| *e /= nrm);
    z.iter_mut().for_each(|e| *e /= nrm);
    let (mut qs, mut zs) = (vec![q], vec![z]);
    let (mut alpha, mut beta) = (Vec::<f64>::new(), Vec::<f64>::new());
    let mut last = (f64::NAN, f64::NAN, f64::INFINITY);
    for j in 0..max_steps.min(n) {
        let sq = s(&qs[j]);
        alpha.push(dot(&qs[j], &sq));
        let mut w = x_inv(sq);
        for _ in 0..2 {
            for (qi, zi) in qs.iter().zip(&zs) {
                let c = dot(&w, zi);
                w.iter_mut().zip(qi).for_each(|(e, q)| *e -= c * q);
            }
        }
        let zw = x_of(&w);
        let b = dot(&w, &zw).max(0.0).sqrt();
        let steps = j + 1;
        if steps % 5 == 0 || steps == n || b <= 1e-14 * alpha[0].abs() || steps == max_steps {
            // Ritz values of the tridiagonal T and their residuals b |y_last|
            let mut t = Mat::<f64>::zeros(steps, steps);
            for i in 0..steps {
                t[(i, i)] = alpha[i];
                if i + 1 < steps {
                    t[(i, i + 1)] = beta[i];
                    t[(i + 1, i)] = beta[i];
                }
            }
            let e = t.self_adjoint_eigen(Side::Lower).map_err(|_| InfSupError::Eigen { which: v.name })?;
            let (lo, hi) = (e.S()[0], e.S()[steps - 1]);
            let (r_lo, r_hi) = (b * e.U()[(steps - 1, 0)].abs(), b * e.U()[(steps - 1, steps - 1)].abs());
            // relative to σ_min, unless σ_min is round-off (a rank-deficient S)
            let res = (r_lo / lo.abs().max(1e-8 * hi.abs())).max(r_hi / hi.abs());
            last = (lo, hi, res);
            if res <= tol || steps == n || b <= 1e-14 * alpha[0].abs() {
                return Ok(Extremes { min: lo, max: hi, steps });
            }
        }
        beta.push(b);
        qs.push(w.iter().map(|e| e / b).collect());
        zs.push(zw.iter().map(|e| e / b).collect());
    }
    Err(InfSupError::NotConverged { which: v.name, steps: max_steps, residual: last.2 })
}

/// β_h of a coupled scene (serial: call on one rank).
pub fn compute(scene: &Scene, method: Method) -> Result<InfSup, Error> {
    let Geometry { mesh, ov, cloud, cracks, bg, .. } = geometry(scene)?;
    let mf = scene.meshfree.as_ref().expect("a coupled scene");
    let d = mesh.dim;
    let efg =
        Efg { mls: Mls { dim: d, weight: mf.weight, basis: mf.basis, min_rcond: mf.min_rcond }, cloud: &cloud, cracks: &cracks, bg: &bg };
    let l = ov.diameter;
    let il2 = 1.0 / (l * l);
    let (n_i, n_p, n_l) = (mesh.n_nodes(), cloud.len(), ov.nodes.len());
    // G_I: P1 H¹ Gram on Ω_I
    let mut g_i = Rows::new(n_i);
    coupling::for_each_p1(&mesh, 0..mesh.n_cells() as u32, 1.0, il2, |p, q, v| g_i.add(p as usize, q, v));
    // G_II: MLS H¹ Gram on the meshfree box, background-cell quadrature
    let g_ii = mls_gram(&efg, &bg, d, il2)?;
    // the paper's multipliers: M (Ξ nodes × FE nodes), M_Ξ, R, A_Ξ, lumped W
    let m_xi = coupling::mass(&mesh, &ov, coupling::Multipliers::Standard);
    let r = coupling::coupling(&mesh, &ov, &efg, &coupling::r_rule(mesh.dim, mf.gauss), coupling::Multipliers::Standard)?;
    let pos = |v: u32| ov.nodes.binary_search(&v).expect("a band node");
    let b_i = Rows { rows: m_xi.rows.iter().map(|row| row.iter().map(|&(c, v)| (ov.nodes[c as usize], v)).collect()).collect() };
    let b_ii = Rows { rows: r.rows.iter().map(|row| row.iter().map(|&(a, v)| (a, -v)).collect()).collect() };
    let w: Vec<f64> = m_xi.rows.iter().map(|row| row.iter().map(|e| e.1).sum()).collect();
    let mut a_xi = Rows::new(n_l);
    coupling::for_each_h1(&mesh, &ov, l, |s, p, v| a_xi.add(pos(s), pos(p) as u32, v));
    // collocation: W_s (u_I(x_s) − u_II(x_s))
    let (c_i, c_ii) = collocation(&mesh, &ov, &efg, &w)?;
    let side = meshfree_side(&mesh, &ov, &efg, &r, mf, il2)?;
    // dual multipliers: B_I = W (diagonal), B_II = −R by μ_s; the (H¹(Ξ))'
    // norm of Σ λ_s μ_s is λᵀ W A_Ξ⁻¹ W λ, as ∫ μ_s ψ_p = δ_sp W_s
    let m_dual = coupling::mass(&mesh, &ov, coupling::Multipliers::Dual);
    let r_dual = coupling::coupling(&mesh, &ov, &efg, &coupling::r_rule(mesh.dim, mf.gauss), coupling::Multipliers::Dual)?;
    let d_i = Rows { rows: m_dual.rows.iter().map(|row| row.iter().map(|&(c, v)| (ov.nodes[c as usize], v)).collect()).collect() };
    let d_ii = Rows { rows: r_dual.rows.iter().map(|row| row.iter().map(|&(a, v)| (a, -v)).collect()).collect() };
    let (f_i, f_ii, m_phi, a_phi, n_lm_mf) = (&side.b_i, &side.b_ii, &side.m, &side.a, side.n);
    let variants = [
        Variant { name: "paper", b_i: &b_i, b_ii: &b_ii, norm: Norm::Dual { m: &m_xi, a: &a_xi }, fe_only: false },
        Variant { name: "L²", b_i: &b_i, b_ii: &b_ii, norm: Norm::L2 { m: &m_xi }, fe_only: false },
        Variant { name: "collocation", b_i: &c_i, b_ii: &c_ii, norm: Norm::Dual { m: &m_xi, a: &a_xi }, fe_only: false },
        Variant { name: "meshfree side", b_i: f_i, b_ii: f_ii, norm: Norm::Dual { m: m_phi, a: a_phi }, fe_only: false },
        Variant { name: "paper, FE half", b_i: &b_i, b_ii: &b_ii, norm: Norm::Dual { m: &m_xi, a: &a_xi }, fe_only: true },
        Variant { name: "meshfree side, FE half", b_i: f_i, b_ii: f_ii, norm: Norm::Dual { m: m_phi, a: a_phi }, fe_only: true },
        Variant { name: "dual", b_i: &d_i, b_ii: &d_ii, norm: Norm::Dual { m: &m_dual, a: &a_xi }, fe_only: false },
    ];
    let (use_dense, ext) = extremes(&variants, method, &g_i, &g_ii)?;
    // β = √σ_min (NaN when a variant has no multipliers)
    let beta = |e: &Extremes| if e.min.is_nan() { f64::NAN } else { e.min.max(0.0).sqrt() };
    Ok(InfSup {
        h: ov.h,
        delta: mf.spacing,
        n_fe: n_i,
        n_mf: n_p,
        n_lm: n_l,
        n_lm_mf,
        method: if use_dense { "dense" } else { "lanczos" }.into(),
        beta: beta(&ext[0]),
        kappa: ext[0].max / ext[0].min,
        beta_l2: beta(&ext[1]),
        beta_collocation: beta(&ext[2]),
        beta_meshfree: beta(&ext[3]),
        beta_fe_half: beta(&ext[4]),
        beta_meshfree_fe_half: beta(&ext[5]),
        beta_dual: beta(&ext[6]),
        iterations: ext.iter().map(|e| e.steps).max().unwrap_or(0),
    })
}

/// G_II: the MLS H¹ Gram on the meshfree box, background-cell quadrature.
fn mls_gram(efg: &Efg, bg: &crate::efg::Background, d: usize, il2: f64) -> Result<Rows, Error> {
    let n_p = efg.cloud.len();
    let mut g_ii = Rows::new(n_p);
    let (mut ws, mut pts) = (Workspace::default(), Vec::new());
    let mut shapes: Vec<PointShapes> = Vec::new();
    let mut blk = Block::new(n_p);
    for c in 0..bg.n_cells() {
        bg.volume_points(c, &mut pts);
        shapes.resize_with(pts.len(), Default::default);
        for (&(p, w), sh) in pts.iter().zip(shapes.iter_mut()) {
            sh.0 = w;
            efg.shape_gradients(&p, &mut ws, &mut sh.1)?;
        }
        blk.begin(shapes[..pts.len()].iter().flat_map(|s| s.1.iter()));
        for (w, sh) in &shapes[..pts.len()] {
            for &(a, pa, ga) in sh {
                for &(b, pb, gb) in sh {
                    blk.add(a, b, w * ((0..d).map(|i| ga[i] * gb[i]).sum::<f64>() + il2 * pa * pb));
                }
            }
        }
        blk.flush(&mut g_ii, Some, Some);
        blk.end();
    }
    Ok(g_ii)
}

/// Collocation: W_s (u_I(x_s) − u_II(x_s)) at the multiplier nodes.
fn collocation(mesh: &crate::mesh::Mesh, ov: &coupling::Overlap, efg: &Efg, w: &[f64]) -> Result<(Rows, Rows), Error> {
    let n_l = ov.nodes.len();
    let (mut c_i, mut c_ii) = (Rows::new(n_l), Rows::new(n_l));
    for (s, &node) in ov.nodes.iter().enumerate() {
        c_i.add(s, node, w[s]);
    }
    // the rows of R by nodal quadrature (`coupling.transfer = "interpolation"`)
    coupling::for_each_r_nodal(mesh, ov.nodes.iter().enumerate(), w, efg, |s, a, v| c_ii.add(s, a, -v))?;
    Ok((c_i, c_ii))
}

/// Multipliers from the meshfree side: B_I, B_II, their mass and H¹ Gram,
/// and how many there are.
struct MeshfreeSide {
    b_i: Rows,
    b_ii: Rows,
    m: Rows,
    a: Rows,
    n: usize,
}

fn meshfree_side(
    mesh: &crate::mesh::Mesh,
    ov: &coupling::Overlap,
    efg: &Efg,
    r: &Rows,
    mf: &crate::scene::MeshfreeSpec,
    il2: f64,
) -> Result<MeshfreeSide, Error> {
    let (cloud, d, n_p) = (efg.cloud, mesh.dim, efg.cloud.len());
    let mut ws = Workspace::default();
    let mut shapes: Vec<PointShapes> = Vec::new();
    // the meshfree side: the particles whose shape function carries at
    // least half their particle volume in Ξ (∫_Ξ φ_a = Σ_s R_sa, Σ_s ψ_s = 1)
    let mut mass_in = vec![0.0; n_p];
    for row in &r.rows {
        for &(a, v) in row {
            mass_in[a as usize] += v;
        }
    }
    // a particle's volume: its local spacing ρ_a / dilatation, to the d
    let vol = |a: usize| (cloud.rho(a as u32) / mf.dilatation).powi(d as i32);
    let lm_mf: Vec<u32> = (0..n_p as u32).filter(|&a| mass_in[a as usize] >= 0.5 * vol(a as usize)).collect();
    let n_lm_mf = lm_mf.len();
    let mut slot = vec![u32::MAX; n_p];
    for (k, &a) in lm_mf.iter().enumerate() {
        slot[a as usize] = k as u32;
    }
    let (mut f_i, mut f_ii, mut m_phi, mut a_phi) = (Rows::new(n_lm_mf), Rows::new(n_lm_mf), Rows::new(n_lm_mf), Rows::new(n_lm_mf));
    let sel = |a: u32| Some(slot[a as usize]).filter(|&k| k != u32::MAX);
    let (mut blk_m, mut blk_a) = (Block::new(n_p), Block::new(n_p));
    let rule = coupling::r_rule(d, mf.gauss);
    for &c in &ov.cells {
        // the cell's points: weight, shapes, and ψ of the cell's nodes
        shapes.clear();
        let mut psis: Vec<[f64; 4]> = Vec::new();
        coupling::for_each_band_point(mesh, &[c], &rule, |_, psi, p, wt| {
            let mut sh = Vec::new();
            efg.shape_gradients(p, &mut ws, &mut sh)?;
            shapes.push((wt, sh));
            psis.push(std::array::from_fn(|k| psi.get(k).copied().unwrap_or(0.0)));
            Ok::<(), crate::mls::MlsError>(())
        })?;
        let cell = mesh.cell(c as usize);
        blk_m.begin(shapes.iter().flat_map(|s| s.1.iter()));
        blk_a.begin(shapes.iter().flat_map(|s| s.1.iter()));
        for ((wt, sh), psi) in shapes.iter().zip(&psis) {
            for &(a, pa, ga) in sh {
                let Some(k) = sel(a) else { continue };
                for (&s, &ps) in cell.iter().zip(psi) {
                    f_i.add(k as usize, s, wt * pa * ps);
                }
                for &(b, pb, gb) in sh {
                    blk_m.add(a, b, wt * pa * pb);
                    blk_a.add(a, b, wt * ((0..d).map(|i| ga[i] * gb[i]).sum::<f64>() + il2 * pa * pb));
                }
            }
        }
        blk_m.flush(&mut m_phi, sel, sel);
        blk_a.flush(&mut a_phi, sel, sel);
        blk_m.vals.iter_mut().for_each(|v| *v = -*v);
        blk_m.flush(&mut f_ii, sel, Some);
        blk_m.end();
        blk_a.end();
    }
    Ok(MeshfreeSide { b_i: f_i, b_ii: f_ii, m: m_phi, a: a_phi, n: n_lm_mf })
}

/// The extreme eigenvalues of every variant: dense for small problems,
/// Lanczos with sparse Cholesky factors for large ones.
fn extremes(variants: &[Variant], method: Method, g_i: &Rows, g_ii: &Rows) -> Result<(bool, Vec<Extremes>), Error> {
    let (n_i, n_p) = (g_i.rows.len(), g_ii.rows.len());
    let use_dense = match method {
        Method::Dense => true,
        Method::Lanczos => false,
        Method::Auto => n_i + n_p <= DENSE_MAX,
    };
    let ext: Vec<Extremes> = if use_dense {
        let (gi, gii) = (dense(g_i, n_i), dense(g_ii, n_p));
        variants.iter().map(|v| dense_extremes(v, &gi, &gii)).collect::<Result<_, _>>()?
    } else {
        let mut mats = vec![(g_i, "G_I"), (g_ii, "G_II")];
        for v in variants {
            match v.norm {
                Norm::L2 { m } => mats.push((m, v.name)),
                Norm::Dual { m, a } => mats.extend([(m, v.name), (a, v.name)]),
            }
        }
        let fs = Factors::new(&mats)?;
        variants.iter().map(|v| lanczos_extremes(v, &fs, (g_i, g_ii), 1e-6, 1500)).collect::<Result<_, _>>()?
    };
    Ok((use_dense, ext))
}
