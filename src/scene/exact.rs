//! `[exact]` of a scene file, validated into an [`Exact`] solution.
use super::raw::RawExact;
use crate::exact::Exact;
use crate::material::Material;

type Bad = (String, String, String);

fn arr(key: &str, v: &Option<Vec<f64>>, default: [f64; 3]) -> Result<[f64; 3], Bad> {
    match v {
        None => Ok(default),
        Some(x) if x.len() <= 3 && !x.is_empty() && x.iter().all(|t| t.is_finite()) => {
            let mut o = [0.0; 3];
            o[..x.len()].copy_from_slice(x);
            Ok(o)
        }
        Some(x) => Err((key.into(), format!("{x:?}"), "give 2 or 3 finite numbers".into())),
    }
}

pub(super) fn from_raw(r: &RawExact, m: &Material, dim: Option<usize>) -> Result<Exact, Bad> {
    let crack_tip = matches!(r.kind.as_str(), "mode_i" | "williams");
    if !crack_tip && (r.tip.is_some() || r.k1.is_some() || r.k2.is_some() || r.k3.is_some()) {
        return Err(("exact.tip".into(), "given".into(), "tip, k1, k2 and k3 belong to kind = \"mode_i\" or \"williams\"".into()));
    }
    let griffith = r.kind == "griffith";
    if !griffith && (r.center.is_some() || r.half_length.is_some() || r.angle.is_some() || r.remote.is_some()) {
        return Err(("exact.center".into(), "given".into(), "center, half_length, angle and remote belong to kind = \"griffith\"".into()));
    }
    match r.kind.as_str() {
        "griffith" => {
            if dim == Some(3) {
                return Err(("exact.kind".into(), "\"griffith\"".into(), "the Griffith crack field is 2D; use a 2D scene".into()));
            }
            if r.gradient.is_some() || r.offset.is_some() || r.amplitude.is_some() || r.wavenumber.is_some() || r.phase.is_some() {
                return Err((
                    "exact.kind".into(),
                    "\"griffith\"".into(),
                    "the Griffith field takes only center, half_length, angle and remote".into(),
                ));
            }
            let a = r
                .half_length
                .ok_or_else(|| ("exact.half_length".to_string(), "missing".to_string(), "give the crack's half-length a".to_string()))?;
            if !(a.is_finite() && a > 0.0) {
                return Err(("exact.half_length".into(), format!("{a}"), "the half-length must be a positive length".into()));
            }
            let angle = r.angle.unwrap_or(0.0);
            if !angle.is_finite() {
                return Err(("exact.angle".into(), format!("{angle}"), "give the crack's angle from x in degrees".into()));
            }
            let remote = match &r.remote {
                Some(v) if v.len() == 3 && v.iter().all(|x| x.is_finite()) => [v[0], v[1], v[2]],
                Some(v) => {
                    return Err((
                        "exact.remote".into(),
                        format!("{v:?}"),
                        "give the remote stress as 3 finite numbers [σ_xx, σ_yy, τ_xy]".into(),
                    ))
                }
                None => return Err(("exact.remote".into(), "missing".into(), "give the remote stress [σ_xx, σ_yy, τ_xy]".into())),
            };
            let nu = m.poisson;
            let kappa = if m.plane_stress { (3.0 - nu) / (1.0 + nu) } else { 3.0 - 4.0 * nu };
            Ok(Exact::Griffith { center: arr("exact.center", &r.center, [0.0; 3])?, a, angle: angle.to_radians(), remote, mu: m.mu, kappa })
        }
        kind @ ("mode_i" | "williams") => {
            if r.k3.is_some() && (dim != Some(3) || kind == "mode_i") {
                return Err((
                    "exact.k3".into(),
                    "given".into(),
                    "K_III is the antiplane mode of a 3D front: give it with kind = \"williams\" in a 3D scene".into(),
                ));
            }
            if dim == Some(3) && m.plane_stress {
                return Err(("exact.kind".into(), format!("\"{kind}\""), "a 3D crack front's field is plane strain".into()));
            }
            if r.gradient.is_some() || r.offset.is_some() || r.amplitude.is_some() || r.wavenumber.is_some() || r.phase.is_some() {
                return Err((
                    "exact.kind".into(),
                    format!("\"{kind}\""),
                    "a crack-tip field takes only tip, k1 (and k2 for williams)".into(),
                ));
            }
            if kind == "mode_i" && r.k2.is_some() {
                return Err((
                    "exact.k2".into(),
                    "given".into(),
                    "a mode-I field has no K_II; use kind = \"williams\" for mixed mode".into(),
                ));
            }
            let (k1, k2, k3) = (r.k1.unwrap_or(1.0), r.k2.unwrap_or(0.0), r.k3.unwrap_or(0.0));
            for (key, k) in [("exact.k1", k1), ("exact.k2", k2), ("exact.k3", k3)] {
                if !k.is_finite() {
                    return Err((key.into(), format!("{k}"), "a stress intensity factor must be finite".into()));
                }
            }
            if k1 == 0.0 && k2 == 0.0 && k3 == 0.0 {
                return Err(("exact.k1".into(), "0".into(), "K_I, K_II and K_III cannot all be zero".into()));
            }
            let nu = m.poisson;
            let kappa = if m.plane_stress { (3.0 - nu) / (1.0 + nu) } else { 3.0 - 4.0 * nu };
            Ok(Exact::Williams { tip: arr("exact.tip", &r.tip, [0.0; 3])?, k1, k2, k3, mu: m.mu, kappa })
        }
        "linear" => {
            let mut g = [[0.0; 3]; 3];
            if let Some(rows) = &r.gradient {
                if rows.len() > 3 || rows.iter().any(|row| row.len() > 3) {
                    return Err(("exact.gradient".into(), format!("{rows:?}"), "give a 2×2 or 3×3 matrix (rows)".into()));
                }
                for (i, row) in rows.iter().enumerate() {
                    for (j, &x) in row.iter().enumerate() {
                        g[i][j] = x;
                    }
                }
            }
            for k in ["amplitude", "wavenumber", "phase"] {
                let given = match k {
                    "amplitude" => r.amplitude.is_some(),
                    "wavenumber" => r.wavenumber.is_some(),
                    _ => r.phase.is_some(),
                };
                if given {
                    return Err((format!("exact.{k}"), "given".into(), "a linear solution takes only offset and gradient".into()));
                }
            }
            Ok(Exact::Linear { offset: arr("exact.offset", &r.offset, [0.0; 3])?, gradient: g })
        }
        "trig" => {
            if r.gradient.is_some() || r.offset.is_some() {
                return Err(("exact.gradient".into(), "given".into(), "a trig solution takes amplitude, wavenumber and phase".into()));
            }
            Ok(Exact::Trig {
                amplitude: arr("exact.amplitude", &r.amplitude, [0.01, -0.02, 0.015])?,
                wavenumber: arr("exact.wavenumber", &r.wavenumber, [1.3, 1.1, 0.9])?,
                phase: arr("exact.phase", &r.phase, [0.3, 0.5, 0.7])?,
            })
        }
        o => {
            Err(("exact.kind".into(), format!("\"{o}\""), "expected \"linear\", \"trig\", \"mode_i\", \"williams\" or \"griffith\"".into()))
        }
    }
}

