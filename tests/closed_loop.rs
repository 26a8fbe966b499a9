//! A realistic-noise mission in one process (the simulated robot, the
//! firmware controller, the real localizer, mapper layers and mission
//! executor; see `bench/localization/harness.rs`), checked against ground
//! truth: the mower stays on the lawn and the estimate stays close.

#[path = "../bench/localization/harness.rs"]
mod harness;

use tankerino_simulator::noise::NoiseModel;

fn setup(localizer: &str, minutes: f64) -> harness::Setup {
    harness::Setup {
        map: tankerino_map::builtin_garden(),
        garden: None,
        noise: NoiseModel::REALISTIC,
        seed: 7,
        localizer: localizer.into(),
        planner: tankerino_coverage::DEFAULT_PLANNER.into(),
        max_sim_s: minutes * 60.0,
        cut_width: tankerino_config::CUT_WIDTH_M,
        guard: false,
        gnss: false,
        camera: false,
        kidnap: None,
    }
}

#[test]
fn the_particle_filter_keeps_the_mower_on_the_lawn() {
    let o = harness::run(&setup("mcl", 4.0));
    assert!(o.commands > 50, "the mission moved: {o:?}");
    assert!(o.coverage_pct > 10.0, "{o:?}");
    assert_eq!(o.outside_cells, 0, "{o:?}");
    assert!(o.rms_m < 0.10, "rms {}", o.rms_m);
    assert!(o.max_m < 0.25, "max {}", o.max_m);
    assert!(o.max_heading_rad < 0.1, "heading {}", o.max_heading_rad);
}

#[test]
fn with_an_rtk_receiver_fitted_its_fixes_reach_the_filter() {
    let o = harness::run(&harness::Setup {
        gnss: true,
        ..setup("mcl", 4.0)
    });
    // 5 fixes a second for 4 minutes, less the dropouts near obstacles;
    // every sentence the simulated receiver wrote was read back.
    assert!(o.gnss_fixes > 800, "{o:?}");
    assert_eq!(o.gnss_refused, 0, "{o:?}");
    assert_eq!(o.outside_cells, 0, "{o:?}");
    assert!(o.rms_m < 0.10, "rms {}", o.rms_m);
    assert!(o.max_m < 0.25, "max {}", o.max_m);
}

/// A kidnapping: the mower, mowing an owner's garden with open edges on
/// its camera's lawn edges, is lifted, carried 4 m away and set down
/// facing elsewhere. The lift sensor says it was off the ground; the
/// localizer searches the whole lawn, the mission turns on the spot with
/// the blade off until the pose is sure again, and mows on, never blind.
#[test]
fn a_kidnapped_mower_is_found_again_and_never_mows_blind() {
    let garden =
        tankerino_config::read_garden(&common_shared().join("maps/zoned/allotment_14x10.geojson"))
            .expect("the shared garden");
    let o = harness::run(&harness::Setup {
        map: garden.world_map(),
        garden: Some(std::sync::Arc::new(garden)),
        camera: true,
        // On a garden the planner service always runs the safety rule.
        guard: true,
        seed: 2,
        kidnap: Some(harness::Kidnap {
            at_s: 120.0,
            lift_s: 3.0,
            pose: (8.5, 6.5, 2.5),
        }),
        ..setup("mcl", 6.0)
    });
    let found = o.found_after_s.expect("found again: {o:?}");
    // A few looks round on the spot, at most a minute.
    assert!(found < 60.0, "{o:?}");
    assert!(o.found_error_m.unwrap() < 0.15, "{o:?}");
    assert_eq!(o.blind_mowing_m, 0.0, "{o:?}");
    assert_eq!(o.collisions, 0, "{o:?}");
    // It mowed on after it was found.
    assert!(o.commands > 100, "{o:?}");
}

fn common_shared() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared")
}
