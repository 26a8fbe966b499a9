//! The zoned planner on the example gardens of `shared/maps/zoned`: the
//! zones mowed as asked, the blade on only inside a zone, the mower only
//! on zones and passages.

use std::path::Path;

use geo::{Distance, Euclidean, Intersects, Point};
use tankerino_coverage::zoned::{plan_zoned, ZonedError};
use tankerino_garden::Garden;

const CUT: f64 = 0.25;

fn example_text(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/maps/zoned")
        .join(name);
    std::fs::read_to_string(&path).unwrap()
}

fn example(name: &str) -> Garden {
    Garden::from_geojson(example_text(name).as_bytes()).unwrap()
}

#[test]
fn every_zone_is_mowed_with_the_blade_on_only_inside_zones() {
    // The allotment also with one border lap: its interior, inset round
    // the mitred beds, is an outline on which the swath planner's shortest
    // angle leaves lawn uncut.
    let one_lap =
        example_text("allotment_14x10.geojson").replace("\"border_laps\": 2", "\"border_laps\": 1");
    let gardens = [
        (
            "allotment_14x10.geojson",
            example("allotment_14x10.geojson"),
        ),
        (
            "allotment, one lap",
            Garden::from_geojson(one_lap.as_bytes()).unwrap(),
        ),
        (
            "front_back_16x20.geojson",
            example("front_back_16x20.geojson"),
        ),
    ];
    for (name, garden) in gardens {
        let plan = plan_zoned(&garden, &[], CUT, None).unwrap();
        assert_eq!(plan.zones.len(), garden.zones.len(), "{name}");
        for z in &plan.zones {
            assert!(
                z.coverage_pct >= 99.5,
                "{name} {}: {}",
                z.name,
                z.coverage_pct
            );
            assert!(
                z.edge_coverage_pct >= 99.5,
                "{name} {}: {}",
                z.name,
                z.edge_coverage_pct
            );
        }
        let start = garden.start_point().unwrap();
        assert_eq!((plan.path[0].x, plan.path[0].y), start, "{name}");
        let drivable = garden.drivable();
        let exclusions = garden.exclusions();
        for w in plan.path.windows(2) {
            // Points along each segment, every 5 cm.
            let (a, b) = (w[0], w[1]);
            let n = ((b.x - a.x).hypot(b.y - a.y) / 0.05).ceil().max(1.0) as usize;
            for k in 0..=n {
                let t = k as f64 / n as f64;
                let p = Point::new(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t);
                assert!(drivable.intersects(&p), "{name}: {p:?} off the ground");
                // The disk keeps out of no-go areas and solids, within the
                // 2 cm the garden benchmark (zoned_eval.py) allows.
                let d = Euclidean.distance(&p, &exclusions);
                assert!(
                    d >= CUT / 2.0 - 0.02,
                    "{name}: {p:?} is {d:.3} m from an exclusion"
                );
                if a.blade {
                    assert!(
                        garden.zones.iter().any(|z| z.polygon.intersects(&p)),
                        "{name}: blade on at {p:?}, outside every zone"
                    );
                }
            }
        }
        // Each point says the zone it is cut in or on the way to: the
        // blade turns in that zone only, the zones in the plan's order.
        assert_eq!(plan.zone_of.len(), plan.path.len(), "{name}");
        for (p, z) in plan.path.iter().zip(&plan.zone_of) {
            if p.blade {
                let zone = &garden.zones[z.expect("a cutting point has its zone")];
                assert!(
                    zone.polygon.intersects(&Point::new(p.x, p.y)),
                    "{name}: {p:?} cut in {} is not in it",
                    zone.name
                );
            }
        }
        let mut order: Vec<usize> = plan.zone_of.iter().flatten().copied().collect();
        order.dedup();
        let names: Vec<&str> = order
            .iter()
            .map(|&i| garden.zones[i].name.as_str())
            .collect();
        let planned: Vec<&str> = plan.zones.iter().map(|z| z.name.as_str()).collect();
        assert_eq!(names, planned, "{name}");
    }
}

#[test]
fn the_owner_chooses_the_zones_and_their_order() {
    let garden = example("front_back_16x20.geojson");
    let plan = plan_zoned(&garden, &["back".to_string()], CUT, None).unwrap();
    let names: Vec<&str> = plan.zones.iter().map(|z| z.name.as_str()).collect();
    assert_eq!(names, ["back"]);
    // The mower drives from the front, through the side path, blade off.
    let back = garden.zone("back").unwrap();
    let first_cut = plan.path.iter().position(|p| p.blade).unwrap();
    let p = plan.path[first_cut];
    assert!(back.polygon.intersects(&Point::new(p.x, p.y)));
    assert!(plan.path[..first_cut].iter().all(|p| !p.blade));
    let both = plan_zoned(&garden, &["back".into(), "front".into()], CUT, None).unwrap();
    let names: Vec<&str> = both.zones.iter().map(|z| z.name.as_str()).collect();
    assert_eq!(names, ["back", "front"]);
    assert!(matches!(
        plan_zoned(&garden, &["side".into()], CUT, None),
        Err(ZonedError::UnknownZone(z)) if z == "side"
    ));
}
