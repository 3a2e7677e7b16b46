//! `catena sim ...`: simulator tools (owner: SIM-WORLD).
//!
//! - `render --world W --frames N --out DIR [--seed S]`: PNGs of the polar FLS frame, the
//!   Cartesian fan, the multibeam scan and a top-down map, with the vehicle moving along the
//!   chain; identical bytes for the same seed; nothing is written on error.
//! - `validate WORLD...`: check world files / built-in names, every error located; exit 1 if
//!   any is invalid.
//! - `worlds`: the built-in worlds.
//! - `footprint [--world W]`: where the FLS sees a flat seabed for a range of altitudes.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context};
use catena_sim::truth::{flat_seabed_footprint, write_atomic};
use catena_sim::viz;
use catena_sim::world::{World, BUILTIN};

#[derive(clap::Subcommand)]
pub enum SimCommand {
    /// Render FLS frames (polar and Cartesian), multibeam scans and a map to PNG files.
    Render(RenderArgs),
    /// Validate world files or built-in world names; every error is located (file:line:col).
    Validate(ValidateArgs),
    /// List the built-in worlds.
    Worlds,
    /// Print the FLS seabed footprint versus vehicle altitude for a world's FLS settings.
    Footprint(FootprintArgs),
}

#[derive(clap::Args)]
pub struct RenderArgs {
    /// Built-in world name or world file.
    #[arg(long)]
    pub world: String,
    /// Number of frames (1..=500).
    #[arg(long, default_value_t = 4)]
    pub frames: usize,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Run seed (sensor noise); default: the world's seed.
    #[arg(long)]
    pub seed: Option<u64>,
}

#[derive(clap::Args)]
pub struct ValidateArgs {
    /// World files or built-in names.
    #[arg(required = true)]
    pub worlds: Vec<String>,
}

#[derive(clap::Args)]
pub struct FootprintArgs {
    /// Built-in world name or world file whose FLS settings to use.
    #[arg(long, default_value = "harbor-horizontal")]
    pub world: String,
}

pub fn run(c: SimCommand) -> anyhow::Result<ExitCode> {
    match c {
        SimCommand::Render(a) => render(a),
        SimCommand::Validate(a) => validate(a),
        SimCommand::Worlds => {
            for (name, _) in BUILTIN {
                let w = World::builtin(name)?;
                outln!("{name:28} {}", w.description);
            }
            Ok(ExitCode::SUCCESS)
        }
        SimCommand::Footprint(a) => footprint(a),
    }
}

fn load(name: &str) -> anyhow::Result<World> {
    World::resolve(name).map_err(|e| anyhow::anyhow!("{e}"))
}

fn validate(a: ValidateArgs) -> anyhow::Result<ExitCode> {
    let mut bad = 0;
    for name in &a.worlds {
        match World::resolve(name) {
            Ok(w) => outln!(
                "ok   {name}: '{}', {} m deep, {} links, {} objects",
                w.name,
                w.water_depth_m,
                w.scene.links.len(),
                w.scene.objects.len()
            ),
            Err(e) => {
                bad += 1;
                for line in e.lines() {
                    eprintln!("{line}");
                }
                eprintln!("FAIL {name}: {} problem(s)", e.lines().len());
            }
        }
    }
    Ok(if bad == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn footprint(a: FootprintArgs) -> anyhow::Result<ExitCode> {
    let w = load(&a.world)?;
    let f = &w.sensors.fls;
    let mount_z = f.mounting_position_body_m[2];
    let fov = {
        let b = f.beam_bearing_rad();
        let (lo, hi) = b
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, c), &x| {
                (a.min(x), c.max(x))
            });
        hi - lo
    };
    outln!(
        "FLS tilt {:.1} deg, aperture {:.1} deg, window {}-{} m, mounted {:.2} m below the vehicle origin",
        f.tilt_rad().to_degrees(),
        f.elevation_aperture_rad.to_degrees(),
        f.range_start_m,
        f.range_end_m,
        mount_z
    );
    outln!("vehicle_alt_m  sonar_alt_m  slant_m        ground_ahead_of_sonar_m  width_near_far_m  window_used");
    let mut h = 0.6;
    while h <= 2.0 + 1e-9 {
        let s = h - mount_z;
        match flat_seabed_footprint(
            s,
            f.tilt_rad(),
            f.elevation_aperture_rad,
            (f.range_start_m, f.range_end_m),
            fov,
        ) {
            Some(fp) => outln!(
                "{h:13.2}  {s:11.2}  {:5.2}-{:5.2}    {:5.2}-{:5.2}              {:4.2}-{:4.2}         {:3.0} %",
                fp.slant_near_m,
                fp.slant_far_m,
                fp.ground_near_m,
                fp.ground_far_m,
                fp.width_near_m,
                fp.width_far_m,
                fp.window_fraction * 100.0
            ),
            None => outln!("{h:13.2}  {s:11.2}  seabed outside the window"),
        }
        h += 0.1;
    }
    Ok(ExitCode::SUCCESS)
}

fn render(a: RenderArgs) -> anyhow::Result<ExitCode> {
    if !(1..=500).contains(&a.frames) {
        bail!("--frames {} is outside the allowed range 1..=500", a.frames);
    }
    let world = load(&a.world)?;
    let seed = a.seed.unwrap_or(world.seed);
    // Everything is rendered in memory first: on any error nothing is written.
    let files = viz::render_files(&world, a.frames, seed)?;
    write_all(&a.out, &files)?;
    outln!(
        "wrote {} files for {} frame(s) of '{}' (seed {seed}) to {}",
        files.len(),
        a.frames,
        world.name,
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

fn write_all(dir: &Path, files: &[(String, Vec<u8>)]) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (name, bytes) in files {
        let p = dir.join(name);
        write_atomic(&p, bytes).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}
