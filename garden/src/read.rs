//! From GeoJSON bytes to a [`Garden`]: the collection, each feature's kind,
//! geometry and properties. Geometric checks across features are
//! [`crate::check`]'s.

use geo::{Area as _, Buffer, LineString, Polygon, Validation};
use geojson::{Feature, GeoJson, GeometryValue, JsonObject};

use crate::{Area, Dock, Garden, GardenError, Zone, MAX_BORDER_LAPS, WALL_THICKNESS_M};

/// The largest garden file accepted, bytes. A garden of a few hundred
/// features with curved outlines is well under a megabyte.
pub const MAX_FILE_BYTES: usize = 4 << 20;

/// Reads the collection; each feature is checked on its own.
pub(crate) fn read(bytes: &[u8]) -> Result<Garden, GardenError> {
    if bytes.len() > MAX_FILE_BYTES {
        return Err(GardenError::TooLarge {
            bytes: bytes.len(),
            limit: MAX_FILE_BYTES,
        });
    }
    let text = std::str::from_utf8(bytes)
        .map_err(|e| GardenError::NotGeoJson(format!("not UTF-8 text: {e}")))?;
    let geojson: GeoJson = text
        .parse()
        .map_err(|e: geojson::Error| GardenError::NotGeoJson(e.to_string()))?;
    let collection = match geojson {
        GeoJson::FeatureCollection(c) => c,
        GeoJson::Feature(_) => return Err(GardenError::NotACollection("Feature".into())),
        GeoJson::Geometry(g) => {
            return Err(GardenError::NotACollection(g.value.type_name().into()))
        }
    };
    let name = collection
        .foreign_members
        .as_ref()
        .and_then(|m| m.get("name"))
        .and_then(|v| v.as_str())
        .map(str::to_string);
    let mut garden = Garden {
        name,
        zones: Vec::new(),
        no_go: Vec::new(),
        obstacles: Vec::new(),
        walls: Vec::new(),
        passages: Vec::new(),
        dock: None,
        start: None,
    };
    for (index, feature) in collection.features.iter().enumerate() {
        add(&mut garden, index, feature)?;
    }
    if garden.zones.is_empty() {
        return Err(GardenError::NoZone);
    }
    if garden.zones.len() > crate::MAX_ZONES {
        return Err(GardenError::TooManyZones(garden.zones.len()));
    }
    Ok(garden)
}

/// What a feature says of itself, for its errors.
struct Named<'a> {
    index: usize,
    kind: &'a str,
    name: Option<&'a str>,
}

impl Named<'_> {
    fn error(&self, problem: impl Into<String>) -> GardenError {
        GardenError::Feature {
            index: self.index,
            name: match self.name {
                Some(n) => format!("{} `{n}`", self.kind),
                None => self.kind.to_string(),
            },
            problem: problem.into(),
        }
    }
}

