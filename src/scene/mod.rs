//! Scenes: what to solve. Read in two stages: [`raw`] mirrors the TOML file
//! (unknown keys are errors), `validate` turns it into a [`Scene`] with
//! physical checks. Every error names the key, the value and what to do.
mod effects;
mod exact;
pub mod place;
pub mod raw;

use std::path::{Path, PathBuf};

use crate::crack::{Crack, Criterion};
use crate::exact::Exact;
use crate::material::Material;

/// Errors of the scene stage.
#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum SceneError {
    #[error("scene {path}: cannot read it ({source})")]
    Unreadable { path: PathBuf, source: std::io::Error },
    #[error("scene {path}, line {line}: {msg}")]
    Syntax { path: PathBuf, line: usize, msg: String },
    #[error("--set {arg}: {msg}")]
    Override { arg: String, msg: String },
    #[error("scene {path}: `{key}` = {value}: {why}")]
    Invalid { path: PathBuf, key: String, value: String, why: String },
}

/// Data given as a constant vector, as "exact" (from the exact solution) or
/// as expressions of x, y, z per component (`["1e-3 * x * y", 0, 0]`).
#[derive(Clone, Debug, PartialEq)]
pub enum Data {
    Constant([f64; 3]),
    Exact,
    Expr(crate::expr::VecExpr),
}

impl Data {
    /// The value at x: the constant, or `f` of the scene's exact solution.
    pub fn at(&self, exact: Option<&Exact>, x: &[f64; 3], f: impl Fn(&Exact, &[f64; 3]) -> [f64; 3]) -> [f64; 3] {
        match self {
            Data::Constant(v) => *v,
            Data::Exact => f(exact.expect("validated: \"exact\" data needs [exact]"), x),
            Data::Expr(e) => e.at(x),
        }
    }
}

#[derive(Clone, Debug)]
pub enum MeshSpec {
    Box { min: [f64; 3], max: [f64; 3], cells: Vec<usize> },
    Gmsh { file: PathBuf },
}

/// Energy weights on the overlap (method.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Weights {
    /// α_I ramps linearly from 1 to 0 across the band (the default: the
    /// coupled patch test holds).
    Ramp,
    /// α_I = α_II = ½ on the band (comparison).
    Half,
    /// No weighting (the paper as printed: the overlap counts twice).
    None,
}

/// How Ω_I and Ω_II are glued.
#[derive(Clone, Copy, Debug)]
pub struct Coupling {
    pub layers: usize,
    pub weights: Weights,
    /// How FE nodes and particles are cut over the ranks.
    pub partition: PartitionStrategy,
    /// How M and R are integrated.
    pub transfer: Transfer,
}

/// `coupling.transfer`: the integrals of the transfer operator π = M⁻¹R.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Transfer {
    /// The paper's L² projection: M exact, R by a Gauss rule on the band
    /// cells (`meshfree.gauss`).
    #[default]
    Projection,
    /// M and R by nodal quadrature: M lumped to W = diag(∫_Ξ ψ_s) and
    /// R_sa = W_s φ_a(x_s), so π interpolates the meshfree field at the FE
    /// nodes of Ξ (pointwise collocation weighted by W). B then couples
    /// particles no farther apart than the EFG stiffness does, A_γ is about
    /// as sparse as A, and R costs one MLS evaluation per node of Ξ.
    Interpolation,
    /// Dual multipliers (method.md §4): the biorthogonal basis μ_s =
    /// (d + 2) ψ_s − 1 on each band cell, ∫ μ_s ψ_p = δ_sp ∫ ψ_p, so M is
    /// exactly W = diag(∫_Ξ ψ_s) and R_sa = ∫_Ξ μ_s φ_a by the same rule as
    /// the projection's (R's pattern is the projection's); π = W⁻¹R
    /// reproduces the FE space, so the coupled patch test holds, and A_γ
    /// has about 0.8–0.9 of the projection's nonzeros (no MᵀW⁻¹M).
    Dual,
}

impl Transfer {
    /// Whether M is diagonal (W): by nodal quadrature, or exactly for the
    /// dual multipliers.
    pub fn m_diagonal(self) -> bool {
        self != Transfer::Projection
    }

    /// The key's value that names it.
    pub fn name(self) -> &'static str {
        match self {
            Transfer::Projection => "projection",
            Transfer::Interpolation => "interpolation",
            Transfer::Dual => "dual",
        }
    }
}

/// `coupling.partition`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PartitionStrategy {
    /// One graph of FE nodes, particles and R's couplings, with FE and
    /// meshfree work as two METIS constraints: both phases balance and the
    /// glue stays on few ranks.
    Joint,
    /// The FE mesh and the particles each partitioned alone.
    Separate,
}

/// One box of the meshfree region, its particle spacing and background
/// cells. A named region is one box; a region placed around cracks far
/// apart is one box per group of cracks ([`place`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Patch {
    pub min: [f64; 3],
    pub max: [f64; 3],
    pub spacing: f64,
    pub cells: Vec<usize>,
}

/// The meshfree region Ω_II and its discretisation.
#[derive(Clone, Debug)]
pub struct MeshfreeSpec {
    pub dim: usize,
    /// The bounding box of the patches (the region itself when it is one).
    pub min: [f64; 3],
    pub max: [f64; 3],
    /// The largest patch spacing (the region's when it is one box).
    pub spacing: f64,
    pub placement: crate::particles::Placement,
    pub dilatation: f64,
    pub weight: crate::mls::Weight,
    pub basis: crate::mls::Basis,
    /// The boxes of the region, disjoint (one unless placed around cracks
    /// far apart).
    pub patches: Vec<Patch>,
    pub gauss: usize,
    pub nitsche: f64,
    pub min_rcond: f64,
    /// Young's modulus of Ω_II in a coupled scene (default: material.E).
    pub young: Option<f64>,
    /// Some when femfree placed the region around the cracks ([`place`]).
    pub placed: Option<place::Placed>,
}

impl MeshfreeSpec {
    /// The particles the patches' lattices place (before a placed region
    /// drops those that no FE cell holds; a jittered or clustered cloud
    /// moves them, and keeps their number).
    pub fn lattice_particles(&self) -> usize {
        self.patches.iter().map(|p| crate::particles::lattice_len(self.dim, p.min, p.max, p.spacing)).sum()
    }

    /// Whether `meshfree.E` is more than [`AUX_CONTRAST`] times apart from
    /// `material`'s E, either way.
    fn far_from(&self, material: &Material) -> bool {
        self.young.is_some_and(|e| apart(e, material.young))
    }

    /// The boxes of the patches.
    pub fn boxes(&self) -> Vec<([f64; 3], [f64; 3])> {
        self.patches.iter().map(|p| (p.min, p.max)).collect()
    }
    /// The region's box(es) for the progress lines: `min..max`, or the
    /// patches' boxes.
    pub fn boxes_text(&self) -> String {
        let d = self.dim;
        let one = |min: &[f64; 3], max: &[f64; 3]| format!("{:.4?}..{:.4?}", &min[..d], &max[..d]);
        match &self.patches[..] {
            [_] => one(&self.min, &self.max),
            ps => format!("{} boxes {}", ps.len(), ps.iter().map(|p| one(&p.min, &p.max)).collect::<Vec<_>>().join(", ")),
        }
    }
    /// The box of the patch that holds all of `points` (in its closure),
    /// or the region's bounding box when none does (a named region: its box).
    pub fn box_of(&self, points: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
        let tol = 1e-12 * (0..self.dim).map(|k| self.max[k] - self.min[k]).fold(0.0, f64::max);
        let holds = |p: &&Patch| points.iter().all(|x| (0..self.dim).all(|k| x[k] >= p.min[k] - tol && x[k] <= p.max[k] + tol));
        self.patches.iter().find(holds).map_or((self.min, self.max), |p| (p.min, p.max))
    }
}

#[derive(Clone, Debug)]
pub struct Dirichlet {
    pub boundary: String,
    /// The components given, checked against the scene's dimension when it
    /// is known (a Gmsh mesh's is known once it is read:
    /// [`crate::constraints::components`]); None: all of them.
    pub given: Option<Vec<usize>>,
    pub value: Data,
}

#[derive(Clone, Debug)]
pub struct Neumann {
    pub boundary: String,
    pub traction: Data,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Preset {
    Amg,
    Gamg,
    Direct,
    /// GMRES + PCFIELDSPLIT Schur on the coupled saddle point; the
    /// meshfree + Ξ block of u by MUMPS Cholesky.
    Schur,
    /// The same Schur fieldsplit with the whole u block by one BoomerAMG
    /// V-cycle: no factorisation, for supports AMG can see (dilatation up to
    /// about 1.8, README "Large coupled runs").
    #[serde(rename = "schur_amg")]
    SchurAmg,
    /// The same Schur fieldsplit with u by two levels: a symmetric SOR sweep
    /// on A_γ around P1 on the full mesh, that by one BoomerAMG V-cycle
    /// (src/solve/aux.rs): no factorisation, and particles off the FE nodes
    /// cost it little.
    #[serde(rename = "schur_aux")]
    SchurAux,
    /// `"schur_aux"` with a block smoother after its SOR sweep: each FE
    /// node of Ξ solved with the particles near it (src/solve/aux.rs,
    /// `patches`), for particles finer than the FE cells of Ξ, wide
    /// supports, cracks, and 2D clouds above 75 000 particles. The blocks
    /// are small dense factors of a fixed size; nothing else is factorised.
    #[serde(rename = "schur_patch")]
    SchurPatch,
    /// An all-meshfree scene's K_II by GMRES and two levels: a symmetric
    /// SOR sweep on K_II before and after P1 on the background cells by one
    /// BoomerAMG V-cycle (src/solve/aux.rs, `build_meshfree`): no
    /// factorisation.
    Aux,
    /// A coupled scene with M diagonal (`coupling.transfer = "dual"` or
    /// `"interpolation"`): the constraint eliminated, u_I = π u_II at Ξ's
    /// FE nodes, and the SPD system left by CG + BoomerAMG
    /// (src/solve/eliminate.rs): no multipliers in the solve, no
    /// factorisation.
    Eliminate,
}

impl Preset {
    /// The key's value that names the preset in scene files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Amg => "amg",
            Preset::Gamg => "gamg",
            Preset::Direct => "direct",
            Preset::Schur => "schur",
            Preset::SchurAmg => "schur_amg",
            Preset::SchurAux => "schur_aux",
            Preset::SchurPatch => "schur_patch",
            Preset::Aux => "aux",
            Preset::Eliminate => "eliminate",
        }
    }

    /// The fieldsplit/Schur solve of the saddle point (either u preconditioner).
    pub fn is_schur(self) -> bool {
        matches!(self, Preset::Schur | Preset::SchurAmg | Preset::SchurAux | Preset::SchurPatch)
    }

    /// A coupled route with no factorisation that grows with the problem:
    /// a Schur fieldsplit whose u split is AMG or the auxiliary space, or
    /// the elimination.
    pub fn is_factorisation_free(self) -> bool {
        matches!(self, Preset::SchurAmg | Preset::SchurAux | Preset::SchurPatch | Preset::Eliminate)
    }
}

#[derive(Clone, Debug)]
pub struct Solver {
    pub preset: Preset,
    pub rtol: f64,
    pub max_it: usize,
    pub petsc: String,
    /// γ of the augmented Lagrangian, in units of E / h_Ξ² (coupled, schur).
    pub augment: f64,
    /// The saddle point as one AIJ matrix (false) or a MatNest (true).
    pub nest: bool,
    /// Why femfree chose the preset, when the scene named none (coupled).
    pub chosen: Option<&'static str>,
}

