//! Diagnostic nodes for tests, benchmarks and for checking a bus by hand
//! (`catena node <name> ...`). They carry no vehicle logic.
//!
//! | node | role | publishes | subscribes |
//! |---|---|---|---|
//! | `clock` | lockstep clock owner (stands in for the simulator) | `clock/step` | `clock/done` |
//! | `talker` | participant | `sensors/depth`, `nav/state` every step; an FLS frame every `fls_every` steps | — |
//! | `listener` | participant | — | `sensors/depth`, `nav/state`, `sensors/fls` (checks every frame) |
//! | `fls-echo` | participant | `diag/fls_echo` (each FLS frame, unchanged) | `sensors/fls` |
//!
//! Everything a talker sends is a pure function of (`seed`, step), so a receiver can check
//! it byte for byte ([`fill_fls_pattern`], [`talker_depth_m`]).

use std::time::Duration;

use crate::clock::ClockOwner;
use crate::error::BusError;
use crate::msg::{Depth, FlsFrameHeader, NavState, FLS_MAX_BEAMS};
use crate::node::{BusNode, NodeConfig};
use crate::params::{ParamError, Params};
use crate::services;

/// Errors of the diagnostic nodes.
#[derive(Debug, thiserror::Error)]
pub enum DiagError {
    #[error(transparent)]
    Bus(#[from] BusError),
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error("{0}")]
    Check(String),
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The samples of talker frame `frame_index` (pseudo-random bytes from seed and index).
pub fn fill_fls_pattern(seed: u64, frame_index: u64, buf: &mut [u8]) {
    let base = splitmix64(seed ^ splitmix64(frame_index));
    for (i, chunk) in buf.chunks_mut(8).enumerate() {
        let v = splitmix64(base ^ i as u64).to_le_bytes();
        chunk.copy_from_slice(&v[..chunk.len()]);
    }
}

/// Header of talker frame `frame_index`: `beams` x `samples`, ARIS-like geometry.
pub fn fls_pattern_header(frame_index: u64, beams: u32, samples: u32) -> FlsFrameHeader {
    let mut h = FlsFrameHeader {
        frame_index,
        num_beams: beams.min(FLS_MAX_BEAMS as u32),
        num_samples: samples,
        range_start_m: 1.0,
        range_end_m: 3.5,
        elevation_aperture_rad: 14f64.to_radians(),
        tilt_rad: 15f64.to_radians(),
        ..Default::default()
    };
    h.mounting.orientation_rad[1] = h.tilt_rad;
    let n = h.num_beams as usize;
    let half = 15f32.to_radians();
    for b in 0..n {
        // Beam 0 is the right-most (starboard, largest bearing).
        let t = if n > 1 {
            b as f32 / (n - 1) as f32
        } else {
            0.5
        };
        h.beam_bearing_rad[b] = half - t * 2.0 * half;
    }
    h
}

/// The depth a talker with `seed` publishes in step `step`, m.
pub fn talker_depth_m(seed: u64, step: u64) -> f64 {
    seed as f64 + (step as f64 * 0.01).sin()
}

fn seed_of(params: &Params) -> Result<u64, ParamError> {
    params.get_u64("seed", 1)
}

/// `clock`: lockstep clock owner. Params: `participants` (list), `dt_s` (0.01), `steps`
/// (0 = until stopped), `realtime` (false).
pub fn run_clock(cfg: &NodeConfig, params: &Params) -> Result<(), DiagError> {
    params.check_known(&["steps"])?;
    let participants = params.get_list("participants", &[])?;
    let dt_s = params.get_f64("dt_s", 0.01)?;
    if !(1e-6..=10.0).contains(&dt_s) {
        return Err(ParamError::Type {
            key: "dt_s".into(),
            expected: "a step length in 1e-6..=10 s",
            value: dt_s.to_string(),
        }
        .into());
    }
    let steps = params.get_u64("steps", 0)?;
    let realtime = params.get_bool("realtime", false)?;
    let mut node = BusNode::open(cfg)?;
    let mut owner = ClockOwner::new(
        &mut node,
        &participants,
        Duration::from_secs_f64(dt_s),
        realtime,
    )?;
    loop {
        let step = owner.begin_step();
        match owner.finish_step(&step) {
            Ok(()) => {}
            Err(e) if e.is_shutdown() => break,
            Err(e) => return Err(e.into()),
        }
        if steps > 0 && step.index >= steps {
            break;
        }
    }
    owner.shutdown()?;
    Ok(())
}

/// `talker`: publishes `sensors/depth` and `nav/state` every step and an FLS frame
/// (`beams` x `samples`, default 128 x 2000) every `fls_every` steps (0 = none). With
/// `invalid_every` = N it publishes every N-th depth as NaN (to exercise validation).
pub fn run_talker(cfg: &NodeConfig, params: &Params) -> Result<(), DiagError> {
    params.check_known(&["fls_every", "beams", "samples", "invalid_every"])?;
    let seed = seed_of(params)?;
    let fls_every = params.get_u64("fls_every", 0)?;
    let beams = params.get_u64("beams", 128)?.min(FLS_MAX_BEAMS as u64) as u32;
    let samples = params.get_u64("samples", 2000)?.min(4000) as u32;
    let invalid_every = params.get_u64("invalid_every", 0)?;
    let mut node = BusNode::open(cfg)?;
    let mut depth_pub = node.publisher::<Depth>(services::DEPTH)?;
    let mut nav_pub = node.publisher::<NavState>(services::NAV)?;
    let mut fls_pub = node.fls_publisher()?;
    node.ready()?;
    let mut frame_index = 0u64;
    while let Some(step) = node.next_step()? {
        let mut depth = Depth {
            depth_m: talker_depth_m(seed, step.index),
            depth_std_m: 0.01,
            ..Default::default()
        };
        if invalid_every > 0 && step.index.is_multiple_of(invalid_every) {
            depth.depth_m = f64::NAN;
        }
        depth_pub.publish(&step, &depth)?;
        let nav = NavState {
            position_ned_m: [seed as f64, step.index as f64 * 0.01, 5.0],
            orientation_rad: [0.0, 0.0, (step.index as f64 * 0.001).sin()],
            valid: 1,
            ..Default::default()
        };
        nav_pub.publish(&step, &nav)?;
        if fls_every > 0 && step.index.is_multiple_of(fls_every) {
            let header = fls_pattern_header(frame_index, beams, samples);
            fls_pub.publish_in_place(&step, &header, |buf| {
                fill_fls_pattern(seed, frame_index, buf)
            })?;
            frame_index += 1;
        }
        node.step_done(&step)?;
    }
    Ok(())
}

/// `listener`: takes depth, nav and FLS every step and checks each FLS frame byte for byte
/// against the talker pattern of `seed`. Its status (heartbeat) shows the counts; a wrong
/// frame is an error when `strict` (default true).
pub fn run_listener(cfg: &NodeConfig, params: &Params) -> Result<(), DiagError> {
    params.check_known(&["strict"])?;
    let seed = seed_of(params)?;
    let strict = params.get_bool("strict", true)?;
    let mut node = BusNode::open(cfg)?;
    let mut depth_sub = node.subscriber::<Depth>(services::DEPTH)?;
    let mut nav_sub = node.subscriber::<NavState>(services::NAV)?;
    let mut fls_sub = node.fls_subscriber()?;
    node.ready()?;
    let (mut depths, mut navs, mut frames_ok, mut frames_bad) = (0u64, 0u64, 0u64, 0u64);
    let mut expect = Vec::new();
    while let Some(step) = node.next_step()? {
        depths += depth_sub.take(&step).len() as u64;
        navs += nav_sub.take(&step).len() as u64;
        fls_sub.visit(&step, |h, s| {
            expect.resize(s.len(), 0);
            fill_fls_pattern(seed, h.frame_index, &mut expect);
            if expect.as_slice() == s {
                frames_ok += 1;
            } else {
                frames_bad += 1;
            }
        });
        node.set_status(&format!(
            "depth {depths} nav {navs} frames ok {frames_ok} bad {frames_bad} rejected {}",
            node.rejected_messages()
        ));
        if strict && frames_bad > 0 {
            return Err(DiagError::Check(format!(
                "listener: {frames_bad} FLS frame(s) differ from the talker pattern"
            )));
        }
        node.step_done(&step)?;
    }
    tracing::info!(
        "listener: depth {depths}, nav {navs}, frames ok {frames_ok}, bad {frames_bad}, rejected {}",
        node.rejected_messages()
    );
    Ok(())
}

/// `fls-echo`: re-publishes every FLS frame unchanged on `diag/fls_echo`, straight from
/// shared memory to shared memory.
pub fn run_fls_echo(cfg: &NodeConfig, params: &Params) -> Result<(), DiagError> {
    params.check_known(&[])?;
    let mut node = BusNode::open(cfg)?;
    let mut sub = node.fls_subscriber()?;
    let mut publ = node.fls_publisher_on(services::DIAG_FLS_ECHO)?;
    node.ready()?;
    while let Some(step) = node.next_step()? {
        let mut result = Ok(());
        sub.visit(&step, |h, s| {
            if result.is_ok() {
                let mut h2 = *h;
                h2.header.stamp_ns = h.header.stamp_ns;
                result = publ.publish(&step, &h2, s);
            }
        });
        result?;
        node.step_done(&step)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pattern_depends_on_seed_and_index() {
        let mut a = vec![0u8; 100];
        let mut b = vec![0u8; 100];
        fill_fls_pattern(1, 0, &mut a);
        fill_fls_pattern(1, 0, &mut b);
        assert_eq!(a, b);
        fill_fls_pattern(1, 1, &mut b);
        assert_ne!(a, b);
        fill_fls_pattern(2, 0, &mut b);
        assert_ne!(a, b);
    }

    #[test]
    fn pattern_header_is_valid() {
        let h = fls_pattern_header(3, 128, 2000);
        assert!(h.validate_with_payload(128 * 2000).is_ok());
        assert!(h.beam_bearing_rad[0] > h.beam_bearing_rad[127]);
    }
}
