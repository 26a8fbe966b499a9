//! The camera's ground, the simulated camera and the lawn-edge detector
//! together: a zoned garden's ground kinds, frames that are the same for
//! the same seed and stuck to the world, edges found within centimetres
//! under every light, and the classifier's error on random poses.
//!
//! Run with `--nocapture` to see the measured error rates, edge errors and
//! times; `cargo test --release -p tankerino-vision -- --ignored sweep
//! --nocapture` runs the threshold sweep the defaults were tuned by.

use std::f64::consts::PI;
use std::path::Path;
use std::time::Instant;

use geo::{Contains, Point};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use tankerino_garden::Garden;
use tankerino_map::Cell;
use tankerino_vision::{
    BlockGrid, CameraModel, Conditions, DetectorParams, EdgeDetector, EdgeKind, FrameError, Ground,
    GroundError, GroundRaster, Renderer,
};

const CAM: CameraModel = CameraModel::PI_CAMERA;

fn example(name: &str) -> Garden {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/maps/zoned")
        .join(name);
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Garden::from_geojson(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// One 10 m x 10 m zone, open on every side; a rose bed in it; a fence
/// 1 m beyond its west edge, whose shadow the low western sun throws
/// across the lawn.
fn square_garden() -> Garden {
    let text = r#"{"type": "FeatureCollection", "features": [
      {"type": "Feature", "properties": {"kind": "zone", "name": "lawn"},
       "geometry": {"type": "Polygon", "coordinates": [[[0,0],[10,0],[10,10],[0,10],[0,0]]]}},
      {"type": "Feature", "properties": {"kind": "no_go", "name": "rose bed"},
       "geometry": {"type": "Polygon", "coordinates": [[[7,7],[9,7],[9,9],[7,9],[7,7]]]}},
      {"type": "Feature", "properties": {"kind": "wall", "name": "fence"},
       "geometry": {"type": "LineString", "coordinates": [[-1,-1],[-1,11]]}}
    ]}"#;
    Garden::from_geojson(text.as_bytes()).expect("the square garden")
}