/// `[growth]`: quasi-static crack growth (2D), every tip advancing by
/// `increment` per step in the direction of the maximum hoop stress.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Growth {
    pub steps: usize,
    pub increment: f64,
}

/// A validated scene.
#[derive(Clone, Debug)]
pub struct Scene {
    pub path: PathBuf,
    pub name: String,
    pub dim: Option<usize>,
    /// The FE mesh (Ω_I), when the scene has one.
    pub mesh: Option<MeshSpec>,
    /// The meshfree region (Ω_II), when the scene has one.
    pub meshfree: Option<MeshfreeSpec>,
    pub cracks: Vec<Crack>,
    /// The coupling, when the scene has both a mesh and a meshfree region.
    pub coupling: Option<Coupling>,
    pub probes: Vec<[f64; 3]>,
    /// The body's material, and zones of others (`[[material.zone]]`).
    pub material: Material,
    pub zones: Vec<crate::material::Zone>,
    pub exact: Option<Exact>,
    pub dirichlet: Vec<Dirichlet>,
    pub neumann: Vec<Neumann>,
    pub body_force: Option<Data>,
    pub thermal: Option<crate::thermal::Thermal>,
    pub springs: Vec<crate::springs::Spring>,
    pub growth: Option<Growth>,
    pub solver: Solver,
    pub output_dir: PathBuf,
}

impl Scene {
    /// The body's materials: `[material]` and its zones.
    pub fn materials(&self) -> crate::material::Materials {
        crate::material::Materials { default: self.material, zones: self.zones.clone() }
    }
}

/// Reads a scene file, applies `--set key=value` overrides and validates it.
pub fn load(path: &Path, overrides: &[String]) -> Result<Scene, SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Unreadable { path: path.to_path_buf(), source })?;
    load_text(path, &text, overrides)
}

/// The built-in default scene (`configs/fe_cube.toml`), used when `femfree
/// run` is given no scene file.
pub const BUILTIN: &str = include_str!("../../configs/fe_cube.toml");
pub const BUILTIN_PATH: &str = "configs/fe_cube.toml (built-in)";

/// Like [`load`], for scene text already in memory; `path` names it in errors.
pub fn load_text(path: &Path, text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
    let text = text.to_string();
    // First pass on the text itself, so file errors carry a line number.
    let syntax = |e: toml::de::Error| {
        let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1).unwrap_or(0);
        let src = text.lines().nth(line.saturating_sub(1)).unwrap_or("").trim();
        let msg = e.message().trim().replace('\n', " ");
        SceneError::Syntax { path: path.to_path_buf(), line, msg: if src.is_empty() { msg } else { format!("`{src}`: {msg}") } }
    };
    let raw: raw::RawScene = toml::from_str(&text).map_err(syntax)?;
    let raw = if overrides.is_empty() {
        raw
    } else {
        let mut value: toml::Value = toml::from_str(&text).map_err(syntax)?;
        for arg in overrides {
            apply_override(&mut value, arg)?;
        }
        let ov = overrides.join(" ");
        raw::RawScene::deserialize_value(value).map_err(|e| SceneError::Override { arg: ov, msg: e.message().trim().replace('\n', " ") })?
    };
    validate(path, raw)
}

impl raw::RawScene {
    fn deserialize_value(v: toml::Value) -> Result<raw::RawScene, toml::de::Error> {
        serde::Deserialize::deserialize(v)
    }
}

/// `a.b.c=value` (or `!key`, which removes a top-level key); the value is read as TOML (`4`, `[8,8]`, `"amg"`) and as a
/// plain string when it is not valid TOML. Array elements by index: `dirichlet.0.value`.
fn apply_override(root: &mut toml::Value, arg: &str) -> Result<(), SceneError> {
    let bad = |msg: &str| SceneError::Override { arg: arg.to_string(), msg: msg.to_string() };
    // `!key`: removes a top-level key (a study turns a coupled scene into
    // plain FE with `!meshfree !coupling`)
    if let Some(key) = arg.strip_prefix('!') {
        let t = root.as_table_mut().ok_or_else(|| bad("the scene is not a table"))?;
        return t.remove(key.trim()).map(|_| ()).ok_or_else(|| bad(&format!("the scene has no top-level key `{}` to remove", key.trim())));
    }
    let (key, val) = arg.split_once('=').ok_or_else(|| bad("expected key=value, e.g. --set mesh.cells=[8,8,8]"))?;
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {val}")) {
        Ok(mut t) => t.remove("v").expect("key v was just parsed"),
        Err(_) => toml::Value::String(val.to_string()),
    };
    let parts: Vec<&str> = key.trim().split('.').collect();
    let mut cur = root;
    for (i, p) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        cur = match cur {
            toml::Value::Table(t) => {
                if last {
                    t.insert(p.to_string(), parsed);
                    return Ok(());
                }
                t.entry(p.to_string()).or_insert_with(|| toml::Value::Table(toml::Table::new()))
            }
            toml::Value::Array(a) => {
                let idx: usize = p.parse().map_err(|_| bad(&format!("`{p}` is not an index into the array before it")))?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or_else(|| bad(&format!("index {idx} is out of range (the array has {len} entries)")))?;
                if last {
                    *slot = parsed;
                    return Ok(());
                }
                slot
            }
            _ => return Err(bad(&format!("`{}` is not a table", parts[..i].join(".")))),
        };
    }
    Err(bad("empty key"))
}

struct V<'a> {
    path: &'a Path,
}

impl V<'_> {
    fn err(&self, key: &str, value: impl std::fmt::Display, why: impl Into<String>) -> SceneError {
        SceneError::Invalid { path: self.path.to_path_buf(), key: key.into(), value: value.to_string(), why: why.into() }
    }
    fn vec3(&self, key: &str, v: &[f64], dim: usize) -> Result<[f64; 3], SceneError> {
        if v.len() != dim {
            return Err(self.err(key, format!("{v:?}"), format!("give {dim} numbers, one per coordinate")));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.err(key, format!("{v:?}"), "all entries must be finite numbers"));
        }
        let mut o = [0.0; 3];
        o[..dim].copy_from_slice(v);
        Ok(o)
    }
    fn data(&self, key: &str, v: &toml::Value, dim: usize, has_exact: bool) -> Result<Data, SceneError> {
        match v {
            toml::Value::String(s) if s == "exact" => {
                if has_exact {
                    Ok(Data::Exact)
                } else {
                    Err(self.err(key, "\"exact\"", "the scene has no [exact] solution to take it from; add one or give a vector"))
                }
            }
            toml::Value::Array(a) if a.iter().any(|x| x.is_str()) => {
                if a.len() != dim {
                    return Err(self.err(key, v, format!("give {dim} components, numbers or expressions of x, y, z")));
                }
                let mut comps = Vec::new();
                for (k, x) in a.iter().enumerate() {
                    let text = match x {
                        toml::Value::String(t) => t.clone(),
                        x => match x.as_float().or_else(|| x.as_integer().map(|i| i as f64)) {
                            Some(n) if n.is_finite() => format!("{n:?}"),
                            _ => return Err(self.err(&format!("{key}[{k}]"), x, "expected a number or an expression of x, y, z")),
                        },
                    };
                    comps.push(crate::expr::Expr::parse(&text).map_err(|why| self.err(&format!("{key}[{k}]"), x, why))?);
                }
                Ok(Data::Expr(crate::expr::VecExpr::new(comps)))
            }
            toml::Value::Array(a) => {
                let nums: Option<Vec<f64>> = a.iter().map(|x| x.as_float().or_else(|| x.as_integer().map(|i| i as f64))).collect();
                let nums = nums.ok_or_else(|| self.err(key, v, "expected numbers"))?;
                Ok(Data::Constant(self.vec3(key, &nums, dim)?))
            }
            _ => Err(self.err(key, v, format!("expected \"exact\", a vector of {dim} numbers, or expressions of x, y, z"))),
        }
    }
}

