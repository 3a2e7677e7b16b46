//! The FLS chain-link detector: the whole chain of section 2.1 of the paper, frame by frame.
//!
//! For every FLS frame ([`LinkDetector::process_frame`]):
//! 1. checks (header, payload size, empty or saturated frame): bad frames are reported as a
//!    [`FrameError`] and skipped, the detector's state is untouched;
//! 2. polar -> Cartesian fan image ([`crate::polar`]);
//! 3. registration with the previous frame ([`crate::registration`]), falling back to the
//!    motion predicted from the navigation estimates of the two frames when the image estimate
//!    is weak;
//! 4. *image enhancement*: every n frames, the n frames warped into the newest one and
//!    averaged;
//! 5. *pattern matching* on each enhanced image: FFT NCC of every template
//!    ([`crate::templates`], [`crate::ncc`]), the strongest location per template;
//! 6. *grouping*: the template detections of the last m enhanced images, moved into the newest
//!    image by the composed registrations, clustered; a part is valid with k detections
//!    ([`crate::grouping`]);
//! 7. projection of the valid parts onto the seabed in the sonar's horizontal frame through the
//!    navigation estimate and the sonar mounting of the newest frame (flat seabed, see
//!    [`crate::projection`]), then *link identification*, *orientation* and *centre*
//!    ([`crate::identify`]);
//! 8. the links as [`LinkDetection`]s (sonar horizontal frame and world NED).
//!
//! Steps 6-8 form one *detector cycle*, every `grouping.stride` enhanced images once m images
//! are held; [`FrameOutput::cycle`] is `Some` exactly then (possibly with zero links).
//! Deterministic: the same frames give the same detections.

use crate::config::DetectorConfig;
use crate::enhance::{EnhanceError, Enhancer};
use crate::grouping::{group, Accumulator, GroupedPart, GroupingParams, TemplateDetection};
use crate::identify::{identify, IdentifiedLink};
use crate::ncc::{ncc_at, MatchOptions, Matcher};
use crate::polar::{Image, PolarError, PolarToCartesian};
use crate::projection::SonarPose;
use crate::registration::{
    predict_motion, Motion2, MotionSource, PreparedFrame, Registrar, Registration,
    RegistrationConfig, RegistrationError,
};
use crate::templates::{self, is_odd_half_turn, wrap_axial, LinkPose, PartType, TemplateSet};
use catena_bus::msg::{FlsFrameHeader, InvalidMessage, LinkDetection, MAX_DETECTIONS};
use nalgebra::{Isometry2, Vector2};

/// Why a frame was skipped. The detector's state is unchanged by a skipped frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The header fails validation (non-finite navigation, counts out of range) or the
    /// payload size does not match it.
    #[error("FLS frame {frame}: {source}")]
    InvalidHeader {
        frame: u64,
        #[source]
        source: InvalidMessage,
    },
    /// The beam/range geometry cannot be mapped to a Cartesian image.
    #[error("FLS frame {frame}: {source}")]
    Geometry {
        frame: u64,
        #[source]
        source: PolarError,
    },
    /// (Almost) every sample is zero.
    #[error("FLS frame {frame}: empty frame ({nonzero_fraction:.4} of the samples are non-zero)")]
    Empty { frame: u64, nonzero_fraction: f64 },
    /// Too many samples at full scale.
    #[error("FLS frame {frame}: saturated frame ({saturated_fraction:.3} of the samples at 255)")]
    Saturated { frame: u64, saturated_fraction: f64 },
    /// Enhancement could not run (internal size mismatch).
    #[error("FLS frame {frame}: enhancement: {source}")]
    Enhancement {
        frame: u64,
        #[source]
        source: EnhanceError,
    },
    /// Registration could not run (internal size mismatch or bad registration config).
    #[error("FLS frame {frame}: registration: {source}")]
    Registration {
        frame: u64,
        #[source]
        source: RegistrationError,
    },
}

/// Counters since the detector was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DetectorStats {
    pub frames: u64,
    pub frames_rejected: u64,
    pub registrations_image: u64,
    pub registrations_predicted: u64,
    pub registrations_unavailable: u64,
    pub enhanced_images: u64,
    pub template_detections: u64,
    pub cycles: u64,
    pub links: u64,
    /// Links dropped because their frame had no valid navigation.
    pub links_without_nav: u64,
    /// State resets (geometry change or a gap in the frames).
    pub resets: u64,
}

