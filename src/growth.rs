//! Quasi-static crack growth without remeshing (2D, `[growth]`).
//!
//! Each step is a whole run of the scene with the cracks as they now are:
//! the meshfree region is placed anew around them (`scene::place`), so it
//! follows the tips; the FE cells it now covers leave Ω_I, the overlap band
//! is rebuilt and the particles fill the new region, while the FE mesh
//! itself stays as it is. After each step every tip advances by
//! `increment` in the direction of the maximum hoop stress (Erdogan and
//! Sih 1963): in the tip's frame, at the angle
//!
//!   θ_c = 2 arctan[(K_I − √(K_I² + 8 K_II²)) / (4 K_II)],
//!
//! which is 0 under pure mode I and −70.53° under pure positive mode II.
//! The steps are written to `steps/NNN/`, `fields.xdmf` plays them as a time
//! series, `path.svg` and `path.png` draw the path, and `summary.json` is
//! the last step's with `fracture.steps` and `fracture.paths`.
use serde::{Deserialize, Serialize};

use crate::output::{self, Staging};
use crate::parallel::Ctx;
use crate::scene::{MeshSpec, Scene};
use crate::summary::Summary;
use crate::{Error, RunArgs};

#[derive(Debug, thiserror::Error, strum::IntoStaticStr)]
pub enum GrowthError {
    #[error("growth step {step}: the tip of crack[{crack}] would reach {point:?}, outside the body {min:?}..{max:?}; give fewer growth.steps or a smaller growth.increment")]
    LeavesBody { step: usize, crack: usize, point: [f64; 2], min: [f64; 2], max: [f64; 2] },
    #[error("growth step {step}: no crack tip left to grow (every crack end lies on the body's boundary)")]
    NoTip { step: usize },
    #[error("growth step {step}: the stress intensity factors of crack[{crack}] are not finite numbers; check the loads and the region")]
    NotFinite { step: usize, crack: usize },
}

/// The kink angle θ_c of the maximum hoop stress criterion, in radians,
/// counter-clockwise from the tip's direction.
pub fn kink_angle(k_i: f64, k_ii: f64) -> f64 {
    if k_ii == 0.0 {
        return 0.0;
    }
    2.0 * ((k_i - (k_i * k_i + 8.0 * k_ii * k_ii).sqrt()) / (4.0 * k_ii)).atan()
}

/// One tip at one step: its figures and the kink it then took.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepTip {
    #[serde(flatten)]
    pub tip: crate::fracture::Tip,
    /// The kink angle θ_c (degrees) the tip turned by after this step (None
    /// at the last, and for a closed tip).
    pub kink_deg: Option<f64>,
}

/// One growth step's tips.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Step {
    pub step: usize,
    pub tips: Vec<StepTip>,
}

/// The crack polylines (as given, 2D) after one more step: each tip of
/// `tips` that is open (K_I > 0) advances by `da` along its direction
/// turned by θ_c; a closed tip (K_I ≤ 0: its faces press together) stays.
/// Returns each tip's kink angle and new position (None: it stayed), in the
/// order of `tips`.
fn advance(polylines: &mut [Vec<[f64; 3]>], tips: &[crate::fracture::Tip], da: f64) -> Vec<Option<(f64, [f64; 3])>> {
    let mut moved = Vec::with_capacity(tips.len());
    for t in tips {
        if t.k_i <= 0.0 {
            moved.push(None);
            continue;
        }
        let th = kink_angle(t.k_i, t.k_ii);
        let (c, s) = (th.cos(), th.sin());
        let e = t.direction;
        let d = [c * e[0] - s * e[1], s * e[0] + c * e[1]];
        let next = [t.position[0] + da * d[0], t.position[1] + da * d[1], 0.0];
        let line = &mut polylines[t.crack];
        let dist = |p: &[f64; 3]| (p[0] - t.position[0]).hypot(p[1] - t.position[1]);
        if dist(&line[0]) < dist(&line[line.len() - 1]) {
            line.insert(0, next);
        } else {
            line.push(next);
        }
        moved.push(Some((th, next)));
    }
    moved
}

/// The `--set` value of a polyline: `[[x, y], ...]`.
fn points_toml(line: &[[f64; 3]]) -> String {
    let pts: Vec<String> = line.iter().map(|p| format!("[{:?}, {:?}]", p[0], p[1])).collect();
    format!("[{}]", pts.join(", "))
}