fn validate(path: &Path, r: raw::RawScene) -> Result<Scene, SceneError> {
    let v = V { path };
    let (mesh, dim) = mesh_spec(&v, path, &r)?;
    let meshfree = meshfree_region(&v, path, &r, mesh.as_ref())?;
    let dim = match (&mesh, &meshfree) {
        (Some(_), Some(mf)) => {
            if dim.is_some_and(|d| d != mf.dim) {
                return Err(v.err(
                    "meshfree.min",
                    format!("{:?}", &mf.min[..mf.dim]),
                    "the meshfree region must have the dimension of the mesh",
                ));
            }
            Some(mf.dim)
        }
        (None, None) => return Err(v.err("mesh", "missing", "a scene needs a [mesh] (finite elements) or a [meshfree] region")),
        (None, Some(mf)) => Some(mf.dim),
        _ => dim,
    };
    if meshfree.as_ref().is_some_and(|m| m.young.is_some()) && mesh.is_none() {
        return Err(v.err(
            "meshfree.E",
            "given",
            "meshfree.E sets Ω_II's stiffness in a coupled scene; a meshfree-only scene takes material.E",
        ));
    }
    let coupling = coupling_spec(&v, &r, mesh.is_some() && meshfree.is_some())?;
    let cracks = crack_specs(&v, &r, meshfree.as_ref(), mesh.as_ref())?;
    let probes: Vec<[f64; 3]> = match &r.probes {
        None => Vec::new(),
        Some(ps) => ps.iter().map(|p| v.vec3("probes", p, dim.unwrap_or(p.len()))).collect::<Result<_, _>>()?,
    };
    let material = material_spec(&v, &r, dim)?;
    let body = effects::body_box(mesh.as_ref(), meshfree.as_ref());
    let gmsh = matches!(mesh, Some(MeshSpec::Gmsh { .. }));
    let zones = effects::zones(&v, &r, &material, dim, body, gmsh)?;
    if !zones.is_empty() && r.exact.is_some() {
        return Err(v.err("material.zone", "given with [exact]", "an exact solution is of one material: drop the zones or [exact]"));
    }
    if !zones.is_empty() && meshfree.as_ref().is_some_and(|m| m.young.is_some()) {
        return Err(v.err("meshfree.E", "given with [[material.zone]]", "give Ω_II's material as a zone over the meshfree region instead"));
    }
    let thermal = effects::thermal(&v, &r, material.expansion != 0.0 || zones.iter().any(|z| z.material.expansion != 0.0))?;
    let springs = effects::springs(&v, &r, dim)?;
    let exact = match &r.exact {
        None => None,
        Some(e) => Some(exact::from_raw(e, &material, dim).map_err(|(key, value, why)| v.err(&key, value, why))?),
    };
    if let Some(Exact::Griffith { center, a, angle, .. }) = &exact {
        // the exact field's crack is one of the scene's
        let e = [a * angle.cos(), a * angle.sin()];
        let ends = [[center[0] - e[0], center[1] - e[1]], [center[0] + e[0], center[1] + e[1]]];
        let near = |p: &[f64; 3], q: &[f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]) <= 1e-9 * a;
        let found = cracks.iter().any(|c| {
            c.given.len() == 2
                && ((near(&c.given[0], &ends[0]) && near(&c.given[1], &ends[1]))
                    || (near(&c.given[0], &ends[1]) && near(&c.given[1], &ends[0])))
        });
        if !found {
            return Err(v.err(
                "exact.center",
                format!("{:?}", &center[..2]),
                format!("the Griffith field's crack runs from {:?} to {:?}: give that segment as a [[crack]]", ends[0], ends[1]),
            ));
        }
    }
    let exact = match (exact, r.exact.as_ref().and_then(|e| e.free_expansion)) {
        (Some(base), Some(true)) => Some(exact::with_free_expansion(&v, base, thermal.as_ref(), &material, dim)?),
        (exact, _) => exact,
    };
    let expanded = matches!(exact, Some(Exact::Expanded { .. }));
    let (dirichlet, neumann, body_force) = conditions(&v, &r, dim, exact.is_some())?;
    if body_force == Some(Data::Exact) && thermal.as_ref().is_some_and(|t| !t.uniform()) && !expanded {
        return Err(v.err(
            "body_force",
            "\"exact\"",
            "with a temperature that varies, the body force that balances the exact field needs ∇T: give the body force itself, or add exact.free_expansion = true (a temperature linear in x, or in 2D a harmonic quadratic, expands the body without stress)",
        ));
    }
    let temperature = temperature_data(thermal.as_ref());
    let expressions =
        Expressions { dirichlet: &dirichlet, neumann: &neumann, body_force: body_force.as_ref(), temperature: temperature.as_ref() };
    check_expressions(&v, mesh.as_ref(), meshfree.as_ref(), dim.unwrap_or(3), &expressions)?;
    // femfree's route for a coupled scene (a Gmsh mesh may be read): the
    // preset of a scene that names none, and the transfer of one that names
    // none, the dual multipliers where the route is the elimination (M
    // diagonal, the projection's accuracy), whatever solver the scene
    // names: the discretisation does not follow the solver (a "direct"
    // oracle solves the same problem)
    let named = coupling.as_ref().filter(|_| r.coupling.as_ref().is_some_and(|c| c.transfer.is_some())).map(|c| c.transfer);
    let route = match &coupling {
        Some(_) => {
            let asked = Asked {
                v: &v,
                dim,
                mesh: mesh.as_ref(),
                mf: meshfree.as_ref(),
                cracks: &cracks,
                material: &material,
                zones: &zones,
                transfer: named,
            };
            Some(coupled_preset(&asked)?)
        }
        None => None,
    };
    let mut coupling = coupling;
    if let (Some(c), None, Some((Preset::Eliminate, _))) = (coupling.as_mut(), named, route) {
        c.transfer = Transfer::Dual;
    }
    let choose = || Ok(route.expect("asked for a coupled scene"));
    let alone = meshfree.as_ref().filter(|_| mesh.is_none());
    let solver = solver_spec(&v, &r, coupling.is_some().then_some(&choose as &Choose), alone)?;
    if let Some(c) = coupling.as_ref().filter(|c| solver.preset == Preset::Eliminate && !c.transfer.m_diagonal()) {
        return Err(v.err(
            "solver.preset",
            "\"eliminate\"",
            format!(
                "\"eliminate\" solves u_I = W⁻¹R u_II at Ξ's FE nodes, which needs M diagonal; coupling.transfer is \"{}\": set coupling.transfer = \"dual\" (the projection's accuracy) or \"interpolation\", or take another preset",
                c.transfer.name()
            ),
        ));
    }
    // "schur_amg"'s V-cycle (and "schur_aux"'s smoother) sees the whole u
    // block, and the augmented glue couples each band node to its
    // particles: kept on one rank by the joint partition, 75 against 324
    // outer iterations on 4 ranks (K = 4, "schur_amg"); "eliminate"'s π
    // rows couple them too
    if let Some(c) = coupling.as_mut().filter(|_| solver.preset.is_factorisation_free()) {
        if r.coupling.as_ref().and_then(|c| c.partition.as_deref()).is_none() {
            c.partition = PartitionStrategy::Joint;
        }
    }
    let growth = growth_spec(&v, &r, meshfree.as_ref(), &cracks)?;
    let name =
        r.name.clone().unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into()));
    let output_dir = PathBuf::from(r.output.dir.clone().unwrap_or_else(|| format!("out/{name}")));
    Ok(Scene {
        path: path.to_path_buf(),
        name,
        dim,
        mesh,
        meshfree,
        cracks,
        coupling,
        probes,
        material,
        zones,
        exact,
        dirichlet,
        neumann,
        body_force,
        thermal,
        springs,
        growth,
        solver,
        output_dir,
    })
}

/// `[growth]`: needs 2D crack tips in a region femfree places (so that it
/// can follow them).
fn growth_spec(
    v: &V,
    r: &raw::RawScene,
    meshfree: Option<&MeshfreeSpec>,
    cracks: &[crate::crack::Crack],
) -> Result<Option<Growth>, SceneError> {
    let Some(g) = &r.growth else { return Ok(None) };
    if !(1..=200).contains(&g.steps) {
        return Err(v.err("growth.steps", g.steps, "give 1 to 200 growth steps"));
    }
    if !(g.increment.is_finite() && g.increment > 0.0) {
        return Err(v.err("growth.increment", g.increment, "the crack extension per step must be a positive length"));
    }
    if cracks.iter().all(|c| c.tip_frames().is_empty()) {
        return Err(v.err("growth", "given", "no 2D crack tip to grow: give a [[crack]] polyline with an end inside the body"));
    }
    let Some(mf) = meshfree.filter(|m| m.placed.is_some()) else {
        return Err(v.err(
            "growth",
            "given with a named meshfree region",
            "the meshfree region must follow the tips: let femfree place it (drop meshfree.min and meshfree.max; a [mesh] is needed)",
        ));
    };
    let h = mf.placed.expect("filtered").cell_size;
    if g.increment < h {
        return Err(v.err(
            "growth.increment",
            g.increment,
            format!(
                "a step shorter than an FE cell (h = {h}) is not resolved; give at least {h} (about {} keeps the last kink out of the next tip's SIF domain)",
                4.0 * h
            ),
        ));
    }
    if matches!(mf.placement, crate::particles::Placement::File(_)) {
        return Err(v.err(
            "meshfree.particles",
            "\"file\"",
            "a particle file cannot follow the growing cracks: use \"lattice\" (or \"jittered\") with [growth]",
        ));
    }
    Ok(Some(Growth { steps: g.steps as usize, increment: g.increment }))
}

/// `[mesh]`: a box or a Gmsh file, and the dimension when it is known.
fn mesh_spec(v: &V, path: &Path, r: &raw::RawScene) -> Result<(Option<MeshSpec>, Option<usize>), SceneError> {
    Ok(match r.mesh.as_ref().map(|m| m.kind.as_str()) {
        None => (None, None),
        Some(kind) => {
            let rm = r.mesh.as_ref().expect("some");
            match kind {
                "box" => {
                    let cells = rm
                        .cells
                        .as_ref()
                        .ok_or_else(|| v.err("mesh.cells", "missing", "a box mesh needs cells = [nx, ny] or [nx, ny, nz]"))?;
                    let dim = cells.len();
                    if dim != 2 && dim != 3 {
                        return Err(v.err("mesh.cells", format!("{cells:?}"), "give 2 (2D) or 3 (3D) cell counts"));
                    }
                    if let Some(c) = cells.iter().find(|&&c| c < 1) {
                        return Err(v.err("mesh.cells", format!("{cells:?}"), format!("cell counts must be at least 1 (found {c})")));
                    }
                    if cells.iter().map(|&c| c as f64 + 1.0).product::<f64>() * dim as f64 > i32::MAX as f64 {
                        return Err(v.err("mesh.cells", format!("{cells:?}"), "too many unknowns for 32-bit PETSc indices"));
                    }
                    let min = v.vec3("mesh.min", rm.min.as_deref().unwrap_or(&vec![0.0; dim]), dim)?;
                    let max = v.vec3("mesh.max", rm.max.as_deref().unwrap_or(&vec![1.0; dim]), dim)?;
                    if (0..dim).any(|k| max[k] <= min[k]) {
                        return Err(v.err(
                            "mesh.max",
                            format!("{:?}", &max[..dim]),
                            format!("must exceed mesh.min = {:?} in every coordinate", &min[..dim]),
                        ));
                    }
                    if rm.file.is_some() {
                        return Err(v.err("mesh.file", "given", "a box mesh takes no file; use kind = \"gmsh\" to read one"));
                    }
                    (Some(MeshSpec::Box { min, max, cells: cells.iter().map(|&c| c as usize).collect() }), Some(dim))
                }
                "gmsh" => {
                    let file =
                        rm.file.as_ref().ok_or_else(|| v.err("mesh.file", "missing", "a gmsh mesh needs file = \"path/to/mesh.msh\""))?;
                    for (k, given) in [("mesh.cells", rm.cells.is_some()), ("mesh.min", rm.min.is_some()), ("mesh.max", rm.max.is_some())] {
                        if given {
                            return Err(v.err(k, "given", "a gmsh mesh takes only `file`"));
                        }
                    }
                    let p = PathBuf::from(file);
                    let p = if p.is_relative() { path.parent().unwrap_or(Path::new(".")).join(p) } else { p };
                    (Some(MeshSpec::Gmsh { file: p }), None)
                }
                other => return Err(v.err("mesh.kind", format!("\"{other}\""), "expected \"box\" or \"gmsh\"")),
            }
        }
    })
}

/// `[coupling]`, for a scene with both a mesh and a meshfree region.
fn coupling_spec(v: &V, r: &raw::RawScene, both: bool) -> Result<Option<Coupling>, SceneError> {
    Ok(match (&r.coupling, both) {
        (None, false) => None,
        (Some(_), false) => return Err(v.err("coupling", "given", "[coupling] needs both a [mesh] and a [meshfree] region")),
        (c, true) => {
            let layers = c.as_ref().and_then(|c| c.layers).unwrap_or(1);
            if !(1..=64).contains(&layers) {
                return Err(v.err("coupling.layers", layers, "the overlap is 1 to 64 element layers wide"));
            }
            let weights = match c.as_ref().and_then(|c| c.weights.as_deref()).unwrap_or("ramp") {
                "ramp" => Weights::Ramp,
                "half" => Weights::Half,
                "none" => Weights::None,
                o => {
                    return Err(v.err(
                        "coupling.weights",
                        format!("\"{o}\""),
                        "expected \"ramp\" (the default), \"half\" or \"none\" (the paper as printed)",
                    ))
                }
            };
            if let Some(p @ ("amg" | "gamg")) = r.solver.preset.as_deref() {
                return Err(v.err(
                    "solver.preset",
                    format!("\"{p}\""),
                    "coupled scenes are saddle points: use \"schur\" (GMRES + fieldsplit, MUMPS on the meshfree block), \"schur_aux\" or \"schur_amg\" (the same with u by two levels around AMG or by one AMG cycle, for dilatations up to about 1.8) or \"direct\" (MUMPS); with none named femfree picks \"schur\" or \"schur_aux\"",
                ));
            }
            let partition = match c.as_ref().and_then(|c| c.partition.as_deref()).unwrap_or("separate") {
                "joint" => PartitionStrategy::Joint,
                "separate" => PartitionStrategy::Separate,
                o => {
                    return Err(v.err(
                        "coupling.partition",
                        format!("\"{o}\""),
                        "expected \"separate\" (FE mesh and particles each alone: the default, \"joint\" with \"schur_aux\" and \"schur_amg\") or \"joint\" (one graph, both balanced)",
                    ))
                }
            };
            let transfer = match c.as_ref().and_then(|c| c.transfer.as_deref()).unwrap_or("projection") {
                "projection" => Transfer::Projection,
                "interpolation" => Transfer::Interpolation,
                "dual" => Transfer::Dual,
                o => {
                    return Err(v.err(
                        "coupling.transfer",
                        format!("\"{o}\""),
                        "expected \"projection\" (the paper's L² projection, the default), \"interpolation\" (M and R by nodal quadrature: π interpolates the meshfree field at the FE nodes) or \"dual\" (biorthogonal multipliers: M diagonal, R integrated)",
                    ))
                }
            };
            Some(Coupling { layers: layers as usize, weights, partition, transfer })
        }
    })
}

