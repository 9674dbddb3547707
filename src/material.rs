//! Isotropic linear (thermo)elasticity: the material law shared by both
//! subdomains, and the materials of a body made of several (zones).
//!
//! With a temperature change ΔT and the expansion coefficient α the stress is
//! σ = C(ε − αΔT I) = C ε − c ΔT I, where c = α (3λ + 2μ) in 3D and plane
//! strain (ε_zz = 0, so σ_zz = λ tr ε − c ΔT) and c = α E/(1 − ν) = 2α(λ* + μ)
//! in plane stress (σ_zz = 0).

/// Isotropic linear elastic material (with its thermal expansion).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Material {
    pub young: f64,
    pub poisson: f64,
    pub plane_stress: bool,
    pub lambda: f64,
    pub mu: f64,
    /// The linear thermal expansion coefficient α (0: none).
    pub expansion: f64,
}

impl Material {
    pub fn new(young: f64, poisson: f64, plane_stress: bool) -> Material {
        let lambda = young * poisson / ((1.0 + poisson) * (1.0 - 2.0 * poisson));
        let mu = young / (2.0 * (1.0 + poisson));
        Material { young, poisson, plane_stress, lambda, mu, expansion: 0.0 }
    }

    pub fn with_expansion(self, expansion: f64) -> Material {
        Material { expansion, ..self }
    }

    /// c of σ_th = c ΔT I: the stress a temperature change ΔT = 1 causes
    /// when the strain is held at 0 (in the plane, for 2D).
    pub fn thermal_modulus(&self, dim: usize) -> f64 {
        if dim == 2 && self.plane_stress {
            2.0 * self.expansion * (self.lambda_eff() + self.mu)
        } else {
            self.expansion * (3.0 * self.lambda + 2.0 * self.mu)
        }
    }

    /// e, the isotropic strain e ΔT I per unit ΔT that the thermal stress
    /// c ΔT I balances (in the plane for 2D): c / (2(λ* + μ)) in 2D (α in
    /// plane stress, (1 + ν) α in plane strain), α in 3D.
    pub fn thermal_strain(&self, dim: usize) -> f64 {
        if dim == 2 {
            self.thermal_modulus(2) / (2.0 * (self.lambda_eff() + self.mu))
        } else {
            self.expansion
        }
    }

    /// ε_zz of plane stress (σ_zz = 0) from the in-plane trace of ε and ΔT:
    /// (−λ tr ε + (3λ + 2μ) α ΔT) / (λ + 2μ), with the 3D λ.
    pub fn plane_stress_strain_zz(&self, trace: f64, dt: f64) -> f64 {
        let (l, m) = (self.lambda, self.mu);
        (-l * trace + (3.0 * l + 2.0 * m) * self.expansion * dt) / (l + 2.0 * m)
    }

