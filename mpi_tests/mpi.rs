//! MPI tests: the real `femfree` binary under `mpirun -n 1` and `-n 2`, on the
//! shipped scenes, compared with tolerances (each run is its own process, as
//! PETSc may be initialised once per process).
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

const FEMFREE: &str = env!("CARGO_BIN_EXE_femfree");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const HANG: Duration = Duration::from_secs(180);

fn scene(name: &str) -> String {
    format!("{ROOT}/configs/{name}.toml")
}

fn out_dir(test: &str) -> PathBuf {
    let d = Path::new(ROOT).join("target/mpi-tests").join(test);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(d.parent().unwrap()).unwrap();
    d
}

/// Runs `mpirun -n ranks femfree args…`, failing the test on a hang.
fn mpirun(ranks: usize, args: &[&str]) -> Output {
    mpirun_env(ranks, args, &[])
}

fn mpirun_env(ranks: usize, args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new("mpirun");
    cmd.args(["-n", &ranks.to_string(), "--oversubscribe", "--quiet"]);
    for (k, _) in env {
        cmd.args(["-x", k]);
    }
    cmd.envs(env.iter().copied());
    cmd.arg(FEMFREE).args(args);
    finish(cmd, &format!("femfree {args:?} on {ranks} ranks"))
}

/// Runs `mpirun -n 1 femfree apps[0] : -n 1 femfree apps[1] : …` (MPMD: each
/// rank its own arguments), failing the test on a hang.
fn mpirun_each(apps: &[Vec<&str>]) -> Output {
    let mut cmd = Command::new("mpirun");
    cmd.args(["--oversubscribe", "--quiet"]);
    for (r, args) in apps.iter().enumerate() {
        if r > 0 {
            cmd.arg(":");
        }
        cmd.args(["-n", "1", FEMFREE]).args(args);
    }
    finish(cmd, &format!("femfree {apps:?}, one rank each"))
}

/// Waits for an mpirun command, its output piped; panics on a hang.
fn finish(mut cmd: Command, what: &str) -> Output {
    cmd.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("mpirun must be installed (apt-get install openmpi-bin)");
    let t = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t.elapsed() > HANG {
            let _ = child.kill();
            panic!("{what} hung for {HANG:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn ok_run(ranks: usize, args: &[&str]) -> String {
    let o = mpirun(ranks, args);
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "femfree {args:?} on {ranks} ranks failed:\n{text}");
    text
}

/// Solves a scene; returns its summary.json.
fn solve(ranks: usize, name: &str, out: &Path, sets: &[&str], extra: &[&str]) -> Value {
    let sc = scene(name);
    let mut args = vec!["run", sc.as_str(), "--quiet", "--out", out.to_str().unwrap()];
    for s in sets {
        args.push("--set");
        args.push(s);
    }
    args.extend_from_slice(extra);
    ok_run(ranks, &args);
    summary(out)
}

fn summary(out: &Path) -> Value {
    let t = std::fs::read_to_string(out.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&t).unwrap()
}

fn f(v: &Value, path: &str) -> f64 {
    path.split('.').fold(v, |v, k| &v[k]).as_f64().unwrap_or_else(|| panic!("{path} missing in {v}"))
}

#[test]
fn patch_tests_reproduce_affine_fields_to_round_off() {
    for name in ["fe_patch_2d", "fe_patch_3d"] {
        for preset in ["amg", "gamg", "direct"] {
            for ranks in [1, 2] {
                let out = out_dir(&format!("patch-{name}-{preset}-{ranks}"));
                let s = solve(ranks, name, &out, &[&format!("solver.preset=\"{preset}\"")], &[]);
                let (l2, h1) = (f(&s, "error.l2_relative"), f(&s, "error.h1_relative"));
                assert!(l2 < 1e-12 && h1 < 1e-10, "{name} {preset} on {ranks}: L2 {l2:e}, H1 {h1:e}");
                assert_eq!(f(&s, "mallocs"), 0.0, "exact preallocation");
                // the nodes on xmin and ymin (and zmin), held in every
                // component, leave the system: 9·6 − 8·5 and 7·4·5 − 6·3·4 nodes
                let held = if name == "fe_patch_2d" { 14.0 * 2.0 } else { 68.0 * 3.0 };
                assert_eq!(f(&s, "dofs.held"), held, "{name}: dofs left out of the system");
            }
        }
    }
}

/// The summary's probes: the first ones within `tol` of `want` in each
/// component, the last one (outside the mesh) null.
fn probes_meet(s: &Value, want: &[Vec<f64>], tol: f64, ranks: usize) -> Vec<Value> {
    let p = s["probes"].as_array().unwrap().clone();
    assert_eq!(p.len(), want.len() + 1);
    for (k, w) in want.iter().enumerate() {
        for (i, w) in w.iter().enumerate() {
            let got = p[k]["displacement"][i].as_f64().unwrap();
            assert!((got - w).abs() < tol, "{ranks} ranks, probe {}: {got} against {w}", p[k]["point"]);
        }
    }
    let outside = &p[want.len()];
    assert!(outside["displacement"].as_array().unwrap().iter().all(|v| v.is_null()), "outside the mesh: {outside}");
    p
}

/// Probes are evaluated by the rank that owns the cell (or the particle)
/// where they lie, each by one rank: on a node and on a face where cells
/// of both ranks meet (found from a first 2-rank run's partition), inside
/// a cell and outside the mesh (null), on 1, 2 and 3 ranks. The affine
/// field of the patch tests is met to round-off in FE, and to the
/// quadrature error of K_II and R by MLS in the coupled patch. The
/// geometry and the topology, which each rank now writes from its own
/// nodes, cells and particles, are the same on every rank count, bit for
/// bit.
#[test]
fn probes_are_evaluated_by_their_owners_alike_on_any_rank_count() {
    let read = |out: &Path, name: &str| femfree::output::read_f64(&out.join("fields.h5"), name).unwrap();
    // a node and a face where cells of both ranks meet, on 2 ranks
    let first = out_dir("probes-fe-partition");
    solve(2, "fe_patch_3d", &first, &[], &[]);
    let (xyz, cells, cell_rank) = (read(&first, "geometry/coordinates"), read(&first, "topology/cells"), read(&first, "cell/rank"));
    let mut ranks_at = vec![[false; 2]; xyz.len() / 3];
    let mut faces = std::collections::HashMap::new();
    for (c, nodes) in cells.chunks(4).enumerate() {
        let r = cell_rank[c] as usize;
        nodes.iter().for_each(|&v| ranks_at[v as usize][r] = true);
        for skip in 0..4 {
            let mut f: Vec<u64> = (0..4).filter(|&k| k != skip).map(|k| nodes[k] as u64).collect();
            f.sort_unstable();
            faces.entry(f).or_insert_with(Vec::new).push(r);
        }
    }
    let at = |v: u64| [xyz[3 * v as usize], xyz[3 * v as usize + 1], xyz[3 * v as usize + 2]];
    let node = ranks_at.iter().position(|r| r[0] && r[1]).expect("a node of both ranks") as u64;
    let mut border: Vec<_> = faces.iter().filter(|(_, r)| r.len() == 2 && r[0] != r[1]).map(|(f, _)| f.clone()).collect();
    border.sort_unstable();
    let face = &border[0];
    let centroid: [f64; 3] = std::array::from_fn(|k| face.iter().map(|&v| at(v)[k]).sum::<f64>() / 3.0);
    let points = [at(node), centroid, [0.123, 0.321, 2.777], [5.0, 0.0, 0.0]];
    let exact = |x: &[f64; 3]| -> [f64; 3] {
        let (o, g) = ([0.1, -0.2, 0.05], [[1e-3, 2e-4, -3e-4], [5e-4, -1e-3, 1e-4], [2e-4, 3e-4, 7e-4]]);
        std::array::from_fn(|i| o[i] + (0..3).map(|k| g[i][k] * x[k]).sum::<f64>())
    };
    // round-off of the patch test (rtol 1e-13) on displacements of about 0.2
    const FE_TOL: f64 = 2.5e-13;
    let set = format!("probes={points:?}");
    let mut outs = Vec::new();
    for ranks in [1, 2, 3] {
        let out = out_dir(&format!("probes-fe-{ranks}"));
        let s = solve(ranks, "fe_patch_3d", &out, &[&set], &[]);
        let want: Vec<Vec<f64>> = points[..3].iter().map(|x| exact(x).to_vec()).collect();
        probes_meet(&s, &want, FE_TOL, ranks);
        outs.push(out);
    }
    for name in ["geometry/coordinates", "topology/cells"] {
        for out in &outs[1..] {
            assert!(read(&outs[0], name) == read(out, name), "{name}: {} against 1 rank", out.display());
        }
    }
    // coupled: in the meshfree region (by MLS), in Ξ and in the FE part
    let exact2 = |x: &[f64; 2]| [0.01 + 1e-3 * x[0] - 4e-4 * x[1], -0.02 + 6e-4 * x[0] + 2e-3 * x[1]];
    // the coupled patch's quadrature error at a point (5e-6 of the field)
    const MLS_TOL: f64 = 1e-7;
    let points = [[1.6, 0.55], [1.1, 0.5], [0.5, 0.5], [3.0, 0.5]];
    let set = format!("probes={points:?}");
    let mut by_rank = Vec::new();
    let mut outs = Vec::new();
    for ranks in [1, 2] {
        let out = out_dir(&format!("probes-coupled-{ranks}"));
        let s = solve(ranks, "coupled_patch_2d", &out, &[&set, "solver.rtol=1e-13"], &[]);
        let want: Vec<Vec<f64>> = points[..3].iter().map(|x| exact2(x).to_vec()).collect();
        by_rank.push(probes_meet(&s, &want, MLS_TOL, ranks));
        outs.push(out);
    }
    for k in 0..3 {
        for i in 0..2 {
            let (a, b) = (by_rank[0][k]["displacement"][i].as_f64().unwrap(), by_rank[1][k]["displacement"][i].as_f64().unwrap());
            assert!((a - b).abs() <= 1e-10 * a.abs().max(1e-3), "probe {k}: 1 rank {a}, 2 ranks {b}");
        }
    }
    for name in ["geometry/coordinates", "topology/cells", "particles/coordinates"] {
        assert!(read(&outs[0], name) == read(&outs[1], name), "{name}: 2 ranks against 1");
    }
}

/// Error tables are regression tests: compared with the stored one to 1e-6
/// relative (`FEMFREE_WRITE_REFERENCE=1` writes it anew instead).
fn against_reference(path: &Path, table: serde_json::Map<String, Value>) {
    if std::env::var_os("FEMFREE_WRITE_REFERENCE").is_some() {
        std::fs::write(path, serde_json::to_string_pretty(&Value::Object(table)).unwrap()).unwrap();
        return;
    }
    let reference: Value = serde_json::from_str(&std::fs::read_to_string(path).expect("reference table")).unwrap();
    for (name, got) in &table {
        let want = reference[name].as_object().unwrap_or_else(|| panic!("{}: no stored table for {name}", path.display()));
        for (key, w) in want {
            let (g, w) = (got[key].as_array().unwrap(), w.as_array().unwrap());
            assert_eq!(g.len(), w.len(), "{name} {key}: {g:?} against the stored {w:?}");
            for (g, w) in g.iter().zip(w) {
                let (g, w) = (g.as_f64().unwrap(), w.as_f64().unwrap());
                assert!((g - w).abs() <= 1e-6 * w.abs(), "{name} {key}: {g:e} against the stored {w:e}");
            }
        }
    }
}

fn rate(e: &[f64], h: &[f64]) -> Vec<f64> {
    e.windows(2).zip(h.windows(2)).map(|(e, h)| (e[0] / e[1]).ln() / (h[0] / h[1]).ln()).collect()
}

#[test]
fn manufactured_solutions_converge_at_the_expected_rates() {
    let reference_path = Path::new(ROOT).join("tests/reference/fe_mms.json");
    let mut table = serde_json::Map::new();
    for (name, sizes, dim) in [("fe_cube", vec![4usize, 8, 16, 32], 3), ("fe_plate_2d", vec![8, 16, 32, 64], 2)] {
        let mut l2 = Vec::new();
        let mut h1 = Vec::new();
        let mut hs = Vec::new();
        for &n in &sizes {
            let cells = if dim == 3 { format!("mesh.cells=[{n},{n},{n}]") } else { format!("mesh.cells=[{n},{}]", n / 2) };
            let out = out_dir(&format!("mms-{name}-{n}"));
            let s = solve(2, name, &out, &[&cells, "solver.rtol=1e-12"], &[]);
            l2.push(f(&s, "error.l2"));
            h1.push(f(&s, "error.h1"));
            hs.push(1.0 / n as f64);
        }
        let (rl2, rh1) = (rate(&l2, &hs), rate(&h1, &hs));
        println!("{name}: L2 {l2:?} rates {rl2:?}; H1 {h1:?} rates {rh1:?}");
        // requirement: P1 converges at order 2 in L² and 1 in H¹, every
        // level (the coarsest 2D level is pre-asymptotic: 1.79 measured)
        assert!(rl2.iter().all(|&r| r > 1.75) && rl2.last().unwrap() > &1.9, "{name}: L2 rates {rl2:?}");
        assert!(rh1.iter().all(|&r| r > 0.95), "{name}: H1 rates {rh1:?}");
        table.insert(name.to_string(), serde_json::json!({ "cells": sizes, "l2": l2, "h1": h1, "rate_l2": rl2, "rate_h1": rh1 }));
    }
    against_reference(&reference_path, table);
}

fn compare(a: &Path, b: &Path, tol: f64) -> f64 {
    let text = ok_run(1, &["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--tol", &format!("{tol:e}")]);
    let line = text.lines().find(|l| l.starts_with("relative difference")).expect("compare prints the difference");
    line.split_whitespace().nth(2).unwrap().parse().unwrap()
}

#[test]
fn one_and_two_ranks_give_the_same_solution() {
    // requirement: 1 = 2 ranks, and every iterative run equals the direct
    // (MUMPS) oracle of the same scene, which runs first
    for (name, sets, preset, tol) in [
        ("fe_cube", "mesh.cells=[12,12,12]", "direct", 1e-12),
        ("fe_cube", "mesh.cells=[12,12,12]", "amg", 1e-10),
        ("fe_cube", "mesh.cells=[12,12,12]", "gamg", 1e-10),
        ("fe_plate_hole_2d", "solver.max_it=1000", "direct", 1e-12),
        ("fe_plate_hole_2d", "solver.max_it=1000", "amg", 1e-10),
        ("fe_cantilever_3d", "solver.max_it=1000", "direct", 1e-12),
        ("fe_cantilever_3d", "solver.max_it=1000", "amg", 1e-10),
    ] {
        let p = format!("solver.preset=\"{preset}\"");
        let a = out_dir(&format!("ranks-{name}-{preset}-1"));
        let b = out_dir(&format!("ranks-{name}-{preset}-2"));
        let sa = solve(1, name, &a, &[sets, &p, "solver.rtol=1e-13"], &[]);
        let sb = solve(2, name, &b, &[sets, &p, "solver.rtol=1e-13"], &[]);
        assert_eq!((f(&sa, "ranks"), f(&sb, "ranks")), (1.0, 2.0));
        let d = compare(&a, &b, tol);
        println!("{name} {preset}: 1 vs 2 ranks differ by {d:e}");
        // and iterative against the direct oracle
        if preset != "direct" {
            let o = Path::new(ROOT).join(format!("target/mpi-tests/ranks-{name}-direct-1"));
            assert!(o.join("summary.json").exists(), "{name}: no direct (MUMPS) oracle run to compare the {preset} run with");
            compare(&o, &b, 1e-9);
        }
    }
}

// Requirement (issue 11, item 1): once partitioned, no rank keeps the
// whole cloud or the whole mesh, only the particles and cells it reads, and
// the answer does not change: 1 = 2 ranks on a coupled scene whose
// auxiliary space and patches ask which particle is nearest a point. At
// dilatation 1.6 the 2 ranks keep 1 751 of 2 197 particles and 13 168 of
// 24 192 FE cells each, at most (1 vs 2 ranks 1.6e-11); at 2.2, where the
// core's nodes take patches too, 2 019 particles and 13 180 cells
// (1.6e-10). The counts are METIS's partition's, which is the same from
// run to run.
#[test]
fn no_rank_keeps_the_whole_cloud_or_mesh_and_one_and_two_ranks_agree() {
    for (dilatation, particles, cells) in [("1.6", 1751.0, 13168.0), ("2.2", 2019.0, 13180.0)] {
        let dil = format!("meshfree.dilatation={dilatation}");
        let sets = [
            "mesh.cells=[16,16,16]",
            "meshfree.spacing=0.041666666666666664",
            "coupling.layers=2",
            &dil,
            "solver.preset=\"schur_patch\"",
            "solver.rtol=1e-12",
        ];
        let (a, b) = (out_dir(&format!("cloud-cut-{dilatation}-1")), out_dir(&format!("cloud-cut-{dilatation}-2")));
        let sa = solve(1, "coupled_mms_3d", &a, &sets, &[]);
        let sb = solve(2, "coupled_mms_3d", &b, &sets, &[]);
        assert_eq!((f(&sa, "particles"), f(&sb, "particles")), (2197.0, 2197.0));
        assert_eq!(f(&sa, "particles_kept_max"), 2197.0, "one rank keeps every particle");
        assert_eq!(f(&sb, "particles_kept_max"), particles, "the particles a rank of 2 keeps, at most, at dilatation {dilatation}");
        assert_eq!((f(&sa, "cells"), f(&sb, "cells")), (24192.0, 24192.0));
        assert_eq!(f(&sa, "cells_kept_max"), 24192.0, "one rank keeps every cell");
        assert_eq!(f(&sb, "cells_kept_max"), cells, "the FE cells a rank of 2 keeps, at most, at dilatation {dilatation}");
        let d = compare(&a, &b, 1e-9);
        println!("coupled_mms_3d, dilatation {dilatation}: {particles} of 2 197 particles and {cells} of 24 192 cells kept on a rank of 2; 1 vs 2 ranks {d:e}");
    }
}

// Requirement (issue 11, item 1): a Gmsh mesh is read and checked on rank
// 0 alone and sent to the others. Rank 1 is given the same scene with a
// mesh file that does not exist (mpirun's MPMD form): it never reads the
// mesh (its memory guard finds no file and counts no FE nodes), and the 2
// ranks give the 1-rank answer (named boundaries in 3D, springs
// on a 2D mesh's facets).
#[test]
fn a_gmsh_mesh_is_read_on_rank_0_alone_and_sent_to_the_others() {
    for name in ["fe_plate_hole_3d", "fe_ring_foundation_2d"] {
        let (dir, _) = bad_input_dir(&format!("gmsh-on-rank-0-{name}"));
        let text = std::fs::read_to_string(scene(name)).unwrap();
        let line = text.lines().find(|l| l.trim_start().starts_with("file =")).expect("a Gmsh scene");
        let file = line.split('"').nth(1).unwrap();
        let here = input_file(&dir, "here.toml", &text.replace(line, &format!("file = \"{ROOT}/configs/{file}\"")));
        let gone = input_file(&dir, "gone.toml", &text.replace(line, "file = \"/nonexistent/mesh.msh\""));
        let (one, two) = (dir.join("one"), dir.join("two"));
        let (one_s, two_s) = (one.to_str().unwrap(), two.to_str().unwrap());
        ok_run(1, &["run", &here, "--quiet", "--out", one_s]);
        let o = mpirun_each(&[vec!["run", &here, "--quiet", "--out", two_s], vec!["run", &gone, "--quiet", "--out", two_s]]);
        let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "{name}: rank 1 without the mesh file:\n{all}");
        assert_eq!(f(&summary(&two), "ranks"), 2.0);
        let d = compare(&one, &two, 1e-10);
        println!("{name}: the mesh read on rank 0 alone; 1 vs 2 ranks {d:e}");
        // and a file rank 0 cannot read ends both ranks with its message
        let o = mpirun_each(&[vec!["run", &gone, "--quiet", "--out", two_s], vec!["run", &here, "--quiet", "--out", two_s]]);
        let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(!o.status.success() && all.contains("/nonexistent/mesh.msh") && all.contains("cannot read"), "{name}: {all}");
    }
}

// Requirement (issue 11, item 1): a plain FE scene's box is made by parts
// on more than one rank. METIS cuts the box's node graph, made from the grid
// on rank 0 alone, and each rank makes the cells around its own nodes only
// (`cells_made_max`, the cells it keeps), with the 1-rank answer on 2 and 3
// ranks (MUMPS; the cantilever's 1.3e-11 on 3 ranks is its round-off, as
// with the whole mesh): zones of another material, springs, tractions and a
// thermal strain, in 2D and 3D.
#[test]
fn a_box_is_made_by_parts_and_one_two_and_three_ranks_agree() {
    for name in ["fe_bar_two_materials_3d", "fe_bar_springs_2d", "fe_cantilever_3d", "fe_thermal_plate_2d"] {
        let runs: Vec<(PathBuf, Value)> = [1, 2, 3]
            .iter()
            .map(|&n| {
                let o = out_dir(&format!("by-parts-{name}-{n}"));
                let s = solve(n, name, &o, &["solver.preset=\"direct\""], &[]);
                (o, s)
            })
            .collect();
        let cells = f(&runs[0].1, "cells");
        assert_eq!(f(&runs[0].1, "cells_made_max"), cells, "{name}: one rank makes every cell");
        for (o, s) in &runs[1..] {
            let (ranks, made) = (f(s, "ranks"), f(s, "cells_made_max"));
            assert_eq!(f(s, "cells"), cells);
            assert!(made < cells && made == f(s, "cells_kept_max"), "{name} on {ranks} ranks: a rank made {made} of {cells} cells");
            let d = compare(&runs[0].0, o, 1e-10);
            println!("{name}: {made} of {cells} cells made on a rank of {ranks}; 1 vs {ranks} ranks {d:e}");
        }
    }
}

