//! Every parameter of the FLS chain-link detector, in one serde (YAML) document.
//!
//! Defaults follow Hurtós et al. 2017 (section 2.1 and 4.2.1) where the paper gives a value:
//! `n = 3` frames per enhanced image, `m = 4` accumulated images for grouping, `k = 4` minimum
//! template detections per link part, a studless link of outer length 6d and outer width 3.35d.
//! Values the paper leaves open (number of template orientations, NCC threshold, neighbourhood
//! radius, echo model of the templates) are documented at their field and were chosen on
//! simulated frames.
//!
//! Every length is in metres, every angle in radians. A YAML file may give any subset of the
//! fields; missing fields take their defaults and unknown fields are an error:
//!
//! ```yaml
//! link: { bar_diameter_m: 0.12 }
//! grouping: { images: 4, min_detections: 3 }
//! ```

use serde::{Deserialize, Serialize};

/// A configuration problem: the field path and what is wrong with it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The YAML text could not be parsed into a [`DetectorConfig`].
    #[error("detector config: {0}")]
    Parse(String),
    /// The file could not be read.
    #[error("detector config {path}: {message}")]
    Io { path: String, message: String },
    /// One or more fields hold invalid values (every problem, one per line).
    #[error("invalid detector config:\n{}", .0.join("\n"))]
    Invalid(Vec<String>),
    /// Problems in a file, each at its place: `file:line:col: error: message`, one per line
    /// (from [`DetectorConfig::from_file`]).
    #[error("{}", .0.join("\n"))]
    Located(Vec<String>),
}

/// Geometry of one chain link (studless by default).
///
/// Link frame: x along the long axis, y across. The bar's centre-line is a stadium: two straight
/// segments of length `outer_length_m - outer_width_m` at y = ±(outer_width_m - bar_diameter_m)/2,
/// joined by half circles of radius (outer_width_m - bar_diameter_m)/2.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "LinkDimensionsSpec")]
pub struct LinkDimensions {
    /// Nominal bar diameter d, m.
    pub bar_diameter_m: f64,
    /// Outer length, m (studless: 6 d).
    pub outer_length_m: f64,
    /// Outer width, m (studless: 3.35 d).
    pub outer_width_m: f64,
}

impl LinkDimensions {
    /// A studless link of nominal diameter `d_m`: 6 d x 3.35 d.
    pub fn studless(d_m: f64) -> Self {
        Self {
            bar_diameter_m: d_m,
            outer_length_m: 6.0 * d_m,
            outer_width_m: 3.35 * d_m,
        }
    }

    /// Half length of each straight segment of the centre-line, m (`s`).
    pub fn half_straight_m(&self) -> f64 {
        0.5 * (self.outer_length_m - self.outer_width_m)
    }

    /// Radius of the end arcs of the centre-line = distance of the straight segments from the
    /// long axis, m (`c`).
    pub fn centreline_radius_m(&self) -> f64 {
        0.5 * (self.outer_width_m - self.bar_diameter_m)
    }
}

/// YAML form of [`LinkDimensions`]: the outer sizes default to a studless link of the given
/// diameter (6 d x 3.35 d).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LinkDimensionsSpec {
    bar_diameter_m: Option<f64>,
    outer_length_m: Option<f64>,
    outer_width_m: Option<f64>,
}

impl TryFrom<LinkDimensionsSpec> for LinkDimensions {
    type Error = String;
    fn try_from(s: LinkDimensionsSpec) -> Result<Self, String> {
        let d = s
            .bar_diameter_m
            .unwrap_or(LinkDimensions::default().bar_diameter_m);
        let studless = LinkDimensions::studless(d);
        Ok(LinkDimensions {
            bar_diameter_m: d,
            outer_length_m: s.outer_length_m.unwrap_or(studless.outer_length_m),
            outer_width_m: s.outer_width_m.unwrap_or(studless.outer_width_m),
        })
    }
}

impl Default for LinkDimensions {
    /// The paper's tank mock-up: 13 studless links, ~7 m, ~40 cm wide (d ≈ 0.13 m).
    fn default() -> Self {
        Self::studless(0.13)
    }
}

