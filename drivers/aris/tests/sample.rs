//! The reader against the real recording `../shared/data/aris/sample.aris` (ARIS 1200,
//! telephoto lens, 6 frames x 48 beams x 2000 samples) and against damaged copies of it.

use std::path::PathBuf;

use catena_aris::{ArisError, ArisFile, BeamTable};

fn sample_path() -> PathBuf {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/data/aris/sample.aris"
    ));
    assert!(
        p.exists(),
        "the real-data fixture {} is missing (CI keeps ../shared beside the checkout)",
        p.display()
    );
    p
}

fn sample_bytes() -> Vec<u8> {
    match std::fs::read(sample_path()) {
        Ok(b) => b,
        Err(e) => panic!("cannot read sample.aris: {e}"),
    }
}

/// Writes `bytes` to a fresh file in the test temp dir.
fn temp_file(name: &str, bytes: &[u8]) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("catena-aris-{name}.aris"));
    if let Err(e) = std::fs::write(&p, bytes) {
        panic!("cannot write {}: {e}", p.display());
    }
    p
}

const FRAME: usize = 1024 + 48 * 2000;

#[test]
fn reads_the_real_recording() -> Result<(), ArisError> {
    let mut f = ArisFile::open(sample_path())?;
    let info = f.info().clone();
    assert_eq!(info.num_beams, 48);
    assert_eq!(info.num_samples, 2000);
    assert_eq!(info.system_type, 2);
    assert!(info.large_lens);
    assert_eq!(info.beam_table, BeamTable::ArisTelephoto48);
    assert_eq!(info.frame_count, 6);
    assert_eq!(info.trailing_bytes, 0);
    let frames: Vec<_> = f.frames().collect::<Result<_, _>>()?;
    assert_eq!(frames.len(), 6);
    let c = 1435.933349609375_f64;
    let sample_len = 14e-6 * c / 2.0;
    for (i, fr) in frames.iter().enumerate() {
        assert_eq!(fr.index, i);
        assert_eq!(fr.header_frame_index as usize, i);
        assert_eq!(fr.samples.len(), 48 * 2000);
        assert_eq!(fr.beam_bearing_rad.len(), 48);
        // Window from SampleStartDelay 4593 us and SamplePeriod 14 us (FORMAT-NOTES.md).
        let start = 4593e-6 * c / 2.0 - 0.5 * sample_len;
        assert!(
            (fr.range_start_m - start).abs() < 1e-4,
            "{}",
            fr.range_start_m
        );
        assert!((fr.range_end_m - (start + 2000.0 * sample_len)).abs() < 1e-4);
        assert!((fr.range_end_m - 23.40).abs() < 0.01);
        assert!((fr.sound_speed_m_s - c).abs() < 1e-9);
        if i > 0 {
            assert!(fr.time_us > frames[i - 1].time_us);
        }
    }
    // June 2013 (FORMAT-NOTES.md): 1371198079 s after the epoch is 2013-06-14.
    assert_eq!(frames[0].time_us / 1_000_000, 1_371_198_079);
    // Sample bytes are the file's bytes, in the file's layout (row = sample, column = beam).
    let raw = sample_bytes();
    let off = 1024 + 3 * FRAME + 1024;
    assert_eq!(&frames[3].samples[..], &raw[off..off + 48 * 2000]);
    // Beam 0 is the right-most beam: positive (starboard) bearing.
    assert!(frames[0].beam_bearing_rad[0] > 0.0);
    assert!((frames[0].beam_bearing_rad[0].to_degrees() - 7.339).abs() < 1e-9);
    Ok(())
}

#[test]
fn truncated_file_keeps_complete_frames() -> Result<(), ArisError> {
    let raw = sample_bytes();
    let cut = 1024 + 4 * FRAME + 5000;
    let p = temp_file("truncated", &raw[..cut]);
    let mut f = ArisFile::open(&p)?;
    assert_eq!(f.frame_count(), 4);
    assert_eq!(f.info().trailing_bytes, 5000);
    assert_eq!(f.frames().filter(|r| r.is_ok()).count(), 4);
    match f.read_frame(4) {
        Err(ArisError::NoSuchFrame {
            frame: 4, count: 4, ..
        }) => {}
        other => panic!("expected NoSuchFrame, got {other:?}"),
    }
    Ok(())
}

#[test]
fn too_short_and_empty_files_are_located_errors() {
    let raw = sample_bytes();
    for (name, len) in [("empty", 0), ("short", 1500), ("header-only", 2048 + 10)] {
        let p = temp_file(name, &raw[..len]);
        let err = match ArisFile::open(&p) {
            Err(e) => e,
            Ok(_) => panic!("{name}: opened a file without frames"),
        };
        let msg = err.to_string();
        assert!(msg.contains(&p.display().to_string()), "{msg}");
        assert!(
            matches!(err, ArisError::TooShort { .. } | ArisError::NoFrames { .. }),
            "{msg}"
        );
    }
    match ArisFile::open("/nonexistent/dir/x.aris") {
        Err(ArisError::Io { path, .. }) => assert!(path.ends_with("x.aris")),
        other => panic!("expected Io error, got {other:?}"),
    }
}

