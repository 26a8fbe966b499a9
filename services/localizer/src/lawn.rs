//! What the camera says about the lawn, as the particle filter weighs it.
//!
//! The lawn-edge detector (the `tankerino-vision` crate) looks ahead and
//! to the sides and says, per direction, where the lawn ends, that it
//! goes on at least as far as the camera sees, or that the ground right
//! ahead is not lawn. Each of those is a [`LawnSighting`]: a point on the
//! ground in the robot's frame and what should lie there. The filter
//! weighs a particle by how well the zones' outlines, seen from its pose,
//! agree: the signed distance field of the lawn ([`LawnField`], positive
//! on the lawn, negative off it) is near zero at an edge point, positive
//! where the lawn goes on, negative where the ground is not lawn. This is
//! the likelihood field model of the range sensors (Thrun et al.,
//! Probabilistic Robotics, 6.4) with the lawn's edges as the surfaces,
//! which is what makes the open edges, that no range sensor sees, usable.

use std::sync::Arc;

use tankerino_ipc_types::{EdgeKind, EdgeSample, LawnEdges};

use crate::field::DistanceField;

/// The lawn's signed distance field: a [`DistanceField`] of a map whose
/// free cells are the zones' lawn (no-go areas, passages, solids and
/// off-limits ground are all "not lawn").
pub type LawnField = Arc<DistanceField>;

/// Cell size of the lawn the camera's sightings are weighed against,
/// metres (its field is sampled at half of it).
pub const LAWN_RESOLUTION_M: f64 = 0.05;

/// Why a garden's lawn field could not be made.
#[derive(Debug, thiserror::Error)]
pub enum LawnFieldError {
    /// The garden's ground could not be rasterised.
    #[error("the lawn's ground: {0}")]
    Ground(#[from] tankerino_vision::GroundError),
    /// The lawn is too large for a distance field.
    #[error("the lawn's distance field: {0}")]
    Field(#[from] crate::field::FieldError),
}

/// The lawn field of `garden`: its zones' lawn at [`LAWN_RESOLUTION_M`],
/// sampled twice per cell edge, padded by a metre of not-lawn.
pub fn lawn_field(garden: &tankerino_garden::Garden) -> Result<LawnField, LawnFieldError> {
    let ground = tankerino_vision::GroundRaster::from_garden(garden, LAWN_RESOLUTION_M)?;
    Ok(Arc::new(DistanceField::new(&ground.lawn_map(), 2, 1.0)?))
}

/// What one sighting says lies at its point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SightingKind {
    /// The lawn ends here: lawn nearer, not lawn beyond.
    Edge,
    /// Lawn at least as far as here.
    LawnBeyond,
    /// This point, the nearest the camera sees, is not lawn.
    NotLawn,
}

/// One direction's sighting, in the robot's frame (x forward, y left,
/// metres, from the wheel axle's centre).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawnSighting {
    /// Ahead of the axle's centre, metres.
    pub forward_m: f64,
    /// To the left of it, metres.
    pub left_m: f64,
    /// What lies there.
    pub kind: SightingKind,
    /// How sure the detector is, 0 to 1.
    pub confidence: f64,
}

impl LawnSighting {
    /// The sighting an [`EdgeSample`] of the lawn-edge topic carries;
    /// `None` for a sample of no known kind or with a point that is not a
    /// finite number (it came from another process).
    pub fn from_sample(s: &EdgeSample) -> Option<Self> {
        let kind = match EdgeKind::from_u8(s.kind)? {
            EdgeKind::Edge => SightingKind::Edge,
            EdgeKind::LawnBeyond => SightingKind::LawnBeyond,
            EdgeKind::NotLawn => SightingKind::NotLawn,
        };
        let (f, l, c) = (
            f64::from(s.forward_m),
            f64::from(s.left_m),
            f64::from(s.confidence),
        );
        (f.is_finite() && l.is_finite() && c.is_finite()).then_some(Self {
            forward_m: f,
            left_m: l,
            kind,
            confidence: c.clamp(0.0, 1.0),
        })
    }
}