/// Polar-to-Cartesian conversion and image enhancement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImageConfig {
    /// Cartesian pixel size, m; `None` = the range resolution of the frames (the paper: 5 mm).
    pub resolution_m: Option<f64>,
    /// n: consecutive registered frames averaged into one enhanced image (the paper: 3).
    pub frames_per_enhanced: usize,
    /// Pattern matching runs on the enhanced image reduced by this integer factor (box
    /// average); 1 = full resolution. Links are tens of pixels across at 5 mm, so 2 keeps the
    /// accuracy (sub-pixel peaks) at a quarter of the cost.
    pub matching_downsample: usize,
}

impl Default for ImageConfig {
    fn default() -> Self {
        Self {
            resolution_m: None,
            frames_per_enhanced: 3,
            matching_downsample: 3,
        }
    }
}

/// Template generation: how many orientations, the window, and the echo model that says what
/// a link looks like in the sonar image (see [`crate::templates`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TemplateConfig {
    /// K: orientations of each template, evenly spread over half a turn (link orientation is
    /// defined modulo pi; the half-turn counterpart types cover the other half).
    pub orientations: usize,
    /// Side of the square template window, in bar diameters (the paper: 32 px at 5 mm with
    /// links ~0.4 m wide, about 1.3 d; larger windows see a part with its shadow context).
    pub window_d: f64,
    /// Grazing angle of the sonar rays on the seabed used by the echo model, rad (the paper's
    /// 15 deg tilt gives about 12-22 deg over the imaged area).
    pub grazing_rad: f64,
    /// Exponent of the incidence term of the echo (1 = Lambertian, larger = more specular).
    pub echo_exponent: f64,
    /// Echo peak of a bar above the lit seabed, dB (8-bit sonar images are log-compressed).
    pub echo_db: f64,
    /// Depth of the acoustic shadow below the lit seabed, dB.
    pub shadow_db: f64,
    /// Blur of the rendered template (sonar point-spread), m.
    pub blur_m: f64,
    /// Neighbours of the chain rendered on each side of a link (alternately in the other
    /// pose, one pitch of 4 d apart along the axis): their shadows and ends fall inside the
    /// part windows. 0 = the link alone.
    pub context_links: usize,
    /// Also match the parts of links standing on edge (ends and middle), so that both links
    /// of the flat / on-edge alternation of a chain on the seabed are found.
    pub on_edge_parts: bool,
    /// Add templates of the upper parts (upper corners, upper end) of the chain's last link,
    /// rendered without the neighbours beyond it (followed from its other end).
    pub chain_end_variants: bool,
}

impl Default for TemplateConfig {
    fn default() -> Self {
        Self {
            orientations: 8,
            window_d: 3.6,
            grazing_rad: 0.20,
            echo_exponent: 1.5,
            echo_db: 14.0,
            shadow_db: 18.0,
            blur_m: 0.004,
            context_links: 2,
            on_edge_parts: true,
            chain_end_variants: true,
        }
    }
}

/// Normalised cross-correlation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MatchingConfig {
    /// Minimum NCC score (-1..1) for a template's strongest location to count as a detection.
    pub min_score: f64,
    /// Locations kept per template and image: 1 = only the strongest (the paper). More peaks
    /// are separated by at least `peak_separation_d` bar diameters.
    pub peaks_per_template: usize,
    /// Minimum distance between peaks of one template, in bar diameters.
    pub peak_separation_d: f64,
    /// Locations of one part type found by templates of different orientations closer than
    /// this (in bar diameters) are one part: only the best-scoring orientation is kept
    /// (0 = keep all).
    pub orientation_nms_d: f64,
    /// Fraction of a template window that must lie inside the valid fan area (1 = all).
    pub min_window_coverage: f64,
    /// Windows whose intensity standard deviation is below this (0..255 scale) are flat
    /// (e.g. outside any echo) and get no score.
    pub min_window_std: f64,
}

