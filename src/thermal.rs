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
}

/// ΔT at x of an optional thermal effect (0 without one).
#[inline]
pub fn dt(thermal: Option<&Thermal>, x: &[f64; 3]) -> f64 {
    thermal.map_or(0.0, |t| t.dt(x))
}
