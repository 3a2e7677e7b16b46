//! Exports the images and templates of the OpenCV comparison (`benches/opencv/run.sh`) and
//! times the Rust side on exactly those inputs, single thread, in the same run.
//!
//! Usage: `cargo bench -p catena-perception --bench opencv_export -- --out DIR [--runs N]`
//!
//! Writes to DIR (each file via a temporary name, then renamed):
//! - `reg_a.npy`, `reg_b.npy`: a Cartesian frame pair (float32, 507 x 366 at 5 mm) of a
//!   synthetic speckled seabed, the second moved by a known motion; `reg_window.npy`: the
//!   apodised fan window (what `cv2.phaseCorrelate` gets as its window too);
//! - `match_image.npy`, `match_mask.npy`, `match_templates.npy` (K x h x w): the enhanced image
//!   reduced like the detector does (`matching_downsample`) and the default template set;
//!   `full_*` the same at full resolution;
//! - `rust.json`: the Rust timings (median ms over the runs, thread CPU and wall), the
//!   estimates and the peaks, for `benches/opencv/compare.py`.

mod common;

use catena_perception::enhance::average_registered;
use catena_perception::ncc::{MatchOptions, Matcher};
use catena_perception::polar::synthetic::{SeabedTexture, SyntheticSonar};
use catena_perception::polar::PolarToCartesian;
use catena_perception::registration::{Motion2, Registrar, RegistrationConfig};
use catena_perception::templates;
use catena_perception::DetectorConfig;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Writes a float32 C-order .npy file atomically.
fn write_npy(dir: &Path, name: &str, shape: &[usize], data: &[f32]) -> Result<(), String> {
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(format!(
            "{name}: shape {shape:?} does not hold {} values",
            data.len()
        ));
    }
    let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
    let shape_txt = if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    // magic (6) + version (2) + header length (2) + header, padded to 64 with a final newline.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + 4 * n);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    write_atomic(&dir.join(name), &bytes)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| format!("{}: {e}", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Median (ms) of thread CPU and wall time of `f` over `runs` calls, after 3 warm-up calls.
fn median_ms<R>(runs: usize, mut f: impl FnMut() -> R) -> (f64, f64) {
    for _ in 0..3 {
        std::hint::black_box(f());
    }
    let mut cpu = Vec::with_capacity(runs);
    let mut wall = Vec::with_capacity(runs);
    for _ in 0..runs {
        let (c, w) = common::timed(1, &mut f);
        cpu.push(c.as_secs_f64() * 1e3);
        wall.push(w.as_secs_f64() * 1e3);
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(|a, b| a.total_cmp(b));
        v[v.len() / 2]
    };
    (med(&mut cpu), med(&mut wall))
}

fn downsample(src: &[f32], rows: usize, cols: usize, f: usize) -> (Vec<f32>, usize, usize) {
    let (r2, c2) = (rows / f, cols / f);
    let mut out = vec![0.0f32; r2 * c2];
    let inv = 1.0 / (f * f) as f32;
    for r in 0..r2 {
        for c in 0..c2 {
            let mut acc = 0.0;
            for i in 0..f {
                for j in 0..f {
                    acc += src[(r * f + i) * cols + c * f + j];
                }
            }
            out[r * c2 + c] = acc * inv;
        }
    }
    (out, r2, c2)
}

/// A motion as JSON, with the shift of the image content at the fan centre `(xc, 0)` in pixels
/// (rows, cols; position in the second image minus position in the first): what a pure
/// translation estimator such as `cv2.phaseCorrelate` measures.
fn json_motion(m: &Motion2, res: f64, xc: f64) -> String {
    let (xo, yo) = m.new_to_old(xc, 0.0);
    let (dr, dc) = ((xo - xc) / res, (0.0 - yo) / res);
    format!(
        "{{\"dx_m\": {:.6}, \"dy_m\": {:.6}, \"dtheta_deg\": {:.5}, \"content_shift_px\": [{dr:.4}, {dc:.4}]}}",
        m.dx_m,
        m.dy_m,
        m.dtheta_rad.to_degrees()
    )
}

