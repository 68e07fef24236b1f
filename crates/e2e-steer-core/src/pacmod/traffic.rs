//! A survey of PACMod traffic (pure): which messages arrive, how often,
//! with which DLC, and whether they fit the configured DBC version. Used by
//! `e2e-steer can check` on a live interface or a candump log.

use crate::can::CanFrame;
use crate::pacmod::{Codec, DbcVersion, DecodeError, Message, MessageKind};
use serde::Serialize;
use std::collections::BTreeMap;

/// Identifiers that only exist in later PACMod DBCs (DBC 11 on the Lexus
/// "V3" platform): GLOBAL_RPT_2 0x11, GLOBAL_CMD 0x80.
pub const DBC11_SIGNATURE_IDS: [u32; 2] = [0x11, 0x80];

/// Statistics of one message kind.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct KindStats {
    pub count: u64,
    pub first_ns: u64,
    pub last_ns: u64,
    pub min_gap_ns: u64,
    pub max_gap_ns: u64,
    /// Frames with this id but a DLC the DBC does not expect.
    pub wrong_dlc: u64,
    /// Frames with this id that did not decode for another reason.
    pub malformed: u64,
}

impl KindStats {
    /// Mean rate over the observed span (None with fewer than 2 frames).
    pub fn rate_hz(&self) -> Option<f64> {
        let good = self.count;
        if good < 2 || self.last_ns <= self.first_ns {
            return None;
        }
        Some((good - 1) as f64 / ((self.last_ns - self.first_ns) as f64 * 1e-9))
    }
}

/// The survey.
#[derive(Clone, Debug)]
pub struct TrafficSurvey {
    codec: Codec,
    kinds: [KindStats; MessageKind::ALL.len()],
    /// Other 11-bit ids and their counts.
    pub other_ids: BTreeMap<u32, u64>,
    /// 29-bit ids (none is PACMod's) and their counts, keyed by the id
    /// itself (no flag bit: print them as candump writes them).
    pub other_extended_ids: BTreeMap<u32, u64>,
    pub frames: u64,
    /// COMPONENT_RPT frames whose counter/complement nibbles disagree.
    pub component_counter_mismatch: u64,
}

/// The survey's verdict on the DBC version.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case", tag = "verdict")]
pub enum DbcVerdict {
    /// No PACMod frame at all.
    NoPacmodTraffic,
    /// Every report of the version arrived with the expected DLC.
    Matches,
    /// Every report that arrived fits the version, but some never arrived
    /// (listed): the bus or a PACMod module is missing, not the version.
    ReportsMissing { missing: Vec<String> },
    /// Something does not fit (reasons listed).
    Mismatch { reasons: Vec<String> },
}

fn kind_index(kind: MessageKind) -> usize {
    MessageKind::ALL
        .iter()
        .position(|k| *k == kind)
        .unwrap_or(0)
}

impl TrafficSurvey {
    pub fn new(version: DbcVersion) -> Self {
        Self {
            codec: Codec::new(version),
            kinds: [KindStats::default(); MessageKind::ALL.len()],
            other_ids: BTreeMap::new(),
            other_extended_ids: BTreeMap::new(),
            frames: 0,
            component_counter_mismatch: 0,
        }
    }

    pub fn codec(&self) -> Codec {
        self.codec
    }

    /// Accounts one frame received at `t_ns`; returns the decode result.
    pub fn add(&mut self, t_ns: u64, frame: &CanFrame) -> Result<Message, DecodeError> {
        self.frames += 1;
        let r = self.codec.decode(frame);
        let kind = match (&r, frame.extended) {
            (_, true) => None,
            (Ok(m), false) => Some(m.kind()),
            (Err(_), false) => self.codec.kind_of(frame.id),
        };
        let Some(kind) = kind else {
            let ids = if frame.extended {
                &mut self.other_extended_ids
            } else {
                &mut self.other_ids
            };
            *ids.entry(frame.id).or_insert(0) += 1;
            return r;
        };
        let s = &mut self.kinds[kind_index(kind)];
        match &r {
            Ok(m) => {
                if s.count == 0 {
                    s.first_ns = t_ns;
                    s.min_gap_ns = u64::MAX;
                } else {
                    let gap = t_ns.saturating_sub(s.last_ns);
                    s.min_gap_ns = s.min_gap_ns.min(gap);
                    s.max_gap_ns = s.max_gap_ns.max(gap);
                }
                s.count += 1;
                s.last_ns = t_ns;
                if let Message::ComponentRpt(c) = m {
                    if (c.counter ^ c.complement) & 0xF != 0xF {
                        self.component_counter_mismatch += 1;
                    }
                }
            }
            Err(DecodeError::WrongDlc { .. }) => s.wrong_dlc += 1,
            Err(_) => s.malformed += 1,
        }
        r
    }

    pub fn stats(&self, kind: MessageKind) -> KindStats {
        let mut s = self.kinds[kind_index(kind)];
        if s.count < 2 {
            s.min_gap_ns = 0;
        }
        s
    }

    /// PACMod frames seen (decoded or not).
    pub fn pacmod_frames(&self) -> u64 {
        self.kinds
            .iter()
            .map(|s| s.count + s.wrong_dlc + s.malformed)
            .sum()
    }