/// Wall time spent in each stage since the detector was created (diagnostics only: never used
/// by the algorithm, so the detections stay deterministic).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimes {
    pub polar_s: f64,
    pub registration_s: f64,
    pub enhancement_s: f64,
    pub matching_s: f64,
    pub grouping_identification_s: f64,
}

/// The result of one detector cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleOutput {
    /// Frame index of the newest frame (the coordinates everything is expressed in).
    pub frame_index: u64,
    pub detections: Vec<LinkDetection>,
    /// Valid link parts (positions on the seabed, sonar horizontal frame).
    pub parts: Vec<GroupedPart>,
    /// Identified links (sonar horizontal frame), same order as `detections`.
    pub links: Vec<IdentifiedLink>,
}

/// What one frame produced.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameOutput {
    /// The registration with the previous frame (`None` for the first frame after a reset).
    pub registration: Option<Registration>,
    /// True when this frame completed an enhanced image.
    pub enhanced: bool,
    /// Template detections of that enhanced image (fan-plane sonar metres).
    pub template_detections: Vec<TemplateDetection>,
    /// `Some` when this frame completed a detector cycle.
    pub cycle: Option<CycleOutput>,
}

/// Everything that depends on the frame geometry; rebuilt when it changes.
struct Geometry {
    p2c: PolarToCartesian,
    registrar: Registrar,
    enhancer: Enhancer,
    matcher: Matcher,
    templates: TemplateSet,
    /// Downsampling factor of the matching image, and its valid mask.
    ds: usize,
    ds_mask: Vec<f32>,
}

/// The detector (see the module documentation).
pub struct LinkDetector {
    cfg: DetectorConfig,
    registration_cfg: RegistrationConfig,
    geometry: Option<Geometry>,
    altitude_m: Option<f64>,
    prev: Option<(FlsFrameHeader, PreparedFrame)>,
    /// Pose of the newest frame in the last enhanced image's coordinates.
    since_enhanced: Motion2,
    have_enhanced: bool,
    acc: Accumulator,
    enhanced_since_cycle: usize,
    last_enhanced: Option<Image>,
    /// The last enhanced image reduced to the matching grid (for the verification).
    last_matching: Vec<f32>,
    stats: DetectorStats,
    times: StageTimes,
    /// Threads of the template matching (`None`: the matcher's default).
    threads: Option<usize>,
}

