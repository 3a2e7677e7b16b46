//! Development aid (ignored): template matching statistics on enhanced images dumped by
//! `catena eval detector --dump DIR` (enh_K.f32 / enh_K.json / mask.f32 with the true parts).
//! `PERCDET_DUMP=DIR [PERCDET_CONFIG=detector.yaml] cargo test -p catena-perception --test
//! dev_sim_frames -- --ignored --nocapture`.
//!
//! For every part type: how often a template of that type (at the orientation nearest the true
//! one) has a peak within d/2 of a true part among its best 1, 4 and 16 peaks, and the scores.

use catena_perception::ncc::{MatchOptions, Matcher};
use catena_perception::templates::{self, wrap_axial, PartType};
use catena_perception::DetectorConfig;
use std::collections::BTreeMap;

fn read_f32(path: &std::path::Path) -> Option<Vec<f32>> {
    let b = std::fs::read(path).ok()?;
    Some(
        b.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect(),
    )
}

fn downsample(src: &[f32], rows: usize, cols: usize, f: usize) -> Vec<f32> {
    let (r2, c2) = (rows / f, cols / f);
    let mut out = vec![0f32; r2 * c2];
    for r in 0..r2 * f {
        for c in 0..c2 * f {
            out[(r / f) * c2 + c / f] += src[r * cols + c] / (f * f) as f32;
        }
    }
    out
}

#[derive(Default)]
struct Stat {
    truths: usize,
    at1: usize,
    at4: usize,
    at16: usize,
    score_true: f64,
    n_true: usize,
    score_top: f64,
    n_top: usize,
}

