//! The optional physical effects of a scene beyond loads and supports:
//! zones of other materials (`[[material.zone]]`), thermal strain
//! (`[thermal]`) and elastic supports (`[[spring]]`). Each is absent unless
//! the scene names it, and then runs its own terms (see `crate::effects`).
use super::{raw, MeshSpec, MeshfreeSpec, SceneError, V};
use crate::material::{Material, Zone};
use crate::springs::Spring;
use crate::thermal::{Temperature, Thermal};

/// `[[material.zone]]`: boxes of other materials, each key defaulting to
/// `[material]`'s.
pub(super) fn zones(
    v: &V,
    r: &raw::RawScene,
    base: &Material,
    dim: usize,
    body: Option<([f64; 3], [f64; 3])>,
) -> Result<Vec<Zone>, SceneError> {
    let mut out = Vec::new();
    for (i, z) in r.material.zone.iter().enumerate() {
        let key = |k: &str| format!("material.zone[{i}].{k}");
        let min = v.vec3(&key("min"), &z.min, dim)?;
        let max = v.vec3(&key("max"), &z.max, dim)?;
        if let Some(k) = (0..dim).find(|&k| min[k] >= max[k]) {
            return Err(v.err(&key("max"), format!("{:?}", z.max), format!("max[{k}] must exceed min[{k}] = {}", min[k])));
        }
        if let Some((lo, hi)) = body {
            if (0..dim).any(|k| max[k] <= lo[k] || min[k] >= hi[k]) {
                return Err(v.err(
                    &key("min"),
                    format!("{:?}", z.min),
                    format!("the zone {:?}..{:?} lies outside the body {:?}..{:?}", &min[..dim], &max[..dim], &lo[..dim], &hi[..dim]),
                ));
            }
        }
        let e = z.e.unwrap_or(base.young);
        if !(e > 0.0 && e.is_finite()) {
            return Err(v.err(&key("E"), e, "Young's modulus must be a positive number"));
        }
        let nu = z.nu.unwrap_or(base.poisson);
        if !(nu > -1.0 && nu < 0.5) {
            return Err(v.err(&key("nu"), nu, "Poisson's ratio must lie in (-1, 0.5)"));
        }
        let expansion = z.expansion.unwrap_or(base.expansion);
        if !expansion.is_finite() {
            return Err(v.err(&key("expansion"), expansion, "the expansion coefficient must be a finite number"));
        }
        let material = Material::new(e, nu, base.plane_stress).with_expansion(expansion);
        out.push(Zone { min, max, material });
    }
    Ok(out)
}

/// `[thermal]`: a temperature (number or expression) and its reference.
pub(super) fn thermal(v: &V, r: &raw::RawScene, expands: bool) -> Result<Option<Thermal>, SceneError> {
    let Some(t) = &r.thermal else { return Ok(None) };
    let reference = t.reference.unwrap_or(0.0);
    if !reference.is_finite() {
        return Err(v.err("thermal.reference", reference, "the reference temperature must be a finite number"));
    }
    let temperature = match &t.temperature {
        toml::Value::String(s) => {
            let e = crate::expr::Expr::parse(s).map_err(|why| v.err("thermal.temperature", &t.temperature, why))?;
            Temperature::Expr(std::sync::Arc::new(e))
        }
        x => match x.as_float().or_else(|| x.as_integer().map(|i| i as f64)) {
            Some(n) if n.is_finite() => Temperature::Constant(n),
            _ => return Err(v.err("thermal.temperature", x, "expected a number or an expression of x, y, z")),
        },
    };
    if !expands {
        return Err(v.err(
            "thermal",
            "given",
            "no material expands (material.expansion is 0 or absent): give the expansion coefficient, e.g. material.expansion = 1.2e-5",
        ));
    }
    if !r.crack.is_empty() {
        return Err(v.err(
            "thermal",
            "given with [[crack]]",
            "the interaction integral has no thermal term yet, so K and J would be wrong: drop [thermal] or the cracks",
        ));
    }
    Ok(Some(Thermal { temperature, reference }))
}

/// `[[spring]]`: a boundary and a stiffness per unit area (one number or one
/// per component, ≥ 0, not all 0).
pub(super) fn springs(v: &V, r: &raw::RawScene, dim: usize) -> Result<Vec<Spring>, SceneError> {
    let mut out = Vec::new();
    for (i, s) in r.spring.iter().enumerate() {
        let key = format!("spring[{i}].stiffness");
        let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
        let k: Vec<f64> = match &s.stiffness {
            toml::Value::Array(a) => {
                let n: Option<Vec<f64>> = a.iter().map(num).collect();
                let n = n.ok_or_else(|| v.err(&key, &s.stiffness, "expected numbers"))?;
                if n.len() != dim {
                    return Err(v.err(&key, &s.stiffness, format!("give one number, or {dim}, one per component")));
                }
                n
            }
            x => vec![num(x).ok_or_else(|| v.err(&key, x, "expected a number or one per component"))?; dim],
        };
        if k.iter().any(|k| !(k.is_finite() && *k >= 0.0)) || k.iter().all(|k| *k == 0.0) {
            return Err(v.err(&key, &s.stiffness, "a stiffness per unit area is ≥ 0 and finite, and one component at least is > 0"));
        }
        let mut stiffness = [0.0; 3];
        stiffness[..dim].copy_from_slice(&k);
        out.push(Spring { boundary: s.boundary.clone(), stiffness });
    }
    Ok(out)
}

/// The body's box when the scene gives it (a box mesh, or the meshfree
/// region of a meshfree scene).
pub(super) fn body_box(mesh: Option<&MeshSpec>, meshfree: Option<&MeshfreeSpec>) -> Option<([f64; 3], [f64; 3])> {
    match (mesh, meshfree) {
        (Some(MeshSpec::Box { min, max, .. }), _) => Some((*min, *max)),
        (None, Some(m)) => Some((m.min, m.max)),
        _ => None,
    }
}