impl std::fmt::Debug for LinkDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LinkDetector")
            .field("cfg", &self.cfg)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl LinkDetector {
    /// A detector with `config` (validate it first: [`DetectorConfig::validate`]); the
    /// registration takes `config.registration`.
    pub fn new(config: DetectorConfig) -> Self {
        let reg = config.registration.to_registration_config();
        Self::with_registration(config, reg)
    }

    /// A detector with explicit registration parameters.
    pub fn with_registration(config: DetectorConfig, registration: RegistrationConfig) -> Self {
        LinkDetector {
            acc: Accumulator::new(config.grouping.images),
            cfg: config,
            registration_cfg: registration,
            geometry: None,
            altitude_m: None,
            prev: None,
            since_enhanced: Motion2::IDENTITY,
            have_enhanced: false,
            enhanced_since_cycle: 0,
            last_enhanced: None,
            last_matching: Vec::new(),
            stats: DetectorStats::default(),
            times: StageTimes::default(),
            threads: None,
        }
    }

    /// Runs the template matching, the costliest stage, on `threads` threads (at least 1;
    /// default: the available parallelism, at most 4). The detections do not depend on it.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.threads = Some(threads.max(1));
        if let Some(g) = self.geometry.as_mut() {
            g.matcher.set_threads(threads);
        }
        self
    }

    pub fn config(&self) -> &DetectorConfig {
        &self.cfg
    }

    pub fn stats(&self) -> DetectorStats {
        self.stats
    }

    /// Time spent per stage (diagnostics).
    pub fn stage_times(&self) -> StageTimes {
        self.times
    }

    /// The altitude above the seabed (m) to use for frames that carry none
    /// (`nav_altitude_valid == 0`), e.g. the latest navigation estimate; `None` = the config's
    /// `projection.default_altitude_m`. Non-finite or negative values are ignored.
    pub fn set_altitude(&mut self, altitude_m: Option<f64>) {
        self.altitude_m = altitude_m.filter(|a| a.is_finite() && *a >= 0.0);
    }

    /// The last enhanced image (full resolution), for inspection.
    pub fn last_enhanced(&self) -> Option<&Image> {
        self.last_enhanced.as_ref()
    }

    /// The templates in use (after the first frame).
    pub fn templates(&self) -> Option<&TemplateSet> {
        self.geometry.as_ref().map(|g| &g.templates)
    }

    /// The Cartesian map in use (after the first frame).
    pub fn polar_map(&self) -> Option<&PolarToCartesian> {
        self.geometry.as_ref().map(|g| &g.p2c)
    }

    /// Forgets every held frame and detection (keeps the geometry and the counters).
    pub fn reset(&mut self) {
        self.prev = None;
        if let Some(g) = self.geometry.as_mut() {
            g.enhancer.reset();
        }
        self.since_enhanced = Motion2::IDENTITY;
        self.have_enhanced = false;
        self.acc.clear();
        self.enhanced_since_cycle = 0;
        self.stats.resets += 1;
    }

    /// Processes one frame and returns the link detections of the detector cycle it
    /// completed (empty when it completed none, or when the cycle found no link). Use
    /// [`Self::process_frame`] to tell those apart.
    pub fn process(
        &mut self,
        header: &FlsFrameHeader,
        samples: &[u8],
    ) -> Result<Vec<LinkDetection>, FrameError> {
        Ok(self
            .process_frame(header, samples)?
            .cycle
            .map(|c| c.detections)
            .unwrap_or_default())
    }

    /// Checks a frame without changing any state.
    pub fn check_frame(&self, header: &FlsFrameHeader, samples: &[u8]) -> Result<(), FrameError> {
        let frame = header.frame_index;
        header
            .validate_with_payload(samples.len())
            .map_err(|source| FrameError::InvalidHeader { frame, source })?;
        let n = samples.len().max(1) as f64;
        let nonzero = samples.iter().filter(|&&v| v != 0).count() as f64 / n;
        if samples.is_empty() || nonzero < self.cfg.input.min_nonzero_fraction.max(1e-12) {
            return Err(FrameError::Empty {
                frame,
                nonzero_fraction: nonzero,
            });
        }
        let saturated = samples.iter().filter(|&&v| v == 255).count() as f64 / n;
        if saturated > self.cfg.input.max_saturated_fraction {
            return Err(FrameError::Saturated {
                frame,
                saturated_fraction: saturated,
            });
        }
        Ok(())
    }

    /// Processes one frame (see the module documentation).
    pub fn process_frame(
        &mut self,
        header: &FlsFrameHeader,
        samples: &[u8],
    ) -> Result<FrameOutput, FrameError> {
        self.stats.frames += 1;
        let frame = header.frame_index;
        let r = self.process_checked(header, samples);
        if r.is_err() {
            self.stats.frames_rejected += 1;
        }
        r.map_err(|e| {
            tracing::debug!(frame, error = %e, "FLS frame skipped");
            e
        })
    }

    fn process_checked(
        &mut self,
        header: &FlsFrameHeader,
        samples: &[u8],
    ) -> Result<FrameOutput, FrameError> {
        self.check_frame(header, samples)?;
        let frame = header.frame_index;
        // Geometry (rebuilt on change: everything held is in the old geometry).
        let rebuild = match &self.geometry {
            Some(g) => !g.p2c.matches(header),
            None => true,
        };
        if rebuild {
            let g = self.build_geometry(header)?;
            if self.geometry.is_some() {
                self.reset();
            }
            self.geometry = Some(g);
        }
        // A gap in time: the motion since the previous frame is unknown.
        if let Some((ph, _)) = &self.prev {
            let dt = header.header.stamp_ns as f64 * 1e-9 - ph.header.stamp_ns as f64 * 1e-9;
            if !(0.0..=self.cfg.input.max_frame_gap_s).contains(&dt) {
                tracing::info!(
                    frame,
                    dt_s = dt,
                    "gap in the FLS frames: detector state reset"
                );
                self.reset();
            }
        }
        let Some(g) = self.geometry.as_mut() else {
            // build_geometry succeeded above, so this cannot happen; report it as a geometry
            // problem rather than panic.
            return Err(FrameError::Geometry {
                frame,
                source: PolarError::TooFew {
                    beams: header.num_beams as usize,
                    samples: header.num_samples as usize,
                },
            });
        };
        let t0 = std::time::Instant::now();
        let image = g
            .p2c
            .to_image(samples)
            .map_err(|source| FrameError::Geometry { frame, source })?;
        let t1 = std::time::Instant::now();
        self.times.polar_s += (t1 - t0).as_secs_f64();
        let prepared = g
            .registrar
            .prepare(&image)
            .map_err(|source| FrameError::Registration { frame, source })?;
        let mut out = FrameOutput::default();
        let motion = match &self.prev {
            Some((ph, pp)) => {
                let predicted = predict_motion(ph, header);
                let reg = g
                    .registrar
                    .register_prepared(pp, &prepared, predicted)
                    .map_err(|source| FrameError::Registration { frame, source })?;
                match reg.source {
                    MotionSource::Image => self.stats.registrations_image += 1,
                    MotionSource::Predicted => self.stats.registrations_predicted += 1,
                    MotionSource::Unavailable => self.stats.registrations_unavailable += 1,
                }
                out.registration = Some(reg);
                Some(reg.motion)
            }
            None => None,
        };
        self.prev = Some((*header, prepared));
        let t2 = std::time::Instant::now();
        self.times.registration_s += (t2 - t1).as_secs_f64();
        // Enhancement: every n frames, the n registered frames averaged into the newest.
        if let Some(m) = motion {
            self.since_enhanced = self.since_enhanced.then(&m);
        }
        let enhanced = g
            .enhancer
            .push(&image, motion.as_ref())
            .map_err(|source| FrameError::Enhancement { frame, source })?;
        let t3 = std::time::Instant::now();
        self.times.enhancement_s += (t3 - t2).as_secs_f64();
        let Some(enhanced) = enhanced else {
            return Ok(out);
        };
        let enhanced = enhanced.image;
        self.stats.enhanced_images += 1;
        out.enhanced = true;
        let (dets, matching) = match_templates(&enhanced, g, &self.cfg);
        self.last_matching = matching;
        let t4 = std::time::Instant::now();
        self.times.matching_s += (t4 - t3).as_secs_f64();
        self.stats.template_detections += dets.len() as u64;
        out.template_detections = dets.clone();
        self.last_enhanced = Some(enhanced);
        // Grouping: older enhanced images move into this one.
        let to_new = if self.have_enhanced {
            old_to_new_isometry(&self.since_enhanced)
        } else {
            Isometry2::identity()
        };
        self.acc.push(&to_new, dets);
        self.since_enhanced = Motion2::IDENTITY;
        self.have_enhanced = true;
        self.enhanced_since_cycle += 1;
        if !(self.acc.is_full() && self.enhanced_since_cycle >= self.cfg.grouping.stride) {
            return Ok(out);
        }
        self.enhanced_since_cycle = 0;
        out.cycle = Some(self.cycle(header));
        self.times.grouping_identification_s += t4.elapsed().as_secs_f64();
        Ok(out)
    }

    fn build_geometry(&self, header: &FlsFrameHeader) -> Result<Geometry, FrameError> {
        let frame = header.frame_index;
        let p2c = PolarToCartesian::from_header(header, self.cfg.image.resolution_m)
            .map_err(|source| FrameError::Geometry { frame, source })?;
        let registrar = Registrar::new(&p2c, self.registration_cfg.clone())
            .map_err(|source| FrameError::Registration { frame, source })?;
        let enhancer = Enhancer::new(p2c.grid(), p2c.mask(), self.cfg.image.frames_per_enhanced)
            .map_err(|source| FrameError::Enhancement { frame, source })?;
        let grid = *p2c.grid();
        let ds = self.cfg.image.matching_downsample.max(1);
        let ds_rows = grid.rows / ds;
        let ds_cols = grid.cols / ds;
        let templates = templates::generate(
            &self.cfg.link,
            &self.cfg.templates,
            grid.resolution_m * ds as f64,
        );
        let mut matcher = Matcher::new(ds_rows, ds_cols, &templates.templates);
        if let Some(n) = self.threads {
            matcher.set_threads(n);
        }
        let ds_mask = downsample(&p2c.mask().data, grid.rows, grid.cols, ds);
        tracing::info!(
            rows = grid.rows,
            cols = grid.cols,
            resolution_m = grid.resolution_m,
            matching_rows = ds_rows,
            matching_cols = ds_cols,
            templates = templates.templates.len(),
            matching_threads = matcher.threads(),
            "FLS detector geometry"
        );
        Ok(Geometry {
            p2c,
            registrar,
            enhancer,
            matcher,
            templates,
            ds,
            ds_mask,
        })
    }

    /// The navigation pose of a frame, `None` without valid navigation.
    fn pose(&self, h: &FlsFrameHeader) -> Option<SonarPose> {
        if h.nav_valid != 1 {
            return None;
        }
        let altitude_m = if h.nav_altitude_valid == 1 && h.nav_altitude_m.is_finite() {
            h.nav_altitude_m
        } else {
            self.altitude_m
                .unwrap_or(self.cfg.projection.default_altitude_m)
        };
        Some(SonarPose {
            position_ned_m: h.nav_position_ned_m,
            orientation_rad: h.nav_orientation_rad,
            mounting: h.mounting,
            altitude_m,
        })
    }

    /// Verification of an identified link: the mean NCC, in the last matching image, of the
    /// template of every part of its pose (all 6 of a flat link, all 3 of a link on edge) at
    /// the place and orientation the link puts it — the parts that were not detected must
    /// look right too. `None` when fewer than half of them fall inside the fan.
    fn verify(&self, l: &IdentifiedLink, pose: &SonarPose, height: f64) -> Option<f64> {
        let g = self.geometry.as_ref()?;
        let grid = *g.p2c.grid();
        let f = g.ds as f64;
        let half = 0.5 * (f - 1.0);
        let (rows, cols) = (grid.rows / g.ds, grid.cols / g.ds);
        if self.last_matching.len() != rows * cols {
            return None;
        }
        let kinds: &[PartType] = match l.parts.first()?.1.pose() {
            LinkPose::Flat => &PartType::FLAT,
            LinkPose::OnEdge => &PartType::ON_EDGE,
        };
        let z = pose.seabed_z_ned() - height;
        let (sp, cp) = l.orientation_rad.sin_cos();
        let mut sum = 0.0;
        let mut n = 0usize;
        for &part in kinds {
            let a = part.anchor_link_frame(&self.cfg.link);
            let p = [
                l.centre_m[0] + a[0] * cp - a[1] * sp,
                l.centre_m[1] + a[0] * sp + a[1] * cp,
            ];
            let w = pose.sonar_horizontal_to_world(p, z);
            let im = pose.world_to_image(w);
            let (r, c) = grid.sonar_to_pixel(im[0], im[1]);
            let (r, c) = ((r - half) / f, (c - half) / f);
            // Templates of this part at the orientation nearest the link's (all variants).
            let best_dphi = g
                .templates
                .templates
                .iter()
                .filter(|t| t.part == part)
                .map(|t| wrap_axial(t.orientation_rad - l.orientation_rad).abs())
                .fold(f64::INFINITY, f64::min);
            let score = g
                .templates
                .templates
                .iter()
                .filter(|t| {
                    t.part == part
                        && (wrap_axial(t.orientation_rad - l.orientation_rad).abs() - best_dphi)
                            .abs()
                            < 1e-9
                })
                .filter_map(|t| {
                    ncc_at(
                        &self.last_matching,
                        &g.ds_mask,
                        rows,
                        cols,
                        &t.data,
                        t.rows,
                        t.cols,
                        (r - t.anchor_row).round() as i64,
                        (c - t.anchor_col).round() as i64,
                        self.cfg.matching.min_window_std,
                    )
                })
                .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))));
            if let Some(s) = score {
                sum += s;
                n += 1;
            }
        }
        (2 * n >= kinds.len()).then(|| sum / n as f64)
    }

    /// Steps 6-8 on the accumulated detections, in the coordinates of frame `header`.
    fn cycle(&mut self, header: &FlsFrameHeader) -> CycleOutput {
        self.stats.cycles += 1;
        let params = GroupingParams {
            min_detections: self.cfg.grouping.min_detections,
            radius_m: self.cfg.grouping.neighbourhood_radius_m,
            angle_tolerance_rad: self.cfg.grouping.angle_tolerance_rad,
        };
        let fan_parts = group(&self.acc.detections(), &params);
        let mut result = CycleOutput {
            frame_index: header.frame_index,
            detections: Vec::new(),
            parts: Vec::new(),
            links: Vec::new(),
        };
        let Some(pose) = self.pose(header) else {
            // Parts are still reported (fan plane); links need the seabed projection.
            result.parts = fan_parts;
            tracing::debug!(frame = header.frame_index, "no valid navigation: no links");
            return result;
        };
        let height = self.cfg.part_height_m();
        let seabed_parts: Vec<GroupedPart> = fan_parts
            .iter()
            .filter_map(|p| project_part(p, &pose, height))
            .collect();
        let mut links: Vec<IdentifiedLink> =
            identify(&seabed_parts, &self.cfg.link, &self.cfg.identify)
                .into_iter()
                .filter_map(|mut l| {
                    let v = self.verify(&l, &pose, height)?;
                    tracing::debug!(
                        frame = header.frame_index,
                        x = l.centre_m[0],
                        y = l.centre_m[1],
                        parts = l.parts.len(),
                        verification = v,
                        "link hypothesis"
                    );
                    if v < self.cfg.identify.min_verification {
                        return None;
                    }
                    if l.chain_supported && v < self.cfg.identify.chain_min_verification {
                        return None;
                    }
                    l.score = v;
                    Some(l)
                })
                .collect();
        links.sort_by(|a, b| {
            b.parts
                .len()
                .cmp(&a.parts.len())
                .then(b.support.cmp(&a.support))
                .then(b.score.total_cmp(&a.score))
                .then(a.centre_m[0].total_cmp(&b.centre_m[0]))
                .then(a.centre_m[1].total_cmp(&b.centre_m[1]))
        });
        links.truncate(MAX_DETECTIONS);
        let z = pose.seabed_z_ned();
        let heading = pose.horizontal_heading_rad();
        for l in &links {
            let world = pose.sonar_horizontal_to_world(l.centre_m, z);
            let d = LinkDetection {
                center_sonar_m: l.centre_m,
                center_world_ned_m: world,
                orientation_sonar_rad: l.orientation_rad,
                orientation_world_rad: wrap_axial(l.orientation_rad + heading),
                score: l.score.clamp(0.0, 1.0),
                parts: l.part_bits(),
                support: l.support as u32,
            };
            if d.center_world_ned_m.iter().all(|v| v.is_finite())
                && d.center_sonar_m.iter().all(|v| v.is_finite())
            {
                result.detections.push(d);
            }
        }
        self.stats.links += result.detections.len() as u64;
        result.parts = seabed_parts;
        result.links = links;
        result
    }
}

