//! Serde structs that mirror the scene file; every key is documented in
//! `configs/README.md`. Physical checks happen in `super::validate`.
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawScene {
    pub name: Option<String>,
    pub description: Option<String>,
    pub mesh: Option<RawMesh>,
    pub meshfree: Option<RawMeshfree>,
    pub coupling: Option<RawCoupling>,
    #[serde(default)]
    pub crack: Vec<RawCrack>,
    pub probes: Option<Vec<Vec<f64>>>,
    pub material: RawMaterial,
    pub exact: Option<RawExact>,
    #[serde(default)]
    pub dirichlet: Vec<RawDirichlet>,
    #[serde(default)]
    pub neumann: Vec<RawNeumann>,
    pub body_force: Option<toml::Value>,
    pub thermal: Option<RawThermal>,
    #[serde(default)]
    pub spring: Vec<RawSpring>,
    pub growth: Option<RawGrowth>,
    #[serde(default)]
    pub solver: RawSolver,
    #[serde(default)]
    pub output: RawOutput,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMesh {
    pub kind: String,
    pub min: Option<Vec<f64>>,
    pub max: Option<Vec<f64>>,
    pub cells: Option<Vec<i64>>,
    pub file: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMaterial {
    #[serde(rename = "E")]
    pub e: f64,
    pub nu: f64,
    pub plane: Option<String>,
    /// The thermal expansion coefficient α (default 0).
    pub expansion: Option<f64>,
    /// Zones of other materials (`[[material.zone]]`).
    #[serde(default)]
    pub zone: Vec<RawZone>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawZone {
    /// A box, or a Gmsh physical group of cells.
    pub min: Option<Vec<f64>>,
    pub max: Option<Vec<f64>>,
    pub group: Option<String>,
    /// Each absent: the `[material]` value.
    #[serde(rename = "E")]
    pub e: Option<f64>,
    pub nu: Option<f64>,
    pub expansion: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawThermal {
    /// A number or an expression of x, y, z.
    pub temperature: toml::Value,
    pub reference: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpring {
    pub boundary: String,
    /// Per unit area: one number for every component, or one per component.
    pub stiffness: Option<toml::Value>,
    /// Per unit area, along the outward normal (instead of `stiffness`).
    pub normal: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawExact {
    pub kind: String,
    pub amplitude: Option<Vec<f64>>,
    pub wavenumber: Option<Vec<f64>>,
    pub phase: Option<Vec<f64>>,
    pub offset: Option<Vec<f64>>,
    pub gradient: Option<Vec<Vec<f64>>>,
    pub tip: Option<Vec<f64>>,
    pub k1: Option<f64>,
    pub k2: Option<f64>,
    /// kind = "williams" in 3D: K_III (antiplane, the front along z).
    pub k3: Option<f64>,
    /// kind = "griffith": the crack's centre, half-length, angle (degrees
    /// from x) and the remote stress [σ_xx, σ_yy, τ_xy].
    pub center: Option<Vec<f64>>,
    pub half_length: Option<f64>,
    pub angle: Option<f64>,
    pub remote: Option<Vec<f64>>,
    /// Add the free expansion of the scene's temperature (linear in x).
    pub free_expansion: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawDirichlet {
    pub boundary: String,
    pub value: toml::Value,
    pub components: Option<Vec<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawNeumann {
    pub boundary: String,
    pub traction: toml::Value,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawSolver {
    pub preset: Option<String>,
    pub rtol: Option<f64>,
    pub max_it: Option<i64>,
    pub petsc: Option<String>,
    pub augment: Option<f64>,
    pub matrix: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawOutput {
    pub dir: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawMeshfree {
    /// The box Ω_II; both absent: femfree places it around the cracks.
    pub min: Option<Vec<f64>>,
    pub max: Option<Vec<f64>>,
    /// Absent: the placed region's default (the FE cell size / 2.5).
    pub spacing: Option<f64>,
    /// A placed region: the distance from the cracks to its edge, in FE cells.
    pub margin: Option<f64>,
    /// A placed region: "per_crack" (a box per group of cracks close
    /// together, the default) or "one" (one box round all).
    pub patches: Option<String>,
    pub particles: Option<String>,
    pub jitter: Option<f64>,
    pub seed: Option<u64>,
    /// particles = "clustered": the point they cluster toward and the ratio
    /// of the largest to the smallest spacing.
    pub cluster: Option<Vec<f64>>,
    pub grading: Option<f64>,
    pub file: Option<String>,
    pub dilatation: Option<f64>,
    pub weight: Option<String>,
    pub basis: Option<String>,
    pub cells: Option<Vec<i64>>,
    pub gauss: Option<i64>,
    pub nitsche: Option<f64>,
    pub min_rcond: Option<f64>,
    #[serde(rename = "E")]
    pub young: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCrack {
    pub points: Option<Vec<Vec<f64>>>,
    /// 3D: a disc (penny crack) instead of points.
    pub center: Option<Vec<f64>>,
    pub normal: Option<Vec<f64>>,
    pub radius: Option<f64>,
    pub criterion: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawCoupling {
    pub layers: Option<i64>,
    pub weights: Option<String>,
    pub partition: Option<String>,
    /// "projection" (the paper's L² projection, the default),
    /// "interpolation" (M and R by nodal quadrature) or "dual" (biorthogonal
    /// multipliers: M diagonal).
    pub transfer: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RawGrowth {
    pub steps: i64,
    pub increment: f64,
}
