//! FE performance figures for a chosen size:
//!
//!     cargo bench --bench fe -- --cells 48
//!
//! In this process (one rank): the P1 tet kernel alone, and the whole
//! assembly (pattern, preallocation, MatSetValuesBlocked, MatAssembly) in
//! tets/s. Then `femfree run configs/bench_cube.toml` under `mpirun -n 1` and
//! `-n 2`: setup + solve throughput (DOF/s), iterations, memory per DOF and
//! the 2-rank speed-up. `--sizes 16,32,48` adds the iteration counts over
//! refinement. Prints a Markdown table (the README's).
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use femfree::assembly;
use femfree::fe::{self, Material};
use femfree::layout::Layout;
use femfree::mesh::box_mesh;
use femfree::parallel::Ctx;
use femfree::partition;
use femfree::petsc::{Matrix, Petsc};

fn arg(name: &str) -> Option<String> {
    let a: Vec<String> = std::env::args().collect();
    a.iter().position(|x| x == name).and_then(|i| a.get(i + 1).cloned())
}

fn run_scene(ranks: usize, n: usize) -> serde_json::Value {
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("target/bench/cube-{n}-{ranks}"));
    let st = Command::new("mpirun")
        .args(["-n", &ranks.to_string(), "--oversubscribe", env!("CARGO_BIN_EXE_femfree"), "run"])
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/bench_cube.toml"))
        .args(["--quiet", "--set", &format!("mesh.cells=[{n},{n},{n}]"), "--out"])
        .arg(&out)
        // This process is an MPI singleton: its Open MPI/PMIx variables would
        // confuse the child mpirun.
        .env_clear()
        .envs(std::env::vars().filter(|(k, _)| !(k.starts_with("OMPI_") || k.starts_with("PMIX_") || k.starts_with("OPAL_"))))
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .status()
        .expect("mpirun");
    assert!(st.success(), "bench_cube {n}³ on {ranks} ranks failed");
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

fn main() {
    let n: usize = arg("--cells").and_then(|s| s.parse().ok()).unwrap_or(48);
    let sizes: Vec<usize> = arg("--sizes").map(|s| s.split(',').filter_map(|t| t.parse().ok()).collect()).unwrap_or_default();
    let reps: usize = arg("--reps").and_then(|s| s.parse().ok()).unwrap_or(3);
    let universe = mpi::initialize().expect("MPI");
    let ctx = Ctx::new(universe.world());
    let guard = Petsc::initialize(&["bench".to_string()]).expect("PETSc");

    let mesh = box_mesh([0.0; 3], [1.0; 3], &[n, n, n]);
    let m = Material::new(1.0, 0.3, false);
    let mats = femfree::material::PerCell::uniform(m);
    let nt = mesh.n_cells();
    // kernel alone
    let mut ke = vec![0.0; 144];
    let mut x = [[0.0; 3]; 4];
    let mut best_kernel = f64::INFINITY;
    let mut sink = 0.0;
    for _ in 0..reps {
        let t = Instant::now();
        for c in 0..nt {
            mesh.cell_coords(c, &mut x);
            fe::p1_stiffness(3, &m, &x, &mut ke);
            sink += ke[0];
        }
        best_kernel = best_kernel.min(t.elapsed().as_secs_f64());
    }
    // whole assembly
    let nc = mesh.node_cells();
    let graph = mesh.node_graph(&nc);
    let part = partition::partition(&mesh, &graph, &ctx.world).unwrap();
    let layout = Layout::of(3, &part, 0);
    let mut best_pattern = f64::INFINITY;
    let mut best_insert = f64::INFINITY;
    let mut best_sum = f64::INFINITY;
    let mut nnz = 0.0;
    let mut mallocs = 0.0;
    for _ in 0..reps {
        let t = Instant::now();
        let pattern = assembly::fe_pattern(&graph, &part, &layout);
        best_pattern = best_pattern.min(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let csr = assembly::stiffness_csr(&mesh, &part, &layout, &pattern, &nc, &mats, |_| 1.0).unwrap();
        best_sum = best_sum.min(t.elapsed().as_secs_f64());
        let mut a = Matrix::aij_in_place(0, 3, csr.rowptr, csr.cols, csr.vals).unwrap();
        a.assemble().unwrap();
        best_insert = best_insert.min(t.elapsed().as_secs_f64());
        let s = a.stats().unwrap();
        nnz = s.nnz;
        mallocs = s.mallocs;
    }
    drop(guard);
    let dofs = mesh.n_nodes() * 3;
    println!("\n## FE benchmark: unit cube, {n}³ hexahedra × 6 = {nt} tets, {dofs} DOF (checksum {sink:.3e})\n");
    println!("| figure | value |\n|---|---|");
    println!("| P1 kernel alone | {:.2} M tets/s |", nt as f64 / best_kernel / 1e6);
    println!("| kernel + summation into CSR rows | {:.2} M tets/s |", nt as f64 / best_sum / 1e6);
    println!("| whole assembly (+ MatCreateSeqAIJWithArrays, in place) | {:.2} M tets/s |", nt as f64 / best_insert / 1e6);
    println!("| block pattern | {:.3} s ({:.0} nonzeros, {} mallocs) |", best_pattern, nnz, mallocs);
    let r1 = run_scene(1, n);
    let r2 = run_scene(2, n);
    let t = |r: &serde_json::Value| r["time_s"]["solve_setup"].as_f64().unwrap() + r["time_s"]["solve"].as_f64().unwrap();
    for (k, r) in [(1, &r1), (2, &r2)] {
        println!("| {k} rank(s): setup + solve | {:.3} s, {} iterations, {:.0} k DOF/s |", t(r), r["iterations"], dofs as f64 / t(r) / 1e3);
        println!(
            "| {k} rank(s): whole run | {:.3} s (assemble {:.3} s) |",
            r["time_s"]["total"].as_f64().unwrap(),
            r["time_s"]["assemble"].as_f64().unwrap()
        );
        println!("| {k} rank(s): peak memory | {:.0} B/DOF (all ranks) |", r["memory"]["bytes_per_dof"].as_f64().unwrap());
    }
    println!("| speed-up 2 vs 1 rank (setup + solve) | {:.2}× |", t(&r1) / t(&r2));
    println!(
        "| speed-up 2 vs 1 rank (whole run) | {:.2}× |",
        r1["time_s"]["total"].as_f64().unwrap() / r2["time_s"]["total"].as_f64().unwrap()
    );
    if !sizes.is_empty() {
        println!("\n| cells | DOF | iterations (1 rank) | setup + solve (s) |\n|---|---|---|---|");
        for s in sizes {
            let r = run_scene(1, s);
            println!("| {s}³ | {} | {} | {:.3} |", r["dofs"]["total"], r["iterations"], t(&r));
        }
    }
}
