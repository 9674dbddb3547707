//! Isotropic linear elasticity: the material law shared by both subdomains.

/// Isotropic linear elastic material.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Material {
    pub young: f64,
    pub poisson: f64,
    pub plane_stress: bool,
    pub lambda: f64,
    pub mu: f64,
}

impl Material {
    pub fn new(young: f64, poisson: f64, plane_stress: bool) -> Material {
        let lambda = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
        let mu = young / (2.0 * (1.0 + poisson));
        Material { young, poisson, plane_stress, lambda, mu }
    }

    /// λ used in the in-plane constitutive law.
    pub fn lambda_eff(&self) -> f64 {
        if self.plane_stress {
            2.0 * self.lambda * self.mu / (self.lambda + 2.0 * self.mu)
        } else {
            self.lambda
        }
    }

    /// σ from a displacement gradient (in 2D the zz entry is the out-of-plane
    /// stress of plane strain, 0 for plane stress).
    pub fn stress_of_gradient(&self, g: &[[f64; 3]; 3], dim: usize) -> [[f64; 3]; 3] {
        let lam = self.lambda_eff();
        let tr: f64 = (0..dim).map(|i| g[i][i]).sum();
        let mut s = [[0.0; 3]; 3];
        for i in 0..dim {
            for j in 0..dim {
                s[i][j] = self.mu * (g[i][j] + g[j][i]);
            }
            s[i][i] += lam * tr;
        }
        if dim == 2 && !self.plane_stress {
            s[2][2] = self.lambda * tr;
        }
        s
    }
}

/// The elasticity kernel, shared by P1 (K_I) and EFG (K_II): the d×d block
/// of the bilinear form between shape functions a and b with gradients
/// `ga`, `gb`,
///
///   K_ab(i, j) = λ ∂_iφ_a ∂_jφ_b + μ (∂_jφ_a ∂_iφ_b + δ_ij ∇φ_a·∇φ_b),
///
/// with λ, μ already multiplied by the measure where the caller wants it;
/// each entry goes to `put(i, j, K_ab(i, j))` (written or summed in place:
/// no temporary block).
#[inline(always)]
pub fn elastic_block<const D: usize>(lam: f64, mu: f64, ga: &[f64; 3], gb: &[f64; 3], mut put: impl FnMut(usize, usize, f64)) {
    let mut gg = 0.0;
    for k in 0..D {
        gg += ga[k] * gb[k];
    }
    for i in 0..D {
        for j in 0..D {
            put(i, j, lam * ga[i] * gb[j] + mu * ga[j] * gb[i] + if i == j { mu * gg } else { 0.0 });
        }
    }
}
