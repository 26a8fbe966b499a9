//! The example gardens read as they are drawn, and every kind of bad
//! garden is refused with an error that names what is wrong.

use std::path::Path;

use geo::Area;
use serde_json::{json, Value};
use tankerino_garden::{Garden, GardenError, MAX_FILE_BYTES};

fn example(name: &str) -> Garden {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/maps/zoned")
        .join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Garden::from_geojson(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Value {
    json!({"type": "Polygon", "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]})
}

fn feature(kind: &str, name: &str, geometry: Value) -> Value {
    json!({"type": "Feature", "properties": {"kind": kind, "name": name}, "geometry": geometry})
}

fn garden(features: Vec<Value>) -> Result<Garden, GardenError> {
    let text = json!({"type": "FeatureCollection", "features": features}).to_string();
    Garden::from_geojson(text.as_bytes())
}

/// Two lawns joined by a path: the shape most bad gardens start from.
fn two_lawns() -> Vec<Value> {
    vec![
        feature("zone", "front", square(0.0, 0.0, 10.0, 5.0)),
        feature("zone", "back", square(0.0, 8.0, 10.0, 13.0)),
        feature("passage", "path", square(4.0, 5.0, 5.2, 8.0)),
    ]
}

#[test]
fn the_example_gardens_read_as_drawn() {
    let a = example("allotment_14x10.geojson");
    assert_eq!(a.name.as_deref(), Some("allotment_14x10"));
    assert_eq!(a.zones.len(), 1);
    assert_eq!(a.zones[0].border_laps, 2);
    assert_eq!((a.no_go.len(), a.obstacles.len(), a.walls.len()), (3, 1, 1));
    let dock = a.dock.expect("a dock");
    assert_eq!((dock.position, dock.heading_deg), ((0.6, 5.0), 180.0));
    // 140 m2 less three 6 m2 beds, the shed (8.75 m2), the dock (0.12 m2)
    // and the half of the north wall's strip that is inside (0.7 m2).
    let mowable = a.mowable(&a.zones[0]).unsigned_area();
    assert!(
        (mowable - (140.0 - 18.0 - 8.75 - 0.12 - 0.7)).abs() < 0.02,
        "{mowable}"
    );
    // The wall line is a strip 10 cm wide.
    assert!((a.walls[0].polygon.unsigned_area() - 1.4).abs() < 0.05);
    // The start backs out of the dock, into the lawn.
    let (sx, sy) = a.start_point().unwrap();
    assert!((sx - 1.15).abs() < 1e-9 && (sy - 5.0).abs() < 1e-9);

    let f = example("front_back_16x20.geojson");
    let names: Vec<&str> = f.zones.iter().map(|z| z.name.as_str()).collect();
    assert_eq!(names, ["front", "back"]);
    assert_eq!(f.passages.len(), 1);
    assert_eq!(f.drivable().0.len(), 1, "zones and the path are one ground");
}

#[test]
fn every_bad_garden_gets_one_error_that_names_it() {
    let cases: Vec<(&str, Result<Garden, GardenError>, &str)> = vec![
        (
            "self-intersecting",
            garden(vec![feature(
                "zone",
                "bow",
                json!({"type": "Polygon", "coordinates": [[[0, 0], [4, 4], [4, 0], [0, 4], [0, 0]]]}),
            )]),
            "zone `bow`",
        ),
        (
            "overlapping zones",
            garden(vec![
                feature("zone", "a", square(0.0, 0.0, 5.0, 5.0)),
                feature("zone", "b", square(4.0, 0.0, 9.0, 5.0)),
            ]),
            "zones `a` and `b` overlap",
        ),
        (
            "too many zones",
            garden(
                (0..17)
                    .map(|i| {
                        let x = f64::from(i);
                        feature("zone", &format!("strip {i}"), square(x, 0.0, x + 1.0, 5.0))
                    })
                    .collect(),
            ),
            "17 zones, more than the 16",
        ),
        (
            "unreachable",
            garden(two_lawns().into_iter().take(2).collect()),
            "zone `back` cannot be reached from zone `front`",
        ),
        (
            "reachable only through a no-go area",
            garden({
                let mut f = two_lawns();
                f.push(feature("no_go", "pond", square(3.0, 6.0, 6.0, 7.0)));
                f
            }),
            "zone `back` cannot be reached",
        ),
        (
            "dock outside",
            garden({
                let mut f = two_lawns();
                f.push(
                    json!({"type": "Feature", "properties": {"kind": "dock", "heading_deg": 90},
                              "geometry": {"type": "Point", "coordinates": [20.0, 20.0]}}),
                );
                f
            }),
            "the dock at (20, 20) is outside",
        ),
        (
            "a no-go area over a whole zone",
            garden({
                let mut f = two_lawns();
                f.push(feature("no_go", "beds", square(-1.0, 7.0, 11.0, 14.0)));
                f
            }),
            "zone `back` is covered",
        ),
        (
            "duplicate names",
            garden({
                let mut f = two_lawns();
                f.push(feature("no_go", "front", square(1.0, 1.0, 2.0, 2.0)));
                f
            }),
            "two features are named `front`",
        ),
        (
            "a coordinate that is not a number",
            garden(vec![feature(
                "zone",
                "a",
                json!({"type": "Polygon", "coordinates": [[[0, 0], ["x", 0], [1, 1], [0, 0]]]}),
            )]),
            "not a GeoJSON garden",
        ),
        (
            "unknown kind",
            garden(vec![feature("lawn", "a", square(0.0, 0.0, 1.0, 1.0))]),
            "unknown kind `lawn`",
        ),
        (
            "a zone without a name",
            garden(vec![
                json!({"type": "Feature", "properties": {"kind": "zone"},
                               "geometry": square(0.0, 0.0, 1.0, 1.0)}),
            ]),
            "a zone needs a `name`",
        ),
        (
            "a zone as a point",
            garden(vec![feature(
                "zone",
                "a",
                json!({"type": "Point", "coordinates": [1, 1]}),
            )]),
            "needs a Polygon, not a Point",
        ),
        (
            "bad border laps",
            garden(vec![json!({"type": "Feature",
                               "properties": {"kind": "zone", "name": "a", "border_laps": -1},
                               "geometry": square(0.0, 0.0, 1.0, 1.0)})]),
            "`border_laps` must be a whole number",
        ),
        ("no zone", garden(vec![]), "the garden has no zone"),
        (
            "not a collection",
            Garden::from_geojson(square(0.0, 0.0, 1.0, 1.0).to_string().as_bytes()),
            "FeatureCollection",
        ),
        (
            "too large",
            Garden::from_geojson(&vec![b' '; MAX_FILE_BYTES + 1]),
            "more than the",
        ),
    ];
    for (what, result, expected) in cases {
        let error = result.expect_err(what).to_string();
        assert!(
            error.contains(expected),
            "{what}: `{error}` lacks `{expected}`"
        );
    }
    // The feature's position is named too.
    let e = garden(vec![
        feature("zone", "a", square(0.0, 0.0, 1.0, 1.0)),
        feature(
            "zone",
            "b",
            json!({"type": "LineString", "coordinates": [[0, 0], [1, 1]]}),
        ),
    ])
    .unwrap_err();
    assert!(matches!(e, GardenError::Feature { index: 1, .. }), "{e}");
    // Two lawns with their path are fine.
    assert!(garden(two_lawns()).is_ok());
}
