//! The learner's cheap sensors: a planar lidar and an egocentric camera of the track surface,
//! both read from the track's distance raster ([`super::track::Raster`]) and written straight
//! into the caller's buffer (no allocation).
//!
//! **Lidar.** `beams` rays from the car's centre over an arc of `fov` radians centred on the
//! heading (the first beam at `+fov/2`, left, the last at `−fov/2`), each returning the distance
//! (m) to the track boundary, capped at `range`. Rays are sphere-traced: from a point on the
//! track the raster holds (a close under-estimate of) the distance to the nearer boundary, so the
//! ray can advance by that much without crossing it; a ray stops when the value falls below 2 cm
//! (resolution: the 5 cm raster, about ±3 cm), after at most 64 steps, or at `range`.
//!
//! **Camera.** A `size × size` top-down view of a square `depth` metres long ahead of the car
//! (from `CAMERA_NEAR` in front of the centre of gravity) and `depth` metres wide, centred on the
//! heading: pixel `(r, c)` (row-major, row 0 farthest, column 0 leftmost) is 1 where the track
//! surface is and 0 off it: ALVINN's road image in its simplest form.
//!
//! **Cones** (`obstacles=`): [`lidar_cones`] shortens each beam to its first intersection with a
//! cone's circle (exact ray–circle intersection), [`camera_cones`] sets the pixels whose centre
//! lies inside a cone to 0 (off-road).

use super::track::Raster;
use super::Obstacle;

/// Smallest step of a lidar ray (m), so a ray grazing a boundary still advances.
const MIN_STEP: f32 = 0.01;
/// A ray has hit when the raster value is below this (m).
const HIT: f32 = 0.02;
/// Most sphere-tracing steps per ray.
const MAX_STEPS: usize = 64;
/// Distance from the centre of gravity to the camera's near edge (m).
pub const CAMERA_NEAR: f64 = 0.2;

/// One lidar ray from `(x, y)` in direction `angle` (rad): the distance to the boundary, ≤ `range`.
#[inline]
pub fn ray(raster: &Raster, x: f64, y: f64, angle: f64, range: f32) -> f32 {
    let (dy, dx) = angle.sin_cos();
    let mut t = 0.0f32;
    for _ in 0..MAX_STEPS {
        let d = raster.at(x + t as f64 * dx, y + t as f64 * dy);
        if d < HIT {
            return t.min(range);
        }
        t += d.max(MIN_STEP);
        if t >= range {
            return range;
        }
    }
    t.min(range)
}

/// Fill `out` (one value per beam) with a lidar scan from pose `(x, y, yaw)`.
pub fn lidar(raster: &Raster, x: f64, y: f64, yaw: f64, fov: f64, range: f32, out: &mut [f32]) {
    let n = out.len();
    let step = if n > 1 { fov / (n - 1) as f64 } else { 0.0 };
    let first = if n > 1 { yaw + fov / 2.0 } else { yaw };
    for (k, o) in out.iter_mut().enumerate() {
        *o = ray(raster, x, y, first - k as f64 * step, range);
    }
}

/// Fill `out` (`size × size`, row-major) with the camera image from pose `(x, y, yaw)`.
/// Steps through the raster in grid units, one add per pixel and axis.
pub fn camera(raster: &Raster, x: f64, y: f64, yaw: f64, depth: f64, size: usize, out: &mut [f32]) {
    let (s, c) = yaw.sin_cos();
    let px = depth / size as f64;
    let k = raster.inv_cell();
    let (gx0, gy0) = raster.to_grid(x, y);
    // One pixel to the right (−left), in grid units.
    let (sx, sy) = (px * s * k, -px * c * k);
    let left0 = depth / 2.0 - 0.5 * px;
    for r in 0..size {
        let fwd = CAMERA_NEAR + (size - 1 - r) as f64 * px + 0.5 * px;
        let (mut gx, mut gy) = (gx0 + (fwd * c - left0 * s) * k, gy0 + (fwd * s + left0 * c) * k);
        let row = &mut out[r * size..(r + 1) * size];
        for o in row.iter_mut() {
            *o = raster.on_track_grid(gx, gy) as u8 as f32;
            gx += sx;
            gy += sy;
        }
    }
}

/// Shorten the beams of a [`lidar`] scan (same pose, `fov` and beam order) to the nearest cone
/// (circles of `radius` around each obstacle) each one meets.
pub fn lidar_cones(cones: &[Obstacle], radius: f64, x: f64, y: f64, yaw: f64, fov: f64, out: &mut [f32]) {
    let n = out.len();
    let step = if n > 1 { fov / (n - 1) as f64 } else { 0.0 };
    let first = if n > 1 { yaw + fov / 2.0 } else { yaw };
    let r2 = radius * radius;
    for (k, o) in out.iter_mut().enumerate() {
        let (uy, ux) = (first - k as f64 * step).sin_cos();
        for c in cones {
            let (dx, dy) = (c.x - x, c.y - y);
            let b = dx * ux + dy * uy;
            let q = dx * dx + dy * dy - r2;
            if q <= 0.0 {
                *o = 0.0;
                continue;
            }
            let disc = b * b - q;
            if b > 0.0 && disc >= 0.0 {
                let t = (b - disc.sqrt()) as f32;
                if t < *o {
                    *o = t;
                }
            }
        }
    }
}

