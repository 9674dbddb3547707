//! Thermal strain: a temperature field T(x) over the body and its change
//! ΔT = T − T_ref from the stress-free state. Each material expands by
//! α ΔT (see [`crate::material`]), which loads the body with
//!
//!   f(v) += ∫ c ΔT div v      (c = the material's thermal modulus),
//!
//! assembled with the other loads on both sides; the stresses written out
//! are σ = C ε − c ΔT I. A scene without `[thermal]` runs none of it.
use crate::expr::VecExpr;

/// T(x): a constant or an expression of x, y, z (one component).
#[derive(Clone)]
pub enum Temperature {
    Constant(f64),
    Expr(VecExpr),
}

impl std::fmt::Debug for Temperature {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Temperature::Constant(t) => write!(f, "{t}"),
            Temperature::Expr(e) => write!(f, "{e:?}"),
        }
    }
}

/// `[thermal]`: the temperature and the reference (stress-free) temperature.
#[derive(Clone, Debug)]
pub struct Thermal {
    pub temperature: Temperature,
    pub reference: f64,
}

impl Thermal {
    /// ΔT at x.
    #[inline]
    pub fn dt(&self, x: &[f64; 3]) -> f64 {
        match &self.temperature {
            Temperature::Constant(t) => t - self.reference,
            Temperature::Expr(e) => e.at(x)[0] - self.reference,
        }
    }
    /// Whether ΔT is the same everywhere (then it exerts no body force).
    pub fn uniform(&self) -> bool {
        matches!(self.temperature, Temperature::Constant(_))
    }

    /// ∇ΔT at x by central differences of step `step` (zero for a
    /// constant T; exact to round-off for a T linear in x, O(step²) else).
    pub fn gradient(&self, x: &[f64; 3], dim: usize, step: f64) -> [f64; 3] {
        let mut g = [0.0; 3];
        if self.uniform() {
            return g;
        }
        for (k, gk) in g.iter_mut().enumerate().take(dim) {
            let (mut a, mut b) = (*x, *x);
            a[k] += step;
            b[k] -= step;
            *gk = (self.dt(&a) - self.dt(&b)) / (2.0 * step);
        }
        g
    }

    /// ΔT = b + a·x when the temperature is linear in x: (b, a), found from
    /// ΔT at the origin and the unit points and checked at three more
    /// points (to 1e-9 of the largest ΔT met); None otherwise.
    pub fn linear(&self, dim: usize) -> Option<(f64, [f64; 3])> {
        let b = self.dt(&[0.0; 3]);
        let mut a = [0.0; 3];
        for (k, ak) in a.iter_mut().enumerate().take(dim) {
            let mut e = [0.0; 3];
            e[k] = 1.0;
            *ak = self.dt(&e) - b;
        }
        let checks = [[0.37, -0.71, 0.23], [-2.9, 1.3, 4.1], [11.0, 7.0, -5.0]];
        let mut scale = b.abs() + a.iter().map(|v| v.abs()).sum::<f64>();
        for x in &checks {
            let (got, want) = (self.dt(x), b + (0..dim).map(|k| a[k] * x[k]).sum::<f64>());
            scale = scale.max(got.abs());
            if !got.is_finite() || (got - want).abs() > 1e-9 * scale.max(f64::MIN_POSITIVE) {
                return None;
            }
        }
        Some((b, a))
    }
}

/// ΔT at x of an optional thermal effect (0 without one).
#[inline]
pub fn dt(thermal: Option<&Thermal>, x: &[f64; 3]) -> f64 {
    thermal.map_or(0.0, |t| t.dt(x))
}