#[test]
fn bad_signatures_are_located() -> Result<(), ArisError> {
    let raw = sample_bytes();
    let mut bad = raw.clone();
    bad[0] = b'X';
    let p = temp_file("badsig", &bad);
    match ArisFile::open(&p) {
        Err(ArisError::BadSignature { offset: 0, .. }) => {}
        other => panic!("expected BadSignature at 0, got {other:?}"),
    }
    // Corrupt frame 2's signature: frames 0, 1, 3, 4, 5 still read, frame 2 is a located error.
    let mut bad = raw.clone();
    let off = 1024 + 2 * FRAME + 12;
    bad[off] ^= 0xff;
    let p = temp_file("badframe", &bad);
    let mut f = ArisFile::open(&p)?;
    let results: Vec<_> = f.frames().collect();
    assert_eq!(results.len(), 6);
    for (i, r) in results.iter().enumerate() {
        match (i, r) {
            (2, Err(ArisError::BadSignature { offset, .. })) => assert_eq!(*offset, off as u64),
            (2, other) => panic!("frame 2: expected BadSignature, got {other:?}"),
            (_, r) => assert!(r.is_ok(), "frame {i}: {r:?}"),
        }
    }
    Ok(())
}

#[test]
fn bad_fields_are_located_errors() -> Result<(), ArisError> {
    let raw = sample_bytes();
    let put = |bytes: &mut Vec<u8>, off: usize, v: u32| {
        bytes[off..off + 4].copy_from_slice(&v.to_le_bytes())
    };
    // Unknown ping mode in the first frame: open fails naming the field.
    let mut b = raw.clone();
    put(&mut b, 1024 + 436, 77);
    let e = ArisFile::open(temp_file("pingmode", &b))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(
        e.contains("PingMode") && e.contains("77") && e.contains("frame 0"),
        "{e}"
    );
    // 96-beam mode: no published table here.
    let mut b = raw.clone();
    put(&mut b, 1024 + 436, 3);
    let e = ArisFile::open(temp_file("pingmode96", &b))
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert!(e.contains("no beam-angle table for 96 beams"), "{e}");
    // Sound speed NaN in frame 1; a sample start delay of 4.3e9 us (the window 3,000 km
    // out) in frame 2; sample period 0 in frame 4; ping mode change in frame 5.
    let mut b = raw.clone();
    put(&mut b, 1024 + FRAME + 464, f32::NAN.to_bits());
    put(&mut b, 1024 + 2 * FRAME + 476, u32::MAX - 7);
    put(&mut b, 1024 + 4 * FRAME + 452, 0);
    put(&mut b, 1024 + 5 * FRAME + 436, 9);
    let mut f = ArisFile::open(temp_file("fields", &b))?;
    let errs: Vec<String> = f
        .frames()
        .filter_map(|r| r.err())
        .map(|e| e.to_string())
        .collect();
    assert_eq!(errs.len(), 4, "{errs:?}");
    assert!(
        errs[0].contains("frame 1") && errs[0].contains("SoundSpeed"),
        "{}",
        errs[0]
    );
    assert!(
        errs[1].contains("frame 2")
            && errs[1].contains("SampleStartDelay")
            && errs[1].contains("4294967288"),
        "{}",
        errs[1]
    );
    assert!(
        errs[2].contains("frame 4") && errs[2].contains("SamplePeriod"),
        "{}",
        errs[2]
    );
    assert!(
        errs[3].contains("frame 5") && errs[3].contains("PingMode"),
        "{}",
        errs[3]
    );
    Ok(())
}

/// Random byte damage anywhere in the headers never panics: every outcome is Ok or a located error.
#[test]
fn random_header_damage_never_panics() {
    let raw = sample_bytes();
    let mut state = 0x1234_5678_9abc_def0_u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for trial in 0..200 {
        let mut b = raw.clone();
        for _ in 0..8 {
            let frame = (next() % 7) as usize; // 0 = file header, 1..=6 frame headers
            let base = if frame == 0 {
                0
            } else {
                1024 + (frame - 1) * FRAME
            };
            let off = base + (next() % 1024) as usize;
            b[off] = next() as u8;
        }
        let len = if trial % 5 == 0 {
            (next() as usize) % b.len()
        } else {
            b.len()
        };
        let p = temp_file("fuzz", &b[..len]);
        if let Ok(mut f) = ArisFile::open(&p) {
            for r in f.frames() {
                if let Err(e) = r {
                    assert!(e.to_string().contains("fuzz"), "{e}");
                }
            }
        }
    }
}