/// Set the pixels of a [`camera`] image (same pose, `depth` and `size`) that lie inside a cone
/// to 0.
#[allow(clippy::too_many_arguments)]
pub fn camera_cones(
    cones: &[Obstacle],
    radius: f64,
    x: f64,
    y: f64,
    yaw: f64,
    depth: f64,
    size: usize,
    out: &mut [f32],
) {
    let (s, c) = yaw.sin_cos();
    let px = depth / size as f64;
    let r2 = radius * radius;
    for cone in cones {
        let (dx, dy) = (cone.x - x, cone.y - y);
        // The cone's centre in the camera frame: metres ahead and to the left.
        let (fwd, left) = (dx * c + dy * s, -dx * s + dy * c);
        if fwd + radius < CAMERA_NEAR
            || fwd - radius > CAMERA_NEAR + depth
            || left.abs() - radius > depth / 2.0
        {
            continue;
        }
        for r in 0..size {
            let pf = CAMERA_NEAR + (size - 1 - r) as f64 * px + 0.5 * px;
            if (pf - fwd).abs() > radius {
                continue;
            }
            for col in 0..size {
                let pl = depth / 2.0 - (col as f64 + 0.5) * px;
                if (pf - fwd).powi(2) + (pl - left).powi(2) < r2 {
                    out[r * size + col] = 0.0;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::track::Track;
    use super::*;

    #[test]
    fn lidar_on_a_straight_measures_the_distance_to_the_walls() {
        // A long rectangle-ish loop: on its bottom straight, 0.75 m to either wall.
        let pts = vec![[0.0, 0.0], [40.0, 0.0], [40.0, 20.0], [0.0, 20.0]];
        let t = Track::new("box", pts, vec![0.75; 4], vec![0.75; 4]).unwrap();
        let mut out = [0.0f32; 3];
        lidar(t.raster(), 10.0, 0.25, 0.0, std::f64::consts::PI, 10.0, &mut out);
        // Left beam: 0.5 m to the left wall, right beam 1.0 m; forward: the range cap.
        assert!((out[0] - 0.5).abs() < 0.05, "{out:?}");
        assert_eq!(out[1], 10.0);
        assert!((out[2] - 1.0).abs() < 0.05, "{out:?}");
        // A diagonal beam at 30° to the left wall: 0.5 / sin 30° = 1 m.
        let d = ray(t.raster(), 10.0, 0.25, std::f64::consts::PI / 6.0, 10.0);
        assert!((d - 1.0).abs() < 0.08, "{d}");
    }

    #[test]
    fn lidar_and_camera_see_a_cone_ahead() {
        let pts = vec![[0.0, 0.0], [40.0, 0.0], [40.0, 20.0], [0.0, 20.0]];
        let t = Track::new("box", pts, vec![0.75; 4], vec![0.75; 4]).unwrap();
        let cone = Obstacle { x: 12.0, y: 0.0, s: 12.0, lane: 0 };
        // Three beams over 90°: the middle one (straight ahead) meets the cone at 2 − 0.1 m.
        let mut out = [0.0f32; 3];
        lidar(t.raster(), 10.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, 10.0, &mut out);
        let before = out;
        lidar_cones(&[cone], 0.1, 10.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, &mut out);
        assert!((out[1] - 1.9).abs() < 1e-5, "{out:?}");
        assert_eq!((out[0], out[2]), (before[0], before[2]), "the side beams miss it");
        // Behind the car it is not seen.
        let mut back = before;
        lidar_cones(&[cone], 0.1, 14.0, 0.0, 0.0, std::f64::consts::FRAC_PI_2, &mut back);
        assert_eq!(back, before);
        // Camera 3 m deep, 16 px (0.1875 m a pixel): the cone 2 m ahead on the heading blanks the
        // pixels of the middle two columns in its row, and nothing else.
        let size = 16;
        let mut img = vec![0.0f32; size * size];
        camera(t.raster(), 10.0, 0.0, 0.0, 3.0, size, &mut img);
        let road = img.iter().sum::<f32>();
        camera_cones(&[cone], 0.1, 10.0, 0.0, 0.0, 3.0, size, &mut img);
        let blanked: Vec<(usize, usize)> = (0..size * size)
            .filter(|&i| img[i] == 0.0 && (4..12).contains(&(i % size)))
            .map(|i| (i / size, i % size))
            .collect();
        assert!(!blanked.is_empty() && blanked.iter().all(|&(_, c)| c == 7 || c == 8), "{blanked:?}");
        assert!(road - img.iter().sum::<f32>() <= 4.0);
    }

    #[test]
    fn camera_sees_the_road_ahead() {
        let pts = vec![[0.0, 0.0], [40.0, 0.0], [40.0, 20.0], [0.0, 20.0]];
        let t = Track::new("box", pts, vec![0.75; 4], vec![0.75; 4]).unwrap();
        let size = 16;
        let mut img = vec![0.0f32; size * size];
        // Depth 3 m: 1.5 m to each side, the road ±0.75 m: the middle 8 columns are road.
        camera(t.raster(), 10.0, 0.0, 0.0, 3.0, size, &mut img);
        for r in 0..size {
            let row = &img[r * size..(r + 1) * size];
            let road: Vec<usize> = (0..size).filter(|&c| row[c] == 1.0).collect();
            assert_eq!(road, (4..12).collect::<Vec<_>>(), "row {r}: {row:?}");
        }
        // Shifted 0.375 m to the left, the road moves 2 columns to the right.
        camera(t.raster(), 10.0, 0.375, 0.0, 3.0, size, &mut img);
        let row = &img[0..size];
        let road: Vec<usize> = (0..size).filter(|&c| row[c] == 1.0).collect();
        assert_eq!(road, (6..14).collect::<Vec<_>>(), "{row:?}");
    }
}
