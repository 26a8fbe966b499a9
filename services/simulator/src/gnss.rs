//! The RTK GNSS receiver, simulated (`tankerino_gnss::SimReceiver`): the
//! sky hidden near every solid of the world (a disk over every half-metre
//! square that holds an obstacle cell: RTK float beside it, single or no
//! fix under it), one epoch at [`EPOCH_PERIOD_MS`], written as the `GGA`
//! sentence a receiver sends. Sans-IO: the shell writes the sentences on
//! the receiver's pseudo-terminal.

use tankerino_gnss::{Datum, Obstruction, SimReceiver, SimReceiverConfig};
use tankerino_map::{Cell, GridMap};

/// How often the receiver gives a position, simulated ms (5 Hz).
pub const EPOCH_PERIOD_MS: u64 = 200;

/// The sky over `map`: a disk over every half-metre square holding an
/// obstacle cell.
pub fn obstructions(map: &GridMap) -> Vec<Obstruction> {
    let block = ((0.5 / map.resolution()).round() as usize).max(1);
    let side = block as f64 * map.resolution();
    let (ox, oy) = map.origin();
    let mut out = Vec::new();
    for by in (0..map.height()).step_by(block) {
        for bx in (0..map.width()).step_by(block) {
            let blocked = (by..(by + block).min(map.height())).any(|y| {
                (bx..(bx + block).min(map.width()))
                    .any(|x| map.get(x as i64, y as i64) == Cell::Occupied)
            });
            if blocked {
                out.push(Obstruction {
                    centre: (
                        ox + (bx as f64 + block as f64 / 2.0) * map.resolution(),
                        oy + (by as f64 + block as f64 / 2.0) * map.resolution(),
                    ),
                    radius_m: side * std::f64::consts::FRAC_1_SQRT_2,
                });
            }
        }
    }
    out
}

/// The simulated receiver of a mission.
pub struct SimGnss {
    receiver: SimReceiver,
    next_ms: u64,
}

impl SimGnss {
    /// The receiver over the world `map`, its frame's origin at `datum`,
    /// its errors seeded with `seed`.
    pub fn new(map: &GridMap, datum: Datum, seed: u64) -> Self {
        let cfg = SimReceiverConfig {
            seed,
            ..SimReceiverConfig::default()
        };
        Self {
            receiver: SimReceiver::new(datum, obstructions(map), cfg),
            next_ms: 0,
        }
    }

    /// The sentence of the epoch due at `sim_ms` for a receiver at the
    /// true position `at`, if one is due.
    pub fn epoch(&mut self, sim_ms: u64, at: (f64, f64)) -> Option<String> {
        if sim_ms < self.next_ms {
            return None;
        }
        self.next_ms = sim_ms + EPOCH_PERIOD_MS;
        Some(self.receiver.epoch(sim_ms as f64 / 1000.0, at).1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_gnss::{NmeaReader, Quality, Reading};

    #[test]
    fn an_epoch_each_period_read_back_where_the_receiver_stands() {
        let mut map = GridMap::new(100, 100, 0.1, (0.0, 0.0), Cell::Free);
        for y in 0..10 {
            for x in 0..10 {
                map.set(x, y, Cell::Occupied);
            }
        }
        assert!(!obstructions(&map).is_empty());
        let datum = Datum::new(48.1, 11.5).unwrap();
        let mut gnss = SimGnss::new(&map, datum, 3);
        let mut reader = NmeaReader::new(datum);
        let mut fixes = Vec::new();
        for ms in (0..60_000).step_by(10) {
            if let Some(line) = gnss.epoch(ms, (7.0, 7.0)) {
                fixes.extend(reader.push(line.as_bytes()));
            }
        }
        // 5 a second for a minute, every line read.
        assert_eq!(fixes.len(), 300);
        assert_eq!(reader.stats().refused(), 0);
        // In the open, RTK fixed once it converged, within centimetres.
        let Some(Reading::Fix(last)) = fixes.last() else {
            panic!("no fix at the end: {fixes:?}");
        };
        assert_eq!(last.quality, Quality::RtkFixed);
        assert!(
            (last.east_m - 7.0).hypot(last.north_m - 7.0) < 0.1,
            "{last:?}"
        );
    }
}