/// Runs the growth of `scene` (collective): steps 0..=steps, each a whole
/// run, all written into one staging folder and moved into place at the end.
pub fn grow(ctx: &Ctx, args: &RunArgs, scene: &Scene) -> Result<Summary, Error> {
    let g = scene.growth.expect("a growth scene");
    let t0 = std::time::Instant::now();
    // the body's box: a tip leaving it ends the growth (a tip that runs into
    // a hole of a Gmsh mesh is refused by the next step's validation)
    let (lo, hi) = match &scene.mesh {
        Some(MeshSpec::Box { min, max, .. }) => (*min, *max),
        Some(MeshSpec::Gmsh { file }) => {
            // read on rank 0 alone, its bounds sent
            let read = if ctx.rank == 0 {
                crate::mesh::read_gmsh(file).map(|m| m.bounds().into()).map_err(Error::from)
            } else {
                Ok([[0.0; 3]; 2])
            };
            let mut b: [[f64; 3]; 2] = ctx.agree(read)?;
            ctx.broadcast_slice(b.as_flattened_mut());
            (b[0], b[1])
        }
        None => unreachable!("validated: growth places its region on a mesh"),
    };
    let (lo, hi) = (&lo, &hi);
    let mut staging = ctx.agree(Staging::begin(ctx, &scene.output_dir).map_err(Error::from))?;
    let steps_dir = staging.part("steps");
    let mut polylines: Vec<Vec<[f64; 3]>> = scene.cracks.iter().map(|c| c.given.clone()).collect();
    let mut steps: Vec<Step> = Vec::new();
    let mut series = Vec::new();
    let mut last: Option<Summary> = None;
    let mut regions = Vec::new();
    for k in 0..=g.steps {
        let mut a = args.clone();
        a.set.push("!growth".into());
        for (i, line) in polylines.iter().enumerate() {
            a.set.push(format!("crack.{i}.points={}", points_toml(line)));
        }
        let dir = steps_dir.join(format!("{k:03}"));
        a.out = Some(dir.clone());
        a.quiet = true;
        // a step's error names the step: its cracks are the grown ones, not the file's
        let s = crate::load_scene(ctx, &a).and_then(|step| crate::run_once(ctx, &a, step)).map_err(|e| match e {
            Error::Agreed { rank, kind, message } => {
                Error::Agreed { rank, kind, message: format!("growth step {k} (the cracks as grown so far): {message}") }
            }
            e => e,
        })?;
        let tips = s.fracture.as_ref().map(|f| f.tips.clone()).unwrap_or_default();
        if tips.is_empty() {
            return Err(Error::from(GrowthError::NoTip { step: k }).agreed(ctx));
        }
        if let Some(t) = tips.iter().find(|t| !(t.k_i.is_finite() && t.k_ii.is_finite())) {
            return Err(Error::from(GrowthError::NotFinite { step: k, crack: t.crack }).agreed(ctx));
        }
        let moved = if k < g.steps { advance(&mut polylines, &tips, g.increment) } else { Vec::new() };
        let step = Step {
            step: k,
            tips: tips
                .iter()
                .enumerate()
                .map(|(i, t)| StepTip { tip: t.clone(), kink_deg: moved.get(i).copied().flatten().map(|(th, _)| th.to_degrees()) })
                .collect(),
        };
        if !args.quiet && ctx.rank == 0 {
            for StepTip { tip: t, kink_deg } in &step.tips {
                println!(
                    "femfree: step {k:>3}/{}  crack[{}] tip {:.4?}: K_I {:.5e}, K_II {:.5e}{}",
                    g.steps,
                    t.crack,
                    &t.position[..2],
                    t.k_i,
                    t.k_ii,
                    kink_deg.map_or(String::new(), |d| format!(", turns {d:+.2}°"))
                );
            }
        }
        let tol = 1e-12 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
        for (t, (_, p)) in tips.iter().zip(&moved).filter_map(|(t, m)| m.as_ref().map(|m| (t, m))) {
            if (0..2).any(|q| p[q] <= lo[q] + tol || p[q] >= hi[q] - tol) {
                let (point, min, max) = ([p[0], p[1]], [lo[0], lo[1]], [hi[0], hi[1]]);
                // every rank holds the same tips (the SIFs are summed over the ranks)
                return Err(Error::from(GrowthError::LeavesBody { step: k + 1, crack: t.crack, point, min, max }).agreed(ctx));
            }
        }
        steps.push(step);
        let text = if ctx.rank == 0 {
            std::fs::read_to_string(dir.join("fields.xdmf"))
                .map_err(|e| Error::from(output::OutputError::Read { path: dir.join("fields.xdmf"), msg: e.to_string() }))
        } else {
            Ok(String::new())
        };
        series.push((k as f64, format!("steps/{k:03}/"), ctx.agree(text)?));
        if let Some(r) = &s.meshfree_region {
            regions.push(match &r.patches[..] {
                [] => vec![([r.min[0], r.min[1]], [r.max[0], r.max[1]])],
                ps => ps.iter().map(|p| ([p.min[0], p.min[1]], [p.max[0], p.max[1]])).collect(),
            });
        }
        last = Some(s);
    }
    let mut summary = last.expect("at least one step");
    let f = summary.fracture.as_mut().expect("tips were found");
    f.steps = steps;
    let paths: Vec<Vec<[f64; 2]>> = polylines.iter().map(|l| l.iter().map(|p| [p[0], p[1]]).collect()).collect();
    f.paths = paths.clone();
    summary.effects.push("crack_growth".into());
    summary.time_s.total = ctx.max(t0.elapsed().as_secs_f64());
    let [xdmf, json, svg, png] = ["fields.xdmf", "summary.json", "path.svg", "path.png"].map(|n| staging.part(n));
    // a plain run's field file, if the folder held one (the steps hold theirs)
    staging.stale("fields.h5");
    let written = if ctx.rank == 0 {
        let series: Vec<(f64, &str, &str)> = series.iter().map(|(t, p, x)| (*t, p.as_str(), x.as_str())).collect();
        let given: Vec<Vec<[f64; 2]>> = scene.cracks.iter().map(|c| c.given.iter().map(|p| [p[0], p[1]]).collect()).collect();
        let title = format!("{}: {} growth steps of {}", scene.name, g.steps, g.increment);
        let picture = crate::study::plot::crack_paths(&title, ([lo[0], lo[1]], [hi[0], hi[1]]), &regions, &given, &paths);
        let wr = |path: &std::path::Path, bytes: &[u8]| {
            std::fs::write(path, bytes).map_err(|e| output::OutputError::Write { path: path.to_path_buf(), msg: e.to_string() })
        };
        wr(&xdmf, output::time_series_xdmf(&series).as_bytes())
            .and_then(|_| wr(&json, serde_json::to_string_pretty(&summary).expect("summary serialises").as_bytes()))
            .and_then(|_| wr(&svg, picture.as_bytes()))
            .and_then(|_| {
                let bytes =
                    crate::study::plot::png(&picture).map_err(|e| output::OutputError::Write { path: png.clone(), msg: e.to_string() })?;
                wr(&png, &bytes)
            })
    } else {
        Ok(())
    };
    ctx.agree(written.map_err(Error::from))?;
    ctx.agree(staging.commit().map_err(Error::from))?;
    if !args.quiet && ctx.rank == 0 {
        println!(
            "femfree: wrote {}/fields.xdmf (the {} steps as a time series: open it in ParaView), steps/ and summary.json",
            scene.output_dir.display(),
            g.steps + 1
        );
    }
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_kink_angle_is_zero_in_mode_one_and_70_5_degrees_in_mode_two() {
        assert_eq!(kink_angle(1.0, 0.0), 0.0);
        assert!((kink_angle(0.0, 1.0).to_degrees() + 70.528_779).abs() < 1e-5, "{}", kink_angle(0.0, 1.0).to_degrees());
        assert!((kink_angle(0.0, -1.0).to_degrees() - 70.528_779).abs() < 1e-5);
        // K_II > 0 turns the crack clockwise; small K_II: θ_c ≈ −2 K_II / K_I
        let t = kink_angle(1.0, 1e-4);
        assert!((t + 2e-4).abs() < 1e-9, "{t}");
    }

    #[test]
    fn a_tip_advances_at_its_kink_angle_from_the_right_end() {
        let tip = crate::fracture::Tip {
            crack: 0,
            position: [0.5, 1.0, 0.0],
            direction: [1.0, 0.0, 0.0],
            k_i: 1e-3,
            k_ii: 1.0,
            k_iii: None,
            tangent: None,
            j: 0.0,
            j_from_k: 0.0,
            domains: Vec::new(),
        };
        let mut lines = vec![vec![[0.0, 1.0, 0.0], [0.5, 1.0, 0.0]]];
        let (th, p) = advance(&mut lines, std::slice::from_ref(&tip), 0.1)[0].expect("K_I > 0: the tip grows");
        assert_eq!(lines[0].len(), 3);
        assert_eq!(lines[0][2], p, "the end at the tip grew");
        assert!((p[0] - (0.5 + 0.1 * th.cos())).abs() < 1e-15 && (p[1] - (1.0 + 0.1 * th.sin())).abs() < 1e-15, "{p:?}");
        assert!(p[1] < 1.0, "positive K_II turns the crack clockwise");
        // a closed tip stays
        let closed = crate::fracture::Tip { k_i: -0.5, ..tip };
        assert!(advance(&mut lines, &[closed], 0.1)[0].is_none());
        assert_eq!(lines[0].len(), 3);
    }
}