impl Default for MatchingConfig {
    fn default() -> Self {
        Self {
            min_score: 0.35,
            peaks_per_template: 4,
            peak_separation_d: 2.0,
            orientation_nms_d: 0.5,
            min_window_coverage: 1.0,
            min_window_std: 1.0,
        }
    }
}

/// Grouping of template detections over several enhanced images.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GroupingConfig {
    /// m: enhanced images whose detections are accumulated (the paper: 4).
    pub images: usize,
    /// A grouping (detector) cycle runs every `stride` enhanced images over the last `images`
    /// ones. `stride == images` is the paper's non-overlapping batches (output at 0.6 Hz with
    /// 8 fps, n = 3, m = 4); the default 1 slides the window by one enhanced image (output at
    /// 2.7 Hz): each link is confirmed in more cycles at the same cost.
    pub stride: usize,
    /// k: minimum detections of one template type within the neighbourhood for a link part to
    /// be valid (the paper: 4).
    pub min_detections: usize,
    /// Neighbourhood radius, m.
    pub neighbourhood_radius_m: f64,
    /// Largest orientation difference between detections counted together, rad (about 1.5
    /// template orientation steps at K = 8).
    pub angle_tolerance_rad: f64,
}

impl Default for GroupingConfig {
    fn default() -> Self {
        Self {
            images: 4,
            stride: 1,
            min_detections: 4,
            neighbourhood_radius_m: 0.06,
            angle_tolerance_rad: 35f64.to_radians(),
        }
    }
}

/// Link identification, orientation and centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentifyConfig {
    /// Tolerance on the distances between parts of one link, as a fraction of the link's
    /// outer width.
    pub distance_tolerance: f64,
    /// Largest angle between a part's template orientation and the link orientation, rad.
    pub angle_tolerance_rad: f64,
    /// Two links of a chain are at least a pitch (4 d = 1.19 outer widths) apart: a link
    /// closer than this fraction of the outer width to a better one is dropped.
    pub duplicate_fraction: f64,
    /// An identified link is kept when the mean NCC of the templates of all its parts (also
    /// those not detected), at the places the link puts them in the newest image, reaches
    /// this (-1..1). It is the link's reported score. Default 0.45: over five simulated
    /// missions (seeds 1-3 straight, 1-2 bent) 11 of the 12 false detections scored 0.40-0.50,
    /// where 9 % of the true ones lie; a replay of two of them at 0.45 kept 94 % of the
    /// detections and 4 of the 17 false ones.
    pub min_verification: f64,
    /// Fewest parts of a flat link (1..=6; singles need `allow_single_part` too).
    pub min_parts: usize,
    /// A flat link with fewer parts than this must have them all on one side (the paper's
    /// same-side combinations); from this many on, parts of both sides may combine.
    pub min_parts_any_side: usize,
    /// Fewest parts of a link on edge (1..=3; singles need `allow_single_on_edge` too).
    pub min_parts_on_edge: usize,
    /// Accept a flat link made of a single part (a lone corner or straight side).
    pub allow_single_part: bool,
    /// Accept a link on edge made of a single part (its end or its middle: one part of a link
    /// on edge fixes it, the middle even without the orientation).
    pub allow_single_on_edge: bool,
    /// Chain context: a link with too few parts for the rules above (a flat link with two
    /// parts, a link on edge with two parts or only its middle) is accepted when the link next
    /// to it in the chain — the other pose, one pitch (inner length) away along its axis, same
    /// orientation — shows parts where the dimensions put them, together at least 3 parts.
    /// Seen across or obliquely, or from a fixed place, a link rarely shows 3 parts of one
    /// side, but the interlaced ends of neighbouring links are the brightest echoes.
    pub chain_context: bool,
    /// Tolerance on the neighbour's centre (one pitch away), as a fraction of the outer width
    /// (chains are slack: the pitch varies by the play of the links).
    pub chain_pitch_tolerance: f64,
    /// Fewest parts of the link itself for the chain context (2..=6).
    pub chain_min_parts: usize,
    /// Fewest parts of the neighbour for the chain context (1..=6).
    pub chain_min_neighbour_parts: usize,
    /// Largest angle between the link's and its neighbour's orientations, rad.
    pub chain_angle_tolerance_rad: f64,
    /// Verification (mean NCC, see `min_verification`) a chain-supported link must reach.
    pub chain_min_verification: f64,
    /// A link on edge supported by its chain neighbour needs its middle and the end away from
    /// that neighbour: its near end lies inside the neighbour's end arc, so it is no evidence
    /// of its own. With this on, the middle and the near end are enough when the neighbour's
    /// parts would make a link on their own (`min_parts`, `min_parts_any_side`) and the chain
    /// goes on beyond the far end (a part of the other neighbour where the dimensions put it;
    /// without that, a stray echo one pitch past the chain's end link made a false link in
    /// the closed loop). Seen obliquely, a link on edge often shows only those two parts: 40
    /// deg off the chain, the link on edge before the crossed link gave its far end in 0 of
    /// 38 detector cycles, its middle in 15 and its near end in 38 (`catena eval detector
    /// --heading-deg 40 --parts`). Off by default: better detector figures, a mixed mission
    /// (the crate README, Known limits).
    pub chain_near_end: bool,
}