/// A `[[crack]]` as the scene gives it: `points` (a 2D polyline, a 3D
/// polygon), or a 3D disc's `center`, `normal` and `radius`.
enum CrackShape {
    Points(Vec<[f64; 3]>),
    Disc { center: [f64; 3], normal: [f64; 3], radius: f64 },
}

impl CrackShape {
    fn read(v: &V, i: usize, c: &raw::RawCrack, dim: usize) -> Result<CrackShape, SceneError> {
        let disc = c.center.is_some() || c.normal.is_some() || c.radius.is_some();
        match (&c.points, disc) {
            (Some(_), true) => Err(v.err(
                &format!("crack[{i}].points"),
                "given with center, normal or radius",
                "a crack is either points (a polyline or polygon) or a disc (center, normal, radius): drop one",
            )),
            (Some(p), false) => {
                let key = format!("crack[{i}].points");
                Ok(CrackShape::Points(p.iter().map(|p| v.vec3(&key, p, dim)).collect::<Result<_, _>>()?))
            }
            (None, true) => {
                if dim != 3 {
                    return Err(v.err(&format!("crack[{i}].center"), "given", "a disc crack is 3D; a 2D crack is a polyline: give points"));
                }
                let need = |k: &str| v.err(&format!("crack[{i}].{k}"), "missing", "a disc crack needs center, normal and radius");
                let center = v.vec3(&format!("crack[{i}].center"), c.center.as_ref().ok_or_else(|| need("center"))?, 3)?;
                let normal = v.vec3(&format!("crack[{i}].normal"), c.normal.as_ref().ok_or_else(|| need("normal"))?, 3)?;
                let radius = c.radius.ok_or_else(|| need("radius"))?;
                if normal == [0.0; 3] {
                    return Err(v.err(&format!("crack[{i}].normal"), format!("{normal:?}"), "the disc's normal must not be zero"));
                }
                if !(radius.is_finite() && radius > 0.0) {
                    return Err(v.err(&format!("crack[{i}].radius"), radius, "the disc's radius must be a positive length"));
                }
                Ok(CrackShape::Disc { center, normal, radius })
            }
            (None, false) => Err(v.err(
                &format!("crack[{i}].points"),
                "missing",
                "give the crack's points (a 2D polyline or 3D polygon), or a 3D disc's center, normal and radius",
            )),
        }
    }

    /// The points that bound the crack (a disc: its rim).
    fn points(&self) -> Vec<[f64; 3]> {
        match self {
            CrackShape::Points(p) => p.clone(),
            CrackShape::Disc { center, normal, radius } => crate::crack::disc_rim(*center, *normal, *radius),
        }
    }

    /// The crack in a region min..max; an error names the key.
    /// The crack in the region `(min, max)` of a body whose box is `body`
    /// (a box mesh); an error names the key.
    #[allow(clippy::too_many_arguments)]
    fn build(
        &self,
        v: &V,
        i: usize,
        c: &raw::RawCrack,
        dim: usize,
        criterion: Criterion,
        (min, max): ([f64; 3], [f64; 3]),
        body: Option<([f64; 3], [f64; 3])>,
    ) -> Result<Crack, SceneError> {
        match self {
            CrackShape::Points(p) => Crack::new(i, dim, p.clone(), criterion, min, max)
                .map_err(|e| v.err(&format!("crack[{i}].points"), format!("{:?}", c.points.as_deref().unwrap_or_default()), e.to_string())),
            CrackShape::Disc { center, normal, radius } => Crack::disc(i, (*center, *normal, *radius), criterion, (min, max), body)
                .map_err(|e| v.err(&format!("crack[{i}].center"), format!("{center:?} (radius {radius})"), e.to_string())),
        }
    }
}

/// `[[crack]]`s, inside the meshfree region.
fn crack_specs(v: &V, r: &raw::RawScene, meshfree: Option<&MeshfreeSpec>, mesh: Option<&MeshSpec>) -> Result<Vec<Crack>, SceneError> {
    let body = match mesh {
        Some(MeshSpec::Box { min, max, .. }) => Some((*min, *max)),
        _ => None,
    };
    let mut cracks = Vec::new();
    for (i, c) in r.crack.iter().enumerate() {
        let mf = meshfree.expect("checked: cracks need a meshfree region");
        let shape = CrackShape::read(v, i, c, mf.dim)?;
        let criterion = match c.criterion.as_deref().unwrap_or("visibility") {
            "visibility" => Criterion::Visibility,
            "diffraction" => Criterion::Diffraction,
            o => return Err(v.err(&format!("crack[{i}].criterion"), format!("\"{o}\""), "expected \"visibility\" or \"diffraction\"")),
        };
        // the patch that holds the crack (a placed region's; the region
        // itself when it is one box)
        let clamp = |x: [f64; 3]| body.map_or(x, |(lo, hi)| [0, 1, 2].map(|k| x[k].clamp(lo[k], hi[k])));
        let points: Vec<[f64; 3]> = shape.points().into_iter().map(clamp).collect();
        cracks.push(shape.build(v, i, c, mf.dim, criterion, mf.box_of(&points), body)?);
    }
    if let Some((i, j, at)) = crate::crack::first_crossing(&cracks, 1e-9) {
        let why = if i == j {
            format!("the polyline crosses itself (its segment from {at:?})")
        } else {
            format!("its segment from {at:?} crosses or touches crack[{i}]")
        };
        return Err(v.err(
            &format!("crack[{j}].points"),
            format!("{:?}", r.crack[j].points.as_deref().unwrap_or_default()),
            format!("{why}: faces and tips would be undefined; move the points (two cracks that meet are one polyline)"),
        ));
    }
    Ok(cracks)
}

/// `[material]`.
fn material_spec(v: &V, r: &raw::RawScene, dim: Option<usize>) -> Result<Material, SceneError> {
    let m = &r.material;
    if !(m.e > 0.0 && m.e.is_finite()) {
        return Err(v.err("material.E", m.e, "Young's modulus must be a positive number"));
    }
    if !(m.nu > -1.0 && m.nu < 0.5) {
        return Err(v.err(
            "material.nu",
            m.nu,
            "Poisson's ratio must lie in (-1, 0.5); 0.5 is incompressible, which P1 elements cannot represent",
        ));
    }
    let plane_stress = match (m.plane.as_deref(), dim) {
        (None, _) | (Some("strain"), _) => false,
        (Some("stress"), _) => true,
        (Some(o), _) => return Err(v.err("material.plane", format!("\"{o}\""), "expected \"strain\" or \"stress\"")),
    };
    if m.plane.is_some() && dim == Some(3) {
        return Err(v.err("material.plane", format!("{:?}", m.plane.as_deref().unwrap_or("")), "only 2D scenes take plane strain/stress"));
    }
    let expansion = m.expansion.unwrap_or(0.0);
    if !expansion.is_finite() {
        return Err(v.err("material.expansion", expansion, "the thermal expansion coefficient must be a finite number"));
    }
    Ok(Material::new(m.e, m.nu, plane_stress).with_expansion(expansion))
}

type Conditions = (Vec<Dirichlet>, Vec<Neumann>, Option<Data>);

/// `[[dirichlet]]`, `[[neumann]]` and `body_force`.
fn conditions(v: &V, r: &raw::RawScene, dim: Option<usize>, has_exact: bool) -> Result<Conditions, SceneError> {
    let ddim = dim.unwrap_or(3);
    let mut dirichlet = Vec::new();
    for (i, d) in r.dirichlet.iter().enumerate() {
        let key = format!("dirichlet[{i}]");
        let value = v.data(&format!("{key}.value"), &d.value, ddim_or(dim, &d.value), has_exact)?;
        // with a Gmsh mesh alone the dimension is the mesh's: all components
        // by default, and given ones checked once it is read
        let given: Option<Vec<usize>> = match &d.components {
            None => None,
            Some(c) => {
                if c.is_empty() || c.iter().any(|&k| k < 0 || k >= ddim as i64) {
                    return Err(v.err(&format!("{key}.components"), format!("{c:?}"), format!("components are 0..{}", ddim - 1)));
                }
                Some(c.iter().map(|&k| k as usize).collect())
            }
        };
        dirichlet.push(Dirichlet { boundary: d.boundary.clone(), given, value });
    }
    let mut neumann = Vec::new();
    for (i, n) in r.neumann.iter().enumerate() {
        let key = format!("neumann[{i}].traction");
        neumann.push(Neumann { boundary: n.boundary.clone(), traction: v.data(&key, &n.traction, ddim_or(dim, &n.traction), has_exact)? });
    }
    let body_force = match &r.body_force {
        None => None,
        Some(b) => Some(v.data("body_force", b, ddim_or(dim, b), has_exact)?),
    };
    Ok((dirichlet, neumann, body_force))
}

/// The data that may hold expressions of x (the temperature as a
/// one-component vector).
struct Expressions<'a> {
    dirichlet: &'a [Dirichlet],
    neumann: &'a [Neumann],
    body_force: Option<&'a Data>,
    temperature: Option<&'a Data>,
}

/// Expressions are evaluated on an 11-point-per-side grid over the body's
/// box (a Gmsh mesh's box is known only later: there at the origin alone):
/// a value that is not finite there (a division by zero) is an error naming
/// the key and the point.
fn check_expressions(
    v: &V,
    mesh: Option<&MeshSpec>,
    meshfree: Option<&MeshfreeSpec>,
    dim: usize,
    c: &Expressions,
) -> Result<(), SceneError> {
    let (lo, hi) = match (mesh, meshfree) {
        (Some(MeshSpec::Box { min, max, .. }), _) => (*min, *max),
        (None, Some(m)) => (m.min, m.max),
        // a Gmsh mesh: checked at its nodes once it is read (Scene::check_expressions_at)
        _ => return Ok(()),
    };
    let n = 10;
    let count = if dim == 3 { (n + 1) * (n + 1) * (n + 1) } else { (n + 1) * (n + 1) };
    let grid = (0..count).map(|q| {
        let idx = [q % (n + 1), (q / (n + 1)) % (n + 1), q / ((n + 1) * (n + 1))];
        let mut x = [0.0; 3];
        for k in 0..dim {
            x[k] = lo[k] + (hi[k] - lo[k]) * idx[k] as f64 / n as f64;
        }
        x
    });
    check_expressions_at(v, dim, c, grid)
}

