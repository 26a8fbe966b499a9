//! Development probe: the 300 m x 200 m lawn with 60 trees, planned once.
use std::time::Instant;
use tankerino_coverage::{default_start, planner_by_name};
use tankerino_map::{Cell, GridMap};

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "swath".into());
    let (w, h, res) = (3000usize, 2000usize, 0.1);
    let mut map = GridMap::new(w, h, res, (0.0, 0.0), Cell::Free);
    let mut seed = 0x1234_5678_9abc_def0u64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..60 {
        let (cx, cy, r) = (
            5.0 + next() * 290.0,
            5.0 + next() * 190.0,
            0.3 + next() * 0.7,
        );
        let (x0, x1) = (((cx - r) / res) as usize, ((cx + r) / res) as usize + 1);
        let (y0, y1) = (((cy - r) / res) as usize, ((cy + r) / res) as usize + 1);
        for y in y0..y1.min(h) {
            for x in x0..x1.min(w) {
                let (px, py) = ((x as f64 + 0.5) * res, (y as f64 + 0.5) * res);
                if (px - cx).hypot(py - cy) < r {
                    map.set(x, y, Cell::Occupied);
                }
            }
        }
    }
    let start = default_start(&map, 0.25).unwrap();
    let p = planner_by_name(&name).unwrap();
    let t = Instant::now();
    let path = p.plan(&map, start, 0.25).unwrap();
    let ms = t.elapsed().as_secs_f64() * 1000.0;
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let hwm = status
        .lines()
        .find(|l| l.starts_with("VmHWM"))
        .unwrap_or("");
    println!(
        "{name}: {} points, {:.0} m, {ms:.0} ms, {hwm}",
        path.len(),
        tankerino_coverage::metrics::path_length(&path)
    );
}