impl Default for IdentifyConfig {
    fn default() -> Self {
        Self {
            distance_tolerance: 0.09,
            angle_tolerance_rad: 20f64.to_radians(),
            duplicate_fraction: 1.07,
            min_verification: 0.45,
            min_parts: 3,
            min_parts_any_side: 4,
            min_parts_on_edge: 3,
            allow_single_part: false,
            allow_single_on_edge: false,
            chain_context: true,
            chain_pitch_tolerance: 0.25,
            chain_min_parts: 2,
            chain_min_neighbour_parts: 2,
            chain_angle_tolerance_rad: 10f64.to_radians(),
            chain_min_verification: 0.55,
            chain_near_end: false,
        }
    }
}

/// Projection of image positions onto the seabed (flat-seabed assumption).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProjectionConfig {
    /// Height above the seabed of the echoes the parts are matched on, m; `None` = half the
    /// bar diameter (the bar centre-line of a link lying flat).
    pub part_height_m: Option<f64>,
    /// Altitude of the vehicle above the seabed used when the frame carries none, m.
    pub default_altitude_m: f64,
}

impl Default for ProjectionConfig {
    fn default() -> Self {
        Self {
            part_height_m: None,
            default_altitude_m: 1.0,
        }
    }
}

/// The registration parameters the detector sets (the rest keep the
/// [`crate::registration::RegistrationConfig`] defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RegistrationSettings {
    /// Largest disagreement of the image estimate with the translation predicted from the
    /// navigation of the two frames, m; beyond it the prediction is used. Between frames
    /// 1/8 s apart the navigation (DVL dead reckoning) is good to millimetres, while an image
    /// estimate that locks on the sensor-fixed pattern (fan, gain) reports no motion at all.
    pub max_deviation_m: f64,
    /// Same for the rotation, rad.
    pub max_deviation_rad: f64,
    /// Final registration round at full resolution (slower, slightly more precise).
    pub full_resolution: bool,
}

impl Default for RegistrationSettings {
    fn default() -> Self {
        Self {
            max_deviation_m: 0.015,
            max_deviation_rad: 1f64.to_radians(),
            full_resolution: false,
        }
    }
}

impl RegistrationSettings {
    /// The registration configuration these settings give.
    pub fn to_registration_config(&self) -> crate::registration::RegistrationConfig {
        crate::registration::RegistrationConfig {
            max_deviation_m: self.max_deviation_m,
            max_deviation_rad: self.max_deviation_rad,
            full_resolution: self.full_resolution,
            ..Default::default()
        }
    }
}

/// Checks on each raw frame before it enters the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputConfig {
    /// Frames with more than this fraction of samples at 255 are saturated and skipped.
    pub max_saturated_fraction: f64,
    /// Frames with less than this fraction of non-zero samples are empty and skipped.
    pub min_nonzero_fraction: f64,
    /// A longer gap between two frames (or time going back) resets the detector's state, s.
    pub max_frame_gap_s: f64,
}

