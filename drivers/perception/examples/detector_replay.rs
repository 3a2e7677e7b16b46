//! Replays the FLS frames of a recorded run (`catena run` writes `RUN/log.mcap`) through the
//! link detector, offline, and prints what every detector cycle saw: template detections,
//! grouped parts, link hypotheses (with the verification that accepted or dropped them) and
//! detections. With the run's `truth.json` (and the `sim/truth` topic of the log) it also says,
//! for every link truly in the footprint, where it is and what the pipeline made of each of its
//! parts. For debugging; the truth never reaches the detector (except with `--true-nav`,
//! which replaces the frames' navigation estimate by the true pose, as `catena eval` does).
//!
//! ```sh
//! cargo run --release -p catena-perception --example detector_replay -- RUN[/log.mcap] \
//!     [--from S] [--to S] [--warmup S] [--config det.yaml] [--set section.field=VALUE]... \
//!     [--dump DIR] [--truth FILE | --no-truth] [--true-nav] [--parts] [--quiet]
//! ```
//!
//! - `--from/--to`: bus-time window (s, the log time of the frames); cycles in it are printed.
//!   The detector is fed from `--warmup` seconds (default 3) before `--from`, starting on the
//!   frame that keeps the enhancement batches of the node (every n frames) when the log shows
//!   them, so the replay reproduces the node's cycles.
//! - `--config`, `--set`: the detector configuration, as `catena node perception` takes it
//!   (`config=FILE`, `det.<section>.<field>=VALUE`).
//! - `--dump DIR`: the enhanced image of every cycle as `DIR/cycle_FRAME.png` (true link
//!   centres: grey circles, true parts: grey dots, template detections of the newest image:
//!   small white x, link detections: white crosses), and the links in view at 3x in
//!   `cycle_FRAME.zoom.png`.
//! - `--parts`: one line per true part of the links in view (else one line per link), with the
//!   orientation of its best template and the grouped parts within d of it (type, distance,
//!   error along/across the link axis, orientation, detections `k`, score).
//! - `--quiet`: the summary only.
//!
//! Per cycle: frame index, bus time, registrations since the last cycle (I image, P predicted
//! from the navigation, U unavailable; max image-vs-navigation deviation), template detections
//! of the m grouped images, grouped parts by type, link hypotheses, links, and what the node
//! published for that frame in the run (`node`). Per true link: position in the sonar's
//! horizontal frame (true pose), bearing and slant range, and per part `hits/m` (images of the
//! grouping window with a template detection of that type within d/2), the best NCC of its
//! templates (any orientation) within 3 cm of it in the newest image (`-` when every such
//! window leaves the fan: no score, as `matching.min_window_coverage: 1` wants), the same score
//! computed as the matcher would with a window partly outside the fan (`~score@coverage`), and
//! `G` when grouping made a part of its type within d/2 of it. Then a summary (frames, rejected
//! frames by reason, cycles, detections, false ones, cycles per true link).

use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};

use catena_bus::msg::{FlsFrameHeader, Header, LinkDetection, Mounting, FLS_MAX_BEAMS};
use catena_bus::record::read_log_messages;
use catena_bus::Params;
use catena_perception::config::DetectorConfig;
use catena_perception::detector::{downsample, LinkDetector};
use catena_perception::grouping::{GroupedPart, TemplateDetection};
use catena_perception::identify::{identify, IdentifiedLink};
use catena_perception::ncc::{centred_in_mask, ncc_at};
use catena_perception::node::config_from_params;
use catena_perception::polar::{CartesianGrid, Image};
use catena_perception::projection::SonarPose;
use catena_perception::registration::{predict_motion, MotionSource};
use catena_perception::templates::{is_odd_half_turn, wrap_axial, LinkPose, PartType, Template};
use serde_json::Value;

type Res<T> = Result<T, Box<dyn std::error::Error>>;

const USAGE: &str = "usage: replay RUN[/log.mcap] [--from S] [--to S] [--warmup S] \
[--config det.yaml] [--set section.field=VALUE]... [--dump DIR] [--truth FILE | --no-truth] \
[--true-nav] [--parts] [--quiet]";

struct Args {
    log: PathBuf,
    from: f64,
    to: f64,
    warmup: f64,
    params: Params,
    dump: Option<PathBuf>,
    truth: Option<PathBuf>,
    no_truth: bool,
    true_nav: bool,
    parts: bool,
    quiet: bool,
}

fn parse_args() -> Res<Args> {
    let mut it = std::env::args().skip(1);
    let mut a = Args {
        log: PathBuf::new(),
        from: 0.0,
        to: f64::INFINITY,
        warmup: 3.0,
        params: Params::new(),
        dump: None,
        truth: None,
        no_truth: false,
        true_nav: false,
        parts: false,
        quiet: false,
    };
    let mut log = None;
    while let Some(arg) = it.next() {
        let mut val = |name: &str| it.next().ok_or(format!("{name} needs a value\n{USAGE}"));
        match arg.as_str() {
            "--from" => a.from = val("--from")?.parse()?,
            "--to" => a.to = val("--to")?.parse()?,
            "--warmup" => a.warmup = val("--warmup")?.parse()?,
            "--config" => {
                a.params.set("config", val("--config")?);
            }
            "--set" => {
                let kv = val("--set")?;
                let (k, v) = kv
                    .split_once('=')
                    .ok_or(format!("--set {kv}: want section.field=VALUE"))?;
                a.params.set(format!("det.{k}"), v);
            }
            "--dump" => a.dump = Some(val("--dump")?.into()),
            "--truth" => a.truth = Some(val("--truth")?.into()),
            "--no-truth" => a.no_truth = true,
            "--true-nav" => a.true_nav = true,
            "--parts" => a.parts = true,
            "--quiet" => a.quiet = true,
            "-h" | "--help" => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            s if s.starts_with("--") => return Err(format!("unknown option {s}\n{USAGE}").into()),
            s => log = Some(PathBuf::from(s)),
        }
    }
    let log = log.ok_or(USAGE)?;
    a.log = if log.is_dir() {
        log.join("log.mcap")
    } else {
        log
    };
    Ok(a)
}