    /// σ from a displacement gradient and a temperature change ΔT:
    /// [`Material::stress_of_gradient`] − c ΔT I.
    pub fn stress_with_temperature(&self, g: &[[f64; 3]; 3], dim: usize, dt: f64) -> [[f64; 3]; 3] {
        let mut s = self.stress_of_gradient(g, dim);
        let c = self.thermal_modulus(dim) * dt;
        if c != 0.0 {
            for i in 0..dim {
                s[i][i] -= c;
            }
            if dim == 2 && !self.plane_stress {
                s[2][2] -= c;
            }
        }
        s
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

/// Where a zone lies.
#[derive(Clone, Debug, PartialEq)]
pub enum Place {
    /// The points of the box min..max (ends included); an FE cell is in it
    /// when its centroid is.
    Box { min: [f64; 3], max: [f64; 3] },
    /// The cells of a Gmsh physical group of the mesh's dimension (FE only).
    Group(String),
}

/// A zone of another material.
#[derive(Clone, Debug, PartialEq)]
pub struct Zone {
    pub place: Place,
    pub material: Material,
}

impl Zone {
    /// Whether the zone holds the point x (a group zone holds no point: it
    /// is known by cells).
    pub fn holds(&self, x: &[f64; 3], dim: usize) -> bool {
        match &self.place {
            Place::Box { min, max } => (0..dim).all(|k| {
                let tol = 1e-12 * (max[k] - min[k]);
                x[k] >= min[k] - tol && x[k] <= max[k] + tol
            }),
            Place::Group(_) => false,
        }
    }
    /// Whether it holds cell c, with its centroid and its group's name.
    pub fn holds_cell(&self, centroid: &[f64; 3], group: Option<&str>, dim: usize) -> bool {
        match &self.place {
            Place::Group(g) => group == Some(g.as_str()),
            Place::Box { .. } => self.holds(centroid, dim),
        }
    }
}

/// The materials of a body: a default and zones over it (the last zone that
/// holds a point wins, so a zone may sit inside an earlier one).
#[derive(Clone, Debug, PartialEq)]
pub struct Materials {
    pub default: Material,
    pub zones: Vec<Zone>,
}

impl Materials {
    pub fn uniform(m: Material) -> Materials {
        Materials { default: m, zones: Vec::new() }
    }
    /// The material at x.
    pub fn at(&self, x: &[f64; 3], dim: usize) -> &Material {
        self.zones.iter().rev().find(|z| z.holds(x, dim)).map_or(&self.default, |z| &z.material)
    }
    /// Whether some material expands with temperature.
    pub fn expands(&self) -> bool {
        self.default.expansion != 0.0 || self.zones.iter().any(|z| z.material.expansion != 0.0)
    }
}

/// The material of each cell of a mesh: `list[of_cell[c]]`, with `of_cell`
/// empty when the body is of one material (no lookup per cell then).
#[derive(Clone, Debug)]
pub struct PerCell {
    pub list: Vec<Material>,
    pub of_cell: Vec<u16>,
}

impl PerCell {
    /// Every cell of material m.
    pub fn uniform(m: Material) -> PerCell {
        PerCell { list: vec![m], of_cell: Vec::new() }
    }
    /// The cells' materials by their centroids and groups (`cell(c)`).
    pub fn new<'g>(materials: &Materials, dim: usize, n_cells: usize, cell: impl Fn(usize) -> ([f64; 3], Option<&'g str>)) -> PerCell {
        let mut list = vec![materials.default];
        list.extend(materials.zones.iter().map(|z| z.material));
        if materials.zones.is_empty() {
            return PerCell { list, of_cell: Vec::new() };
        }
        let of_cell = (0..n_cells)
            .map(|c| {
                let (x, group) = cell(c);
                materials.zones.iter().rposition(|z| z.holds_cell(&x, group, dim)).map_or(0, |z| z as u16 + 1)
            })
            .collect();
        PerCell { list, of_cell }
    }
    #[inline(always)]
    pub fn of(&self, c: usize) -> &Material {
        match self.of_cell.is_empty() {
            true => &self.list[0],
            false => &self.list[self.of_cell[c] as usize],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_body_heated_carries_the_thermal_stress_and_plane_stress_strain_is_right() {
        let (e, nu, a, dt) = (200e3, 0.3, 1.2e-5, 100.0);
        let zero = [[0.0; 3]; 3];
        // 3D: held all round, σ = −E α ΔT / (1 − 2ν) I
        let m = Material::new(e, nu, false).with_expansion(a);
        let s = m.stress_with_temperature(&zero, 3, dt);
        let want = -e * a * dt / (1.0 - 2.0 * nu);
        assert!((0..3).all(|i| (s[i][i] - want).abs() < 1e-9 * want.abs()), "{s:?}");
        // plane strain: the same, σ_zz included
        let s = m.stress_with_temperature(&zero, 2, dt);
        assert!([s[0][0], s[1][1], s[2][2]].iter().all(|v| (v - want).abs() < 1e-9 * want.abs()), "{s:?}");
        // plane stress: −E α ΔT / (1 − ν) in the plane, σ_zz = 0
        let ps = Material::new(e, nu, true).with_expansion(a);
        let s = ps.stress_with_temperature(&zero, 2, dt);
        let want = -e * a * dt / (1.0 - nu);
        assert!((s[0][0] - want).abs() < 1e-9 * want.abs() && (s[1][1] - want).abs() < 1e-9 * want.abs() && s[2][2] == 0.0);
        // plane stress strain_zz: uniaxial σ gives −νσ/E; free heating gives αΔT
        let sig = 10.0;
        let (exx, eyy) = (sig / e, -nu * sig / e);
        assert!((ps.plane_stress_strain_zz(exx + eyy, 0.0) + nu * sig / e).abs() < 1e-15);
        assert!((ps.plane_stress_strain_zz(2.0 * a * dt, dt) - a * dt).abs() < 1e-15);
    }

    #[test]
    fn the_last_zone_that_holds_a_point_gives_its_material() {
        let (soft, hard, core) = (Material::new(1.0, 0.3, false), Material::new(10.0, 0.3, false), Material::new(100.0, 0.3, false));
        let ms = Materials {
            default: soft,
            zones: vec![
                Zone { place: Place::Box { min: [1.0, 0.0, 0.0], max: [2.0, 1.0, 0.0] }, material: hard },
                Zone { place: Place::Box { min: [1.4, 0.4, 0.0], max: [1.6, 0.6, 0.0] }, material: core },
                Zone { place: Place::Group("core".into()), material: core },
            ],
        };
        assert_eq!(ms.at(&[0.5, 0.5, 0.0], 2).young, 1.0);
        assert_eq!(ms.at(&[1.0, 0.5, 0.0], 2).young, 10.0, "ends included");
        assert_eq!(ms.at(&[1.5, 0.5, 0.0], 2).young, 100.0, "the later zone wins");
        let groups = [None, None, None, Some("core")];
        let cells = PerCell::new(&ms, 2, 4, |c| ([[0.5, 0.5, 0.0], [1.2, 0.5, 0.0], [1.5, 0.5, 0.0], [0.1, 0.1, 0.0]][c], groups[c]));
        assert_eq!([0, 1, 2, 3].map(|c| cells.of(c).young), [1.0, 10.0, 100.0, 100.0], "by centroid, and by group");
        assert!(PerCell::new(&Materials::uniform(soft), 2, 3, |_| ([0.0; 3], None)).of_cell.is_empty(), "no lookup for one material");
    }
}
