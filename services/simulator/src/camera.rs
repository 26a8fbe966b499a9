//! The robot's forward-and-down camera, simulated: what it sees of an
//! owner's garden from the true pose, rendered by `tankerino-vision`
//! ([`Renderer`]) under the light of the mission's time of day (the sun's
//! height and direction, the grass wet under rain and in the morning's
//! dew), at [`FRAME_PERIOD_MS`]. Sans-IO: the shell says when and where,
//! and hands it the buffer to render into (an iceoryx2 sample's memory).

use tankerino_garden::Garden;
use tankerino_vision::{CameraModel, Conditions, GroundRaster, Renderer};

/// How often the camera takes a frame, simulated ms (4 a second: at the
/// mower's 0.3 m/s, one every 7.5 cm).
pub const FRAME_PERIOD_MS: u64 = 250;
/// Cell size of the ground the camera sees, metres.
pub const GROUND_RESOLUTION_M: f64 = 0.025;
/// Before this hour the grass is wet with dew.
const DEW_UNTIL_HOUR: f64 = 9.0;

/// The light at `sim_ms` of a mission that started at `start_hour` (0 to
/// 24): the sun of that hour, the grass wet while it rains or before the
/// dew dried.
pub fn light_at(start_hour: f64, sim_ms: u64, raining: bool) -> Conditions {
    let hour = (start_hour + sim_ms as f64 / 3_600_000.0).rem_euclid(24.0);
    Conditions::at_time_of_day(hour, raining || hour < DEW_UNTIL_HOUR)
}

/// Why the camera could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum CameraSimError {
    /// The garden's ground could not be rasterised.
    #[error("the camera's ground: {0}")]
    Ground(#[from] tankerino_vision::GroundError),
    /// The camera's geometry is unusable.
    #[error("the camera: {0}")]
    Camera(#[from] tankerino_vision::CameraError),
}

/// The simulated camera.
pub struct SimCamera {
    ground: GroundRaster,
    renderer: Renderer,
    /// The hour of the day at simulated time 0.
    start_hour: f64,
    next_ms: u64,
    seq: u64,
}

impl SimCamera {
    /// The camera over `garden`, the mission starting at `start_hour`
    /// (0 to 24), its noise seeded with `seed`.
    pub fn new(garden: &Garden, start_hour: f64, seed: u64) -> Result<Self, CameraSimError> {
        Ok(Self {
            ground: GroundRaster::from_garden(garden, GROUND_RESOLUTION_M)?,
            renderer: Renderer::new(CameraModel::PI_CAMERA, seed)?,
            start_hour,
            next_ms: 0,
            seq: 0,
        })
    }

    /// The camera's geometry.
    pub fn model(&self) -> &CameraModel {
        self.renderer.camera()
    }

    /// Whether a frame is due at `sim_ms`; if so, the next one is due a
    /// period later, and this is frame number [`SimCamera::seq`].
    pub fn due(&mut self, sim_ms: u64) -> bool {
        if sim_ms < self.next_ms {
            return false;
        }
        self.next_ms = sim_ms + FRAME_PERIOD_MS;
        self.seq += 1;
        true
    }

    /// The number of the last frame taken.
    pub fn seq(&self) -> u64 {
        self.seq
    }

    /// The light at `sim_ms` ([`light_at`] of the mission's start hour).
    pub fn light(&self, sim_ms: u64, raining: bool) -> Conditions {
        light_at(self.start_hour, sim_ms, raining)
    }

    /// Renders what the camera sees from the true `pose` under `light`
    /// into `out`, [`CameraModel::frame_len`] bytes of RGB24 (a buffer of
    /// another length is left alone).
    pub fn render(&mut self, pose: (f64, f64, f64), light: &Conditions, out: &mut [u8]) {
        if let Err(e) = self.renderer.render(&self.ground, pose, light, out) {
            tracing::warn!("camera frame not rendered: {e}");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GARDEN: &str = r#"{"type": "FeatureCollection", "features": [
      {"type": "Feature", "properties": {"kind": "zone", "name": "lawn"},
       "geometry": {"type": "Polygon", "coordinates": [[[0,0],[6,0],[6,4],[0,4],[0,0]]]}}
    ]}"#;

    #[test]
    fn takes_a_frame_each_period_and_wets_the_grass_in_the_morning_and_the_rain() {
        let g = Garden::from_geojson(GARDEN.as_bytes()).unwrap();
        let mut cam = SimCamera::new(&g, 8.0, 1).unwrap();
        assert!(cam.due(0) && !cam.due(240) && cam.due(250) && cam.due(510));
        assert_eq!(cam.seq(), 3);
        assert!(cam.light(0, false).wet);
        // Two hours on: dry, unless it rains.
        assert!(!cam.light(7_200_000, false).wet && cam.light(7_200_000, true).wet);
        let mut frame = vec![0u8; cam.model().frame_len()];
        cam.render((3.0, 2.0, 0.0), &cam.light(7_200_000, false), &mut frame);
        // The lower half of the picture is lawn: green above red and blue.
        let h = cam.model().height as usize;
        let w = cam.model().width as usize;
        let (mut g_sum, mut r_sum) = (0u64, 0u64);
        for px in frame[(h / 2) * w * 3..].chunks(3) {
            r_sum += u64::from(px[0]);
            g_sum += u64::from(px[1]);
        }
        assert!(g_sum > r_sum, "green {g_sum} red {r_sum}");
    }
}