/// `exact.free_expansion = true`: `base` plus the stress-free expansion of
/// the scene's temperature, which must be linear in x or, in 2D, a
/// harmonic quadratic (one material: zones are refused with `[exact]`).
pub(super) fn with_free_expansion(
    v: &super::V,
    base: Exact,
    thermal: Option<&crate::thermal::Thermal>,
    m: &Material,
    dim: Option<usize>,
) -> Result<Exact, super::SceneError> {
    let Some(t) = thermal else {
        return Err(v.err(
            "exact.free_expansion",
            "true",
            "it adds the expansion of the scene's temperature: give [thermal] (or drop the key)",
        ));
    };
    // a Gmsh scene's dimension is known once its mesh is read: until then
    // the 3D rule (ΔT linear) holds, and the factors of both are kept
    let Some(dt) = t.compatible(dim.unwrap_or(3)) else {
        return Err(v.err(
            "exact.free_expansion",
            "true",
            format!(
                "thermal.temperature = {:?} is neither linear in x nor (2D) a harmonic quadratic b + a·x + c (x² − y²) + d x y: only such a ΔT expands a body without stress (a scene whose dimension comes from its Gmsh mesh takes a linear one)",
                t.temperature
            ),
        ));
    };
    Ok(Exact::Expanded { base: Box::new(base), dt, per_dt: [m.thermal_strain(2), m.thermal_strain(3)] })
}
