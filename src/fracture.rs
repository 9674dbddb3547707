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
//! unit K_II (K_II = E' I / 2).
//!
//! With heat (`[thermal]`), σ = C(ε − ε* I) is the stress the body carries
//! (ε* = e ΔT: [`crate::material::Material::thermal_strain`], the in-plane
//! strain in 2D), W = ½ σ : (ε − ε* I), and both integrals gain the domain
//! term of the strain that is not elastic (Shih, Moran & Nakamura 1986):
//!
//!   J += ∫_A q σ_kk ∂ε*/∂x₁ dA,     I += ∫_A q σ_kk^aux ∂ε*/∂x₁ dA,
//!
//! over the whole disk (q = 1 at the tip), so these points run too; ∇ΔT by
//! central differences. Without it, a body that expands freely under a
//! linear ΔT shows K ≠ 0 although it carries no stress. The integrals run over a grid of Gauss
//! points in the tip's frame whose cell edges hold the crack faces, with the
//! MLS field, inside the disk r < R that lies in the region where α_II = 1
//! (the meshfree core: no FE field shares the energy there). R is shown at three sizes, 0.4, 0.6 and
//! 0.8 of the largest such disk: the integral does not depend on it, which
//! the report shows. The figures reported are the largest domain's.
//!
//! 3D (a polygon's straight front through the region, or a disc's rim):
//! at sample points of the front (an edge's midpoint, 16 points round a
//! disc), in the front's frame (x₁ out of the crack, x₂ along its normal,
//! x₃ along the front, curvature κ), the weight is the tube
//! q = q_r(r) q_s(t), t the arc length from the point (q_s the same C¹ step
//! in |t| over the tube's half-length L = R), and the virtual extension is
//! the vector field q e₁. Then (Shih, Moran & Nakamura 1986; the vector
//! form takes the front's curvature: ∂e₁/∂x₃ = κ/(1 + κx₁) e₃)
//!
//!   Ī = ∫_V (P_1j ∂q/∂x_j + q κ/(1 + κx₁) P_33) dV,
//!   P_kj = σ_ij ∂u_i^aux/∂x_k + σ_ij^aux ∂u_i/∂x_k − σ_il ε_il^aux δ_kj,
//!
//! over a grid of Gauss points in (x₁, x₂, t) with dV = (1 + κx₁) dx₁ dx₂ dt,
//! and K = Ī / ∫q ds with ∫q ds = 3L/2: K_I = E' Ī_I / 2, K_II = E' Ī_II / 2
//! (E' = E/(1 − ν²)), K_III = μ Ī_III, with the plane-strain Williams fields
//! and the antiplane field as auxiliary fields in the frame at each point.
//! With heat, as in 2D: Ī += ∫_V q σ_kk^aux ∂ε*/∂x₁ dV (ε* = α ΔT, the 3D
//! trace).
//! The auxiliary fields are those of a straight front: on a curved one the
//! figures carry an error of order κR, which the domains show.
use serde::{Deserialize, Serialize};

use crate::efg::Workspace;
pub use crate::exact::williams;
use crate::parallel::Ctx;
use crate::problem::{Glue, MfDomain};
use crate::thermal::Thermal;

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
    /// 3D: K_III (2D: None).
    #[serde(default, rename = "K_III", skip_serializing_if = "Option::is_none")]
    pub k_iii: Option<f64>,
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
    /// 3D fronts only (2D: None).
    #[serde(rename = "K_III")]
    pub k_iii: Option<f64>,
    /// 3D: the front's unit tangent at the point (2D: None).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tangent: Option<[f64; 3]>,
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

/// The J integrand at a point, with W = ½ σ : (ε − ε* I) (ε* the
/// thermal strain there; 0 without heat).
fn j_integrand(s: &[[f64; 2]; 2], g: &[[f64; 2]; 2], eps_star: f64, dq: &[f64; 2]) -> f64 {
    let w: f64 = 0.5
        * ((0..2).flat_map(|i| (0..2).map(move |k| (i, k))).map(|(i, k)| s[i][k] * 0.5 * (g[i][k] + g[k][i])).sum::<f64>()
            - eps_star * (s[0][0] + s[1][1]));
    (0..2).map(|j| ((0..2).map(|i| s[i][j] * g[i][0]).sum::<f64>() - if j == 0 { w } else { 0.0 }) * dq[j]).sum()
}