impl Default for InputConfig {
    fn default() -> Self {
        Self {
            max_saturated_fraction: 0.5,
            min_nonzero_fraction: 0.01,
            max_frame_gap_s: 2.0,
        }
    }
}

/// Configuration of [`crate::detector::LinkDetector`].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    pub link: LinkDimensions,
    pub image: ImageConfig,
    pub registration: RegistrationSettings,
    pub templates: TemplateConfig,
    pub matching: MatchingConfig,
    pub grouping: GroupingConfig,
    pub identify: IdentifyConfig,
    pub projection: ProjectionConfig,
    pub input: InputConfig,
}

impl DetectorConfig {
    /// Parses YAML (any subset of the fields) and validates it.
    pub fn from_yaml_str(text: &str) -> Result<Self, ConfigError> {
        let cfg: DetectorConfig = if text.trim().is_empty() {
            DetectorConfig::default()
        } else {
            serde_yaml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))?
        };
        cfg.validate()?;
        Ok(cfg)
    }

    /// Reads and validates a YAML file. A syntax or type error and every invalid value is
    /// located in the file ([`ConfigError::Located`]): an invalid value at the field that
    /// holds it, or a derived one (a link dimension from `bar_diameter_m`) at the nearest
    /// section the file gives.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ConfigError> {
        let file = path.display().to_string();
        let text = catena_bus::os::read_text_file(path).map_err(|e| ConfigError::Io {
            path: file.clone(),
            message: e.to_string(),
        })?;
        let cfg: DetectorConfig = if text.trim().is_empty() {
            DetectorConfig::default()
        } else {
            serde_yaml::from_str(&text).map_err(|e| {
                let (line, col) = e.location().map_or((1, 1), |l| (l.line(), l.column()));
                // serde_yaml's message ends with " at line L column C": the place goes first.
                let full = e.to_string();
                let message = full.split(" at line ").next().unwrap_or(&full);
                ConfigError::Located(vec![format!(
                    "{file}:{line}:{col}: error: detector config: {message}"
                )])
            })?
        };
        cfg.validate().map_err(|e| match e {
            ConfigError::Invalid(problems) => {
                let mut at: Vec<(usize, usize, &String)> = problems
                    .iter()
                    .map(|p| {
                        let (line, col) = locate_field(&text, problem_field(p));
                        (line, col, p)
                    })
                    .collect();
                // In file order, as every other located error list.
                at.sort_by_key(|&(line, col, _)| (line, col));
                ConfigError::Located(
                    at.into_iter()
                        .map(|(line, col, p)| {
                            format!("{file}:{line}:{col}: error: invalid detector config: {p}")
                        })
                        .collect(),
                )
            }
            other => other,
        })?;
        Ok(cfg)
    }

    /// The config as YAML (every field, defaults included).
    pub fn to_yaml(&self) -> String {
        serde_yaml::to_string(self).unwrap_or_default()
    }

    /// Height of the matched echoes above the seabed, m.
    pub fn part_height_m(&self) -> f64 {
        self.projection
            .part_height_m
            .unwrap_or(0.5 * self.link.bar_diameter_m)
    }

    /// Checks every field; lists every problem.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let mut p = Vec::new();
        let mut pos = |name: &str, v: f64| {
            if !(v.is_finite() && v > 0.0) {
                p.push(format!("{name}: must be a positive number, got {v}"));
            }
        };
        pos("link.bar_diameter_m", self.link.bar_diameter_m);
        pos("link.outer_length_m", self.link.outer_length_m);
        pos("link.outer_width_m", self.link.outer_width_m);
        pos("templates.blur_m", self.templates.blur_m);
        pos("templates.echo_exponent", self.templates.echo_exponent);
        pos(
            "grouping.neighbourhood_radius_m",
            self.grouping.neighbourhood_radius_m,
        );
        pos("templates.window_d", self.templates.window_d);
        pos(
            "registration.max_deviation_m",
            self.registration.max_deviation_m,
        );
        pos(
            "registration.max_deviation_rad",
            self.registration.max_deviation_rad,
        );
        pos("templates.echo_db", self.templates.echo_db);
        pos(
            "identify.chain_pitch_tolerance",
            self.identify.chain_pitch_tolerance,
        );
        pos(
            "identify.chain_angle_tolerance_rad",
            self.identify.chain_angle_tolerance_rad,
        );
        pos("templates.shadow_db", self.templates.shadow_db);
        pos(
            "matching.peak_separation_d",
            self.matching.peak_separation_d,
        );
        pos(
            "projection.default_altitude_m",
            self.projection.default_altitude_m,
        );
        if let Some(r) = self.image.resolution_m {
            pos("image.resolution_m", r);
            if r.is_finite() && !(0.0005..=0.1).contains(&r) {
                p.push(format!("image.resolution_m: {r} is outside 0.0005..=0.1"));
            }
        }
        if let Some(h) = self.projection.part_height_m {
            if !(h.is_finite() && h >= 0.0) {
                p.push(format!("projection.part_height_m: must be >= 0, got {h}"));
            }
        }
        if !self.identify.chain_min_verification.is_finite() {
            p.push("identify.chain_min_verification: must be finite".to_string());
        }
        let l = &self.link;
        if l.outer_width_m.is_finite() && l.bar_diameter_m.is_finite() {
            if l.outer_width_m <= 2.0 * l.bar_diameter_m {
                p.push(format!(
                    "link.outer_width_m ({}) must exceed twice the bar diameter ({})",
                    l.outer_width_m, l.bar_diameter_m
                ));
            }
            if l.outer_length_m < l.outer_width_m {
                p.push(format!(
                    "link.outer_length_m ({}) must be at least link.outer_width_m ({})",
                    l.outer_length_m, l.outer_width_m
                ));
            }
        }
        let mut range = |name: &str, v: usize, lo: usize, hi: usize| {
            if !(lo..=hi).contains(&v) {
                p.push(format!("{name}: {v} is outside {lo}..={hi}"));
            }
        };
        range(
            "image.frames_per_enhanced",
            self.image.frames_per_enhanced,
            1,
            32,
        );
        range(
            "image.matching_downsample",
            self.image.matching_downsample,
            1,
            8,
        );
        range("templates.orientations", self.templates.orientations, 1, 72);
        range(
            "templates.context_links",
            self.templates.context_links,
            0,
            4,
        );
        range("identify.min_parts", self.identify.min_parts, 1, 6);
        range(
            "identify.chain_min_parts",
            self.identify.chain_min_parts,
            2,
            6,
        );
        range(
            "identify.chain_min_neighbour_parts",
            self.identify.chain_min_neighbour_parts,
            1,
            6,
        );
        range(
            "identify.min_parts_on_edge",
            self.identify.min_parts_on_edge,
            1,
            3,
        );
        range(
            "identify.min_parts_any_side",
            self.identify.min_parts_any_side,
            1,
            7,
        );
        range(
            "matching.peaks_per_template",
            self.matching.peaks_per_template,
            1,
            16,
        );
        range("grouping.images", self.grouping.images, 1, 64);
        range(
            "grouping.stride",
            self.grouping.stride,
            1,
            self.grouping.images.max(1),
        );
        range(
            "grouping.min_detections",
            self.grouping.min_detections,
            1,
            10_000,
        );
        let mut unit = |name: &str, v: f64, lo: f64, hi: f64| {
            if !(v.is_finite() && v >= lo && v <= hi) {
                p.push(format!("{name}: {v} is outside {lo}..={hi}"));
            }
        };
        unit("matching.min_score", self.matching.min_score, -1.0, 1.0);
        unit(
            "matching.orientation_nms_d",
            self.matching.orientation_nms_d,
            0.0,
            5.0,
        );
        unit(
            "matching.min_window_coverage",
            self.matching.min_window_coverage,
            0.5,
            1.0,
        );
        unit(
            "matching.min_window_std",
            self.matching.min_window_std,
            0.0,
            255.0,
        );
        unit(
            "templates.grazing_rad",
            self.templates.grazing_rad,
            0.01,
            1.5,
        );
        unit("templates.window_d", self.templates.window_d, 0.5, 8.0);
        unit(
            "identify.distance_tolerance",
            self.identify.distance_tolerance,
            0.01,
            1.0,
        );
        unit(
            "identify.angle_tolerance_rad",
            self.identify.angle_tolerance_rad,
            0.0,
            std::f64::consts::FRAC_PI_2,
        );
        unit(
            "identify.min_verification",
            self.identify.min_verification,
            -1.0,
            1.0,
        );
        unit(
            "identify.duplicate_fraction",
            self.identify.duplicate_fraction,
            0.0,
            3.0,
        );
        unit(
            "input.max_saturated_fraction",
            self.input.max_saturated_fraction,
            0.0,
            1.0,
        );
        unit(
            "input.min_nonzero_fraction",
            self.input.min_nonzero_fraction,
            0.0,
            1.0,
        );
        unit(
            "input.max_frame_gap_s",
            self.input.max_frame_gap_s,
            0.01,
            3600.0,
        );
        unit(
            "grouping.angle_tolerance_rad",
            self.grouping.angle_tolerance_rad,
            0.0,
            std::f64::consts::PI,
        );
        if p.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Invalid(p))
        }
    }
}