/// Pose of the new frame in the old (registration convention) -> isometry moving old
/// coordinates into the new frame (`p_new = iso * p_old`).
pub fn old_to_new_isometry(m: &Motion2) -> Isometry2<f64> {
    let (x, y) = m.old_to_new(0.0, 0.0);
    Isometry2::new(Vector2::new(x, y), -m.dtheta_rad)
}

/// A grouped part moved from the fan plane onto the seabed (sonar horizontal frame); its
/// orientation is carried by projecting a second point along it.
fn project_part(p: &GroupedPart, pose: &SonarPose, height: f64) -> Option<GroupedPart> {
    let a = pose.image_to_seabed(p.position_m[0], p.position_m[1], height)?;
    let step = 0.05;
    let (s, c) = p.orientation_rad.sin_cos();
    let b = pose.image_to_seabed(
        p.position_m[0] + step * c,
        p.position_m[1] + step * s,
        height,
    )?;
    let dir = (b.sonar_m[1] - a.sonar_m[1]).atan2(b.sonar_m[0] - a.sonar_m[0]);
    // Keep the part's labelling: the projected direction stays within a quarter turn of the
    // original (the projection is nearly conformal), so the wrapped value is the right one.
    let orientation = wrap_axial(dir);
    let part = if is_odd_half_turn(dir, orientation) {
        p.part.rotated_half_turn()
    } else {
        p.part
    };
    Some(GroupedPart {
        part,
        orientation_rad: orientation,
        position_m: a.sonar_m,
        score: p.score,
        support: p.support,
    })
}