/// The radius of the largest disk around `tip` inside its meshfree box
/// and, in a coupled problem, inside the core (α_II = 1 at every Gauss point).
fn largest_disk(ctx: &Ctx, mf: &MfDomain, glue: Option<&Glue>, tip: &[f64; 3]) -> f64 {
    let d = |x: &[f64; 3]| (x[0] - tip[0]).hypot(x[1] - tip[1]);
    // the tip's patch (the region's box when it is one)
    let (min, max) = mf.spec.box_of(&[*tip]);
    let mut r = (0..2).map(|k| (tip[k] - min[k]).min(max[k] - tip[k])).fold(f64::INFINITY, f64::min);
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
/// near the tip, so the r^(−1/2) stresses there do not enter the integral
/// (only the thermal term of a graded ΔT reaches them, integrably).
fn q_gradient(x1: f64, x2: f64, r: f64, big_r: f64) -> [f64; 2] {
    if r <= 0.5 * big_r || r >= big_r {
        return [0.0; 2];
    }
    let t = (r - 0.5 * big_r) / (0.5 * big_r);
    let dqdr = 6.0 * t * (t - 1.0) / (0.5 * big_r);
    [dqdr * x1 / r, dqdr * x2 / r]
}

/// q itself (see [`q_gradient`]): the thermal term weighs by it.
fn q_value(r: f64, big_r: f64) -> f64 {
    if r <= 0.5 * big_r {
        return 1.0;
    }
    if r >= big_r {
        return 0.0;
    }
    let t = (r - 0.5 * big_r) / (0.5 * big_r);
    1.0 - 3.0 * t * t + 2.0 * t * t * t
}

/// The FD step of ∇ΔT, against the domain's radius R (exact for a linear
/// T, a relative error of order 1e-8 for a smooth one).
const GRADIENT_STEP: f64 = 1e-4;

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
    /// With heat, σ = C ε − c ΔT I (`thermal_stress` = c ΔT).
    #[allow(clippy::too_many_arguments)]
    fn at(gg: &[[f64; 3]; 3], e1: &[f64; 3], lam: f64, mu: f64, kappa: f64, thermal_stress: f64, x1: f64, x2: f64) -> Fields {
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
        let mut s = stress(lam, mu, &g);
        s[0][0] -= thermal_stress;
        s[1][1] -= thermal_stress;
        Fields { s, g, s1: stress(lam, mu, &g1), g1, s2: stress(lam, mu, &g2), g2 }
    }
}

/// Whether a meshfree region has a 2D crack tip or a 3D front (the fracture
/// figures run only then).
pub fn applies(mf: &MfDomain) -> bool {
    match mf.spec.dim {
        2 => mf.cracks.list.iter().any(|c| !c.tip_frames().is_empty()),
        _ => mf.cracks.list.iter().any(|c| !c.fronts().is_empty()),
    }
}

/// K_I, K_II and J at every tip of the 2D cracks of Ω_II, or K_I, K_II,
/// K_III and J along the 3D fronts (collective), over the grids set before
/// the solution was read ([`Grids::new`]), in the material at the tip; a
/// domain that reaches another material is an error.
pub fn tips(
    ctx: &Ctx,
    mf: &MfDomain,
    grids: &Grids,
    thermal: Option<&Thermal>,
    coef: impl Fn(u32) -> [f64; 3] + Copy,
) -> Result<Fracture, crate::Error> {
    if mf.spec.dim == 3 {
        return Ok(Fracture { tips: front_tips(ctx, mf, grids, thermal, coef)?, steps: Vec::new(), paths: Vec::new() });
    }
    let (efg, mut ws) = (mf.efg(), Workspace::default());
    let mut out = Vec::new();
    for site in &grids.sites {
        let (index, At::Tip { tip, e1 }) = (site.crack, &site.at) else { unreachable!("a 2D grid sits at a tip") };
        let (tip, e1) = (*tip, *e1);
        let m = *mf.materials.at(&tip, 2);
        let (lam, mu) = (m.lambda_eff(), m.mu);
        let (kappa, e_prime) = if m.plane_stress {
            ((3.0 - m.poisson) / (1.0 + m.poisson), m.young)
        } else {
            (3.0 - 4.0 * m.poisson, m.young / (1.0 - m.poisson * m.poisson))
        };
        let heated = thermal.filter(|_| m.expansion != 0.0);
        let graded = heated.is_some_and(|t| !t.uniform());
        // ε* and σ_th per unit ΔT
        let (e_star, c_th) = (m.thermal_strain(2), m.thermal_modulus(2));
        let radii = DOMAINS.map(|f| f * site.big);
        let rmax = radii[2];
        // per domain: I (mode I aux), I (mode II aux), J
        let (sums, mixed) = grids.sum::<9>(ctx, site, |p, sums| {
            let (x1, x2, r, x) = (p.x1, p.x2, p.r, p.x);
            // without heat only the ring where ∇q ≠ 0 enters;
            // the thermal term weighs the whole disk by q
            if !graded && r <= 0.5 * radii[0] {
                return Ok(false);
            }
            let other = !mf.materials.zones.is_empty() && *mf.materials.at(&x, 2) != m;
            // ΔT and ∂ΔT/∂x₁ (the tip's frame) at x; ε* = e ΔT
            let (dt, dt1) = heated.map_or((0.0, 0.0), |t| {
                let gt = t.gradient(&x, 2, GRADIENT_STEP * rmax);
                (t.dt(&x), gt[0] * e1[0] + gt[1] * e1[1])
            });
            let (eps_star, deps) = (e_star * dt, e_star * dt1);
            let (_, gg) = efg.evaluate(&x, coef, &mut ws)?;
            let f = Fields::at(&gg, &e1, lam, mu, kappa, c_th * dt, x1, x2);
            for (k, &rr) in radii.iter().enumerate() {
                let dq = q_gradient(x1, x2, r, rr);
                let q = if deps == 0.0 { 0.0 } else { q_value(r, rr) };
                if dq == [0.0; 2] && q == 0.0 {
                    continue;
                }
                // the thermal term q σ_kk ∂ε*/∂x₁ (the module's notes)
                let tr = |s: &[[f64; 2]; 2]| q * deps * (s[0][0] + s[1][1]);
                sums[3 * k] += p.w * (interaction(&f.s, &f.g, &f.s1, &f.g1, &dq) + tr(&f.s1));
                sums[3 * k + 1] += p.w * (interaction(&f.s, &f.g, &f.s2, &f.g2, &dq) + tr(&f.s2));
                sums[3 * k + 2] += p.w * (j_integrand(&f.s, &f.g, eps_star, &dq) + tr(&f.s));
            }
            Ok(other)
        })?;
        if mixed {
            return Err(crate::crack::CrackError::MixedTipDomain { index, tip: tip[..2].to_vec(), radius: rmax }.into());
        }
        let domains: Vec<Domain> = (0..3)
            .map(|k| Domain {
                radius: radii[k],
                k_i: e_prime * sums[3 * k] / 2.0,
                k_ii: e_prime * sums[3 * k + 1] / 2.0,
                j: sums[3 * k + 2],
                k_iii: None,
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
            tangent: None,
            j: last.j,
            j_from_k: (last.k_i * last.k_i + last.k_ii * last.k_ii) / e_prime,
            domains,
        });
    }
    Ok(Fracture { tips: out, steps: Vec::new(), paths: Vec::new() })
}