// --- JSON of the log -----------------------------------------------------------------------

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}
fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or(0)
}
fn arr3(v: &Value) -> [f64; 3] {
    [f(&v[0]), f(&v[1]), f(&v[2])]
}

fn fls_header(v: &Value) -> FlsFrameHeader {
    let mut h = FlsFrameHeader {
        header: Header {
            step: u(&v["header"]["step"]),
            stamp_ns: u(&v["header"]["stamp_ns"]),
            seq: u(&v["header"]["seq"]),
        },
        frame_index: u(&v["frame_index"]),
        num_beams: u(&v["num_beams"]) as u32,
        num_samples: u(&v["num_samples"]) as u32,
        range_start_m: f(&v["range_start_m"]),
        range_end_m: f(&v["range_end_m"]),
        elevation_aperture_rad: f(&v["elevation_aperture_rad"]),
        tilt_rad: f(&v["tilt_rad"]),
        mounting: Mounting {
            position_body_m: arr3(&v["mounting"]["position_body_m"]),
            orientation_rad: arr3(&v["mounting"]["orientation_rad"]),
        },
        nav_position_ned_m: arr3(&v["nav_position_ned_m"]),
        nav_orientation_rad: arr3(&v["nav_orientation_rad"]),
        nav_valid: u(&v["nav_valid"]) as u8,
        nav_altitude_m: f(&v["nav_altitude_m"]),
        nav_altitude_valid: u(&v["nav_altitude_valid"]) as u8,
        ..Default::default()
    };
    if let Some(b) = v["beam_bearing_rad"].as_array() {
        for (o, x) in h.beam_bearing_rad.iter_mut().zip(b).take(FLS_MAX_BEAMS) {
            // Written as the shortest f32 text: parses back to the same f32.
            *o = f(x) as f32;
        }
    }
    h
}

fn base64_decode(s: &str) -> Res<Vec<u8>> {
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0u32);
    for ch in s.bytes() {
        let v = match ch {
            b'A'..=b'Z' => ch - b'A',
            b'a'..=b'z' => ch - b'a' + 26,
            b'0'..=b'9' => ch - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            b'=' => break,
            _ => return Err(format!("bad base64 character {ch}").into()),
        } as u32;
        acc = (acc << 6) | v;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Ok(out)
}

struct Frame {
    log_t: f64,
    header: FlsFrameHeader,
    samples: Vec<u8>,
}

#[derive(Clone, Copy)]
struct TruthPose {
    position: [f64; 3],
    orientation: [f64; 3],
    altitude: f64,
    links_in_fls: [u64; 4],
}

struct TrueLink {
    id: usize,
    centre: [f64; 3],
    axis: [f64; 3],
    flat: bool,
}

#[derive(Default)]
struct Log {
    frames: Vec<Frame>,
    /// (log time, altitude) of the valid `nav/state` altitudes.
    nav_altitude: Vec<(f64, f64)>,
    truth: BTreeMap<u64, TruthPose>,
    /// frame index -> detections the node published for it.
    node: BTreeMap<u64, Vec<[f64; 3]>>,
    node_frames_before: Vec<u64>,
    problem: Option<String>,
}

fn read_log(path: &Path, lo: f64, hi: f64, from: f64) -> Res<Log> {
    let mut log = Log::default();
    let mut pending: VecDeque<(f64, FlsFrameHeader)> = VecDeque::new();
    let mut err: Option<String> = None;
    let topics = [
        "sensors/fls",
        "sensors/fls/image",
        "nav/state",
        "sim/truth",
        "perception/links",
    ];
    log.problem = read_log_messages(
        path,
        |t| topics.contains(&t),
        |m| {
            let t = m.log_time_ns as f64 * 1e-9;
            let parse = || serde_json::from_slice::<Value>(m.data);
            match m.topic {
                "perception/links" if t < from && t >= lo - 10.0 => {
                    if let Ok(v) = parse() {
                        log.node_frames_before.push(u(&v["frame_index"]));
                    }
                }
                _ if t < lo - 0.5 || t > hi + 0.5 => {}
                "sensors/fls" => match parse() {
                    Ok(v) => pending.push_back((t, fls_header(&v))),
                    Err(e) => err = Some(format!("sensors/fls at {t:.3} s: {e}")),
                },
                "sensors/fls/image" => {
                    let v = match parse() {
                        Ok(v) => v,
                        Err(e) => {
                            err = Some(format!("sensors/fls/image at {t:.3} s: {e}"));
                            return;
                        }
                    };
                    let stamp =
                        u(&v["timestamp"]["sec"]) * 1_000_000_000 + u(&v["timestamp"]["nsec"]);
                    let Some(i) = pending.iter().position(|(_, h)| h.header.stamp_ns == stamp)
                    else {
                        return;
                    };
                    // Older headers without an image: dropped.
                    let (lt, header) = pending.drain(..=i).next_back().unwrap_or_default();
                    match base64_decode(v["data"].as_str().unwrap_or("")) {
                        Ok(samples) => log.frames.push(Frame {
                            log_t: lt,
                            header,
                            samples,
                        }),
                        Err(e) => err = Some(format!("sensors/fls/image at {t:.3} s: {e}")),
                    }
                }
                "nav/state" => {
                    if let Ok(v) = parse() {
                        let a = f(&v["altitude_m"]);
                        if u(&v["altitude_valid"]) == 1 && a.is_finite() {
                            log.nav_altitude.push((t, a));
                        }
                    }
                }
                "sim/truth" => {
                    if let Ok(v) = parse() {
                        let bits = &v["links_in_fls"];
                        log.truth.insert(
                            u(&v["header"]["stamp_ns"]),
                            TruthPose {
                                position: arr3(&v["position_ned_m"]),
                                orientation: arr3(&v["orientation_rad"]),
                                altitude: f(&v["altitude_m"]),
                                links_in_fls: [u(&bits[0]), u(&bits[1]), u(&bits[2]), u(&bits[3])],
                            },
                        );
                    }
                }
                "perception/links" => {
                    if let Ok(v) = parse() {
                        let dets = v["detections"]
                            .as_array()
                            .map(|a| {
                                a.iter()
                                    .map(|d| {
                                        [
                                            f(&d["center_sonar_m"][0]),
                                            f(&d["center_sonar_m"][1]),
                                            f(&d["score"]),
                                        ]
                                    })
                                    .collect()
                            })
                            .unwrap_or_default();
                        log.node.insert(u(&v["frame_index"]), dets);
                    }
                }
                _ => {}
            }
        },
    )?
    .map(|p| p.to_string());
    if let Some(e) = err {
        return Err(e.into());
    }
    Ok(log)
}

