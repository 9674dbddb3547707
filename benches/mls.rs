//! Meshfree performance figures:
//!
//!     cargo bench --bench mls
//!
//! 1. MLS shape functions + gradients per point, 3D linear basis, about 33
//!    neighbours (k-d tree query timed apart).
//! 2. EFG assembly of `configs/mf_cube_3d.toml` on one rank: time per
//!    quadrature point split into neighbour search, shape functions and the
//!    kernel + summation into the rows; nonzeros per row and memory.
//! 3. Meshfree against FE at equal DOF: `mf_cube_3d` against `fe_cube` and
//!    `mf_plate_2d` against `fe_plate_2d` (same manufactured solutions),
//!    time and L² error of each, through `femfree run`.
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use femfree::crack::Cracks;
use femfree::efg::{self, Background, Bc, Efg};
use femfree::layout::Layout;
use femfree::mls::{euclidean, Basis, Mls, Neighbour, Shape, Weight};
use femfree::parallel::Ctx;
use femfree::particles::{Cloud, Placement};
use femfree::partition;

fn femfree_run(scene: &str, sets: &[String], tag: &str) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = root.join(format!("target/bench/{tag}"));
    let mut cmd = Command::new("mpirun");
    cmd.args(["-n", "1", env!("CARGO_BIN_EXE_femfree"), "run"])
        .arg(root.join(format!("configs/{scene}.toml")))
        .args(["--quiet", "--out"])
        .arg(&out);
    for s in sets {
        cmd.args(["--set", s]);
    }
    // this process is an MPI singleton: its variables would confuse mpirun
    cmd.env_clear()
        .envs(std::env::vars().filter(|(k, _)| !(k.starts_with("OMPI_") || k.starts_with("PMIX_") || k.starts_with("OPAL_"))))
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1");
    assert!(cmd.status().expect("mpirun").success(), "{scene} failed");
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn main() {
    let universe = mpi::initialize().expect("MPI");
    let ctx = Ctx::new(universe.world());

    // 1. shape functions per point
    let cloud = Cloud::build(3, [0.0; 3], [1.0; 3], 0.05, 2.0, &Placement::Lattice).unwrap();
    let mls = Mls { dim: 3, weight: Weight::Quartic, basis: Basis::Linear, min_rcond: 1e-12 };
    let pts: Vec<[f64; 3]> = (0..20000)
        .map(|k| {
            let t = k as f64 * 0.618_033_988_749_895;
            [0.2 + 0.6 * t.fract(), 0.2 + 0.6 * (t * 1.3).fract(), 0.2 + 0.6 * (t * 1.7).fract()]
        })
        .collect();
    let mut ids = Vec::new();
    let t = Instant::now();
    let mut total_nb = 0usize;
    for p in &pts {
        cloud.near(p, &mut ids);
        total_nb += ids.len();
    }
    let t_query = t.elapsed().as_secs_f64() / pts.len() as f64;
    let lists: Vec<Vec<Neighbour>> = pts
        .iter()
        .map(|p| {
            cloud.near(p, &mut ids);
            ids.iter()
                .map(|&i| {
                    let (dist, grad_dist) = euclidean(p, cloud.x(i));
                    Neighbour { index: i, pos: *cloud.x(i), rho: cloud.rho(i), dist, grad_dist }
                })
                .collect()
        })
        .collect();
    let mut sh = Shape::default();
    let mut best = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        for (p, nb) in pts.iter().zip(&lists) {
            mls.shape(p, nb, &mut sh).unwrap();
        }
        best = best.min(t.elapsed().as_secs_f64() / pts.len() as f64);
    }
    println!("\n## Meshfree benchmark\n\n| figure | value |\n|---|---|");
    println!(
        "| MLS shape functions + gradients, 3D linear, {:.1} neighbours | {:.2} µs per point |",
        total_nb as f64 / pts.len() as f64,
        best * 1e6
    );
    let mut best_values = f64::INFINITY;
    for _ in 0..3 {
        let t = Instant::now();
        for (p, nb) in pts.iter().zip(&lists) {
            mls.values(p, nb, &mut sh).unwrap();
        }
        best_values = best_values.min(t.elapsed().as_secs_f64() / pts.len() as f64);
    }
    println!("| MLS shape functions alone (`Mls::values`, for R) | {:.2} µs per point |", best_values * 1e6);
    println!("| k-d tree query (kiddo) | {:.2} µs per point |", t_query * 1e6);

    // 2. EFG assembly per quadrature point (one rank)
    let spacing = 1.0 / 14.0;
    let cloud = Cloud::build(3, [0.0; 3], [1.0; 3], spacing, 2.2, &Placement::Lattice).unwrap();
    let bg = Background::new(3, [0.0; 3], [1.0; 3], &[14, 14, 14], 3);
    let cracks = Cracks::new(Vec::new());
    let efg = Efg { mls: Mls { dim: 3, ..mls }, cloud: &cloud, cracks: &cracks, bg: &bg };
    let m = femfree::fe::Material::new(1000.0, 0.3, false);
    let materials = femfree::material::Materials::uniform(m);
    let bc = Bc::unloaded(&m, &materials, 100.0);
    let part = partition::partition_graph(cloud.len(), || efg::particle_graph(&cloud), &ctx.world).unwrap();
    let layout = Layout::of(3, &part, 0);
    let t = Instant::now();
    let local = efg::assemble(&efg, &bc, &part, &layout).unwrap();
    let total = t.elapsed().as_secs_f64();
    let nq = local.quadrature_points as f64;
    let [s1, s2, s3] = local.seconds;
    let dofs = cloud.len() * 3;
    println!(
        "| EFG assembly, {} particles, {} points (3 × 3 × 3 per cell) | {:.2} s, {:.1} µs per point |",
        cloud.len(),
        local.quadrature_points,
        total,
        total / nq * 1e6
    );
    println!("| … neighbour search + pattern (pass 1) | {:.1} µs per point |", s1 / nq * 1e6);
    println!("| … shape functions | {:.1} µs per point |", s2 / nq * 1e6);
    println!(
        "| … kernel + summation of {:.0} values per point | {:.1} µs per point ({:.2} ns per value) |",
        local.values_added as f64 / nq,
        s3 / nq * 1e6,
        s3 / local.values_added as f64 * 1e9
    );
    println!("| … whole point / its kernel + summation | {:.2}× |", total / s3);
    println!(
        "| nonzeros per row | {:.0} ({} DOF, {:.1} MiB of matrix) |",
        local.pattern_nnz as f64 / dofs as f64,
        dofs,
        local.pattern_nnz as f64 * 12.0 / 1048576.0
    );

    // 2b. R per band point: `coupled_mms_3d` at K = 4 (32³ cells, 4 layers,
    // particles at 1/32, dilatation 1.6), its whole band on one rank
    let m3 = femfree::mesh::box_mesh([0.0; 3], [1.0; 3], &[32, 32, 32]);
    let (lo, hi) = ([0.25; 3], [0.75; 3]);
    let ov = femfree::coupling::overlap(&m3, &m3.node_cells(), lo, hi, 4).unwrap();
    let cloud = Cloud::build(3, lo, hi, 1.0 / 32.0, 1.6, &Placement::Lattice).unwrap();
    let bg = Background::new(3, lo, hi, &[16, 16, 16], 3);
    let efg = Efg { mls, cloud: &cloud, cracks: &cracks, bg: &bg };
    let n_points = ov.cells.len() * 27;
    let t = Instant::now();
    let r =
        femfree::coupling::coupling(&m3, &ov, &efg, &femfree::coupling::r_rule(3, 3), femfree::coupling::Multipliers::Standard).unwrap();
    let t_r = t.elapsed().as_secs_f64();
    let entries: usize = r.rows.iter().map(|row| row.len()).sum();
    // the same points searched one by one, with the full shape functions
    let (mut ws, mut phi, mut nbs) = (efg::Workspace::default(), Vec::new(), Vec::new());
    let t = Instant::now();
    femfree::coupling::for_each_band_point(&m3, &ov.cells, &femfree::coupling::r_rule(3, 3), |_, _, x, _| {
        efg.shape_values(x, &mut ws, &mut phi)?;
        nbs.push(phi.len());
        Ok::<(), femfree::mls::MlsError>(())
    })
    .unwrap();
    let t_point_by_point = t.elapsed().as_secs_f64();
    let mean_nb = nbs.iter().sum::<usize>() as f64 / nbs.len() as f64;
    println!(
        "| R of `coupled_mms_3d` at K = 4 on one rank: {} band cells, {} points, {:.1} particles per point, {} entries | {:.2} s, {:.2} µs per point |",
        ov.cells.len(),
        n_points,
        mean_nb,
        entries,
        t_r,
        t_r / n_points as f64 * 1e6
    );
    println!(
        "| … its kernel (`Mls::values`, above) | {:.2} µs per point: whole point / kernel {:.2}× |",
        best_values * 1e6,
        t_r / n_points as f64 / best_values
    );
    println!(
        "| … searched point by point with gradients (before) | {:.2} µs per point, without the summation |",
        t_point_by_point / n_points as f64 * 1e6
    );

    // 3. meshfree against FE at equal DOF
    println!("\n| scene | DOF | L² error (relative) | total time | assemble | solve |\n|---|---|---|---|---|---|");
    for (fe, fe_set, mf, mf_set) in [
        ("fe_plate_2d", "mesh.cells=[40,20]", "mf_plate_2d", "meshfree.spacing=0.05"),
        ("fe_cube", "mesh.cells=[12,12,12]", "mf_cube_3d", "meshfree.spacing=0.08333333333333333"),
    ] {
        for (scene, set) in [(fe, fe_set), (mf, mf_set)] {
            let s = femfree_run(scene, &[set.to_string(), "solver.rtol=1e-10".to_string()], scene);
            let t = &s["time_s"];
            println!(
                "| {scene} ({set}) | {} | {:.3e} | {:.3} s | {:.3} s | {:.3} s |",
                s["dofs"]["total"],
                s["error"]["l2_relative"].as_f64().unwrap(),
                t["total"].as_f64().unwrap(),
                t["assemble"].as_f64().unwrap(),
                t["solve_setup"].as_f64().unwrap() + t["solve"].as_f64().unwrap()
            );
        }
    }
}
