//! The `femfree` command line. Run it under MPI:
//! `mpirun -n 2 target/release/femfree run configs/fe_cube.toml`.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use femfree::parallel::{self, Ctx};
use femfree::{petsc, Error, RunArgs};

#[derive(Parser, Debug)]
#[command(
    name = "femfree",
    version,
    about = "FE + meshfree (MLS) elasticity on PETSc and MPI",
    after_help = "PETSc options (single dash, e.g. -ksp_monitor -log_view -pc_type gamg) may follow the \
                  arguments; they reach PETSc's options database untouched and win over the scene's \
                  solver settings. Run in parallel with: mpirun -n 2 target/release/femfree run SCENE"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Solve a scene and write fields.h5, fields.xdmf and summary.json.
    Run {
        /// The scene file (TOML), e.g. configs/fe_cube.toml; without it, the
        /// built-in default scene (the 3D unit cube of configs/fe_cube.toml).
        scene: Option<PathBuf>,
        /// Output folder (default: the scene's output.dir, else out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a scene key, e.g. --set mesh.cells=[32,32,32] (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
        /// Memory each rank may use, e.g. 8G (default: the cgroup limit or
        /// MemAvailable, shared by the ranks of a node).
        #[arg(long, value_name = "BYTES")]
        max_memory: Option<String>,
    },
    /// Validate a scene and its mesh; print DOF counts and a memory estimate.
    Check {
        /// The scene file; without it, the built-in default scene.
        scene: Option<PathBuf>,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Memory each rank may use, e.g. 8G (see `run`).
        #[arg(long, value_name = "BYTES")]
        max_memory: Option<String>,
    },
    /// Run a study: a sweep of real solves; writes DIR/results.csv,
    /// DIR/report.md and SVG plots, and resumes where a previous call stopped.
    Study {
        /// What to study.
        kind: StudyKind,
        /// The study file (TOML), e.g. configs/studies/convergence_coupled_2d.toml.
        file: PathBuf,
        /// Output folder (default: out/study-<file name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// No progress lines.
        #[arg(long)]
        quiet: bool,
    },
    /// Compare the displacement of two finished runs (output folders).
    Compare {
        a: PathBuf,
        b: PathBuf,
        /// Fail (exit 1) when the relative difference exceeds this.
        #[arg(long, default_value_t = 1e-10)]
        tol: f64,
    },
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum StudyKind {
    /// Accuracy against time: error, DOFs, iterations and time per phase
    /// over refinement levels of several series (coupled, all-FE, all-MLS).
    Convergence,
    /// The discrete inf-sup constant β_h (dense Chapelle–Bathe test) over
    /// refinements: the paper's multiplier norm against the L² norm and
    /// pointwise collocation.
    Infsup,
    /// The stability suite: each case stays stable (converged, bounded
    /// iterations, finite, equal to MUMPS, error bounded) or fails with the
    /// expected message; exits 1 when a case does neither.
    Hardcases,
    /// Strong and weak scaling and cost against size from `mpirun -n P
    /// femfree run` runs, and METIS partition quality up to P = 1024. Run
    /// this one as a plain process, without mpirun.
    Scaling,
    /// Time per phase as medians over repeated runs of variants of a scene
    /// (overrides, or another femfree build), interleaved, with each
    /// variant's ratio to a baseline. Run it as a plain process, without
    /// mpirun.
    Bench,
}

/// Splits argv into femfree's arguments and PETSc's: a PETSc option starts
/// with a single dash and a letter; the words after it that do not start
/// with a dash are its values.
fn split_args(all: &[String]) -> (Vec<String>, Vec<String>) {
    let mut ours = Vec::new();
    let mut theirs = Vec::new();
    let mut in_petsc = false;
    for (i, a) in all.iter().enumerate() {
        let petsc_opt = a.len() > 2 && a.starts_with('-') && !a.starts_with("--") && a.as_bytes()[1].is_ascii_alphabetic();
        if i > 0 && petsc_opt {
            in_petsc = true;
            theirs.push(a.clone());
        } else if in_petsc && !a.starts_with('-') {
            theirs.push(a.clone());
        } else {
            in_petsc = false;
            ours.push(a.clone());
        }
    }
    (ours, theirs)
}