fn read_truth_links(path: &Path) -> Res<Vec<TrueLink>> {
    let v: Value = serde_json::from_slice(&std::fs::read(path)?)?;
    let links = v["links"].as_array().ok_or("truth: no `links`")?;
    Ok(links
        .iter()
        .map(|l| TrueLink {
            id: u(&l["id"]) as usize,
            centre: arr3(&l["center_ned_m"]),
            axis: arr3(&l["long_axis_ned"]),
            flat: l["flat"].as_bool().unwrap_or(true),
        })
        .collect())
}

// --- Detector internals reproduced from public data ------------------------------------------

/// The matching image of one enhanced image, with what the scores need.
struct Matching {
    rows: usize,
    cols: usize,
    ds: usize,
    img: Vec<f32>,
    mask: Vec<f32>,
    /// Centred as the matcher centres it (mask mean removed, 0 outside the mask).
    centred: Vec<f32>,
}

impl Matching {
    fn new(enh: &Image, mask: &Image, ds: usize) -> Matching {
        let (rows, cols) = (enh.rows / ds, enh.cols / ds);
        let img = downsample(&enh.data, enh.rows, enh.cols, ds);
        let mask = downsample(&mask.data, enh.rows, enh.cols, ds);
        let centred = centred_in_mask(&img, &mask);
        Matching {
            rows,
            cols,
            ds,
            img,
            mask,
            centred,
        }
    }

    /// Full-resolution fan-plane metres -> matching pixel of a template anchor.
    fn pixel(&self, grid: &CartesianGrid, im: [f64; 2]) -> (f64, f64) {
        let f = self.ds as f64;
        let half = 0.5 * (f - 1.0);
        let (r, c) = grid.sonar_to_pixel(im[0], im[1]);
        ((r - half) / f, (c - half) / f)
    }

    /// NCC of `t` at top-left `(r0, c0)` as the detector scores it (`ncc_at`: the whole window
    /// inside the fan).
    fn strict(&self, t: &Template, r0: i64, c0: i64, min_std: f64) -> Option<f64> {
        ncc_at(
            &self.img, &self.mask, self.rows, self.cols, &t.data, t.rows, t.cols, r0, c0, min_std,
        )
    }

    /// NCC of `t` at top-left `(r0, c0)` as the matcher computes it over a window that may leave
    /// the fan (outside: the image mean), with the window's mask coverage.
    fn relaxed(&self, t: &Template, r0: i64, c0: i64, min_std: f64) -> Option<(f64, f64)> {
        if r0 < 0 || c0 < 0 || r0 as usize + t.rows > self.rows || c0 as usize + t.cols > self.cols
        {
            return None;
        }
        let n = (t.rows * t.cols) as f64;
        let tm = t.data.iter().map(|&v| v as f64).sum::<f64>() / n;
        let (mut s1, mut s2, mut st, mut tt, mut cov) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for i in 0..t.rows {
            for j in 0..t.cols {
                let k = (r0 as usize + i) * self.cols + c0 as usize + j;
                let a = self.centred[k] as f64;
                let b = t.data[i * t.cols + j] as f64 - tm;
                s1 += a;
                s2 += a * a;
                st += a * b;
                tt += b * b;
                cov += self.mask[k] as f64;
            }
        }
        let var = s2 - s1 * s1 / n;
        if var <= min_std * min_std * n || tt <= 0.0 {
            return None;
        }
        Some(((st / (tt.sqrt() * var.sqrt())).clamp(-1.0, 1.0), cov / n))
    }
}

/// The detector's pose of a frame (navigation estimate; altitude from the frame, else the
/// node's), `None` without valid navigation.
fn nav_pose(h: &FlsFrameHeader, altitude: f64) -> Option<SonarPose> {
    (h.nav_valid == 1).then(|| SonarPose {
        position_ned_m: h.nav_position_ned_m,
        orientation_rad: h.nav_orientation_rad,
        mounting: h.mounting,
        altitude_m: if h.nav_altitude_valid == 1 && h.nav_altitude_m.is_finite() {
            h.nav_altitude_m
        } else {
            altitude
        },
    })
}