/// Box-average downsampling by `f` (rows/cols truncated to whole blocks), as the matching
/// reduces the enhanced image and the fan mask.
pub fn downsample(src: &[f32], rows: usize, cols: usize, f: usize) -> Vec<f32> {
    if f <= 1 {
        return src.to_vec();
    }
    let (r2, c2) = (rows / f, cols / f);
    let mut out = vec![0f32; r2 * c2];
    let inv = 1.0 / (f * f) as f32;
    for r in 0..r2 {
        for dr in 0..f {
            let row = &src[(r * f + dr) * cols..(r * f + dr) * cols + c2 * f];
            for c in 0..c2 {
                let mut acc = 0.0;
                for v in &row[c * f..c * f + f] {
                    acc += v;
                }
                out[r * c2 + c] += acc * inv;
            }
        }
    }
    out
}

/// Pattern matching on one enhanced image: the strongest location(s) of every template.
fn match_templates(
    enhanced: &Image,
    g: &mut Geometry,
    cfg: &DetectorConfig,
) -> (Vec<TemplateDetection>, Vec<f32>) {
    let grid = *g.p2c.grid();
    let img = downsample(&enhanced.data, grid.rows, grid.cols, g.ds);
    let d = cfg.link.bar_diameter_m;
    let res = grid.resolution_m * g.ds as f64;
    let opt = MatchOptions {
        peaks: cfg.matching.peaks_per_template,
        separation_px: cfg.matching.peak_separation_d * d / res,
        min_score: cfg.matching.min_score,
        min_coverage: cfg.matching.min_window_coverage,
        min_std: cfg.matching.min_window_std,
    };
    let peaks = g.matcher.match_all(&img, &g.ds_mask, &opt);
    let f = g.ds as f64;
    let half = 0.5 * (f - 1.0);
    let mut out = Vec::new();
    for (t, ps) in g.templates.templates.iter().zip(peaks) {
        for p in ps {
            // Anchor in matching pixels -> full-resolution pixels -> sonar metres.
            let r = (p.row + t.anchor_row) * f + half;
            let c = (p.col + t.anchor_col) * f + half;
            let (x, y) = grid.pixel_to_sonar(r, c);
            out.push(TemplateDetection {
                part: t.part,
                orientation_rad: t.orientation_rad,
                position_m: [x, y],
                score: p.score,
            });
        }
    }
    (
        suppress_other_orientations(out, cfg.matching.orientation_nms_d * d),
        img,
    )
}

/// Of the detections of one part type closer than `radius_m` to each other (the same part
/// matched by templates of neighbouring orientations), keeps the best-scoring one.
/// Deterministic: by score, then input order.
pub fn suppress_other_orientations(
    dets: Vec<TemplateDetection>,
    radius_m: f64,
) -> Vec<TemplateDetection> {
    if radius_m <= 0.0 {
        return dets;
    }
    let mut order: Vec<usize> = (0..dets.len()).collect();
    order.sort_by(|&a, &b| dets[b].score.total_cmp(&dets[a].score).then(a.cmp(&b)));
    let mut kept: Vec<usize> = Vec::new();
    for i in order {
        let d = &dets[i];
        let clash = kept.iter().any(|&k| {
            let o = &dets[k];
            o.part == d.part
                && (o.position_m[0] - d.position_m[0]).hypot(o.position_m[1] - d.position_m[1])
                    < radius_m
        });
        if !clash {
            kept.push(i);
        }
    }
    kept.sort_unstable();
    kept.into_iter().map(|i| dets[i]).collect()
}
