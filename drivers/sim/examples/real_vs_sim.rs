//! Real vs simulated FLS statistics (issue 4, item 8).
//!
//! Reads a real ARIS recording (default `../shared/data/aris/sample.aris`: ARIS 1200,
//! telephoto lens, 48 beams x 2000 samples, 3.3-23.4 m), renders frames of an empty seabed
//! with the same beam table and sample spacing, and prints side by side, per range band: the
//! mean and spread of the u8 values, the speckle contrast (std/mean, of the u8 values and of
//! the linear intensity), the residual (speckle + noise) spread, skewness and lag-1
//! correlations, then the background histograms.
//!
//! The simulated scene is fitted, not tuned by hand: the sonar altitude and tilt are chosen
//! on a grid so that the mean range profile matches the recording best, and the system gain
//! is then offset by the mean difference. The noise model itself is the default one.
//!
//! ```text
//! cargo run -p catena-sim --example real_vs_sim [-- --aris FILE --frames N --seed S --png DIR]
//! ```

use std::error::Error;
use std::path::PathBuf;

use catena_aris::{ArisFile, BeamTable};
use catena_sim::fls::stats::{
    band_stats, frame_to_frame_correlation, histogram, residual_histogram, BandStats, PolarView,
    COUNTS_PER_DB,
};
use catena_sim::fls::{FlsConfig, FlsImage, FlsRenderer};
use catena_sim::noise::NoiseConfig;
use catena_sim::scene::{Scene, Seabed};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

struct Args {
    aris: PathBuf,
    frames: usize,
    seed: u64,
    png: Option<PathBuf>,
    /// Noise-model overrides `field=value` (fields of `catena_sim::noise::NoiseConfig`).
    noise: Vec<(String, String)>,
}

fn parse_args() -> Result<Args, String> {
    let mut a = Args {
        aris: PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/aris/sample.aris"
        )),
        frames: 6,
        seed: 1,
        png: None,
        noise: Vec::new(),
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        let mut val = || it.next().ok_or(format!("{k}: missing value"));
        match k.as_str() {
            "--aris" => a.aris = PathBuf::from(val()?),
            "--frames" => {
                let v = val()?;
                a.frames = v.parse().map_err(|_| format!("--frames: expected a count, got {v:?}"))?;
                if !(1..=200).contains(&a.frames) {
                    return Err(format!("--frames: {} outside 1..=200", a.frames));
                }
            }
            "--seed" => {
                let v = val()?;
                a.seed = v.parse().map_err(|_| format!("--seed: expected an integer, got {v:?}"))?;
            }
            "--png" => a.png = Some(PathBuf::from(val()?)),
            "--noise" => {
                let v = val()?;
                let Some((key, value)) = v.split_once('=') else {
                    return Err(format!("--noise: expected field=value, got {v:?}"));
                };
                a.noise.push((key.trim().to_string(), value.trim().to_string()));
            }
            "-h" | "--help" => {
                return Err("usage: real_vs_sim [--aris FILE] [--frames N] [--seed S] [--png DIR] [--noise field=value ...]".into())
            }
            other => return Err(format!("unknown argument {other:?} (try --help)")),
        }
    }
    Ok(a)
}

fn seabed() -> Scene {
    Scene {
        seabed: Seabed {
            depth_m: 30.0,
            slope: [0.0, 0.0],
            reflectivity: 0.3,
            roughness: 0.9,
            texture_amplitude: 0.15,
            texture_scale_m: 0.5,
            texture_seed: 5,
        },
        links: Vec::new(),
        objects: Vec::new(),
    }
}

fn sonar_pose(altitude_m: f64, tilt_rad: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 30.0 - altitude_m),
        UnitQuaternion::from_euler_angles(0.0, -tilt_rad, 0.0),
    )
}

/// The default noise model with `overrides` applied (values parsed as YAML scalars).
fn noise_config(overrides: &[(String, String)]) -> Result<NoiseConfig, Box<dyn Error>> {
    let mut value = serde_yaml::to_value(NoiseConfig::default())?;
    for (key, text) in overrides {
        let v: serde_yaml::Value = serde_yaml::from_str(text)?;
        match &mut value {
            serde_yaml::Value::Mapping(m) => {
                m.insert(serde_yaml::Value::String(key.clone()), v);
            }
            _ => return Err("noise config is not a mapping".into()),
        }
    }
    let cfg: NoiseConfig = serde_yaml::from_value(value).map_err(|e| format!("--noise: {e}"))?;
    let problems = cfg.check("noise.");
    if !problems.is_empty() {
        let text: Vec<String> = problems.iter().map(|p| p.to_string()).collect();
        return Err(text.join("; ").into());
    }
    Ok(cfg)
}