/// Where one J domain sits: a 2D tip (with its unit direction of
/// extension) or a 3D front's sample point.
enum At {
    Tip { tip: [f64; 3], e1: [f64; 3] },
    Front(FrontPoint),
}

/// One J domain's integration grid: its crack, where it sits, the largest
/// domain's scale (the largest disk or tube, agreed by the ranks) and the
/// grid cells that this rank sums.
struct Site {
    crack: usize,
    at: At,
    big: f64,
    cells: Vec<u32>,
}

/// A Gauss point of a site's grid: (x₁, x₂, t) in its frame (t = 0 in 2D),
/// r = |(x₁, x₂)|, the point, the frame's e₁ and e₃ there, the weight, and
/// dV's Jacobian 1 + κx₁ (in the weight already).
struct GaussPoint {
    x1: f64,
    x2: f64,
    t: f64,
    r: f64,
    x: [f64; 3],
    e1: [f64; 3],
    e3: [f64; 3],
    w: f64,
    jac: f64,
}

impl Site {
    /// R of the largest domain.
    fn rmax(&self) -> f64 {
        DOMAINS[2] * self.big
    }

    /// The grid's cells per side of the normal plane and along the front,
    /// and its cell sizes across (h) and along (ht).
    fn shape(&self) -> (usize, usize, f64, f64) {
        let (n, m) = match self.at {
            At::Tip { .. } => (GRID, 1),
            At::Front(_) => (GRID_3D, ALONG_3D),
        };
        (n, m, 2.0 * self.rmax() / n as f64, 2.0 * self.rmax() / m as f64)
    }

    /// A cell's indices across, across and along.
    fn ijk(&self, cell: usize) -> (f64, f64, f64) {
        let (n, ..) = self.shape();
        ((cell % n) as f64, ((cell / n) % n) as f64, (cell / (n * n)) as f64)
    }

    /// A cell's lower corner in the frame: (x₁, x₂, t), t = 0 at a 2D tip.
    fn corner(&self, cell: usize) -> [f64; 3] {
        let (_, _, h, ht) = self.shape();
        let ((ci, cj, ck), rmax) = (self.ijk(cell), self.rmax());
        let t = match self.at {
            At::Tip { .. } => 0.0,
            At::Front(_) => -rmax + ht * ck,
        };
        [-rmax + h * ci, -rmax + h * cj, t]
    }