/// The detector's verification of a link hypothesis (`detector.rs`, `LinkDetector::verify`):
/// mean NCC of every part's template where the link puts it; `None` with fewer than half of
/// them inside the fan.
fn verify(
    l: &IdentifiedLink,
    pose: &SonarPose,
    cfg: &DetectorConfig,
    templates: &[Template],
    grid: &CartesianGrid,
    m: &Matching,
) -> Option<f64> {
    let kinds: &[PartType] = match l.parts.first()?.1.pose() {
        LinkPose::Flat => &PartType::FLAT,
        LinkPose::OnEdge => &PartType::ON_EDGE,
    };
    let z = pose.seabed_z_ned() - cfg.part_height_m();
    let (sp, cp) = l.orientation_rad.sin_cos();
    let (mut sum, mut n) = (0.0, 0usize);
    for &part in kinds {
        let a = part.anchor_link_frame(&cfg.link);
        let p = [
            l.centre_m[0] + a[0] * cp - a[1] * sp,
            l.centre_m[1] + a[0] * sp + a[1] * cp,
        ];
        let (r, c) = m.pixel(
            grid,
            pose.world_to_image(pose.sonar_horizontal_to_world(p, z)),
        );
        let best_dphi = templates
            .iter()
            .filter(|t| t.part == part)
            .map(|t| wrap_axial(t.orientation_rad - l.orientation_rad).abs())
            .fold(f64::INFINITY, f64::min);
        let score = templates
            .iter()
            .filter(|t| {
                t.part == part
                    && (wrap_axial(t.orientation_rad - l.orientation_rad).abs() - best_dphi).abs()
                        < 1e-9
            })
            .filter_map(|t| {
                m.strict(
                    t,
                    (r - t.anchor_row).round() as i64,
                    (c - t.anchor_col).round() as i64,
                    cfg.matching.min_window_std,
                )
            })
            .fold(None, |acc: Option<f64>, v| {
                Some(acc.map_or(v, |a| a.max(v)))
            });
        if let Some(s) = score {
            sum += s;
            n += 1;
        }
    }
    (2 * n >= kinds.len()).then(|| sum / n as f64)
}

// --- Truth -----------------------------------------------------------------------------------

fn true_pose(t: &TruthPose, mounting: Mounting) -> SonarPose {
    SonarPose {
        position_ned_m: t.position,
        orientation_rad: t.orientation,
        mounting,
        altitude_m: t.altitude,
    }
}

fn ids_in_fls(bits: &[u64; 4]) -> Vec<usize> {
    (0..256)
        .filter(|&i| bits[i / 64] >> (i % 64) & 1 == 1)
        .collect()
}

/// One true part seen in one enhanced image.
#[derive(Clone)]
struct PartSeen {
    link: usize,
    part: PartType,
    /// Sonar horizontal frame (true pose), m, and the link's canonical orientation there.
    horizontal: [f64; 2],
    orientation: f64,
    /// Template detection of its type within d/2 in this image.
    hit: bool,
    /// Best NCC of its templates near it (window inside the fan), and the matcher-like score
    /// when the window may leave the fan, with that window's coverage.
    strict: Option<f64>,
    /// Orientation of the template that gave `strict`, fan plane.
    strict_phi: f64,
    relaxed: Option<(f64, f64)>,
}

/// The true parts of link `l` in the sonar's horizontal frame of `pose`, labelled in the
/// canonical orientation (as `catena eval detector` does).
fn true_parts(
    l: &TrueLink,
    pose: &SonarPose,
    cfg: &DetectorConfig,
) -> (f64, Vec<(PartType, [f64; 2])>) {
    let (hx, hy) = pose.horizontal_axes();
    let o = pose.sonar_origin_ned();
    let to_s = |w: [f64; 3]| {
        let d = [w[0] - o.x, w[1] - o.y];
        [d[0] * hx[0] + d[1] * hx[1], d[0] * hy[0] + d[1] * hy[1]]
    };
    let c = to_s(l.centre);
    let a = to_s([
        l.centre[0] + l.axis[0],
        l.centre[1] + l.axis[1],
        l.centre[2] + l.axis[2],
    ]);
    let phi = wrap_axial((a[1] - c[1]).atan2(a[0] - c[0]));
    let (sp, cp) = phi.sin_cos();
    let kinds: &[PartType] = if l.flat {
        &PartType::FLAT
    } else {
        &PartType::ON_EDGE
    };
    let parts = kinds
        .iter()
        .map(|&p| {
            let q = p.anchor_link_frame(&cfg.link);
            (
                p,
                [c[0] + q[0] * cp - q[1] * sp, c[1] + q[0] * sp + q[1] * cp],
            )
        })
        .collect();
    (phi, parts)
}

#[allow(clippy::too_many_arguments)]
fn see_parts(
    links: &[TrueLink],
    ids: &[usize],
    pose: &SonarPose,
    cfg: &DetectorConfig,
    templates: &[Template],
    grid: &CartesianGrid,
    m: &Matching,
    dets: &[TemplateDetection],
) -> Vec<PartSeen> {
    let (hx, hy) = pose.horizontal_axes();
    let o = pose.sonar_origin_ned();
    let z = pose.seabed_z_ned() - cfg.part_height_m();
    let world = |q: [f64; 2]| {
        [
            o.x + q[0] * hx[0] + q[1] * hy[0],
            o.y + q[0] * hx[1] + q[1] * hy[1],
            z,
        ]
    };
    let d = cfg.link.bar_diameter_m;
    let mut out = Vec::new();
    for l in links.iter().filter(|l| ids.contains(&l.id)) {
        let (phi, parts) = true_parts(l, pose, cfg);
        for (part, q) in parts {
            let im = pose.world_to_image(world(q));
            // The part's orientation in the fan plane (the projection is nearly conformal).
            let im2 =
                pose.world_to_image(world([q[0] + 0.05 * phi.cos(), q[1] + 0.05 * phi.sin()]));
            let dir = (im2[1] - im[1]).atan2(im2[0] - im[0]);
            let phi_img = wrap_axial(dir);
            let label = if is_odd_half_turn(dir, phi_img) {
                part.rotated_half_turn()
            } else {
                part
            };
            let hit = dets.iter().any(|t| {
                t.part == label
                    && (t.position_m[0] - im[0]).hypot(t.position_m[1] - im[1]) < 0.5 * d
            });
            let (r, c) = m.pixel(grid, im);
            let reach = (0.03 / (grid.resolution_m * m.ds as f64)).round() as i64;
            let (mut strict, mut relaxed) = (None::<f64>, None::<(f64, f64)>);
            let mut strict_phi = f64::NAN;
            // Every orientation of its type: the best one shows how far the templates' orientation
            // is from the link's.
            for t in templates.iter().filter(|t| t.part == label) {
                let (r0, c0) = (
                    (r - t.anchor_row).round() as i64,
                    (c - t.anchor_col).round() as i64,
                );
                for dr in -reach..=reach {
                    for dc in -reach..=reach {
                        if dr * dr + dc * dc > reach * reach {
                            continue;
                        }
                        if let Some(s) = m.strict(t, r0 + dr, c0 + dc, cfg.matching.min_window_std)
                        {
                            if strict.is_none_or(|b| s > b) {
                                strict = Some(s);
                                strict_phi = t.orientation_rad;
                            }
                        }
                        if let Some((s, cov)) =
                            m.relaxed(t, r0 + dr, c0 + dc, cfg.matching.min_window_std)
                        {
                            if relaxed.is_none_or(|(b, _)| s > b) {
                                relaxed = Some((s, cov));
                            }
                        }
                    }
                }
            }
            out.push(PartSeen {
                link: l.id,
                part,
                horizontal: q,
                orientation: phi,
                hit,
                strict,
                strict_phi,
                relaxed,
            });
        }
    }
    out
}

