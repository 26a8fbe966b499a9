//! The garden's datum: where its frame's origin lies on the Earth, and the
//! local tangent plane that turns latitude and longitude into metres east
//! and north of it (REP 103: x east, y north).
//!
//! The plane uses the WGS 84 ellipsoid's radii of curvature at the datum:
//! north = (lat - lat0) M, east = (lon - lon0) N cos(lat0). Over 500 m the
//! error of that first-order map stays under a centimetre; a garden is
//! far smaller.

/// WGS 84 semi-major axis, metres.
const A_M: f64 = 6_378_137.0;
/// WGS 84 first eccentricity squared.
const E2: f64 = 6.694_379_990_141_3e-3;

/// A datum: the latitude and longitude, degrees (WGS 84), of the garden's
/// origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Datum {
    lat0_deg: f64,
    lon0_deg: f64,
    /// Metres per radian of latitude (the meridian radius M).
    m_per_rad_lat: f64,
    /// Metres per radian of longitude (N cos lat0).
    m_per_rad_lon: f64,
}

impl Datum {
    /// The datum at `lat0_deg`, `lon0_deg`; `None` unless the latitude is
    /// within +-85 degrees and both are finite.
    pub fn new(lat0_deg: f64, lon0_deg: f64) -> Option<Self> {
        if !(lat0_deg.is_finite() && lon0_deg.is_finite() && lat0_deg.abs() <= 85.0) {
            return None;
        }
        let phi = lat0_deg.to_radians();
        let w = 1.0 - E2 * phi.sin().powi(2);
        let n = A_M / w.sqrt();
        let m = A_M * (1.0 - E2) / w.powf(1.5);
        Some(Self {
            lat0_deg,
            lon0_deg,
            m_per_rad_lat: m,
            m_per_rad_lon: n * phi.cos(),
        })
    }

    /// Latitude of the origin, degrees.
    pub fn lat0_deg(&self) -> f64 {
        self.lat0_deg
    }

    /// Longitude of the origin, degrees.
    pub fn lon0_deg(&self) -> f64 {
        self.lon0_deg
    }

    /// Metres east and north of the origin of the point at `lat_deg`,
    /// `lon_deg` (longitude differences wrapped to +-180 degrees).
    pub fn to_local(&self, lat_deg: f64, lon_deg: f64) -> (f64, f64) {
        let mut dlon = lon_deg - self.lon0_deg;
        dlon -= 360.0 * (dlon / 360.0).round();
        (
            dlon.to_radians() * self.m_per_rad_lon,
            (lat_deg - self.lat0_deg).to_radians() * self.m_per_rad_lat,
        )
    }

    /// Latitude and longitude, degrees, of the point `east_m`, `north_m`
    /// from the origin: the inverse of [`Datum::to_local`].
    pub fn to_geodetic(&self, east_m: f64, north_m: f64) -> (f64, f64) {
        (
            self.lat0_deg + (north_m / self.m_per_rad_lat).to_degrees(),
            self.lon0_deg + (east_m / self.m_per_rad_lon).to_degrees(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metres_of_a_degree_match_the_ellipsoid() {
        // At 48 degrees north: a degree of latitude is 111.2 km, of
        // longitude 74.6 km (WGS 84 tables).
        let d = Datum::new(48.0, 11.0).unwrap();
        let (_, north) = d.to_local(48.001, 11.0);
        assert!((north - 111.2).abs() < 0.1, "{north}");
        let (east, _) = d.to_local(48.0, 11.001);
        assert!((east - 74.6).abs() < 0.1, "{east}");
    }

    #[test]
    fn local_and_geodetic_are_inverse() {
        let d = Datum::new(-33.86, 151.21).unwrap();
        for &(e, n) in &[(0.0, 0.0), (12.345, -6.789), (-250.0, 400.0)] {
            let (lat, lon) = d.to_geodetic(e, n);
            let (e2, n2) = d.to_local(lat, lon);
            assert!((e - e2).abs() < 1e-6 && (n - n2).abs() < 1e-6);
        }
        // Across the antimeridian the longitude difference wraps.
        let far = Datum::new(0.0, 179.9999).unwrap();
        let (east, _) = far.to_local(0.0, -179.9999);
        assert!((east - 22.26).abs() < 0.01, "{east}");
    }

    #[test]
    fn bad_datums_are_refused() {
        assert!(Datum::new(f64::NAN, 0.0).is_none());
        assert!(Datum::new(89.0, 0.0).is_none());
        assert!(Datum::new(0.0, f64::INFINITY).is_none());
    }
}