    /// The point at (x₁, x₂, t) in the frame, and e₁, e₃ there.
    fn map(&self, x1: f64, x2: f64, t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        match &self.at {
            At::Tip { tip, e1 } => ([tip[0] + x1 * e1[0] - x2 * e1[1], tip[1] + x1 * e1[1] + x2 * e1[0], 0.0], *e1, [0.0, 0.0, 1.0]),
            At::Front(fp) => fp.at(x1, x2, t),
        }
    }

    /// A cell's centre, as a point.
    fn centre(&self, cell: usize) -> [f64; 3] {
        let (_, _, h, ht) = self.shape();
        let c = self.corner(cell);
        let t = match self.at {
            At::Tip { .. } => 0.0,
            At::Front(_) => c[2] + 0.5 * ht,
        };
        self.map(c[0] + 0.5 * h, c[1] + 0.5 * h, t).0
    }

    /// A ball that holds every point of a cell with r < R, or None when the
    /// cell lies outside r < R: its centre, and its half-diagonal stretched
    /// by the map's largest factor 1 + κ|x₁| (its columns are orthonormal
    /// but for the one along the front, of length 1 + κx₁).
    fn cell_ball(&self, cell: usize) -> Option<([f64; 3], f64)> {
        let (_, _, h, ht) = self.shape();
        let c = self.corner(cell);
        let gap = |lo: f64| lo.max(-(lo + h)).max(0.0);
        if gap(c[0]).hypot(gap(c[1])) >= self.rmax() {
            return None;
        }
        let (half, kappa) = match &self.at {
            At::Tip { .. } => ((0.5 * h).hypot(0.5 * h), 0.0),
            At::Front(fp) => ((0.5 * h).hypot(0.5 * h).hypot(0.5 * ht), fp.kappa),
        };
        let stretch = 1.0 + kappa * (c[0].abs().max((c[0] + h).abs()));
        Some((self.centre(cell), half * stretch))
    }

    /// The number of a cell's Gauss points with r < R ([`Site::points`]).
    fn work(&self, cell: usize, gp: &[f64]) -> usize {
        let (_, _, h, _) = self.shape();
        let (rmax, (ci, cj, _)) = (self.rmax(), self.ijk(cell));
        let across = gp.iter().flat_map(|a| gp.iter().map(move |b| (a, b)));
        let inside = across.filter(|&(a, b)| (-rmax + h * (ci + a)).hypot(-rmax + h * (cj + b)) < rmax).count();
        match self.at {
            At::Tip { .. } => inside,
            At::Front(_) => inside * gp.len(),
        }
    }

