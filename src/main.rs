//! `snug`: the command line of the coupled cloth / soft-tissue scene runner (the library
//! [`snug`] does the work; this parses the arguments, prints and sets the exit code).

/// `println!` that ignores a closed stdout (`snug table1 | head` must not panic).
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` that ignores a closed stdout.
macro_rules! say_raw {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::io::Write as _;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use snug::{RunOptions, Scene, body, garment, table1};

/// Coupled cloth and soft-tissue simulation.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scene and write report.json, OBJ frames, tissue.vtu, PNG maps, animation.glb and
    /// index.html (the fit-report page).
    Run {
        /// The scene file (RON).
        scene: PathBuf,
        /// Output directory (default out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override the number of steps.
        #[arg(long)]
        steps: Option<usize>,
        /// The same garment on a rigid body (paper Fig. 5a/6a baseline).
        #[arg(long)]
        no_skin: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Validate a scene (parse, meshes, parameters) without running it.
    Check {
        /// The scene file.
        scene: PathBuf,
    },
    /// Compare two runs' output folders: a page with both side by side and the difference map.
    Compare {
        /// The first run's output folder (A).
        a: PathBuf,
        /// The second run's output folder (B).
        b: PathBuf,
        /// Output directory (default compare-<A>-<B> next to A).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Run the paper's scenes and print the Table 1 analogue.
    Table1 {
        /// Also write the table as Markdown.
        #[arg(long)]
        markdown: Option<PathBuf>,
        /// Steps per scene (default 120).
        #[arg(long, default_value_t = 120)]
        steps: usize,
        /// Runs per scene, in rounds over the scenes; the table gives the median FPS and
        /// the range (default 1).
        #[arg(long, default_value_t = 1)]
        repeat: usize,
        /// Only these scenes (comma-separated file stems, e.g. `bracelet,skirt-all-regions`).
        #[arg(long, value_delimiter = ',')]
        only: Vec<String>,
    },
}

/// The exit code of a run that a signal stopped (128 + SIGINT, the shells' convention).
const INTERRUPTED: u8 = 130;

fn main() -> std::process::ExitCode {
    match real_main() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn real_main() -> Result<std::process::ExitCode> {
    let cli = Cli::parse();
    let stop = Arc::new(AtomicBool::new(false));
    {
        // The first SIGINT or SIGTERM stops the run at its next step, which then writes its
        // outputs; a second one ends the process at once.
        let s = stop.clone();
        let _ = ctrlc::set_handler(move || {
            if s.swap(true, Ordering::Relaxed) {
                std::process::exit(i32::from(INTERRUPTED));
            }
        });
    }
    match cli.command {
        None => run_scene(
            PathBuf::from("scenes/bracelet.ron"),
            Some(PathBuf::from("out")),
            None,
            false,
            false,
            stop,
        ),
        Some(Command::Run {
            scene,
            out,
            steps,
            no_skin,
            quiet,
        }) => run_scene(scene, out, steps, no_skin, quiet, stop),
        Some(Command::Check { scene }) => {
            let s = Scene::load(&scene)?;
            let memory = snug::memory::estimate(&s)?;
            snug::memory::check_fits(&memory)?;
            let (body, figure) = body::build_figure(&s)?;
            let (cloth_n, fit, shell) = if s.garment.is_some() {
                let (cloth, fit, shell) = garment::build_cloth_fitted(&s, &body)?;
                (cloth.x.len(), fit, shell)
            } else {
                (0, None, None)
            };
            say!(
                "{}: ok — {} tets, {} skin vertices ({} free), {} cloth vertices",
                scene.display(),
                body.mesh.tets.len(),
                body.mesh.surface_vertices,
                body.free_vertex_count(),
                cloth_n
            );
            say!("estimated peak memory: {:.0} MB", memory.mb());
            if let Some(f) = &figure {
                say!(
                    "motion: bound to the rig; the worst sampled pose's skinned rest inverts {} \
                     tets (left to the simulation)",
                    f.worst_inverted_rest_tets()
                );
            }
            if let Some(f) = fit {
                say!(
                    "fitted band: body girth {:.4} m, rest circumference {:.4} m, generated at \
                     radius {:.4} m around {:.4?}, fit-in from {:.3}×",
                    f.body_girth_m,
                    f.rest_circumference_m,
                    f.generated_radius_m,
                    f.centre,
                    f.fit_in_initial_scale
                );
            }
            if let Some(f) = shell.filter(|f| f.start_stretch_max.is_some()) {
                say!(
                    "started on the body: {} vertices, {} moved out along their rays and {} \
                     along the skin normal to {:.4} m off the skin (max move {:.4} m); the \
                     fit-in reshapes them to the pattern (largest start stretch {:.2})",
                    f.vertices,
                    f.pushed_along_rays,
                    f.pushed_out,
                    f.clearance_m,
                    f.max_push_m,
                    f.start_stretch_max.unwrap_or(1.0)
                );
            } else if let Some(f) = shell {
                say!(
                    "fitted shell: {} vertices, {} pushed out to {:.4} m off the skin (max push \
                     {:.4} m, closest before {:?} m), rest scale {:.4}",
                    f.vertices,
                    f.pushed_out,
                    f.clearance_m,
                    f.max_push_m,
                    f.min_distance_before_m,
                    f.rest_scale
                );
            }
            if body.mesh.repair.changed_anything() {
                say!("layer repair: {:?}", body.mesh.repair);
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Some(Command::Compare { a, b, out }) => {
            let c = snug::compare::write_compare(&a, &b, out.as_deref())?;
            if let Some(why) = &c.no_difference {
                eprintln!("no difference map: {why}");
            }
            say!("wrote {}", c.page.display());
            Ok(std::process::ExitCode::SUCCESS)
        }
        Some(Command::Table1 {
            markdown,
            steps,
            repeat,
            only,
        }) => {
            let md = table1::table1(
                &table1::Table1Options {
                    steps,
                    repeat,
                    only: &only,
                },
                stop,
            )?;
            say_raw!("{md}");
            if let Some(m) = markdown {
                snug::output_dir::write_atomic(&m, |w| w.write_all(md.as_bytes()))?;
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
    }
}

fn run_scene(
    path: PathBuf,
    out: Option<PathBuf>,
    steps: Option<usize>,
    no_skin: bool,
    quiet: bool,
    stop: Arc<AtomicBool>,
) -> Result<std::process::ExitCode> {
    let s = Scene::load(&path)?;
    let out =
        out.unwrap_or_else(|| PathBuf::from("out").join(snug::output_dir::safe_name(&s.name)));
    let opts = RunOptions {
        steps,
        no_skin,
        quiet,
        no_pictures: false,
    };
    let r = snug::run(&s, Some(&out), &opts, stop)
        .with_context(|| format!("running {}", path.display()))?;
    let rep = &r;
    say!(
        "{}: {} steps in {:.2} s ({:.1} steps/s), {} tets, {} cloth vertices",
        rep.scene,
        rep.steps,
        rep.wall_seconds,
        rep.steps_per_second,
        rep.tets,
        rep.cloth_vertices
    );
    say!(
        "  volume change {:+.3} %, tet ratio [{:.3}, {:.3}], max penetration {:.2} mm, {} contacts, peak pressure {:.2} kPa",
        100.0 * rep.volume.total_change_rel,
        rep.volume.tet_ratio_min,
        rep.volume.tet_ratio_max,
        1e3 * rep.contact.max_penetration_m,
        rep.contact.contacts_last_step,
        rep.contact.max_pressure_kpa
    );
    match &rep.garment {
        Some(g) => {
            say!(
                "  skin indentation {:.2} mm, bulge {:.2} mm, garment max strain {:.1} %",
                1e3 * rep.skin.max_indentation_m,
                1e3 * rep.skin.max_bulge_m,
                100.0 * g.max_strain
            );
            if let Some(s) = &g.slip {
                say!(
                    "  garment slip over the body since t = {:.2} s: mean {:.1} mm, net {:.1} mm",
                    s.from_t_s,
                    1e3 * s.mean_m,
                    1e3 * s.net_m
                );
            }
        }
        None => say!(
            "  skin displacement from the skinned pose: in {:.2} mm, out {:.2} mm",
            1e3 * rep.skin.max_indentation_m,
            1e3 * rep.skin.max_bulge_m
        ),
    }
    for l in &rep.landmarks {
        if let Some(a) = &l.mean {
            say!(
                "  {} relative to {}: {:.1} cm per stride (vertical {:.1}, medio-lateral {:.1}, antero-posterior {:.1})",
                l.name,
                l.bone,
                1e2 * a.resultant_m,
                1e2 * a.vertical_m,
                1e2 * a.medio_lateral_m,
                1e2 * a.antero_posterior_m
            );
        }
    }
    say!("  wrote {}", out.display());
    if rep.interrupted {
        eprintln!(
            "interrupted: the outputs hold the state at step {}",
            rep.steps
        );
        return Ok(std::process::ExitCode::from(INTERRUPTED));
    }
    Ok(std::process::ExitCode::SUCCESS)
}