/// The expressions of `c` at `points`: a value that is not finite is an
/// error naming the key, the component and the point.
fn check_expressions_at(v: &V, dim: usize, c: &Expressions, points: impl Iterator<Item = [f64; 3]>) -> Result<(), SceneError> {
    let mut items: Vec<(String, &Data)> = Vec::new();
    items.extend(c.dirichlet.iter().enumerate().map(|(i, d)| (format!("dirichlet[{i}].value"), &d.value)));
    items.extend(c.neumann.iter().enumerate().map(|(i, n)| (format!("neumann[{i}].traction"), &n.traction)));
    items.extend(c.body_force.map(|b| ("body_force".to_string(), b)));
    items.extend(c.temperature.map(|t| ("thermal.temperature".to_string(), t)));
    let items: Vec<_> = items.into_iter().filter_map(|(k, d)| if let Data::Expr(e) = d { Some((k, e)) } else { None }).collect();
    if items.is_empty() {
        return Ok(());
    }
    for x in points {
        for (key, e) in &items {
            let val = e.at(&x);
            if let Some(c) = (0..dim).find(|&c| !val[c].is_finite()) {
                return Err(v.err(
                    &if key.starts_with("thermal") { key.clone() } else { format!("{key}[{c}]") },
                    format!("\"{}\"", e.texts()[c]),
                    format!("is {} at {:?} (a division by zero?); give an expression that is finite on the body", val[c], &x[..dim]),
                ));
            }
        }
    }
    Ok(())
}

impl Scene {
    /// The scene's expressions at the nodes of a Gmsh mesh, once it is read
    /// (a box's are checked on a grid when the scene is validated).
    pub fn check_expressions_at(&self, dim: usize, points: &[[f64; 3]]) -> Result<(), SceneError> {
        let temperature = temperature_data(self.thermal.as_ref());
        let c = Expressions {
            dirichlet: &self.dirichlet,
            neumann: &self.neumann,
            body_force: self.body_force.as_ref(),
            temperature: temperature.as_ref(),
        };
        check_expressions_at(&V { path: &self.path }, dim, &c, points.iter().copied())
    }
}

/// The temperature as one-component data, when it is an expression.
fn temperature_data(thermal: Option<&crate::thermal::Thermal>) -> Option<Data> {
    match thermal.map(|t| &t.temperature) {
        Some(crate::thermal::Temperature::Expr(e)) => Some(Data::Expr(e.clone())),
        _ => None,
    }
}

/// The largest dilatation at which one BoomerAMG cycle sees the EFG rows
/// (README "Large coupled runs": 52-70 outer iterations at 1.6 in 3D; 458
/// at 2.2 in 3D and 489-687 at 2.5 in 2D).
pub const AMG_DILATATION: f64 = 1.8;

/// The finest particle spacing, in FE cells, at which `"schur_aux"`'s
/// point smoother is chosen: it falls behind when many particles share an
/// FE cell. `coupled_mms_3d` on 16³ cells, 2 layers, 2 ranks, outer
/// iterations and solve time at δ/h = 1, 0.8, 2/3, 0.57, 0.53, 0.5
/// (README "Large coupled runs", sixteenth and seventeenth parts; the patch
/// sweep femfree's own):
///
/// | route | 1 | 0.8 | 2/3 | 0.57 | 0.53 | 0.5 |
/// |---|---|---|---|---|---|---|
/// | `"schur_aux"` | 55, 0.73 s | 79, 1.54 s | 163, 4.18 s | 611, 22.1 s | none in 1000 | none |
/// | `"schur_patch"` (symmetric smoother) | 29, 0.95 s | 24, 1.03 s | 25, 1.93 s | 48, 5.01 s | 71, 9.48 s | 143, 23.8 s |
/// | `"schur"` (MUMPS) | 26, 2.28 s | 26, 3.33 s | 26, 6.72 s | 26, 13.4 s | 27, 14.3 s | 27, 18.8 s |
///
/// (`"schur_patch"`'s smoother is multiplicative since the nineteenth
/// part: 28 outer iterations in 1.69 s at 2/3, and 71 in 8.55 s at 0.55.)
pub const AUX_SPACING: f64 = 0.9;

/// The finest particle spacing, in FE cells, at which a factorisation-free
/// route is chosen (`"schur_patch"`; `"schur"` below, the faster at h/2 in
/// the table of [`AUX_SPACING`], though 4.1 times heavier: 1 321 against
/// 319 MiB). With the multiplicative smoother (README "Large coupled runs,
/// twenty-second part"): at h/2 on the FE nodes 135 outer iterations in
/// 0.68 of MUMPS's time, falling with h (116 and 0.31 at 96 k dofs); off
/// the nodes (jittered 0.3) 295 in 1.7 times its time, 298 at 0.47 h, and
/// none in 1 000 at 0.4 h, so the cliff is between 0.4 and 0.5 of a cell
/// (off the nodes measured at 16³ only). The wider patches of Ξ's outer
/// nodes ([`crate::solve::aux::OUTER_RADIUS`]; twenty-third part, other
/// draws of the jitter, 2 layers) take h/2 and 0.47 h off the nodes to
/// 118 and 108 outer iterations, 0.82 and 0.62 of MUMPS's time at 0.26
/// and 0.19 of its peak, but 0.45 h to 205, 1.5 times its time: one
/// draw each at 16³, so the threshold stays.
pub const PATCH_SPACING: f64 = 0.52;

/// The largest ratio between `meshfree.E` and the material's E (either way)
/// at which a factorisation-free route is chosen. The auxiliary space takes
/// each side's E (α_I C_I + α_II C_II on a cell of Ξ). `coupled_mms_3d`, δ
/// = h, 2 layers, 2 ranks, E = 1000, outer iterations of `"schur_aux"`
/// (README "Large coupled runs, eighteenth part"):
///
/// | meshfree.E / E | 1e-6 | 1e-3 | 1e-2 | 0.1 | 0.5 | 10 | 100 | 1000 |
/// |---|---|---|---|---|---|---|---|---|
/// | 16³ cells | none in 1000 | 146 | 107 | 80 | 62 | 49 | 67 | 131 |
/// | 24³ cells | | | 101 | | | | 72 | |
///
/// At 24³ it solves in 3.9 and 2.7 s against `"schur"`'s 8.8 and 7.6 s
/// (1e-2 and 100), at 0.27 of its peak.
pub const AUX_CONTRAST: f64 = 100.0;

/// Why a 3D all-meshfree scene that names no preset gets `"aux"`.
/// `mf_cube_3d` on 2 ranks (README "Large coupled runs, twentieth part"):
/// at dilatation 2.5 its count is flat (242, 240, 250 at spacings 1/12,
/// 1/16, 1/20), and at 1/20 it takes 26–28 s (26.0 s without the CI
/// running beside it: README, twenty-second part); at 2.2 it takes 20 s
/// against CG + BoomerAMG's 42 s (422 iterations) and MUMPS's 60 s (3.5
/// GiB per rank, 5.6 times its peak); at 1.6 17 iterations against AMG's 28. Below
/// about 10 000 dofs MUMPS is faster (1/12, 2.5: 4.5 against 5.0 s), and
/// on a cracked cube of 12 288 dofs (4.3 against 3.8 s, at half its peak).
const MESHFREE_3D: &str = "3D all-meshfree: two levels, P1 on the background cells by BoomerAMG around SOR, no factorisation (CG + AMG alone takes about twice as long where the supports are wide)";

/// Where `"aux"` is measured ([`MESHFREE_3D`]): a 3D lattice or jittered
/// cloud with its background cells one per spacing (the default), so that
/// the auxiliary grid's nodes are its particles. A graded cloud, a particle
/// file or other background cells keep CG + AMG, as before.
fn aux_measured(mf: &MeshfreeSpec) -> bool {
    use crate::particles::Placement;
    let per_spacing = mf.patches.iter().all(|p| p.cells == crate::particles::lattice_counts(mf.dim, p.min, p.max, p.spacing));
    mf.dim == 3 && matches!(mf.placement, Placement::Lattice | Placement::Jittered { .. }) && per_spacing
}

/// Two Young's moduli more than [`AUX_CONTRAST`] times apart (either way).
fn apart(e: f64, other: f64) -> bool {
    (e / other).max(other / e) > AUX_CONTRAST
}

/// Some two of the moduli {the material's E, each zone's E} more than
/// [`AUX_CONTRAST`] times apart (every pair: a zone of E/100 beside one of
/// 100 E is 10⁴ apart).
fn zones_apart(material: &Material, zones: &[crate::material::Zone]) -> bool {
    let moduli = || zones.iter().map(|z| z.material.young).chain([material.young]);
    let (soft, stiff) = (moduli().fold(f64::INFINITY, f64::min), moduli().fold(0.0, f64::max));
    apart(soft, stiff)
}

/// What femfree's choice of a coupled scene's route reads: the scene's
/// dimension, mesh, meshfree region, cracks, materials and the transfer it
/// names (None for none).
#[derive(Clone, Copy)]
struct Asked<'a> {
    v: &'a V<'a>,
    dim: Option<usize>,
    mesh: Option<&'a MeshSpec>,
    mf: Option<&'a MeshfreeSpec>,
    cracks: &'a [Crack],
    material: &'a Material,
    zones: &'a [crate::material::Zone],
    transfer: Option<Transfer>,
}

/// The preset of a coupled scene that names none, and why. In 2D the
/// elimination in the class below; outside it one MUMPS factorisation of the
/// whole saddle point up to [`DIRECT_2D_PARTICLES`] particles, and
/// `"schur_patch"` above on a lattice cloud ([`coupled_preset_2d`]; README
/// "Coupled solver, in 2D"). In 3D the
/// Schur fieldsplit with u by AMG where AMG is measured to work (a lattice
/// or jittered cloud whose supports span at most [`AMG_DILATATION`]
/// spacings, zones and a `meshfree.E` within [`AUX_CONTRAST`] of E, no
/// crack, particles no finer than [`PATCH_SPACING`] of the FE cells where
/// they lie, on a box or a Gmsh
/// mesh; below [`AUX_SPACING`] with the block smoother of
/// `"schur_patch"`, which also takes wider supports, its patches then in
/// the core too, and cracks: README "Large coupled runs, seventeenth
/// part"), else with MUMPS on the meshfree + Ξ block. Springs choose
/// nothing: the auxiliary space holds them (eighteenth part). Where
/// `"schur_aux"` would be chosen, the elimination (`"eliminate"`) is,
/// except for a scene that names the projection (`transfer`, the transfer
/// the scene names: None for none, which then takes the dual multipliers),
/// which keeps `"schur_aux"`; and where Ξ's nodes hold a Dirichlet
/// condition, `"schur_aux"` after all ([`held_overlap_route`]).
fn coupled_preset(asked: &Asked) -> Result<(Preset, &'static str), SceneError> {
    use crate::particles::Placement;
    let Asked { v, dim, mesh, mf, cracks, material, zones, transfer } = *asked;
    if dim == Some(2) {
        return coupled_preset_2d(asked);
    }
    let Some(mf) = mf else { return Ok((Preset::Schur, "no meshfree region")) };
    if !matches!(mf.placement, Placement::Lattice | Placement::Jittered { .. }) {
        // a graded cloud's supports span up to `grading` × the dilatation
        // along the fine direction: 342 CG + AMG iterations at grading 4
        return Ok((Preset::Schur, "the cloud is not a lattice, so its supports may be wide for AMG"));
    }
    if zones_apart(material, zones) {
        // γ and the Schur preconditioner follow E across Ξ (the zone's
        // material at each band node: system.rs); within 100 times E
        // crack_block_3d takes "schur_patch" 79–111 outer iterations
        // against 77 without a zone (README, twenty-first part)
        return Ok((
            Preset::Schur,
            "zones whose E are more than 100 times apart (from each other or from the material's E): materials too far apart for AMG",
        ));
    }
    if mf.far_from(material) {
        // γ and the Schur preconditioner are scaled by material.E
        return Ok((Preset::Schur, "a meshfree.E more than 100 times apart from the material's E: two materials too far apart for AMG"));
    }
    let fine = finest_spacing(v, mesh, mf)?;
    if fine < PATCH_SPACING {
        return Ok((
            Preset::Schur,
            "particles finer than 0.52 of an FE cell, where the factorisation-free routes are measured slower than MUMPS or not to converge",
        ));
    }
    // (springs are in the auxiliary space too: a block on soft springs
    // takes 90 outer iterations against "schur_amg"'s 860, a cracked one
    // 86 against "schur"'s 287, with "schur_patch"'s symmetric smoother;
    // README "Large coupled runs, eighteenth part")
    if mf.dilatation > AMG_DILATATION {
        return Ok((
            Preset::SchurPatch,
            "meshfree.dilatation > 1.8: the auxiliary space with a block smoother on the nodes of Ξ and of the core with their particles",
        ));
    }
    if !cracks.is_empty() {
        return Ok((Preset::SchurPatch, "a crack: the auxiliary space with a block smoother on Ξ's nodes and their particles"));
    }
    if fine < AUX_SPACING {
        return Ok((
            Preset::SchurPatch,
            "particles finer than 0.9 of an FE cell: the auxiliary space with a block smoother on Ξ's nodes and their particles",
        ));
    }
    // the elimination where M is diagonal: 0.51–0.68 of "schur_aux"'s solve
    // at K = 1 to 5, flat counts (27–37 CG iterations), the large benchmark
    // in 0.6 of the time (README "Large coupled runs, twenty-seventh part");
    // `transfer` None: the scene names none, and gets the dual multipliers
    if transfer == Some(Transfer::Projection) {
        return Ok((Preset::SchurAux, "a lattice cloud, meshfree.dilatation <= 1.8, no crack; coupling.transfer = \"projection\" (M not diagonal, so not the elimination)"));
    }
    Ok((Preset::Eliminate, "a lattice cloud, meshfree.dilatation <= 1.8, no crack: the constraint eliminated (M diagonal: the dual multipliers, unless the scene names the interpolation)"))
}