fn conditions() -> [(&'static str, Conditions); 4] {
    [
        ("noon", Conditions::noon()),
        ("low sun", Conditions::low_sun()),
        ("wet", Conditions::wet()),
        ("overcast", Conditions::overcast()),
    ]
}

#[test]
fn the_ground_of_front_back() {
    let garden = example("front_back_16x20.geojson");
    let ground = GroundRaster::from_garden(&garden, 0.05).expect("raster");
    assert_eq!(ground.at(12.0, 17.0), Ground::Water, "the pond");
    assert_eq!(ground.at(8.0, 4.0), Ground::Lawn, "the front lawn");
    assert_eq!(ground.at(8.0, 16.0), Ground::Lawn, "the back lawn");
    assert_eq!(ground.at(12.6, 10.5), Ground::Paving, "the side path");
    assert_eq!(ground.at(2.5, 6.0), Ground::Bed, "the flower bed");
    assert_eq!(ground.at(8.0, 10.5), Ground::Wall, "the house");
    assert_eq!(ground.at(3.0, 17.0), Ground::Wall, "the apple tree");
    assert_eq!(ground.at(0.01, 10.0), Ground::Wall, "the west fence");
    assert_eq!(ground.at(14.5, 13.6), Ground::Paving, "the dock's base");
    assert_eq!(
        ground.at(18.0, 4.0),
        Ground::Verge,
        "beyond the open east edge"
    );
    assert_eq!(ground.at(-3.0, -3.0), Ground::Verge, "in the margin");
    assert_eq!(ground.at(500.0, -500.0), Ground::Verge, "far outside");
    assert!(ground.is_lawn(8.0, 4.0) && !ground.is_lawn(12.0, 17.0));
    // The raster reaches the margin beyond the garden.
    let (ox, oy) = ground.origin();
    assert!(
        ox <= -4.0 && oy <= -4.0 && ox > -4.2 && oy > -4.2,
        "{ox} {oy}"
    );
    let top = oy + ground.height() as f64 * ground.resolution();
    assert!((24.0..24.2).contains(&top), "{top}");

    // Cell by cell it is what geo says of the cell's centre, away from the
    // outlines.
    let mut rng = SmallRng::seed_from_u64(3);
    let lawn = ground.lawn_map();
    let mut checked = 0;
    for _ in 0..4000 {
        let (x, y) = (rng.random_range(-3.0..19.0), rng.random_range(-3.0..23.0));
        let near_edge = |p: &geo::Polygon<f64>| {
            use geo::{Distance, Euclidean};
            Euclidean.distance(&Point::new(x, y), p.exterior()) < 0.06
        };
        let all = garden
            .zones
            .iter()
            .map(|z| &z.polygon)
            .chain(garden.no_go.iter().map(|a| &a.polygon))
            .chain(garden.obstacles.iter().map(|a| &a.polygon))
            .chain(garden.walls.iter().map(|a| &a.polygon))
            .chain(garden.passages.iter().map(|a| &a.polygon));
        if all.clone().any(near_edge) || garden.dock.is_some_and(|d| near_edge(&d.footprint())) {
            continue;
        }
        let p = Point::new(x, y);
        let in_any =
            |areas: &[tankerino_garden::Area]| areas.iter().any(|a| a.polygon.contains(&p));
        let expect = if in_any(&garden.walls) || in_any(&garden.obstacles) {
            Ground::Wall
        } else if in_any(&garden.no_go) {
            if garden
                .no_go
                .iter()
                .any(|a| a.polygon.contains(&p) && a.name.as_deref() == Some("pond"))
            {
                Ground::Water
            } else {
                Ground::Bed
            }
        } else if garden.dock.is_some_and(|d| d.footprint().contains(&p))
            || in_any(&garden.passages) && !garden.zones.iter().any(|z| z.polygon.contains(&p))
        {
            Ground::Paving
        } else if garden.zones.iter().any(|z| z.polygon.contains(&p)) {
            Ground::Lawn
        } else {
            Ground::Verge
        };
        assert_eq!(ground.at(x, y), expect, "({x}, {y})");
        let (cx, cy) = lawn.world_to_cell(x, y);
        let free = lawn.get(cx, cy) == Cell::Free;
        assert_eq!(free, expect == Ground::Lawn, "lawn map at ({x}, {y})");
        checked += 1;
    }
    assert!(checked > 3000, "{checked}");
    assert_eq!(lawn.width(), ground.width());
    assert_eq!(lawn.origin(), ground.origin());
}

#[test]
fn bad_resolutions_and_huge_rasters_are_refused() {
    let garden = example("front_back_16x20.geojson");
    for bad in [0.0, -0.05, f64::NAN, f64::INFINITY] {
        assert!(
            matches!(
                GroundRaster::from_garden(&garden, bad),
                Err(GroundError::BadResolution(_))
            ),
            "{bad}"
        );
    }
    // 24 m x 28 m at 5 mm is 27 M cells.
    assert!(matches!(
        GroundRaster::from_garden(&garden, 0.005),
        Err(GroundError::TooLarge { .. })
    ));
    assert!(matches!(
        GroundRaster::from_garden(&garden, 1e-9),
        Err(GroundError::TooLarge { .. })
    ));
    assert!(
        GroundRaster::from_garden(&garden, 0.01).is_ok(),
        "6.7 M cells"
    );
}

#[test]
fn a_frame_of_the_wrong_length_is_an_error() {
    let ground = GroundRaster::from_garden(&square_garden(), 0.05).expect("raster");
    let mut renderer = Renderer::new(CAM, 1).expect("renderer");
    let detector = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
    for len in [0, 1, CAM.frame_len() - 1, CAM.frame_len() + 3] {
        let mut frame = vec![7u8; len];
        let expected = FrameError::WrongLength {
            expected: CAM.frame_len(),
            actual: len,
        };
        assert_eq!(
            renderer.render(&ground, (5.0, 5.0, 0.0), &Conditions::noon(), &mut frame),
            Err(expected.clone())
        );
        assert!(frame.iter().all(|&b| b == 7), "left alone");
        assert_eq!(detector.classify(&frame), Err(expected.clone()));
        assert_eq!(detector.detect(&frame), Err(expected));
    }
    // Nonsense conditions and poses render something, without a panic.
    let mut frame = vec![0u8; CAM.frame_len()];
    let nonsense = Conditions {
        sun_elevation_deg: f64::NAN,
        sun_azimuth_deg: f64::INFINITY,
        wet: true,
        cloud: -3.0,
        blemish_fraction: 7.0,
    };
    renderer
        .render(
            &ground,
            (f64::NAN, 1e300, f64::NEG_INFINITY),
            &nonsense,
            &mut frame,
        )
        .expect("rendered");
    detector.detect(&frame).expect("detected");
}

#[test]
fn the_same_seed_renders_the_same_frames() {
    let ground = GroundRaster::from_garden(&square_garden(), 0.05).expect("raster");
    let pose = (3.0, 4.0, 0.7);
    let frames = |seed: u64| -> Vec<Vec<u8>> {
        let mut r = Renderer::new(CAM, seed).expect("renderer");
        (0..3)
            .map(|_| {
                let mut f = vec![0u8; CAM.frame_len()];
                r.render(&ground, pose, &Conditions::wet(), &mut f)
                    .expect("frame");
                f
            })
            .collect()
    };
    let (a, b, c) = (frames(11), frames(11), frames(12));
    assert_eq!(a, b, "same seed, same frames");
    let diff = |x: &[u8], y: &[u8]| {
        x.iter()
            .zip(y)
            .map(|(p, q)| f64::from(p.abs_diff(*q)))
            .sum::<f64>()
            / x.len() as f64
    };
    for (fa, fc) in a.iter().zip(&c) {
        assert!(diff(fa, fc) > 1.0, "another seed, other noise");
    }
    // From frame to frame at one pose only the noise and the exposure
    // change: a few levels.
    let d = diff(&a[1], &a[2]);
    assert!(d > 1.0 && d < 12.0, "{d}");
}

#[test]
fn the_texture_stays_on_the_ground() {
    // Ground points seen from two poses 20 cm apart look alike: the same
    // blades of grass, the same gravel.
    let ground = GroundRaster::from_garden(&square_garden(), 0.05).expect("raster");
    let mut renderer = Renderer::new(CAM, 5).expect("renderer");
    let render = |r: &mut Renderer, pose| {
        let mut f = vec![0u8; CAM.frame_len()];
        // Overcast: no cloud shadows drifting between the frames.
        r.render(&ground, pose, &Conditions::overcast(), &mut f)
            .expect("frame");
        f
    };
    let (p1, p2) = ((0.8, 5.0, PI), (0.6, 5.0, PI));
    let (f1, f2) = (render(&mut renderer, p1), render(&mut renderer, p2));
    let to_robot = |p: (f64, f64, f64), wx: f64, wy: f64| {
        let (s, c) = p.2.sin_cos();
        let (dx, dy) = (wx - p.0, wy - p.1);
        (c * dx + s * dy, -s * dx + c * dy)
    };
    let green = |f: &[u8], p, wx, wy| -> Option<f64> {
        let (x, y) = to_robot(p, wx, wy);
        let (u, v) = CAM.ground_to_pixel(x, y)?;
        let (u, v) = (u as usize, v as usize);
        (u < 320 && v < 240).then(|| f64::from(f[(v * 320 + u) * 3 + 1]))
    };
    let mut pairs = Vec::new();
    let mut rng = SmallRng::seed_from_u64(9);
    while pairs.len() < 400 {
        let (wx, wy) = (rng.random_range(-1.0..0.0), rng.random_range(4.6..5.4));
        if let (Some(a), Some(b)) = (green(&f1, p1, wx, wy), green(&f2, p2, wx, wy)) {
            pairs.push((a, b));
        }
    }
    let n = pairs.len() as f64;
    let (ma, mb) = (
        pairs.iter().map(|p| p.0).sum::<f64>() / n,
        pairs.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let cov = pairs.iter().map(|p| (p.0 - ma) * (p.1 - mb)).sum::<f64>();
    let (va, vb) = (
        pairs.iter().map(|p| (p.0 - ma).powi(2)).sum::<f64>(),
        pairs.iter().map(|p| (p.1 - mb).powi(2)).sum::<f64>(),
    );
    let corr = cov / (va * vb).sqrt();
    eprintln!("texture correlation between two poses: {corr:.2}");
    assert!(corr > 0.5, "{corr}");
}

#[test]
fn at_night_the_detector_says_nothing() {
    let ground = GroundRaster::from_garden(&square_garden(), 0.05).expect("raster");
    let detector = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
    let mut renderer = Renderer::new(CAM, 8).expect("renderer");
    let mut frame = vec![0u8; CAM.frame_len()];
    let night = Conditions::at_time_of_day(0.5, false);
    for _ in 0..3 {
        renderer
            .render(&ground, (1.0, 5.0, PI), &night, &mut frame)
            .expect("frame");
    }
    let grid = detector.classify(&frame).expect("classified");
    assert!(grid.blocks().iter().all(|b| !b.lit && !b.grass));
    assert!(detector.detect(&frame).expect("edges").is_empty());
    // The same place by day is an edge in every column, once the
    // exposure has come down from the night's (a few frames).
    let day = Conditions::at_time_of_day(10.0, false);
    for _ in 0..12 {
        renderer
            .render(&ground, (1.0, 5.0, PI), &day, &mut frame)
            .expect("frame");
    }
    let edges = detector.detect(&frame).expect("edges");
    assert_eq!(edges.len(), 40);
    assert!(edges
        .as_slice()
        .iter()
        .all(|o| o.edge_kind() == Some(EdgeKind::Edge)));
}

/// The true range along bearing `bearing` to a straight edge `distance`
/// ahead of the wheel axle's centre, square to the heading.
fn true_range(distance: f64, bearing: f64) -> f64 {
    distance / bearing.cos()
}

#[test]
fn edges_are_found_within_five_centimetres() {
    let ground = GroundRaster::from_garden(&square_garden(), 0.05).expect("raster");
    let detector = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
    // Each 1.0 m from an open edge, facing it: west (into the low sun and
    // the fence's shadow), south, north, east; and nearer and farther, where
    // the edge falls inside a block.
    let poses = [
        ((1.0, 5.0, PI), 1.0),
        ((5.0, 1.0, -PI / 2.0), 1.0),
        ((4.0, 9.0, PI / 2.0), 1.0),
        ((9.0, 3.0, 0.0), 1.0),
        ((0.62, 3.0, PI), 0.62),
        ((6.0, 1.32, -PI / 2.0), 1.32),
        ((8.9, 6.0, 0.0), 1.1),
    ];
    let mut worst: f64 = 0.0;
    for (name, conditions) in conditions() {
        let mut renderer = Renderer::new(CAM, 21).expect("renderer");
        let mut frame = vec![0u8; CAM.frame_len()];
        for (pose, distance) in poses {
            // Two frames: the exposure settles on the first.
            for _ in 0..2 {
                renderer
                    .render(&ground, pose, &conditions, &mut frame)
                    .expect("frame");
            }
            let edges = detector.detect(&frame).expect("edges");
            let centre = &edges.as_slice()[16..24];
            let errors: Vec<f64> = centre
                .iter()
                .map(|o| {
                    assert_eq!(
                        o.edge_kind(),
                        Some(EdgeKind::Edge),
                        "{name} {pose:?}: {o:?}"
                    );
                    f64::from(o.range_m) - true_range(distance, f64::from(o.bearing_rad))
                })
                .collect();
            let max = errors.iter().fold(0.0f64, |m, e| m.max(e.abs()));
            let mean = errors.iter().sum::<f64>() / errors.len() as f64;
            eprintln!(
                "{name:>9} {pose:?}: centre edge error mean {:+.1} cm, worst {:.1} cm, \
                 confidence {:.2}",
                mean * 100.0,
                max * 100.0,
                centre.iter().map(|o| o.confidence).sum::<f32>() / centre.len() as f32
            );
            assert!(max < 0.05, "{name} {pose:?}: {errors:?}");
            worst = worst.max(max);
        }
    }
    eprintln!("worst centre-column edge error: {:.1} cm", worst * 100.0);
}

#[test]
fn in_the_middle_of_the_lawn_every_column_sees_lawn_beyond() {
    let ground = GroundRaster::from_garden(&square_garden(), 0.05).expect("raster");
    let detector = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
    for (name, conditions) in conditions() {
        let mut renderer = Renderer::new(CAM, 33).expect("renderer");
        let mut frame = vec![0u8; CAM.frame_len()];
        for pose in [
            (4.0, 4.0, -3.0 * PI / 4.0),
            (5.0, 5.0, PI / 4.0),
            (5.0, 3.0, PI),
        ] {
            for _ in 0..2 {
                renderer
                    .render(&ground, pose, &conditions, &mut frame)
                    .expect("frame");
            }
            let edges = detector.detect(&frame).expect("edges");
            assert_eq!(edges.len(), 40);
            let wrong: Vec<usize> = edges
                .as_slice()
                .iter()
                .enumerate()
                .filter(|(_, o)| o.edge_kind() != Some(EdgeKind::LawnBeyond))
                .map(|(i, _)| i)
                .collect();
            eprintln!("{name:>9} {pose:?}: columns not lawn-beyond {wrong:?}");
            assert!(wrong.len() <= 2, "{name} {pose:?}: {wrong:?}");
            for o in edges.as_slice() {
                if o.edge_kind() == Some(EdgeKind::LawnBeyond) {
                    assert!(o.range_m > 1.5, "{o:?}");
                }
            }
        }
    }
}

/// A pose and the frame rendered from it.
type PosedFrame = ((f64, f64, f64), Vec<u8>);

/// Random poses on the ground the mower may be on (lawn or the side
/// path), and a frame of each.
fn random_frames(
    garden: &Garden,
    ground: &GroundRaster,
    conditions: &Conditions,
    seed: u64,
    count: usize,
) -> (Vec<PosedFrame>, f64) {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut renderer = Renderer::new(CAM, seed).expect("renderer");
    let ((x0, y0), (x1, y1)) = garden.bounds();
    let mut frames = Vec::new();
    let mut spent = 0.0;
    while frames.len() < count {
        let (x, y) = (rng.random_range(x0..x1), rng.random_range(y0..y1));
        if !matches!(ground.at(x, y), Ground::Lawn | Ground::Paving) {
            continue;
        }
        let pose = (x, y, rng.random_range(-PI..PI));
        let mut frame = vec![0u8; CAM.frame_len()];
        let t = Instant::now();
        renderer
            .render(ground, pose, conditions, &mut frame)
            .expect("frame");
        spent += t.elapsed().as_secs_f64();
        frames.push((pose, frame));
    }
    (frames, spent / count as f64)
}

#[test]
fn blocks_are_classified_with_under_six_percent_error() {
    let garden = example("front_back_16x20.geojson");
    let ground = GroundRaster::from_garden(&garden, 0.05).expect("raster");
    let detector = EdgeDetector::new(CAM, DetectorParams::default()).expect("detector");
    for (i, (name, conditions)) in conditions().into_iter().enumerate() {
        let (frames, render_s) = random_frames(&garden, &ground, &conditions, 100 + i as u64, 30);
        let (mut wrong, mut blocks, mut lawn) = (0.0, 0usize, 0usize);
        let t = Instant::now();
        for (pose, frame) in &frames {
            let truth = BlockGrid::truth(&CAM, 8, &ground, *pose);
            let grid = detector.classify(frame).expect("classified");
            detector.detect(frame).expect("detected");
            let n = grid.blocks().len();
            wrong += grid.error_rate(&truth).expect("same shape") * n as f64;
            blocks += n;
            lawn += truth.blocks().iter().filter(|b| b.grass).count();
        }
        let per_frame = t.elapsed().as_secs_f64() / frames.len() as f64;
        let rate = wrong / blocks as f64;
        eprintln!(
            "{name:>9}: block error {:.2} % over {blocks} blocks ({:.0} % lawn); \
             render {:.2} ms, truth + classify + detect {:.2} ms a frame",
            rate * 100.0,
            lawn as f64 / blocks as f64 * 100.0,
            render_s * 1e3,
            per_frame * 1e3
        );
        assert!(rate < 0.06, "{name}: {rate}");
    }
}

#[test]
#[ignore = "a tuning tool: the detector's thresholds swept over rendered frames (run in release)"]
fn sweep() {
    let garden = example("front_back_16x20.geojson");
    let ground = GroundRaster::from_garden(&garden, 0.05).expect("raster");
    let mut sets = Vec::new();
    for (i, (_, conditions)) in conditions().into_iter().enumerate() {
        let (frames, _) = random_frames(&garden, &ground, &conditions, 500 + i as u64, 40);
        let truths: Vec<BlockGrid> = frames
            .iter()
            .map(|(pose, _)| BlockGrid::truth(&CAM, 8, &ground, *pose))
            .collect();
        sets.push((frames, truths));
    }
    let rate = |params: DetectorParams| -> Vec<f64> {
        let detector = EdgeDetector::new(CAM, params).expect("detector");
        sets.iter()
            .map(|(frames, truths)| {
                frames
                    .iter()
                    .zip(truths)
                    .map(|((_, f), t)| {
                        detector
                            .classify(f)
                            .expect("frame")
                            .error_rate(t)
                            .expect("shape")
                    })
                    .sum::<f64>()
                    / frames.len() as f64
            })
            .collect()
    };
    let default = DetectorParams::default();
    let mut results = Vec::new();
    for exg in [0.04, 0.06, 0.08, 0.10, 0.12, 0.15, 0.18, 0.22, 0.27] {
        for texture in [0.0, 0.03, 0.06, 0.09, 0.12] {
            for fraction in [0.35, 0.45, 0.5, 0.55, 0.65] {
                let params = DetectorParams {
                    min_pixel_exg: exg,
                    min_texture: texture,
                    min_green_fraction: fraction,
                    ..default
                };
                let rates = rate(params);
                let worst = rates.iter().copied().fold(0.0, f64::max);
                results.push((worst, rates, params));
            }
        }
    }
    results.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (worst, rates, p) in results.iter().take(300) {
        eprintln!(
            "exg {:.2} texture {:.2} fraction {:.2}: worst {:.2} % ({})",
            p.min_pixel_exg,
            p.min_texture,
            p.min_green_fraction,
            worst * 100.0,
            rates
                .iter()
                .map(|r| format!("{:.2}", r * 100.0))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
    let rates = rate(default);
    eprintln!(
        "default: {}",
        rates
            .iter()
            .map(|r| format!("{:.2}", r * 100.0))
            .collect::<Vec<_>>()
            .join(" ")
    );
}