/// The detector's reading of a frame as the lawn-edge topic carries it:
/// each direction's bearing and range as a point in the robot's frame.
pub fn edges_message(
    seen: &tankerino_vision::LawnEdges,
    frame_seq: u64,
    epoch: u32,
    device_time_ms: u64,
) -> LawnEdges {
    let mut msg = LawnEdges {
        frame_seq,
        device_time_ms,
        epoch,
        ..LawnEdges::default()
    };
    for o in seen.as_slice() {
        let kind = match o.edge_kind() {
            Some(tankerino_vision::EdgeKind::Edge) => EdgeKind::Edge,
            Some(tankerino_vision::EdgeKind::LawnBeyond) => EdgeKind::LawnBeyond,
            Some(tankerino_vision::EdgeKind::NotLawn) => EdgeKind::NotLawn,
            None => continue,
        };
        let Some(slot) = msg.samples.get_mut(msg.count as usize) else {
            break;
        };
        let (s, c) = o.bearing_rad.sin_cos();
        *slot = EdgeSample {
            forward_m: o.range_m * c,
            left_m: o.range_m * s,
            confidence: o.confidence,
            kind: kind as u8,
        };
        msg.count += 1;
    }
    msg
}

/// The sightings of a lawn-edge message, those that are well formed.
pub fn sightings(msg: &LawnEdges) -> Vec<LawnSighting> {
    msg.samples()
        .iter()
        .filter_map(LawnSighting::from_sample)
        .collect()
}

/// How a sighting is weighed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawnModel {
    /// Deviation of an edge's place at the axle, metres.
    pub sigma_m: f64,
    /// Growth of that deviation per metre of range (the camera's pixels
    /// cover more ground further out).
    pub sigma_per_m: f64,
    /// Floor of a sighting's likelihood: the classifier's errors (a patch
    /// of daisies read as an edge, weeds in a bed read as lawn).
    pub outlier: f64,
    /// Exponent of a frame's likelihood (tempering: neighbouring
    /// directions of one frame, and successive frames, are not
    /// independent).
    pub weight: f64,
}

impl Default for LawnModel {
    fn default() -> Self {
        Self {
            sigma_m: 0.04,
            sigma_per_m: 0.03,
            outlier: 0.2,
            weight: 0.15,
        }
    }
}