fn paraview(xdmf: &Path) -> Value {
    let py = Path::new(ROOT).join("target/pyenv/bin/python");
    assert!(py.exists(), "VTK's Python is needed to check what ParaView reads: run `bash .ci/test` once (it makes target/pyenv)");
    let o = Command::new(py).arg(Path::new(ROOT).join("tests/paraview_check.py")).arg(xdmf).output().unwrap();
    assert!(
        o.status.success(),
        "VTK could not read {}: {}{}",
        xdmf.display(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn every_scene_runs_on_one_and_two_ranks_and_paraview_reads_it() {
    // requirement: every scene of configs/ is documented in configs/README.md
    // and runs on 1 and 2 ranks (the counts come from the folder itself)
    let mut names: Vec<String> = std::fs::read_dir(Path::new(ROOT).join("configs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| p.file_stem().unwrap().to_str().unwrap().to_string())
        .collect();
    names.sort();
    let readme = std::fs::read_to_string(Path::new(ROOT).join("configs/README.md")).unwrap();
    let listed: Vec<&str> = names.iter().filter(|n| readme.contains(&format!("`{n}.toml`"))).map(|n| n.as_str()).collect();
    assert_eq!(listed.len(), names.len(), "scenes not in configs/README.md: {names:?} against {listed:?}");
    let mut n = 0;
    for name in &names {
        let name = name.clone();
        // the large scenes at a small size (their own tests run them whole)
        let sets: &[&str] = match name.as_str() {
            n if n.starts_with("bench") => &["mesh.cells=[8,8,8]"],
            "coupled_large_3d" => &["mesh.cells=[8,8,8]", "meshfree.spacing=0.125", "coupling.layers=1"],
            "crack_penny_3d" => &["mesh.cells=[10,10,20]", "meshfree.spacing=0.03636363636363636", "meshfree.cells=[12,12,12]"],
            "mf_crack_front_3d" => &["meshfree.spacing=0.09090909090909091", "meshfree.cells=[12,12,12]"],
            _ => &[],
        };
        for ranks in [1, 2] {
            let out = out_dir(&format!("scene-{name}-{ranks}"));
            let s = solve(ranks, &name, &out, sets, &[]);
            assert_eq!(s["converged"], Value::Bool(true));
            // x is not gathered whole: a rank reads the ghost rows its
            // fields, error sums and J domains reach
            let (ghosts, total) = (f(&s, "ghost_rows_read"), f(&s, "dofs.total"));
            assert!(if ranks == 1 { ghosts == 0.0 } else { ghosts > 0.0 && ghosts < 0.7 * total }, "{name}: {ghosts} of {total}");
            // requirement (issue 12): `effects` lists exactly the terms the
            // scene's own `# Effects:` line says it calls for
            let text = std::fs::read_to_string(scene(&name)).unwrap();
            let line = text.lines().find_map(|l| l.strip_prefix("# Effects: ")).unwrap_or_else(|| panic!("{name}: no `# Effects:` line"));
            let mut want: Vec<&str> = line.split(',').map(str::trim).collect();
            let mut ran: Vec<&str> = s["effects"].as_array().unwrap().iter().map(|e| e.as_str().unwrap()).collect();
            want.sort_unstable();
            ran.sort_unstable();
            assert_eq!(ran, want, "{name} on {ranks} rank(s): the effects that ran against the scene's `# Effects:` line");
            // a growth scene: fields.xdmf plays steps/NNN/, the summary is the last step's
            let steps = s["fracture"]["steps"].as_array().map_or(0, |a| a.len());
            let out = if steps > 0 {
                let pv = paraview(&out.join("fields.xdmf"));
                assert_eq!(pv["times"].as_array().unwrap().len(), steps, "{name}: one time step per growth step");
                out.join(format!("steps/{:03}", steps - 1))
            } else {
                out
            };
            assert!(out.join("fields.h5").exists() && out.join("fields.xdmf").exists());
            assert!(
                !out.parent().unwrap().join(format!(".{}.partial", out.file_name().unwrap().to_string_lossy())).exists(),
                "no staging left"
            );
            let pv = paraview(&out.join("fields.xdmf"));
            if name.starts_with("coupled_") || name.starts_with("crack_") {
                assert_eq!(pv["points"].as_f64(), s["nodes"].as_f64(), "{name}: the FE grid comes first");
                for a in ["displacement", "lambda", "alpha_fe"] {
                    assert_eq!(pv["point"][a]["finite"], Value::Bool(true), "{name} {a}");
                }
                assert!(f(&s, "dofs.fe") > 0.0 && f(&s, "dofs.mf") > 0.0 && f(&s, "dofs.lm") > 0.0);
                assert!(f(&s, "coupling.pi_reproduction_error") < 1e-12, "{name}: π reproduces linear fields");
                assert!(s["effects"].as_array().unwrap().iter().any(|e| e == "coupling_ramp"));
                // Nitsche runs exactly when the box carries a Dirichlet face of the domain
                let nitsche = s["effects"].as_array().unwrap().iter().any(|e| e == "nitsche_dirichlet");
                assert_eq!(
                    nitsche,
                    ["coupled_patch_2d", "crack_mode_i_2d", "crack_mode_i_gmsh_2d", "crack_penny_3d"].contains(&name.as_str()),
                    "{name}: {:?}",
                    s["effects"]
                );
                assert_eq!(pv["point"]["blended"]["finite"], Value::Bool(true), "{name} blended");
                let cracked = name.starts_with("crack_");
                // 2D tips, and 3D fronts through the region or round a disc
                // (the square cracks' edges end in corners: none)
                let sifs = cracked && (name.ends_with("_2d") || name == "crack_penny_3d");
                assert_eq!(
                    s["effects"].as_array().unwrap().iter().any(|e| e == "stress_intensity"),
                    sifs,
                    "{name}: SIFs at 2D tips and along 3D fronts"
                );
                assert_eq!(s["visibility_tests"].as_f64().unwrap() > 0.0, cracked, "{name}: crack code runs only with a crack");
                assert_eq!(s["effects"].as_array().unwrap().iter().any(|e| e.as_str().unwrap().starts_with("crack")), cracked);
                if ["schur", "schur_amg", "schur_aux", "schur_patch"].iter().any(|p| s["solver"] == *p) {
                    assert!(f(&s, "coupling.saddle.outer_iterations") > 0.0, "{name}: the Schur preset solves by fieldsplit");
                } else if s["solver"] == "eliminate" {
                    assert!(f(&s, "coupling.eliminated.saddle_residual") < 1e-8, "{name}: the eliminated constraint holds");
                } else {
                    assert_eq!(s["solver"], "direct", "{name}: a coupled scene solves by fieldsplit/Schur, the elimination or MUMPS");
                }
            } else if name.starts_with("mf_") {
                assert_eq!(pv["points"].as_f64(), s["particles"].as_f64(), "{name}");
                for a in ["displacement", "stress", "von_mises", "particle_rank"] {
                    assert_eq!(pv["point"][a]["finite"], Value::Bool(true), "{name} {a}");
                }
                assert_eq!(pv["point"]["particle_rank"]["max_abs"].as_f64(), Some((ranks - 1) as f64), "every rank owns particles");
                assert_eq!(s["dofs"]["fe"].as_f64(), Some(0.0));
                let cracked = name.contains("crack");
                assert_eq!(
                    s["effects"].as_array().unwrap().iter().any(|e| e == "stress_intensity"),
                    cracked,
                    "{name}: SIFs at every crack tip or front"
                );
                assert_eq!(s["visibility_tests"].as_f64().unwrap() > 0.0, cracked, "{name}: crack code runs only with a crack");
                assert_eq!(s["effects"].as_array().unwrap().iter().any(|e| e.as_str().unwrap().starts_with("crack")), cracked);
            } else {
                assert_eq!(pv["points"].as_f64(), s["nodes"].as_f64(), "{name}");
                assert_eq!(pv["cells"].as_f64(), s["cells"].as_f64(), "{name}");
                for a in ["displacement", "node_rank"] {
                    assert_eq!(pv["point"][a]["finite"], Value::Bool(true), "{name} {a}");
                }
                for a in ["strain", "stress", "von_mises", "cell_rank"] {
                    assert_eq!(pv["cell"][a]["finite"], Value::Bool(true), "{name} {a}");
                }
                assert!(
                    (pv["point"]["displacement"]["max_abs"].as_f64().unwrap() - f(&s, "norms.displacement_max")).abs()
                        <= 1e-12 * f(&s, "norms.displacement_max")
                );
                assert_eq!(pv["cell"]["cell_rank"]["max_abs"].as_f64(), Some((ranks - 1) as f64), "every rank owns cells");
                assert_eq!(s["visibility_tests"].as_f64(), Some(0.0), "no crack code in an FE scene");
                assert!(
                    !s["effects"].as_array().unwrap().iter().any(|e| e.as_str().unwrap().starts_with("mls")),
                    "{name}: no meshfree code"
                );
            }
            n += 1;
        }
    }
    assert_eq!(n, 2 * names.len());
}

#[test]
fn kirsch_plate_concentrates_stress_three_times() {
    let out = out_dir("kirsch");
    let s = solve(2, "fe_plate_hole_2d", &out, &[], &[]);
    let scf = f(&s, "norms.von_mises_max");
    assert!((2.9..3.3).contains(&scf), "stress concentration {scf}");
    let out = out_dir("kirsch-3d");
    let s = solve(2, "fe_plate_hole_3d", &out, &[], &[]);
    let scf = f(&s, "norms.von_mises_max");
    assert!((2.8..3.3).contains(&scf), "3D stress concentration {scf}");
}

#[test]
fn petsc_options_reach_petsc_and_the_command_line_wins() {
    let out = out_dir("petsc-options");
    let s = solve(2, "fe_patch_3d", &out, &["solver.petsc=\"-ksp_type bcgs\""], &[]);
    assert_eq!(s["ksp_type"], "bcgs", "scene options reach PETSc");
    let s = solve(2, "fe_patch_3d", &out, &["solver.petsc=\"-ksp_type bcgs\""], &["-ksp_type", "gmres", "-pc_type", "gamg"]);
    assert_eq!((s["ksp_type"].as_str(), s["pc_type"].as_str()), (Some("gmres"), Some("gamg")), "the command line wins");
    let sc = scene("fe_patch_3d");
    let text = ok_run(2, &["run", &sc, "--out", out.to_str().unwrap(), "-log_view"]);
    for stage in ["femfree mesh", "femfree partition", "femfree assemble", "femfree solve", "femfree output"] {
        assert!(text.contains(stage), "-log_view shows the stage `{stage}`");
    }
    assert!(text.contains("femfree: assemble") && text.contains("femfree: solve"), "progress lines");
    let quiet = ok_run(2, &["run", &sc, "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(!quiet.contains("femfree:"), "--quiet prints nothing: {quiet}");
}

/// A failing run: exit code ≠ 0, one `femfree: error` line, no panic, no hang,
/// and no output folder.
fn fails_cleanly(ranks: usize, args: &[&str], out: &Path, want: &[&str]) {
    let o = mpirun(ranks, args);
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    let all = format!("{}{err}", String::from_utf8_lossy(&o.stdout));
    assert!(!o.status.success(), "{args:?} should fail:\n{all}");
    let lines: Vec<&str> = all.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(lines.len(), 1, "{args:?}: exactly one error line, got:\n{all}");
    assert!(lines[0].starts_with("femfree: error"), "{}", lines[0]);
    assert!(!all.contains("panicked"), "{all}");
    for w in want {
        assert!(lines[0].contains(w), "`{}` should mention `{w}`", lines[0]);
    }
    assert!(!out.exists(), "{args:?} left {}", out.display());
}

#[test]
fn bad_input_fails_cleanly_on_two_ranks() {
    let dir = out_dir("bad-input");
    std::fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let base = std::fs::read_to_string(scene("fe_patch_3d")).unwrap().replace("dir = \"out/fe_patch_3d\"", "dir = \"unused\"");
    let out = dir.join("result");
    let o = out.to_str().unwrap();
    let cases: Vec<(String, Vec<String>, Vec<&str>)> = vec![
        (
            write("unknown.toml", &base.replace("[material]", "[material]\ncolour = \"red\"")),
            vec![],
            vec!["unknown field `colour`", "line"],
        ),
        (write("type.toml", &base.replace("E = 210e3", "E = \"steel\"")), vec![], vec!["invalid type", "E = \"steel\""]),
        (write("nu.toml", &base.replace("nu = 0.3", "nu = 0.5")), vec![], vec!["material.nu", "0.5"]),
        (write("e.toml", &base.replace("E = 210e3", "E = 0.0")), vec![], vec!["material.E", "positive"]),
        (scene("fe_cantilever_3d"), vec!["--set".into(), "dirichlet=[]".into()], vec!["floating", "rigid-body"]),
        (
            scene("fe_cantilever_3d"),
            vec!["--set".into(), "dirichlet.0.boundary=\"xmn\"".into()],
            vec!["dirichlet[0].boundary", "xmn", "xmin"],
        ),
        (
            write("mesh.toml", "[mesh]\nkind = \"gmsh\"\nfile = \"nowhere.msh\"\n[material]\nE = 1.0\nnu = 0.3\n"),
            vec![],
            vec!["nowhere.msh", "cannot read"],
        ),
        (
            write(
                "junkmesh.toml",
                &format!("[mesh]\nkind = \"gmsh\"\nfile = \"{}\"\n[material]\nE = 1.0\nnu = 0.3\n", write("junk.msh", "not a mesh\n")),
            ),
            vec![],
            vec!["junk.msh", "not a Gmsh"],
        ),
        (scene("fe_patch_3d"), vec!["--out".into(), format!("{}/sub", write("a_file", "x"))], vec!["a_file", "not a folder"]),
        (
            scene("fe_patch_3d"),
            vec!["-ksp_type".into(), "cg".into(), "-pc_type".into(), "none".into(), "-ksp_max_it".into(), "2".into()],
            vec!["did not converge", "DIVERGED_ITS"],
        ),
    ];
    for (sc, extra, want) in &cases {
        let mut args: Vec<&str> = vec!["run", sc.as_str(), "--out", o];
        if extra.first().is_some_and(|e| e == "--out") {
            args = vec!["run", sc.as_str()];
        }
        args.extend(extra.iter().map(|s| s.as_str()));
        fails_cleanly(2, &args, &out, want);
    }
    // `check` validates the same way without solving.
    fails_cleanly(2, &["check", &cases[2].0], &out, &["material.nu"]);
    let text = ok_run(2, &["check", &scene("fe_cube")]);
    assert!(text.contains("dofs       fe 14739") && text.contains("memory") && text.ends_with("ok\n"), "{text}");
}

#[test]
fn a_failure_on_one_rank_ends_every_rank() {
    // Rank 1 fails alone while rank 0 is inside PETSc's collectives: the job
    // must end (abort), with the message and a non-zero exit, not hang. And
    // an MLS error in the post-processing or in the stress intensity
    // factors on rank 1 alone (its quadrature points, then collectives):
    // agreed before the collectives, one message
    let cases = [
        ("error", "solve", "fe_cube"),
        ("panic", "solve", "fe_cube"),
        ("error", "post", "crack_mode_i_2d"),
        ("error", "fracture", "crack_mode_i_2d"),
    ];
    for (kind, at, name) in cases {
        let out = out_dir(&format!("fault-{kind}-{at}"));
        let t = Instant::now();
        let o = mpirun_env(
            2,
            &["run", &scene(name), "--quiet", "--out", out.to_str().unwrap()],
            &[("FEMFREE_FAULT", kind), ("FEMFREE_FAULT_RANK", "1"), ("FEMFREE_FAULT_AT", at)],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{kind} at {at}: must fail");
        assert!(err.contains("injected fault") && err.contains("rank 1"), "{kind} at {at}: the message reaches the user: {err}");
        if at != "solve" {
            assert_eq!(err.lines().filter(|l| l.starts_with("femfree: error")).count(), 1, "{at}: one error line: {err}");
        }
        assert!(t.elapsed() < Duration::from_secs(60), "{kind} at {at}: ended by abort, not by a time-out");
        assert!(!out.exists(), "{kind} at {at}: no output folder");
    }
}

#[test]
fn meshfree_patch_test_error_is_the_quadrature_error() {
    // The affine field is in the MLS space and Nitsche is consistent: what is
    // left is the quadrature error of K_II, which falls with the Gauss order.
    let mut errs = Vec::new();
    for gauss in [2, 4, 6, 8] {
        let out = out_dir(&format!("mf-patch-{gauss}"));
        let s = solve(2, "mf_patch_2d", &out, &[&format!("meshfree.gauss={gauss}")], &[]);
        errs.push(f(&s, "error.l2_relative"));
    }
    println!("mf_patch_2d: relative L2 error for 2, 4, 6, 8 Gauss points per direction: {errs:?}");
    assert!(errs.windows(2).all(|w| w[1] < w[0]), "falls with the Gauss order: {errs:?}");
    assert!(errs[3] < 1e-6 && errs[0] / errs[3] > 100.0, "{errs:?}");
    // on a regular lattice with cells matching the spacing it is far smaller
    let out = out_dir("mf-patch-lattice");
    let s = solve(1, "mf_patch_2d", &out, &["meshfree.particles=\"lattice\"", "meshfree.gauss=8"], &[]);
    println!("lattice: {:e}", f(&s, "error.l2_relative"));
    assert!(f(&s, "error.l2_relative") < 1e-6);
}

#[test]
fn meshfree_manufactured_solutions_converge() {
    let reference_path = Path::new(ROOT).join("tests/reference/mf_mms.json");
    let mut table = serde_json::Map::new();
    for (name, spacings) in [("mf_plate_2d", vec![0.2, 0.1, 0.05, 0.025]), ("mf_cube_3d", vec![0.25, 0.125, 1.0 / 12.0])] {
        let (mut l2, mut h1) = (Vec::new(), Vec::new());
        for &h in &spacings {
            let out = out_dir(&format!("mf-mms-{name}-{h}"));
            let s = solve(2, name, &out, &[&format!("meshfree.spacing={h}"), "solver.rtol=1e-12"], &[]);
            l2.push(f(&s, "error.l2"));
            h1.push(f(&s, "error.h1"));
        }
        let (rl2, rh1) = (rate(&l2, &spacings), rate(&h1, &spacings));
        println!("{name}: L2 {l2:?} rates {rl2:?}; H1 {h1:?} rates {rh1:?}");
        assert!(rl2.iter().all(|&r| r > 1.8) && rh1.iter().all(|&r| r > 0.9), "{name}: rates L2 {rl2:?}, H1 {rh1:?}");
        table.insert(name.to_string(), serde_json::json!({ "spacing": spacings, "l2": l2, "h1": h1, "rate_l2": rl2, "rate_h1": rh1 }));
    }
    against_reference(&reference_path, table);
}

#[test]
fn meshfree_one_and_two_ranks_agree() {
    for (name, preset, tol) in
        [("mf_plate_2d", "direct", 1e-12), ("mf_plate_2d", "amg", 1e-10), ("mf_cube_3d", "gamg", 1e-10), ("mf_crack_2d", "direct", 1e-12)]
    {
        let p = format!("solver.preset=\"{preset}\"");
        let a = out_dir(&format!("mf-ranks-{name}-{preset}-1"));
        let b = out_dir(&format!("mf-ranks-{name}-{preset}-2"));
        solve(1, name, &a, &[&p, "solver.rtol=1e-13"], &[]);
        solve(2, name, &b, &[&p, "solver.rtol=1e-13"], &[]);
        let d = compare(&a, &b, tol);
        println!("{name} {preset}: 1 vs 2 ranks differ by {d:e}");
    }
}

#[test]
fn mode_one_crack_opens_behind_the_tip_only() {
    for criterion in ["visibility", "diffraction"] {
        let out = out_dir(&format!("crack-{criterion}"));
        let s = solve(2, "mf_crack_2d", &out, &[&format!("crack.0.criterion=\"{criterion}\"")], &[]);
        let uy = |k: usize| s["probes"][k]["displacement"][1].as_f64().unwrap();
        let behind = uy(0) - uy(1);
        let ahead = (uy(2) - uy(3)).abs();
        println!("{criterion}: opening behind the tip {behind:e}, jump ahead {ahead:e}");
        assert!(behind > 0.0, "{criterion}: the crack opens");
        assert!(ahead < 0.02 * behind, "{criterion}: continuous ahead of the tip ({ahead:e} vs {behind:e})");
        assert!(f(&s, "visibility_tests") > 0.0);
    }
}

/// A test's folder for its input files, and the output folder that a
/// failing run must not leave.
fn bad_input_dir(test: &str) -> (PathBuf, PathBuf) {
    let dir = out_dir(test);
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("result");
    (dir, out)
}

/// Writes an input file of a test; its path.
fn input_file(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn bad_meshfree_input_fails_cleanly_on_two_ranks() {
    let (dir, out) = bad_input_dir("bad-mf");
    let o = out.to_str().unwrap();
    let file = |name: &str, text: &str| input_file(&dir, name, text);
    let outside = file("outside.txt", "0.1 0.1\n0.5 0.5\n2.5 0.5\n");
    let empty = file("empty.txt", "# no particles\n");
    let sc = scene("mf_plate_2d");
    let cr = scene("mf_crack_2d");
    let cp = scene("coupled_patch_2d");
    let ck = scene("crack_plate_2d");
    let fc = scene("fe_cube");
    let cc = scene("crack_centre_exact_2d");
    let ph = scene("fe_plate_hole_2d");
    let gm = scene("crack_mode_i_gmsh_2d");
    let cases: Vec<(&str, Vec<String>, Vec<&str>)> = vec![
        (&sc, vec!["meshfree.dilatation=0.9".into()], vec!["singular", "dilatation", "rcond"]),
        (
            &sc,
            vec!["meshfree.particles=\"file\"".into(), format!("meshfree.file=\"{outside}\"")],
            vec!["outside the meshfree region", "[2.5, 0.5, 0.0]"],
        ),
        (&sc, vec!["meshfree.particles=\"file\"".into(), format!("meshfree.file=\"{empty}\"")], vec!["no particles"]),
        (&cr, vec!["crack.0.points=[[0.0, 0.5], [1.5, 0.5]]".into()], vec!["crack[0].points", "outside the meshfree region"]),
        (&sc, vec!["meshfree.weight=\"gauss\"".into()], vec!["meshfree.weight", "quartic"]),
        (&sc, vec!["dirichlet=[]".into()], vec!["floating"]),
        (&cp, vec!["meshfree.max=[2.5, 1.0]".into()], vec!["outside the FE mesh"]),
        (&cp, vec!["solver.preset=\"amg\"".into()], vec!["solver.preset", "schur", "direct"]),
        (&ck, vec!["crack.0.points=[[0.0, 1.0], [0.95, 1.0]]".into()], vec!["crack[0]", "crosses the overlap"]),
        (&ck, vec!["coupling.layers=0".into()], vec!["coupling.layers"]),
        (&ck, vec!["meshfree.spacing=0.03636363636363636".into()], vec!["lies on crack[0]", "[0.0, 1.0, 0.0]"]),
        (&fc, vec!["solver.preset=\"schur\"".into()], vec!["solver.preset", "no [coupling]"]),
        (
            &cp,
            vec!["meshfree.min=[0.51, 0.26]".into(), "meshfree.max=[0.6, 0.3]".into(), "meshfree.spacing=0.02".into()],
            vec!["overlap", "empty"],
        ),
        // a region placed around the cracks (no [meshfree]): issue 12's bad input
        // on a Gmsh mesh: a crack point in the hole, a mouth on the hole (not
        // a face of the bounding box), a region reaching the held edge
        // "left" (not a face of its box), a growth step shorter than h
        (&ph, vec!["crack=[{points=[[0.2, 0.2], [2.0, 2.0]]}]".into()], vec!["crack[0].points", "outside the body", "plate_hole_2d.msh"]),
        (
            &ph,
            vec!["crack=[{points=[[0.5555702344107367, 0.8314696113730189], [2.0, 3.0]]}]".into()],
            vec!["crack[0].points", "on the body's boundary away from the faces of its bounding box"],
        ),
        (
            &ph,
            vec!["crack=[{points=[[0.0, 5.0], [1.5, 5.0]]}]".into(), "solver.preset=\"direct\"".into()],
            vec!["dirichlet[0].boundary = \"left\"", "meshfree core reaches"],
        ),
        (&gm, vec!["growth.steps=2".into(), "growth.increment=0.05".into()], vec!["growth.increment", "h = 0.1264"]),
        (&ck, vec!["!meshfree".into(), "crack.0.points=[[0.0, 1.0], [2.5, 1.0]]".into()], vec!["crack[0].points", "outside the body"]),
        (&ck, vec!["!meshfree".into(), "meshfree.margin=3".into()], vec!["meshfree.margin", "at least 4"]),
        (&ck, vec!["!meshfree".into(), "meshfree.margin=40".into()], vec!["meshfree.margin", "covers the whole body"]),
        (&ck, vec!["meshfree.margin=6".into()], vec!["meshfree.margin", "named by meshfree.min"]),
        (&ck, vec!["growth.steps=2".into(), "growth.increment=0.2".into()], vec!["growth", "follow the tips"]),
        (&fc, vec!["body_force=[\"x + q\", 0, 0]".into()], vec!["body_force[0]", "unknown `q` at position 5"]),
        (&fc, vec!["body_force=[\"1/(x - 0.5)\", 0, 0]".into()], vec!["body_force[0]", "division by zero"]),
        (&cc, vec!["exact.angle=45.0".into()], vec!["exact.center", "give that segment as a [[crack]]"]),
        (&ck, vec!["!meshfree".into(), "growth.steps=0".into(), "growth.increment=0.2".into()], vec!["growth.steps"]),
        (&ck, vec!["!meshfree".into(), "growth.steps=2".into(), "growth.increment=0.01".into()], vec!["growth.increment", "at least 0.1"]),
        (&ck, vec!["!meshfree".into(), "growth.steps=8".into(), "growth.increment=0.5".into()], vec!["growth step", "outside the body"]),
        (&ck, vec!["crack.0.points=[[0.0, 1.0], [0.5, 1.0], [0.5, 0.8], [0.2, 1.2]]".into()], vec!["crack[0].points", "crosses itself"]),
        (
            &ck,
            vec!["!meshfree".into(), "crack=[{points=[[0.0, 1.0], [0.5, 1.0]]}, {points=[[0.3, 0.8], [0.3, 1.2]]}]".into()],
            vec!["crack[1].points", "crosses or touches crack[0]"],
        ),
    ];
    for (scene_file, sets, want) in &cases {
        let mut args: Vec<&str> = vec!["run", scene_file, "--out", o];
        for s in sets {
            args.push("--set");
            args.push(s);
        }
        fails_cleanly(2, &args, &out, want);
    }
}

fn coupled_errors(s: &Value) -> (f64, f64) {
    (f(s, "coupling.error_fe.l2_relative"), f(s, "coupling.error_mf.l2_relative"))
}

#[test]
fn coupled_patch_test_and_the_energy_weights() {
    // Planar overlap, ramp weights: the affine field is reproduced up to the
    // quadrature error of K_II and R, which falls as the Gauss order rises.
    let mut ramp = Vec::new();
    for gauss in [4, 6, 8] {
        let out = out_dir(&format!("coupled-patch-g{gauss}"));
        let s = solve(2, "coupled_patch_2d", &out, &[&format!("meshfree.gauss={gauss}"), "solver.rtol=1e-12"], &[]);
        let (e_fe, e_mf) = coupled_errors(&s);
        println!("ramp, {gauss} Gauss points: relative L2 error FE {e_fe:e}, MLS {e_mf:e}");
        assert!(f(&s, "coupling.pi_reproduction_error") < 1e-13);
        ramp.push((e_fe, e_mf));
    }
    assert!(ramp.windows(2).all(|w| w[1].0 < w[0].0 && w[1].1 < w[0].1), "falls with the order: {ramp:?}");
    assert!(ramp[1].0 < 1e-6 && ramp[1].1 < 1e-6, "≤ 1e-6 at the default order: {:?}", ramp[1]);
    // α = ½ and no weighting (the paper as printed) leave a traction that the
    // multipliers cannot carry
    let mut other = Vec::new();
    for weights in ["half", "none"] {
        let out = out_dir(&format!("coupled-patch-{weights}"));
        let s = solve(2, "coupled_patch_2d", &out, &[&format!("coupling.weights=\"{weights}\"")], &[]);
        let (e_fe, _) = coupled_errors(&s);
        println!("{weights}: relative L2 error FE {e_fe:e}");
        other.push(e_fe);
    }
    assert!(ramp[1].0 * 100.0 < other[0] && other[0] * 5.0 < other[1], "ramp ≪ half < none: {:?} {other:?}", ramp[1]);
    // λ = σ ∇α_I (method.md §3): constant on the planar band, here
    // ∇α_I = (−1/w, 0) with w = 2 layers × h = 0.25, on every multiplier
    // node, those on the Dirichlet boundary ymin too (where the held values
    // enter the constraint rows' right-hand side)
    let h5 = out_dir_keep("coupled-patch-g6").join("fields.h5");
    let read = |n: &str| femfree::output::read_f64(&h5, n).unwrap();
    let lam = read("point/lambda");
    let (e, nu) = (70e3, 0.33);
    let (lame, mu) = (e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)), e / (2.0 * (1.0 + nu)));
    let (exx, eyy, exy) = (1e-3, 2e-3, 0.5 * (-4e-4 + 6e-4));
    let want = [-4.0 * (lame * (exx + eyy) + 2.0 * mu * exx), -4.0 * 2.0 * mu * exy];
    let mut worst: f64 = 0.0;
    let mut n = 0;
    for l in lam.chunks(3) {
        if l[0] != 0.0 || l[1] != 0.0 {
            worst = worst.max(((l[0] - want[0]).powi(2) + (l[1] - want[1]).powi(2)).sqrt() / want[0].hypot(want[1]));
            n += 1;
        }
    }
    println!("λ = σ∇α_I on {n} multiplier nodes: worst relative deviation {worst:e}");
    assert!(n >= 27 && worst < 2e-3, "{n} nodes, {worst:e}");
    // 1 vs 2 ranks, whole solution (FE, MLS and multipliers)
    let a = out_dir("coupled-patch-1");
    solve(1, "coupled_patch_2d", &a, &["solver.rtol=1e-13"], &[]);
    let b = out_dir("coupled-patch-2");
    solve(2, "coupled_patch_2d", &b, &["solver.rtol=1e-13"], &[]);
    compare(&a, &b, 1e-10);
    // the augmented Lagrangian's multipliers are the saddle point's own:
    // MUMPS on the plain system as the oracle (the band meets ymin, where
    // the held values are nonzero; λ was shifted by γ W⁻¹ B x_held there, 100 %)
    let m = out_dir("coupled-patch-direct");
    solve(1, "coupled_patch_2d", &m, &["solver.preset=\"direct\""], &[]);
    let lam = |d: &Path| femfree::output::read_f64(&d.join("fields.h5"), "point/lambda").unwrap();
    let (la, lm) = (lam(&a), lam(&m));
    let diff = la.iter().zip(&lm).map(|(x, y)| (x - y).powi(2)).sum::<f64>().sqrt() / lm.iter().map(|x| x * x).sum::<f64>().sqrt();
    println!("λ of schur against MUMPS: relative difference {diff:e}");
    // measured 4.0e-7 at rtol 1e-13
    assert!(diff < 1e-5, "{diff:e}");
}

fn out_dir_keep(test: &str) -> PathBuf {
    Path::new(ROOT).join("target/mpi-tests").join(test)
}

#[test]
fn coupled_manufactured_solution_converges_on_both_sides() {
    let (mut fe, mut mf, mut hs) = (Vec::new(), Vec::new(), Vec::new());
    for n in [1usize, 2, 4] {
        let out = out_dir(&format!("coupled-mms-{n}"));
        let s = solve(
            2,
            "coupled_mms_2d",
            &out,
            &[
                &format!("mesh.cells=[{},{}]", 16 * n, 8 * n),
                &format!("meshfree.spacing={}", 0.0625 / n as f64),
                &format!("coupling.layers={}", 2 * n),
            ],
            &[],
        );
        fe.push(f(&s, "coupling.error_fe.l2"));
        mf.push(f(&s, "coupling.error_mf.l2"));
        hs.push(1.0 / n as f64);
    }
    let (rfe, rmf) = (rate(&fe, &hs), rate(&mf, &hs));
    println!("coupled_mms_2d: FE L2 {fe:?} rates {rfe:?}; MLS L2 {mf:?} rates {rmf:?}");
    // requirement: order 2 in L² on both sides, every level
    assert!(rfe.iter().all(|&r| r > 1.8) && rmf.iter().all(|&r| r > 1.8), "FE {rfe:?}, MLS {rmf:?}");
    // guard of today's figures: the stored table, to 1e-6 relative
    let mut table = serde_json::Map::new();
    table.insert(
        "coupled_mms_2d".into(),
        serde_json::json!({ "refinement": [1, 2, 4], "fe_l2": fe, "mf_l2": mf, "rate_fe_l2": rfe, "rate_mf_l2": rmf }),
    );
    against_reference(&Path::new(ROOT).join("tests/reference/coupled_mms.json"), table);
}

#[test]
fn coupled_schur_solver_matches_mumps_with_bounded_iterations() {
    // coupled_mms_2d: the meshfree box is interior, so K_II floats (no
    // Dirichlet boundary of its own): the augmented Lagrangian handles it
    let (mut its, mut exact_u, mut selfp) = (Vec::new(), Vec::new(), Vec::new());
    let opts = |f: &str| format!("{ROOT}/configs/solvers/{f}.opts");
    for n in [1usize, 2, 4] {
        let sets = [
            format!("mesh.cells=[{},{}]", 16 * n, 8 * n),
            format!("meshfree.spacing={}", 0.0625 / n as f64),
            format!("coupling.layers={}", 2 * n),
        ];
        let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
        let it = out_dir(&format!("schur-{n}"));
        let s = solve(2, "coupled_mms_2d", &it, &sets, &[]);
        assert_eq!(s["coupling"]["saddle"]["matrix"], "nest");
        its.push(f(&s, "coupling.saddle.outer_iterations"));
        let d = out_dir(&format!("schur-direct-{n}"));
        solve(2, "coupled_mms_2d", &d, &[&sets[..], &["solver.preset=\"direct\""]].concat(), &[]);
        let diff = compare(&it, &d, 1e-8);
        println!("n = {n}: fieldsplit/Schur vs MUMPS {diff:e}");
        let x = out_dir(&format!("schur-exact-u-{n}"));
        let s = solve(2, "coupled_mms_2d", &x, &sets, &["-options_file", &opts("schur_exact_u")]);
        exact_u.push(f(&s, "coupling.saddle.outer_iterations"));
        if n == 4 {
            let p = out_dir("schur-selfp");
            let s = solve(2, "coupled_mms_2d", &p, &sets, &["-options_file", &opts("schur_selfp")]);
            selfp.push(f(&s, "coupling.saddle.outer_iterations"));
            let m = out_dir("schur-aij");
            let s = solve(2, "coupled_mms_2d", &m, &[&sets[..], &["solver.matrix=\"aij\""]].concat(), &[]);
            assert_eq!(s["coupling"]["saddle"]["matrix"], "aij");
            compare(&m, &it, 1e-9);
        }
    }
    println!("outer iterations: default {its:?}, u exact {exact_u:?}, selfp at n = 4 {selfp:?}");
    // the Schur preconditioner P is h-robust: with u solved exactly the
    // outer count is flat
    assert!(exact_u.iter().all(|&i| i <= 8.0), "{exact_u:?}");
    // guard of today's figure, NOT the requirement: the default u
    // preconditioner (overlapping FE | meshfree+Ξ Schwarz) lets the count
    // grow 1.35× per refinement (README). The requirement, ≤ 30 % over 3
    // refinements, is not met yet (issue 11); this bound only catches a
    // regression beyond today's growth.
    let regression_guard = its.windows(2).all(|w| w[1] <= 1.6 * w[0]) && its[2] <= 2.2 * its[0];
    assert!(regression_guard, "{its:?}");
    // selfp is not spectrally equivalent here (A11 = 0)
    assert!(selfp[0] > 3.0 * its[2], "selfp {selfp:?} vs {its:?}");
}

/// coupled_mms_3d at level k: 8k cells a side, particles 1/(8k) apart, a
/// band of k layers.
fn mms_3d_level(k: usize) -> [String; 3] {
    [format!("mesh.cells=[{0},{0},{0}]", 8 * k), format!("meshfree.spacing={}", 0.125 / k as f64), format!("coupling.layers={k}")]
}

/// coupled_mms_3d at level k with transfer `t` by "schur_aux" (the Schur
/// route's figures; femfree would eliminate an M-diagonal constraint), on
/// 2 ranks; π reproduces linear fields whatever the transfer.
fn schur_aux_with_transfer(t: &str, k: usize, tag: &str) -> Value {
    let tr = format!("coupling.transfer=\"{t}\"");
    let sets = mms_3d_level(k);
    let all: Vec<&str> = sets.iter().map(|s| s.as_str()).chain([tr.as_str(), "solver.preset=\"schur_aux\""]).collect();
    let s = solve(2, "coupled_mms_3d", &out_dir(&format!("{tag}-{t}-{k}")), &all, &[]);
    assert!(f(&s, "coupling.pi_reproduction_error") < 1e-12, "{t}, k = {k}");
    s
}

// Requirement (issue 11, a solver route measured): M and R by nodal
// quadrature (coupling.transfer = "interpolation") keep the convergence
// rates and 1 = 2 ranks with about half the nonzeros and fewer outer
// iterations, and give up the patch test that the L² projection passes.
#[test]
fn the_interpolating_transfer_keeps_the_rates_with_half_the_nonzeros_and_gives_up_the_patch_test() {
    let (mut l2, mut nnz, mut its) = ([Vec::new(), Vec::new()], [0.0; 2], [0.0; 2]);
    for k in [2usize, 3] {
        for (i, t) in ["projection", "interpolation"].iter().enumerate() {
            let s = schur_aux_with_transfer(t, k, "transfer");
            l2[i].push(f(&s, "error.l2"));
            if k == 3 {
                (nnz[i], its[i]) = (f(&s, "nnz"), f(&s, "coupling.saddle.outer_iterations"));
            }
        }
    }
    let hs = [1.0 / 16.0, 1.0 / 24.0];
    let (rp, ri) = (rate(&l2[0], &hs)[0], rate(&l2[1], &hs)[0]);
    println!("L² errors {l2:?}, rates {rp:.2} / {ri:.2}; nonzeros {nnz:?}; outer iterations {its:?}");
    // measured: rates 1.93 / 1.89, errors 1.08-1.09 times the projection's,
    // 0.54 times its nonzeros, 42 against 57 outer iterations at k = 3
    assert!(ri > 1.8 && (rp - ri).abs() < 0.1, "{rp} {ri}");
    assert!(l2[1].iter().zip(&l2[0]).all(|(i, p)| i / p > 1.0 && i / p < 1.2), "{l2:?}");
    assert!(nnz[1] < 0.6 * nnz[0] && its[1] < its[0], "{nnz:?} {its:?}");
    // 1 = 2 ranks
    let sets = [
        "mesh.cells=[16,16,16]",
        "meshfree.spacing=0.0625",
        "coupling.layers=2",
        "coupling.transfer=\"interpolation\"",
        "solver.preset=\"schur_aux\"",
        "solver.rtol=1e-12",
    ];
    let (one, two) = (out_dir("transfer-one-rank"), out_dir("transfer-two-ranks"));
    solve(1, "coupled_mms_3d", &one, &sets, &[]);
    solve(2, "coupled_mms_3d", &two, &sets, &[]);
    println!("interpolation: 1 vs 2 ranks {:e}", compare(&two, &one, 1e-10));
    assert_eq!(summary(&two)["coupling"]["transfer"], "interpolation");
    // the price: ∫ g (v − I_h v) ≠ 0 for the constant ∇α_I·σ of a linear
    // field, so the coupled patch test no longer holds (2.3e-3 measured,
    // against 2.7e-7 at the projection's tolerance)
    let s = solve(2, "coupled_patch_2d", &out_dir("transfer-patch"), &["coupling.transfer=\"interpolation\""], &[]);
    let e = f(&s, "error.l2_relative");
    assert!(e > 1e-4 && e < 1e-2, "{e:e}");
}

// Requirement (issue 11, item 2, the dual-multiplier route; method.md §4):
// the dual multipliers μ_s = (d + 2) ψ_s − 1 (coupling.transfer = "dual")
// make M diagonal and keep the projection's accuracy, rates and coupled
// patch test, with fewer nonzeros; 1 = 2 ranks, and MUMPS as the oracle.
#[test]
fn the_dual_multipliers_keep_the_projections_error_and_patch_test_with_m_diagonal() {
    let (mut l2, mut nnz) = ([Vec::new(), Vec::new()], [0.0; 2]);
    for k in [2usize, 3] {
        for (i, t) in ["projection", "dual"].iter().enumerate() {
            let s = schur_aux_with_transfer(t, k, "dual");
            l2[i].push(f(&s, "error.l2"));
            nnz[i] = f(&s, "nnz");
        }
    }
    let hs = [1.0 / 16.0, 1.0 / 24.0];
    let (rp, rd) = (rate(&l2[0], &hs)[0], rate(&l2[1], &hs)[0]);
    println!("L² errors {l2:?}, rates {rp:.2} / {rd:.2}; nonzeros at k = 3 {nnz:?}");
    assert!((rp - rd).abs() < 0.05, "{rp} {rd}");
    assert!(l2[1].iter().zip(&l2[0]).all(|(d, p)| (d / p - 1.0).abs() < 0.02), "{l2:?}");
    assert!(nnz[1] < 0.9 * nnz[0], "{nnz:?}");
    // 1 = 2 ranks, and the direct solve as the oracle
    let sets = [
        "mesh.cells=[16,16,16]",
        "meshfree.spacing=0.0625",
        "coupling.layers=2",
        "coupling.transfer=\"dual\"",
        "solver.preset=\"schur_aux\"",
        "solver.rtol=1e-12",
    ];
    let (one, two, direct) = (out_dir("dual-one-rank"), out_dir("dual-two-ranks"), out_dir("dual-direct"));
    solve(1, "coupled_mms_3d", &one, &sets, &[]);
    solve(2, "coupled_mms_3d", &two, &sets, &[]);
    let oracle: Vec<&str> = sets.iter().copied().chain(["solver.preset=\"direct\""]).collect();
    solve(1, "coupled_mms_3d", &direct, &oracle, &[]);
    println!("dual: 1 vs 2 ranks {:e}, against MUMPS {:e}", compare(&two, &one, 1e-10), compare(&two, &direct, 1e-9));
    assert_eq!(summary(&two)["coupling"]["transfer"], "dual");
    // the coupled patch test holds (the projection's 2.7e-7 at the
    // solver's tolerance; interpolation's 2.3e-3)
    let s = solve(2, "coupled_patch_2d", &out_dir("dual-patch"), &["coupling.transfer=\"dual\""], &[]);
    let e = f(&s, "error.l2_relative");
    assert!(e < 1e-6, "{e:e}");
}

/// The relative difference of two runs' multipliers, as `femfree compare`
/// prints it (not judged there: README).
fn lambda_difference(a: &Path, b: &Path) -> f64 {
    let text = ok_run(1, &["compare", a.to_str().unwrap(), b.to_str().unwrap(), "--tol", "1"]);
    let line = text.lines().find(|l| l.starts_with("point/lambda: relative difference")).expect("compare prints λ's difference");
    line.split_whitespace().nth(3).unwrap().parse().unwrap()
}

// Requirement (issue 11, item 2, the dual-multiplier route; method.md §4):
// with M diagonal the constraint is eliminated, u_I = π u_II at Ξ's FE
// nodes, and the SPD system left, Tᵀ A T, is solved by CG + BoomerAMG (its
// preconditioner's matrix with π's small entries dropped): femfree's
// choice for coupled_mms_3d (the dual multipliers), no factorisation, a
// CG count flat in h, MUMPS's u and λ, 1 = 2 ranks. Dirichlet conditions
// on Ξ's nodes send femfree's choice to "schur_aux", and a scene that names
// "eliminate" there is refused. Measured on 2 ranks: 27, 30, 33 CG
// iterations at K = 1, 2, 3 (34 and 37 at K = 4 and 5).
/// The most CG iterations of the elimination on its coarsest level (27
/// measured in 3D, 28 in 2D): the count starts low, not only grows slowly.
const ELIMINATED_FIRST_AT_MOST: f64 = 40.0;

/// femfree's choice on each of the `levels` (overrides) of scene `name`:
/// the elimination with the dual multipliers, CG + BoomerAMG and no MUMPS
/// in `-ksp_view`, the saddle point's residual small; and the requirement
/// on the CG counts (issue 11, item 2: at most 30 % growth over the
/// refinements, from a low start). Gives the counts.
fn eliminated_counts(name: &str, tag: &str, levels: &[Vec<String>]) -> Vec<f64> {
    let mut its = Vec::new();
    for (k, sets) in levels.iter().enumerate() {
        let d = out_dir(&format!("{tag}-{k}"));
        let sc = scene(name);
        let mut args = vec!["run", sc.as_str(), "--out", d.to_str().unwrap(), "-ksp_view"];
        args.extend(sets.iter().flat_map(|s| ["--set", s.as_str()]));
        let text = ok_run(2, &args);
        assert!(text.contains("type: cg") && text.contains("type: hypre") && !text.to_lowercase().contains("mumps"), "{sets:?}:\n{text}");
        let s = summary(&d);
        assert_eq!((s["solver"].as_str(), s["coupling"]["transfer"].as_str()), (Some("eliminate"), Some("dual")), "{sets:?}");
        assert!(f(&s, "coupling.eliminated.saddle_residual") < 1e-8, "{sets:?}: {}", s["coupling"]["eliminated"]);
        its.push(f(&s, "iterations"));
    }
    println!("{tag}: CG iterations {its:?}");
    assert!(its.iter().all(|&i| i <= 1.3 * its[0]) && its[0] < ELIMINATED_FIRST_AT_MOST, "{its:?}");
    its
}

/// The elimination of scene `name` with the overrides `base`, at a tight
/// rtol on 1 and 2 ranks, against one MUMPS factorisation of the same
/// problem (the dual multipliers): u, λ recovered from Ξ's FE rows, and 1
/// = 2 ranks. Gives the 1-rank run's folder.
fn eliminated_matches_mumps(name: &str, tag: &str, base: &[&str]) -> PathBuf {
    let tight: Vec<&str> = base.iter().copied().chain(["solver.rtol=1e-12"]).collect();
    let (one, two, m) = (out_dir(&format!("{tag}-one")), out_dir(&format!("{tag}-two")), out_dir(&format!("{tag}-direct")));
    solve(1, name, &one, &tight, &[]);
    solve(2, name, &two, &tight, &[]);
    let oracle: Vec<&str> = base.iter().copied().chain(["coupling.transfer=\"dual\"", "solver.preset=\"direct\""]).collect();
    solve(2, name, &m, &oracle, &[]);
    let lambda = lambda_difference(&two, &m);
    println!("{tag}: vs MUMPS {:e} (λ {lambda:e}), 1 vs 2 ranks {:e}", compare(&two, &m, 1e-9), compare(&two, &one, 1e-10));
    assert!(lambda < 1e-8, "λ recovered from Ξ's FE rows: {lambda:e} from MUMPS's");
    one
}

#[test]
fn the_eliminated_constraint_gives_mumps_answer_in_a_cg_count_flat_in_h() {
    // 27, 30, 33 measured
    let levels: Vec<Vec<String>> = [1usize, 2, 3].map(|k| mms_3d_level(k).to_vec()).to_vec();
    eliminated_counts("coupled_mms_3d", "eliminate", &levels);
    // MUMPS's u and λ, 1 = 2 ranks, at a tight rtol
    let base = ["mesh.cells=[16,16,16]", "meshfree.spacing=0.0625", "coupling.layers=2"];
    let one = eliminated_matches_mumps("coupled_mms_3d", "eliminate", &base);
    let tight: Vec<&str> = base.iter().copied().chain(["solver.rtol=1e-12"]).collect();
    // the interpolating transfer is eliminated too
    let interp: Vec<&str> = base.iter().copied().chain(["coupling.transfer=\"interpolation\""]).collect();
    let s = solve(2, "coupled_mms_3d", &out_dir("eliminate-interpolation"), &interp, &[]);
    assert_eq!(s["solver"], "eliminate");
    assert!(f(&s, "coupling.eliminated.saddle_residual") < 1e-8, "{}", s["coupling"]["eliminated"]);
    // 4 ranks (oversubscribed), each with its part of Ξ
    let four = out_dir("eliminate-four");
    let s = solve(4, "coupled_mms_3d", &four, &tight, &[]);
    println!(
        "eliminate: 1 vs 4 ranks {:e}, multipliers per rank {}",
        compare(&four, &one, 1e-10),
        s["coupling"]["multiplier_nodes_per_rank"]
    );
    // the meshfree box on the Dirichlet face xmin: femfree's choice falls
    // back to "schur_aux"; named, "eliminate" is refused before assembly
    let face: Vec<&str> = base.iter().copied().chain(["meshfree.min=[0.0,0.25,0.25]"]).collect();
    let s = solve(2, "coupled_mms_3d", &out_dir("eliminate-face"), &face, &[]);
    assert_eq!((s["solver"].as_str(), s["coupling"]["transfer"].as_str()), (Some("schur_aux"), Some("dual")));
    assert!(s["solver_chosen"].as_str().is_some_and(|w| w.contains("Dirichlet")), "{}", s["solver_chosen"]);
    let bad = out_dir("eliminate-face-named");
    let sc = scene("coupled_mms_3d");
    let mut args = vec!["run", sc.as_str(), "--out", bad.to_str().unwrap()];
    args.extend(face.iter().flat_map(|s| ["--set", *s]));
    args.extend(["--set", "solver.preset=\"eliminate\"", "--set", "coupling.transfer=\"dual\""]);
    fails_cleanly(2, &args, &bad, &["solver.preset", "eliminate", "Dirichlet"]);
}

// Requirement (issue 11, item 2): in 2D too the outer count grows at most
// 30 % over three refinements, without a factorisation: the elimination,
// femfree's choice for a lattice no finer than the FE cells at dilatation
// 1.6, against MUMPS and 1 = 2 ranks; where Ξ is held, the factorisation.
#[test]
fn in_2d_the_eliminated_constraint_keeps_a_flat_cg_count_and_mumps_answer() {
    let level = |k: usize| {
        [
            format!("mesh.cells=[{},{}]", 16 * k, 8 * k),
            format!("meshfree.spacing={}", 0.125 / k as f64),
            "meshfree.dilatation=1.6".to_string(),
            "!solver".to_string(),
        ]
    };
    // 28, 30, 33, 34 measured
    let levels: Vec<Vec<String>> = [2usize, 4, 8, 16].map(|k| level(k).to_vec()).to_vec();
    eliminated_counts("coupled_mms_2d", "eliminate-2d", &levels);
    let sets = level(4);
    let base: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
    eliminated_matches_mumps("coupled_mms_2d", "eliminate-2d", &base);
    // the box on the Dirichlet face xmin: the factorisation after all
    let face: Vec<&str> = base.iter().copied().chain(["meshfree.min=[0.0,0.25]"]).collect();
    let s = solve(2, "coupled_mms_2d", &out_dir("eliminate-2d-face"), &face, &[]);
    assert_eq!((s["solver"].as_str(), s["coupling"]["transfer"].as_str()), (Some("direct"), Some("dual")));
    assert!(s["solver_chosen"].as_str().is_some_and(|w| w.contains("Dirichlet") && w.contains("2D")), "{}", s["solver_chosen"]);
}

#[test]
fn the_factorisation_free_schur_routes_match_mumps_and_stay_bounded_in_h() {
    // coupled_mms_3d (a lattice at dilatation 1.6) with the projection
    // gets "schur_aux": u by a symmetric SOR sweep on A_γ around P1 on the
    // full mesh by one BoomerAMG V-cycle, no MUMPS anywhere in the solver
    let (mut its, mut dirs) = (Vec::new(), Vec::new());
    let sets_of = |k: usize, spacing: f64| {
        [
            format!("mesh.cells=[{0},{0},{0}]", 8 * k),
            format!("meshfree.spacing={}", spacing / k as f64),
            format!("coupling.layers={k}"),
            "coupling.transfer=\"projection\"".into(),
        ]
    };
    for k in [1usize, 2, 3] {
        let sets = sets_of(k, 0.125);
        let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
        let d = out_dir(&format!("schur-aux-{k}"));
        let mut args = vec!["run".to_string(), scene("coupled_mms_3d"), "--out".into(), d.to_str().unwrap().into(), "-ksp_view".into()];
        for s in &sets {
            args.extend(["--set".to_string(), s.to_string()]);
        }
        let args: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
        let text = ok_run(2, &args);
        assert!(
            text.contains("type: mg")
                && text.contains("type: sor")
                && text.contains("type: hypre")
                && !text.to_lowercase().contains("mumps"),
            "k = {k}: u by two levels around BoomerAMG, no factorisation:\n{text}"
        );
        let s = summary(&d);
        assert_eq!(s["solver"], "schur_aux", "k = {k}");
        its.push(f(&s, "coupling.saddle.outer_iterations"));
        if k == 2 {
            let m = out_dir("schur-aux-direct");
            solve(2, "coupled_mms_3d", &m, &[&sets[..], &["solver.preset=\"direct\""]].concat(), &[]);
            for preset in ["schur_aux", "schur_amg"] {
                let p = format!("solver.preset=\"{preset}\"");
                let mine = out_dir(&format!("{preset}-k2"));
                solve(2, "coupled_mms_3d", &mine, &[&sets[..], &[p.as_str()]].concat(), &[]);
                println!("k = 2: {preset} vs MUMPS {:e}", compare(&mine, &m, 1e-8));
                // 1 = 2 ranks to 1e-10 at a tight rtol (at 1e-10 they differ by 1e-9)
                let tight = [&sets[..], &["solver.rtol=1e-12", p.as_str()]].concat();
                let (one, two) = (out_dir(&format!("{preset}-one-rank")), out_dir(&format!("{preset}-two-ranks")));
                solve(1, "coupled_mms_3d", &one, &tight, &[]);
                solve(2, "coupled_mms_3d", &two, &tight, &[]);
                println!("k = 2: {preset}, 1 vs 2 ranks {:e}", compare(&two, &one, 1e-10));
            }
        }
        dirs.push(d);
    }
    println!("schur_aux outer iterations {its:?}");
    // measured 64, 54, 56 (and 56, 62, 62 at k = 4, 5, 6): within 30 % over the sizes
    assert!(its.iter().all(|&i| i <= 1.3 * its[0]), "{its:?}");
    // particles off the FE nodes (spacing 1.13 h): the auxiliary space keeps
    // them apart from the nodes, one AMG cycle on A_γ does not (75 against 104)
    let off = sets_of(2, 0.125 * 70.0 / 62.0);
    let off: Vec<&str> = off.iter().map(|s| s.as_str()).collect();
    let count = |preset: &str| {
        let d = out_dir(&format!("off-nodes-{preset}"));
        f(
            &solve(2, "coupled_mms_3d", &d, &[&off[..], &[&format!("solver.preset=\"{preset}\"")]].concat(), &[]),
            "coupling.saddle.outer_iterations",
        )
    };
    let (aux, amg) = (count("schur_aux"), count("schur_amg"));
    println!("off the nodes: schur_aux {aux}, schur_amg {amg} outer iterations");
    assert!(aux < 0.85 * amg, "{aux} against {amg}");
    // the box half a cell off the node planes (as coupled_large_3d's): the
    // particles on its faces sit in cells the faces cut, and P finds them
    // among the cells around the box
    let cut = [&off[..], &["meshfree.min=[0.28125,0.28125,0.28125]", "meshfree.max=[0.71875,0.71875,0.71875]"]].concat();
    let (a, m) = (out_dir("cut-box-aux"), out_dir("cut-box-direct"));
    solve(2, "coupled_mms_3d", &a, &cut, &[]);
    solve(2, "coupled_mms_3d", &m, &[&cut[..], &["solver.preset=\"direct\""]].concat(), &[]);
    println!("box off the node planes: schur_aux vs MUMPS {:e}", compare(&a, &m, 1e-7));
    // as many particles as the core has nodes of its own (27 on 16³ with a
    // band of 2 layers): P is square, and PCMG, which restricts by P or Pᵀ
    // as the sizes say, is given Pᵀ (without it: no convergence in 1000 on
    // 1 rank, a PETSc size error on 2)
    let square = ["mesh.cells=[16,16,16]", "meshfree.spacing=0.25", "coupling.layers=2", "coupling.transfer=\"projection\""];
    let (m, one, two) = (out_dir("square-p-direct"), out_dir("square-p-one"), out_dir("square-p-two"));
    solve(1, "coupled_mms_3d", &m, &[&square[..], &["solver.preset=\"direct\""]].concat(), &[]);
    let s = solve(1, "coupled_mms_3d", &one, &[&square[..], &["solver.rtol=1e-12"]].concat(), &[]);
    assert_eq!((s["solver"].as_str(), s["particles"].as_f64()), (Some("schur_aux"), Some(27.0)), "{s}");
    solve(2, "coupled_mms_3d", &two, &[&square[..], &["solver.rtol=1e-12"]].concat(), &[]);
    println!("square P: schur_aux vs MUMPS {:e}, 1 vs 2 ranks {:e}", compare(&one, &m, 1e-8), compare(&two, &one, 1e-10));
    // particles finer than the FE cells (12³ cells, δ = 0.6h, 2 layers):
    // femfree chooses "schur_patch", the auxiliary space with SOR and a
    // block smoother (femfree's sweep, a shell PC: each FE node of Ξ with
    // the particles near it, a dense factor each) around it; no MUMPS,
    // MUMPS's answer (at a tight rtol: at the default the particles differ
    // by 5e-8), 1 = 2 ranks, a tenth of "schur_aux"'s outer iterations (27
    // against 448 measured; 40 before Ξ's outer nodes took patches of
    // aux::OUTER_RADIUS), and PCASM's
    // multiplicative sweep on the same patches (by options), which the
    // shell is written to equal
    let fine = ["mesh.cells=[12,12,12]", "meshfree.spacing=0.05", "coupling.layers=2"];
    let d = out_dir("patch");
    let mut args = vec!["run".to_string(), scene("coupled_mms_3d"), "--out".into(), d.to_str().unwrap().into(), "-ksp_view".into()];
    for s in &fine {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    let text = ok_run(2, &args.iter().map(|s| s.as_str()).collect::<Vec<_>>());
    assert!(
        ["type: mg", "type: composite", "type: shell", "patches", "type: sor", "type: hypre"].iter().all(|t| text.contains(t))
            && !text.to_lowercase().contains("mumps"),
        "the patch smoother around the auxiliary space, no MUMPS:\n{text}"
    );
    let s = summary(&d);
    assert_eq!(s["solver"], "schur_patch");
    let patch = f(&s, "coupling.saddle.outer_iterations");
    let asm = [
        "-fieldsplit_u_mg_levels_pc_composite_pcs",
        "sor,asm",
        "-fieldsplit_u_mg_levels_sub_1_pc_asm_local_type",
        "multiplicative",
        "-fieldsplit_u_mg_levels_sub_1_sub_ksp_type",
        "preonly",
        "-fieldsplit_u_mg_levels_sub_1_sub_pc_type",
        "lu",
    ];
    let (sh, pa) = (out_dir("patch-shell"), out_dir("patch-pcasm"));
    let tight12 = [&fine[..], &["solver.rtol=1e-12"]].concat();
    let s_sh = solve(2, "coupled_mms_3d", &sh, &tight12, &[]);
    let s_pa = solve(2, "coupled_mms_3d", &pa, &tight12, &asm);
    let (i_sh, i_pa) = (f(&s_sh, "coupling.saddle.outer_iterations"), f(&s_pa, "coupling.saddle.outer_iterations"));
    println!("the sweep against PCASM's: {i_sh} and {i_pa} outer iterations, {:e} apart", compare(&sh, &pa, 1e-10));
    // (the same corrections in the same order; a Cholesky factor against
    // PCASM's sparse LU may move the count by one at this rtol)
    assert!((i_sh - i_pa).abs() <= 1.0, "{i_sh} against {i_pa}");
    let m = out_dir("patch-direct");
    solve(2, "coupled_mms_3d", &m, &[&fine[..], &["solver.preset=\"direct\""]].concat(), &[]);
    let a = out_dir("patch-aux");
    let aux = f(
        &solve(2, "coupled_mms_3d", &a, &[&fine[..], &["solver.preset=\"schur_aux\""]].concat(), &[]),
        "coupling.saddle.outer_iterations",
    );
    // (1 = 2 ranks to 1e-10 at rtol 1e-14: at 1e-12 the particles differ by
    // 1.5e-9, the patches being swept one after the other on one rank and
    // on both ranks at once on two)
    let tight = [&fine[..], &["solver.rtol=1e-14"]].concat();
    let (one, two) = (out_dir("patch-one-rank"), out_dir("patch-two-ranks"));
    solve(1, "coupled_mms_3d", &one, &tight, &[]);
    solve(2, "coupled_mms_3d", &two, &tight, &[]);
    println!(
        "δ = 0.6h: schur_patch {patch} outer iterations against schur_aux's {aux}; vs MUMPS {:e}, 1 vs 2 ranks {:e}",
        compare(&two, &m, 1e-8),
        compare(&two, &one, 1e-10)
    );
    assert!(patch < 0.2 * aux, "{patch} against {aux}");
    // femfree keeps MUMPS on the meshfree block where AMG is measured to fail
    let sc = scene("coupled_mms_3d");
    for (set, why) in [
        ("meshfree.particles=\"clustered\"", "not a lattice"),
        ("meshfree.E=1.0", "more than 100 times apart"),
        ("meshfree.spacing=0.0625", "finer than 0.52 of an FE cell"),
    ] {
        let text = ok_run(1, &["check", &sc, "--set", set]);
        assert!(text.contains("solver     schur (") && text.contains(why), "{set}:\n{text}");
    }
    let text = ok_run(1, &["check", &sc, "--set", "solver.preset=\"schur\""]);
    assert!(text.contains("solver     schur (rtol") && !text.contains("chosen"), "a named preset wins:\n{text}");
}

// Requirement (issue 11, item 2): wide supports and cracks in 3D are
// solved without a factorisation: femfree chooses "schur_patch", whose
// patches then cover the meshfree core too (each core node with its
// particles); MUMPS's answer, 1 = 2 ranks, and the core's patches take
// crack_block_3d (dilatation 2.2) from 189 to 97 outer iterations (measured
// on 2 ranks at rtol 1e-12 with the multiplicative smoother; 120 to 81 with
// the symmetric one)
#[test]
fn a_cracked_block_with_wide_supports_is_solved_without_a_factorisation() {
    let d = out_dir("crack-block-patch");
    let args =
        ["run", &scene("crack_block_3d"), "--out", d.to_str().unwrap(), "--set", "!solver", "--set", "solver.rtol=1e-12", "-ksp_view"];
    let text = ok_run(2, &args);
    assert!(
        ["type: mg", "type: composite", "type: shell", "type: hypre"].iter().all(|t| text.contains(t))
            && !text.to_lowercase().contains("mumps"),
        "the patch smoother around the auxiliary space, no MUMPS:\n{text}"
    );
    let s = summary(&d);
    assert_eq!(s["solver"], "schur_patch");
    assert!(s["solver_chosen"].as_str().is_some_and(|w| w.contains("dilatation")), "{s}");
    let its = f(&s, "coupling.saddle.outer_iterations");
    let (m, one) = (out_dir("crack-block-direct"), out_dir("crack-block-patch-one"));
    solve(2, "crack_block_3d", &m, &["solver.preset=\"direct\""], &[]);
    solve(1, "crack_block_3d", &one, &["!solver", "solver.rtol=1e-12"], &[]);
    println!(
        "crack_block_3d, schur_patch: {its} outer iterations; vs MUMPS {:e}, 1 vs 2 ranks {:e}",
        compare(&d, &m, 1e-8),
        compare(&d, &one, 1e-9)
    );
    assert!(its < 130.0, "{its}: the core's patches missing? (189 at rtol 1e-12 without them, 97 with)");
}

// Requirement (issue 11, item 2): a meshfree region of its own E (within
// 100 times the FE side's) is solved without a factorisation, the
// auxiliary space taking each side's E on Ξ; MUMPS's answer, 1 = 2 ranks.
// Measured at rtol 1e-12 on 2 ranks: E/100 and 100 E take "schur_aux" 149
// and 81 outer iterations (148 and 164 when the auxiliary space sees one E)
#[test]
fn a_meshfree_region_of_its_own_stiffness_is_solved_without_a_factorisation() {
    let base = ["mesh.cells=[16,16,16]", "meshfree.spacing=0.0625", "coupling.layers=2", "coupling.transfer=\"projection\""];
    for (e, bound) in [("meshfree.E=10.0", 200.0), ("meshfree.E=100000.0", 120.0)] {
        let sets: Vec<&str> = base.iter().copied().chain([e]).collect();
        let tight: Vec<&str> = sets.iter().copied().chain(["solver.rtol=1e-12"]).collect();
        let (d, m, one) = (out_dir(&format!("mfe-{e}")), out_dir(&format!("mfe-{e}-direct")), out_dir(&format!("mfe-{e}-one")));
        let s = solve(2, "coupled_mms_3d", &d, &tight, &[]);
        assert_eq!(s["solver"], "schur_aux", "{e}");
        let its = f(&s, "coupling.saddle.outer_iterations");
        solve(2, "coupled_mms_3d", &m, &[&sets[..], &["solver.preset=\"direct\""]].concat(), &[]);
        solve(1, "coupled_mms_3d", &one, &tight, &[]);
        println!("{e}: schur_aux {its} outer iterations; vs MUMPS {:e}, 1 vs 2 ranks {:e}", compare(&d, &m, 1e-8), compare(&d, &one, 1e-9));
        // (E/100: the same count with one E in the auxiliary space; 100 E:
        // 164 then)
        assert!(its < bound, "{e}: {its} outer iterations (149 and 81 measured)");
    }
}

// Requirement (issue 11, item 2): a coupled 3D body on soft springs alone
// is solved without a factorisation: the auxiliary space holds the springs
// and, as they alone hold its rigid modes, BoomerAMG interpolates those
// modes; MUMPS's answer, 1 = 2 ranks. Measured at rtol 1e-12 on 2 ranks:
// coupled_mms_3d 94 outer iterations (270 without the modes), the cracked
// block 99 (193 without them; 125 by "schur", which femfree chose before;
// 84 and 167 with the symmetric smoother of "schur_patch")
#[test]
fn a_coupled_body_on_soft_springs_is_solved_without_a_factorisation() {
    let springs = "spring=[{boundary=\"zmin\", stiffness=50.0},{boundary=\"xmin\", stiffness=50.0}]";
    let mms = [
        "mesh.cells=[16,16,16]",
        "meshfree.spacing=0.0625",
        "coupling.layers=2",
        "coupling.transfer=\"projection\"",
        "!dirichlet",
        springs,
    ];
    let crack = ["!solver", "!dirichlet", springs];
    for (name, sets, preset, bound) in
        [("coupled_mms_3d", &mms[..], "schur_aux", 150.0), ("crack_block_3d", &crack[..], "schur_patch", 130.0)]
    {
        let d = out_dir(&format!("springs-{name}"));
        let tight: Vec<&str> = sets.iter().copied().chain(["solver.rtol=1e-12"]).collect();
        let mut args = vec!["run".to_string(), scene(name), "--out".into(), d.to_str().unwrap().into()];
        args.extend(tight.iter().flat_map(|s| ["--set".to_string(), s.to_string()]));
        args.push("-ksp_view".into());
        let text = ok_run(2, &args.iter().map(String::as_str).collect::<Vec<_>>());
        assert!(text.contains("type: mg") && text.contains("type: hypre") && !text.to_lowercase().contains("mumps"), "{name}:\n{text}");
        let s = summary(&d);
        assert_eq!(s["solver"], preset, "{name}");
        let its = f(&s, "coupling.saddle.outer_iterations");
        let (m, one) = (out_dir(&format!("springs-{name}-direct")), out_dir(&format!("springs-{name}-one")));
        let direct: Vec<&str> = sets.iter().copied().chain(["solver.preset=\"direct\""]).collect();
        solve(2, name, &m, &direct, &[]);
        solve(1, name, &one, &tight, &[]);
        println!(
            "{name} on springs, {preset}: {its} outer iterations; vs MUMPS {:e}, 1 vs 2 ranks {:e}",
            compare(&d, &m, 1e-8),
            compare(&d, &one, 1e-9)
        );
        assert!(its < bound, "{name}: {its} outer iterations: the rigid modes missing from the auxiliary space?");
    }
}

// Requirement (issue 11, item 2): in 2D the factorisation-free route that
// femfree chooses above 75 000 particles ("schur_patch") converges in an
// outer count flat in h (35 to 42 from K = 2 to 48 measured: README "Large coupled runs, nineteenth part"), with no MUMPS in
// it, to MUMPS's answer, and 1 = 2 ranks. The series at two sizes a test
// can afford (below the threshold, where femfree would not choose it), and
// a cracked plate.
#[test]
fn a_2d_coupled_scene_is_solved_without_a_factorisation_in_a_count_flat_in_h() {
    let mut counts = Vec::new();
    for k in [4, 8] {
        let sets = [
            format!("mesh.cells=[{},{}]", 16 * k, 8 * k),
            format!("meshfree.spacing={}", 0.0625 / k as f64),
            "coupling.layers=2".into(),
            "solver.rtol=1e-12".into(),
            "solver.preset=\"schur_patch\"".into(),
        ];
        let sets: Vec<&str> = sets.iter().map(String::as_str).collect();
        let d = out_dir(&format!("patch-2d-{k}"));
        let sc = scene("coupled_mms_2d");
        let mut args = vec!["run", sc.as_str(), "--out", d.to_str().unwrap()];
        args.extend(sets.iter().flat_map(|s| ["--set", s]));
        args.push("-ksp_view");
        let text = ok_run(2, &args);
        assert!(text.contains("type: mg") && text.contains("type: hypre") && !text.to_lowercase().contains("mumps"), "K = {k}:\n{text}");
        let its = f(&summary(&d), "coupling.saddle.outer_iterations");
        let (m, one) = (out_dir(&format!("patch-2d-{k}-direct")), out_dir(&format!("patch-2d-{k}-one")));
        let direct: Vec<&str> = sets[..3].iter().copied().chain(["solver.preset=\"direct\""]).collect();
        solve(2, "coupled_mms_2d", &m, &direct, &[]);
        solve(1, "coupled_mms_2d", &one, &sets, &[]);
        println!(
            "coupled_mms_2d K = {k}: {its} outer iterations; vs MUMPS {:e}, 1 vs 2 ranks {:e}",
            compare(&d, &m, 1e-8),
            compare(&d, &one, 1e-9)
        );
        counts.push(its);
    }
    // (47 and 51 measured at this rtol)
    assert!(counts[0] < 60.0 && counts[1] <= 1.15 * counts[0], "outer counts {counts:?}: not flat in h");
    // a crack: the same K_I as MUMPS's
    let (a, b) = (out_dir("patch-2d-crack"), out_dir("patch-2d-crack-direct"));
    let sa = solve(2, "crack_edge_tension_2d", &a, &["solver.preset=\"schur_patch\"", "solver.rtol=1e-12"], &[]);
    let sb = solve(2, "crack_edge_tension_2d", &b, &[], &[]);
    assert_eq!(sb["solver"], "direct");
    let k = |s: &Value| f(&s["fracture"]["tips"][0], "K_I");
    assert!((k(&sa) - k(&sb)).abs() < 1e-8 * k(&sb).abs(), "K_I {:e} against MUMPS's {:e}", k(&sa), k(&sb));
}

// requirement (issue 11, item 2): a zone of another material across Ξ
// no longer defeats the factorisation-free routes: γ and the Schur
// preconditioner follow E at each band node (a zone of E/10 across
// crack_block_3d: 157 → 79 outer iterations, of E/100 647 → 91; README
// "Large coupled runs, twenty-first part"). femfree chooses the route of
// the scene without the zone, and the answer is MUMPS's.
#[test]
fn a_zone_across_the_band_is_solved_without_a_factorisation() {
    let zone = "material.zone=[{min=[0.0,0.0,0.0], max=[0.5,1.0,1.0], E=100.0}]";
    let (a, m) = (out_dir("zone-patch"), out_dir("zone-direct"));
    let sa = solve(2, "crack_block_3d", &a, &["!solver", zone, "solver.rtol=1e-12"], &[]);
    let sm = solve(2, "crack_block_3d", &m, &[zone, "solver.rtol=1e-12"], &[]);
    assert_eq!((sa["solver"].as_str(), sm["solver"].as_str()), (Some("schur_patch"), Some("schur")));
    let its = f(&sa, "coupling.saddle.outer_iterations");
    println!("crack_block_3d with a zone of E/10 across Ξ: {its} outer iterations; vs MUMPS {:e}", compare(&a, &m, 1e-8));
    assert!(its < 120.0, "{its} outer iterations");
}

// requirement (issue 11, item 2): a 3D all-meshfree scene that names no
// preset is solved without a factorisation ("aux": P1 on the background
// cells by BoomerAMG around SOR), to MUMPS's answer, 1 = 2 ranks, in a
// count flat in h at the default dilatation (242, 240, 250 at 1/12, 1/16,
// 1/20 measured: README "Large coupled runs, twentieth part"); a crack
// inside the cloud does not defeat it.
#[test]
fn a_3d_all_meshfree_scene_is_solved_without_a_factorisation_in_a_count_flat_in_h() {
    let (a, one, m) = (out_dir("mf-aux-2"), out_dir("mf-aux-1"), out_dir("mf-aux-direct"));
    let sets = ["!solver", "solver.rtol=1e-13"];
    let sa = solve(2, "mf_cube_3d", &a, &sets, &["-ksp_view"]);
    assert_eq!(sa["solver"], "aux", "chosen by femfree");
    assert!(sa["solver_chosen"].as_str().unwrap().contains("3D all-meshfree"));
    assert_eq!((sa["ksp_type"].as_str(), sa["pc_type"].as_str()), (Some("gmres"), Some("mg")));
    solve(1, "mf_cube_3d", &one, &sets, &[]);
    solve(2, "mf_cube_3d", &m, &[], &[]);
    println!("mf_cube_3d by \"aux\": 1 vs 2 ranks {:e}, vs MUMPS {:e}", compare(&a, &one, 1e-10), compare(&a, &m, 1e-10));
    let mut counts = Vec::new();
    for n in [12, 16] {
        let d = out_dir(&format!("mf-aux-{n}"));
        let sc = scene("mf_cube_3d");
        let spacing = format!("meshfree.spacing={}", 1.0 / n as f64);
        let args = [
            "run",
            sc.as_str(),
            "--out",
            d.to_str().unwrap(),
            "--set",
            "!solver",
            "--set",
            &spacing,
            "--set",
            "meshfree.dilatation=2.5",
            "-ksp_view",
        ];
        let text = ok_run(2, &args);
        assert!(text.contains("type: mg") && text.contains("type: hypre") && !text.to_lowercase().contains("mumps"), "1/{n}:\n{text}");
        counts.push(f(&summary(&d), "iterations"));
    }
    println!("mf_cube_3d at dilatation 2.5, 1/12 and 1/16: {counts:?} iterations");
    assert!(counts[0] < 300.0 && counts[1] <= 1.15 * counts[0], "counts {counts:?}: not flat in h");
    // a crack front inside the cloud: the same K as MUMPS's
    let (c, cm) = (out_dir("mf-aux-crack"), out_dir("mf-aux-crack-direct"));
    let sc = solve(2, "mf_crack_front_3d", &c, &["solver.preset=\"aux\"", "solver.rtol=1e-12"], &[]);
    let sm = solve(2, "mf_crack_front_3d", &cm, &[], &[]);
    assert_eq!(sm["solver"], "direct");
    for key in ["K_I", "K_II", "K_III"] {
        let k = |s: &Value| f(&s["fracture"]["tips"][0], key);
        assert!((k(&sc) - k(&sm)).abs() < 1e-8 * k(&sm).abs(), "{key} {:e} against MUMPS's {:e}", k(&sc), k(&sm));
    }
}

#[test]
fn coupled_cracks_open_and_a_rank_may_own_no_overlap() {
    // edge crack: the faces open behind the tip, not ahead of it; 1 vs 2 ranks
    let a = out_dir("crack-plate-1");
    let b = out_dir("crack-plate-2");
    let sa = solve(1, "crack_plate_2d", &a, &["solver.rtol=1e-13"], &[]);
    let sb = solve(2, "crack_plate_2d", &b, &["solver.rtol=1e-13"], &[]);
    compare(&a, &b, 1e-9);
    let uy = |s: &Value, k: usize| s["probes"][k]["displacement"][1].as_f64().unwrap();
    let (behind, ahead) = (uy(&sa, 0) - uy(&sa, 1), uy(&sa, 2) - uy(&sa, 3));
    println!("crack_plate_2d: opening behind the tip {behind:e}, ahead {ahead:e}");
    assert!(behind > 20.0 * ahead.abs() && behind > 0.0, "{behind:e} {ahead:e}");
    assert!((uy(&sa, 0) - uy(&sb, 0)).abs() < 1e-9 * uy(&sa, 0).abs());
    // the exact mode-I field: coupled, and all-meshfree (its crack mouth lies
    // on the boundary, where Nitsche holds the exact data: rays along the
    // boundary through the mouth must be blocked)
    let m = out_dir("mode-i");
    let s = solve(2, "crack_mode_i_2d", &m, &[], &[]);
    let mm = out_dir("mode-i-mf");
    let sets = [
        "meshfree.min=[-1.0,-1.0]",
        "meshfree.max=[1.0,1.0]",
        "meshfree.spacing=0.04878048780487805",
        "solver.preset=\"direct\"",
        "!mesh",
        "!coupling",
    ];
    let smf = solve(2, "crack_mode_i_2d", &mm, &sets, &[]);
    let (ec, em) = (f(&s, "error.l2_relative"), f(&smf, "error.l2_relative"));
    println!("mode I: relative L2 error coupled {ec:e}, all-meshfree {em:e}");
    assert!(ec < 2e-2 && em < 1.5e-2, "{ec:e} {em:e}");
    // guard of today's figures: the stored table, to 1e-6 relative (the
    // "l2" and "h1" entries hold the coupled and the all-meshfree run)
    let mut table = serde_json::Map::new();
    for (k, v) in [("coupled", &s), ("meshfree", &smf)] {
        table.insert(format!("crack_mode_i_2d {k}"), serde_json::json!({ "l2": [f(v, "error.l2")], "h1": [f(v, "error.h1")] }));
    }
    against_reference(&Path::new(ROOT).join("tests/reference/crack_mode_i.json"), table);
    // a long plate with the meshfree box at one end, FE and particles
    // partitioned apart: on 2 ranks one rank owns no multiplier node; the
    // answer is the same as on 1 rank
    let sets = ["mesh.max=[6.0,1.0]", "mesh.cells=[48,8]", "coupling.partition=\"separate\""];
    let c = out_dir("no-overlap-1");
    let d = out_dir("no-overlap-2");
    solve(1, "coupled_mms_2d", &c, &[&sets[..], &["solver.rtol=1e-13"]].concat(), &[]);
    let s = solve(2, "coupled_mms_2d", &d, &[&sets[..], &["solver.rtol=1e-13"]].concat(), &[]);
    let per_rank: Vec<f64> = s["coupling"]["multiplier_nodes_per_rank"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    println!("multiplier nodes per rank: {per_rank:?}");
    assert!(per_rank.contains(&0.0), "{per_rank:?}");
    compare(&c, &d, 1e-9);
    // the default joint partition (one graph, FE and meshfree work balanced
    // each) spreads Ξ over both ranks, with the same answer
    let j = out_dir("no-overlap-joint");
    let joint = [&sets[..2], &["solver.rtol=1e-13", "coupling.partition=\"joint\""]].concat();
    let s = solve(2, "coupled_mms_2d", &j, &joint, &[]);
    assert_eq!(s["coupling"]["partition"], "joint");
    let per_rank: Vec<f64> = s["coupling"]["multiplier_nodes_per_rank"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    println!("joint partition, multiplier nodes per rank: {per_rank:?}");
    assert!(per_rank.iter().all(|&n| n > 0.0), "{per_rank:?}");
    compare(&c, &j, 1e-9);
}

/// A CSV table (csv crate): its header and its rows.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let head = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r.records().map(|x| x.unwrap().iter().map(String::from).collect()).collect();
    (head, rows)
}

/// A shipped study file with fewer levels (`from` → `to`), written into
/// `out` with its scene paths made absolute.
fn small_study(out: &Path, name: &str, from: &str, to: &str) -> PathBuf {
    std::fs::create_dir_all(out).unwrap();
    let shipped = std::fs::read_to_string(format!("{ROOT}/configs/studies/{name}.toml")).unwrap();
    let small = shipped.replace(from, to).replace("\"../", &format!("\"{ROOT}/configs/"));
    assert!(shipped.contains(from), "the shipped study has {from}");
    let file = out.join(format!("{name}.toml"));
    std::fs::write(&file, small).unwrap();
    file
}

#[test]
fn a_convergence_study_writes_its_table_report_and_plots_and_resumes() {
    let out = out_dir("study-convergence");
    // the shipped study at two levels
    let file = small_study(&out, "convergence_coupled_2d", "levels = [1, 2, 4, 8]", "levels = [1, 2]");
    let dir = out.join("result");
    let args = ["study", "convergence", file.to_str().unwrap(), "--out", dir.to_str().unwrap()];
    let text = ok_run(2, &args);
    assert!(text.contains("ETA"), "progress with an ETA on rank 0:\n{text}");
    let (head, rows) = read_csv(&dir.join("results.csv"));
    assert_eq!(rows.len(), 6, "one row per run: {rows:?}");
    for c in [
        "series",
        "level",
        "set",
        "dofs",
        "iterations",
        "l2_rel",
        "h1_rel",
        "l2_mf_rel",
        "t_assemble",
        "t_solve",
        "t_total",
        "status",
        "pareto",
    ] {
        assert!(head.iter().any(|h| h == c), "column {c} in {head:?}");
    }
    let col = |row: &Vec<String>, name: &str| -> String { row[head.iter().position(|h| h == name).unwrap()].clone() };
    for row in &rows {
        assert_eq!(col(row, "status"), "ok", "{row:?}");
    }
    // error falls at rate ≈ 2 in every series; the coupled error lies between
    let err = |s: &str| -> Vec<f64> { rows.iter().filter(|r| col(r, "series") == s).map(|r| col(r, "l2_rel").parse().unwrap()).collect() };
    for s in ["coupled", "all-FE", "all-meshfree"] {
        let e = err(s);
        let rate = (e[0] / e[1]).log2();
        println!("{s}: L2 {e:?}, rate {rate:.2}");
        assert!(rate > 1.6, "{s}: {e:?}");
    }
    assert!(err("all-meshfree")[1] < err("coupled")[1] && err("coupled")[1] < err("all-FE")[1], "meshfree < coupled < FE");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("★") && report.contains("Observed L² rates") && report.contains("cheapest run"), "{report}");
    for p in ["error_vs_dofs.svg", "error_vs_time.svg"] {
        let svg = std::fs::read_to_string(dir.join(p)).unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("polyline") && svg.trim_end().ends_with("</svg>"), "{p}");
        let png = std::fs::read(dir.join(p).with_extension("png")).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{p}: the PNG copy");
    }
    // again: every run is found finished and not redone
    let t = Instant::now();
    ok_run(2, &args);
    let (_, rows2) = read_csv(&dir.join("results.csv"));
    assert!(rows2.iter().all(|r| col(r, "status") == "resumed"), "{rows2:?}");
    println!("resumed study in {:?}", t.elapsed());
    // a broken expression is a clear error before any solve
    let bad = out.join("bad.toml");
    std::fs::write(&bad, std::fs::read_to_string(&file).unwrap().replace("{16*k}", "{16*x}")).unwrap();
    let bad_out = out.join("bad-result");
    fails_cleanly(
        2,
        &["study", "convergence", bad.to_str().unwrap(), "--out", bad_out.to_str().unwrap()],
        &bad_out,
        &["`16*x`", "the only variable is k"],
    );
}

#[test]
fn condition_estimates_grow_like_h_squared_for_k_and_stay_flat_for_the_schur_complement() {
    let out = out_dir("study-conditioning");
    let file = small_study(&out, "conditioning_2d", "levels = [1, 2, 4, 8]", "levels = [1, 2, 4]");
    let dir = out.join("result");
    ok_run(2, &["study", "convergence", file.to_str().unwrap(), "--out", dir.to_str().unwrap(), "--quiet"]);
    let (head, rows) = read_csv(&dir.join("results.csv"));
    let at = |name: &str| head.iter().position(|h| h == name).unwrap();
    assert_eq!(rows.len(), 4 * 3, "{rows:?}");
    let kappa = |series: &str| -> Vec<f64> {
        rows.iter().filter(|r| r[0].starts_with(series)).map(|r| r[at("condition")].parse::<f64>().unwrap()).collect()
    };
    let (k_none, k_amg, s_exact) = (kappa("K, CG, no"), kappa("K, CG + Boomer"), kappa("saddle, u exact"));
    println!("κ(K) {k_none:?}, κ(AMG K) {k_amg:?}, κ(P⁻¹S) {s_exact:?}");
    // K: ×4 per halving of h (h⁻²); AMG: bounded; P⁻¹S with u exact: flat near 1
    assert!(k_none.windows(2).all(|w| w[1] / w[0] > 3.2 && w[1] / w[0] < 4.5), "{k_none:?}");
    assert!(k_amg.iter().all(|&k| k > 1.0 && k < 30.0), "{k_amg:?}");
    assert!(s_exact.iter().all(|&k| (1.0..1.5).contains(&k)), "{s_exact:?}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("Condition estimates") && report.contains("κ est."), "{report}");
    assert!(std::fs::read(dir.join("condition_vs_dofs.png")).unwrap().starts_with(b"\x89PNG"));
}

#[test]
fn the_inf_sup_constant_is_flat_in_h_and_delta_and_the_l2_norm_is_not() {
    let out = out_dir("study-infsup");
    let file = small_study(&out, "infsup", "levels = [1, 2, 3, 4]", "levels = [1, 2, 3]");
    let dir = out.join("result");
    let args = ["study", "infsup", file.to_str().unwrap(), "--out", dir.to_str().unwrap()];
    ok_run(2, &args);
    let (head, rows) = read_csv(&dir.join("results.csv"));
    assert_eq!(rows.len(), 4 * 3, "{rows:?}");
    let at = |name: &str| head.iter().position(|h| h == name).unwrap();
    let num = |r: &Vec<String>, n: &str| r[at(n)].parse::<f64>().unwrap();
    let betas: Vec<f64> = rows.iter().map(|r| num(r, "beta")).collect();
    let (lo, hi) = (betas.iter().copied().fold(f64::INFINITY, f64::min), betas.iter().copied().fold(0.0, f64::max));
    println!("paper β over h and δ/h ∈ [1/4, 2]: {lo:.4} … {hi:.4}");
    // the theorem: bounded below, independent of h and of δ/h
    assert!(lo > 0.6 && hi / lo < 1.1, "{betas:?}");
    // the L² norm of λ: β ∝ h in every series
    for s in 0..4 {
        let r = &rows[3 * s..3 * s + 3];
        let (b0, b2) = (num(&r[0], "beta_l2"), num(&r[2], "beta_l2"));
        let (h0, h2) = (num(&r[0], "h"), num(&r[2], "h"));
        let slope = (b0 / b2).ln() / (h0 / h2).ln();
        println!("{}: L² β slope {slope:.2}", r[0][0]);
        assert!(slope > 0.85, "{slope}");
        assert!(r.iter().all(|x| x[at("status")] == "ok"));
    }
    // multipliers from the finer side: more of them than FE nodes in Ξ
    // (δ < h), and the FE half alone cannot carry them (β = 0); the paper's
    // multipliers it carries with β bounded below
    for r in &rows {
        assert!(num(r, "beta_fe_half") > 0.45, "{r:?}");
        if num(r, "delta_over_h") < 0.5 {
            assert!(num(r, "n_lm_mf") > num(r, "n_lm") && num(r, "beta_meshfree_fe_half") < 1e-6, "{r:?}");
        }
        // κ of the Schur complement in the paper's norm stays small
        assert!(num(r, "kappa") > 1.0 && num(r, "kappa") < 10.0, "{r:?}");
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains("Slopes of log β"), "{report}");
    assert!(std::fs::read_to_string(dir.join("beta_vs_h.svg")).unwrap().contains("polyline"));
    let png = std::fs::read(dir.join("beta_vs_h.png")).unwrap();
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 10_000, "{} bytes", png.len());
    // Lanczos (sparse factors) gives the dense test's β and κ
    let lz = out.join("lanczos.toml");
    std::fs::write(&lz, std::fs::read_to_string(&file).unwrap().replace("levels = [1, 2, 3]", "levels = [2]\nmethod = \"lanczos\""))
        .unwrap();
    let lz_dir = out.join("lanczos");
    ok_run(1, &["study", "infsup", lz.to_str().unwrap(), "--out", lz_dir.to_str().unwrap(), "--quiet"]);
    let (_, lrows) = read_csv(&lz_dir.join("results.csv"));
    assert_eq!(lrows.len(), 4, "{lrows:?}");
    for (s, l) in lrows.iter().enumerate() {
        let d = &rows[3 * s + 1];
        assert_eq!(l[at("method")], "lanczos");
        assert_eq!(d[at("method")], "dense");
        for f in ["beta", "kappa", "beta_l2", "beta_collocation", "beta_fe_half"] {
            let (a, b) = (num(l, f), num(d, f));
            assert!((a - b).abs() <= 1e-6 * b.abs(), "{f}: Lanczos {a} against dense {b}");
        }
    }
    // again: every test reused
    ok_run(2, &args);
    let (_, rows2) = read_csv(&dir.join("results.csv"));
    assert!(rows2.iter().all(|r| r[at("status")] == "resumed"), "{rows2:?}");
}

#[test]
fn the_hard_cases_stay_stable_or_fail_clearly() {
    let out = out_dir("study-hardcases");
    let file = format!("{ROOT}/configs/studies/hardcases.toml");
    let text = ok_run(2, &["study", "hardcases", &file, "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(text.contains("wrote"), "{text}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let n = std::fs::read_to_string(&file).unwrap().matches("[[case]]").count();
    // requirement: every case of the study file passes (the count is the file's)
    assert!(report.contains(&format!("{n} of {n} cases pass")), "{report}");
    assert_eq!(read_csv(&out.join("results.csv")).1.len(), n, "one result row per case");
    println!("{report}");
    // a case whose expectation is not met fails the study, with one line
    let dir = out_dir("study-hardcases-bad");
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(
        &bad,
        format!("[[case]]\nname = \"too few iterations allowed\"\nscene = \"{ROOT}/configs/coupled_mms_2d.toml\"\nmax_iterations = 3\n"),
    )
    .unwrap();
    let o = mpirun(2, &["study", "hardcases", bad.to_str().unwrap(), "--out", dir.join("r").to_str().unwrap(), "--quiet"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("1 of 1 hard cases failed"), "{err}");
    let r = std::fs::read_to_string(dir.join("r/report.md")).unwrap();
    assert!(r.contains("FAILED") && r.contains("iterations > 3"), "{r}");
}

/// `femfree study KIND FILE --out DIR` as a plain process (scaling,
/// bench): the study starts mpirun itself.
fn plain_study(kind: &str, file: &Path, dir: &Path) -> Output {
    Command::new(FEMFREE)
        .args(["study", kind, file.to_str().unwrap(), "--out", dir.to_str().unwrap(), "--quiet"])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .output()
        .unwrap()
}

fn scaling_study(file: &Path, dir: &Path) -> Output {
    plain_study("scaling", file, dir)
}

#[test]
fn a_scaling_study_runs_its_own_mpi_jobs_and_models_the_partition() {
    let out = out_dir("study-scaling");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("scaling.toml");
    std::fs::write(
        &file,
        format!(
            "scene = \"{ROOT}/configs/fe_cube.toml\"\nranks = [1, 2]\nstrong = [\"mesh.cells=[8,8,8]\"]\nweak = [\"mesh.cells=[{{8*k}},8,8]\"]\nsizes = [4, 8, 16]\nsize_set = [\"mesh.cells=[{{k}},{{k}},{{k}}]\"]\nparts = [2, 4, 8, 16, 1024]\npartition_set = [\"mesh.cells=[8,8,8]\"]\ncoupled_scene = \"{ROOT}/configs/coupled_mms_3d.toml\"\ncoupled_set = [\"mesh.cells=[16,16,16]\", \"meshfree.spacing=0.0625\"]\n"
        ),
    )
    .unwrap();
    let dir = out.join("result");
    let o = scaling_study(&file, &dir);
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    let (head, rows) = read_csv(&dir.join("results.csv"));
    let at = |name: &str| head.iter().position(|h| h == name).unwrap();
    assert_eq!(rows.len(), 2 + 2 + 3, "{rows:?}");
    assert!(rows.iter().all(|r| r[at("status")] == "ok"), "{rows:?}");
    let has = |series: &str| rows.iter().any(|r| r[at("series")] == series && r[at("ranks")] == "2");
    assert!(has("strong") && has("weak"), "{rows:?}");
    let parts = std::fs::read_to_string(dir.join("partition.csv")).unwrap();
    let p: Vec<Vec<f64>> = read_csv(&dir.join("partition.csv")).1.iter().map(|r| r.iter().map(|x| x.parse().unwrap()).collect()).collect();
    // 729 nodes: 1024 parts is more than nodes, skipped
    assert_eq!(p.iter().map(|r| r[0]).collect::<Vec<_>>(), vec![2.0, 4.0, 8.0, 16.0], "{parts}");
    assert!(p.windows(2).all(|w| w[1][1] > w[0][1]), "the edge cut grows with P: {parts}");
    assert!(p.iter().all(|r| r[2] < 1.1), "METIS balances the nodes: {parts}");
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for h in ["Strong scaling", "Weak scaling", "Fitted exponents", "Partition quality", "model efficiency"] {
        assert!(report.contains(h), "{h}:\n{report}");
    }
    for f in ["time_vs_ranks.svg", "time_vs_dofs.svg", "partition.svg"] {
        assert!(std::fs::read_to_string(dir.join(f)).unwrap().contains("polyline"), "{f}");
        assert!(std::fs::read(dir.join(f).with_extension("png")).unwrap().starts_with(b"\x89PNG"), "{f}: the PNG copy");
    }
    // the coupled scene three ways: the two-constraint joint partition
    // balances both phases and cuts fewer nonzeros of R than two separate
    // partitions; one constraint leaves a phase unbalanced
    assert!(report.contains("Partition of a coupled scene"), "{report}");
    let c = std::fs::read_to_string(dir.join("partition_coupled.csv")).unwrap();
    let rows = read_csv(&dir.join("partition_coupled.csv")).1;
    assert_eq!(rows.len(), 3 * 4, "{c}");
    let f = |r: &Vec<String>, i: usize| r[i].parse::<f64>().unwrap();
    for p in rows.chunks(3) {
        let (sep, one, two) = (&p[0], &p[1], &p[2]);
        assert!(sep[1] == "separate" && one[1] == "joint, 1 constraint" && two[1] == "joint, 2 constraints", "{c}");
        assert!(f(two, 2) < 1.1 && f(two, 3) < 1.1, "both phases balance: {two:?}");
        assert!(f(two, 5) < f(sep, 5), "R stays more local: {c}");
    }
    assert!(rows.chunks(3).any(|p| f(&p[1], 2).max(f(&p[1], 3)) > 1.5), "one constraint unbalances a phase: {c}");
    // FE runs: the assemble stage is all FE
    let (head, rows) = read_csv(&dir.join("results.csv"));
    let at = |name: &str| head.iter().position(|h| h == name).unwrap_or_else(|| panic!("column {name}: {head:?}"));
    let v = |r: &Vec<String>, c: &str| r[at(c)].parse::<f64>().unwrap();
    assert!(rows.iter().all(|r| v(r, "t_assemble_fe") > 0.0 && v(r, "t_glue") == 0.0 && v(r, "t_assemble_efg") == 0.0), "{rows:?}");

    // a coupled scene: every phase timed, the measured work per FE node and per particle
    let file = out.join("scaling_coupled.toml");
    std::fs::write(&file, format!("scene = \"{ROOT}/configs/coupled_mms_3d.toml\"\nranks = [1, 2]\n")).unwrap();
    let dir = out.join("coupled");
    let o = scaling_study(&file, &dir);
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let (head, rows) = read_csv(&dir.join("results.csv"));
    let at = |name: &str| head.iter().position(|h| h == name).unwrap();
    let v = |r: &Vec<String>, c: &str| r[at(c)].parse::<f64>().unwrap();
    assert_eq!(rows.len(), 2, "{rows:?}");
    for r in &rows {
        for c in ["t_assemble_fe", "t_glue", "t_assemble_efg", "t_matrix"] {
            assert!(v(r, c) > 0.0 && v(r, c) <= v(r, "t_assemble"), "{c}: {r:?}");
        }
    }
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for h in ["Time per phase", "EFG assembly", "glue (M, R)", "µs per FE node", "µs per particle"] {
        assert!(report.contains(h), "{h}:\n{report}");
    }
}

// Requirement (issue 11): a bench command gives medians over repeated
// runs, the variants interleaved, and each variant's ratio to a baseline.
#[test]
fn a_bench_reports_medians_of_interleaved_runs_and_ratios_to_its_baseline() {
    let out = out_dir("study-bench");
    std::fs::create_dir_all(&out).unwrap();
    let file = out.join("bench.toml");
    std::fs::write(
        &file,
        format!(
            "scene = \"{ROOT}/configs/coupled_mms_3d.toml\"\nranks = 2\nrepeat = 3\nbaseline = \"plain FE\"\n[[variant]]\nname = \"coupled\"\n[[variant]]\nname = \"plain FE\"\nset = [\"!meshfree\", \"!coupling\", 'solver.preset=\"amg\"']\nbinary = \"{FEMFREE}\"\n"
        ),
    )
    .unwrap();
    let dir = out.join("result");
    let o = plain_study("bench", &file, &dir);
    assert!(o.status.success(), "{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    let (head, rows) = read_csv(&dir.join("results.csv"));
    let at = |name: &str| head.iter().position(|h| h == name).unwrap_or_else(|| panic!("column {name}: {head:?}"));
    // interleaved: round by round, the variants in their order
    // (a run's series is its variant, its level the round)
    let order: Vec<(String, f64)> = rows.iter().map(|r| (r[at("series")].clone(), r[at("level")].parse().unwrap())).collect();
    let want: Vec<(String, f64)> = (1..=3).flat_map(|k| ["coupled", "plain FE"].map(|v| (v.to_string(), k as f64))).collect();
    assert_eq!(order, want);
    assert!(rows.iter().all(|r| r[at("status")] == "ok"), "{rows:?}");
    let v = |r: &Vec<String>, c: &str| r[at(c)].parse::<f64>().unwrap();
    let totals = |name: &str| -> Vec<f64> { rows.iter().filter(|r| r[at("series")] == name).map(|r| v(r, "t_total")).collect() };
    let med = |mut t: Vec<f64>| {
        t.sort_by(f64::total_cmp);
        t[1]
    };
    let (c, p) = (totals("coupled"), totals("plain FE"));
    let ratio = med(c.clone()) / med(p.clone());
    let paired = med(c.iter().zip(&p).map(|(a, b)| a / b).collect());
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(report.contains(&format!("| coupled | {ratio:.2}× | {paired:.2}× |")), "{ratio} {paired}:\n{report}");
    assert!(report.contains("| plain FE | 1.00× | 1.00× | 1.00× |"), "{report}");
    // the same run three times: one iteration count, one error
    assert!(rows.iter().filter(|r| r[at("series")] == "coupled").all(|r| r[at("iterations")] == rows[0][at("iterations")]), "{rows:?}");
    // run again: every run is kept, with its times
    let o = plain_study("bench", &file, &dir);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = read_csv(&dir.join("results.csv")).1;
    assert!(again.iter().all(|r| r[at("status")] == "resumed"), "{again:?}");
    assert_eq!(
        again.iter().map(|r| r[at("t_total")].clone()).collect::<Vec<_>>(),
        rows.iter().map(|r| r[at("t_total")].clone()).collect::<Vec<_>>()
    );
    // a baseline that names no variant: the key, the value and the names
    std::fs::write(
        &file,
        format!("scene = \"{ROOT}/configs/fe_cube.toml\"\nranks = 1\nrepeat = 1\nbaseline = \"plain\"\n[[variant]]\nname = \"a\"\n"),
    )
    .unwrap();
    let o = plain_study("bench", &file, &out.join("bad"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("baseline = \"plain\"") && err.contains("[\"a\"]"), "{err}");
    // two names, one run folder
    std::fs::write(&file, format!("scene = \"{ROOT}/configs/fe_cube.toml\"\nranks = 1\nrepeat = 1\n[[variant]]\nname = \"plain FE\"\n[[variant]]\nname = \"plain_FE\"\n")).unwrap();
    let o = plain_study("bench", &file, &out.join("bad"));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("variant.name = \"plain_FE\"") && err.contains("folder name"), "{err}");
}

// Requirement (issue 13): a kill while the output is written leaves the
// output folder as it was (the previous complete result, or none), never a
// partial file; a study killed mid-way resumes and ends with the same results.
#[test]
fn a_kill_during_output_leaves_the_previous_result_or_none() {
    let dir = out_dir("kill-at-write");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("run");
    let sc = scene("coupled_patch_2d");
    let o = out.to_str().unwrap();
    ok_run(2, &["run", &sc, "--quiet", "--out", o]);
    let before = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let files = |d: &Path| {
        let mut v: Vec<String> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    };
    let listed = files(&out);
    for (kind, rank) in [("panic", "0"), ("error", "1")] {
        let env = [("FEMFREE_FAULT", kind), ("FEMFREE_FAULT_RANK", rank), ("FEMFREE_FAULT_AT", "write")];
        let r = mpirun_env(2, &["run", &sc, "--quiet", "--out", o, "--set", "material.E=71000.0"], &env);
        assert!(!r.status.success(), "{kind}: the run must fail");
        assert_eq!(std::fs::read_to_string(out.join("summary.json")).unwrap(), before, "{kind}: the previous result stays");
        assert_eq!(files(&out), listed, "{kind}: no file added to the output folder");
        // a new folder: killed before it existed, it does not exist
        let fresh = dir.join(format!("fresh-{kind}"));
        let r = mpirun_env(2, &["run", &sc, "--quiet", "--out", fresh.to_str().unwrap()], &env);
        assert!(!r.status.success() && !fresh.exists(), "{kind}: no output folder");
    }
    // the next run cleans up what the kill left beside the folder
    ok_run(2, &["run", &sc, "--quiet", "--out", o]);
    assert!(!dir.join(".run.partial").exists(), "the stale staging folder is removed");
    // a study killed in its second run's output resumes and gives the same table
    let file = small_study(&dir, "convergence_coupled_2d", "levels = [1, 2, 4, 8]", "levels = [1, 2]");
    let (clean, killed) = (dir.join("clean"), dir.join("killed"));
    let (f, c, k) = (file.to_str().unwrap(), clean.to_str().unwrap(), killed.to_str().unwrap());
    ok_run(2, &["study", "convergence", f, "--out", c, "--quiet"]);
    let env = [("FEMFREE_FAULT", "panic"), ("FEMFREE_FAULT_RANK", "0"), ("FEMFREE_FAULT_AT", "write"), ("FEMFREE_FAULT_SKIP", "1")];
    assert!(
        !mpirun_env(2, &["study", "convergence", f, "--out", k, "--quiet"], &env).status.success(),
        "the study is killed in its second run"
    );
    ok_run(2, &["study", "convergence", f, "--out", k, "--quiet"]);
    let (head, a) = read_csv(&clean.join("results.csv"));
    let (_, b) = read_csv(&killed.join("results.csv"));
    let at = |n: &str| head.iter().position(|h| h == n).unwrap();
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        let (ex, ey): (f64, f64) = (x[at("l2_rel")].parse().unwrap(), y[at("l2_rel")].parse().unwrap());
        assert!((ex - ey).abs() <= 1e-10 * ex, "{} k={}: {ex:e} against {ey:e}", x[at("series")], x[at("level")]);
    }
    assert!(b.iter().any(|r| r[at("status")] == "resumed"), "the first run was kept: {b:?}");
}

// Requirement (issue 13): a PETSc error raised on every rank is one line from
// rank 0 and exit 1, with no abort banner.
#[test]
fn a_petsc_error_on_every_rank_is_one_line() {
    let out = out_dir("petsc-bogus");
    let sc = scene("fe_cube");
    for extra in [&["-ksp_type", "bogus"][..], &["-pc_type", "bogus"][..]] {
        let mut args = vec!["run", sc.as_str(), "--quiet", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        fails_cleanly(2, &args, &out, &["bogus"]);
        let o = mpirun(2, &args);
        let all = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert_eq!(o.status.code(), Some(1), "{all}");
        assert!(!all.contains("MPI_ABORT") && !all.contains("ORTE_ERROR_LOG"), "no abort banner: {all}");
    }
}

// Requirement (issue 13): non-finite coordinates, duplicate particles and
// sizes that do not fit are refused with one line naming the file and line,
// both particles, or the estimate, the limit and the key; `femfree check`
// refuses them too, before allocating anything.
#[test]
fn bad_numbers_duplicates_and_sizes_that_do_not_fit_are_refused() {
    let (dir, out) = bad_input_dir("bad-numbers");
    let o = out.to_str().unwrap();
    let file = |name: &str, text: &str| input_file(&dir, name, text);
    let grid: String = (0..=10).flat_map(|j| (0..=10).map(move |i| format!("{} {}\n", i as f64 * 0.2, j as f64 * 0.1))).collect();
    let nan = file("nan.txt", &format!("{grid}nan 0.5\n"));
    let dup = file("dup.txt", &format!("{grid}0.4 0.3\n"));
    let msh = std::fs::read_to_string(format!("{ROOT}/configs/meshes/plate_hole_2d.msh")).unwrap();
    // the first node's x of the first node block becomes nan
    let lines: Vec<&str> = msh.lines().collect();
    let nodes = lines.iter().position(|l| *l == "$Nodes").unwrap();
    let nb: usize = lines[nodes + 2].split_whitespace().nth(3).unwrap().parse().unwrap();
    let coord = nodes + 3 + nb;
    let mut bad: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    bad[coord] = format!("nan {}", bad[coord].split_once(' ').unwrap().1);
    let bad_msh = file("nan.msh", &(bad.join("\n") + "\n"));
    let scene_with = |base: &str, from: &str, to: &str| {
        let text = std::fs::read_to_string(scene(base)).unwrap().replace(from, to);
        file(&format!("{base}-edited.toml"), &text)
    };
    let hole = scene_with("fe_plate_hole_2d", "meshes/plate_hole_2d.msh", &bad_msh);
    let sc = scene("mf_plate_2d");
    let fc = scene("fe_cube");
    let cases: Vec<(&str, Vec<String>, Vec<String>)> = vec![
        (
            &sc,
            vec!["meshfree.particles=\"file\"".into(), format!("meshfree.file=\"{nan}\"")],
            vec![nan.clone(), "line 122".into(), "not a finite".into()],
        ),
        (
            &sc,
            vec!["meshfree.particles=\"file\"".into(), format!("meshfree.file=\"{dup}\"")],
            vec!["particles 35".into(), "and 121".into(), "closer than".into()],
        ),
        (&hole, vec![], vec!["nan.msh".into(), format!("line {}", coord + 1), "not a finite".into()]),
        (&fc, vec!["mesh.cells=[800,800,800]".into()], vec!["needs about".into(), "mesh.cells".into(), "available".into()]),
        (&sc, vec!["meshfree.spacing=1e-5".into()], vec!["needs about".into(), "meshfree.spacing".into()]),
    ];
    for ranks in [1, 2] {
        for (scene_file, sets, want) in &cases {
            for cmd in ["run", "check"] {
                let mut args: Vec<&str> = vec![cmd, scene_file];
                if cmd == "run" {
                    args.extend(["--out", o]);
                }
                for s in sets {
                    args.push("--set");
                    args.push(s);
                }
                let want: Vec<&str> = want.iter().map(|s| s.as_str()).collect();
                fails_cleanly(ranks, &args, &out, &want);
            }
        }
        // --max-memory overrides what the machine says
        fails_cleanly(ranks, &["check", &fc, "--max-memory", "1M"], &out, &["--max-memory", "1 MiB"]);
        fails_cleanly(ranks, &["run", &fc, "--out", o, "--max-memory", "lots"], &out, &["--max-memory lots"]);
    }
}

// Requirement (issue 13): a study whose run cannot start fails loudly (exit
// ≠ 0 and the error), and a study file's syntax error is one line with its
// line number.
#[test]
fn a_study_that_cannot_start_a_run_fails_loudly() {
    let dir = out_dir("study-loud");
    std::fs::create_dir_all(&dir).unwrap();
    let good = small_study(&dir, "convergence_coupled_2d", "levels = [1, 2, 4, 8]", "levels = [1]");
    let text = std::fs::read_to_string(&good).unwrap();
    let missing = dir.join("missing.toml");
    std::fs::write(&missing, text.replace("coupled_mms_2d.toml", "no_such_scene.toml")).unwrap();
    let out = dir.join("r1");
    fails_cleanly(
        2,
        &["study", "convergence", missing.to_str().unwrap(), "--out", out.to_str().unwrap(), "--quiet"],
        &out,
        &["no_such_scene.toml"],
    );
    let syntax = dir.join("syntax.toml");
    std::fs::write(&syntax, "title = \"x\"\nlevels = 3 4\n").unwrap();
    let out = dir.join("r2");
    fails_cleanly(2, &["study", "convergence", syntax.to_str().unwrap(), "--out", out.to_str().unwrap()], &out, &["syntax.toml", "line 2"]);
}

// Requirement (issue 13): no PETSc object is left allocated after a coupled
// run (PETSc's -malloc_debug -malloc_dump report nothing).
#[test]
fn a_coupled_run_frees_every_petsc_object() {
    let out = out_dir("leaks");
    for ranks in [1, 2] {
        let text =
            ok_run(ranks, &["run", &scene("coupled_patch_2d"), "--quiet", "--out", out.to_str().unwrap(), "-malloc_debug", "-malloc_dump"]);
        assert!(
            !text.contains("Total space allocated") && !text.contains("bytes Petsc"),
            "{ranks} ranks: PETSc reports unfreed memory:\n{text}"
        );
    }
}

// Requirement (issue 13): 50 small runs in one process hold no more memory
// after the 50th than after the 5th (within 10 %) and leave no file open.
#[test]
fn fifty_runs_in_one_study_do_not_grow() {
    let dir = out_dir("soak");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("soak.toml");
    let levels: Vec<String> = (1..=50).map(|k| k.to_string()).collect();
    std::fs::write(
        &file,
        format!(
            "title = \"soak\"\nlevels = [{}]\n\n[[series]]\nlabel = \"patch\"\nscene = \"{ROOT}/configs/coupled_patch_2d.toml\"\nset = [\"solver.rtol={{1e-10 + 0*k}}\"]\n",
            levels.join(", ")
        ),
    )
    .unwrap();
    let res = dir.join("result");
    ok_run(2, &["study", "convergence", file.to_str().unwrap(), "--out", res.to_str().unwrap(), "--quiet"]);
    let s = |k: usize| summary(&res.join(format!("runs/patch-k{k}")));
    let (a, b) = (s(5), s(50));
    let (ra, rb) = (f(&a, "memory.rss_bytes_now_max"), f(&b, "memory.rss_bytes_now_max"));
    let (fa, fb) = (f(&a, "memory.open_files_max"), f(&b, "memory.open_files_max"));
    println!("resident after run 5: {ra:.3e} B, after run 50: {rb:.3e} B; open files {fa} and {fb}");
    assert!(rb <= 1.1 * ra, "memory grows over the runs: {ra:e} → {rb:e}");
    assert_eq!(fa, fb, "file descriptors left open");
}

// Requirement (issue 12): at the tip of Williams' exact mode-I field
// (K_I = 1), K_I is within 1 %, K_II vanishes, J = K_I²/E', and J does not
// depend on the domain (three sizes within 1 %); on 1 and 2 ranks alike.
// The diffraction criterion (smooth shape functions around the tip) at
// spacing 1/31; README "Fracture" has the figures of the others.
/// The mode-I benchmark's SIF settings: diffraction at spacing 1/31.
const MODE_I_SETS: [&str; 3] = ["crack.0.criterion=\"diffraction\"", "meshfree.spacing=0.03225806451612903", "solver.rtol=1e-12"];

#[test]
fn stress_intensity_factors_of_the_exact_mode_one_field() {
    let mut k = Vec::new();
    for ranks in [1, 2] {
        let out = out_dir(&format!("sif-mode-i-{ranks}"));
        let s = solve(ranks, "crack_mode_i_2d", &out, &MODE_I_SETS, &[]);
        assert!(s["effects"].as_array().unwrap().iter().any(|e| e == "stress_intensity"), "{:?}", s["effects"]);
        let tips = s["fracture"]["tips"].as_array().unwrap();
        assert_eq!(tips.len(), 1, "one tip");
        let t = &tips[0];
        assert_eq!(t["domains"].as_array().unwrap().len(), 3);
        k.push(assert_mode_one_tip(t, &format!("{ranks} rank(s)")));
    }
    assert!((k[0] - k[1]).abs() < 1e-8, "1 and 2 ranks: {k:?}");
}

/// The checks of a tip of Williams' unit mode-I field: K_I within 1 %,
/// |K_II| < 0.01, J against (K_I² + K_II²)/E' within 2 %, and J over the
/// three domains within 1 %; K_I returned.
fn assert_mode_one_tip(t: &Value, label: &str) -> f64 {
    let (k1, k2, j, jk) = (f(t, "K_I"), f(t, "K_II"), f(t, "J"), f(t, "J_from_K"));
    println!("{label}: K_I {k1:.6}, K_II {k2:.2e}, J {j:.6e}, (K_I² + K_II²)/E' {jk:.6e}");
    assert!((k1 - 1.0).abs() < 0.01, "K_I {k1} against 1");
    assert!(k2.abs() < 0.01, "K_II {k2} against 0");
    assert!((j - jk).abs() < 0.02 * jk, "J {j:e} against (K_I² + K_II²)/E' {jk:e}");
    assert_j_independent_of_the_domain(t);
    k1
}

// Requirement (issue 12, effects as units): thermal strain with cracks. A
// linear ΔT (in 2D also a harmonic quadratic) expands a body without stress, so Williams' field plus that
// free expansion (exact.free_expansion) is exact for the heated scene and
// its K and J are the unheated field's. The interaction integral's thermal
// term makes them so: crack_mode_i_2d heated (ΔT = 100x − 60y, α = 1e-5:
// thermal strains as large as Williams') gives K_I 1.0063 against 1.0059
// cold, J over the domains within 0.4 %; without the term it gave K_I
// 0.872 and J falling 19 % over the domains (measured once, README); a
// harmonic quadratic ΔT gives 1.0053. 1 = 2 ranks; the 3D front (mf_crack_front_3d, ΔT = 100x − 60y + 40z) within
// 1e-3 of its cold K_I, K_II, K_III.
#[test]
fn a_linear_temperature_leaves_the_stress_intensity_factors_as_they_were() {
    let heat =
        ["material.expansion=1e-5", "thermal.temperature=\"20 + 100*x - 60*y\"", "thermal.reference=20", "exact.free_expansion=true"];
    let mut k = Vec::new();
    for ranks in [1, 2] {
        let sets: Vec<&str> = MODE_I_SETS.iter().chain(&heat).copied().collect();
        let s = solve(ranks, "crack_mode_i_2d", &out_dir(&format!("sif-heat-{ranks}")), &sets, &[]);
        assert!(has_effect(&s, "thermal_strain") && has_effect(&s, "stress_intensity"), "{:?}", s["effects"]);
        k.push(assert_mode_one_tip(&s["fracture"]["tips"][0], &format!("{ranks} rank(s), heated")));
    }
    assert!((k[0] - k[1]).abs() < 1e-8, "1 and 2 ranks: {k:?}");
    let cold = solve(2, "crack_mode_i_2d", &out_dir("sif-heat-cold"), &MODE_I_SETS, &[]);
    let kc = f(&cold["fracture"]["tips"][0], "K_I");
    assert!((k[1] - kc).abs() < 1e-3 * kc, "K_I heated {} against cold {kc}", k[1]);
    // a harmonic quadratic ΔT expands a 2D body without stress too; its
    // gradient varies over the domain
    let quad = "thermal.temperature=\"20 + 100*x - 60*y + 80*(x*x - y*y) + 50*x*y\"";
    let sets: Vec<&str> = MODE_I_SETS.iter().chain(&heat).copied().chain([quad]).collect();
    let s = solve(2, "crack_mode_i_2d", &out_dir("sif-heat-quadratic"), &sets, &[]);
    let t = &s["fracture"]["tips"][0];
    println!("harmonic quadratic ΔT: K_I {:.6} against cold {kc:.6}", f(t, "K_I"));
    assert!((f(t, "K_I") - kc).abs() < 1e-3 * kc && f(t, "K_II").abs() < 0.01, "K_I {} K_II {}", f(t, "K_I"), f(t, "K_II"));
    assert_j_independent_of_the_domain(t);
    let coarse = ["meshfree.spacing=0.09090909090909091", "meshfree.cells=[12,12,12]"];
    let cold = solve(2, "mf_crack_front_3d", &out_dir("sif-heat-3d-cold"), &coarse, &[]);
    let heat3 = [
        "material.expansion=1e-5",
        "thermal.temperature=\"20 + 100*x - 60*y + 40*z\"",
        "thermal.reference=20",
        "exact.free_expansion=true",
    ];
    let sets: Vec<&str> = coarse.iter().chain(&heat3).copied().collect();
    let hot = solve(2, "mf_crack_front_3d", &out_dir("sif-heat-3d"), &sets, &[]);
    let (c, h) = (front_figures(&cold["fracture"]["tips"][0]).0, front_figures(&hot["fracture"]["tips"][0]).0);
    println!("3D front: K_I, K_II, K_III, J {h:?} heated, {c:?} cold");
    for m in 0..3 {
        assert!((h[m] - c[m]).abs() < 1e-3 * c[m].abs(), "mode {m}: heated {} against cold {}", h[m], c[m]);
    }
}

// Requirement (issue 12): a scene with a crack and no [meshfree] gets a
// region placed around the crack (scene::place): `femfree run
// configs/crack_plate_2d.toml --set '!meshfree' --set '!coupling'` reports
// where, runs coupled and reports K_I; on 1 and 2 ranks alike, and the
// hand-named box and the placed one agree on K_I within 2 %.
#[test]
fn a_crack_without_a_meshfree_region_gets_one_placed_around_it() {
    let hand = solve(2, "crack_plate_2d", &out_dir("placed-hand"), &[], &[]);
    let mut k = Vec::new();
    for ranks in [1, 2] {
        let out = out_dir(&format!("placed-{ranks}"));
        let o =
            ok_run(ranks, &["run", &scene("crack_plate_2d"), "--set", "!meshfree", "--set", "!coupling", "--out", out.to_str().unwrap()]);
        assert!(o.contains("meshfree region placed around the cracks"), "{o}");
        let s = summary(&out);
        let r = &s["meshfree_region"];
        assert_eq!(r["placed"], Value::Bool(true));
        assert_eq!(f(r, "margin_cells"), 6.0, "1 overlap layer + 5 core cells");
        // [0, 2]² with h = 0.1, crack (0, 1) → (0.5, 1): 6 cells around it, clipped at x = 0
        let want = [[0.0, 0.4], [1.1, 1.6]];
        for (key, w) in ["min", "max"].iter().zip(want) {
            let got: Vec<f64> = r[key].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            assert!(got.iter().zip(w).all(|(a, b)| (a - b).abs() < 1e-12), "{key}: {got:?} against {w:?}");
        }
        assert!(f(&s, "dofs.fe") > 0.0 && f(&s, "dofs.mf") > 0.0 && f(&s, "dofs.lm") > 0.0, "coupled");
        let fx = s["effects"].as_array().unwrap();
        for e in ["stress_intensity", "coupling_ramp"] {
            assert!(fx.iter().any(|x| x == e), "{e} in {fx:?}");
        }
        let tips = s["fracture"]["tips"].as_array().unwrap();
        assert_eq!(tips.len(), 1);
        k.push(f(&tips[0], "K_I"));
    }
    let kh = f(&hand["fracture"]["tips"][0], "K_I");
    println!("K_I placed {:.6} (1 rank), {:.6} (2 ranks); hand-named box {kh:.6}", k[0], k[1]);
    assert_eq!(hand["meshfree_region"]["placed"], Value::Bool(false));
    assert!((k[0] - k[1]).abs() < 1e-8 * k[0], "1 and 2 ranks: {k:?}");
    assert!((k[1] - kh).abs() < 0.02 * kh, "placed {} against hand-named {kh}", k[1]);
}

// Requirement (issue 12): placement on a Gmsh mesh
// (configs/crack_mode_i_gmsh_2d.toml: Williams' mode-I field on a jittered,
// unstructured square, no region named). The box is sized by the cell size
// at the crack, clipped to the mesh's bounding box but not snapped; the
// lattice particles no cell of Ξ or of the core holds are dropped. K_I is
// within 1 % (diffraction at spacing 1/31, as on the box mesh), J over the
// three domains within 1 %, on 1 and 2 ranks alike.
#[test]
fn a_crack_on_a_gmsh_mesh_gets_a_region_placed_around_it() {
    let mut k = Vec::new();
    for ranks in [1, 2] {
        let out = out_dir(&format!("placed-gmsh-{ranks}"));
        let s = solve(ranks, "crack_mode_i_gmsh_2d", &out, &MODE_I_SETS, &[]);
        let r = &s["meshfree_region"];
        assert_eq!(r["placed"], Value::Bool(true));
        let (h, spacing) = (f(r, "cell_size"), f(r, "spacing"));
        assert!(h > 0.1 && h < 0.15, "the cell size at the crack of 20 cells over 2: {h}");
        let v = |key: &str| -> Vec<f64> { r[key].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect() };
        let (min, max) = (v("min"), v("max"));
        // the mouth's side on x = -1; the others 2 layers + 5 cells from the crack, off the mesh lines
        assert_eq!(min[0], -1.0);
        for (got, want) in [(max[0], 7.0 * h), (min[1], -7.0 * h), (max[1], 7.0 * h)] {
            assert!((got - want).abs() < 1e-12, "{got} against {want}");
        }
        let lattice: f64 = (0..2).map(|k| ((max[k] - min[k]) / spacing).round() + 1.0).product();
        let kept = f(&s, "particles");
        println!("{ranks} rank(s): h {h:.4}, {kept} of the box's {lattice} lattice particles kept");
        assert!(kept < lattice && kept > 0.9 * lattice, "the particles of the cut cells dropped: {kept} of {lattice}");
        let t = &s["fracture"]["tips"][0];
        let (k1, k2) = (f(t, "K_I"), f(t, "K_II"));
        println!("{ranks} rank(s): K_I {k1:.6}, K_II {k2:.2e}");
        assert!((k1 - 1.0).abs() < 0.01, "K_I {k1} against 1");
        assert!(k2.abs() < 0.01, "K_II {k2} against 0");
        assert_j_independent_of_the_domain(t);
        k.push(k1);
    }
    assert!((k[0] - k[1]).abs() < 1e-8, "1 and 2 ranks: {k:?}");
    // it grows there too, the region re-placed around the tip each step:
    // straight in mode I (2 steps of 0.15, more than h)
    let out = out_dir("placed-gmsh-growth");
    let s = solve(2, "crack_mode_i_gmsh_2d", &out, &["growth.steps=2", "growth.increment=0.15", "probes=[]"], &[]);
    assert_eq!(growth_steps(&s).len(), 3, "steps 0..=2");
    let path: Vec<[f64; 2]> = serde_json::from_value(s["fracture"]["paths"][0].clone()).unwrap();
    let deviation = path.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
    println!("grown on the Gmsh mesh: tip at {:?}, deviation {deviation:.2e}", path[path.len() - 1]);
    assert!((path[path.len() - 1][0] - 0.3).abs() < 1e-3 && deviation < 1e-3 * 1.3, "{path:?}");
    assert_eq!(paraview(&out.join("fields.xdmf"))["times"], serde_json::json!([0.0, 1.0, 2.0]));
}

// Requirement (issue 12): a handbook specimen with the geometry its formula
// assumes. The single-edge-cracked plate in tension
// (configs/crack_edge_tension_2d.toml, a/b = 0.3, h/b = 2, region placed
// around the crack): Tada, Paris and Irwin's K_I = σ√(πa) F(a/b) =
// 1.6141 (their formula: better than 0.5 %) within 1 %, K_II ≈ 0, and J
// over the three domains within 1 %; on 1 and 2 ranks alike.
#[test]
fn the_edge_cracked_plate_in_tension_matches_the_handbook() {
    let a: f64 = 0.3;
    let fa = 0.265 * (1.0 - a).powi(4) + (0.857 + 0.265 * a) / (1.0 - a).powf(1.5);
    let exact = fa * (std::f64::consts::PI * a).sqrt();
    let mut k = Vec::new();
    for ranks in [1, 2] {
        let s = solve(ranks, "crack_edge_tension_2d", &out_dir(&format!("sent-{ranks}")), &["mesh.cells=[80,320]"], &[]);
        assert_eq!(s["meshfree_region"]["placed"], Value::Bool(true));
        let t = &s["fracture"]["tips"][0];
        let (k1, k2) = (f(t, "K_I"), f(t, "K_II"));
        println!("{ranks} rank(s): K_I {k1:.6} against Tada {exact:.6} ({:+.2} %), K_II {k2:.2e}", 100.0 * (k1 / exact - 1.0));
        assert!((k1 - exact).abs() < 0.01 * exact, "K_I {k1} against {exact}");
        assert!(k2.abs() < 0.005 * exact, "K_II {k2}");
        assert_j_independent_of_the_domain(t);
        k.push(k1);
    }
    assert!((k[0] - k[1]).abs() < 1e-8 * k[0], "1 and 2 ranks: {k:?}");
}

// Requirement (issue 12): a temperature that loads a crack. The edge-cracked
// plate cooled with its ends held (configs/crack_thermal_edge_2d.toml) is,
// by superposition, its cold mechanical twin with the ends displaced by
// minus the free shrinkage u* (u = u_m + u*, ε(u*) = ε* I without stress),
// so K and J are the twin's. With a uniform ΔT, u* is linear and FE, MLS
// and the glue reproduce it: K matches to the solver's tolerance, J (whose
// σ_1j u*_i,1 part vanishes only by the discrete equilibrium) to 0.2 %. With
// ΔT linear in x, u* is quadratic (u*_x = ε₀x + ½ε₁(x² − y²), u*_y = ε₀y +
// ε₁xy, ε* = ε₀ + ε₁x): the interaction integral's term ∫ q σ_kk ∂ε*/∂x₁
// is then in play, and K and J match within 1 %. 1 and 2 ranks alike.
#[test]
fn a_temperature_that_loads_a_crack_gives_the_k_of_its_mechanical_twin() {
    // ε₀ = (1 + ν) α ΔT = 1.3e-5 · (−70), ε₁ = 1.3e-5 · 40 (ΔT = −70 + 40x)
    let (e0, e1) = (1.3e-5 * -70.0, 1.3e-5 * 40.0);
    let twin = |e1: f64| {
        // the ends held against the free shrinkage: u = −u* at y = ∓2
        let bottom = format!("dirichlet.0.value=[\"{} * x - {} * (x^2 - 4)\", \"{} + {} * x\"]", -e0, 0.5 * e1, 2.0 * e0, 2.0 * e1);
        let top = format!("dirichlet.1.value=[0, \"{} - {} * x\"]", -2.0 * e0, 2.0 * e1);
        [bottom, top]
    };
    let figures = |s: &Value| -> Vec<[f64; 3]> {
        let t = &s["fracture"]["tips"][0];
        t["domains"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| [f(d, "K_I"), f(d, "K_II"), f(d, "J")])
            .chain([[f(t, "K_I"), f(t, "K_II"), f(t, "J")]])
            .collect()
    };
    let mut cooled = Vec::new();
    for ranks in [1, 2] {
        let s = solve(ranks, "crack_thermal_edge_2d", &out_dir(&format!("thermal-crack-{ranks}")), &[], &[]);
        let effects: Vec<&str> = s["effects"].as_array().unwrap().iter().map(|e| e.as_str().unwrap()).collect();
        assert!(effects.contains(&"thermal_strain") && effects.contains(&"stress_intensity"), "{effects:?}");
        cooled.push(figures(&s));
    }
    for (a, b) in cooled[0].iter().zip(&cooled[1]) {
        let scale = [a[0], a[0], a[2]];
        assert!((0..3).all(|i| (a[i] - b[i]).abs() <= 1e-8 * scale[i].abs()), "1 and 2 ranks: {a:?} against {b:?}");
    }
    let [bottom, top] = twin(0.0);
    let cold = figures(&solve(2, "crack_thermal_edge_2d", &out_dir("thermal-crack-twin"), &["!thermal", &bottom, &top], &[]));
    for (h, c) in cooled[1].iter().zip(&cold) {
        println!(
            "uniform ΔT: K_I {:.7} against the twin's {:.7}, K_II {:.2e} / {:.2e}, J {:.6e} / {:.6e}",
            h[0], c[0], h[1], c[1], h[2], c[2]
        );
        assert!(h[0] > 1.0, "cooling opens the crack: K_I {}", h[0]);
        assert!((h[0] - c[0]).abs() < 1e-5 * c[0] && (h[1] - c[1]).abs() < 1e-5 * c[0], "K {h:?} against the twin's {c:?}");
        assert!((h[2] - c[2]).abs() < 2e-3 * c[2], "J {} against the twin's {}", h[2], c[2]);
    }
    let graded = "thermal.temperature=\"-50 + 40 * x\"";
    let heated = figures(&solve(2, "crack_thermal_edge_2d", &out_dir("thermal-crack-graded"), &[graded], &[]));
    let [bottom, top] = twin(e1);
    let cold = figures(&solve(2, "crack_thermal_edge_2d", &out_dir("thermal-crack-graded-twin"), &["!thermal", &bottom, &top], &[]));
    for (h, c) in heated.iter().zip(&cold) {
        println!(
            "ΔT = −70 + 40x: K_I {:.6} against the twin's {:.6} ({:+.3} %), J {:+.3} %",
            h[0],
            c[0],
            100.0 * (h[0] / c[0] - 1.0),
            100.0 * (h[2] / c[2] - 1.0)
        );
        assert!((h[0] - c[0]).abs() < 0.01 * c[0] && (h[2] - c[2]).abs() < 0.01 * c[2], "K_I and J {h:?} against the twin's {c:?}");
    }
}

// A 2D Gmsh scene learns its dimension from the mesh: a Dirichlet condition
// without `components` holds the mesh's 2 (it took 3 and wrote the third
// into the next node's x: a translation held on every boundary came out
// 2–4 % off, or the run panicked), and a component the mesh lacks is an
// error naming the key. So a linear field held on every boundary of the
// plate with a hole is exact to round-off on 1 and 2 ranks, and its free
// thermal expansion (plane strain: (1 + ν) α ΔT) converges like P1.
#[test]
fn a_2d_gmsh_scene_holds_the_components_its_mesh_has() {
    let all = "dirichlet=[{boundary=\"left\",value=\"exact\"},{boundary=\"bottom\",value=\"exact\"},{boundary=\"right\",value=\"exact\"},{boundary=\"top\",value=\"exact\"},{boundary=\"hole\",value=\"exact\"}]";
    let linear = "exact={kind=\"linear\", offset=[0.1, -0.2], gradient=[[0.05, 0.01], [-0.02, 0.03]]}";
    for ranks in [1, 2] {
        let s = solve(ranks, "fe_plate_hole_2d", &out_dir(&format!("gmsh2d-linear-{ranks}")), &["!neumann", all, linear], &[]);
        let (l2, h1) = (f(&s, "error.l2_relative"), f(&s, "error.h1_relative"));
        println!("{ranks} rank(s): a linear field held on every boundary: L2 {l2:.2e}, H1 {h1:.2e}");
        assert!(l2 < 1e-9 && h1 < 1e-8, "L2 {l2:e}, H1 {h1:e}");
    }
    let heat = [
        "material.plane=\"strain\"",
        "material.expansion=1e-3",
        "thermal.temperature=\"10*x + 5*y\"",
        "exact={kind=\"linear\", free_expansion=true}",
        "dirichlet=[{boundary=\"left\",value=\"exact\"},{boundary=\"bottom\",value=\"exact\"},{boundary=\"right\",value=\"exact\"},{boundary=\"top\",value=\"exact\"}]",
        "neumann=[{boundary=\"hole\",traction=\"exact\"}]",
        "body_force=\"exact\"",
    ];
    let s = solve(2, "fe_plate_hole_2d", &out_dir("gmsh2d-expansion"), &heat, &[]);
    let h1 = f(&s, "error.h1_relative");
    println!("free expansion, plane strain: H1 {h1:.3e} (α instead of (1 + ν) α: above 0.2)");
    assert!(h1 < 0.06, "H1 {h1:e}");
    let (dir, out) = bad_input_dir("gmsh2d-component");
    let args = ["run", &scene("fe_plate_hole_2d"), "--out", out.to_str().unwrap(), "--set", "dirichlet.0.components=[2]"];
    fails_cleanly(2, &args, &out, &["dirichlet[0].components", "component 2", "2D mesh"]);
    let _ = dir;
}

// Requirement (issue 12): several cracks give several patches, or one
// where they are close. The double-edge-cracked plate in tension
// (configs/crack_double_edge_2d.toml, a/b = 0.4, no region named) gets a
// box around each crack: two patches with FE between them, 29 % fewer
// particles than one box round both (meshfree.patches = "one"), and K_I
// at both tips within 0.01 % of the one box's and within 1 % of Tada's
// 1.2684 (measured +0.24 %); on 1 and 2 ranks alike, and so with a
// jittered cloud. Boxes closer than place::GAP_CELLS FE cells merge into one.
#[test]
fn cracks_far_apart_get_a_meshfree_patch_each() {
    let a: f64 = 0.4;
    let t = (std::f64::consts::FRAC_PI_2 * a).tan();
    let fa = (1.0 + 0.122 * (std::f64::consts::FRAC_PI_2 * a).cos().powi(4)) * (2.0 / (std::f64::consts::PI * a) * t).sqrt();
    let exact = fa * (std::f64::consts::PI * a).sqrt();
    let tips = |s: &Value| -> Vec<f64> { s["fracture"]["tips"].as_array().unwrap().iter().map(|t| f(t, "K_I")).collect() };
    // the one box round both cracks (meshfree.patches = "one") and the
    // patches on 1 and 2 ranks, for the cloud of `sets`: two patches, under
    // 0.8 of the one box's particles, K_I within 1 % of Tada's, 1 and 2
    // ranks alike
    let against_one = |label: &str, sets: &[&str]| -> (Value, Vec<Value>) {
        let one_box = [sets, &["meshfree.patches=\"one\""]].concat();
        let one = solve(2, "crack_double_edge_2d", &out_dir(&format!("dent{label}-one")), &one_box, &[]);
        let runs: Vec<Value> = [1, 2]
            .into_iter()
            .map(|ranks| {
                let s = solve(ranks, "crack_double_edge_2d", &out_dir(&format!("dent{label}-{ranks}")), sets, &[]);
                assert_eq!(s["meshfree_region"]["patches"].as_array().map(|p| p.len()), Some(2), "{}", s["meshfree_region"]);
                let (n, n1) = (s["particles"].as_u64().unwrap(), one["particles"].as_u64().unwrap());
                println!(
                    "{label} {ranks} rank(s): K_I {:?} with 2 patches ({n} particles), {:?} with one box ({n1}); Tada {exact:.5}",
                    tips(&s),
                    tips(&one)
                );
                assert!((n as f64) < 0.8 * n1 as f64, "{n} particles against {n1}");
                assert!(tips(&s).iter().all(|k1| (k1 - exact).abs() < 0.01 * exact), "K_I {:?} against Tada {exact}", tips(&s));
                s
            })
            .collect();
        let k: Vec<Vec<f64>> = runs.iter().map(tips).collect();
        assert!(k[0].iter().zip(&k[1]).all(|(a, b)| (a - b).abs() < 1e-8 * a), "{label} 1 and 2 ranks: {k:?}");
        (one, runs)
    };
    let (one, runs) = against_one("", &[]);
    assert!(one["meshfree_region"].get("patches").is_none(), "one box: {}", one["meshfree_region"]);
    for s in &runs {
        // FE between them: the patches leave x = 0 to Ω_I
        let patches = s["meshfree_region"]["patches"].as_array().unwrap();
        let x = |p: &Value, end: &str| p[end][0].as_f64().unwrap();
        assert!(x(&patches[0], "max") < 0.0 && x(&patches[1], "min") > 0.0, "{patches:?}");
        for (k1, k0) in tips(s).into_iter().zip(tips(&one)) {
            assert!((k1 - k0).abs() < 1e-4 * k0, "K_I {k1} with 2 patches against {k0} with one box");
        }
    }
    // a jittered cloud is jittered per patch: 2 patches, 29 % fewer
    // particles than its one box, K_I within 1 % (measured +0.6 %, +0.5 %)
    against_one("-jitter", &["meshfree.particles=\"jittered\"", "meshfree.jitter=0.2"]);
    // cracks 6 FE cells apart, with margins of 3, share one box
    let sets = ["crack.0.points=[[-1.0, 0.0], [-0.8, 0.0]]", "crack.1.points=[[-0.2, 0.0], [-0.5, 0.0]]", "meshfree.margin=3"];
    let near = solve(2, "crack_double_edge_2d", &out_dir("dent-near"), &sets, &[]);
    assert!(near["meshfree_region"].get("patches").is_none(), "close cracks: {}", near["meshfree_region"]);
}

/// The growth steps of a summary: per step, per tip, (K_I, K_II, kink°).
fn growth_steps(s: &Value) -> Vec<Vec<(f64, f64, Option<f64>)>> {
    let steps = s["fracture"]["steps"].as_array().expect("fracture.steps");
    steps
        .iter()
        .map(|st| st["tips"].as_array().unwrap().iter().map(|t| (f(t, "K_I"), f(t, "K_II"), t["kink_deg"].as_f64())).collect())
        .collect()
}

// Requirement (issue 12): crack growth without remeshing. A mode-I crack
// (Williams' field on the boundary, region placed and re-placed each step)
// grows straight: after 3 steps of 0.1 the path deviates from its line by
// less than 1e-3 of the crack's length, on 1 and 2 ranks alike; the steps
// play as an XDMF time series.
#[test]
fn a_mode_one_crack_grows_straight() {
    let sets = ["!meshfree", "mesh.cells=[40,40]", "growth.steps=3", "growth.increment=0.1", "probes=[]"];
    let mut paths = Vec::new();
    for ranks in [1, 2] {
        let out = out_dir(&format!("grow-straight-{ranks}"));
        let s = solve(ranks, "crack_mode_i_2d", &out, &sets, &[]);
        assert!(s["effects"].as_array().unwrap().iter().any(|e| e == "crack_growth"), "{:?}", s["effects"]);
        assert_eq!(growth_steps(&s).len(), 4, "steps 0..=3");
        let path: Vec<[f64; 2]> = serde_json::from_value(s["fracture"]["paths"][0].clone()).unwrap();
        assert_eq!(path.len(), 5, "the given 2 points and 3 increments");
        let length: f64 = path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
        let deviation = path.iter().map(|p| p[1].abs()).fold(0.0, f64::max);
        println!("{ranks} rank(s): tip at {:?}, deviation {deviation:.2e} of length {length:.3}", path[4]);
        assert!((path[4][0] - 0.3).abs() < 1e-3, "{path:?}");
        assert!(deviation < 1e-3 * length, "{path:?}");
        let pv = paraview(&out.join("fields.xdmf"));
        assert_eq!(pv["times"], serde_json::json!([0.0, 1.0, 2.0, 3.0]));
        for k in 0..4 {
            assert!(out.join(format!("steps/{k:03}/fields.h5")).exists());
        }
        paths.push(path);
    }
    let d = paths[0].iter().zip(&paths[1]).map(|(a, b)| (a[0] - b[0]).hypot(a[1] - b[1])).fold(0.0, f64::max);
    // the ranks' SIFs agree to ~1e-8 of K_I (rtol 1e-10 on the residual);
    // θ_c ≈ −2 K_II/K_I carries that into the path
    assert!(d < 1e-7, "1 and 2 ranks: {paths:?}");
}

// Requirement (issue 12): under pure mode II (Williams' mode-II field on
// the boundary) the crack kinks by the maximum hoop stress angle, 70.5°
// (clockwise for K_II > 0) within 2°, and at the kinked tip mode I rules.
#[test]
fn a_mode_two_crack_kinks_by_70_5_degrees() {
    let sets = [
        "!meshfree",
        "mesh.cells=[40,40]",
        "exact.kind=\"williams\"",
        "exact.k1=0.0",
        "exact.k2=1.0",
        "growth.steps=1",
        "growth.increment=0.1",
        "probes=[]",
    ];
    let s = solve(2, "crack_mode_i_2d", &out_dir("grow-kink"), &sets, &[]);
    let st = growth_steps(&s);
    let (k1, k2, kink) = st[0][0];
    let kink = kink.expect("a kink after step 0");
    println!("K_I {k1:.3e}, K_II {k2:.4}: kink {kink:.2}°; then K_I {:.4}, K_II {:.4}", st[1][0].0, st[1][0].1);
    assert!((kink + 70.53).abs() < 2.0, "kink {kink}°");
    let path: Vec<[f64; 2]> = serde_json::from_value(s["fracture"]["paths"][0].clone()).unwrap();
    let angle = (path[2][1] - path[1][1]).atan2(path[2][0] - path[1][0]).to_degrees();
    assert!((angle - kink).abs() < 1e-9, "the new segment runs at the kink angle: {angle}° against {kink}°");
    assert!(st[1][0].1.abs() < 0.1 * st[1][0].0, "at the kinked tip: {:?}", st[1][0]);
}

// Requirement (issue 12): an inclined crack turns toward mode I
// (configs/crack_inclined_growth_2d.toml: 45° centre crack under tension,
// both tips growing). At first K_II is about K_I; from step 2 on, |K_II|
// is under 5 % of K_I at both tips; on 1 and 2 ranks alike.
#[test]
fn an_inclined_crack_turns_toward_mode_one() {
    let mut all = Vec::new();
    for ranks in [1, 2] {
        let s = solve(ranks, "crack_inclined_growth_2d", &out_dir(&format!("grow-inclined-{ranks}")), &[], &[]);
        let st = growth_steps(&s);
        assert_eq!(st.len(), 4);
        for (k, tips) in st.iter().enumerate() {
            assert_eq!(tips.len(), 2, "two tips");
            for &(k1, k2, _) in tips {
                println!("{ranks} rank(s), step {k}: K_I {k1:.4}, K_II {k2:.4} ({:.1} %)", 100.0 * k2 / k1);
                if k == 0 {
                    assert!(k2 > 0.8 * k1 && k2 < 1.1 * k1, "45°: K_II about K_I");
                } else if k >= 2 {
                    assert!(k2.abs() < 0.05 * k1, "step {k}: K_II {k2} against K_I {k1}");
                }
            }
        }
        all.push(st);
    }
    for (a, b) in all[0].iter().flatten().zip(all[1].iter().flatten()) {
        assert!((a.0 - b.0).abs() < 1e-8 * a.0.abs() && (a.1 - b.1).abs() < 1e-8 * a.0.abs(), "1 and 2 ranks: {a:?} {b:?}");
    }
}

// Requirement (issue 12): the inclined centre crack of the handbooks,
// K_I = σ√(πa) cos²β and K_II = σ√(πa) sinβ cosβ, here against the exact
// field of the crack in an infinite plate imposed on the boundary
// (configs/crack_centre_exact_2d.toml, 30°, region placed): both tips within
// 1 % each; and the centre crack under shear (K_I = 0, K_II = √(πa)).
#[test]
fn the_inclined_and_the_sheared_centre_crack_match_the_exact_field() {
    let root = (std::f64::consts::PI * 0.3).sqrt();
    let c = 30f64.to_radians().cos();
    let cases: [(&str, Vec<&str>, f64, f64); 2] = [
        ("inclined", vec![], root * c * c, root * c * 30f64.to_radians().sin()),
        ("shear", vec!["exact.angle=0.0", "exact.remote=[0.0, 0.0, 1.0]", "crack.0.points=[[-0.3, 0.0], [0.3, 0.0]]"], 0.0, root),
    ];
    for (label, sets, k1, k2) in &cases {
        let s = solve(2, "crack_centre_exact_2d", &out_dir(&format!("centre-{label}")), sets, &[]);
        assert_eq!(s["meshfree_region"]["placed"], Value::Bool(true));
        let tips = s["fracture"]["tips"].as_array().unwrap();
        assert_eq!(tips.len(), 2, "two tips");
        for t in tips {
            let (g1, g2) = (f(t, "K_I"), f(t, "K_II"));
            println!("{label}: tip {:?}: K_I {g1:.5} ({k1:.5}), K_II {g2:.5} ({k2:.5})", t["position"]);
            let scale = k1.abs().max(k2.abs());
            assert!((g1 - k1).abs() < 0.01 * scale, "{label}: K_I {g1} against {k1}");
            assert!((g2 - k2).abs() < 0.01 * scale, "{label}: K_II {g2} against {k2}");
        }
    }
}

// Requirement (issue 12): data as expressions of x, y, z (`src/expr.rs`).
// The patch test's affine field given as expressions on its Dirichlet
// boundaries gives the same solution as "exact" data (to round-off) on 1
// and 2 ranks, and a constant written as an expression equals the number.
#[test]
fn expressions_of_x_in_scene_files_give_the_data_they_say() {
    let ux = "0.01 + 1e-3*x - 4e-4*y";
    let uy = "-0.02 + 6e-4*x + 2e-3*y";
    let exact = out_dir("expr-exact");
    solve(1, "fe_patch_2d", &exact, &[], &[]);
    for ranks in [1, 2] {
        let out = out_dir(&format!("expr-{ranks}"));
        let (a, b) = (format!("dirichlet.0.value=[\"{ux}\", \"{uy}\"]"), format!("dirichlet.1.value=[\"{ux}\", \"{uy}\"]"));
        let s = solve(ranks, "fe_patch_2d", &out, &[&a, &b], &[]);
        assert!(f(&s, "error.l2_relative") < 1e-10, "the patch test holds: {}", f(&s, "error.l2_relative"));
        let d = compare(&exact, &out, 1e-10);
        println!("{ranks} rank(s): expressions against \"exact\" data: {d:.2e}");
        assert!(d < 1e-10, "{d}");
    }
    let num = out_dir("expr-num");
    let txt = out_dir("expr-txt");
    solve(2, "fe_cantilever_3d", &num, &["body_force=[0.0, 0.0, -0.5]"], &[]);
    solve(2, "fe_cantilever_3d", &txt, &["body_force=[\"0\", 0, \"-1/2\"]"], &[]);
    assert!(compare(&num, &txt, 1e-12) < 1e-12);
}

// Requirement (issue 12): a mixed-mode exact field, Williams' mode I plus
// mode II imposed on the boundary (K_I = 1, K_II = 0.5): K_I and K_II
// within 1 % each.
#[test]
fn stress_intensity_factors_of_a_mixed_mode_exact_field() {
    let out = out_dir("sif-mixed");
    let sets = [
        "exact.kind=\"williams\"",
        "exact.k2=0.5",
        "crack.0.criterion=\"diffraction\"",
        "meshfree.spacing=0.03225806451612903",
        "solver.rtol=1e-12",
    ];
    let s = solve(2, "crack_mode_i_2d", &out, &sets, &[]);
    let t = &s["fracture"]["tips"][0];
    let (k1, k2) = (f(t, "K_I"), f(t, "K_II"));
    println!("mixed mode: K_I {k1:.6} (1), K_II {k2:.6} (0.5), J {:.6e}, from K {:.6e}", f(t, "J"), f(t, "J_from_K"));
    assert!((k1 - 1.0).abs() < 0.01, "K_I {k1} against 1");
    assert!((k2 - 0.5).abs() < 0.005, "K_II {k2} against 0.5");
}

fn has_effect(s: &Value, name: &str) -> bool {
    s["effects"].as_array().unwrap().iter().any(|e| e == name)
}

// Requirement (issue 12, effects as units): thermal strain. A uniform ΔT on
// the patch tests leaves the affine field exact (its tractions are
// σ(u) − cΔT I), on FE to round-off and on the meshfree and coupled sides
// to their patch-test error without heat; a linear T with the body force
// c∇T that balances it, likewise; a plate held on rollers all round carries
// σ = −EαΔT/(1 − ν) in plane stress and a hydrostatic stress (von Mises 0)
// in plane strain; and the free plate of `fe_thermal_plate_2d` bends
// stress-free, converging at order 2 in u and 1 in σ.
#[test]
fn thermal_strain_passes_the_patch_tests_and_bends_a_free_plate_without_stress() {
    let heat = ["material.expansion=1e-4", "thermal.temperature=20"];
    for (name, tol) in [("fe_patch_2d", 1e-10), ("fe_patch_3d", 1e-10), ("mf_patch_2d", 0.0), ("coupled_patch_2d", 0.0)] {
        let cold = solve(1, name, &out_dir(&format!("heat-{name}-cold")), &[], &[]);
        assert!(!has_effect(&cold, "thermal_strain"), "{name}: no thermal code without [thermal]");
        let hot = solve(2, name, &out_dir(&format!("heat-{name}")), &heat, &[]);
        assert!(has_effect(&hot, "thermal_strain"), "{name}: {:?}", hot["effects"]);
        let (c, h) = (f(&cold, "error.h1_relative"), f(&hot, "error.h1_relative"));
        println!("{name}: H1 error {h:.3e} heated, {c:.3e} without heat");
        let bound = if tol > 0.0 { tol } else { 1.5 * c };
        assert!(h < bound, "{name}: heated H1 error {h:.3e} against {bound:.3e}");
    }
    // T = 20 + 30x: c = α E/(1 − 2ν) (plane strain), f = c ∇T
    let c = 1e-4 * 70e3 / (1.0 - 2.0 * 0.33);
    let bf = format!("body_force=[{}, 0]", 30.0 * c);
    let sets = ["material.expansion=1e-4", "thermal.temperature=\"20 + 30*x\"", bf.as_str()];
    for ranks in [1, 2] {
        let s = solve(ranks, "fe_patch_2d", &out_dir(&format!("heat-linear-{ranks}")), &sets, &[]);
        assert!(f(&s, "error.h1_relative") < 1e-10, "a linear T on the patch: {}", f(&s, "error.h1_relative"));
    }
    // the meshfree side with that T: the error is the quadrature error (it
    // falls with the Gauss points as the unheated one does)
    let e: Vec<f64> = [6, 10]
        .iter()
        .map(|g| {
            let gs = format!("meshfree.gauss={g}");
            let mut s = sets.to_vec();
            s.push(&gs);
            f(&solve(2, "mf_patch_2d", &out_dir(&format!("heat-linear-mf-{g}")), &s, &[]), "error.h1_relative")
        })
        .collect();
    println!("meshfree patch, T = 20 + 30x: H1 error {:.3e} (6 Gauss points), {:.3e} (10)", e[0], e[1]);
    assert!(e[0] < 4e-3 && e[1] < e[0] / 4.0, "{e:?}");
    // rollers all round: ε = 0
    let (dir, _) = bad_input_dir("heat-rollers");
    let rollers = input_file(
        &dir,
        "rollers.toml",
        r#"
[mesh]
kind = "box"
max = [2.0, 1.0]
cells = [8, 4]
[material]
E = 200e3
nu = 0.3
plane = "stress"
expansion = 1.2e-5
[thermal]
temperature = 120
reference = 20
[[dirichlet]]
boundary = "xmin"
value = [0, 0]
components = [0]
[[dirichlet]]
boundary = "xmax"
value = [0, 0]
components = [0]
[[dirichlet]]
boundary = "ymin"
value = [0, 0]
components = [1]
[[dirichlet]]
boundary = "ymax"
value = [0, 0]
components = [1]
"#,
    );
    for (plane, want) in [("stress", 200e3 * 1.2e-5 * 100.0 / 0.7), ("strain", 0.0)] {
        let out = dir.join(plane);
        let set = format!("material.plane=\"{plane}\"");
        ok_run(2, &["run", &rollers, "--quiet", "--out", out.to_str().unwrap(), "--set", &set]);
        let vm = f(&summary(&out), "norms.von_mises_max");
        // σ = −c ΔT: plane stress in the plane, σ_zz = 0; plane strain all three
        let sigma = if plane == "stress" { want } else { 200e3 * 1.2e-5 * 100.0 / (1.0 - 2.0 * 0.3) };
        let smax = paraview(&out.join("fields.xdmf"))["cell"]["stress"]["max_abs"].as_f64().unwrap();
        println!("rollers, plane {plane}: von Mises {vm:.12} (want {want:.12}), max |σ_ij| {smax:.12} (want {sigma:.12})");
        assert!((vm - want).abs() < 1e-9 * 343.0, "plane {plane}: {vm} against {want}");
        assert!((smax - sigma).abs() < 1e-9 * sigma, "plane {plane}: max |σ| {smax} against {sigma}");
    }
    // the free plate: u(4, 0) = (0, −9.6e-3), u(4, 1) = (4.8e-3, −9.0e-3), σ = 0
    let (mut eu, mut es, h) = (Vec::new(), Vec::new(), [1.0 / 8.0, 1.0 / 16.0, 1.0 / 32.0]);
    for (k, cells) in ["[32,8]", "[64,16]", "[128,32]"].iter().enumerate() {
        let s = solve(2, "fe_thermal_plate_2d", &out_dir(&format!("heat-plate-{k}")), &[&format!("mesh.cells={cells}")], &[]);
        let p = s["probes"].as_array().unwrap();
        let (u0, u1) = (&p[0]["displacement"], &p[1]["displacement"]);
        let err =
            [u0[0].as_f64().unwrap(), u0[1].as_f64().unwrap() + 9.6e-3, u1[0].as_f64().unwrap() - 4.8e-3, u1[1].as_f64().unwrap() + 9.0e-3]
                .iter()
                .fold(0.0f64, |a, e| a.max(e.abs()))
                / 9.6e-3;
        eu.push(err);
        es.push(f(&s, "norms.von_mises_max") / 342.857);
    }
    let (ru, rs) = (rate(&eu, &h), rate(&es, &h));
    println!("free plate: corner error {eu:?} (rates {ru:.2?}), max von Mises / held stress {es:?} (rates {rs:.2?})");
    assert!(ru.iter().all(|r| *r > 1.8), "u converges at order 2: {ru:?}");
    assert!(rs.iter().all(|r| *r > 0.9), "the spurious stress falls at order 1: {rs:?}");
    assert!(eu[2] < 5e-3 && es[2] < 0.02, "{eu:?} {es:?}");
}

// Requirement (issue 12, effects as units): elastic supports. The bar of
// `fe_bar_springs_2d` rests on springs alone and gives way by σ/k: the
// exact linear field to round-off on FE (1 and 2 ranks); on the meshfree
// side (the spring face in Ω_II) as well as a Dirichlet face does; springs
// in x alone leave the bar floating, which is refused.
#[test]
fn springs_hold_a_bar_and_give_way_by_the_load_over_their_stiffness() {
    for ranks in [1, 2] {
        let s = solve(ranks, "fe_bar_springs_2d", &out_dir(&format!("springs-{ranks}")), &[], &[]);
        assert!(has_effect(&s, "springs"), "{:?}", s["effects"]);
        assert!(f(&s, "error.h1_relative") < 1e-10, "{ranks} rank(s): {}", f(&s, "error.h1_relative"));
        assert!((f(&s, "norms.displacement_max") - 0.044).abs() < 1e-12);
    }
    let mf = ["!mesh", "meshfree.min=[0.0, 0.0]", "meshfree.max=[2.0, 0.5]", "meshfree.spacing=0.125"];
    let coupled = [
        "mesh.cells=[16,4]",
        "meshfree.min=[0.0, 0.0]",
        "meshfree.max=[0.5, 0.5]",
        "meshfree.spacing=0.0625",
        "coupling.layers=2",
        "solver.preset=\"schur\"",
    ];
    // the box covers half of the sprung edge: FE and MLS share it, weighted by α
    let mut shared = coupled;
    shared[2] = "meshfree.max=[0.5, 0.25]";
    let held = "dirichlet=[{boundary = \"xmin\", value = \"exact\"}]";
    for (what, sets) in [("meshfree", &mf[..]), ("coupled", &coupled[..]), ("shared", &shared[..])] {
        let s = solve(2, "fe_bar_springs_2d", &out_dir(&format!("springs-{what}")), sets, &[]);
        assert!(has_effect(&s, "springs") && has_effect(&s, "mls_elasticity"), "{what}: {:?}", s["effects"]);
        let mut d: Vec<&str> = sets.to_vec();
        d.extend(["!spring", held]);
        let r = solve(2, "fe_bar_springs_2d", &out_dir(&format!("springs-{what}-held")), &d, &[]);
        assert!(!has_effect(&r, "springs"));
        let (es, ed) = (f(&s, "error.h1_relative"), f(&r, "error.h1_relative"));
        println!("{what}: H1 error {es:.3e} on springs, {ed:.3e} held by Nitsche");
        // a box inside the mesh leaves the corner residual of σ∇α (README, "Verification"), springs or not
        let bound = if what == "shared" { 0.02 } else { 2e-3 };
        assert!(es < 1.1 * ed && es < bound, "{what}: {es:.3e} against {ed:.3e}");
    }
    let out = out_dir("springs-floating");
    let sc = scene("fe_bar_springs_2d");
    fails_cleanly(1, &["run", &sc, "--out", out.to_str().unwrap(), "--set", "spring.0.stiffness=[50.0, 0.0]"], &out, &["rigid"]);
}

// Requirement (issue 12, effects as units; the gallery's two-material bar):
// a zone of another material. With ν = 0 the bar is 1D: u_x(2) = σ(L₁/E₁ +
// L₂/E₂) and u_x(1) = σL₁/E₁ to round-off on 1 and 2 ranks; with a
// meshfree region across the interface the MLS side smears the kink and
// stays within 0.5 %.
#[test]
fn a_bar_of_two_materials_stretches_by_the_sum_of_its_parts() {
    let (end, mid) = (100.0 * (1.0 / 210e3 + 1.0 / 70e3), 100.0 / 210e3);
    for ranks in [1, 2] {
        let s = solve(ranks, "fe_bar_two_materials_3d", &out_dir(&format!("zones-{ranks}")), &[], &[]);
        assert!(has_effect(&s, "material_zones"), "{:?}", s["effects"]);
        let p = s["probes"].as_array().unwrap();
        let (ue, um) = (p[0]["displacement"][0].as_f64().unwrap(), p[1]["displacement"][0].as_f64().unwrap());
        println!("{ranks} rank(s): u_x(2) {ue:.15e} ({end:.15e}), u_x(1) {um:.15e} ({mid:.15e})");
        assert!((ue - end).abs() < 1e-11 * end && (um - mid).abs() < 1e-11 * mid);
        assert!((f(&s, "norms.von_mises_max") - 100.0).abs() < 1e-8, "σ is 100 in both materials");
    }
    // an unstructured Gmsh bar of two physical volumes: the zone by group,
    // and by box, give the same exact end displacement
    let gmsh = "mesh={kind = \"gmsh\", file = \"meshes/bar_two_materials_3d.msh\"}";
    for (how, zone) in [
        ("group", "material.zone=[{group = \"aluminium\", E = 70e3}]"),
        ("box", "material.zone=[{min = [1.0, 0.0, 0.0], max = [2.0, 0.2, 0.2], E = 70e3}]"),
    ] {
        let s = solve(2, "fe_bar_two_materials_3d", &out_dir(&format!("zones-gmsh-{how}")), &[gmsh, zone], &[]);
        let ue = s["probes"][0]["displacement"][0].as_f64().unwrap();
        println!("Gmsh bar ({} tetrahedra), zone by {how}: u_x(2) {ue:.15e}", s["cells"]);
        assert!(has_effect(&s, "material_zones") && (ue - end).abs() < 1e-11 * end, "{how}: {ue}");
    }
    let sets = [
        "meshfree.min=[0.5,0,0]",
        "meshfree.max=[1.5,0.2,0.2]",
        "meshfree.spacing=0.05",
        "coupling.layers=2",
        "mesh.cells=[40,4,4]",
        "solver.preset=\"schur\"",
        "solver.rtol=1e-10",
    ];
    let s = solve(2, "fe_bar_two_materials_3d", &out_dir("zones-coupled"), &sets, &[]);
    assert!(has_effect(&s, "material_zones") && has_effect(&s, "mls_elasticity"));
    let ue = s["probes"][0]["displacement"][0].as_f64().unwrap();
    println!("coupled across the interface: u_x(2) {ue:.6e} ({:+.3} %)", 100.0 * (ue / end - 1.0));
    assert!((ue - end).abs() < 5e-3 * end);
}

// Requirement (issue 12): bad input for the effects gets an error naming
// the key, and nothing is written.
#[test]
fn bad_effect_input_is_refused_naming_the_key() {
    let (dir, out) = bad_input_dir("bad-effects");
    let o = out.to_str().unwrap();
    let bar = scene("fe_bar_two_materials_3d");
    let plate = scene("fe_thermal_plate_2d");
    let springs = scene("fe_bar_springs_2d");
    let crack = scene("crack_plate_2d");
    let sent = scene("crack_edge_tension_2d");
    let dent = scene("crack_double_edge_2d");
    let cases: Vec<(&str, Vec<&str>, Vec<&str>)> = vec![
        (
            &bar,
            vec!["material.zone.0.min=[3.0, 0.0, 0.0]", "material.zone.0.max=[4.0, 0.2, 0.2]"],
            vec!["material.zone[0].min", "outside the body"],
        ),
        (&bar, vec!["material.zone.0.max=[0.5, 0.2, 0.2]"], vec!["material.zone[0].max", "must exceed"]),
        (&bar, vec!["material.zone.0.nu=0.5"], vec!["material.zone[0].nu"]),
        (&bar, vec!["thermal.temperature=100"], vec!["thermal", "expansion"]),
        (&bar, vec!["material.zone=[{group = \"aluminium\"}]"], vec!["material.zone[0].group", "box"]),
        (&bar, vec!["material.zone=[{E = 3.0}]"], vec!["material.zone[0]", "either min and max"]),
        (
            &bar,
            vec!["mesh={kind = \"gmsh\", file = \"meshes/bar_two_materials_3d.msh\"}", "material.zone=[{group = \"titanium\"}]"],
            vec!["material.zone[0].group", "titanium", "steel, aluminium"],
        ),
        (&plate, vec!["thermal.temperature=\"20 + 100*q\""], vec!["thermal.temperature", "unknown `q`"]),
        (&plate, vec!["thermal.temperature=\"20 + 1/(x - 2)\""], vec!["thermal.temperature", "division by zero"]),
        (
            &plate,
            vec!["exact={kind = \"linear\", offset = [0.0, 0.0], gradient = [[0.0, 0.0], [0.0, 0.0]]}", "body_force=\"exact\""],
            vec!["body_force", "∇T"],
        ),
        (
            &bar,
            vec!["material.zone.0.min=[1.0, 0.0, 0.0]", "material.zone.0.max=[1.01, 0.2, 0.2]"],
            vec!["material.zone[0]", "no cell's centroid"],
        ),
        (&crack, vec!["exact={kind = \"mode_i\", free_expansion = true}"], vec!["exact.free_expansion", "give [thermal]"]),
        (
            &crack,
            vec!["material.expansion=1e-5", "thermal.temperature=\"x * x\"", "exact={kind = \"mode_i\", free_expansion = true}"],
            vec!["exact.free_expansion", "neither linear in x nor (2D) a harmonic quadratic"],
        ),
        (
            &sent,
            vec!["material.zone=[{min = [0.35, -0.05], max = [0.45, 0.05], E = 3000.0}]"],
            vec!["crack[0]", "SIF domain", "another material"],
        ),
        (&dent, vec!["meshfree.patches=\"two\""], vec!["meshfree.patches", "per_crack"]),
        (&dent, vec!["meshfree.cells=[10, 10]"], vec!["meshfree.cells", "2 boxes"]),
        (&crack, vec!["meshfree.patches=\"one\""], vec!["meshfree.patches", "named"]),
        (&springs, vec!["spring.0.stiffness=-1.0"], vec!["spring[0].stiffness"]),
        (&springs, vec!["spring.0.normal=5.0"], vec!["spring[0]", "either stiffness"]),
        (&springs, vec!["spring=[{boundary = \"xmin\", normal = -5.0}]"], vec!["spring[0].normal"]),
        (&springs, vec!["spring.0.stiffness=[1.0, 2.0, 3.0]"], vec!["spring[0].stiffness", "give one number, or 2"]),
        (&springs, vec!["spring.0.boundary=\"top\""], vec!["spring[0].boundary", "top"]),
    ];
    for (sc, sets, want) in cases {
        let mut args = vec!["run", sc, "--out", o];
        for s in &sets {
            args.extend(["--set", s]);
        }
        fails_cleanly(2, &args, &out, &want);
    }
    let _ = dir;
}

// Requirement (issue 12): a zone of another material inside the SIF domain
// of a 3D front is refused, and the error names the front's point in full
// (x, y, z), not its projection on the xy plane.
#[test]
fn a_zone_in_the_sif_domain_of_a_3d_front_names_the_point_of_the_front() {
    let out = out_dir("zone-front-3d");
    let sc = scene("crack_penny_3d");
    let mut args = vec!["run", &sc, "--out", out.to_str().unwrap()];
    for s in [
        "mesh.cells=[10,10,20]",
        "meshfree.spacing=0.03636363636363636",
        "meshfree.cells=[12,12,12]",
        "material.zone=[{min = [0.1, 0.1, -0.05], max = [0.6, 0.6, 0.05], E = 3000.0}]",
    ] {
        args.extend(["--set", s]);
    }
    fails_cleanly(2, &args, &out, &["crack[0]", "SIF domain", "another material"]);
    let o = mpirun(2, &args);
    let text = String::from_utf8_lossy(&o.stderr).to_string();
    let at = text.split("tip at [").nth(1).and_then(|t| t.split(']').next()).unwrap_or_else(|| panic!("{text}"));
    assert_eq!(at.split(',').count(), 3, "a 3D front point has three coordinates: {text}");
}

// Requirement (issue 12): a crack in a body of several materials. The SIFs
// take the material at the tip: the edge-cracked plate made all of a zone
// twice as stiff keeps K_I (it is loaded by tractions) and halves J; a zone
// far from the tip changes K_I a little; one inside the SIF domain is
// refused (bad_effect_input_is_refused_naming_the_key).
#[test]
fn a_crack_in_one_material_of_two_takes_the_material_at_its_tip() {
    let base = solve(2, "crack_edge_tension_2d", &out_dir("zone-crack-base"), &[], &[]);
    let stiff = solve(
        2,
        "crack_edge_tension_2d",
        &out_dir("zone-crack-all"),
        &["material.zone=[{min = [0.0, -2.0], max = [1.0, 2.0], E = 2000.0}]"],
        &[],
    );
    let far = solve(
        2,
        "crack_edge_tension_2d",
        &out_dir("zone-crack-far"),
        &["material.zone=[{min = [0.0, 1.0], max = [1.0, 2.0], E = 3000.0}]"],
        &[],
    );
    let t = |s: &Value| (f(&s["fracture"]["tips"][0], "K_I"), f(&s["fracture"]["tips"][0], "J"));
    let ((k0, j0), (k1, j1), (k2, _)) = (t(&base), t(&stiff), t(&far));
    println!("SENT: K_I {k0:.8} (E = 1000), {k1:.8} (all E = 2000), {k2:.8} (top half-metre E = 3000); J {j0:.6e}, {j1:.6e}");
    assert!(has_effect(&stiff, "material_zones") && has_effect(&stiff, "stress_intensity"));
    assert!((k1 - k0).abs() < 1e-8 * k0, "K_I does not depend on E under tractions: {k1} against {k0}");
    assert!((j1 - j0 / 2.0).abs() < 1e-8 * j0, "J = K²/E' halves: {j1} against {j0}");
    assert!((k2 - k0).abs() > 1e-4 * k0 && (k2 - k0).abs() < 0.01 * k0, "a far zone changes K_I a little: {k2} against {k0}");
}

// Requirement (issue 12, gallery 6): a 3D part from a Gmsh mesh with a
// crack near a fillet. The embedded crack opens (its faces part by far more
// than the uncracked bar stretches over the same gap) while beside it the
// field is continuous; without the crack it is plain FE, and the fillet
// concentrates the stress by Peterson's K_t ≈ 1.5 (D/d = 2, r/d = 0.3);
// 1 and 2 ranks agree. A box whose faces cut through the cells of an
// unstructured mesh is refused, naming a particle it leaves unheld.
#[test]
fn a_crack_near_a_fillet_opens_and_the_fillet_concentrates_stress() {
    let (one, two) = (out_dir("fillet-1"), out_dir("fillet-2"));
    solve(1, "crack_shaft_shoulder_3d", &one, &[], &[]);
    let s = solve(2, "crack_shaft_shoulder_3d", &two, &[], &[]);
    let plain = ["!meshfree", "!crack", "!coupling", "solver.preset=\"amg\"", "solver.rtol=1e-12"];
    let fe = solve(2, "crack_shaft_shoulder_3d", &out_dir("fillet-fe"), &plain, &[]);
    assert_eq!(fe["effects"].as_array().unwrap().len(), 3, "plain FE: {:?}", fe["effects"]);
    let jump = |s: &Value, k: usize| {
        let p = s["probes"].as_array().unwrap();
        p[2 * k + 1]["displacement"][0].as_f64().unwrap() - p[2 * k]["displacement"][0].as_f64().unwrap()
    };
    let (open, beside, uncracked) = (jump(&s, 0), jump(&s, 1), jump(&fe, 0));
    let kt = f(&fe, "norms.von_mises_max");
    println!("fillet: opening {open:.4e}, beside the crack {beside:.4e}, uncracked {uncracked:.4e}; K_t {kt:.3}");
    assert!(open > 10.0 * uncracked, "the crack opens: {open:e} against {uncracked:e}");
    assert!((beside - uncracked).abs() < 0.3 * uncracked, "continuous beside it: {beside:e} against {uncracked:e}");
    assert!((1.35..1.65).contains(&kt), "Peterson's K_t ≈ 1.5: {kt}");
    let d = compare(&one, &two, 1e-9);
    assert!(d < 1e-9, "1 and 2 ranks: {d}");
    let out = out_dir("fillet-unaligned");
    let sc = scene("fe_plate_hole_3d");
    let args = [
        "run",
        &sc,
        "--out",
        out.to_str().unwrap(),
        "--set",
        "meshfree={min = [5.0, 5.0, 0.0], max = [7.3, 7.3, 1.0], spacing = 0.25}",
        "--set",
        "coupling={layers = 1}",
        "--set",
        "solver.preset=\"direct\"",
    ];
    fails_cleanly(2, &args, &out, &["particle 0", "mesh faces"]);
}

// Requirement (issue 12, effects as units): springs along the normal of a
// curved boundary. A thick cylinder (`fe_ring_foundation_2d`, a Gmsh
// quarter ring) under internal pressure on normal springs meets Lamé's
// u_r(a) and u_r(b) within 0.3 % on 1 and 2 ranks (the traction an
// expression that is infinite at the origin, off the body); a normal spring
// on a straight edge holds its normal only, so the bar on it floats.
#[test]
fn a_ring_on_an_elastic_foundation_matches_lame() {
    let (ua, ub) = (1.214420062695925e-3, 5.705329153605017e-4);
    for ranks in [1, 2] {
        let s = solve(ranks, "fe_ring_foundation_2d", &out_dir(&format!("ring-{ranks}")), &[], &[]);
        assert!(has_effect(&s, "springs"), "{:?}", s["effects"]);
        let p = s["probes"].as_array().unwrap();
        let r = |k: usize| {
            let d = &p[k]["displacement"];
            d[0].as_f64().unwrap().hypot(d[1].as_f64().unwrap())
        };
        let (ea, eb, ed) = (r(0) / ua - 1.0, r(1) / ub - 1.0, r(2) / ua - 1.0);
        println!("{ranks} rank(s): u_r(a) {:+.3} %, u_r(b) {:+.3} %, at 45° {:+.3} %", 100.0 * ea, 100.0 * eb, 100.0 * ed);
        assert!(ea.abs() < 3e-3 && eb.abs() < 3e-3 && ed.abs() < 3e-3);
    }
    let out = out_dir("ring-floating");
    let sc = scene("fe_bar_springs_2d");
    fails_cleanly(
        1,
        &["run", &sc, "--out", out.to_str().unwrap(), "--set", "spring=[{boundary = \"xmin\", normal = 50.0}]"],
        &out,
        &["rigid"],
    );
}

/// A tip's J over its integration domains agrees within 1 %.
fn assert_j_independent_of_the_domain(t: &Value) {
    let js: Vec<f64> = t["domains"].as_array().unwrap().iter().map(|d| f(d, "J")).collect();
    let (lo, hi) = (js.iter().copied().fold(f64::INFINITY, f64::min), js.iter().copied().fold(0.0, f64::max));
    assert!(hi - lo < 0.01 * hi, "J over the domains {js:?}");
}

/// A 3D tip's K_I, K_II, K_III and J, and its J over the three domains.
fn front_figures(t: &Value) -> ([f64; 4], Vec<f64>) {
    let js = t["domains"].as_array().unwrap().iter().map(|d| f(d, "J")).collect();
    ([f(t, "K_I"), f(t, "K_II"), f(t, "K_III"), f(t, "J")], js)
}

// Requirement (issue 12): K_I, K_II and K_III along a 3D crack front. A
// straight front through a cube with the exact mixed-mode field on its
// faces (configs/mf_crack_front_3d.toml: Williams' K_I = 1, K_II = 0.5 and
// the antiplane K_III = 0.7; diffraction round the front): at δ = 1/15 each
// within 3 % (measured +1.8, +0.4, −0.3 %), every one closer than at
// δ = 1/11 (+2.2, +0.5, −0.7 %), J equal to (K_I² + K_II²)/E' + K_III²/2μ
// within 1 %, and the three domains' J within 3 % of each other; on 1 and 2
// ranks alike (README "Fracture in 3D" has the visibility criterion's).
#[test]
fn stress_intensity_factors_of_all_three_modes_along_a_straight_3d_front() {
    let want = [1.0, 0.5, 0.7];
    let coarse = solve(
        2,
        "mf_crack_front_3d",
        &out_dir("front-coarse"),
        &["meshfree.spacing=0.09090909090909091", "meshfree.cells=[12,12,12]"],
        &[],
    );
    let tips = coarse["fracture"]["tips"].as_array().unwrap();
    assert_eq!(tips.len(), 1, "one sample point: the front's midpoint");
    let (kc, _) = front_figures(&tips[0]);
    let mut fine = Vec::new();
    for ranks in [1, 2] {
        let s = solve(ranks, "mf_crack_front_3d", &out_dir(&format!("front-{ranks}")), &[], &[]);
        assert!(s["effects"].as_array().unwrap().iter().any(|e| e == "stress_intensity"), "{:?}", s["effects"]);
        let t = &s["fracture"]["tips"][0];
        let pos: Vec<f64> = t["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        assert_eq!(pos, vec![0.0, 0.0, 0.5], "the front's midpoint");
        let (k, js) = front_figures(t);
        println!(
            "{ranks} rank(s): K_I {:.5}, K_II {:.5}, K_III {:.5} (δ = 1/11: {:.5}, {:.5}, {:.5}); J over the domains {js:?}",
            k[0], k[1], k[2], kc[0], kc[1], kc[2]
        );
        for m in 0..3 {
            assert!((k[m] - want[m]).abs() < 0.03 * want[m], "mode {}: K {} against {}", m + 1, k[m], want[m]);
            assert!(
                (k[m] - want[m]).abs() < (kc[m] - want[m]).abs(),
                "mode {}: δ = 1/15 ({}) no closer than 1/11 ({})",
                m + 1,
                k[m],
                kc[m]
            );
        }
        let jk = f(t, "J_from_K");
        assert!((k[3] - jk).abs() < 0.01 * jk, "J {} against K²: {jk}", k[3]);
        let (lo, hi) = (js.iter().copied().fold(f64::INFINITY, f64::min), js.iter().copied().fold(0.0, f64::max));
        assert!(hi - lo < 0.03 * hi, "J over the domains {js:?}");
        fine.push(k);
    }
    for m in 0..4 {
        assert!((fine[0][m] - fine[1][m]).abs() <= 1e-8 * fine[0][m].abs(), "1 and 2 ranks: {fine:?}");
    }
}

// Requirement (issue 12): a handbook solution in 3D, the penny crack
// (configs/crack_penny_3d.toml: a = 0.2 in a cube 5 radii wide, a quarter
// by symmetry). K_I = 2σ√(a/π) for an infinite body (Sneddon) within 3 %
// at the three rim points a tube domain fits round (measured −1.1, −2.0,
// −1.1 %), K_II and K_III under 1 % of it, the 22.5° and 67.5° points
// equal (symmetry about the diagonal), and the opening at the centre
// Sneddon's 8(1 − ν²)σ√(a² − r²)/(πE), plus the stretch between the
// probes, within 5 %; on 1 and 2 ranks alike. With no region named, the
// one femfree places round the disc gives K_I within 3 % too.
#[test]
fn a_penny_crack_has_the_handbook_stress_intensity_factor() {
    let (a, e, nu) = (0.2_f64, 1000.0, 0.3);
    let k_ref = 2.0 * (a / std::f64::consts::PI).sqrt();
    let mut ks = Vec::new();
    for ranks in [1, 2] {
        let s = solve(ranks, "crack_penny_3d", &out_dir(&format!("penny-{ranks}")), &[], &[]);
        assert!(s["effects"].as_array().unwrap().iter().any(|e| e == "stress_intensity"), "{:?}", s["effects"]);
        let tips = s["fracture"]["tips"].as_array().unwrap();
        assert_eq!(tips.len(), 3, "the rim points at 22.5°, 45° and 67.5°");
        let k: Vec<[f64; 4]> = tips.iter().map(|t| front_figures(t).0).collect();
        for (t, k) in tips.iter().zip(&k) {
            let p: Vec<f64> = t["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            println!(
                "{ranks} rank(s): at {p:?}: K_I {:.5} ({:+.2} % against {k_ref:.5}), K_II {:.1e}, K_III {:.1e}",
                k[0],
                100.0 * (k[0] / k_ref - 1.0),
                k[1],
                k[2]
            );
            assert!((p[0].hypot(p[1]) - a).abs() < 1e-12 && p[2] == 0.0, "{p:?} on the rim");
            assert!((k[0] - k_ref).abs() < 0.03 * k_ref, "K_I {} against {k_ref}", k[0]);
            assert!(k[1].abs() < 0.01 * k_ref && k[2].abs() < 0.01 * k_ref, "K_II {}, K_III {}", k[1], k[2]);
        }
        assert!((k[0][0] - k[2][0]).abs() < 1e-8 * k_ref, "symmetric about the diagonal: {} against {}", k[0][0], k[2][0]);
        let p = s["probes"].as_array().unwrap();
        let (up, dn) = (&p[0], &p[1]);
        let opening = up["displacement"][2].as_f64().unwrap() - dn["displacement"][2].as_f64().unwrap();
        let r = 0.02_f64.hypot(0.02);
        let want = 8.0 * (1.0 - nu * nu) * (a * a - r * r).sqrt() / (std::f64::consts::PI * e) + 0.02 / e;
        println!("{ranks} rank(s): opening {opening:.5e} against {want:.5e}");
        assert!((opening - want).abs() < 0.05 * want, "opening {opening:e} against {want:e}");
        ks.push(k);
    }
    for (a, b) in ks[0].iter().zip(&ks[1]) {
        assert!((a[0] - b[0]).abs() < 1e-9 * a[0], "1 and 2 ranks: {a:?} against {b:?}");
    }
    // no region named: femfree places one round the part of the disc inside
    // the body (measured −0.5, +0.7, −0.5 %)
    let sets = ["!meshfree", "!coupling", "meshfree={spacing = 0.03, margin = 3, gauss = 3}"];
    let s = solve(2, "crack_penny_3d", &out_dir("penny-placed"), &sets, &[]);
    assert_eq!(s["meshfree_region"]["placed"], Value::Bool(true));
    let tips = s["fracture"]["tips"].as_array().unwrap();
    assert_eq!(tips.len(), 3);
    for t in tips {
        let k = f(t, "K_I");
        println!("placed region: K_I {k:.5} ({:+.2} %)", 100.0 * (k / k_ref - 1.0));
        assert!((k - k_ref).abs() < 0.03 * k_ref, "placed: K_I {k} against {k_ref}");
    }
}

// Requirement (hard case): a Gauss point on a crack does not bridge it.
// `mf_crack_2d` with 21 background cells and 3 points per direction puts
// the middle points of a row of cells on the crack (y = 0.5): the crack
// opens as with 40 cells of 4 points (within 5 %; measured −2.2 %), where
// it used to stay nearly shut (2.7e-4 against 7.3e-3); on 1 and 2 ranks.
#[test]
fn a_gauss_point_on_a_crack_does_not_bridge_it() {
    let opening = |s: &Value| {
        let p = s["probes"].as_array().unwrap();
        p[0]["displacement"][1].as_f64().unwrap() - p[1]["displacement"][1].as_f64().unwrap()
    };
    let reference = opening(&solve(2, "mf_crack_2d", &out_dir("bridge-ref"), &["meshfree.cells=[40,40]"], &[]));
    let mut got = Vec::new();
    for ranks in [1, 2] {
        let s = solve(ranks, "mf_crack_2d", &out_dir(&format!("bridge-{ranks}")), &["meshfree.cells=[21,21]", "meshfree.gauss=3"], &[]);
        let o = opening(&s);
        println!("{ranks} rank(s): opening {o:.5e} against {reference:.5e} (40 cells, 4 points)");
        assert!((o - reference).abs() < 0.05 * reference, "opening {o:e} against {reference:e}");
        got.push(o);
    }
    assert!((got[0] - got[1]).abs() < 1e-9 * got[0], "1 and 2 ranks: {got:?}");
}