/// The dotted field path a problem of [`DetectorConfig::validate`] starts with (every
/// problem is written `field: ...` or `field (value) ...`).
fn problem_field(problem: &str) -> &str {
    let end = problem.find([':', ' ']).unwrap_or(problem.len());
    &problem[..end]
}

/// Line and column (from 1) of the dotted `field` (`grouping.images`) in the YAML `text`: of
/// its value, or of the innermost mapping on its path that does not give the next name (the
/// file start for a top-level field the file leaves out).
///
/// serde_yaml keeps no positions in a parsed value but places every error it reports, so this
/// walks the document with a seed that fails where the field is and reads the error's place.
fn locate_field(text: &str, field: &str) -> (usize, usize) {
    use serde::de::{DeserializeSeed, Error as _, IgnoredAny, MapAccess, Visitor};

    struct Seek<'a>(&'a [&'a str]);
    impl<'de> DeserializeSeed<'de> for Seek<'_> {
        type Value = ();
        fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
            d.deserialize_any(self)
        }
    }
    impl<'de> Visitor<'de> for Seek<'_> {
        type Value = ();
        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("the field")
        }
        // Every other visit fails by default: the place of that value is the answer.
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
            if let Some((first, rest)) = self.0.split_first() {
                while let Some(key) = map.next_key::<serde_yaml::Value>()? {
                    if key.as_str() == Some(*first) {
                        return map.next_value_seed(Seek(rest));
                    }
                    map.next_value::<IgnoredAny>()?;
                }
            }
            Err(A::Error::custom("here"))
        }
    }

    let path: Vec<&str> = field.split('.').collect();
    let de = serde_yaml::Deserializer::from_str(text);
    match Seek(&path).deserialize(de) {
        Err(e) => e.location().map_or((1, 1), |l| (l.line(), l.column())),
        Ok(()) => (1, 1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_located_in_the_yaml_text() {
        let text =
            "# detector\ngrouping:\n  stride: 2\n  images: 0\nlink: { bar_diameter_m: -1 }\n";
        assert_eq!(locate_field(text, "grouping.images"), (4, 11));
        assert_eq!(locate_field(text, "link.bar_diameter_m"), (5, 25));
        // Not in the file: its section, or the start of the document.
        assert_eq!(locate_field(text, "link.outer_length_m"), (5, 7));
        assert_eq!(locate_field(text, "matching.min_score").0, 2);
        assert_eq!(
            problem_field("grouping.images: 0 is outside 1..=64"),
            "grouping.images"
        );
        assert_eq!(
            problem_field("link.outer_width_m (0.1) must exceed twice the bar diameter (0.1)"),
            "link.outer_width_m"
        );
    }

    #[test]
    fn from_file_errors_are_located_file_line_col() {
        let dir = std::env::temp_dir().join(format!("catena-det-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("det.yaml");
        let f = p.display().to_string();
        let err = |text: &str| {
            std::fs::write(&p, text).unwrap();
            DetectorConfig::from_file(&p).unwrap_err().to_string()
        };
        assert_eq!(
            err("grouping:\n  images: 0\nmatching: { min_score: 2.0 }\n"),
            format!(
                "{f}:2:11: error: invalid detector config: grouping.images: 0 is outside 1..=64\n\
                 {f}:3:24: error: invalid detector config: matching.min_score: 2 is outside -1..=1"
            )
        );
        let e = err("grouping:\n  imags: 3\n");
        assert!(
            e.starts_with(&format!(
                "{f}:2:3: error: detector config: grouping: unknown field `imags`"
            )) && !e.contains(" at line "),
            "{e}"
        );
        let e = err("link:\n  bar_diameter_m: \"x\"\n");
        assert!(
            e.starts_with(&format!(
                "{f}:2:19: error: detector config: link.bar_diameter_m: invalid type"
            )),
            "{e}"
        );
        // A BOM does not shift the places.
        std::fs::write(&p, b"\xEF\xBB\xBFgrouping: { images: 0 }\n").unwrap();
        let e = DetectorConfig::from_file(&p).unwrap_err().to_string();
        assert!(e.starts_with(&format!("{f}:1:21: error:")), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn defaults_are_the_papers_and_valid() {
        let c = DetectorConfig::default();
        assert_eq!(c.image.frames_per_enhanced, 3);
        assert_eq!(c.grouping.images, 4);
        assert_eq!(c.grouping.min_detections, 4);
        assert!((c.link.outer_length_m / c.link.bar_diameter_m - 6.0).abs() < 1e-12);
        assert!((c.link.outer_width_m / c.link.bar_diameter_m - 3.35).abs() < 1e-12);
        c.validate().unwrap();
    }

    #[test]
    fn partial_yaml_keeps_other_defaults_and_round_trips() {
        let c = DetectorConfig::from_yaml_str("grouping: { images: 6, stride: 2 }\n").unwrap();
        assert_eq!(c.grouping.images, 6);
        assert_eq!(c.grouping.stride, 2);
        assert_eq!(c.grouping.min_detections, 4);
        let back = DetectorConfig::from_yaml_str(&c.to_yaml()).unwrap();
        assert_eq!(back, c);
        assert_eq!(
            DetectorConfig::from_yaml_str("").unwrap(),
            DetectorConfig::default()
        );
    }

    #[test]
    fn unknown_fields_and_bad_values_are_reported_with_their_path() {
        let e = DetectorConfig::from_yaml_str("grouping: { imags: 3 }").unwrap_err();
        assert!(e.to_string().contains("imags"), "{e}");
        let e = DetectorConfig::from_yaml_str(
            "grouping: { images: 0 }\nlink: { bar_diameter_m: -1, outer_length_m: 0.8, outer_width_m: 0.4 }\nmatching: { min_score: 2.0 }",
        )
        .unwrap_err();
        let text = e.to_string();
        assert!(text.contains("grouping.images"), "{text}");
        assert!(text.contains("link.bar_diameter_m"), "{text}");
        assert!(text.contains("matching.min_score"), "{text}");
    }

    #[test]
    fn link_dimensions_default_to_studless_of_the_given_diameter() {
        let c = DetectorConfig::from_yaml_str("link: { bar_diameter_m: 0.1 }").unwrap();
        assert!((c.link.outer_length_m - 0.6).abs() < 1e-12);
        assert!((c.link.outer_width_m - 0.335).abs() < 1e-12);
        let c = DetectorConfig::from_yaml_str("link: { bar_diameter_m: 0.1, outer_width_m: 0.36 }")
            .unwrap();
        assert!((c.link.outer_width_m - 0.36).abs() < 1e-12);
    }

    #[test]
    fn link_geometry_helpers() {
        let l = LinkDimensions::studless(0.1);
        assert!((l.half_straight_m() - 0.1325).abs() < 1e-12);
        assert!((l.centreline_radius_m() - 0.1175).abs() < 1e-12);
    }
}
