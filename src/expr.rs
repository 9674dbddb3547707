//! Expressions of the position in scene files (`"1e-3 * x * y"`), read
//! with fasteval (measured against the other parsers: README, "Crates")
//! and compiled once: each evaluation at a quadrature point or a node is
//! a walk of the compiled instructions. The variables are x, y and z.
use std::sync::Arc;

use fasteval::{Compiler, Evaler};

/// One compiled expression and its text.
pub struct Expr {
    src: String,
    slab: fasteval::Slab,
    instr: fasteval::Instruction,
}

/// fasteval reads `2k` as 2000 (an SI suffix): refuses a number glued to a
/// name, with the position (0-based) of the name.
pub fn glued_number(text: &str) -> Option<usize> {
    let b = text.as_bytes();
    (1..b.len()).find(|&p| (b[p - 1].is_ascii_digit() || b[p - 1] == b'.') && b[p].is_ascii_alphabetic() && !matches!(b[p], b'e' | b'E'))
}

impl Expr {
    /// Parses and compiles `src`; the error says why and where (a 1-based
    /// character position when the parser knows it).
    pub fn parse(src: &str) -> Result<Expr, String> {
        if let Some(p) = glued_number(src) {
            return Err(format!("`{src}`: a number glued to `{}` at position {}; write `*` between them", &src[p..p + 1], p + 1));
        }
        let mut slab = fasteval::Slab::new();
        let parsed = fasteval::Parser::new().parse(src, &mut slab.ps).map_err(|e| match e {
            fasteval::Error::UnparsedTokensRemaining(rest) => {
                format!("`{src}`: cannot read it from position {} (`{rest}`)", src.len() - rest.len() + 1)
            }
            e => format!("`{src}`: {e:?}"),
        })?;
        let instr = parsed.from(&slab.ps).compile(&slab.ps, &mut slab.cs);
        let e = Expr { src: src.to_string(), slab, instr };
        // unknown names show at the first evaluation
        let mut bad = None;
        let mut ns = |name: &str, _: Vec<f64>| match name {
            "x" | "y" | "z" => Some(0.0),
            _ => {
                bad.get_or_insert(name.to_string());
                None
            }
        };
        match e.instr.eval(&e.slab, &mut ns) {
            Err(fasteval::Error::Undefined(name)) => {
                let at = src.find(&name).map_or(String::new(), |p| format!(" at position {}", p + 1));
                Err(format!("`{src}`: unknown `{name}`{at} (the variables are x, y and z)"))
            }
            _ if bad.is_some() => Err(format!("`{src}`: unknown `{}` (the variables are x, y and z)", bad.unwrap_or_default())),
            _ => Ok(e),
        }
    }

    /// The value at x (NaN if the evaluation fails).
    pub fn at(&self, x: &[f64; 3]) -> f64 {
        let mut ns = |name: &str, _: Vec<f64>| match name {
            "x" => Some(x[0]),
            "y" => Some(x[1]),
            "z" => Some(x[2]),
            _ => None,
        };
        self.instr.eval(&self.slab, &mut ns).unwrap_or(f64::NAN)
    }

    pub fn text(&self) -> &str {
        &self.src
    }
}

/// A vector of expressions, one per component (shared: scenes are cloned).
#[derive(Clone)]
pub struct VecExpr(Arc<Vec<Expr>>);

impl VecExpr {
    pub fn new(components: Vec<Expr>) -> VecExpr {
        VecExpr(Arc::new(components))
    }
    /// The vector at x (components past the given ones are 0).
    pub fn at(&self, x: &[f64; 3]) -> [f64; 3] {
        let mut v = [0.0; 3];
        for (k, e) in self.0.iter().enumerate() {
            v[k] = e.at(x);
        }
        v
    }
    pub fn texts(&self) -> Vec<&str> {
        self.0.iter().map(|e| e.text()).collect()
    }
}

impl std::fmt::Debug for VecExpr {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}", self.texts())
    }
}

impl PartialEq for VecExpr {
    fn eq(&self, o: &VecExpr) -> bool {
        self.texts() == o.texts()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expressions_of_x_evaluate_and_bad_ones_say_where() {
        let e = Expr::parse("1e-3 * x * y + 0.5 * z - sin(x)").unwrap();
        let x = [0.3, -2.0, 4.0];
        assert!((e.at(&x) - (1e-3 * 0.3 * -2.0 + 2.0 - 0.3f64.sin())).abs() < 1e-15);
        let unknown = Expr::parse("2 * x + q").err().unwrap();
        assert!(unknown.contains("unknown `q` at position 9"), "{unknown}");
        let glued = Expr::parse("2x").err().unwrap();
        assert!(glued.contains("position 2"), "{glued}");
        let rest = Expr::parse("x + 1 )").err().unwrap();
        assert!(rest.contains("position"), "{rest}");
    }
}