/// The most particles at which a 2D coupled scene that names no preset,
/// outside the elimination's class (`coupled_preset_2d`), gets one MUMPS
/// factorisation of the saddle point (`"direct"`); above it a lattice or
/// jittered cloud gets `"schur_patch"`. `coupled_mms_2d` on 2
/// ranks, 2 layers, δ = h/2 (README "Large coupled runs, nineteenth
/// part"): its outer count is flat (35, 38, 40, 42, 42, 41, 42, 42 at K =
/// 2, 4, 8, 16, 20, 24, 32, 48: 2.4 k to 1.05 M dofs at dilatation 2.5).
/// The two routes' runs take, at 186 k dofs (51 681 particles), 16.9
/// against 15.5 s at dilatation 2.5 and 6.8 against 6.2 s at 1.6; at 266 k
/// dofs (74 305 particles) 20.5 against 24.2 s and 9.4 against 9.8 s, at
/// 0.41 and 0.59 of the factorisation's peak. The factorisation's cost is
/// the meshfree block's fill: on an FE mesh of 205 k dofs around 4 480
/// particles (`crack_edge_tension_2d` on 160 × 640 cells) it takes 2.7 s
/// against `"schur_patch"`'s 5.9 s (its symmetric smoother).
pub const DIRECT_2D_PARTICLES: usize = 75_000;

/// The preset of a 2D coupled scene that names none, and why: the
/// elimination (`"eliminate"`, with the dual multipliers unless the scene
/// names a transfer) for a lattice or jittered cloud at most
/// [`AMG_DILATATION`] spacings wide, no finer than [`AUX_SPACING`] of the
/// FE cells, with no crack, no zones or `meshfree.E` far apart, and not the
/// projection named; else [`DIRECT_2D_PARTICLES`]. The particles are
/// counted on the lattice of each patch, before a placed region drops
/// those that no FE cell holds (on a Gmsh mesh a few more than the built
/// cloud). In 2D particles finer
/// than the FE cells do not defeat `"schur_patch"` (36 outer iterations at
/// δ = h/3, 203 k dofs, 1.07 times the factorisation's time at 0.6 of its
/// peak), but a graded cloud does (214 outer iterations, 2.6 times the
/// factorisation's time, grading 4 at 120 k dofs). Zones within
/// [`AUX_CONTRAST`] take the route of the scene without them (γ and the
/// Schur preconditioner follow E across Ξ): a plate on 448 × 224 cells
/// around 101 025 particles, a zone across Ξ, 2 ranks, takes 66, 69, 73 and
/// 138 outer iterations at a zone E of 1, 1/10, 1/100 and 100 times E, at
/// 0.53 of the factorisation's peak and 1.3–1.5 times its time (README
/// "Large coupled runs, twenty-second part"); a `meshfree.E` far apart is
/// not measured in 2D at that size, and keeps the factorisation. Cracks do
/// not choose: the 2D crack scenes of `configs/` converge by `"schur_patch"` (its symmetric smoother) in 22–47 outer
/// iterations to the same K, though at their sizes (at most 4 480
/// particles) the factorisation is the faster, and none above 75 000
/// particles was measured.
fn coupled_preset_2d(asked: &Asked) -> Result<(Preset, &'static str), SceneError> {
    use crate::particles::Placement;
    let Asked { v, mesh, mf, cracks, material, zones, transfer, .. } = *asked;
    let direct =
        Ok((Preset::Direct, "2D, at most 75 000 particles: one factorisation of the saddle point is faster than the Schur routes"));
    // (a coupled scene has a meshfree region)
    let Some(mf) = mf else { return direct };
    if !matches!(mf.placement, Placement::Lattice | Placement::Jittered { .. }) {
        return Ok((
            Preset::Direct,
            "2D, a cloud that is not a lattice: one factorisation of the saddle point (a graded cloud takes the factorisation-free route to 214 outer iterations)",
        ));
    }
    // the elimination where AMG sees the supports, as in 3D: 28–37 CG
    // iterations at k = 2 to 48 of coupled_mms_2d (δ = h, dilatation 1.6),
    // 0.55 of MUMPS's solve and 0.38 of its peak at 606 k dofs (README
    // "Large coupled runs, twenty-eighth part"); the particles' spacing
    // last, as it may read a Gmsh mesh
    if cracks.is_empty()
        && mf.dilatation <= AMG_DILATATION
        && transfer != Some(Transfer::Projection)
        && !zones_apart(material, zones)
        && !mf.far_from(material)
        && finest_spacing(v, mesh, mf)? >= AUX_SPACING
    {
        return Ok((Preset::Eliminate, ELIMINATE_2D));
    }
    if mf.lattice_particles() <= DIRECT_2D_PARTICLES {
        return direct;
    }
    if zones_apart(material, zones) {
        return Ok((Preset::Direct, "2D, zones whose E are more than 100 times apart (from each other or from the material's E): one factorisation of the saddle point"));
    }
    if mf.far_from(material) {
        return Ok((
            Preset::Direct,
            "2D, a meshfree.E more than 100 times apart from the material's E: one factorisation of the saddle point",
        ));
    }
    Ok((Preset::SchurPatch, PATCH_2D))
}

/// Why femfree chose the elimination in 2D.
const ELIMINATE_2D: &str = "2D, a lattice cloud no finer than 0.9 of an FE cell, meshfree.dilatation <= 1.8, no crack: the constraint eliminated (M diagonal: the dual multipliers, unless the scene names the interpolation)";

/// Why femfree chose `"schur_patch"` in 2D.
const PATCH_2D: &str = "2D, more than 75 000 particles on a lattice: the auxiliary space with a block smoother on the nodes of Ξ (and of the core, at dilatation > 1.8) with their particles, at about half the memory of one factorisation (and faster than it on coupled_mms_2d at that size)";

/// What femfree takes where it chose the elimination and Ξ's FE nodes hold
/// a Dirichlet condition, where the elimination cannot hold (u_I is given
/// there; [`crate::problem::settle_solver`]), with the dual multipliers the
/// scene took for it: in 3D `"schur_aux"`, in 2D the route of the scene
/// without the elimination (one factorisation up to
/// [`DIRECT_2D_PARTICLES`] particles, else `"schur_patch"`; the class of
/// the elimination has no zones apart and no `meshfree.E` far apart). The
/// joint partition the elimination took stays (the factorisation does not
/// need it, and solves the same problem on it), and `femfree run` checks
/// the memory again for the route taken.
pub fn held_overlap_route(dim: usize, mf: &MeshfreeSpec) -> (Preset, &'static str) {
    match dim {
        2 if mf.lattice_particles() <= DIRECT_2D_PARTICLES => (Preset::Direct, HELD_OVERLAP_2D),
        2 => (Preset::SchurPatch, HELD_OVERLAP_2D),
        _ => (Preset::SchurAux, HELD_OVERLAP),
    }
}

/// The finest particle spacing among the patches, in FE cells where each
/// lies: a box mesh's cell side, or a Gmsh mesh's cell size in the patch
/// ([`place::cell_size_in`]; the mesh is read here, for a coupled scene
/// that passes the chooser's every other test: its route picks the
/// transfer even where it names a preset). Infinite without a mesh or a
/// cell size.
fn finest_spacing(v: &V, mesh: Option<&MeshSpec>, mf: &MeshfreeSpec) -> Result<f64, SceneError> {
    let finest = |h: &dyn Fn(&crate::scene::Patch) -> Option<f64>| {
        mf.patches.iter().filter_map(|p| h(p).map(|h| p.spacing / h)).fold(f64::INFINITY, f64::min)
    };
    Ok(match mesh {
        Some(MeshSpec::Box { min, max, cells }) => finest_on_box(mf, *min, *max, cells),
        Some(MeshSpec::Gmsh { file }) => {
            let m = crate::mesh::read_gmsh(file).map_err(|e| v.err("mesh.file", file.display(), e.to_string()))?;
            finest(&|p| place::cell_size_in(&m, p.min, p.max))
        }
        None => f64::INFINITY,
    })
}

/// `finest_spacing` on a box mesh `min..max` of `cells` (no file read):
/// the finest patch's spacing over the cell side.
pub fn finest_on_box(mf: &MeshfreeSpec, min: [f64; 3], max: [f64; 3], cells: &[usize]) -> f64 {
    let h = place::cell_size(cells.len(), min, max, cells);
    mf.patches.iter().map(|p| p.spacing / h).fold(f64::INFINITY, f64::min)
}

/// Why femfree chose `"schur_aux"` where the elimination cannot hold
/// ([`held_overlap_route`]).
pub const HELD_OVERLAP: &str =
    "a lattice cloud, meshfree.dilatation <= 1.8, no crack; Dirichlet conditions on Ξ's FE nodes, where the elimination cannot hold (u_I is given there)";

/// Why femfree chose the 2D route without the elimination where it cannot
/// hold ([`held_overlap_route`]).
pub const HELD_OVERLAP_2D: &str = "2D, a lattice cloud no finer than 0.9 of an FE cell, meshfree.dilatation <= 1.8, no crack; Dirichlet conditions on Ξ's FE nodes, where the elimination cannot hold (u_I is given there): the route without it (one factorisation up to 75 000 particles, else \"schur_patch\")";

/// How femfree chooses the preset of a coupled scene, and why.
type Choose<'a> = dyn Fn() -> Result<(Preset, &'static str), SceneError> + 'a;