fn run(out: &Path, runs: usize) -> Result<(), String> {
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    // --- Registration inputs.
    let sonar = SyntheticSonar::aris_like(128, 500);
    let tex = SeabedTexture::new(7, (-0.5, 4.5), (-2.0, 2.0), 0.005);
    let p2c = PolarToCartesian::new(&sonar.bearings_rad, 500, 1.0, 3.5, None)
        .map_err(|e| e.to_string())?;
    let g = *p2c.grid();
    let truth = Motion2::new(0.015, 0.004, 0.5f64.to_radians());
    let mut pose = (0.5, 0.2, 0.1f64);
    let mut frames = Vec::new();
    for k in 0..3 {
        frames.push(
            p2c.to_image(&sonar.render(&tex, pose, 40 + k))
                .map_err(|e| e.to_string())?,
        );
        let (s, c) = pose.2.sin_cos();
        pose = (
            pose.0 + c * truth.dx_m - s * truth.dy_m,
            pose.1 + s * truth.dx_m + c * truth.dy_m,
            pose.2 + truth.dtheta_rad,
        );
    }
    let mut reg = Registrar::new(&p2c, RegistrationConfig::default()).map_err(|e| e.to_string())?;
    write_npy(out, "reg_a.npy", &[g.rows, g.cols], &frames[0].data)?;
    write_npy(out, "reg_b.npy", &[g.rows, g.cols], &frames[1].data)?;
    write_npy(out, "reg_window.npy", &[g.rows, g.cols], &reg.window().data)?;
    let err = |e: catena_perception::registration::RegistrationError| e.to_string();
    let est = reg.register(&frames[0], &frames[1], None).map_err(err)?;
    let (reg_cpu, reg_wall) = median_ms(runs, || reg.register(&frames[0], &frames[1], None));
    let pa = reg.prepare(&frames[0]).map_err(err)?;
    let (str_cpu, str_wall) = median_ms(runs, || {
        let p = reg.prepare(&frames[1]).ok()?;
        reg.register_prepared(&pa, &p, None).ok()
    });
    let mut acc = Registrar::new(&p2c, RegistrationConfig::accurate()).map_err(err)?;
    let est_acc = acc.register(&frames[0], &frames[1], None).map_err(err)?;
    let (acc_cpu, acc_wall) = median_ms(runs, || acc.register(&frames[0], &frames[1], None));
    // Translation only, one full-resolution round: the closest to what cv2.phaseCorrelate does.
    let mut tr = Registrar::new(
        &p2c,
        RegistrationConfig {
            estimate_rotation: false,
            coarse_round: false,
            full_resolution: true,
            ..RegistrationConfig::default()
        },
    )
    .map_err(err)?;
    let est_tr = tr.register(&frames[0], &frames[1], None).map_err(err)?;
    let (tr_cpu, tr_wall) = median_ms(runs, || tr.register(&frames[0], &frames[1], None));

    // --- Matching inputs: the enhanced image of the three frames, as the detector builds it.
    let m1 = reg
        .register(&frames[0], &frames[1], None)
        .map_err(err)?
        .motion;
    let m2 = reg
        .register(&frames[1], &frames[2], None)
        .map_err(err)?
        .motion;
    let enhanced = average_registered(
        &[&frames[0], &frames[1], &frames[2]],
        &[Motion2::IDENTITY, m1, m2],
        p2c.mask(),
        &g,
        0.5,
    )
    .map_err(|e| e.to_string())?;
    let cfg = DetectorConfig::default();
    let mut matching = Vec::new();
    for (prefix, ds) in [
        ("match", cfg.image.matching_downsample.max(1)),
        ("full", 1usize),
    ] {
        let (img, rows, cols) = downsample(&enhanced.image.data, g.rows, g.cols, ds);
        let (mask, _, _) = downsample(&p2c.mask().data, g.rows, g.cols, ds);
        let res = g.resolution_m * ds as f64;
        let set = templates::generate(&cfg.link, &cfg.templates, res);
        let (th, tw) = set
            .templates
            .first()
            .map(|t| (t.rows, t.cols))
            .ok_or("the default template set is empty")?;
        if set.templates.iter().any(|t| t.rows != th || t.cols != tw) {
            return Err("templates of different sizes: the export expects one size".into());
        }
        let stack: Vec<f32> = set
            .templates
            .iter()
            .flat_map(|t| t.data.iter().copied())
            .collect();
        write_npy(out, &format!("{prefix}_image.npy"), &[rows, cols], &img)?;
        write_npy(out, &format!("{prefix}_mask.npy"), &[rows, cols], &mask)?;
        write_npy(
            out,
            &format!("{prefix}_templates.npy"),
            &[set.templates.len(), th, tw],
            &stack,
        )?;
        let mut matcher = Matcher::new(rows, cols, &set.templates);
        let d = cfg.link.bar_diameter_m;
        let opt = MatchOptions {
            peaks: 1,
            separation_px: cfg.matching.peak_separation_d * d / res,
            min_score: -1.0,
            min_coverage: cfg.matching.min_window_coverage,
            min_std: cfg.matching.min_window_std,
        };
        let peaks = matcher.match_all(&img, &mask, &opt);
        let (m_cpu, m_wall) = median_ms(runs.div_ceil(3).max(5), || {
            matcher.match_all(&img, &mask, &opt)
        });
        let peaks_json: Vec<String> = peaks
            .iter()
            .map(|p| match p.first() {
                Some(p) => format!("[{:.3}, {:.3}, {:.5}]", p.row, p.col, p.score),
                None => "null".to_string(),
            })
            .collect();
        matching.push(format!(
            "\"{prefix}\": {{\"rows\": {rows}, \"cols\": {cols}, \"templates\": {}, \"template_rows\": {th}, \"template_cols\": {tw}, \"resolution_m\": {res}, \"cpu_ms\": {m_cpu:.4}, \"wall_ms\": {m_wall:.4}, \"peaks\": [{}]}}",
            set.templates.len(),
            peaks_json.join(", ")
        ));
    }
    let res = g.resolution_m;
    let xc = 0.5 * (sonar.range_start_m + sonar.range_end_m);
    let json = format!(
        "{{\n\"image\": {{\"rows\": {}, \"cols\": {}, \"resolution_m\": {res}, \"fan_centre_m\": {xc}}},\n\"truth\": {},\n\"registration\": {{\n  \"default_pair\": {{\"cpu_ms\": {reg_cpu:.4}, \"wall_ms\": {reg_wall:.4}, \"estimate\": {}, \"psr\": {:.2}}},\n  \"default_streaming\": {{\"cpu_ms\": {str_cpu:.4}, \"wall_ms\": {str_wall:.4}}},\n  \"accurate_pair\": {{\"cpu_ms\": {acc_cpu:.4}, \"wall_ms\": {acc_wall:.4}, \"estimate\": {}}},\n  \"translation_only_pair\": {{\"cpu_ms\": {tr_cpu:.4}, \"wall_ms\": {tr_wall:.4}, \"estimate\": {}}}\n}},\n\"matching\": {{\n  {}\n}}\n}}\n",
        g.rows,
        g.cols,
        json_motion(&truth, res, xc),
        json_motion(&est.image_motion, res, xc),
        est.quality.psr,
        json_motion(&est_acc.image_motion, res, xc),
        json_motion(&est_tr.image_motion, res, xc),
        matching.join(",\n  ")
    );
    write_atomic(&out.join("rust.json"), json.as_bytes())?;
    eprintln!(
        "opencv_export: wrote inputs and Rust timings to {}",
        out.display()
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().collect();
    let mut out: Option<PathBuf> = std::env::var_os("CATENA_OPENCV_OUT").map(PathBuf::from);
    let mut runs = 50usize;
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--out" if i + 1 < args.len() => {
                out = Some(PathBuf::from(&args[i + 1]));
                i += 1;
            }
            "--runs" if i + 1 < args.len() => match args[i + 1].parse::<usize>() {
                Ok(n) if n > 0 => {
                    runs = n;
                    i += 1;
                }
                _ => {
                    eprintln!(
                        "opencv_export: --runs expects a positive integer, got {:?}",
                        args[i + 1]
                    );
                    return ExitCode::from(2);
                }
            },
            // `cargo bench` passes `--bench`; other harness flags are ignored too.
            _ => {}
        }
        i += 1;
    }
    let Some(out) = out else {
        eprintln!("opencv_export: give the output directory with --out DIR (or CATENA_OPENCV_OUT)");
        return ExitCode::from(2);
    };
    match run(&out, runs) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("opencv_export: {e}");
            ExitCode::FAILURE
        }
    }
}