    pub fn verdict(&self) -> DbcVerdict {
        if self.pacmod_frames() == 0 {
            return DbcVerdict::NoPacmodTraffic;
        }
        let mut reasons = Vec::new();
        let mut missing = Vec::new();
        for kind in MessageKind::REPORTS {
            let s = self.stats(kind);
            if s.count == 0 && s.wrong_dlc == 0 && s.malformed == 0 {
                missing.push(format!(
                    "{} (0x{:X}) never arrived",
                    kind.name(),
                    self.codec.id(kind)
                ));
            } else if s.count == 0 {
                reasons.push(format!(
                    "{} (0x{:X}) never arrived{}",
                    kind.name(),
                    self.codec.id(kind),
                    if s.wrong_dlc > 0 {
                        " with the expected DLC"
                    } else {
                        ""
                    }
                ));
            }
        }
        for kind in MessageKind::ALL {
            let s = self.stats(kind);
            if s.wrong_dlc > 0 {
                reasons.push(format!(
                    "{} frames of {} (0x{:X}) with a DLC other than {}",
                    s.wrong_dlc,
                    kind.name(),
                    self.codec.id(kind),
                    self.codec.dlc(kind)
                ));
            }
            if s.malformed > 0 {
                reasons.push(format!("{} malformed {} frames", s.malformed, kind.name()));
            }
        }
        for id in DBC11_SIGNATURE_IDS {
            if let Some(n) = self.other_ids.get(&id) {
                reasons.push(format!(
                    "{n} frames with id 0x{id:X}, which only later DBCs (11) define"
                ));
            }
        }
        match (reasons.is_empty(), missing.is_empty()) {
            (true, true) => DbcVerdict::Matches,
            (true, false) => DbcVerdict::ReportsMissing { missing },
            (false, _) => {
                reasons.splice(0..0, missing);
                DbcVerdict::Mismatch { reasons }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pacmod::{PacmodSim, SimParams};

    fn sim_traffic(seconds: u64) -> Vec<(u64, CanFrame)> {
        let mut sim = PacmodSim::new(SimParams::default(), 0);
        let mut out = Vec::new();
        let mut t = 0;
        while t < seconds * 1_000_000_000 {
            while let Some(f) = sim.poll_transmit(t) {
                out.push((t, f));
            }
            t = sim.next_deadline_ns().max(t + 1);
        }
        out
    }

    #[test]
    fn simulator_traffic_matches_dbc_3_4_at_its_rates() {
        let mut s = TrafficSurvey::new(DbcVersion::V3_4);
        for (t, f) in sim_traffic(2) {
            s.add(t, &f).unwrap();
        }
        assert_eq!(s.verdict(), DbcVerdict::Matches);
        let g = s.stats(MessageKind::GlobalRpt);
        let hz = g.rate_hz().unwrap();
        assert!((29.0..31.5).contains(&hz), "{hz}");
        let c = s.stats(MessageKind::ComponentRpt).rate_hz().unwrap();
        assert!((9.5..10.5).contains(&c), "{c}");
        assert_eq!(s.stats(MessageKind::SteeringCmd).count, 0);
        assert!(s.other_ids.is_empty());
        assert_eq!(s.component_counter_mismatch, 0);
    }

    #[test]
    fn no_traffic_missing_reports_wrong_dlc_and_dbc11_ids_are_reported() {
        let mut s = TrafficSurvey::new(DbcVersion::V3_4);
        assert_eq!(s.verdict(), DbcVerdict::NoPacmodTraffic);
        let _ = s.add(0, &CanFrame::new(0x7E8, [0; 8]));
        assert_eq!(s.verdict(), DbcVerdict::NoPacmodTraffic);

        for (t, f) in sim_traffic(1) {
            if f.id == 0x407 {
                continue; // no WHEEL_SPEED_RPT
            }
            if f.id == 0x10 {
                // GLOBAL_RPT with a DLC of 7
                let mut g = f;
                g.len = 7;
                assert!(matches!(s.add(t, &g), Err(DecodeError::WrongDlc { .. })));
                continue;
            }
            s.add(t, &f).unwrap();
        }
        let _ = s.add(1, &CanFrame::new(0x80, [0; 8]));
        match s.verdict() {
            DbcVerdict::Mismatch { reasons } => {
                let all = reasons.join("; ");
                assert!(
                    all.contains("WHEEL_SPEED_RPT (0x407) never arrived"),
                    "{all}"
                );
                assert!(
                    all.contains("GLOBAL_RPT (0x10) never arrived with the expected DLC"),
                    "{all}"
                );
                assert!(all.contains("with a DLC other than 8"), "{all}");
                assert!(all.contains("0x80"), "{all}");
            }
            v => panic!("{v:?}"),
        }
        assert_eq!(s.other_ids.get(&0x7E8), Some(&1));
    }

    #[test]
    fn extended_ids_keep_their_value_and_a_missing_report_is_no_mismatch() {
        let mut s = TrafficSurvey::new(DbcVersion::V3_4);
        for (t, f) in sim_traffic(1) {
            if f.id != 0x20 {
                s.add(t, &f).unwrap();
            }
        }
        let mut j1939 = CanFrame::new(0x18FE_F100, [0; 8]);
        j1939.extended = true;
        let _ = s.add(5, &j1939);
        assert_eq!(s.other_extended_ids.get(&0x18FE_F100), Some(&1));
        assert!(s.other_ids.is_empty());
        assert_eq!(
            s.verdict(),
            DbcVerdict::ReportsMissing {
                missing: vec!["COMPONENT_RPT (0x20) never arrived".to_string()]
            }
        );
    }
}