fn short(p: PartType) -> &'static str {
    match p {
        PartType::CornerLowerLeft => "LL",
        PartType::CornerUpperLeft => "UL",
        PartType::CornerLowerRight => "LR",
        PartType::CornerUpperRight => "UR",
        PartType::StraightLeft => "SL",
        PartType::StraightRight => "SR",
        PartType::EdgeLowerEnd => "EL",
        PartType::EdgeUpperEnd => "EU",
        PartType::EdgeMiddle => "EM",
    }
}

// --- PNG dump --------------------------------------------------------------------------------

fn write_png(path: &Path, rows: usize, cols: usize, px: &[u8]) -> Res<()> {
    let file = std::fs::File::create(path)?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), cols as u32, rows as u32);
    enc.set_color(png::ColorType::Grayscale);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(px)?;
    Ok(())
}

struct Marks {
    truth_centres: Vec<[f64; 2]>,
    truth_parts: Vec<[f64; 2]>,
    templates: Vec<[f64; 2]>,
    detections: Vec<[f64; 2]>,
    /// Fan-plane box (two corners, m) of the links in view.
    zoom: Option<([f64; 2], [f64; 2])>,
}

fn dump_png(path: &Path, img: &Image, grid: &CartesianGrid, marks: &Marks) -> Res<()> {
    let (rows, cols) = (img.rows, img.cols);
    let mut px: Vec<u8> = img
        .data
        .iter()
        .map(|&v| v.clamp(0.0, 255.0) as u8)
        .collect();
    let mut put = |p: [f64; 2], dr: f64, dc: f64, v: u8| {
        let (r, c) = grid.sonar_to_pixel(p[0], p[1]);
        let (r, c) = ((r + dr).round(), (c + dc).round());
        if r >= 0.0 && c >= 0.0 && (r as usize) < rows && (c as usize) < cols {
            px[r as usize * cols + c as usize] = v;
        }
    };
    for &p in &marks.truth_centres {
        for k in 0..32 {
            let a = k as f64 * std::f64::consts::TAU / 32.0;
            put(p, 8.0 * a.sin(), 8.0 * a.cos(), 160);
        }
    }
    for &p in &marks.truth_parts {
        for (dr, dc) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            put(p, dr, dc, 160);
        }
    }
    for &p in &marks.templates {
        for k in -2..=2 {
            put(p, k as f64, k as f64, 255);
            put(p, k as f64, -k as f64, 255);
        }
    }
    for &p in &marks.detections {
        for k in -6..=6 {
            put(p, k as f64, 0.0, 255);
            put(p, 0.0, k as f64, 255);
        }
    }
    write_png(path, rows, cols, &px)?;
    // The links in view, 3x, in `.zoom.png`.
    if let Some((r0, r1, c0, c1)) = marks.zoom.map(|(a, b)| {
        let (ra, ca) = grid.sonar_to_pixel(a[0], a[1]);
        let (rb, cb) = grid.sonar_to_pixel(b[0], b[1]);
        let clamp = |v: f64, n: usize| v.clamp(0.0, n as f64 - 1.0) as usize;
        (
            clamp(ra.min(rb), rows),
            clamp(ra.max(rb), rows),
            clamp(ca.min(cb), cols),
            clamp(ca.max(cb), cols),
        )
    }) {
        let (zr, zc) = (3 * (r1 - r0 + 1), 3 * (c1 - c0 + 1));
        let mut zoom = vec![0u8; zr * zc];
        for r in 0..zr {
            for c in 0..zc {
                zoom[r * zc + c] = px[(r0 + r / 3) * cols + c0 + c / 3];
            }
        }
        write_png(&path.with_extension("zoom.png"), zr, zc, &zoom)?;
    }
    Ok(())
}

// --- Main ------------------------------------------------------------------------------------

#[derive(Default)]
struct Summary {
    frames: u64,
    rejected: BTreeMap<String, u64>,
    cycles: u64,
    cycles_with_links: u64,
    detections: u64,
    false_detections: u64,
    matches_node: u64,
    compared_node: u64,
    /// link id -> (cycles in view, cycles detected)
    per_link: BTreeMap<usize, (u64, u64)>,
}