/// `base` with the fitted scene-dependent settings: tilt, TVG law and a gain offset (dB).
/// The recording's frequency (ARIS 1200 high frequency, 1.2 MHz) absorbs about 0.3 dB/m.
fn with_scene(
    base: &FlsConfig,
    tilt: f64,
    tvg_db_per_decade: f64,
    gain_offset_db: f64,
) -> FlsConfig {
    let mut cfg = FlsConfig {
        mounting_orientation_rad: [0.0, tilt, 0.0],
        ..base.clone()
    };
    cfg.backscatter.tvg_db_per_decade = tvg_db_per_decade;
    cfg.backscatter.absorption_db_per_m = 0.3;
    cfg.backscatter.tvg_absorption_db_per_m = 0.3;
    cfg.backscatter.gain_db = (cfg.backscatter.gain_db + gain_offset_db).clamp(-40.0, 120.0);
    cfg
}

fn view(img: &FlsImage) -> PolarView<'_> {
    PolarView {
        samples: &img.samples,
        num_beams: img.num_beams,
        num_samples: img.num_samples,
        range_start_m: img.range_start_m,
        range_end_m: img.range_end_m,
    }
}

fn write_polar_png(path: &std::path::Path, v: &PolarView<'_>) -> Result<(), Box<dyn Error>> {
    // Port on the left, far range at the top; 4 columns per beam.
    let sc = 4;
    let (nb, ns) = (v.num_beams, v.num_samples);
    let mut data = vec![0u8; nb * sc * ns];
    for row in 0..ns {
        let s = ns - 1 - row;
        for c in 0..nb * sc {
            let b = nb - 1 - c / sc;
            data[row * nb * sc + c] = v.samples[s * nb + b];
        }
    }
    let tmp = path.with_extension("png.tmp");
    {
        let f = std::fs::File::create(&tmp)?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(f), (nb * sc) as u32, ns as u32);
        enc.set_color(png::ColorType::Grayscale);
        enc.set_depth(png::BitDepth::Eight);
        enc.write_header()?.write_image_data(&data)?;
    }
    std::fs::rename(&tmp, path)?;
    Ok(())
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = parse_args().map_err(|e| -> Box<dyn Error> { e.into() })?;
    let mut file = ArisFile::open(&args.aris)?;
    let info = file.info().clone();
    let real: Vec<_> = file.frames().collect::<Result<_, _>>()?;
    let first = &real[0];
    let sample_len = (first.range_end_m - first.range_start_m) / first.num_samples as f64;
    // Simulated window: the recording's, clipped to the simulator's 20 m limit, same spacing.
    let start = first.range_start_m.max(0.5);
    let end = first.range_end_m.min(20.0);
    let samples = (((end - start) / sample_len).round() as usize).clamp(200, 4000);
    let end = start + samples as f64 * sample_len;
    let noise = noise_config(&args.noise)?;
    let beams = BeamTable::for_ping_mode(info.ping_mode, info.large_lens)
        .unwrap_or(BeamTable::ArisTelephoto48);
    let base = FlsConfig {
        beams,
        range_start_m: start,
        range_end_m: end,
        num_samples: samples,
        fps: first.frame_rate_hz.clamp(1.0, 15.0),
        noise,
        ..FlsConfig::default()
    };
    let bands: Vec<(f64, f64)> = {
        let n = 8;
        let (lo, hi) = (start + 0.1, end - 0.1);
        (0..n)
            .map(|i| {
                (
                    lo + (hi - lo) * i as f64 / n as f64,
                    lo + (hi - lo) * (i + 1) as f64 / n as f64,
                )
            })
            .collect()
    };
    let real_views: Vec<PolarView<'_>> = real
        .iter()
        .map(|f| PolarView {
            samples: &f.samples,
            num_beams: f.num_beams,
            num_samples: f.num_samples,
            range_start_m: f.range_start_m,
            range_end_m: f.range_end_m,
        })
        .collect();
    let real_stats = band_stats(&real_views, &bands);

    // Fit altitude and tilt of an empty seabed to the real mean profile.
    let scene = seabed();
    // (rms, altitude, tilt, tvg dB/decade, offset)
    let mut best: Option<(f64, f64, f64, f64, f64)> = None;
    for altitude in [1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0] {
        for tilt_deg in [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0] {
            for tvg in [0.0, 10.0, 20.0, 30.0] {
                let tilt = f64::to_radians(tilt_deg);
                let cfg = with_scene(&base, tilt, tvg, 0.0);
                let r = FlsRenderer::new(cfg)?;
                let img = r.render_noiseless(&scene, &sonar_pose(altitude, tilt), 0.0);
                let sim = band_stats(&[view(&img)], &bands);
                let diffs: Vec<f64> = real_stats
                    .iter()
                    .zip(&sim)
                    .map(|(a, b)| a.mean - b.mean)
                    .collect();
                let offset = diffs.iter().sum::<f64>() / diffs.len() as f64;
                // The gain offset moves the noise floor relative to the signal: re-render.
                let cfg = with_scene(&base, tilt, tvg, offset / COUNTS_PER_DB);
                let img = FlsRenderer::new(cfg)?.render_noiseless(
                    &scene,
                    &sonar_pose(altitude, tilt),
                    0.0,
                );
                let sim = band_stats(&[view(&img)], &bands);
                let diffs: Vec<f64> = real_stats
                    .iter()
                    .zip(&sim)
                    .map(|(a, b)| a.mean - b.mean)
                    .collect();
                let rest = diffs.iter().sum::<f64>() / diffs.len() as f64;
                let rms = (diffs.iter().map(|d| (d - rest).powi(2)).sum::<f64>()
                    / diffs.len() as f64)
                    .sqrt();
                if best.is_none_or(|b| rms < b.0) {
                    best = Some((rms, altitude, tilt, tvg, offset + rest));
                }
            }
        }
    }
    let Some((rms, altitude, tilt, tvg, offset)) = best else {
        return Err("no fit".into());
    };
    let mut cfg = with_scene(&base, tilt, tvg, offset / COUNTS_PER_DB);
    // The speckle lowers the mean of the log image: correct the gain with one noisy frame.
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let probe =
        FlsRenderer::new(cfg.clone())?.render(&scene, &sonar_pose(altitude, tilt), 0.0, &mut rng);
    let ps = band_stats(&[view(&probe)], &bands);
    let bias = real_stats
        .iter()
        .zip(&ps)
        .map(|(a, b)| a.mean - b.mean)
        .sum::<f64>()
        / bands.len() as f64;
    cfg.backscatter.gain_db += bias / COUNTS_PER_DB;
    let renderer = FlsRenderer::new(cfg.clone())?;
    let pose = sonar_pose(altitude, tilt);
    let sim: Vec<FlsImage> = (0..args.frames)
        .map(|k| renderer.render(&scene, &pose, k as f64 / cfg.fps, &mut rng))
        .collect();
    let sim_views: Vec<PolarView<'_>> = sim.iter().map(view).collect();
    let sim_stats = band_stats(&sim_views, &bands);

    println!("# Real vs simulated FLS statistics");
    println!();
    println!(
        "real: {} ({} frames, {} beams x {} samples, {:.2}-{:.2} m, {:.1} mm/sample, system type {}, ping mode {}, lens {})",
        args.aris.display(),
        real.len(),
        info.num_beams,
        info.num_samples,
        first.range_start_m,
        first.range_end_m,
        sample_len * 1000.0,
        info.system_type,
        info.ping_mode,
        if info.large_lens { "telephoto" } else { "standard" }
    );
    println!(
        "sim:  empty flat seabed (reflectivity 0.3, roughness 0.9, texture 0.15), {} frames, seed {}, table {}, {} samples {:.2}-{:.2} m; \
         fitted altitude {altitude:.1} m, tilt {:.0} deg, TVG {tvg:.0} log r, gain {:.1} dB (mean-profile rms {rms:.1} counts)",
        args.frames,
        args.seed,
        beams.name(),
        samples,
        start,
        end,
        tilt.to_degrees(),
        cfg.backscatter.gain_db
    );
    println!(
        "noise model: speckle_looks {}, pixel_jitter_db {}, range_correlation {}, beam_correlation {}, noise_floor_db {}",
        cfg.noise.speckle_looks,
        cfg.noise.pixel_jitter_db,
        cfg.noise.range_correlation,
        cfg.noise.beam_correlation,
        cfg.noise.noise_floor_db
    );
    println!();
    println!("## Per range band (u8 counts; 255 = 80 dB)");
    println!();
    println!("| band (m) | mean real / sim | std real / sim | std/mean real / sim | linear std/mean real / sim | residual std real / sim | residual skew real / sim | lag-1 range real / sim | lag-1 beam real / sim |");
    println!("|---|---|---|---|---|---|---|---|---|");
    for (a, b) in real_stats.iter().zip(&sim_stats) {
        row(a, b);
    }
    let all =
        |s: &[BandStats], f: fn(&BandStats) -> f64| s.iter().map(f).sum::<f64>() / s.len() as f64;
    println!(
        "| all (mean of bands) | {:.1} / {:.1} | {:.1} / {:.1} | {:.3} / {:.3} | {:.2} / {:.2} | {:.1} / {:.1} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} |",
        all(&real_stats, |b| b.mean), all(&sim_stats, |b| b.mean),
        all(&real_stats, |b| b.std), all(&sim_stats, |b| b.std),
        all(&real_stats, |b| b.contrast), all(&sim_stats, |b| b.contrast),
        all(&real_stats, |b| b.linear_contrast), all(&sim_stats, |b| b.linear_contrast),
        all(&real_stats, |b| b.residual_std), all(&sim_stats, |b| b.residual_std),
        all(&real_stats, |b| b.residual_skew), all(&sim_stats, |b| b.residual_skew),
        all(&real_stats, |b| b.lag1_range), all(&sim_stats, |b| b.lag1_range),
        all(&real_stats, |b| b.lag1_beam), all(&sim_stats, |b| b.lag1_beam),
    );
    let (lo, hi) = (bands[0].0, bands[bands.len() - 1].1);
    println!();
    println!(
        "frame-to-frame residual correlation: real {:.3} / sim {:.3}",
        frame_to_frame_correlation(&real_views, lo, hi),
        frame_to_frame_correlation(&sim_views, lo, hi)
    );
    println!();
    println!("## Background histogram ({lo:.1}-{hi:.1} m, % of pixels per 10 counts)");
    println!();
    println!("| counts | real % | sim % |");
    println!("|---|---|---|");
    let hr = histogram(&real_views, lo, hi, 10);
    let hs = histogram(&sim_views, lo, hi, 10);
    for (i, (a, b)) in hr.iter().zip(&hs).enumerate() {
        if *a > 0.0005 || *b > 0.0005 {
            println!(
                "| {}-{} | {:.1} | {:.1} |",
                i * 10,
                i * 10 + 9,
                a * 100.0,
                b * 100.0
            );
        }
    }
    println!();
    println!("## Residual histogram (pixel - local beam mean, % per 4 counts)");
    println!();
    println!("| residual | real % | sim % |");
    println!("|---|---|---|");
    let rr = residual_histogram(&real_views, lo, hi, 4.0, 48.0);
    let rs = residual_histogram(&sim_views, lo, hi, 4.0, 48.0);
    for (i, (a, b)) in rr.iter().zip(&rs).enumerate() {
        let from = -48.0 + 4.0 * i as f64;
        println!(
            "| {from:+.0}..{:+.0} | {:.1} | {:.1} |",
            from + 4.0,
            a * 100.0,
            b * 100.0
        );
    }
    if let Some(dir) = &args.png {
        std::fs::create_dir_all(dir)?;
        write_polar_png(&dir.join("real_polar.png"), &real_views[0])?;
        write_polar_png(&dir.join("sim_polar.png"), &sim_views[0])?;
        println!();
        println!("wrote {}/real_polar.png and sim_polar.png", dir.display());
    }
    Ok(())
}

fn row(a: &BandStats, b: &BandStats) {
    println!(
        "| {:.1}-{:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.3} / {:.3} | {:.2} / {:.2} | {:.1} / {:.1} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} |",
        a.range_lo_m, a.range_hi_m, a.mean, b.mean, a.std, b.std, a.contrast, b.contrast,
        a.linear_contrast, b.linear_contrast, a.residual_std, b.residual_std,
        a.residual_skew, b.residual_skew, a.lag1_range, b.lag1_range, a.lag1_beam, b.lag1_beam
    );
}
