//! Manufactured solutions: an exact displacement u, from which the body
//! force f = −div σ(u), the tractions σ(u)n and the Dirichlet data follow.
//!
//! * `linear`: u = u0 + G x — the patch test; f = 0, σ constant.
//! * `trig`:   u = a φ(x), φ = Π_j sin(k_j x_j + c_j) over the dim coordinates.
//!   With H = ∇∇φ: div σ = (λ+μ) H a + μ tr(H) a, so f = −[(λ+μ) H a + μ tr(H) a].
//! * `mode_i` (2D): Williams' near-tip field of a straight crack along −x from
//!   the tip, stress intensity K_I, in polar (r, θ) about the tip:
//!   u = K_I/(2μ) √(r/2π) (cos(θ/2)(κ − 1 + 2 sin²(θ/2)), sin(θ/2)(κ + 1 − 2 cos²(θ/2))),
//!   κ = 3 − 4ν (plane strain) or (3 − ν)/(1 + ν) (plane stress); f = 0 and the
//!   crack faces are traction-free. ∇u is singular (r^{-1/2}) at the tip.
//! * `williams` (2D): the same crack with mode I and mode II together
//!   (K_I, K_II; method.md §7): an exact mixed-mode field.
//! * `griffith` (2D): the whole field of a straight crack of length 2a in
//!   an infinite plate under a remote stress (σ_xx, σ_yy, τ_xy), the crack at
//!   any angle: in the crack's frame (x₁ along it, z = x₁ + i x₂) Westergaard's
//!   Z = z/√(z² − a²) carries S = σ'_yy (mode I) and T = τ' (mode II),
//!   2μ u₁ = (κ−1)/2 Re(S w) − x₂ Im(S Z) + (κ+1)/2 Im(T w) + x₂ Re(T Z),
//!   2μ u₂ = (κ+1)/2 Im(S w) − x₂ Re(S Z) − (κ−1)/2 Re(T w) − x₂ Im(T Z),
//!   w = √(z² − a²), plus the uniform σ'_xx − S along the crack. At both
//!   tips K_I = S√(πa) and K_II = T√(πa); f = 0 and the faces are free.
//! * any of these plus the free expansion of a temperature linear in x, or
//!   in 2D a harmonic quadratic (`exact.free_expansion`): with ε*(x) = b +
//!   a·x the isotropic thermal strain (in the plane for 2D,
//!   [`Material::thermal_strain`]), the field u*_i = ε*(x) x_i − ½ a_i |x|²
//!   has ∇u* = ε* I + (x ⊗ a − a ⊗ x); a quadratic part Re(k z²) of ε* (z =
//!   x + iy) adds u*_x + i u*_y = k z³/3 (analytic: its strain is
//!   Re(k z²) I). The strain is ε* I, so it adds no stress: the heated body carries the
//!   base field's stress, body force and tractions (the crack faces stay
//!   free, K and J are the base field's). Only plane strain's σ_zz, which
//!   holds the body in z, changes, by −E α ΔT.
use crate::material::Material;

/// A base point of [`Exact::value_and_gradient_near`].
#[derive(Clone, Copy, Debug)]
pub struct Near {
    x0: [f64; 3],
    s: [f64; 3],
    c: [f64; 3],
}

/// sin δ and cos δ by their Taylor series for |δ| ≤ 1/4: to δ⁷ and δ⁸ for
/// |δ| ≤ 1/32 (a cell's points about its centroid, on any mesh fine enough
/// for the field), to δ¹¹ and δ¹² beyond; the remainders stay below 3e-18.
/// None for |δ| > 1/4.
#[inline(always)]
fn small_sin_cos(delta: f64) -> Option<(f64, f64)> {
    // Horner in z = δ² with the coefficients ±1/n! (multiplications only)
    const S: [f64; 5] = [-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0, -1.0 / 39916800.0];
    const C: [f64; 6] = [-1.0 / 2.0, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0, 1.0 / 479001600.0];
    let z = delta * delta;
    if delta.abs() <= 1.0 / 32.0 {
        // remainders δ⁹/9! < 8e-20 and δ¹⁰/10! < 3e-22
        let sin = delta * (1.0 + z * (S[0] + z * (S[1] + z * S[2])));
        let cos = 1.0 + z * (C[0] + z * (C[1] + z * (C[2] + z * C[3])));
        return Some((sin, cos));
    }
    if delta.abs() > 0.25 {
        return None;
    }
    let sin = delta * (1.0 + z * (S[0] + z * (S[1] + z * (S[2] + z * (S[3] + z * S[4])))));
    let cos = 1.0 + z * (C[0] + z * (C[1] + z * (C[2] + z * (C[3] + z * (C[4] + z * C[5])))));
    Some((sin, cos))
}