fn main() -> Res<()> {
    let a = parse_args()?;
    let cfg = config_from_params(&a.params)?;
    let n = cfg.image.frames_per_enhanced.max(1) as u64;
    let m_images = cfg.grouping.images.max(1);
    let lo = (a.from - a.warmup).max(0.0);
    let log = read_log(&a.log, lo, a.to, a.from)?;
    if let Some(p) = &log.problem {
        eprintln!("warning: {}: {p}", a.log.display());
    }
    let truth_path = a
        .truth
        .clone()
        .or_else(|| a.log.parent().map(|d| d.join("truth.json")));
    let truth_links = match (&truth_path, a.no_truth) {
        (Some(p), false) if p.exists() => read_truth_links(p)?,
        _ => Vec::new(),
    };
    if a.true_nav && log.truth.is_empty() {
        return Err("--true-nav: the log has no sim/truth".into());
    }
    if let Some(d) = &a.dump {
        std::fs::create_dir_all(d)?;
    }
    // Start on a frame that keeps the node's enhancement batches: the node's cycles end on the
    // frames `c` it published, so a batch starts on `c + 1 (mod n)`.
    let phase = log
        .node_frames_before
        .last()
        .map(|&c| (c + 1) % n)
        .or_else(|| log.frames.first().map(|f| f.header.frame_index % n));
    let start = log
        .frames
        .iter()
        .position(|f| f.log_t >= lo - 1e-9 && phase.is_none_or(|p| f.header.frame_index % n == p))
        .ok_or("no FLS frame in the window")?;
    let fallback_altitude = cfg.projection.default_altitude_m;
    let ds = cfg.image.matching_downsample.max(1);
    let d = cfg.link.bar_diameter_m;
    let mut det = LinkDetector::new(cfg);
    let mut sum = Summary::default();
    // Per enhanced image of the grouping window: (template detections, true parts seen).
    let mut window: VecDeque<(Vec<TemplateDetection>, Vec<PartSeen>)> = VecDeque::new();
    let mut regs = [0u32; 3];
    let mut max_dev = 0.0f64;
    let mut prev_header: Option<FlsFrameHeader> = None;
    let mut nav_i = 0usize;
    let mut altitude: Option<f64> = None;
    if !a.quiet {
        println!(
            "# {}: frames {}..{} fed from {:.2} s (frame {}), cycles printed in [{:.2}, {:.2}] s",
            a.log.display(),
            log.frames[start].header.frame_index,
            log.frames.last().map_or(0, |f| f.header.frame_index),
            log.frames[start].log_t,
            log.frames[start].header.frame_index,
            a.from,
            a.to
        );
    }
    for fr in &log.frames[start..] {
        if fr.log_t > a.to + 1e-9 {
            break;
        }
        while nav_i < log.nav_altitude.len() && log.nav_altitude[nav_i].0 <= fr.log_t + 1e-9 {
            altitude = Some(log.nav_altitude[nav_i].1);
            nav_i += 1;
        }
        let truth = log.truth.get(&fr.header.header.stamp_ns).copied();
        let mut header = fr.header;
        if a.true_nav {
            let t = truth.ok_or(format!(
                "--true-nav: no sim/truth at the stamp of frame {}",
                header.frame_index
            ))?;
            header.nav_position_ned_m = t.position;
            header.nav_orientation_rad = t.orientation;
            header.nav_altitude_m = t.altitude;
            header.nav_altitude_valid = 1;
            header.nav_valid = 1;
        }
        det.set_altitude(altitude.or(Some(fallback_altitude)));
        let printing = fr.log_t >= a.from - 1e-9 && !a.quiet;
        if fr.log_t >= a.from - 1e-9 {
            sum.frames += 1;
        }
        let out = match det.process_frame(&header, &fr.samples) {
            Ok(o) => o,
            Err(e) => {
                let why = e.to_string();
                let kind = why
                    .split(": ")
                    .nth(1)
                    .unwrap_or(&why)
                    .split(' ')
                    .next()
                    .unwrap_or("")
                    .to_string();
                if fr.log_t >= a.from - 1e-9 {
                    *sum.rejected.entry(kind).or_default() += 1;
                }
                if printing {
                    println!(
                        "frame {} t {:.2} rejected: {why}",
                        header.frame_index, fr.log_t
                    );
                }
                continue;
            }
        };
        if let Some(r) = out.registration {
            regs[match r.source {
                MotionSource::Image => 0,
                MotionSource::Predicted => 1,
                MotionSource::Unavailable => 2,
            }] += 1;
            // How far the image estimate was from the navigation's prediction.
            if let Some(p) = prev_header
                .as_ref()
                .and_then(|ph| predict_motion(ph, &header))
            {
                let dev = (r.image_motion.dx_m - p.dx_m).hypot(r.image_motion.dy_m - p.dy_m);
                max_dev = max_dev.max(dev);
            }
        }
        prev_header = Some(header);
        if !out.enhanced {
            continue;
        }
        let (Some(enh), Some(map), Some(tset)) =
            (det.last_enhanced(), det.polar_map(), det.templates())
        else {
            continue;
        };
        let grid = *map.grid();
        let matching = Matching::new(enh, map.mask(), ds);
        let seen = match (&truth, truth_links.is_empty()) {
            (Some(t), false) => see_parts(
                &truth_links,
                &ids_in_fls(&t.links_in_fls),
                &true_pose(t, header.mounting),
                &cfg,
                &tset.templates,
                &grid,
                &matching,
                &out.template_detections,
            ),
            _ => Vec::new(),
        };
        window.push_back((out.template_detections.clone(), seen));
        while window.len() > m_images {
            window.pop_front();
        }
        let Some(cycle) = out.cycle else { continue };
        if fr.log_t < a.from - 1e-9 {
            regs = [0; 3];
            max_dev = 0.0;
            continue;
        }
        sum.cycles += 1;
        if !cycle.detections.is_empty() {
            sum.cycles_with_links += 1;
        }
        sum.detections += cycle.detections.len() as u64;
        let pose = nav_pose(&header, altitude.unwrap_or(fallback_altitude));
        // The hypotheses before verification (the detector keeps only the verified ones).
        let hyps = identify(&cycle.parts, &cfg.link, &cfg.identify);
        let tpose = truth.map(|t| true_pose(&t, header.mounting));
        let in_view: Vec<usize> = truth.map_or(Vec::new(), |t| ids_in_fls(&t.links_in_fls));
        // Detections against the true links in view (sonar horizontal frame, true pose).
        let true_centres: Vec<(usize, [f64; 2])> = match &tpose {
            Some(p) => truth_links
                .iter()
                .map(|l| {
                    let (hx, hy) = p.horizontal_axes();
                    let o = p.sonar_origin_ned();
                    let dd = [l.centre[0] - o.x, l.centre[1] - o.y];
                    (
                        l.id,
                        [dd[0] * hx[0] + dd[1] * hx[1], dd[0] * hy[0] + dd[1] * hy[1]],
                    )
                })
                .collect(),
            None => Vec::new(),
        };
        let nearest = |c: [f64; 2]| {
            true_centres
                .iter()
                .map(|(id, t)| (*id, (t[0] - c[0]).hypot(t[1] - c[1])))
                .min_by(|x, y| x.1.total_cmp(&y.1))
        };
        let mut detected: Vec<usize> = Vec::new();
        for dd in &cycle.detections {
            match nearest(dd.center_sonar_m) {
                Some((id, dist)) if dist <= 0.5 * cfg.link.outer_length_m => detected.push(id),
                Some(_) => sum.false_detections += 1,
                None => {}
            }
        }
        for &id in &in_view {
            let e = sum.per_link.entry(id).or_default();
            e.0 += 1;
            if detected.contains(&id) {
                e.1 += 1;
            }
        }
        let node = log.node.get(&header.frame_index);
        if let Some(nd) = node {
            sum.compared_node += 1;
            if nd.len() == cycle.detections.len() {
                sum.matches_node += 1;
            }
        }
        if let Some(dir) = &a.dump {
            let mut marks = Marks {
                truth_centres: Vec::new(),
                truth_parts: Vec::new(),
                templates: out
                    .template_detections
                    .iter()
                    .map(|t| t.position_m)
                    .collect(),
                detections: Vec::new(),
                zoom: None,
            };
            if let Some(tp) = &tpose {
                let z = tp.seabed_z_ned() - cfg.part_height_m();
                for l in &truth_links {
                    marks
                        .truth_centres
                        .push(tp.world_to_image([l.centre[0], l.centre[1], z]));
                }
                if let Some((_, seen)) = window.back() {
                    for s in seen {
                        marks
                            .truth_parts
                            .push(tp.world_to_image(tp.sonar_horizontal_to_world(s.horizontal, z)));
                    }
                    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
                    for p in &marks.truth_parts {
                        for k in 0..2 {
                            lo[k] = lo[k].min(p[k] - 0.3);
                            hi[k] = hi[k].max(p[k] + 0.3);
                        }
                    }
                    if lo[0].is_finite() {
                        marks.zoom = Some((lo, hi));
                    }
                }
            }
            if let Some(p) = &pose {
                let z = p.seabed_z_ned() - cfg.part_height_m();
                for dd in &cycle.detections {
                    marks
                        .detections
                        .push(p.world_to_image(p.sonar_horizontal_to_world(dd.center_sonar_m, z)));
                }
            }
            if let Some(enh) = det.last_enhanced() {
                dump_png(
                    &dir.join(format!("cycle_{:06}.png", header.frame_index)),
                    enh,
                    &grid,
                    &marks,
                )?;
            }
        }
        if !printing {
            regs = [0; 3];
            max_dev = 0.0;
            continue;
        }
        // The cycle line.
        let per_image: Vec<String> = window.iter().map(|(t, _)| t.len().to_string()).collect();
        let mut by_type: BTreeMap<&str, usize> = BTreeMap::new();
        for p in &cycle.parts {
            *by_type.entry(short(p.part)).or_default() += 1;
        }
        let types: Vec<String> = by_type.iter().map(|(k, v)| format!("{k}{v}")).collect();
        println!(
            "cycle frame {} t {:.2} (ping {:.2}) reg I{} P{} U{} dev {:.1} cm | templates {} [{}] | parts {} [{}] | hyp {} | links {}{}",
            header.frame_index,
            fr.log_t,
            header.header.stamp_ns as f64 * 1e-9,
            regs[0],
            regs[1],
            regs[2],
            100.0 * max_dev,
            per_image.iter().map(|s| s.parse::<usize>().unwrap_or(0)).sum::<usize>(),
            per_image.join(" "),
            cycle.parts.len(),
            types.join(" "),
            hyps.len(),
            cycle.detections.len(),
            match node {
                Some(nd) => format!(" | node {}", nd.len()),
                None => String::new(),
            }
        );
        regs = [0; 3];
        max_dev = 0.0;
        // Hypotheses with their verification.
        if let (Some(p), Some(map), Some(tset)) = (&pose, det.polar_map(), det.templates()) {
            for h in &hyps {
                let v = verify(h, p, &cfg, &tset.templates, map.grid(), &matching);
                let verdict = match v {
                    None => "dropped: fewer than half its parts inside the fan".to_string(),
                    Some(v) if v < cfg.identify.min_verification => {
                        format!("dropped: verification < {}", cfg.identify.min_verification)
                    }
                    Some(v) if h.chain_supported && v < cfg.identify.chain_min_verification => {
                        format!(
                            "dropped: chain-supported, verification < {}",
                            cfg.identify.chain_min_verification
                        )
                    }
                    Some(_) => "accepted".to_string(),
                };
                let parts: Vec<&str> = h.parts.iter().map(|(_, p)| short(*p)).collect();
                let near = nearest(h.centre_m)
                    .map(|(id, dist)| format!(" nearest true link {id} at {:.2} m", dist))
                    .unwrap_or_default();
                println!(
                    "  hyp ({:.2}, {:+.2}) {:.0} deg parts [{}]{} verification {} -> {verdict}{near}",
                    h.centre_m[0],
                    h.centre_m[1],
                    h.orientation_rad.to_degrees(),
                    parts.join(" "),
                    if h.chain_supported { " chain" } else { "" },
                    v.map_or("-".into(), |v| format!("{v:.3}")),
                );
            }
        }
        for dd in &cycle.detections {
            print_detection(dd, nearest(dd.center_sonar_m), cfg.link.outer_length_m);
        }
        // The true links in view.
        if let Some(tp) = &tpose {
            let o = tp.sonar_origin_ned();
            let z = tp.seabed_z_ned();
            for &id in &in_view {
                let Some(l) = truth_links.iter().find(|l| l.id == id) else {
                    continue;
                };
                let c = true_centres
                    .iter()
                    .find(|(i, _)| *i == id)
                    .map_or([f64::NAN; 2], |x| x.1);
                let slant = ((l.centre[0] - o.x).powi(2)
                    + (l.centre[1] - o.y).powi(2)
                    + (z - cfg.part_height_m() - o.z).powi(2))
                .sqrt();
                let newest = window.back().map(|(_, s)| s.as_slice()).unwrap_or(&[]);
                let mut line = format!(
                    "  truth link {id} {} at ({:.2}, {:+.2}) bearing {:+.1} deg slant {:.2} m{}:",
                    if l.flat { "flat" } else { "on edge" },
                    c[0],
                    c[1],
                    c[1].atan2(c[0]).to_degrees(),
                    slant,
                    if detected.contains(&id) {
                        " DETECTED"
                    } else {
                        ""
                    }
                );
                for s in newest.iter().filter(|s| s.link == id) {
                    let hits = window
                        .iter()
                        .filter(|(_, seen)| {
                            seen.iter()
                                .any(|x| x.link == id && x.part == s.part && x.hit)
                        })
                        .count();
                    let grouped = cycle.parts.iter().any(|g: &GroupedPart| {
                        g.part == s.part
                            && (g.position_m[0] - s.horizontal[0])
                                .hypot(g.position_m[1] - s.horizontal[1])
                                < 0.5 * d
                    });
                    let strict = s.strict.map_or("-".into(), |v| {
                        if a.parts {
                            format!("{v:.2}@{:.0}deg", s.strict_phi.to_degrees())
                        } else {
                            format!("{v:.2}")
                        }
                    });
                    let relaxed = s
                        .relaxed
                        .map_or("-".into(), |(v, cov)| format!("{v:.2}@{:.0}%", 100.0 * cov));
                    if a.parts {
                        // Grouped parts of any type within d of it.
                        let near: Vec<String> = cycle
                            .parts
                            .iter()
                            .map(|g| {
                                (
                                    g,
                                    (g.position_m[0] - s.horizontal[0])
                                        .hypot(g.position_m[1] - s.horizontal[1]),
                                )
                            })
                            .filter(|(_, e)| *e < d)
                            .map(|(g, e)| {
                                // Error along / across the true link axis.
                                let (sn, cs) = s.orientation.sin_cos();
                                let (ex, ey) = (
                                    g.position_m[0] - s.horizontal[0],
                                    g.position_m[1] - s.horizontal[1],
                                );
                                format!(
                                    "{} {:.1}cm ({:+.1},{:+.1}) {:.0}deg k{} {:.2}",
                                    short(g.part),
                                    100.0 * e,
                                    100.0 * (ex * cs + ey * sn),
                                    100.0 * (-ex * sn + ey * cs),
                                    g.orientation_rad.to_degrees(),
                                    g.support,
                                    g.score
                                )
                            })
                            .collect();
                        line.push_str(&format!(
                            "\n    {:<18} ({:.2}, {:+.2}) {:.0}deg hits {hits}/{} ncc {strict} (~{relaxed}){} near [{}]",
                            s.part.name(),
                            s.horizontal[0],
                            s.horizontal[1],
                            s.orientation.to_degrees(),
                            window.len(),
                            if grouped { " grouped" } else { "" },
                            near.join(", ")
                        ));
                    } else {
                        line.push_str(&format!(
                            " {} {hits}/{} {strict}~{relaxed}{}",
                            short(s.part),
                            window.len(),
                            if grouped { " G" } else { "" }
                        ));
                    }
                }
                println!("{line}");
            }
        }
    }
    println!(
        "summary: {} frames fed in [{:.2}, {:.2}] s, rejected {:?}, {} cycles, {} with links, {} detections ({} false: farther than half a link from every true link), node agreed on the count in {}/{} cycles",
        sum.frames,
        a.from,
        a.to,
        sum.rejected,
        sum.cycles,
        sum.cycles_with_links,
        sum.detections,
        sum.false_detections,
        sum.matches_node,
        sum.compared_node
    );
    for (id, (inv, dc)) in &sum.per_link {
        println!("  true link {id}: in view in {inv} cycles, detected in {dc}");
    }
    Ok(())
}

fn print_detection(d: &LinkDetection, nearest: Option<(usize, f64)>, length: f64) {
    let truth = match nearest {
        Some((id, dist)) if dist <= 0.5 * length => format!(" -> true link {id} ({dist:.3} m)"),
        Some((id, dist)) => format!(" -> FALSE (nearest true link {id} at {dist:.2} m)"),
        None => String::new(),
    };
    println!(
        "  link ({:.2}, {:+.2}) world ({:.2}, {:.2}) {:.0} deg score {:.3} parts {:#011b} support {}{truth}",
        d.center_sonar_m[0],
        d.center_sonar_m[1],
        d.center_world_ned_m[0],
        d.center_world_ned_m[1],
        d.orientation_sonar_rad.to_degrees(),
        d.score,
        d.parts,
        d.support
    );
}
