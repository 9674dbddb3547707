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
use crate::material::Material;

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
    /// Williams' near-tip field, K_I = k1 and K_II = k2 (kinds `mode_i`, `williams`).
    Williams {
        tip: [f64; 3],
        k1: f64,
        k2: f64,
        mu: f64,
        kappa: f64,
    },
}

impl Exact {
    /// Williams' field: u and ∇u at x (2D), the crack along −x from the tip.
    fn williams_at(&self, x: &[f64; 3]) -> ([f64; 3], [[f64; 3]; 3]) {
        let Exact::Williams { tip, k1, k2, mu, kappa } = *self else { unreachable!("williams_at is for Williams") };
        let (u, g) = williams(k1, k2, mu, kappa, x[0] - tip[0], x[1] - tip[1]);
        ([u[0], u[1], 0.0], [[g[0][0], g[0][1], 0.0], [g[1][0], g[1][1], 0.0], [0.0; 3]])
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
            Exact::Williams { .. } => self.williams_at(x),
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
            Exact::Williams { .. } => u = self.williams_at(x).0,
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
