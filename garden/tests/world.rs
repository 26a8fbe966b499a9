//! A garden's world: only solids are solid on its grid, which reaches
//! beyond what the lidar sees, and the ground under the mower's disk is
//! told exactly at the garden's edges.

use std::path::Path;

use tankerino_garden::{Garden, GroundCheck, UnderDisk, GROUND_TOLERANCE_M, WORLD_MARGIN_M};
use tankerino_map::Cell;

fn example(name: &str) -> Garden {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/maps/zoned")
        .join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Garden::from_geojson(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn only_solids_are_solid_on_the_world_map() {
    let g = example("allotment_14x10.geojson");
    let map = g.world_map();
    let at = |x: f64, y: f64| {
        let (cx, cy) = map.world_to_cell(x, y);
        map.get(cx, cy)
    };
    // The shed, the north wall and the dock are solid.
    assert_eq!(at(12.0, 8.0), Cell::Occupied);
    assert_eq!(at(7.0, 10.0), Cell::Occupied);
    assert_eq!(at(0.6, 5.0), Cell::Occupied);
    // The lawn, a bed (no-go, open) and the ground beyond the open east
    // and south edges are free.
    for (x, y) in [(7.0, 5.0), (3.5, 3.0), (14.5, 5.0), (7.0, -1.0)] {
        assert_eq!(at(x, y), Cell::Free, "({x}, {y})");
    }
    // The grid reaches the margin beyond every feature (the wall's
    // thickness included).
    let (ox, oy) = map.origin();
    let (w, h) = map.size_m();
    assert!(ox <= -WORLD_MARGIN_M && oy <= -WORLD_MARGIN_M, "{ox} {oy}");
    assert!(ox + w >= 14.0 + WORLD_MARGIN_M && oy + h >= 10.05 + WORLD_MARGIN_M);
    assert!(ox + w < 14.0 + WORLD_MARGIN_M + 0.3, "not much more");
    // Nothing else is solid: the cells whose centres lie on the shed's
    // 2.5 x 3.5 m, on the wall's 14 m by 0.10 m and on the dock.
    let solid = map.cells().iter().filter(|&&c| c != Cell::Free).count();
    let (shed, wall, dock) = (51 * 71, 281 * 3, 9 * 7);
    assert!(solid <= shed + wall + dock, "{solid}");
    assert!(solid >= 50 * 70 + 280 * 2 + 8 * 6, "{solid}");
    // The shed's faces are where they are drawn: the lane beside its west
    // face (x = 11) is free up to it.
    assert_eq!(at(10.97, 8.0), Cell::Free);
    assert_eq!(at(11.03, 8.0), Cell::Occupied);
}

#[test]
fn the_disk_is_told_over_no_go_off_limits_and_outside_zones() {
    let g = example("front_back_16x20.geojson");
    let check = GroundCheck::new(&g);
    let r = 0.125;
    let clear = UnderDisk::default();
    // Well inside the front lawn.
    assert_eq!(check.under(8.0, 3.0, r), clear);
    // Touching the flower bed (x 1..4, y 5..7) from below, exactly half a
    // cut away, or a centimetre into it: within the tolerance; three
    // centimetres in: over it.
    assert_eq!(check.under(2.0, 5.0 - r, r), clear);
    assert_eq!(check.under(2.0, 5.0 - r + 0.01, r), clear);
    let over = check.under(2.0, 5.0 - r + 0.03, r);
    assert!(
        over.over_no_go && over.outside_zones && !over.off_limits,
        "{over:?}"
    );
    // On the side path: drivable, not lawn.
    let path = check.under(12.6, 10.0, r);
    assert!(
        !path.off_limits && path.outside_zones && !path.over_no_go,
        "{path:?}"
    );
    // Where the path meets the front lawn the union has no edge.
    assert!(!check.under(12.6, 8.0, r).off_limits);
    // Off the garden to the east, or reaching past its south edge.
    assert!(check.under(17.0, 3.0, r).off_limits);
    let edge = check.under(8.0, r - 1.5 * GROUND_TOLERANCE_M, r);
    assert!(edge.off_limits && edge.outside_zones, "{edge:?}");
    assert!(!check.under(8.0, r, r).off_limits);
}

/// A path between two lawns, with a tree in one and a fence by the other:
/// the boolean operations put the pieces a few nanometres apart, and the
/// path still joins them, with no seam where the mower is off limits.
#[test]
fn a_path_joins_two_lawns_without_a_seam() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/gardens/two_lawns.geojson");
    let g = Garden::from_geojson(&std::fs::read(path).unwrap()).unwrap_or_else(|e| panic!("{e}"));
    let check = GroundCheck::new(&g);
    for x in [4.0, 4.5, 5.0] {
        let under = check.under(x, 1.5, 0.125);
        assert!(!under.off_limits && !under.over_no_go, "{x}: {under:?}");
    }
    assert!(check.under(4.0, 1.5, 0.125).outside_zones);
    assert!(!check.under(3.5, 1.5, 0.125).outside_zones);
}
