//! ARIS beam-angle tables and the bearing convention of the bus.
//!
//! The acoustic lens of an ARIS spaces its beams unevenly; Sound Metrics publishes measured
//! per-beam angles (see [`crate::beam_tables`]). In a frame, beam 0 is the right-most
//! (starboard) beam. On the bus, bearings are positive to starboard, so beam 0 has the
//! largest bearing: `bearing_rad[i] = -center_deg[i].to_radians()`.

use crate::beam_tables::{
    ARIS3000_128_CENTER_DEG, ARIS3000_64_CENTER_DEG, ARIS_TELEPHOTO_48_CENTER_DEG,
};

/// One of the published beam-angle tables.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum BeamTable {
    /// ARIS Explorer 3000, 128 beams (~30 deg), ping modes 9-12.
    #[serde(rename = "aris3000_128")]
    Aris3000_128,
    /// ARIS Explorer 3000, 64 beams, ping modes 6-8.
    #[serde(rename = "aris3000_64")]
    Aris3000_64,
    /// ARIS 1200/1800 with the telephoto lens, 48 beams (~15 deg), ping modes 1-2.
    #[serde(rename = "aris_telephoto_48")]
    ArisTelephoto48,
}

impl BeamTable {
    /// Every table, for listings in error messages.
    pub const ALL: [BeamTable; 3] = [
        BeamTable::Aris3000_128,
        BeamTable::Aris3000_64,
        BeamTable::ArisTelephoto48,
    ];

    /// Name used in configuration files.
    pub fn name(&self) -> &'static str {
        match self {
            BeamTable::Aris3000_128 => "aris3000_128",
            BeamTable::Aris3000_64 => "aris3000_64",
            BeamTable::ArisTelephoto48 => "aris_telephoto_48",
        }
    }

    /// Centre angle of every beam as published (beam 0 first; positive to PORT), deg.
    pub fn center_deg(&self) -> &'static [f64] {
        match self {
            BeamTable::Aris3000_128 => &ARIS3000_128_CENTER_DEG,
            BeamTable::Aris3000_64 => &ARIS3000_64_CENTER_DEG,
            BeamTable::ArisTelephoto48 => &ARIS_TELEPHOTO_48_CENTER_DEG,
        }
    }

    pub fn num_beams(&self) -> usize {
        self.center_deg().len()
    }

    /// Bearing of every beam centre in the sonar frame, bus convention: positive to
    /// starboard, beam 0 (right-most) first, so the values decrease with the index. rad.
    pub fn bearing_rad(&self) -> Vec<f64> {
        self.center_deg().iter().map(|d| -d.to_radians()).collect()
    }

    /// Starboard and port edges `(stbd, port)` of every beam, bus convention, rad: half-way to
    /// the neighbouring beam centres (the outer edges mirror the inner half-width).
    pub fn beam_edges_rad(&self) -> Vec<(f64, f64)> {
        let b = self.bearing_rad();
        let n = b.len();
        (0..n)
            .map(|i| {
                let prev = if i > 0 { b[i - 1] } else { 2.0 * b[0] - b[1] };
                let next = if i + 1 < n {
                    b[i + 1]
                } else {
                    2.0 * b[n - 1] - b[n - 2]
                };
                (0.5 * (b[i] + prev), 0.5 * (b[i] + next))
            })
            .collect()
    }

    /// The table an ARIS uses for a ping mode and lens, or `None` when none is published
    /// here (e.g. 96-beam ARIS 1800 modes, 48 beams without the telephoto lens).
    pub fn for_ping_mode(ping_mode: u32, large_lens: bool) -> Option<BeamTable> {
        match ping_mode {
            1 | 2 if large_lens => Some(BeamTable::ArisTelephoto48),
            6..=8 => Some(BeamTable::Aris3000_64),
            9..=12 => Some(BeamTable::Aris3000_128),
            _ => None,
        }
    }
}

/// Beams per frame for an ARIS ping mode (the SDK's `get_beams_from_pingmode`), or `None`
/// for an unknown mode.
pub fn beams_for_ping_mode(ping_mode: u32) -> Option<usize> {
    match ping_mode {
        1 | 2 => Some(48),
        3..=5 => Some(96),
        6..=8 => Some(64),
        9..=12 => Some(128),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shared_csv(name: &str) -> String {
        let path = format!(
            "{}/../../../shared/data/aris/{name}",
            env!("CARGO_MANIFEST_DIR")
        );
        match std::fs::read_to_string(&path) {
            Ok(s) => s,
            Err(e) => panic!("cannot read the shared beam table {path}: {e}"),
        }
    }

    #[test]
    fn beam_tables_match_shared_csv() {
        for (table, file) in [
            (BeamTable::Aris3000_128, "beams_aris3000_128.csv"),
            (BeamTable::Aris3000_64, "beams_aris3000_64.csv"),
            (BeamTable::ArisTelephoto48, "beams_aris_telephoto_48.csv"),
        ] {
            let text = shared_csv(file);
            let rows: Vec<&str> = text
                .lines()
                .skip(1)
                .filter(|l| !l.trim().is_empty())
                .collect();
            assert_eq!(rows.len(), table.num_beams(), "{file}");
            for (i, row) in rows.iter().enumerate() {
                let cols: Vec<&str> = row.split(',').collect();
                assert_eq!(cols[0].parse::<usize>().ok(), Some(i), "{file} row {i}");
                let centre: f64 = cols[1].parse().unwrap_or(f64::NAN);
                assert_eq!(centre, table.center_deg()[i], "{file} beam {i}");
            }
        }
    }

    #[test]
    fn bus_bearings_are_positive_to_starboard_and_decrease() {
        for table in BeamTable::ALL {
            let b = table.bearing_rad();
            // Beam 0 is the right-most (starboard) beam: largest, positive bearing.
            assert!(b[0] > 0.0, "{}", table.name());
            assert!(b[b.len() - 1] < 0.0, "{}", table.name());
            assert!(b.windows(2).all(|w| w[0] > w[1]), "{}", table.name());
        }
        let b = BeamTable::Aris3000_128.bearing_rad();
        assert!((b[0].to_degrees() - 15.0068).abs() < 1e-9);
        assert!((b[127].to_degrees() + 15.0156).abs() < 1e-9);
    }

    #[test]
    fn beam_edges_bracket_centres_and_tile_the_fan() {
        for table in BeamTable::ALL {
            let b = table.bearing_rad();
            let e = table.beam_edges_rad();
            for i in 0..b.len() {
                assert!(e[i].0 > b[i] && b[i] > e[i].1);
                if i + 1 < b.len() {
                    assert!((e[i].1 - e[i + 1].0).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn ping_modes() {
        assert_eq!(
            BeamTable::for_ping_mode(1, true),
            Some(BeamTable::ArisTelephoto48)
        );
        assert_eq!(BeamTable::for_ping_mode(1, false), None);
        assert_eq!(
            BeamTable::for_ping_mode(9, false),
            Some(BeamTable::Aris3000_128)
        );
        assert_eq!(
            BeamTable::for_ping_mode(7, false),
            Some(BeamTable::Aris3000_64)
        );
        assert_eq!(BeamTable::for_ping_mode(4, false), None);
        assert_eq!(beams_for_ping_mode(4), Some(96));
        assert_eq!(beams_for_ping_mode(13), None);
        for t in BeamTable::ALL {
            let s = serde_json::to_string(&t).unwrap_or_default();
            assert_eq!(s, format!("\"{}\"", t.name()));
        }
    }
}