#[derive(Clone, Debug, PartialEq)]
pub enum Exact {
    Linear {
        offset: [f64; 3],
        gradient: [[f64; 3]; 3],
    },
    Trig {
        amplitude: [f64; 3],
        wavenumber: [f64; 3],
        phase: [f64; 3],
    },
    /// A crack of half-length `a` at `angle` (radians from x) about
    /// `center`, in an infinite plate under the remote stress `remote` =
    /// (σ_xx, σ_yy, τ_xy) (kind `griffith`).
    Griffith {
        center: [f64; 3],
        a: f64,
        angle: f64,
        remote: [f64; 3],
        mu: f64,
        kappa: f64,
    },
    /// Williams' near-tip field, K_I = k1 and K_II = k2 (kinds `mode_i`,
    /// `williams`); in 3D with the front along z and the antiplane K_III = k3.
    Williams {
        tip: [f64; 3],
        k1: f64,
        k2: f64,
        k3: f64,
        mu: f64,
        kappa: f64,
    },
    /// `base` plus the stress-free expansion of ε*(x) = e ΔT(x), e =
    /// `per_dt[0]` in 2D, `per_dt[1]` in 3D ([`Material::thermal_strain`]:
    /// the dimension is known when the field is evaluated).
    Expanded {
        base: Box<Exact>,
        dt: crate::thermal::Compatible,
        per_dt: [f64; 2],
    },
}

impl Exact {
    /// The free expansion's u* and ∇u* at x for ε* = e ΔT (see the
    /// module's notes): the linear part's, plus in 2D the quadratic part's
    /// u*_x + i u*_y = e (c − i d/2) z³/3, whose strain is
    /// Re(e (c − i d/2) z²) I = e (c (x² − y²) + d x y) I.
    fn expansion_at(dt: &crate::thermal::Compatible, e: f64, x: &[f64; 3], dim: usize) -> ([f64; 3], [[f64; 3]; 3]) {
        let (b, a) = (e * dt.b, dt.a.map(|v| e * v));
        let lin: f64 = b + (0..dim).map(|k| a[k] * x[k]).sum::<f64>();
        let r2: f64 = (0..dim).map(|k| x[k] * x[k]).sum();
        let (mut u, mut g) = ([0.0; 3], [[0.0; 3]; 3]);
        for i in 0..dim {
            u[i] = lin * x[i] - 0.5 * a[i] * r2;
            for j in 0..dim {
                g[i][j] = a[j] * x[i] - a[i] * x[j] + if i == j { lin } else { 0.0 };
            }
        }
        if dim == 2 && (dt.c != 0.0 || dt.d != 0.0) {
            let k = Cx(e * dt.c, -0.5 * e * dt.d);
            let z = Cx(x[0], x[1]);
            let z2 = z.mul(z);
            let (f, fp) = (k.mul(z2.mul(z)).scale(1.0 / 3.0), k.mul(z2));
            u[0] += f.0;
            u[1] += f.1;
            // ∂/∂x = F', ∂/∂y = i F'
            g[0][0] += fp.0;
            g[1][0] += fp.1;
            g[0][1] -= fp.1;
            g[1][1] += fp.0;
        }
        (u, g)
    }

    /// The base field's (u, ∇u) plus the free expansion's.
    fn plus_expansion(
        base: ([f64; 3], [[f64; 3]; 3]),
        (dt, per_dt): (&crate::thermal::Compatible, &[f64; 2]),
        x: &[f64; 3],
        dim: usize,
    ) -> ([f64; 3], [[f64; 3]; 3]) {
        let ((mut u, mut g), (ue, ge)) = (base, Self::expansion_at(dt, per_dt[usize::from(dim == 3)], x, dim));
        for i in 0..dim {
            u[i] += ue[i];
            for j in 0..dim {
                g[i][j] += ge[i][j];
            }
        }
        (u, g)
    }