impl LawnModel {
    /// The log-likelihood of `sightings` seen from the pose `(x, y,
    /// theta)` on the lawn of `field`, before tempering.
    pub fn log_likelihood(
        &self,
        field: &DistanceField,
        (x, y, theta): (f64, f64, f64),
        sightings: &[LawnSighting],
    ) -> f64 {
        let (s, c) = theta.sin_cos();
        let mut ll = 0.0;
        for v in sightings {
            let px = x + c * v.forward_m - s * v.left_m;
            let py = y + s * v.forward_m + c * v.left_m;
            let d = f64::from(field.distance(px, py));
            let range = v.forward_m.hypot(v.left_m);
            let sigma = self.sigma_m + self.sigma_per_m * range;
            // How far the field is from what the sighting says, metres: an
            // edge wants 0, lawn beyond wants d >= 0, not lawn d <= 0.
            let miss = match v.kind {
                SightingKind::Edge => d,
                SightingKind::LawnBeyond => d.min(0.0),
                SightingKind::NotLawn => d.max(0.0),
            };
            let z = miss / sigma;
            // A sure sighting is weighed in full, an unsure one barely.
            let eps = self.outlier + (1.0 - self.outlier) * (1.0 - v.confidence.clamp(0.0, 1.0));
            let eps = eps.clamp(1e-6, 1.0);
            ll += ((1.0 - eps) * (-0.5 * z * z).exp() + eps).ln();
        }
        ll
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tankerino_map::{Cell, GridMap};

    /// A lawn from x = 0 to 5 m, y = 0 to 5 m, in a 9 m square of not-lawn.
    fn lawn() -> DistanceField {
        let mut m = GridMap::new(90, 90, 0.1, (-2.0, -2.0), Cell::Occupied);
        for y in 20..70 {
            for x in 20..70 {
                m.set(x, y, Cell::Free);
            }
        }
        DistanceField::new(&m, 4, 1.0).unwrap()
    }

    #[test]
    fn an_edge_seen_where_the_outline_runs_is_likelier_than_one_seen_off_it() {
        let f = lawn();
        let model = LawnModel::default();
        // Facing east 1 m from the east edge: the lawn ends 1 m ahead.
        let seen = [
            LawnSighting {
                forward_m: 1.0,
                left_m: 0.0,
                kind: SightingKind::Edge,
                confidence: 1.0,
            },
            LawnSighting {
                forward_m: 0.6,
                left_m: 0.5,
                kind: SightingKind::LawnBeyond,
                confidence: 1.0,
            },
        ];
        let at = |x: f64, th: f64| model.log_likelihood(&f, (x, 2.5, th), &seen);
        let truth = at(4.0, 0.0);
        assert!(truth > at(3.8, 0.0) + 1.0, "{truth} {}", at(3.8, 0.0));
        assert!(truth > at(4.2, 0.0) + 1.0);
        // Turned 45 degrees, the point 1 m ahead lies 0.3 m short of the edge.
        assert!(truth > at(4.0, 0.8) + 1.0);
        // Lawn beyond is no evidence against a pose where lawn lies there.
        let beyond = [seen[1]];
        assert!(model.log_likelihood(&f, (2.0, 2.5, 0.0), &beyond).abs() < 1e-9);
        assert!(model.log_likelihood(&f, (4.8, 2.5, 0.0), &beyond) < -1.0);
        // An unsure sighting moves the weights less than a sure one.
        let unsure = [LawnSighting {
            confidence: 0.2,
            ..seen[0]
        }];
        let sure = [seen[0]];
        let gap = |v: &[LawnSighting]| {
            model.log_likelihood(&f, (4.0, 2.5, 0.0), v)
                - model.log_likelihood(&f, (3.7, 2.5, 0.0), v)
        };
        assert!(gap(&sure) > gap(&unsure) && gap(&unsure) > 0.0);
    }

    #[test]
    fn the_detectors_reading_crosses_as_points_and_a_bad_sample_is_dropped() {
        use tankerino_vision::{EdgeKind as Seen, EdgeObservation, LawnEdges as Reading};
        let seen = Reading::from_slice(&[
            EdgeObservation {
                bearing_rad: 0.0,
                range_m: 1.0,
                confidence: 0.9,
                kind: Seen::Edge.code(),
            },
            // No kind's code: not carried.
            EdgeObservation {
                bearing_rad: 0.1,
                range_m: 1.0,
                confidence: 0.9,
                kind: 200,
            },
            EdgeObservation {
                bearing_rad: std::f32::consts::FRAC_PI_2,
                range_m: 0.5,
                confidence: 1.0,
                kind: Seen::LawnBeyond.code(),
            },
        ]);
        let mut msg = edges_message(&seen, 7, 3, 1234);
        assert_eq!(
            (msg.count, msg.frame_seq, msg.epoch, msg.device_time_ms),
            (2, 7, 3, 1234)
        );
        let got = sightings(&msg);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].kind, SightingKind::Edge);
        assert!((got[0].forward_m - 1.0).abs() < 1e-6 && got[0].left_m.abs() < 1e-6);
        assert_eq!(got[1].kind, SightingKind::LawnBeyond);
        assert!(got[1].forward_m.abs() < 1e-6 && (got[1].left_m - 0.5).abs() < 1e-6);
        // From another process: a bad kind, a point that is no number, and
        // a count past the array are refused or clamped, never a panic.
        msg.samples[0].kind = 9;
        msg.samples[1].forward_m = f32::NAN;
        assert!(sightings(&msg).is_empty());
        msg.count = u32::MAX;
        assert_eq!(msg.samples().len(), tankerino_ipc_types::MAX_EDGE_SAMPLES);
    }

    #[test]
    fn not_lawn_near_is_evidence_of_standing_at_the_edge() {
        let f = lawn();
        let model = LawnModel::default();
        let seen = [LawnSighting {
            forward_m: 0.35,
            left_m: 0.0,
            kind: SightingKind::NotLawn,
            confidence: 1.0,
        }];
        let on_edge = model.log_likelihood(&f, (4.8, 2.5, 0.0), &seen);
        let inside = model.log_likelihood(&f, (3.0, 2.5, 0.0), &seen);
        assert!(on_edge > inside + 1.0, "{on_edge} {inside}");
    }
}
