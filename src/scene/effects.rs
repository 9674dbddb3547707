//! The optional physical effects of a scene beyond loads and supports:
//! zones of other materials (`[[material.zone]]`), thermal strain
//! (`[thermal]`) and elastic supports (`[[spring]]`). Each is absent unless
//! the scene names it, and then runs its own terms (see `crate::effects`).
use super::{raw, MeshSpec, MeshfreeSpec, SceneError, V};
use crate::material::{Material, Place, Zone};
use crate::springs::Spring;
use crate::thermal::{Temperature, Thermal};

/// `[[material.zone]]`: boxes or Gmsh groups of other materials, each key
/// defaulting to `[material]`'s. A group zone needs a Gmsh mesh and no
/// meshfree region (its cells are FE cells).
pub(super) fn zones(
    v: &V,
    r: &raw::RawScene,
    base: &Material,
    dim: Option<usize>,
    body: Option<([f64; 3], [f64; 3])>,
    gmsh: bool,
) -> Result<Vec<Zone>, SceneError> {
    let mut out = Vec::new();
    for (i, z) in r.material.zone.iter().enumerate() {
        let key = |k: &str| format!("material.zone[{i}].{k}");
        let place = match (&z.min, &z.max, &z.group) {
            (Some(lo), Some(hi), None) => {
                // a Gmsh mesh's dimension is known later: the count given (a zone that holds no cell is refused then)
                let dim = dim.unwrap_or(lo.len().clamp(2, 3));
                let (min, max) = (v.vec3(&key("min"), lo, dim)?, v.vec3(&key("max"), hi, dim)?);
                if let Some(k) = (0..dim).find(|&k| min[k] >= max[k]) {
                    return Err(v.err(&key("max"), format!("{hi:?}"), format!("max[{k}] must exceed min[{k}] = {}", min[k])));
                }
                if let Some((b0, b1)) = body {
                    if (0..dim).any(|k| max[k] <= b0[k] || min[k] >= b1[k]) {
                        return Err(v.err(
                            &key("min"),
                            format!("{lo:?}"),
                            format!(
                                "the zone {:?}..{:?} lies outside the body {:?}..{:?}",
                                &min[..dim],
                                &max[..dim],
                                &b0[..dim],
                                &b1[..dim]
                            ),
                        ));
                    }
                }
                Place::Box { min, max }
            }
            (None, None, Some(g)) => {
                if !gmsh {
                    return Err(v.err(
                        &key("group"),
                        format!("\"{g}\""),
                        "a group zone names a physical group of a Gmsh mesh; this scene's mesh is a box: give min and max",
                    ));
                }
                if r.meshfree.is_some() {
                    return Err(v.err(
                        &key("group"),
                        format!("\"{g}\""),
                        "a group zone is known by FE cells, and the meshfree region's points would not see it: give the zone as a box (min, max)",
                    ));
                }
                Place::Group(g.clone())
            }
            _ => {
                return Err(v.err(
                    &format!("material.zone[{i}]"),
                    "given",
                    "give either min and max (a box) or group (a Gmsh physical group of cells)",
                ))
            }
        };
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
        out.push(Zone { place, material });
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
            Temperature::Expr(crate::expr::VecExpr::new(vec![e]))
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
    Ok(Some(Thermal { temperature, reference }))
}

/// `[[spring]]`: a boundary and a stiffness per unit area (one number or one
/// per component, ≥ 0, not all 0). `dim` is None for a Gmsh mesh (known
/// once it is read: then the count given is checked).
pub(super) fn springs(v: &V, r: &raw::RawScene, dim: Option<usize>) -> Result<Vec<Spring>, SceneError> {
    let mut out = Vec::new();
    for (i, s) in r.spring.iter().enumerate() {
        let key = format!("spring[{i}].stiffness");
        let stiffness = match (&s.stiffness, s.normal) {
            (Some(k), None) => k,
            (None, Some(kn)) => {
                if !(kn.is_finite() && kn > 0.0) {
                    return Err(v.err(&format!("spring[{i}].normal"), kn, "a stiffness per unit area along the normal is > 0 and finite"));
                }
                out.push(Spring { boundary: s.boundary.clone(), stiffness: [0.0; 3], normal: kn, given: 0 });
                continue;
            }
            _ => {
                return Err(v.err(
                    &format!("spring[{i}]"),
                    "given",
                    "give either stiffness (per component) or normal (along the outward normal)",
                ))
            }
        };
        let num = |x: &toml::Value| x.as_float().or_else(|| x.as_integer().map(|i| i as f64));
        let k: Vec<f64> = match stiffness {
            toml::Value::Array(a) => {
                let n: Option<Vec<f64>> = a.iter().map(num).collect();
                let n = n.ok_or_else(|| v.err(&key, stiffness, "expected numbers"))?;
                if dim.map_or(!(2..=3).contains(&n.len()), |d| n.len() != d) {
                    let d = dim.map_or("2 or 3".to_string(), |d| d.to_string());
                    return Err(v.err(&key, stiffness, format!("give one number, or {d}, one per component")));
                }
                n
            }
            x => vec![num(x).ok_or_else(|| v.err(&key, x, "expected a number or one per component"))?; dim.unwrap_or(3)],
        };
        let given = if stiffness.is_array() { k.len() } else { 0 };
        if k.iter().any(|k| !(k.is_finite() && *k >= 0.0)) || k.iter().all(|k| *k == 0.0) {
            return Err(v.err(&key, stiffness, "a stiffness per unit area is ≥ 0 and finite, and one component at least is > 0"));
        }
        let mut stiffness = [0.0; 3];
        stiffness[..k.len()].copy_from_slice(&k);
        out.push(Spring { boundary: s.boundary.clone(), stiffness, normal: 0.0, given });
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
