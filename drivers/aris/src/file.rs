//! Reading `.aris` recordings (Sound Metrics ARIS file format, "DDF_05").
//!
//! Layout (little-endian, packed): a 1024-byte file header, then frames, each a 1024-byte
//! frame header followed by `num_beams * num_samples` u8 samples, row = range sample, column
//! = beam, beam 0 the right-most. Frame `i` starts at `1024 + i * (1024 + num_beams *
//! num_samples)` (64-bit offsets). The stored frame count is unreliable: the count is derived
//! from the file size; a partial frame at the end is ignored (and reported).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use crate::beams::{beams_for_ping_mode, BeamTable};

/// Signature of the file header and every frame header: "DDF" + version 5.
pub const ARIS_SIGNATURE: u32 = 0x0546_4444;
/// Size of the file header and of every frame header, bytes.
pub const HEADER_SIZE: u64 = 1024;

/// What can go wrong reading a recording. Every variant names the file and, where it
/// applies, the frame and the byte offset.
#[derive(Debug, thiserror::Error)]
pub enum ArisError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: file holds {len} bytes, too short for an ARIS file header and one frame header ({min} bytes)")]
    TooShort { path: PathBuf, len: u64, min: u64 },
    #[error("{path}: byte {offset}: signature 0x{found:08x} is not an ARIS recording (expected 0x{ARIS_SIGNATURE:08x}, \"DDF\" version 5)")]
    BadSignature {
        path: PathBuf,
        offset: u64,
        found: u32,
    },
    #[error("{path}: frame {frame} (byte {offset}): {field} = {value}: {problem}")]
    BadField {
        path: PathBuf,
        frame: usize,
        offset: u64,
        field: &'static str,
        value: String,
        problem: String,
    },
    #[error("{path}: holds no complete frame ({len} bytes, one frame needs {frame_size} bytes after the file header)")]
    NoFrames {
        path: PathBuf,
        len: u64,
        frame_size: u64,
    },
    #[error("{path}: frame {frame} does not exist (the file holds {count} frames)")]
    NoSuchFrame {
        path: PathBuf,
        frame: usize,
        count: usize,
    },
}

/// Recording-wide facts, taken from the first frame header (every frame of a recording has
/// the same size; each frame is checked against these).
#[derive(Debug, Clone, PartialEq)]
pub struct ArisInfo {
    /// 0 = ARIS 1800, 1 = ARIS 3000, 2 = ARIS 1200.
    pub system_type: u32,
    pub ping_mode: u32,
    pub large_lens: bool,
    pub num_beams: usize,
    pub num_samples: usize,
    pub beam_table: BeamTable,
    /// Frame count stored in the file header (informative only; often wrong).
    pub stored_frame_count: u32,
    /// Complete frames in the file (derived from its size).
    pub frame_count: usize,
    /// Bytes after the last complete frame (a truncated recording), 0 normally.
    pub trailing_bytes: u64,
}

/// One frame: samples in the bus layout plus the geometry needed to place them.
#[derive(Debug, Clone, PartialEq)]
pub struct ArisFrame {
    /// Position of the frame in the file, 0-based.
    pub index: usize,
    /// `FrameIndex` stored in the frame header.
    pub header_frame_index: u32,
    /// Ping time, microseconds since the Unix epoch.
    pub time_us: u64,
    pub num_beams: usize,
    pub num_samples: usize,
    /// Range window in the bus convention (sample `i` is centred at
    /// `range_start_m + (i + 0.5) * (range_end_m - range_start_m) / num_samples`): the
    /// ARIS centres sample `i` at `WindowStart + i * SampleLength`, so `range_start_m` is
    /// `WindowStart - SampleLength / 2`. m.
    pub range_start_m: f64,
    pub range_end_m: f64,
    /// `samples[sample * num_beams + beam]`, beam 0 the right-most; 0..255 ~ 0..80 dB.
    pub samples: Vec<u8>,
    /// Bearing of every beam, positive to starboard (beam 0 first), rad.
    pub beam_bearing_rad: Vec<f64>,
    pub sound_speed_m_s: f64,
    /// Frame rate the sonar was set to, frames/s.
    pub frame_rate_hz: f64,
}

/// An open recording.
#[derive(Debug)]
pub struct ArisFile {
    path: PathBuf,
    file: File,
    info: ArisInfo,
    bearings: Vec<f64>,
}

// Frame header field offsets (bytes from the start of the frame header).
const F_FRAME_INDEX: usize = 0;
const F_FRAME_TIME: usize = 4;
const F_VERSION: usize = 12;
const F_PING_MODE: usize = 436;
const F_SAMPLE_PERIOD: usize = 452;
const F_FRAME_RATE: usize = 460;
const F_SOUND_SPEED: usize = 464;
const F_SAMPLES_PER_BEAM: usize = 468;
const F_SAMPLE_START_DELAY: usize = 476;
const F_LARGE_LENS: usize = 480;
const F_SYSTEM_TYPE: usize = 484;
const F_REORDERED: usize = 516;