fn add(garden: &mut Garden, index: usize, feature: &Feature) -> Result<(), GardenError> {
    let empty = JsonObject::new();
    let props = feature.properties.as_ref().unwrap_or(&empty);
    let kind = props.get("kind").and_then(|k| k.as_str());
    let name = props.get("name").and_then(|n| n.as_str());
    let me = Named {
        index,
        kind: kind.unwrap_or("feature"),
        name,
    };
    if props.get("name").is_some_and(|n| !n.is_string()) {
        return Err(me.error("`name` is not a string"));
    }
    let Some(kind) = kind else {
        return Err(me.error(
            "no `kind` property (one of zone, no_go, obstacle, wall, passage, dock, start)",
        ));
    };
    let geometry = feature
        .geometry
        .as_ref()
        .map(|g| &g.value)
        .ok_or_else(|| me.error("no geometry"))?;
    let area = |polygon| Area {
        name: name.map(str::to_string),
        polygon,
    };
    match kind {
        "zone" => {
            let name = name.ok_or_else(|| me.error("a zone needs a `name`"))?;
            let border_laps = match props.get("border_laps") {
                None => 1,
                Some(v) => v
                    .as_u64()
                    .filter(|&n| n <= u64::from(MAX_BORDER_LAPS))
                    .map(|n| n as u32)
                    .ok_or_else(|| {
                        me.error(format!(
                            "`border_laps` must be a whole number from 0 to {MAX_BORDER_LAPS}"
                        ))
                    })?,
            };
            let angle_deg = match props.get("angle_deg") {
                None => None,
                Some(v) => Some(
                    v.as_f64()
                        .filter(|a| a.is_finite())
                        .ok_or_else(|| me.error("`angle_deg` is not a number"))?,
                ),
            };
            garden.zones.push(Zone {
                name: name.to_string(),
                polygon: polygon(&me, geometry)?,
                border_laps,
                angle_deg,
            });
        }
        "no_go" => garden.no_go.push(area(polygon(&me, geometry)?)),
        "obstacle" => garden.obstacles.push(area(polygon(&me, geometry)?)),
        "passage" => garden.passages.push(area(polygon(&me, geometry)?)),
        "wall" => {
            let shape = match geometry {
                GeometryValue::LineString { .. } => wall_of_line(&me, geometry)?,
                _ => polygon(&me, geometry)?,
            };
            garden.walls.push(area(shape));
        }
        "dock" => {
            if garden.dock.is_some() {
                return Err(me.error("a second dock: a garden has one"));
            }
            let position = point(&me, geometry)?;
            let heading_deg = match props.get("heading_deg") {
                None => 0.0,
                Some(v) => v
                    .as_f64()
                    .filter(|h| h.is_finite())
                    .ok_or_else(|| me.error("`heading_deg` is not a number"))?,
            };
            garden.dock = Some(Dock {
                position,
                heading_deg,
            });
        }
        "start" => {
            if garden.start.is_some() {
                return Err(me.error("a second start point"));
            }
            garden.start = Some(point(&me, geometry)?);
        }
        other => {
            return Err(me.error(format!(
                "unknown kind `{other}` (one of zone, no_go, obstacle, wall, passage, dock, start)"
            )))
        }
    }
    Ok(())
}

/// A valid polygon, holes allowed.
fn polygon(me: &Named, geometry: &GeometryValue) -> Result<Polygon<f64>, GardenError> {
    if !matches!(geometry, GeometryValue::Polygon { .. }) {
        return Err(me.error(format!(
            "a {} needs a Polygon, not a {}",
            me.kind,
            geometry.type_name()
        )));
    }
    let polygon =
        Polygon::<f64>::try_from(geometry).map_err(|e| me.error(format!("bad polygon: {e}")))?;
    if let Some(problem) = polygon.validation_errors().first() {
        return Err(me.error(format!("not a valid polygon: {problem}")));
    }
    Ok(polygon)
}

/// A wall drawn as a line: a strip [`WALL_THICKNESS_M`] wide along it.
fn wall_of_line(me: &Named, geometry: &GeometryValue) -> Result<Polygon<f64>, GardenError> {
    let line =
        LineString::<f64>::try_from(geometry).map_err(|e| me.error(format!("bad line: {e}")))?;
    if line.0.len() < 2 || line.0.iter().any(|c| !(c.x.is_finite() && c.y.is_finite())) {
        return Err(me.error("a wall line needs at least two points with finite coordinates"));
    }
    // A line gives one strip (with holes where it crosses itself), cut
    // square at its ends and mitred at its corners, as a fence stands.
    use geo::algorithm::buffer::{BufferStyle, LineCap, LineJoin};
    let style = BufferStyle::new(WALL_THICKNESS_M / 2.0)
        .line_cap(LineCap::Butt)
        .line_join(LineJoin::Miter(std::f64::consts::PI / 8.0));
    line.buffer_with_style(style)
        .0
        .into_iter()
        .max_by(|a, b| a.unsigned_area().total_cmp(&b.unsigned_area()))
        .ok_or_else(|| me.error("the wall line has no length"))
}

/// A point with finite coordinates.
fn point(me: &Named, geometry: &GeometryValue) -> Result<(f64, f64), GardenError> {
    match geometry {
        GeometryValue::Point { coordinates } => {
            let c = coordinates.as_slice();
            match c {
                [x, y, ..] if x.is_finite() && y.is_finite() => Ok((*x, *y)),
                _ => Err(me.error("the point needs two finite coordinates")),
            }
        }
        other => Err(me.error(format!(
            "a {} needs a Point, not a {}",
            me.kind,
            other.type_name()
        ))),
    }
}
