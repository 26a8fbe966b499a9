//! The checks across features: names, overlapping zones, zones covered by
//! what is not lawn, zones no passage joins, a dock or a start off the
//! ground the mower may drive.

use std::collections::HashSet;

use geo::{Area as _, BooleanOps, Intersects, MultiPolygon, Point, Polygon};

use crate::{Garden, GardenError};

/// Areas smaller than this, square metres, are rounding, not overlap.
const AREA_EPS_M2: f64 = 1e-6;

/// The union of `polygons`.
pub(crate) fn union_all(polygons: &[Polygon<f64>]) -> MultiPolygon<f64> {
    geo::unary_union(polygons)
}

/// Checks `garden` as a whole; each feature was checked on its own.
pub(crate) fn check(garden: &Garden) -> Result<(), GardenError> {
    names(garden)?;
    for (i, a) in garden.zones.iter().enumerate() {
        for b in &garden.zones[i + 1..] {
            if a.polygon.intersection(&b.polygon).unsigned_area() > AREA_EPS_M2 {
                return Err(GardenError::Overlap(a.name.clone(), b.name.clone()));
            }
        }
    }
    for zone in &garden.zones {
        if garden.mowable(zone).unsigned_area() <= AREA_EPS_M2 {
            return Err(GardenError::ZoneCovered(zone.name.clone()));
        }
    }
    reachable(garden)?;
    let on_ground = |(x, y): (f64, f64)| {
        garden
            .ground()
            .any(|(_, g)| g.intersects(&Point::new(x, y)))
    };
    if let Some(dock) = garden.dock {
        if !on_ground(dock.position) {
            return Err(GardenError::DockOutside(dock.position.0, dock.position.1));
        }
    }
    if let Some(start) = garden.start {
        if !on_ground(start) {
            return Err(GardenError::StartOutside(start.0, start.1));
        }
    }
    Ok(())
}

/// Every name appears once.
fn names(garden: &Garden) -> Result<(), GardenError> {
    let mut seen = HashSet::new();
    let named = garden.zones.iter().map(|z| z.name.as_str()).chain(
        [
            &garden.no_go,
            &garden.obstacles,
            &garden.walls,
            &garden.passages,
        ]
        .into_iter()
        .flatten()
        .filter_map(|a| a.name.as_deref()),
    );
    for name in named {
        if !seen.insert(name) {
            return Err(GardenError::DuplicateName(name.to_string()));
        }
    }
    Ok(())
}

/// Every zone is joined to the first by zones and passages that share
/// ground with each other once no-go areas and solids are taken out. A
/// zone or passage that they cut in two is two pieces of ground; every
/// piece of a zone must be joined.
fn reachable(garden: &Garden) -> Result<(), GardenError> {
    let exclusions = garden.exclusions();
    // Each piece of ground, with the zone it belongs to (None: a passage).
    let mut pieces: Vec<(Option<usize>, MultiPolygon<f64>)> = Vec::new();
    for (zone, outline) in garden.ground() {
        let ground = MultiPolygon::new(vec![outline.clone()]).difference(&exclusions);
        for part in ground.0 {
            if part.unsigned_area() > AREA_EPS_M2 {
                pieces.push((zone, MultiPolygon::new(vec![part])));
            }
        }
    }
    let Some(first) = pieces.iter().position(|(z, _)| *z == Some(0)) else {
        return Err(GardenError::ZoneCovered(garden.zones[0].name.clone()));
    };
    let mut joined = vec![false; pieces.len()];
    joined[first] = true;
    let mut frontier = vec![first];
    while let Some(i) = frontier.pop() {
        for j in 0..pieces.len() {
            if !joined[j] && shares_ground(&pieces[i].1, &pieces[j].1) {
                joined[j] = true;
                frontier.push(j);
            }
        }
    }
    match pieces
        .iter()
        .zip(&joined)
        .find(|((z, _), j)| z.is_some() && !**j)
    {
        Some(((Some(z), _), _)) => Err(GardenError::Unreachable(
            garden.zones[*z].name.clone(),
            garden.zones[0].name.clone(),
        )),
        _ => Ok(()),
    }
}

/// Boolean operations put their results on a grid of their own, a few
/// nanometres off the input: pieces this close count as touching, metres.
pub(crate) const SEAM_M: f64 = 1e-6;
/// Two pieces share ground when they touch along at least this, metres.
const MIN_SHARED_EDGE_M: f64 = 0.01;

/// Whether `a` and `b` touch along more than a point: grown by [`SEAM_M`]
/// each, they overlap along an edge of at least [`MIN_SHARED_EDGE_M`].
fn shares_ground(a: &MultiPolygon<f64>, b: &MultiPolygon<f64>) -> bool {
    use geo::Buffer;
    let (a, b) = (a.buffer(SEAM_M), b.buffer(SEAM_M));
    if !a.intersects(&b) {
        return false;
    }
    a.intersection(&b).unsigned_area() > MIN_SHARED_EDGE_M * 2.0 * SEAM_M
}
