//! Ground truth on an owner's garden: how far the mower drove with part
//! of its disk over a no-go area, off limits, or outside the zones' lawn
//! with the blade turning, and what of each zone the blade cut, scored as
//! the plan's figures are ([`ZoneTally`]).

use geo::{Contains, Point, Polygon};
use tankerino_coverage::tally::ZoneTally;
use tankerino_coverage::zoned::{ZoneFigures, ZonedError};
use tankerino_garden::{Garden, GroundCheck};

/// One zone: its outline, its tally, and the path cut in it.
struct ZoneTruth {
    outline: Polygon<f64>,
    tally: ZoneTally,
    length_m: f64,
}

/// The garden part of the simulator's ground truth.
pub struct GardenTruth {
    check: GroundCheck,
    zones: Vec<ZoneTruth>,
    radius: f64,
    blade_was_on: bool,
    /// Path length driven with part of the disk over a no-go area, metres.
    pub no_go_violation_m: f64,
    /// Path length driven with part of the disk off limits, metres.
    pub outside_m: f64,
    /// Path length driven with the blade on and part of the disk outside
    /// the zones' lawn, metres.
    pub blade_on_outside_zone_m: f64,
}

impl GardenTruth {
    /// The truth of a mission on `garden` with a cutting disk of `cut`.
    pub fn new(garden: &Garden, cut: f64) -> Result<Self, ZonedError> {
        let tallies = ZoneTally::for_garden(garden, cut)?;
        Ok(Self {
            check: GroundCheck::new(garden),
            zones: garden
                .zones
                .iter()
                .zip(tallies)
                .map(|(z, tally)| ZoneTruth {
                    outline: z.polygon.clone(),
                    tally,
                    length_m: 0.0,
                })
                .collect(),
            radius: cut / 2.0,
            blade_was_on: false,
            no_go_violation_m: 0.0,
            outside_m: 0.0,
            blade_on_outside_zone_m: 0.0,
        })
    }

    /// Whether `(x, y)` lies on a zone's lawn (not on a no-go area).
    pub fn on_lawn(&self, x: f64, y: f64) -> bool {
        !self.check.under(x, y, 0.0).outside_zones
    }

    /// The mower's centre is at `(x, y)` after it moved `moved` metres,
    /// the blade turning or not.
    pub fn observe(&mut self, x: f64, y: f64, moved: f64, blade_on: bool) {
        // A disk standing still cuts nothing more than it did.
        if blade_on && (moved > 0.0 || !self.blade_was_on) {
            for z in &mut self.zones {
                z.tally.sweep_to(x, y);
            }
        } else if !blade_on && self.blade_was_on {
            for z in &mut self.zones {
                z.tally.lift();
            }
        }
        self.blade_was_on = blade_on;
        if moved <= 0.0 {
            return;
        }
        let under = self.check.under(x, y, self.radius);
        if under.over_no_go {
            self.no_go_violation_m += moved;
        }
        if under.off_limits {
            self.outside_m += moved;
        }
        if blade_on && under.outside_zones {
            self.blade_on_outside_zone_m += moved;
        }
        if blade_on {
            let p = Point::new(x, y);
            if let Some(z) = self.zones.iter_mut().find(|z| z.outline.contains(&p)) {
                z.length_m += moved;
            }
        }
    }

    /// Each zone's figures so far, in the garden's order.
    pub fn zones(&self) -> Vec<ZoneFigures> {
        self.zones
            .iter()
            .map(|z| z.tally.figures(z.length_m))
            .collect()
    }

    /// Each zone's reachable and cut cells, and the same of its edge strip.
    pub fn zone_counts(&self) -> impl Iterator<Item = ((usize, usize), (usize, usize))> + '_ {
        self.zones
            .iter()
            .map(|z| (z.tally.counts(), z.tally.edge_counts()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GARDEN: &str = r#"{"type": "FeatureCollection", "features": [
      {"type": "Feature", "properties": {"kind": "zone", "name": "lawn"},
       "geometry": {"type": "Polygon", "coordinates": [[[0,0],[4,0],[4,2],[0,2],[0,0]]]}},
      {"type": "Feature", "properties": {"kind": "no_go", "name": "bed"},
       "geometry": {"type": "Polygon", "coordinates": [[[3,0.5],[3.5,0.5],[3.5,1.5],[3,1.5],[3,0.5]]]}}
    ]}"#;

    #[test]
    fn counts_violations_by_length_and_cuts_only_with_the_blade_on() {
        let g = Garden::from_geojson(GARDEN.as_bytes()).unwrap();
        let mut t = GardenTruth::new(&g, 0.25).unwrap();
        assert!(t.on_lawn(1.0, 1.0) && !t.on_lawn(3.2, 1.0) && !t.on_lawn(5.0, 1.0));
        // A lane at y = 1 from x = 0.5 to 2.5 with the blade off cuts nothing.
        let lane = |t: &mut GardenTruth, blade: bool| {
            let mut x = 0.5;
            t.observe(x, 1.0, 0.0, blade);
            while x < 2.5 {
                x += 0.01;
                t.observe(x, 1.0, 0.01, blade);
            }
        };
        lane(&mut t, false);
        assert_eq!(t.zones()[0].covered_cells, 0);
        lane(&mut t, true);
        let cut = t.zones()[0].covered_cells;
        // 2 m by 0.25 m of 2.5 cm cells, and the round ends.
        assert!((800..=900).contains(&cut), "{cut}");
        assert!((t.zones()[0].length_m - 2.0).abs() < 0.02);
        assert_eq!(
            (t.no_go_violation_m, t.outside_m, t.blade_on_outside_zone_m),
            (0.0, 0.0, 0.0)
        );
        // Towards the bed (x = 3): from x = 2.895 on, the disk reaches more
        // than the tolerance into it.
        let mut x = 2.5;
        while x < 2.955 {
            x += 0.01;
            t.observe(x, 1.0, 0.01, true);
        }
        let over = t.no_go_violation_m;
        assert!((over - 0.06).abs() < 0.011, "{over}");
        assert_eq!(t.blade_on_outside_zone_m, t.no_go_violation_m);
        assert_eq!(t.outside_m, 0.0);
        // Out past the south edge, blade off: off limits, the blade rule kept.
        let before = t.blade_on_outside_zone_m;
        t.observe(1.0, 0.05, 0.1, false);
        assert_eq!(t.outside_m, 0.1);
        assert_eq!(t.blade_on_outside_zone_m, before);
    }
}