/// `[solver]`. `coupled`: how femfree chooses the preset of a coupled
/// scene, asked only when the scene names none; `alone`: the particles
/// of an all-meshfree scene (no mesh).
fn solver_spec(v: &V, r: &raw::RawScene, coupled: Option<&Choose>, alone: Option<&MeshfreeSpec>) -> Result<Solver, SceneError> {
    let Some(name) = r.solver.preset.as_deref() else {
        let (preset, chosen) = match (coupled, alone) {
            (Some(choose), _) => choose().map(|(p, why)| (p, Some(why)))?,
            (None, Some(mf)) if aux_measured(mf) => (Preset::Aux, Some(MESHFREE_3D)),
            (None, _) => (Preset::Amg, None),
        };
        return solver_options(v, r, preset, chosen);
    };
    let coupled = coupled.is_some();
    let preset = match name {
        "amg" => Preset::Amg,
        "gamg" => Preset::Gamg,
        "direct" => Preset::Direct,
        "schur" if coupled => Preset::Schur,
        "schur_amg" if coupled => Preset::SchurAmg,
        "schur_aux" if coupled => Preset::SchurAux,
        "schur_patch" if coupled => Preset::SchurPatch,
        "eliminate" if coupled => Preset::Eliminate,
        "aux" if alone.is_some() => Preset::Aux,
        "aux" => {
            return Err(v.err(
                "solver.preset",
                "\"aux\"",
                "\"aux\" solves all-meshfree scenes (its coarse space is P1 on the background cells); this scene has a [mesh]: with FE alone use \"amg\", \"gamg\" or \"direct\"; a coupled scene takes \"schur_aux\" (the same two levels, P1 on the full mesh), \"schur_patch\", \"schur\" or \"direct\", or name none and femfree chooses",
            ))
        }
        "eliminate" => {
            return Err(v.err(
                "solver.preset",
                "\"eliminate\"",
                "\"eliminate\" eliminates the coupling constraint of a coupled scene; this scene has no [coupling]: use \"amg\", \"gamg\" or \"direct\" (an all-meshfree scene also \"aux\")",
            ))
        }
        o @ ("schur" | "schur_amg" | "schur_aux" | "schur_patch") => {
            return Err(v.err(
                "solver.preset",
                format!("\"{o}\""),
                "the Schur fieldsplit solves coupled saddle points; this scene has no [coupling]: use \"amg\", \"gamg\" or \"direct\" (an all-meshfree scene also \"aux\")",
            ))
        }
        o => {
            return Err(v.err(
                "solver.preset",
                format!("\"{o}\""),
                "expected \"amg\" (CG + BoomerAMG), \"gamg\", \"direct\" (MUMPS), for all-meshfree scenes \"aux\", or, for coupled scenes, \"schur\", \"schur_aux\", \"schur_patch\", \"schur_amg\" or \"eliminate\"",
            ))
        }
    };
    solver_options(v, r, preset, None)
}

/// `[solver]`'s other keys, for `preset` (`chosen`: why femfree chose it).
fn solver_options(v: &V, r: &raw::RawScene, preset: Preset, chosen: Option<&'static str>) -> Result<Solver, SceneError> {
    // γ: 100 E/h² makes the Schur preconditioner nearly exact (4-5 outer
    // iterations with u exact) and leaves the stiff part to MUMPS; one AMG
    // cycle on all of u does best at 10 (README "Large coupled runs")
    let augment = r.solver.augment.unwrap_or(if preset.is_factorisation_free() { 10.0 } else { 100.0 });
    if !(augment.is_finite() && augment > 0.0) {
        return Err(v.err("solver.augment", augment, "γ of the augmented Lagrangian (in E/h²) must be positive"));
    }
    // nest by default: the fieldsplit then takes its blocks as they are,
    // where it copies the u block out of one AIJ matrix (K = 4 of
    // coupled_mms_3d: 0.61 against 0.69 GB per rank, README "Large coupled
    // runs")
    let nest = match r.solver.matrix.as_deref().unwrap_or("nest") {
        "aij" => false,
        "nest" => true,
        o => {
            return Err(v.err(
                "solver.matrix",
                format!("\"{o}\""),
                "expected \"nest\" (MatNest of the blocks, the default) or \"aij\" (one matrix)",
            ))
        }
    };
    let rtol = r.solver.rtol.unwrap_or(1e-10);
    if !(rtol > 0.0 && rtol < 1.0) {
        return Err(v.err("solver.rtol", rtol, "the relative tolerance must lie in (0, 1)"));
    }
    let max_it = r.solver.max_it.unwrap_or(1000);
    if max_it < 1 {
        return Err(v.err("solver.max_it", max_it, "must be at least 1"));
    }
    Ok(Solver { preset, rtol, max_it: max_it as usize, petsc: r.solver.petsc.clone().unwrap_or_default(), augment, nest, chosen })
}

/// For a Gmsh scene the dimension is known only once the mesh is read; vector
/// data then takes its length as given (checked against the mesh later).
fn ddim_or(dim: Option<usize>, v: &toml::Value) -> usize {
    dim.unwrap_or_else(|| v.as_array().map(|a| a.len()).filter(|&n| n == 2 || n == 3).unwrap_or(3))
}

/// `meshfree.particles` and its keys.
fn placement(
    v: &V,
    path: &Path,
    r: &raw::RawMeshfree,
    dim: usize,
    min: [f64; 3],
    max: [f64; 3],
) -> Result<crate::particles::Placement, SceneError> {
    use crate::particles::Placement;
    Ok(match r.particles.as_deref().unwrap_or("lattice") {
        "lattice" => Placement::Lattice,
        "jittered" => {
            let amount = r.jitter.unwrap_or(0.3);
            if !(0.0..1.0).contains(&amount) {
                return Err(v.err("meshfree.jitter", amount, "the jitter is a fraction of the spacing in [0, 1)"));
            }
            Placement::Jittered { amount, seed: r.seed.unwrap_or(1) }
        }
        "clustered" => {
            let grading = r.grading.unwrap_or(4.0);
            if !(1.0..=20.0).contains(&grading) {
                return Err(v.err(
                    "meshfree.grading",
                    grading,
                    "the ratio of the largest to the smallest particle spacing lies in [1, 20]",
                ));
            }
            let center = match &r.cluster {
                Some(c) => v.vec3("meshfree.cluster", c, dim)?,
                None => std::array::from_fn(|k| 0.5 * (min[k] + max[k])),
            };
            if (0..dim).any(|k| center[k] < min[k] || center[k] > max[k]) {
                return Err(v.err("meshfree.cluster", format!("{center:?}"), "the cluster point lies inside the meshfree region"));
            }
            Placement::Clustered { center, grading }
        }
        "file" => {
            let f = r.file.as_ref().ok_or_else(|| v.err("meshfree.file", "missing", "particles = \"file\" needs file = \"path\""))?;
            let p = PathBuf::from(f);
            Placement::File(if p.is_relative() { path.parent().unwrap_or(Path::new(".")).join(p) } else { p })
        }
        o => return Err(v.err("meshfree.particles", format!("\"{o}\""), "expected \"lattice\", \"jittered\", \"clustered\" or \"file\"")),
    })
}