    /// Williams' field: u and ∇u at x (2D), the crack along −x from the tip.
    fn williams_at(&self, x: &[f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
        let Exact::Williams { tip, k1, k2, k3, mu, kappa } = *self else { unreachable!("williams_at is for Williams") };
        let (x1, x2) = (x[0] - tip[0], x[1] - tip[1]);
        let (u, g) = williams(k1, k2, mu, kappa, x1, x2);
        let (u3, g3) = antiplane(k3, mu, x1, x2);
        ([u[0], u[1], u3], [[g[0][0], g[0][1], 0.0], [g[1][0], g[1][1], 0.0], [g3[0], g3[1], 0.0]])
    }

    /// The Griffith field: u and ∇u at x (2D).
    fn griffith_at(&self, x: &[f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
        let Exact::Griffith { center, a, angle, remote, mu, kappa } = *self else { unreachable!("griffith_at is for Griffith") };
        let (c, s) = (angle.cos(), angle.sin());
        // the crack's frame: x' = R (x − center), R = [[c, s], [−s, c]]
        let (dx, dy) = (x[0] - center[0], x[1] - center[1]);
        let (x1, x2) = (c * dx + s * dy, -s * dx + c * dy);
        let [sxx, syy, txy] = remote;
        // Σ' = R Σ Rᵀ
        let p = c * c * sxx + 2.0 * c * s * txy + s * s * syy;
        let q = s * s * sxx - 2.0 * c * s * txy + c * c * syy;
        let t = -c * s * sxx + (c * c - s * s) * txy + c * s * syy;
        let (ul, gl) = griffith(a, p, q, t, mu, kappa, x1, x2);
        // back: u = Rᵀ u', ∇u = Rᵀ ∇u' R
        let u = [c * ul[0] - s * ul[1], s * ul[0] + c * ul[1], 0.0];
        let rt = [[c, -s], [s, c]];
        let r = [[c, s], [-s, c]];
        let mut g = [[0.0; 3]; 3];
        for i in 0..2 {
            for j in 0..2 {
                g[i][j] = (0..2).flat_map(|k| (0..2).map(move |l| (k, l))).map(|(k, l)| rt[i][k] * gl[k][l] * r[l][j]).sum();
            }
        }
        (u, g)
    }

    /// Scalar factor φ, its gradient and Hessian (trig only). Inlined, so
    /// that the callers that drop the Hessian (the error norms at every
    /// quadrature point) do not compute it.
    #[inline(always)]
    fn phi(&self, x: &[f64; 3], dim: usize) -> (f64, [f64; 3], [[f64; 3]; 3]) {
        let Exact::Trig { wavenumber: k, .. } = self else { unreachable!("phi is for trig") };
        let n = self.near(x, dim);
        Self::phi_of(k, &n.s, &n.c, dim)
    }

    /// φ, its gradient and Hessian from the sines and cosines of
    /// k_j x_j + c_j.
    #[inline(always)]
    fn phi_of(k: &[f64; 3], s: &[f64; 3], co: &[f64; 3], dim: usize) -> (f64, [f64; 3], [[f64; 3]; 3]) {
        // products of the sines over the coordinates other than `skip`
        let prod_except = |a: usize, b: usize| (0..dim).filter(|&j| j != a && j != b).map(|j| s[j]).product::<f64>();
        let phi = prod_except(usize::MAX, usize::MAX);
        let mut g = [0.0; 3];
        let mut h = [[0.0; 3]; 3];
        for j in 0..dim {
            g[j] = k[j] * co[j] * prod_except(j, usize::MAX);
            for l in 0..dim {
                h[j][l] = if j == l { -k[j] * k[j] * phi } else { k[j] * k[l] * co[j] * co[l] * prod_except(j, l) };
            }
        }
        (phi, g, h)
    }

    /// The base of [`Exact::value_and_gradient_near`] at `x0`: a trig
    /// field's sines and cosines there (and `Exact::phi`'s).
    #[inline(always)]
    pub fn near(&self, x0: &[f64; 3], dim: usize) -> Near {
        let mut n = Near { x0: *x0, s: [1.0; 3], c: [0.0; 3] };
        if let Exact::Expanded { base, .. } = self {
            return base.near(x0, dim);
        }
        if let Exact::Trig { wavenumber: k, phase: c, .. } = self {
            for j in 0..dim {
                (n.s[j], n.c[j]) = (k[j] * x0[j] + c[j]).sin_cos();
            }
        }
        n
    }

    /// [`Exact::value_and_gradient`] at a point x near `near.x0` (one cell's
    /// quadrature points about its centroid): a trig field takes
    /// sin(θ₀ + δ) = sin θ₀ cos δ + cos θ₀ sin δ, with sin δ and cos δ
    /// from their Taylor series while |δ| = |k_j (x_j − x0_j)| ≤ 1/4
    /// (remainders below 3e-18), and the library's sin_cos otherwise. The
    /// same values to round-off, at a fraction of the cost (the error norms:
    /// 14 points per tetrahedron).
    #[inline(always)]
    pub fn value_and_gradient_near(&self, near: &Near, x: &[f64; 3], dim: usize) -> ([f64; 3], [[f64; 3]; 3]) {
        match self {
            Exact::Expanded { base, dt, per_dt } => Self::plus_expansion(base.trig_near(near, x, dim), (dt, per_dt), x, dim),
            _ => self.trig_near(near, x, dim),
        }
    }

    /// [`Exact::value_and_gradient_near`] of a field that is not expanded
    /// (not recursive, so that it inlines into the quadrature loops and
    /// their dimension is a constant there).
    #[inline(always)]
    fn trig_near(&self, near: &Near, x: &[f64; 3], dim: usize) -> ([f64; 3], [[f64; 3]; 3]) {
        let Exact::Trig { amplitude, wavenumber: k, phase: c } = self else { return self.value_and_gradient(x, dim) };
        let (mut s, mut co) = ([1.0; 3], [0.0; 3]);
        for j in 0..dim {
            let delta = k[j] * (x[j] - near.x0[j]);
            (s[j], co[j]) = match small_sin_cos(delta) {
                Some((sd, cd)) => (near.s[j] * cd + near.c[j] * sd, near.c[j] * cd - near.s[j] * sd),
                None => (k[j] * x[j] + c[j]).sin_cos(),
            };
        }
        let (phi, g, _) = Self::phi_of(k, &s, &co, dim);
        Self::trig_value_and_gradient(amplitude, phi, &g, dim)
    }

    /// u = a φ and G = a ⊗ ∇φ of a trig field.
    #[inline(always)]
    fn trig_value_and_gradient(amplitude: &[f64; 3], phi: f64, g: &[f64; 3], dim: usize) -> ([f64; 3], [[f64; 3]; 3]) {
        let mut u = [0.0; 3];
        let mut gr = [[0.0; 3]; 3];
        for i in 0..dim {
            u[i] = amplitude[i] * phi;
            for j in 0..dim {
                gr[i][j] = amplitude[i] * g[j];
            }
        }
        (u, gr)
    }

    /// u(x) and its gradient G_ij = ∂u_i/∂x_j together.
    pub fn value_and_gradient(&self, x: &[f64; 3], dim: usize) -> ([f64; 3], [[f64; 3]; 3]) {
        match self {
            Exact::Linear { .. } => (self.displacement(x, dim), self.gradient(x, dim)),
            Exact::Williams { .. } => self.williams_at(x),
            Exact::Griffith { .. } => self.griffith_at(x),
            Exact::Expanded { base, dt, per_dt } => Self::plus_expansion(base.value_and_gradient(x, dim), (dt, per_dt), x, dim),
            Exact::Trig { amplitude, .. } => {
                let (phi, g, _) = self.phi(x, dim);
                Self::trig_value_and_gradient(amplitude, phi, &g, dim)
            }
        }
    }

    pub fn displacement(&self, x: &[f64; 3], dim: usize) -> [f64; 3] {
        let mut u = [0.0; 3];
        match self {
            Exact::Linear { offset, gradient } => {
                for i in 0..dim {
                    u[i] = offset[i] + (0..dim).map(|j| gradient[i][j] * x[j]).sum::<f64>();
                }
            }
            Exact::Trig { amplitude, .. } => {
                let (phi, _, _) = self.phi(x, dim);
                for i in 0..dim {
                    u[i] = amplitude[i] * phi;
                }
            }
            Exact::Williams { .. } => u = self.williams_at(x).0,
            Exact::Griffith { .. } => u = self.griffith_at(x).0,
            Exact::Expanded { .. } => u = self.value_and_gradient(x, dim).0,
        }
        u
    }

    /// G_ij = ∂u_i/∂x_j.
    pub fn gradient(&self, x: &[f64; 3], dim: usize) -> [[f64; 3]; 3] {
        let mut gr = [[0.0; 3]; 3];
        match self {
            Exact::Linear { gradient, .. } => {
                for i in 0..dim {
                    gr[i][..dim].copy_from_slice(&gradient[i][..dim]);
                }
            }
            Exact::Trig { amplitude, .. } => {
                let (_, g, _) = self.phi(x, dim);
                for i in 0..dim {
                    for j in 0..dim {
                        gr[i][j] = amplitude[i] * g[j];
                    }
                }
            }
            Exact::Williams { .. } => gr = self.williams_at(x).1,
            Exact::Griffith { .. } => gr = self.griffith_at(x).1,
            Exact::Expanded { .. } => gr = self.value_and_gradient(x, dim).1,
        }
        gr
    }

    /// Cauchy stress σ(u(x)) without heat (of an `Expanded` field, the
    /// stress of its whole gradient: heated, [`Exact::stress_with_temperature`]
    /// gives the base field's).
    pub fn stress(&self, x: &[f64; 3], dim: usize, m: &Material) -> [[f64; 3]; 3] {
        m.stress_of_gradient(&self.gradient(x, dim), dim)
    }

    /// σ of the exact field under a scene's thermal strain (the traction
    /// that holds the exact displacement with the body heated).
    pub fn stress_with_temperature(
        &self,
        x: &[f64; 3],
        dim: usize,
        m: &Material,
        thermal: Option<&crate::thermal::Thermal>,
    ) -> [[f64; 3]; 3] {
        m.stress_with_temperature(&self.gradient(x, dim), dim, crate::thermal::dt(thermal, x))
    }

    /// f = −div σ(u).
    pub fn body_force(&self, x: &[f64; 3], dim: usize, m: &Material) -> [f64; 3] {
        if let Exact::Expanded { base, .. } = self {
            // the expansion's strain is ε* I: it adds no stress
            return base.body_force(x, dim, m);
        }
        let mut f = [0.0; 3];
        if let Exact::Trig { amplitude: a, .. } = self {
            let (_, _, h) = self.phi(x, dim);
            let (lam, mu) = (m.lambda_eff(), m.mu);
            let tr: f64 = (0..dim).map(|j| h[j][j]).sum();
            for i in 0..dim {
                let ha: f64 = (0..dim).map(|j| h[i][j] * a[j]).sum();
                f[i] = -((lam + mu) * ha + mu * tr * a[i]);
            }
        }
        f
    }
}

/// A complex number (x, y), for the Griffith field.
#[derive(Clone, Copy, Debug)]
struct Cx(f64, f64);

impl Cx {
    fn mul(self, o: Cx) -> Cx {
        Cx(self.0 * o.0 - self.1 * o.1, self.0 * o.1 + self.1 * o.0)
    }
    fn div(self, o: Cx) -> Cx {
        let d = o.0 * o.0 + o.1 * o.1;
        Cx((self.0 * o.0 + self.1 * o.1) / d, (self.1 * o.0 - self.0 * o.1) / d)
    }
    /// The principal square root (cut along the negative real axis).
    fn sqrt(self) -> Cx {
        let r = self.0.hypot(self.1);
        let re = (0.5 * (r + self.0)).max(0.0).sqrt();
        let im = (0.5 * (r - self.0)).max(0.0).sqrt();
        Cx(re, if self.1 < 0.0 { -im } else { im })
    }
    fn scale(self, k: f64) -> Cx {
        Cx(k * self.0, k * self.1)
    }
}

/// The Griffith crack (−a, a) × {0} in its own frame under the remote
/// σ'_xx = p, σ'_yy = q, τ' = t: u and ∇u at (x₁, x₂) (Westergaard).
pub fn griffith(a: f64, p: f64, q: f64, t: f64, mu: f64, kappa: f64, x1: f64, x2: f64) -> ([f64; 2], [[f64; 2]; 2]) {
    let z = Cx(x1, x2);
    // w = √(z − a) √(z + a): cut on [−a, a] only, w ~ z far away
    let w = Cx(x1 - a, x2).sqrt().mul(Cx(x1 + a, x2).sqrt());
    let zz = z.div(w);
    let dz = Cx(-a * a, 0.0).div(w.mul(w).mul(w));
    let (sw, sz, sd) = (w.scale(q), zz.scale(q), dz.scale(q));
    let (tw, tz, td) = (w.scale(t), zz.scale(t), dz.scale(t));
    let y = x2;
    let m2 = 2.0 * mu;
    let (km, kp) = (0.5 * (kappa - 1.0), 0.5 * (kappa + 1.0));
    // the uniform stress p − q along the crack (Westergaard's mode I is biaxial)
    let e = p - q;
    let (exx, eyy) = (e * (kappa + 1.0) / (8.0 * mu), e * (kappa - 3.0) / (8.0 * mu));
    let u = [(km * sw.0 - y * sz.1 + kp * tw.1 + y * tz.0) / m2 + exx * x1, (kp * sw.1 - y * sz.0 - km * tw.0 - y * tz.1) / m2 + eyy * x2];
    let g = [
        [(km * sz.0 - y * sd.1 + kp * tz.1 + y * td.0) / m2 + exx, (-kp * sz.1 - y * sd.0 + 0.5 * (kappa + 3.0) * tz.0 - y * td.1) / m2],
        [(kp * sz.1 - y * sd.0 - km * tz.0 - y * td.1) / m2, (km * sz.0 + y * sd.1 + 0.5 * (kappa - 3.0) * tz.1 - y * td.0) / m2 + eyy],
    ];
    (u, g)
}

/// The antiplane (mode III) near-front field of K_III = k3 in the front's
/// frame (x₃ along the front): u₃ = (k3/μ) √(2r/π) sin(θ/2) and (∂u₃/∂x₁,
/// ∂u₃/∂x₂) = k3/(μ√(2πr)) (−sin(θ/2), cos(θ/2)); σ₃₂ = k3/√(2πr) ahead of it.
pub fn antiplane(k3: f64, mu: f64, x1: f64, x2: f64) -> (f64, [f64; 2]) {
    let r = x1.hypot(x2);
    let (s, c) = (0.5 * x2.atan2(x1)).sin_cos();
    let u = k3 / mu * (2.0 * r / std::f64::consts::PI).sqrt() * s;
    if r == 0.0 {
        return (u, [0.0; 2]);
    }
    let a = k3 / (mu * (2.0 * std::f64::consts::PI * r).sqrt());
    (u, [-a * s, a * c])
}

/// Williams' near-tip field of K_I = k1, K_II = k2 in the tip's frame, at
/// (x₁, x₂): the displacement and its gradient (method.md §7).
pub fn williams(k1: f64, k2: f64, mu: f64, kappa: f64, x1: f64, x2: f64) -> ([f64; 2], [[f64; 2]; 2]) {
    let r = x1.hypot(x2);
    let th = x2.atan2(x1);
    let (s, c) = (0.5 * th).sin_cos();
    let a = 1.0 / (2.0 * mu * (2.0 * std::f64::consts::PI).sqrt());
    // u_i = √r g_i(θ), with g_i and dg_i/dθ
    let g = [
        a * (k1 * c * (kappa - 1.0 + 2.0 * s * s) + k2 * s * (kappa + 1.0 + 2.0 * c * c)),
        a * (k1 * s * (kappa + 1.0 - 2.0 * c * c) - k2 * c * (kappa - 1.0 - 2.0 * s * s)),
    ];
    let dg = [
        a * (k1 * (-0.5 * s * (kappa - 1.0 + 2.0 * s * s) + 2.0 * s * c * c)
            + k2 * (0.5 * c * (kappa + 1.0 + 2.0 * c * c) - 2.0 * s * s * c)),
        a * (k1 * (0.5 * c * (kappa + 1.0 - 2.0 * c * c) + 2.0 * c * s * s)
            - k2 * (-0.5 * s * (kappa - 1.0 - 2.0 * s * s) - 2.0 * s * c * c)),
    ];
    let sr = r.sqrt();
    let mut grad = [[0.0; 2]; 2];
    if r > 0.0 {
        let (ct, st) = (th.cos(), th.sin());
        for i in 0..2 {
            grad[i][0] = (ct * g[i] * 0.5 - st * dg[i]) / sr;
            grad[i][1] = (st * g[i] * 0.5 + ct * dg[i]) / sr;
        }
    }
    ([sr * g[0], sr * g[1]], grad)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The free expansion carries no stress: heated by its linear ΔT, the
    /// expanded field's stress is the base field's, in plane strain (in the
    /// plane), plane stress and 3D; its gradient is its displacement's (central
    /// differences), near a base point too.
    #[test]
    fn a_freely_expanded_field_carries_the_base_fields_stress() {
        let base = Exact::Trig { amplitude: [0.01, -0.02, 0.015], wavenumber: [1.3, 1.1, 4.0], phase: [0.3, 0.5, 0.7] };
        let (tb, ta) = (15.0, [40.0, -25.0, 10.0]);
        // in 2D with a harmonic quadratic part too
        let quad = |dim: usize| if dim == 2 { (30.0, -20.0) } else { (0.0, 0.0) };
        for (dim, plane_stress) in [(2, false), (2, true), (3, false)] {
            let m = Material::new(1000.0, 0.3, plane_stress).with_expansion(2e-5);
            let (c, d) = quad(dim);
            let compat = crate::thermal::Compatible { b: tb, a: ta, c, d };
            let ex = Exact::Expanded { base: Box::new(base.clone()), dt: compat, per_dt: [m.thermal_strain(2), m.thermal_strain(3)] };
            let x = [0.3, -0.7, 0.45];
            let dt = compat.at(&x, dim);
            let (s0, s1) = (m.stress_of_gradient(&base.gradient(&x, dim), dim), m.stress_with_temperature(&ex.gradient(&x, dim), dim, dt));
            // plane strain holds the body in z: σ_zz takes −E α ΔT
            let zz = if dim == 2 && !plane_stress { -m.young * m.expansion * dt } else { 0.0 };
            assert!((s1[2][2] - s0[2][2] - zz).abs() < 1e-12, "σ_zz {} against {} + {zz}", s1[2][2], s0[2][2]);
            for i in 0..dim {
                for j in 0..dim {
                    assert!(
                        (s0[i][j] - s1[i][j]).abs() < 1e-12,
                        "dim {dim}, plane stress {plane_stress}: σ_{i}{j} {} against {}",
                        s1[i][j],
                        s0[i][j]
                    );
                }
            }
            let (u, g) = ex.value_and_gradient(&x, dim);
            let (un, gn) = ex.value_and_gradient_near(&ex.near(&[0.28, -0.69, 0.4], dim), &x, dim);
            let h = 1e-6;
            for j in 0..dim {
                let (mut a, mut b) = (x, x);
                a[j] += h;
                b[j] -= h;
                let (ua, ub) = (ex.displacement(&a, dim), ex.displacement(&b, dim));
                for i in 0..dim {
                    assert!((g[i][j] - (ua[i] - ub[i]) / (2.0 * h)).abs() < 1e-8, "∂u_{i}/∂x_{j}");
                    assert!((gn[i][j] - g[i][j]).abs() < 1e-15 && (un[i] - u[i]).abs() < 1e-15);
                }
            }
        }
    }

    #[test]
    fn the_trig_field_near_a_base_point_is_the_field_to_round_off() {
        let e = Exact::Trig { amplitude: [0.01, -0.02, 0.015], wavenumber: [1.3, 1.1, 4.0], phase: [0.3, 0.5, 0.7] };
        let x0 = [0.2, 0.7, 0.4];
        for dim in [2, 3] {
            let near = e.near(&x0, dim);
            // a cell's points (|δ| ≤ 1/4) and points beyond, where the library's sin_cos takes over
            for (i, h) in [1e-3, 1e-2, 6e-3, 0.1, 0.5, 2.0].into_iter().enumerate() {
                let x = [x0[0] + h, x0[1] - 0.7 * h, x0[2] + 0.3 * h * (i as f64 - 2.0)];
                let ((u, g), (un, gn)) = (e.value_and_gradient(&x, dim), e.value_and_gradient_near(&near, &x, dim));
                // a few ulps of the field's scale, |a| and |a| k (the angles
                // k x + c themselves carry an ulp of their size, 2.3 here)
                let (su, sg) = (0.02 * 1e-15, 0.02 * 4.0 * 1e-15);
                for a in 0..dim {
                    assert!((u[a] - un[a]).abs() <= su, "{dim}D, h {h}: u_{a} {} against {}", un[a], u[a]);
                    for b in 0..dim {
                        assert!((g[a][b] - gn[a][b]).abs() <= sg, "{dim}D, h {h}: G_{a}{b} {} against {}", gn[a][b], g[a][b]);
                    }
                }
            }
        }
        // the series at their bounds
        for delta in [1.0 / 32.0, 0.25, -0.25] {
            let (s, c) = small_sin_cos(delta).unwrap();
            assert!((s - delta.sin()).abs() < 1e-16 && (c - delta.cos()).abs() < 1e-16, "δ = {delta}");
        }
        assert!(small_sin_cos(0.2501).is_none());
    }

    const A: f64 = 0.3;
    const MAT: (f64, f64) = (1000.0, 0.3);

    fn field() -> (Material, f64) {
        let m = Material::new(MAT.0, MAT.1, false);
        (m, 3.0 - 4.0 * MAT.1)
    }

    fn stress(m: &Material, g: &[[f64; 2]; 2]) -> [f64; 3] {
        let s = m.stress_of_gradient(&[[g[0][0], g[0][1], 0.0], [g[1][0], g[1][1], 0.0], [0.0; 3]], 2);
        [s[0][0], s[1][1], s[0][1]]
    }

    #[test]
    fn the_griffith_gradient_is_the_derivative_of_its_displacement() {
        let (m, kappa) = field();
        let (p, q, t) = (0.4, 1.0, 0.7);
        for &(x1, x2) in &[(0.1, 0.2), (-0.5, 0.05), (0.31, -0.01), (2.0, -1.5), (0.0, -0.4)] {
            let (_, g) = griffith(A, p, q, t, m.mu, kappa, x1, x2);
            let h = 1e-6;
            for j in 0..2 {
                let (dp, dm) = if j == 0 { ((x1 + h, x2), (x1 - h, x2)) } else { ((x1, x2 + h), (x1, x2 - h)) };
                let up = griffith(A, p, q, t, m.mu, kappa, dp.0, dp.1).0;
                let um = griffith(A, p, q, t, m.mu, kappa, dm.0, dm.1).0;
                for i in 0..2 {
                    let fd = (up[i] - um[i]) / (2.0 * h);
                    assert!((fd - g[i][j]).abs() < 1e-6 * (1.0 + g[i][j].abs()), "∂u{i}/∂x{j} at ({x1}, {x2}): {fd} against {}", g[i][j]);
                }
            }
        }
    }

    #[test]
    fn the_griffith_field_has_free_faces_and_the_remote_stress() {
        let (m, kappa) = field();
        let (p, q, t) = (0.4, 1.0, 0.7);
        for &x1 in &[-0.25, -0.1, 0.0, 0.15, 0.29] {
            for x2 in [1e-12, -1e-12] {
                let s = stress(&m, &griffith(A, p, q, t, m.mu, kappa, x1, x2).1);
                assert!(s[1].abs() < 1e-8 && s[2].abs() < 1e-8, "face traction at ({x1}, {x2}): {s:?}");
            }
        }
        let s = stress(&m, &griffith(A, p, q, t, m.mu, kappa, 3e3, 4e3).1);
        for (got, want) in s.iter().zip([p, q, t]) {
            assert!((got - want).abs() < 1e-6, "remote stress {s:?} against {:?}", [p, q, t]);
        }
    }

    #[test]
    fn near_the_tips_griffith_is_williams_with_k_of_s_and_t_times_root_pi_a() {
        let (m, kappa) = field();
        let (p, q, t) = (0.4, 1.0, 0.7);
        let (k1, k2) = (q * (std::f64::consts::PI * A).sqrt(), t * (std::f64::consts::PI * A).sqrt());
        let r = 1e-9 * A;
        for th in [-2.5f64, -1.0, 0.3, 1.7, 2.9] {
            // the right tip, and the left one in its own frame (e1 = −x, e2 = −y)
            for side in [1.0, -1.0] {
                let (x1, x2) = (side * (A + r * th.cos()), side * r * th.sin());
                let (_, g) = griffith(A, p, q, t, m.mu, kappa, x1, x2);
                let (_, w) = williams(k1, k2, m.mu, kappa, r * th.cos(), r * th.sin());
                let scale = w.iter().flatten().fold(0.0f64, |a, b| a.max(b.abs()));
                for i in 0..2 {
                    for j in 0..2 {
                        // a 180° turn of the frame leaves ∇u as it is
                        assert!((g[i][j] - w[i][j]).abs() < 1e-3 * scale, "side {side}, θ {th}: ∇u {g:?} against Williams {w:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn the_inclined_griffith_field_rotates_as_a_tensor() {
        let (m, kappa) = field();
        let e = Exact::Griffith { center: [0.2, -0.1, 0.0], a: A, angle: 0.5, remote: [0.0, 1.0, 0.0], mu: m.mu, kappa };
        let (_, g) = e.value_and_gradient(&[1e3, 2e3, 0.0], 2);
        let s = m.stress_of_gradient(&g, 2);
        assert!((s[0][0]).abs() < 1e-6 && (s[1][1] - 1.0).abs() < 1e-6 && s[0][1].abs() < 1e-6, "{s:?}");
    }
}
