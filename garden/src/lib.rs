//! The owner's garden as CONTRACT.md's "Gardens" defines it: lawns to mow
//! (zones), ground never to enter (no-go areas), solid things the range
//! sensors see (obstacles, walls, the dock), drive-only ground between
//! lawns (passages), the dock and a start point, in metres in the garden's
//! own frame (x east, y north).
//!
//! [`Garden::from_geojson`] reads a GeoJSON FeatureCollection with the
//! `geojson` crate and checks it with the `geo` crate, and every problem is
//! one [`GardenError`] that names the feature: a polygon that is not
//! valid (self-intersecting, too few points), overlapping zones, a zone
//! that no passage joins to the others, a no-go area or obstacle covering a
//! whole zone, a dock outside every zone and passage, duplicate names, a
//! kind or a property that is not understood, coordinates that are not
//! numbers, a file over [`MAX_FILE_BYTES`]. Nothing here does I/O: the
//! caller reads the file (within the limit) and hands over the bytes.
//!
//! The geometry the planner and the simulator work with comes from here
//! too: [`Garden::mowable`] (a zone minus what is not lawn inside it),
//! [`Garden::drivable`] (zones and passages minus no-go areas and solids),
//! [`Garden::solids`] (obstacles, walls and the dock as polygons), and the
//! mission's world (`world`): [`Garden::world_map`], the grid where only
//! solids are occupied, and [`GroundCheck`], the ground under the mower's
//! disk.

mod check;
mod read;
mod world;

use geo::{Coord, LineString, MultiPolygon, Polygon};

pub use read::MAX_FILE_BYTES;
pub use world::{GroundCheck, UnderDisk, GROUND_TOLERANCE_M, WORLD_MARGIN_M, WORLD_RESOLUTION_M};

/// How thick a wall given as a line is, metres.
pub const WALL_THICKNESS_M: f64 = 0.10;
/// The dock's footprint along its heading and across it, metres.
pub const DOCK_SIZE_M: (f64, f64) = (0.4, 0.3);
/// The most border laps a zone may ask for.
pub const MAX_BORDER_LAPS: u32 = 20;
/// The most zones a garden may have (a mission reports each zone's
/// figures in a message of fixed size).
pub const MAX_ZONES: usize = 16;

/// A lawn to mow.
#[derive(Clone, Debug, PartialEq)]
pub struct Zone {
    /// Its name, unique in the garden.
    pub name: String,
    /// Its outline; holes are not lawn.
    pub polygon: Polygon<f64>,
    /// Laps along its outline before the interior (default 1).
    pub border_laps: u32,
    /// The direction of its swaths, degrees from the x axis, if the owner
    /// chose one.
    pub angle_deg: Option<f64>,
}

/// A named area: a no-go area, an obstacle, a passage, or a wall drawn as
/// a polygon (or a line, widened to [`WALL_THICKNESS_M`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Area {
    /// Its name, if the file gives one.
    pub name: Option<String>,
    /// Its outline.
    pub polygon: Polygon<f64>,
}

/// The charging station.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dock {
    /// Where it stands, metres.
    pub position: (f64, f64),
    /// The heading in which the mower enters it, degrees from the x axis.
    pub heading_deg: f64,
}

impl Dock {
    /// Its footprint, [`DOCK_SIZE_M`] centred on its position and turned to
    /// its heading: something solid the range sensors see.
    pub fn footprint(&self) -> Polygon<f64> {
        let (c, s) = (
            self.heading_deg.to_radians().cos(),
            self.heading_deg.to_radians().sin(),
        );
        let (hl, hw) = (DOCK_SIZE_M.0 / 2.0, DOCK_SIZE_M.1 / 2.0);
        let corner = |u: f64, v: f64| Coord {
            x: self.position.0 + u * c - v * s,
            y: self.position.1 + u * s + v * c,
        };
        Polygon::new(
            LineString::new(vec![
                corner(-hl, -hw),
                corner(hl, -hw),
                corner(hl, hw),
                corner(-hl, hw),
                corner(-hl, -hw),
            ]),
            vec![],
        )
    }
}

/// An owner's garden, read and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Garden {
    /// The collection's `name`, if it has one.
    pub name: Option<String>,
    /// The lawns, in the file's order.
    pub zones: Vec<Zone>,
    /// Ground never to enter.
    pub no_go: Vec<Area>,
    /// Solid things: trees, sheds, the house.
    pub obstacles: Vec<Area>,
    /// Solid boundaries: fences, walls, hedges.
    pub walls: Vec<Area>,
    /// Drive-only ground between zones.
    pub passages: Vec<Area>,
    /// The charging station, if there is one.
    pub dock: Option<Dock>,
    /// Where the mower starts, if the file says.
    pub start: Option<(f64, f64)>,
}

impl Garden {
    /// Reads and checks a garden from GeoJSON bytes (see the module doc for
    /// what is refused).
    pub fn from_geojson(bytes: &[u8]) -> Result<Self, GardenError> {
        let garden = read::read(bytes)?;
        check::check(&garden)?;
        Ok(garden)
    }

    /// The zone called `name`.
    pub fn zone(&self, name: &str) -> Option<&Zone> {
        self.zones.iter().find(|z| z.name == name)
    }