    /// Every Gauss point of a cell with r < R, in the order of the sums.
    fn points<E>(&self, cell: usize, gp: &[f64], gw: &[f64], mut f: impl FnMut(&GaussPoint) -> Result<(), E>) -> Result<(), E> {
        let (_, _, h, ht) = self.shape();
        let (rmax, (ci, cj, ck)) = (self.rmax(), self.ijk(cell));
        for (a, wa) in gp.iter().zip(gw) {
            for (b, wb) in gp.iter().zip(gw) {
                let (x1, x2) = (-rmax + h * (ci + a), -rmax + h * (cj + b));
                let r = x1.hypot(x2);
                if r >= rmax {
                    continue;
                }
                match &self.at {
                    At::Tip { .. } => {
                        let (x, e1, e3) = self.map(x1, x2, 0.0);
                        f(&GaussPoint { x1, x2, t: 0.0, r, x, e1, e3, w: h * h * wa * wb, jac: 1.0 })?;
                    }
                    At::Front(fp) => {
                        for (c, wc) in gp.iter().zip(gw) {
                            let t = -rmax + ht * (ck + c);
                            let (x, e1, e3) = self.map(x1, x2, t);
                            let jac = 1.0 + fp.kappa * x1;
                            f(&GaussPoint { x1, x2, t, r, x, e1, e3, w: h * h * ht * wa * wb * wc * jac, jac })?;
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// The integration grids of a run's J domains (2D tips, 3D front points),
/// set before the solution is read: each domain's scale agreed by the
/// ranks, and the grid's cells shared out in runs of equal work, in the
/// order of the rank that owns the particle nearest each cell's centre. So
/// a rank sums as many points as the next, mostly around its own particles,
/// and reads only the particles that reach its cells ([`Grids::balls`]).
pub struct Grids {
    sites: Vec<Site>,
    gp: Vec<f64>,
    gw: Vec<f64>,
}

impl Grids {
    /// The grids of `mf`'s tips (collective); `owner` gives the rank that
    /// owns the particle nearest a point. A 3D front point whose largest
    /// tube is under 2.5 particle spacings (its smallest domain under one)
    /// is left out: there is no field to integrate there.
    pub fn new(ctx: &Ctx, mf: &MfDomain, glue: Option<&Glue>, owner: impl Fn(&[f64; 3]) -> usize) -> Grids {
        let mut sites = Vec::new();
        for (crack, c) in mf.cracks.list.iter().enumerate() {
            if mf.spec.dim == 2 {
                for (tip, e1) in c.tip_frames() {
                    sites.push(Site { crack, big: largest_disk(ctx, mf, glue, &tip), at: At::Tip { tip, e1 }, cells: Vec::new() });
                }
            } else {
                let n = c.normal().expect("a 3D crack has a plane");
                for fp in c.fronts().iter().flat_map(|f| FrontPoint::along(f, n)) {
                    let big = largest_tube(ctx, mf, glue, &fp);
                    if DOMAINS[0] * big >= mf.spec.spacing {
                        sites.push(Site { crack, big, at: At::Front(fp), cells: Vec::new() });
                    }
                }
            }
        }
        let (gp, gw) = crate::fe::quadrature::gauss_legendre(if mf.spec.dim == 2 { GAUSS } else { GAUSS_3D });
        for s in &mut sites {
            // the cells by the owner of the particle nearest their centre,
            // cut into runs of equal work: rank k sums the k-th run, its own
            // cells when the owners share the grid evenly
            let (n, m, _, _) = s.shape();
            let mut cells: Vec<(usize, usize, usize)> = (0..n * n * m).map(|c| (owner(&s.centre(c)), c, s.work(c, &gp))).collect();
            cells.sort_unstable();
            let total = cells.iter().map(|c| c.2).sum::<usize>().max(1);
            let mut before = 0;
            s.cells = cells
                .iter()
                .filter_map(|&(_, c, w)| {
                    let run = before * ctx.size / total;
                    before += w;
                    (run == ctx.rank).then_some(c as u32)
                })
                .collect();
        }
        Grids { sites, gp, gw }
    }

    /// Σ of `f` over the Gauss points of this rank's cells of `site`,
    /// summed over the ranks, and whether `f` found a point of another
    /// material on any rank (collective: an error on one rank, such as an
    /// MLS one, is agreed before the sums).
    fn sum<const N: usize>(
        &self,
        ctx: &Ctx,
        site: &Site,
        mut f: impl FnMut(&GaussPoint, &mut [f64; N]) -> Result<bool, crate::Error>,
    ) -> Result<([f64; N], bool), crate::Error> {
        let local = (|| -> Result<([f64; N], f64), crate::Error> {
            crate::parallel::injected_fault(ctx.rank, "fracture")?;
            let (mut sums, mut mixed) = ([0.0; N], 0.0);
            for &cell in &site.cells {
                site.points(cell as usize, &self.gp, &self.gw, |p| -> Result<(), crate::Error> {
                    if f(p, &mut sums)? {
                        mixed = 1.0;
                    }
                    Ok(())
                })?;
            }
            Ok((sums, mixed))
        })();
        let (sums, mixed) = ctx.agree(local)?;
        let sums = ctx.sum_vec(&sums);
        Ok((std::array::from_fn(|k| sums[k]), ctx.sum(mixed) > 0.0))
    }

    /// Balls that hold every point this rank's cells integrate at: the
    /// particles whose supports reach them are those the sums read.
    pub fn balls(&self) -> impl Iterator<Item = ([f64; 3], f64)> + '_ {
        self.sites.iter().flat_map(|s| s.cells.iter().filter_map(|&c| s.cell_ball(c as usize)))
    }
}

/// A sample point of a 3D front and its frame: e₁ out of the crack, n
/// the crack's normal, e₃ = e₁ × n along the front, κ its curvature (a
/// disc's rim: 1/a about `center`).
struct FrontPoint {
    p: [f64; 3],
    e1: [f64; 3],
    n: [f64; 3],
    e3: [f64; 3],
    kappa: f64,
}

impl FrontPoint {
    /// The sample points of a front: an edge's midpoint, 16 points round a rim.
    fn along(front: &crate::crack::Front, n: [f64; 3]) -> Vec<FrontPoint> {
        use crate::crack::Front;
        match *front {
            Front::Straight { a, b, e1 } => {
                let p = [0, 1, 2].map(|k| 0.5 * (a[k] + b[k]));
                vec![FrontPoint { p, e1, n, e3: crate::mesh::cross(e1, n), kappa: 0.0 }]
            }
            Front::Circle { center, radius, u, v } => (0..16)
                .map(|i| {
                    let (s, c) = (std::f64::consts::FRAC_PI_8 * i as f64).sin_cos();
                    let e1 = [0, 1, 2].map(|k| c * u[k] + s * v[k]);
                    let p = [0, 1, 2].map(|k| center[k] + radius * e1[k]);
                    FrontPoint { p, e1, n, e3: crate::mesh::cross(e1, n), kappa: 1.0 / radius }
                })
                .collect(),
        }
    }

    /// The point at (x₁, x₂) in the normal plane at arc length t along the
    /// front, and the frame (e₁, e₃) there.
    fn at(&self, x1: f64, x2: f64, t: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let (e1, e3, base) = if self.kappa == 0.0 {
            (self.e1, self.e3, [0, 1, 2].map(|k| self.p[k] + t * self.e3[k]))
        } else {
            // turning by −κt about n (e₃ = e₁ × n runs clockwise about n)
            let a = 1.0 / self.kappa;
            let (s, c) = (-t * self.kappa).sin_cos();
            let w = crate::mesh::cross(self.n, self.e1);
            let e1 = [0, 1, 2].map(|k| c * self.e1[k] + s * w[k]);
            let center = [0, 1, 2].map(|k| self.p[k] - a * self.e1[k]);
            (e1, crate::mesh::cross(e1, self.n), [0, 1, 2].map(|k| center[k] + a * e1[k]))
        };
        ([0, 1, 2].map(|k| base[k] + x1 * e1[k] + x2 * self.n[k]), e1, e3)
    }
}

/// The C¹ step of the weights: 1 up to half the size, 0 from the size on;
/// its value and derivative at distance d ≥ 0.
fn step(d: f64, size: f64) -> (f64, f64) {
    if d <= 0.5 * size {
        return (1.0, 0.0);
    }
    if d >= size {
        return (0.0, 0.0);
    }
    let t = (d - 0.5 * size) / (0.5 * size);
    (1.0 - 3.0 * t * t + 2.0 * t * t * t, 6.0 * t * (t - 1.0) / (0.5 * size))
}

/// The largest tube scale S (radius and half-length) around a front point
/// that lies inside the meshfree box and, coupled, in the core (α_II = 1),
/// by bisection over a set of the tube's points (collective).
fn largest_tube(ctx: &Ctx, mf: &MfDomain, glue: Option<&Glue>, fp: &FrontPoint) -> f64 {
    // the front point's patch (the region's box when it is one)
    let (min, max) = mf.spec.box_of(&[fp.p]);
    let fits = |s: f64| {
        for t in [-1.0, -0.5, 0.0, 0.5, 1.0] {
            for (r, k) in [(1.0, 16), (0.5, 8), (0.0, 1)] {
                for i in 0..k {
                    let (sn, cs) = (2.0 * std::f64::consts::PI * i as f64 / k as f64).sin_cos();
                    let (x, _, _) = fp.at(s * r * cs, s * r * sn, s * t);
                    if (0..3).any(|d| x[d] <= min[d] || x[d] >= max[d]) {
                        return false;
                    }
                    if glue.is_some_and(|g| g.alpha_ii(&x) < 1.0 - 1e-12) {
                        return false;
                    }
                }
            }
        }
        true
    };
    let (mut lo, mut hi) = (0.0, (0..3).map(|d| max[d] - min[d]).fold(0.0, f64::max));
    if fp.kappa > 0.0 {
        hi = hi.min(0.5 / fp.kappa);
    }
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if fits(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    -ctx.max(-lo)
}

/// The 3D grid: cells per side of the normal plane (even: the crack faces
/// x₂ = 0 are cell faces), cells along the front, Gauss points per direction.
const GRID_3D: usize = 16;
const ALONG_3D: usize = 8;
const GAUSS_3D: usize = 3;

/// A 3×3 tensor (a gradient or a stress) in the front's frame.
type T3 = [[f64; 3]; 3];

/// P_kj for k = 1 and the P_33 of the curvature term, for an auxiliary field
/// (ga, sa), or for J (aux None: σ_ij ∂u_i/∂x_k − W δ_kj, ε* the thermal
/// strain).
fn p_terms(s: &T3, g: &T3, aux: Option<(&T3, &T3)>, eps_star: f64) -> ([f64; 3], f64) {
    let pairs = || (0..3).flat_map(|i| (0..3).map(move |l| (i, l)));
    // σ : ε^aux, or W = ½ σ : (ε − ε* I) (once, not per entry)
    let w: f64 = match aux {
        Some((ga, _)) => pairs().map(|(i, l)| s[i][l] * 0.5 * (ga[i][l] + ga[l][i])).sum(),
        None => 0.5 * (pairs().map(|(i, l)| s[i][l] * 0.5 * (g[i][l] + g[l][i])).sum::<f64>() - eps_star * (s[0][0] + s[1][1] + s[2][2])),
    };
    let p = |k: usize, j: usize| -> f64 {
        let d = if k == j { w } else { 0.0 };
        match aux {
            Some((ga, sa)) => (0..3).map(|i| s[i][j] * ga[i][k] + sa[i][j] * g[i][k]).sum::<f64>() - d,
            None => (0..3).map(|i| s[i][j] * g[i][k]).sum::<f64>() - d,
        }
    };
    ([p(0, 0), p(0, 1), p(0, 2)], p(2, 2))
}

/// K_I, K_II, K_III and J at the sample points of every 3D front
/// (collective), at the front points of `grids`.
fn front_tips(
    ctx: &Ctx,
    mf: &MfDomain,
    grids: &Grids,
    thermal: Option<&Thermal>,
    coef: impl Fn(u32) -> [f64; 3] + Copy,
) -> Result<Vec<Tip>, crate::Error> {
    let (efg, mut ws) = (mf.efg(), Workspace::default());
    let mut out = Vec::new();
    for site in &grids.sites {
        let (index, At::Front(fp)) = (site.crack, &site.at) else { unreachable!("a 3D grid sits on a front") };
        let m = *mf.materials.at(&fp.p, 3);
        let heated = thermal.filter(|_| m.expansion != 0.0);
        let (mu, nu) = (m.mu, m.poisson);
        let (kappa_pl, e_prime) = (3.0 - 4.0 * nu, m.young / (1.0 - nu * nu));
        let radii = DOMAINS.map(|f| f * site.big);
        let rmax = radii[2];
        // per domain: Ī for the three auxiliary modes, and J
        let (sums, mixed) = grids.sum::<12>(ctx, site, |p, sums| {
            let (x1, x2, t, r, x, e1, e3, jac) = (p.x1, p.x2, p.t, p.r, p.x, p.e1, p.e3, p.jac);
            let other = !mf.materials.zones.is_empty() && *mf.materials.at(&x, 3) != m;
            let (_, gg) = efg.evaluate(&x, coef, &mut ws)?;
            // the gradient in the frame (e₁, n, e₃): Q G Qᵀ
            let q = [e1, fp.n, e3];
            let mut g = [[0.0; 3]; 3];
            for i in 0..3 {
                for j in 0..3 {
                    g[i][j] = (0..3).flat_map(|k| (0..3).map(move |l| (k, l))).map(|(k, l)| q[i][k] * gg[k][l] * q[j][l]).sum();
                }
            }
            let (dt, dt1) = heated.map_or((0.0, 0.0), |t| {
                let gt = t.gradient(&x, 3, GRADIENT_STEP * rmax);
                (t.dt(&x), (0..3).map(|k| gt[k] * e1[k]).sum())
            });
            let (eps_star, deps) = (m.expansion * dt, m.expansion * dt1);
            let s = m.stress_with_temperature(&g, 3, dt);
            let aux = |k1: f64, k2: f64, k3: f64| {
                let (_, w) = williams(k1, k2, mu, kappa_pl, x1, x2);
                let (_, w3) = crate::exact::antiplane(k3, mu, x1, x2);
                let ga = [[w[0][0], w[0][1], 0.0], [w[1][0], w[1][1], 0.0], [w3[0], w3[1], 0.0]];
                (ga, m.stress_of_gradient(&ga, 3))
            };
            let fields = [aux(1.0, 0.0, 0.0), aux(0.0, 1.0, 0.0), aux(0.0, 0.0, 1.0)];
            let mut p1 = [[0.0; 3]; 4];
            let mut p33 = [0.0; 4];
            let mut traces = [0.0; 4];
            for (m, (ga, sa)) in fields.iter().enumerate() {
                (p1[m], p33[m]) = p_terms(&s, &g, Some((ga, sa)), eps_star);
                traces[m] = sa[0][0] + sa[1][1] + sa[2][2];
            }
            (p1[3], p33[3]) = p_terms(&s, &g, None, eps_star);
            traces[3] = s[0][0] + s[1][1] + s[2][2];
            for (k, &rr) in radii.iter().enumerate() {
                let ((qr, dqr), (qs, dqs)) = (step(r, rr), step(t.abs(), rr));
                if qr * qs == 0.0 && dqr * qs == 0.0 && qr * dqs == 0.0 {
                    continue;
                }
                let dq = [
                    if r > 0.0 { qs * dqr * x1 / r } else { 0.0 },
                    if r > 0.0 { qs * dqr * x2 / r } else { 0.0 },
                    qr * dqs * t.signum() / jac,
                ];
                let curv = qr * qs * fp.kappa / jac;
                // the thermal term q σ_kk ∂ε*/∂x₁ (the module's notes)
                let heat = qr * qs * deps;
                for mode in 0..4 {
                    sums[4 * k + mode] += p.w * ((0..3).map(|j| p1[mode][j] * dq[j]).sum::<f64>() + curv * p33[mode] + heat * traces[mode]);
                }
            }
            Ok(other)
        })?;
        if mixed {
            return Err(crate::crack::CrackError::MixedTipDomain { index, tip: fp.p.to_vec(), radius: rmax }.into());
        }
        let domains: Vec<Domain> = (0..3)
            .map(|k| {
                let area = 1.5 * radii[k];
                Domain {
                    radius: radii[k],
                    k_i: e_prime * sums[4 * k] / (2.0 * area),
                    k_ii: e_prime * sums[4 * k + 1] / (2.0 * area),
                    k_iii: Some(mu * sums[4 * k + 2] / area),
                    j: sums[4 * k + 3] / area,
                }
            })
            .collect();
        let last = domains[2];
        let k3 = last.k_iii.expect("3D");
        out.push(Tip {
            crack: index,
            position: fp.p,
            direction: fp.e1,
            k_i: last.k_i,
            k_ii: last.k_ii,
            k_iii: Some(k3),
            tangent: Some(fp.e3),
            j: last.j,
            j_from_k: (last.k_i * last.k_i + last.k_ii * last.k_ii) / e_prime + k3 * k3 / (2.0 * mu),
            domains,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    // Requirement: the tube's coordinates on a circular front: the point at
    // (0, 0, t) stays on the rim, its e₃ is the rim's tangent dx/dt, e₁
    // points out of the disc, and dV = (1 + κx₁) dx₁ dx₂ dt (the finite
    // difference of the map's volume).
    #[test]
    fn a_circular_fronts_frame_follows_the_rim() {
        let (a, n) = (0.2, [0.0, 0.0, 1.0]);
        let front = crate::crack::Front::Circle { center: [0.0; 3], radius: a, u: [1.0, 0.0, 0.0], v: [0.0, 1.0, 0.0] };
        let pts = FrontPoint::along(&front, n);
        assert_eq!(pts.len(), 16);
        let fp = &pts[2];
        for t in [-0.05, 0.0, 0.03] {
            let (x, e1, e3) = fp.at(0.0, 0.0, t);
            assert!((x[0].hypot(x[1]) - a).abs() < 1e-14 && x[2] == 0.0, "{x:?}");
            assert!((e1[0] - x[0] / a).abs() < 1e-14 && (e1[1] - x[1] / a).abs() < 1e-14, "e1 {e1:?} at {x:?}");
            let h = 1e-6;
            let (xp, _, _) = fp.at(0.0, 0.0, t + h);
            let (xm, _, _) = fp.at(0.0, 0.0, t - h);
            for k in 0..3 {
                assert!(((xp[k] - xm[k]) / (2.0 * h) - e3[k]).abs() < 1e-8, "e3 {e3:?}");
            }
        }
        let (x1, x2, t, h) = (0.04, 0.01, 0.02, 1e-6);
        let d = |i: usize| {
            let mut p = [x1, x2, t];
            let mut m = p;
            p[i] += h;
            m[i] -= h;
            let (xp, xm) = (fp.at(p[0], p[1], p[2]).0, fp.at(m[0], m[1], m[2]).0);
            [0, 1, 2].map(|k| (xp[k] - xm[k]) / (2.0 * h))
        };
        let (c0, c1, c2) = (d(0), d(1), d(2));
        let vol = crate::mesh::dot(crate::mesh::cross(c0, c1), c2).abs();
        assert!((vol - (1.0 + x1 / a)).abs() < 1e-8, "{vol}");
    }

    // Requirement: a J grid's cell ball holds every Gauss point the cell
    // sums (on a straight tip and round a curved rim, where the map
    // stretches along the front), a cell without a ball has no points, and
    // a cell's work is its number of points.
    #[test]
    fn a_grid_cells_ball_holds_its_points() {
        let n = [0.0, 0.0, 1.0];
        let rim = crate::crack::Front::Circle { center: [0.0; 3], radius: 0.2, u: [1.0, 0.0, 0.0], v: [0.0, 1.0, 0.0] };
        let tip = Site { crack: 0, at: At::Tip { tip: [0.3, 0.1, 0.0], e1: [0.6, 0.8, 0.0] }, big: 0.05, cells: Vec::new() };
        let front = Site { crack: 0, at: At::Front(FrontPoint::along(&rim, n).remove(3)), big: 0.09, cells: Vec::new() };
        for (site, gauss) in [(tip, GAUSS), (front, GAUSS_3D)] {
            let (gp, gw) = crate::fe::quadrature::gauss_legendre(gauss);
            let (cells, along, _, _) = site.shape();
            let mut seen = 0;
            for cell in 0..cells * cells * along {
                let mut count = 0;
                let ball = site.cell_ball(cell);
                site.points(cell, &gp, &gw, |p| -> Result<(), ()> {
                    let (c, r) = ball.expect("a cell with points has a ball");
                    let d = (0..3).map(|k| (p.x[k] - c[k]).powi(2)).sum::<f64>().sqrt();
                    assert!(d <= r * (1.0 + 1e-12), "cell {cell}: a point {d} from the centre, radius {r}");
                    count += 1;
                    Ok(())
                })
                .unwrap();
                assert_eq!(site.work(cell, &gp), count, "cell {cell}");
                seen += count;
            }
            assert!(seen > 0);
        }
    }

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
