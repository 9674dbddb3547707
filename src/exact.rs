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
use crate::material::Material;

#[derive(Clone, Debug, PartialEq)]
pub enum Exact {
    Linear { offset: [f64; 3], gradient: [[f64; 3]; 3] },
    Trig { amplitude: [f64; 3], wavenumber: [f64; 3], phase: [f64; 3] },
    ModeI { tip: [f64; 3], k1: f64, mu: f64, kappa: f64 },
}

impl Exact {
    /// Mode I: u and ∇u at x (2D).
    fn mode_i(&self, x: &[f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
        let Exact::ModeI { tip, k1, mu, kappa } = *self else { unreachable!("mode_i is for ModeI") };
        let (dx, dy) = (x[0] - tip[0], x[1] - tip[1]);
        let r = dx.hypot(dy);
        let th = dy.atan2(dx);
        let (s, c) = (0.5 * th).sin_cos();
        let cc = k1 / (2.0 * mu * (2.0 * std::f64::consts::PI).sqrt());
        let (gx, gy) = (cc * c * (kappa - 1.0 + 2.0 * s * s), cc * s * (kappa + 1.0 - 2.0 * c * c));
        let dgx = cc * (-0.5 * s * (kappa - 1.0 + 2.0 * s * s) + 2.0 * s * c * c);
        let dgy = cc * (0.5 * c * (kappa + 1.0 - 2.0 * c * c) + 2.0 * c * s * s);
        let sr = r.sqrt();
        let u = [sr * gx, sr * gy, 0.0];
        let mut g = [[0.0; 3]; 3];
        if r > 0.0 {
            let (ct, st) = (th.cos(), th.sin());
            // f = √r g(θ): ∂x f = cosθ g/(2√r) − sinθ g'/√r, ∂y f = sinθ g/(2√r) + cosθ g'/√r
            for (i, (gi, dgi)) in [(gx, dgx), (gy, dgy)].into_iter().enumerate() {
                g[i][0] = (ct * gi * 0.5 - st * dgi) / sr;
                g[i][1] = (st * gi * 0.5 + ct * dgi) / sr;
            }
        }
        (u, g)
    }

    /// Scalar factor φ, its gradient and Hessian (trig only).
    fn phi(&self, x: &[f64; 3], dim: usize) -> (f64, [f64; 3], [[f64; 3]; 3]) {
        let Exact::Trig { wavenumber: k, phase: c, .. } = self else { unreachable!("phi is for trig") };
        let mut s = [1.0; 3];
        let mut co = [0.0; 3];
        for j in 0..dim {
            (s[j], co[j]) = (k[j] * x[j] + c[j]).sin_cos();
        }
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

    /// u(x) and its gradient G_ij = ∂u_i/∂x_j together.
    pub fn value_and_gradient(&self, x: &[f64; 3], dim: usize) -> ([f64; 3], [[f64; 3]; 3]) {
        match self {
            Exact::Linear { .. } => (self.displacement(x, dim), self.gradient(x, dim)),
            Exact::ModeI { .. } => self.mode_i(x),
            Exact::Trig { amplitude, .. } => {
                let (phi, g, _) = self.phi(x, dim);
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
            Exact::ModeI { .. } => u = self.mode_i(x).0,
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
            Exact::ModeI { .. } => gr = self.mode_i(x).1,
        }
        gr
    }

    /// Cauchy stress σ(u(x)).
    pub fn stress(&self, x: &[f64; 3], dim: usize, m: &Material) -> [[f64; 3]; 3] {
        m.stress_of_gradient(&self.gradient(x, dim), dim)
    }

    /// f = −div σ(u).
    pub fn body_force(&self, x: &[f64; 3], dim: usize, m: &Material) -> [f64; 3] {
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
