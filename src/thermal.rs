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

    /// ΔT when it expands a free body without stress: linear in x, or in
    /// 2D a harmonic quadratic (the isotropic strain ε* I is compatible iff
    /// ∇²ε* = 0 in 2D, iff ε* is linear in 3D). Found from ΔT at the origin
    /// and at ±1 and (1, 1) along the axes, and checked at three more points
    /// (to 1e-9 of the largest ΔT met); None otherwise.
    pub fn compatible(&self, dim: usize) -> Option<Compatible> {
        let at = |x: f64, y: f64, z: f64| self.dt(&[x, y, z]);
        let b = at(0.0, 0.0, 0.0);
        let mut a = [0.0; 3];
        let mut curv = [0.0; 3];
        for k in 0..dim {
            let (mut p, mut m) = ([0.0; 3], [0.0; 3]);
            p[k] = 1.0;
            m[k] = -1.0;
            let (tp, tm) = (self.dt(&p), self.dt(&m));
            a[k] = 0.5 * (tp - tm);
            curv[k] = 0.5 * (tp + tm) - b;
        }
        let (c, d) = if dim == 2 { (curv[0], at(1.0, 1.0, 0.0) - b - a[0] - a[1] - curv[0] - curv[1]) } else { (0.0, 0.0) };
        let fit = Compatible { b, a, c, d };
        let checks = [[0.37, -0.71, 0.23], [-2.9, 1.3, 4.1], [11.0, 7.0, -5.0]];
        let mut scale = b.abs() + a.iter().map(|v| v.abs()).sum::<f64>() + c.abs() + d.abs();
        for x in &checks {
            let (got, want) = (self.dt(x), fit.at(x, dim));
            scale = scale.max(got.abs());
            if !got.is_finite() || (got - want).abs() > 1e-9 * scale.max(f64::MIN_POSITIVE) {
                return None;
            }
        }
        Some(fit)
    }
}

/// A temperature change that expands a free body without stress:
/// ΔT = b + a·x + c (x² − y²) + d x y (c = d = 0 in 3D).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Compatible {
    pub b: f64,
    pub a: [f64; 3],
    pub c: f64,
    pub d: f64,
}

impl Compatible {
    /// ΔT at x.
    pub fn at(&self, x: &[f64; 3], dim: usize) -> f64 {
        let q = if dim == 2 { self.c * (x[0] * x[0] - x[1] * x[1]) + self.d * x[0] * x[1] } else { 0.0 };
        self.b + (0..dim).map(|k| self.a[k] * x[k]).sum::<f64>() + q
    }
}

/// ΔT at x of an optional thermal effect (0 without one).
#[inline]
pub fn dt(thermal: Option<&Thermal>, x: &[f64; 3]) -> f64 {
    thermal.map_or(0.0, |t| t.dt(x))
}