fn u32_at(buf: &[u8], off: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&buf[off..off + 4]);
    u32::from_le_bytes(b)
}

fn u64_at(buf: &[u8], off: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&buf[off..off + 8]);
    u64::from_le_bytes(b)
}

fn f32_at(buf: &[u8], off: usize) -> f32 {
    f32::from_bits(u32_at(buf, off))
}

impl ArisFile {
    /// Opens a recording and checks its file header and first frame header.
    pub fn open(path: impl AsRef<Path>) -> Result<ArisFile, ArisError> {
        let path = path.as_ref().to_path_buf();
        let io = |source| ArisError::Io {
            path: path.clone(),
            source,
        };
        let mut file = File::open(&path).map_err(io)?;
        let len = file.metadata().map_err(io)?.len();
        if len < 2 * HEADER_SIZE {
            return Err(ArisError::TooShort {
                path,
                len,
                min: 2 * HEADER_SIZE,
            });
        }
        let mut head = vec![0u8; 2 * HEADER_SIZE as usize];
        file.read_exact(&mut head).map_err(io)?;
        let sig = u32_at(&head, 0);
        if sig != ARIS_SIGNATURE {
            return Err(ArisError::BadSignature {
                path,
                offset: 0,
                found: sig,
            });
        }
        let stored_frame_count = u32_at(&head, 4);
        let fh = &head[HEADER_SIZE as usize..];
        let sig = u32_at(fh, F_VERSION);
        if sig != ARIS_SIGNATURE {
            return Err(ArisError::BadSignature {
                path,
                offset: HEADER_SIZE + F_VERSION as u64,
                found: sig,
            });
        }
        let bad =
            |field: &'static str, off: usize, value: String, problem: String| ArisError::BadField {
                path: path.clone(),
                frame: 0,
                offset: HEADER_SIZE + off as u64,
                field,
                value,
                problem,
            };
        let ping_mode = u32_at(fh, F_PING_MODE);
        let num_beams = beams_for_ping_mode(ping_mode).ok_or_else(|| {
            bad(
                "PingMode",
                F_PING_MODE,
                ping_mode.to_string(),
                "unknown ping mode (expected 1..=12)".into(),
            )
        })?;
        let large_lens = u32_at(fh, F_LARGE_LENS) != 0;
        let beam_table = BeamTable::for_ping_mode(ping_mode, large_lens).ok_or_else(|| {
            bad(
                "PingMode",
                F_PING_MODE,
                format!("{ping_mode} (LargeLens {})", large_lens as u8),
                format!(
                    "no beam-angle table for {num_beams} beams with this lens; known tables: {}",
                    BeamTable::ALL.map(|t| t.name()).join(", ")
                ),
            )
        })?;
        let samples = u32_at(fh, F_SAMPLES_PER_BEAM);
        if !(1..=4096).contains(&samples) {
            return Err(bad(
                "SamplesPerBeam",
                F_SAMPLES_PER_BEAM,
                samples.to_string(),
                "expected 1..=4096".into(),
            ));
        }
        let num_samples = samples as usize;
        let frame_size = HEADER_SIZE + (num_beams * num_samples) as u64;
        let frame_count = ((len - HEADER_SIZE) / frame_size) as usize;
        let trailing_bytes = (len - HEADER_SIZE) % frame_size;
        if frame_count == 0 {
            return Err(ArisError::NoFrames {
                path,
                len,
                frame_size,
            });
        }
        if trailing_bytes != 0 {
            tracing::warn!(
                path = %path.display(),
                trailing_bytes,
                frame_count,
                "truncated ARIS recording: ignoring the partial frame at the end"
            );
        }
        if stored_frame_count as usize != frame_count {
            tracing::debug!(
                stored_frame_count,
                frame_count,
                "ARIS file header frame count differs from the file size"
            );
        }
        let info = ArisInfo {
            system_type: u32_at(fh, F_SYSTEM_TYPE),
            ping_mode,
            large_lens,
            num_beams,
            num_samples,
            beam_table,
            stored_frame_count,
            frame_count,
            trailing_bytes,
        };
        Ok(ArisFile {
            path,
            file,
            bearings: beam_table.bearing_rad(),
            info,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn info(&self) -> &ArisInfo {
        &self.info
    }

    /// Number of complete frames.
    pub fn frame_count(&self) -> usize {
        self.info.frame_count
    }

    fn frame_size(&self) -> u64 {
        HEADER_SIZE + (self.info.num_beams * self.info.num_samples) as u64
    }

    /// Reads frame `index` (0-based), checking its header.
    pub fn read_frame(&mut self, index: usize) -> Result<ArisFrame, ArisError> {
        if index >= self.info.frame_count {
            return Err(ArisError::NoSuchFrame {
                path: self.path.clone(),
                frame: index,
                count: self.info.frame_count,
            });
        }
        let offset = HEADER_SIZE + index as u64 * self.frame_size();
        let path = self.path.clone();
        let io = |source| ArisError::Io {
            path: path.clone(),
            source,
        };
        self.file.seek(SeekFrom::Start(offset)).map_err(io)?;
        let mut fh = vec![0u8; HEADER_SIZE as usize];
        self.file.read_exact(&mut fh).map_err(io)?;
        let sig = u32_at(&fh, F_VERSION);
        if sig != ARIS_SIGNATURE {
            return Err(ArisError::BadSignature {
                path,
                offset: offset + F_VERSION as u64,
                found: sig,
            });
        }
        let bad =
            |field: &'static str, off: usize, value: String, problem: &str| ArisError::BadField {
                path: path.clone(),
                frame: index,
                offset: offset + off as u64,
                field,
                value,
                problem: problem.to_string(),
            };
        let ping_mode = u32_at(&fh, F_PING_MODE);
        if ping_mode != self.info.ping_mode {
            return Err(bad(
                "PingMode",
                F_PING_MODE,
                ping_mode.to_string(),
                &format!(
                    "differs from the first frame's {} (frames must all have the same size)",
                    self.info.ping_mode
                ),
            ));
        }
        let samples = u32_at(&fh, F_SAMPLES_PER_BEAM) as usize;
        if samples != self.info.num_samples {
            return Err(bad(
                "SamplesPerBeam",
                F_SAMPLES_PER_BEAM,
                samples.to_string(),
                &format!(
                    "differs from the first frame's {} (frames must all have the same size)",
                    self.info.num_samples
                ),
            ));
        }
        if u32_at(&fh, F_REORDERED) == 0 {
            return Err(bad(
                "ReorderedSamples",
                F_REORDERED,
                "0".into(),
                "samples are in the sonar's raw transmission order; only reordered recordings are supported",
            ));
        }
        let sound_speed = f32_at(&fh, F_SOUND_SPEED) as f64;
        if !(sound_speed.is_finite() && (1300.0..=1800.0).contains(&sound_speed)) {
            return Err(bad(
                "SoundSpeed",
                F_SOUND_SPEED,
                format!("{sound_speed}"),
                "expected 1300..=1800 m/s",
            ));
        }
        let period_us = u32_at(&fh, F_SAMPLE_PERIOD);
        if period_us == 0 || period_us > 1000 {
            return Err(bad(
                "SamplePeriod",
                F_SAMPLE_PERIOD,
                period_us.to_string(),
                "expected 1..=1000 us",
            ));
        }
        let delay_us = u32_at(&fh, F_SAMPLE_START_DELAY);
        // 150 ms: a window starting 97-135 m out (1300-1800 m/s); the longest-range ARIS
        // (1200) reaches 80 m.
        if delay_us > 150_000 {
            return Err(bad(
                "SampleStartDelay",
                F_SAMPLE_START_DELAY,
                delay_us.to_string(),
                "expected 0..=150000 us (a window starting within ~100 m)",
            ));
        }
        let sample_len_m = period_us as f64 * 1e-6 * sound_speed / 2.0;
        let window_start_m = delay_us as f64 * 1e-6 * sound_speed / 2.0;
        let window_len_m = sample_len_m * samples as f64;
        let range_start_m = window_start_m - 0.5 * sample_len_m;
        let frame_rate = f32_at(&fh, F_FRAME_RATE) as f64;
        let mut data = vec![0u8; self.info.num_beams * samples];
        self.file.read_exact(&mut data).map_err(io)?;
        Ok(ArisFrame {
            index,
            header_frame_index: u32_at(&fh, F_FRAME_INDEX),
            time_us: u64_at(&fh, F_FRAME_TIME),
            num_beams: self.info.num_beams,
            num_samples: samples,
            range_start_m,
            range_end_m: range_start_m + window_len_m,
            samples: data,
            beam_bearing_rad: self.bearings.clone(),
            sound_speed_m_s: sound_speed,
            frame_rate_hz: if frame_rate.is_finite() {
                frame_rate
            } else {
                0.0
            },
        })
    }

    /// Every complete frame in order. A bad frame yields its located error and iteration
    /// goes on with the next frame.
    pub fn frames(&mut self) -> Frames<'_> {
        Frames {
            file: self,
            next: 0,
        }
    }
}

/// Iterator over the frames of an [`ArisFile`].
pub struct Frames<'a> {
    file: &'a mut ArisFile,
    next: usize,
}

impl Iterator for Frames<'_> {
    type Item = Result<ArisFrame, ArisError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next >= self.file.frame_count() {
            return None;
        }
        let i = self.next;
        self.next += 1;
        Some(self.file.read_frame(i))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        let n = self.file.frame_count().saturating_sub(self.next);
        (n, Some(n))
    }
}