fn main() -> ExitCode {
    let all: Vec<String> = std::env::args().collect();
    let (ours, petsc_args) = split_args(&all);
    let cli = match Cli::try_parse_from(&ours) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    // the scaling study and the bench launch their own mpirun jobs: no MPI
    // in this process
    if let Cmd::Study { kind: kind @ (StudyKind::Scaling | StudyKind::Bench), file, out, quiet } = &cli.cmd {
        return plain_study(*kind, file, out.clone(), *quiet);
    }
    let Some(universe) = mpi::initialize() else {
        eprintln!("femfree: error: MPI could not be initialised");
        return ExitCode::from(1);
    };
    parallel::install_panic_hook();
    let ctx = Ctx::new(universe.world());
    // PETSc sees the program name and the PETSc options
    let pargs: Vec<String> = std::iter::once(all[0].clone()).chain(petsc_args.iter().cloned()).collect();
    let code = match cli.cmd {
        Cmd::Run { scene, out, set, quiet, max_memory } => match max_memory_arg(&ctx, max_memory) {
            Ok(max_memory) => with_petsc(&ctx, &pargs, || {
                femfree::run(&ctx, &RunArgs { scene, out, set, quiet, petsc: petsc_args.clone(), max_memory }).map(|_| ())
            }),
            Err(code) => code,
        },
        Cmd::Check { scene, set, max_memory } => match max_memory_arg(&ctx, max_memory) {
            Ok(max_memory) => report(&ctx, femfree::check(&ctx, &RunArgs { scene, set, max_memory, ..Default::default() })),
            Err(code) => code,
        },
        Cmd::Study { kind, file, out, quiet } => with_petsc(&ctx, &pargs, || study(&ctx, kind, &file, out, quiet, &petsc_args)),
        Cmd::Compare { a, b, tol } => report(&ctx, femfree::compare(&ctx, &a, &b, tol)),
    };
    drop(ctx);
    drop(universe);
    ExitCode::from(code)
}

/// `out` or `out/study-<file name>`.
fn study_dir(file: &std::path::Path, out: Option<PathBuf>) -> PathBuf {
    out.unwrap_or_else(|| {
        PathBuf::from(format!("out/study-{}", file.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()))
    })
}

/// `femfree study scaling | bench`, a plain process that starts its own
/// MPI jobs.
fn plain_study(kind: StudyKind, file: &std::path::Path, out: Option<PathBuf>, quiet: bool) -> ExitCode {
    let out = study_dir(file, out);
    let done = match kind {
        StudyKind::Bench => femfree::study::bench::run(file, &out, quiet).map(|_| "results.csv, report.md"),
        _ => femfree::study::scaling::run(file, &out, quiet)
            .map(|_| "results.csv, partition.csv, report.md, time_vs_ranks, time_vs_dofs, partition as .svg and .png"),
    };
    match done {
        Ok(files) => {
            println!("femfree: wrote {} ({files})", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("femfree: error: {e}");
            ExitCode::from(1)
        }
    }
}

/// `--max-memory`, parsed; a bad value is one error line from rank 0.
fn max_memory_arg(ctx: &Ctx, text: Option<String>) -> Result<Option<f64>, u8> {
    text.as_deref().map(femfree::memory::parse_bytes).transpose().map_err(|e| report(ctx, Err(Error::from(e).agreed(ctx))))
}

/// Runs `f` between PetscInitialize and PetscFinalize; its exit code.
fn with_petsc(ctx: &Ctx, pargs: &[String], f: impl FnOnce() -> Result<(), Error>) -> u8 {
    match petsc::Petsc::initialize(pargs) {
        Ok(guard) => {
            let code = report(ctx, f());
            drop(guard);
            code
        }
        Err(e) => report(ctx, Err(Error::from(e))),
    }
}

/// `femfree study convergence | infsup | hardcases` (collective).
fn study(ctx: &Ctx, kind: StudyKind, file: &std::path::Path, out: Option<PathBuf>, quiet: bool, petsc: &[String]) -> Result<(), Error> {
    let out = study_dir(file, out);
    let files = match kind {
        StudyKind::Convergence => {
            femfree::study::convergence(ctx, file, &out, quiet, petsc)?;
            "results.csv, report.md, error_vs_dofs, error_vs_time (and condition_vs_dofs) as .svg and .png"
        }
        StudyKind::Infsup => {
            femfree::study::infsup(ctx, file, &out, quiet)?;
            "results.csv, report.md, beta_vs_h.svg, beta_vs_h.png"
        }
        StudyKind::Hardcases => {
            femfree::study::hardcases::run(ctx, file, &out, quiet, petsc)?;
            "results.csv, report.md"
        }
        StudyKind::Scaling | StudyKind::Bench => unreachable!("run before MPI starts"),
    };
    if ctx.rank == 0 {
        println!("femfree: wrote {} ({files})", out.display());
    }
    Ok(())
}

/// One error line; a local error (not known to every rank) aborts the job.
fn report(ctx: &Ctx, r: Result<(), Error>) -> u8 {
    match r {
        Ok(()) => 0,
        Err(e) if e.is_collective() => {
            if ctx.rank == 0 {
                eprintln!("femfree: error: {e}");
            }
            1
        }
        Err(e) => {
            eprintln!("femfree: error (rank {}): {e}", ctx.rank);
            if ctx.size > 1 {
                use mpi::traits::Communicator;
                ctx.world.abort(1);
            }
            1
        }
    }
}