#[test]
#[ignore = "development aid: needs a dump directory"]
fn template_matching_statistics() {
    let Ok(dir) = std::env::var("PERCDET_DUMP") else {
        eprintln!("PERCDET_DUMP not set");
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    let cfg = match std::env::var("PERCDET_CONFIG") {
        Ok(p) => DetectorConfig::from_file(std::path::Path::new(&p)).unwrap(),
        Err(_) => DetectorConfig::default(),
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    let Some(mask_full) = read_f32(&dir.join("mask.f32")) else {
        eprintln!("no mask.f32");
        return;
    };
    let f = cfg.image.matching_downsample;
    let mut matcher: Option<(Matcher, templates::TemplateSet, usize, usize, Vec<f32>)> = None;
    let mut stats: BTreeMap<&'static str, Stat> = BTreeMap::new();
    // Mean image patch (matching resolution) at the true parts whose template is the one at
    // orientation index `mean_k`, per part type.
    let mean_k = cfg.templates.orientations / 2;
    let mut means: BTreeMap<&'static str, (Vec<f64>, usize, usize)> = BTreeMap::new();
    let d = cfg.link.bar_diameter_m;
    let step = std::f64::consts::PI / cfg.templates.orientations as f64;
    for jf in &files {
        let meta: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(jf).unwrap()).unwrap();
        let rows = meta["rows"].as_u64().unwrap() as usize;
        let cols = meta["cols"].as_u64().unwrap() as usize;
        let res = meta["resolution_m"].as_f64().unwrap();
        let Some(img) = read_f32(&jf.with_extension("f32")) else {
            continue;
        };
        if matcher.is_none() {
            let set = templates::generate(&cfg.link, &cfg.templates, res * f as f64);
            let (r2, c2) = (rows / f, cols / f);
            let m = Matcher::new(r2, c2, &set.templates);
            let mask = downsample(&mask_full, rows, cols, f);
            matcher = Some((m, set, r2, c2, mask));
        }
        let Some((m, set, _r2, _c2, mask)) = matcher.as_mut() else {
            continue;
        };
        let ds = downsample(&img, rows, cols, f);
        let opt = MatchOptions {
            peaks: if std::env::var("PERCDET_DETECTOR_PEAKS").is_ok() {
                cfg.matching.peaks_per_template
            } else {
                16
            },
            separation_px: if std::env::var("PERCDET_DETECTOR_PEAKS").is_ok() {
                cfg.matching.peak_separation_d * d / (res * f as f64)
            } else {
                1.5 * d / (res * f as f64)
            },
            min_score: -1.0,
            min_coverage: cfg.matching.min_window_coverage,
            min_std: cfg.matching.min_window_std,
        };
        let peaks = m.match_all(&ds, mask, &opt);
        let only: Option<u64> = std::env::var("PERCDET_LINK")
            .ok()
            .and_then(|v| v.parse().ok());
        let parts: Vec<serde_json::Value> = meta["parts"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|p| only.is_none_or(|l| p["link"].as_u64() == Some(l)))
            .cloned()
            .collect();
        for (t, ps) in set.templates.iter().zip(&peaks) {
            // True parts of this type whose orientation is nearest this template's.
            for p in &parts {
                if p["part"].as_str() != Some(t.part.name()) {
                    continue;
                }
                let o = p["orientation_rad"].as_f64().unwrap();
                let dphi = wrap_axial(o - t.orientation_rad).abs();
                if dphi > 0.5 * step + 1e-9 {
                    continue;
                }
                let (row, col) = (p["row"].as_f64().unwrap(), p["col"].as_f64().unwrap());
                // Inside the matching image with the whole window?
                let (r2, c2) = (row / f as f64, col / f as f64);
                let tr = r2 - t.anchor_row;
                let tc = c2 - t.anchor_col;
                let (mr, mc) = (ds.len() / (cols / f), cols / f);
                if tr < 0.0
                    || tc < 0.0
                    || tr + t.rows as f64 > mr as f64
                    || tc + t.cols as f64 > mc as f64
                {
                    continue;
                }
                let ti = set
                    .templates
                    .iter()
                    .position(|x| std::ptr::eq(x, t))
                    .unwrap_or(0);
                if ti % cfg.templates.orientations == mean_k {
                    let e =
                        means
                            .entry(t.part.name())
                            .or_insert((vec![0.0; t.rows * t.cols], 0, ti));
                    let (r0, c0) = (tr.round() as usize, tc.round() as usize);
                    for i in 0..t.rows {
                        for j in 0..t.cols {
                            e.0[i * t.cols + j] += ds[(r0 + i) * mc + c0 + j] as f64;
                        }
                    }
                    e.1 += 1;
                }
                let st = stats.entry(t.part.name()).or_default();
                st.truths += 1;
                let tol = 0.5 * d / (res * f as f64);
                let rank = ps.iter().position(|q| {
                    ((q.row + t.anchor_row - r2).powi(2) + (q.col + t.anchor_col - c2).powi(2))
                        .sqrt()
                        < tol
                });
                if let Some(k) = rank {
                    if k < 1 {
                        st.at1 += 1;
                    }
                    if k < 4 {
                        st.at4 += 1;
                    }
                    st.at16 += 1;
                    st.score_true += ps[k].score;
                    st.n_true += 1;
                }
                if let Some(q) = ps.first() {
                    st.score_top += q.score;
                    st.n_top += 1;
                }
            }
        }
    }
    eprintln!("{} images", files.len());
    eprintln!("part                 truths  @1   @4   @16  score@truth  top score");
    for (name, s) in &stats {
        eprintln!(
            "{name:20} {:>6} {:>4} {:>4} {:>4}  {:>10.3}  {:>9.3}",
            s.truths,
            s.at1,
            s.at4,
            s.at16,
            s.score_true / s.n_true.max(1) as f64,
            s.score_top / s.n_top.max(1) as f64
        );
    }
    let _ = PartType::ALL;
    // Side by side: mean sim patch | template, each stretched to 0..255.
    if let Some((_, set, ..)) = &matcher {
        for (name, (sum, n, ti)) in &means {
            let t = &set.templates[*ti];
            let stretch = |v: &[f64]| -> Vec<u8> {
                let lo = v.iter().cloned().fold(f64::MAX, f64::min);
                let hi = v.iter().cloned().fold(f64::MIN, f64::max);
                v.iter()
                    .map(|x| (255.0 * (x - lo) / (hi - lo).max(1e-9)) as u8)
                    .collect()
            };
            let a = stretch(&sum.iter().map(|x| x / *n as f64).collect::<Vec<_>>());
            let b = stretch(&t.data.iter().map(|&x| x as f64).collect::<Vec<_>>());
            let (h, w) = (t.rows, t.cols);
            let z = 4;
            let mut px = vec![0u8; h * z * (2 * w + 1) * z];
            let ww = (2 * w + 1) * z;
            for r in 0..h * z {
                for c in 0..w * z {
                    px[r * ww + c] = a[(r / z) * w + c / z];
                    px[r * ww + (w + 1) * z + c] = b[(r / z) * w + c / z];
                }
            }
            let path = format!("/tmp/percdet/dev_{name}.png");
            let file = std::fs::File::create(&path).unwrap();
            let mut enc = png::Encoder::new(file, ww as u32, (h * z) as u32);
            enc.set_color(png::ColorType::Grayscale);
            enc.set_depth(png::BitDepth::Eight);
            enc.write_header().unwrap().write_image_data(&px).unwrap();
            eprintln!(
                "{path}: mean of {n} patches at {:.0} deg | template",
                t.orientation_rad.to_degrees()
            );
        }
    }
}

#[test]
#[ignore = "development aid"]
fn print_anchors() {
    let cfg = DetectorConfig::default();
    let set = templates::generate(&cfg.link, &cfg.templates, 0.01);
    for t in &set.templates {
        if t.orientation_rad.abs() < 1e-9 {
            eprintln!(
                "{:20} {}x{} anchor ({:.2}, {:.2})",
                t.part.name(),
                t.rows,
                t.cols,
                t.anchor_row,
                t.anchor_col
            );
        }
    }
}

#[test]
#[ignore = "development aid: prints the default configuration"]
fn print_default_config() {
    println!("{}", DetectorConfig::default().to_yaml());
}