    /// Obstacles, walls and the dock, as polygons: what is solid.
    pub fn solids(&self) -> Vec<Polygon<f64>> {
        self.obstacles
            .iter()
            .chain(&self.walls)
            .map(|a| a.polygon.clone())
            .chain(self.dock.map(|d| d.footprint()))
            .collect()
    }

    /// What the mower must keep out of wherever it is: no-go areas and
    /// solids.
    pub fn exclusions(&self) -> MultiPolygon<f64> {
        let polygons: Vec<Polygon<f64>> = self
            .no_go
            .iter()
            .map(|a| a.polygon.clone())
            .chain(self.solids())
            .collect();
        check::union_all(&polygons)
    }

    /// The ground of zone `zone` that is lawn: the zone minus the no-go
    /// areas and solids in it.
    pub fn mowable(&self, zone: &Zone) -> MultiPolygon<f64> {
        use geo::BooleanOps;
        MultiPolygon::new(vec![zone.polygon.clone()]).difference(&self.exclusions())
    }

    /// The ground the mower may drive on: zones and passages minus no-go
    /// areas and solids.
    pub fn drivable(&self) -> MultiPolygon<f64> {
        use geo::BooleanOps;
        let ground: Vec<Polygon<f64>> = self.ground().map(|(_, p)| p.clone()).collect();
        check::union_all(&ground).difference(&self.exclusions())
    }

    /// The outlines of the ground the mower may be on: each zone's (with
    /// its index) and then each passage's (`None`).
    pub(crate) fn ground(&self) -> impl Iterator<Item = (Option<usize>, &Polygon<f64>)> {
        self.zones
            .iter()
            .enumerate()
            .map(|(i, z)| (Some(i), &z.polygon))
            .chain(self.passages.iter().map(|p| (None, &p.polygon)))
    }

    /// Where the mower starts: the start point, else in front of the dock,
    /// else `None` (the caller picks a point in the first zone).
    pub fn start_point(&self) -> Option<(f64, f64)> {
        self.start.or_else(|| {
            self.dock.map(|d| {
                // Backed out of the dock by its length and a cut width.
                let back = DOCK_SIZE_M.0 / 2.0 + 0.35;
                let h = d.heading_deg.to_radians();
                (d.position.0 - back * h.cos(), d.position.1 - back * h.sin())
            })
        })
    }
}

impl Garden {
    /// The pose a mission starts from, `(x, y, heading)` in radians: the
    /// start point heading east; else backed out of the dock, facing away
    /// from it; else inside the first zone's lawn, heading east.
    pub fn start_pose(&self) -> (f64, f64, f64) {
        if let Some((x, y)) = self.start {
            return (x, y, 0.0);
        }
        if let (Some(d), Some((x, y))) = (self.dock, self.start_point()) {
            let away = (d.heading_deg + 180.0).to_radians();
            return (x, y, away.sin().atan2(away.cos()));
        }
        use geo::InteriorPoint;
        let inside = self
            .zones
            .first()
            .and_then(|z| self.mowable(z).interior_point())
            .map_or((0.0, 0.0), |p| (p.x(), p.y()));
        (inside.0, inside.1, 0.0)
    }
}

/// Why a garden file was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GardenError {
    /// The file is larger than [`MAX_FILE_BYTES`].
    #[error("the garden file is {bytes} bytes, more than the {limit} a garden may have")]
    TooLarge {
        /// Its size.
        bytes: usize,
        /// The limit.
        limit: usize,
    },
    /// The text is not GeoJSON (or a coordinate is not a number).
    #[error("not a GeoJSON garden: {0}")]
    NotGeoJson(String),
    /// The GeoJSON is not a FeatureCollection.
    #[error("a garden is a GeoJSON FeatureCollection, this is a {0}")]
    NotACollection(String),
    /// One feature is wrong.
    #[error("feature {index} ({name}): {problem}")]
    Feature {
        /// Its position in the collection, from 0.
        index: usize,
        /// Its kind and name, as far as the file says.
        name: String,
        /// What is wrong with it.
        problem: String,
    },
    /// The garden has no zone to mow.
    #[error("the garden has no zone")]
    NoZone,
    /// The garden has more zones than [`MAX_ZONES`].
    #[error("the garden has {0} zones, more than the {MAX_ZONES} a garden may have")]
    TooManyZones(usize),
    /// Two features share a name.
    #[error("two features are named `{0}`")]
    DuplicateName(String),
    /// Two zones overlap.
    #[error("zones `{0}` and `{1}` overlap")]
    Overlap(String, String),
    /// No-go areas and solids cover a whole zone.
    #[error("zone `{0}` is covered by no-go areas and solids: nothing of it can be mowed")]
    ZoneCovered(String),
    /// A zone is not joined to the first one by zones and passages.
    #[error(
        "zone `{0}` cannot be reached from zone `{1}` without crossing a no-go area or off-limits ground: join them with a passage"
    )]
    Unreachable(String, String),
    /// The dock stands outside every zone and passage.
    #[error("the dock at ({0}, {1}) is outside every zone and passage")]
    DockOutside(f64, f64),
    /// The start point is outside every zone and passage.
    #[error("the start point ({0}, {1}) is outside every zone and passage")]
    StartOutside(f64, f64),
}