/// The mesh a region is placed on: a box mesh's lines (the region snaps to
/// them), or a Gmsh mesh read for the placement (the region cuts its cells).
// One value per placement: the variants' sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Body<'a> {
    Lines(&'a [usize]),
    Cut { mesh: crate::mesh::Mesh, at: crate::coupling::Locator, node_cells: crate::mesh::Csr, file: &'a Path },
}

/// `[meshfree]` as the scene names it, or placed around the cracks
/// ([`place`]) when the scene has a mesh (a box or Gmsh) and cracks and
/// names no region.
fn meshfree_region(v: &V, path: &Path, r: &raw::RawScene, mesh: Option<&MeshSpec>) -> Result<Option<MeshfreeSpec>, SceneError> {
    let named = r.meshfree.as_ref().is_some_and(|m| m.min.is_some() || m.max.is_some());
    if named || r.crack.is_empty() {
        let Some(mf) = &r.meshfree else { return Ok(None) };
        let (Some(min), Some(max)) = (&mf.min, &mf.max) else {
            let key = if mf.min.is_none() { "meshfree.min" } else { "meshfree.max" };
            return Err(v.err(
                key,
                "missing",
                "give the region's min and max (femfree places the region itself only around a [[crack]] in a scene with a [mesh])",
            ));
        };
        if mf.patches.is_some() && named {
            return Err(v.err(
                "meshfree.patches",
                "given",
                "the patches split a region femfree places around the cracks; this one is named by meshfree.min and meshfree.max: drop one or the other",
            ));
        }
        if mf.margin.is_some() {
            return Err(v.err(
                "meshfree.margin",
                "given",
                "the margin sizes a region femfree places around the cracks; this one is named by meshfree.min and meshfree.max: drop one or the other",
            ));
        }
        let dim = min.len();
        if dim != 2 && dim != 3 {
            return Err(v.err("meshfree.min", format!("{min:?}"), "give 2 (2D) or 3 (3D) coordinates"));
        }
        let (lo, hi) = (v.vec3("meshfree.min", min, dim)?, v.vec3("meshfree.max", max, dim)?);
        if (0..dim).any(|k| hi[k] <= lo[k]) {
            return Err(v.err("meshfree.max", format!("{max:?}"), format!("must exceed meshfree.min = {min:?} in every coordinate")));
        }
        let spacing = mf.spacing.ok_or_else(|| v.err("meshfree.spacing", "missing", "give the particle spacing δ"))?;
        return Ok(Some(meshfree_spec(v, path, mf, dim, &[(lo, hi, spacing)], None)?));
    }
    // cracks, and no region named: place one
    let Some(mesh) = mesh else {
        return Err(v.err(
            "meshfree.min",
            "missing",
            "a scene without a [mesh] names its meshfree region: give meshfree.min and meshfree.max",
        ));
    };
    // a Gmsh mesh is read here: its bounds and its cell size at the cracks size the region
    let (dim, lo, hi, body) = match mesh {
        MeshSpec::Box { min, max, cells } => (cells.len(), *min, *max, Body::Lines(cells)),
        MeshSpec::Gmsh { file } => {
            let m = crate::mesh::read_gmsh(file).map_err(|e| v.err("mesh.file", file.display(), e.to_string()))?;
            let (lo, hi) = m.bounds();
            let at = crate::coupling::Locator::new(&m, (0..m.n_cells() as u32).collect());
            (m.dim, lo, hi, Body::Cut { node_cells: m.node_cells(), mesh: m, at, file })
        }
    };
    let (lo, hi) = (&lo, &hi);
    let default = raw::RawMeshfree::default();
    let mf = r.meshfree.as_ref().unwrap_or(&default);
    let tol = 1e-12 * (0..dim).map(|k| hi[k] - lo[k]).fold(0.0, f64::max);
    let outside = |x: &[f64; 3]| (0..dim).any(|k| x[k] < lo[k] - tol || x[k] > hi[k] + tol);
    let why = format!("lies outside the body {:?}..{:?}: move it inside or enlarge [mesh]", &lo[..dim], &hi[..dim]);
    // on a Gmsh mesh: every crack point in a cell, a point on the body's
    // boundary only on a face of its bounding box (where the box's face is)
    let in_body = |key: &str, x: &[f64; 3]| -> Result<(), SceneError> {
        let Body::Cut { mesh: m, at: all, node_cells, file } = &body else { return Ok(()) };
        let on_bbox = (0..dim).any(|k| (x[k] - lo[k]).abs() <= tol || (x[k] - hi[k]).abs() <= tol);
        match all.find(m, x) {
            None => Err(v.err(key, format!("{:?}", &x[..dim]), format!("lies outside the body: no cell of {} holds it; move it inside", file.display()))),
            Some((c, l)) if !on_bbox && place::on_boundary(m, node_cells, c, &l) => Err(v.err(
                key,
                format!("{:?}", &x[..dim]),
                format!(
                    "lies on the body's boundary away from the faces of its bounding box {:?}..{:?}: a region femfree places on a Gmsh mesh has its crack mouths on those faces; move the point inside or name the region (meshfree.min, meshfree.max, meshfree.spacing)",
                    &lo[..dim],
                    &hi[..dim]
                ),
            )),
            Some(_) => Ok(()),
        }
    };
    // each crack's points
    let mut crack_points: Vec<Vec<[f64; 3]>> = Vec::new();
    for (i, c) in r.crack.iter().enumerate() {
        let shape = CrackShape::read(v, i, c, dim)?;
        let mut points = Vec::new();
        if let CrackShape::Disc { center, .. } = shape {
            if outside(&center) {
                return Err(v.err(&format!("crack[{i}].center"), format!("{center:?}"), &why));
            }
            if matches!(body, Body::Cut { .. }) {
                // on a Gmsh mesh a disc lies wholly inside the body
                in_body(&format!("crack[{i}].center"), &center)?;
                for x in shape.points() {
                    in_body(&format!("crack[{i}].radius"), &x)?;
                    points.push(x);
                }
                crack_points.push(points);
                continue;
            }
            // a disc may leave the body (cut by planes of symmetry): the
            // region is placed round its part inside, its centre inside
            points.extend(shape.points().into_iter().map(|x| [0, 1, 2].map(|k| x[k].clamp(lo[k], hi[k]))));
            crack_points.push(points);
            continue;
        }
        let key = format!("crack[{i}].points");
        for x in shape.points() {
            if outside(&x) {
                return Err(v.err(&key, format!("{:?}", &x[..dim]), &why));
            }
            in_body(&key, &x)?;
            points.push(x);
        }
        crack_points.push(points);
    }
    let points: Vec<[f64; 3]> = crack_points.iter().flatten().copied().collect();
    // coupling.layers out of range is reported by coupling_spec; count 1 here then
    let layers = r.coupling.as_ref().and_then(|c| c.layers).filter(|l| (1..=64).contains(l)).unwrap_or(1) as f64;
    let margin = mf.margin.unwrap_or(layers + place::CORE_CELLS);
    if !(margin.is_finite() && margin >= layers + 2.0) {
        return Err(v.err(
            "meshfree.margin",
            margin,
            format!(
                "a crack tip needs at least 2 FE cells of meshfree core inside the {layers}-layer overlap: give at least {}",
                layers + 2.0
            ),
        ));
    }
    let h = match &body {
        Body::Lines(cells) => place::cell_size(dim, *lo, *hi, cells),
        Body::Cut { mesh: m, at, .. } => place::local_size(m, at, &points).expect("checked: every crack point lies in a cell"),
    };
    let target = mf.spacing.unwrap_or(h / place::CELLS_PER_SPACING);
    if !(target.is_finite() && target > 0.0) {
        return Err(v.err("meshfree.spacing", target, "the particle spacing must be positive"));
    }
    let particles = mf.particles.as_deref().unwrap_or("lattice");
    let lattice = particles == "lattice";
    // a lattice or a jittered one is built per patch; a graded cloud grades
    // toward one centre, and a file's particles are one cloud
    let apart = match mf.patches.as_deref().unwrap_or("per_crack") {
        "per_crack" => matches!(particles, "lattice" | "jittered"),
        "one" => false,
        o => {
            return Err(v.err(
                "meshfree.patches",
                format!("\"{o}\""),
                "expected \"per_crack\" (a box per group of cracks close together) or \"one\" (one box round all)",
            ))
        }
    };
    // the groups of cracks that share a box: every crack alone, then
    // merged while two boxes come closer than place::GAP_CELLS cells (the
    // boxes as placed, then as cleared: clearing may grow one)
    let mut groups: Vec<Vec<usize>> =
        if apart { (0..r.crack.len()).map(|i| vec![i]).collect() } else { vec![(0..r.crack.len()).collect()] };
    // a group's box and its cell size (on a Gmsh mesh its own; the
    // largest, h, is reported)
    let group_box = |g: &[usize]| {
        let pts: Vec<[f64; 3]> = g.iter().flat_map(|&i| crack_points[i].iter().copied()).collect();
        match &body {
            Body::Lines(cells) => (place::region_box(dim, *lo, *hi, cells, &pts, margin), h),
            Body::Cut { mesh: m, at, .. } => {
                let hg = place::local_size(m, at, &pts).unwrap_or(h);
                (place::region_box_unstructured(dim, *lo, *hi, &pts, margin, hg), hg)
            }
        }
    };
    let merge_close =
        |groups: &mut Vec<Vec<usize>>, boxes: &[([f64; 3], [f64; 3])]| match place::close_pair(dim, boxes, place::GAP_CELLS * h) {
            Some((a, b)) => {
                let merged = groups.remove(b);
                groups[a].extend(merged);
                true
            }
            None => false,
        };
    let boxes = loop {
        let placed = loop {
            let placed: Vec<_> = groups.iter().map(|g| group_box(g)).collect();
            if !merge_close(&mut groups, &placed.iter().map(|p| p.0).collect::<Vec<_>>()) {
                break placed;
            }
        };
        let mut boxes = Vec::new();
        for (g, &((min, max), hg)) in groups.iter().zip(&placed) {
            let target = mf.spacing.unwrap_or(hg / place::CELLS_PER_SPACING);
            boxes.push(if lattice {
                let mut cracks = Vec::new();
                for &i in g {
                    // a box mesh's body may cut a disc (as crack_specs builds it)
                    let cut_by = matches!(body, Body::Lines(_)).then_some((*lo, *hi));
                    let c = &r.crack[i];
                    cracks.push(CrackShape::read(v, i, c, dim)?.build(v, i, c, dim, Criterion::Visibility, (min, max), cut_by)?);
                }
                let cleared = match &body {
                    Body::Lines(cells) => place::clear_region(dim, (*lo, *hi, cells), (min, max), target, &cracks),
                    Body::Cut { .. } => place::clear_region_unstructured(dim, (*lo, *hi), (min, max), hg, target, &cracks),
                };
                cleared.ok_or_else(|| {
                    v.err(
                        "meshfree.spacing",
                        target,
                        "no lattice spacing up to 55 % below it keeps the particles off the cracks; give another",
                    )
                })?
            } else {
                (min, max, target)
            });
        }
        if !merge_close(&mut groups, &boxes.iter().map(|b| (b.0, b.1)).collect::<Vec<_>>()) {
            break boxes;
        }
    };
    if let [(min, max, _)] = boxes[..] {
        if (0..dim).all(|k| min[k] == lo[k] && max[k] == hi[k]) {
            return Err(v.err(
                "meshfree.margin",
                margin,
                format!(
                    "the region placed {margin} FE cells (h = {h}) around the cracks covers the whole body, leaving no FE part: lower the margin, refine [mesh], or drop [mesh] for an all-meshfree scene"
                ),
            ));
        }
    }
    Ok(Some(meshfree_spec(v, path, mf, dim, &boxes, Some(place::Placed { margin_cells: margin, cell_size: h }))?))
}

/// The keys of `[meshfree]` for the region made of the boxes `boxes`
/// (min, max, spacing δ): one, or one per patch of a placed region.
fn meshfree_spec(
    v: &V,
    path: &Path,
    r: &raw::RawMeshfree,
    dim: usize,
    boxes: &[([f64; 3], [f64; 3], f64)],
    placed: Option<place::Placed>,
) -> Result<MeshfreeSpec, SceneError> {
    use crate::mls::{Basis, Weight};
    for &(min, max, spacing) in boxes {
        let size = (0..dim).map(|k| max[k] - min[k]).fold(f64::INFINITY, f64::min);
        if !(spacing > 0.0 && spacing <= size) {
            return Err(v.err(
                "meshfree.spacing",
                spacing,
                format!("the particle spacing must lie in (0, {size}], the region's smallest side"),
            ));
        }
    }
    let (min, max) = crate::coupling::bounding(&boxes.iter().map(|b| (b.0, b.1)).collect::<Vec<_>>());
    let spacing = boxes.iter().map(|b| b.2).fold(0.0, f64::max);
    let placement = placement(v, path, r, dim, min, max)?;
    let dilatation = r.dilatation.unwrap_or(2.5);
    if !(dilatation > 0.0 && dilatation.is_finite()) {
        return Err(v.err("meshfree.dilatation", dilatation, "the support radius factor ρ/δ must be positive (about 2 to 4)"));
    }
    let weight = match r.weight.as_deref().unwrap_or("quartic") {
        "cubic" => Weight::Cubic,
        "quartic" => Weight::Quartic,
        "wendland" => Weight::Wendland,
        o => return Err(v.err("meshfree.weight", format!("\"{o}\""), "expected \"cubic\", \"quartic\" or \"wendland\"")),
    };
    let basis = match r.basis.as_deref().unwrap_or("linear") {
        "linear" => Basis::Linear,
        "quadratic" => Basis::Quadratic,
        o => return Err(v.err("meshfree.basis", format!("\"{o}\""), "expected \"linear\" or \"quadratic\"")),
    };
    let mut patches = Vec::new();
    for &(min, max, spacing) in boxes {
        let cells: Vec<usize> = match &r.cells {
            None => crate::particles::lattice_counts(dim, min, max, spacing),
            Some(c) if boxes.len() > 1 => {
                return Err(v.err(
                    "meshfree.cells",
                    format!("{c:?}"),
                    format!(
                        "the region placed around the cracks is {} boxes, and the cell counts size one: drop meshfree.cells (each box then has a cell per particle spacing), or set meshfree.patches = \"one\"",
                        boxes.len()
                    ),
                ))
            }
            Some(c) if c.len() == dim && c.iter().all(|&x| x >= 1) => c.iter().map(|&x| x as usize).collect(),
            Some(c) => {
                return Err(v.err("meshfree.cells", format!("{c:?}"), format!("give {dim} background cell counts, each at least 1")))
            }
        };
        patches.push(Patch { min, max, spacing, cells });
    }
    let gauss = r.gauss.unwrap_or(4);
    if !(1..=12).contains(&gauss) {
        return Err(v.err("meshfree.gauss", gauss, "Gauss points per direction must lie in 1..=12"));
    }
    let nitsche = r.nitsche.unwrap_or(100.0);
    if !(nitsche.is_finite() && nitsche > 0.0) {
        return Err(v.err("meshfree.nitsche", nitsche, "Nitsche's factor α must be positive (β = α(λ+2μ)/h)"));
    }
    let min_rcond = r.min_rcond.unwrap_or(1e-12);
    if !(min_rcond > 0.0 && min_rcond < 1.0) {
        return Err(v.err("meshfree.min_rcond", min_rcond, "must lie in (0, 1)"));
    }
    if let Some(e) = r.young {
        if !(e.is_finite() && e > 0.0) {
            return Err(v.err("meshfree.E", e, "Young's modulus of the meshfree region must be positive"));
        }
    }
    Ok(MeshfreeSpec {
        young: r.young,
        dim,
        min,
        max,
        spacing,
        placement,
        dilatation,
        weight,
        basis,
        patches,
        gauss: gauss as usize,
        nitsche,
        min_rcond,
        placed,
    })
}
