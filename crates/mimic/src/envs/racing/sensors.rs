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
//! **Forward camera** (`obs=camera_fwd`, issue 26): what a camera on the car sees of the road, a
//! pinhole camera [`FwdCamera::ahead`] metres in front of the centre of gravity at `height` metres,
//! pitched down by `pitch`, `fov` wide, `width × height_px` pixels (Pan et al.'s 160×80 and
//! ALVINN's 30×32 are both in range). Pixel `(r, c)` (row 0 at the top) looks along the ray
//! `d = F + u R + v D` with `u = (c + ½ − W/2)/f`, `v = (r + ½ − H/2)/f`, `f = (W/2)/tan(fov/2)`,
//! where `F = (cos θ, 0, −sin θ)` (forward, pitched), `R` the car's right and `D = (−sin θ, 0,
//! −cos θ)` (down) in the car's frame. A ray with `sin θ + v cos θ > 0` meets the ground at
//! `t = height/(sin θ + v cos θ)`: `t (cos θ − v sin θ)` ahead and `−t u` to the left, the same
//! for the whole row, so the row is stepped like the top-down camera's. The pixel is the ground
//! there: 1 on the track, 0.5 on the kerb (the band [`KERB`] inside the boundary), 0 off it; rays
//! above the horizon or meeting the ground beyond `range` metres are 0. Cones
//! ([`camera_fwd_cones`]) are upright cylinders [`CONE_HEIGHT`] tall, drawn 0 over what is behind
//! them.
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

/// The forward camera's kerb: the band this far inside the track's boundary (m) reads 0.5.
pub const KERB: f32 = 0.1;
/// The cones' height as the forward camera draws them (m).
pub const CONE_HEIGHT: f64 = 0.3;

/// The forward camera's geometry (see the module docs); `Racing-v0` builds it from its kwargs,
/// which check the ranges.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FwdCamera {
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height_px: usize,
    /// Horizontal field of view (rad), in (0, π).
    pub fov: f64,
    /// Downward pitch (rad), in (0, π/2).
    pub pitch: f64,
    /// Height above the ground (m).
    pub height: f64,
    /// Distance ahead of the centre of gravity (m).
    pub ahead: f64,
    /// Ground points farther ahead than this are not drawn (m).
    pub range: f64,
}

impl FwdCamera {
    /// Focal length in pixels.
    fn focal(&self) -> f64 {
        self.width as f64 / 2.0 / (self.fov / 2.0).tan()
    }

    /// Where row `r`'s rays meet the ground: (metres ahead of the centre of gravity, the ray
    /// parameter `t`), or `None` above the horizon.
    #[inline]
    fn row_ground(&self, r: usize, f: f64) -> Option<(f64, f64)> {
        let (st, ct) = self.pitch.sin_cos();
        let v = (r as f64 + 0.5 - self.height_px as f64 / 2.0) / f;
        let denom = st + v * ct;
        if denom <= 0.0 {
            return None;
        }
        let t = self.height / denom;
        Some((self.ahead + t * (ct - v * st), t))
    }
}

/// Fill `out` (`height_px × width`, row-major, row 0 at the top) with the forward camera's image
/// from pose `(x, y, yaw)`: one ground row per image row, stepped in grid units.
pub fn camera_fwd(raster: &Raster, x: f64, y: f64, yaw: f64, cam: &FwdCamera, out: &mut [f32]) {
    let (w, h) = (cam.width, cam.height_px);
    assert_eq!(out.len(), w * h, "the forward camera's buffer holds width × height pixels");
    let (s, c) = yaw.sin_cos();
    let f = cam.focal();
    let k = raster.inv_cell();
    let (gx0, gy0) = raster.to_grid(x, y);
    for r in 0..h {
        let row = &mut out[r * w..(r + 1) * w];
        let Some((fwd, t)) = cam.row_ground(r, f).filter(|&(fwd, _)| fwd <= cam.range) else {
            row.fill(0.0);
            continue;
        };
        // Column c sees the point `left0 + c · dleft` metres to the left.
        let left0 = -t * (0.5 - w as f64 / 2.0) / f;
        let dleft = -t / f;
        let (mut gx, mut gy) = (gx0 + (fwd * c - left0 * s) * k, gy0 + (fwd * s + left0 * c) * k);
        let (sx, sy) = (-dleft * s * k, dleft * c * k);
        for o in row.iter_mut() {
            let d = raster.value_grid(gx, gy);
            *o = if d < 0.0 {
                0.0
            } else if d < KERB {
                0.5
            } else {
                1.0
            };
            gx += sx;
            gy += sy;
        }
    }
}

/// Draw the cones (upright cylinders of `radius`, [`CONE_HEIGHT`] tall) into a [`camera_fwd`]
/// image of the same pose and camera: each cone's silhouette (its centre's depth, the cylinder's
/// width and height projected) is set to 0 where the cone is nearer than the ground the pixel
/// shows, so a cone hides the road behind it and not the road in front of it.
#[allow(clippy::too_many_arguments)]
pub fn camera_fwd_cones(
    cones: &[Obstacle],
    radius: f64,
    x: f64,
    y: f64,
    yaw: f64,
    cam: &FwdCamera,
    out: &mut [f32],
) {
    let (w, h) = (cam.width, cam.height_px);
    assert_eq!(out.len(), w * h, "the forward camera's buffer holds width × height pixels");
    let (s, c) = yaw.sin_cos();
    let (st, ct) = cam.pitch.sin_cos();
    let f = cam.focal();
    for cone in cones {
        let (dx, dy) = (cone.x - x, cone.y - y);
        // The cone's axis in the camera's frame: metres ahead of the camera, to the left.
        let (px, left) = (dx * c + dy * s - cam.ahead, -dx * s + dy * c);
        if px - radius <= 0.0 || px > cam.range - cam.ahead {
            continue;
        }
        // Image coordinates (u right, v down) of a point of the axis at height z.
        let project = |z: f64| {
            let pz = z - cam.height;
            let depth = px * ct - pz * st;
            (-left / depth, (-px * st - pz * ct) / depth, depth)
        };
        let (u_mid, v_base, depth) = project(0.0);
        let (_, v_top, _) = project(CONE_HEIGHT);
        if depth <= 0.0 {
            continue;
        }
        let half = radius / depth;
        let col = |u: f64| u * f + w as f64 / 2.0;
        let row = |v: f64| v * f + h as f64 / 2.0;
        let (c0, c1) = (col(u_mid - half).floor().max(0.0), col(u_mid + half).ceil().min(w as f64));
        let (r0, r1) = (row(v_top).floor().max(0.0), row(v_base).ceil().min(h as f64));
        if c0 >= c1 || r0 >= r1 {
            continue;
        }
        let dist = px + cam.ahead;
        for r in r0 as usize..r1 as usize {
            // Rows whose ground is nearer than the cone show that ground, not the cone.
            if cam.row_ground(r, f).is_some_and(|(fwd, _)| fwd < dist - radius) {
                continue;
            }
            out[r * w + c0 as usize..r * w + c1 as usize].fill(0.0);
        }
    }
}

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
        let t = box_track();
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
        let t = box_track();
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
        let t = box_track();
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

    /// A 40 m × 20 m loop, 0.75 m to either edge: the bottom straight runs along y = 0.
    fn box_track() -> Track {
        let pts = vec![[0.0, 0.0], [40.0, 0.0], [40.0, 20.0], [0.0, 20.0]];
        Track::new("box", pts, vec![0.75; 4], vec![0.75; 4]).unwrap()
    }

    fn fwd_cam(width: usize, height_px: usize) -> FwdCamera {
        FwdCamera {
            width,
            height_px,
            fov: 90f64.to_radians(),
            pitch: 20f64.to_radians(),
            height: 0.4,
            ahead: 0.15,
            range: 10.0,
        }
    }

    /// The pixel (column, row; fractional) where a ground-frame point (metres ahead of the centre
    /// of gravity, to the left, up) appears: the pinhole projection forwards, point to pixel
    /// (the camera code goes the other way, pixel to ground).
    fn project(cam: &FwdCamera, fwd: f64, left: f64, up: f64) -> (f64, f64) {
        let (st, ct) = cam.pitch.sin_cos();
        let (px, pz) = (fwd - cam.ahead, up - cam.height);
        let depth = px * ct - pz * st;
        let (u, v) = (-left / depth, (-px * st - pz * ct) / depth);
        let f = cam.width as f64 / 2.0 / (cam.fov / 2.0).tan();
        (u * f + cam.width as f64 / 2.0, v * f + cam.height_px as f64 / 2.0)
    }

    #[test]
    fn forward_camera_sees_the_road_where_the_pinhole_projection_puts_it() {
        // On the box's bottom straight (half-width 0.75 m), heading along it from (10, 0).
        let t = box_track();
        let cam = fwd_cam(64, 32);
        let mut img = vec![9.0f32; 64 * 32];
        camera_fwd(t.raster(), 10.0, 0.0, 0.0, &cam, &mut img);
        assert!(img.iter().all(|&p| p == 0.0 || p == 0.5 || p == 1.0));
        // The horizon: rows whose centre ray points above it, v ≤ −tan(pitch), see the sky (0).
        // With f = 32 px and a 20° pitch (tan 20° = 0.364) that is rows 0–3; row 4 (v = −0.359)
        // meets the ground 87 m away, beyond the range: blank too.
        let f = 32.0;
        let sky: Vec<usize> = (0..32).filter(|&r| (r as f64 + 0.5 - 16.0) / f <= -cam.pitch.tan()).collect();
        assert_eq!(sky, (0..4).collect::<Vec<_>>());
        for &r in &sky {
            assert!(img[r * 64..(r + 1) * 64].iter().all(|&p| p == 0.0), "row {r}");
        }
        let (mut seen, mut kerbed) = (0, 0);
        for r in 4..32 {
            let row = &img[r * 64..(r + 1) * 64];
            // Where the row's centre meets the ground, projected back: the road's edges at
            // ±0.75 m map to columns c_left and c_right (the forward projection above).
            let (st, ct) = cam.pitch.sin_cos();
            let v = (r as f64 + 0.5 - 16.0) / 32.0;
            let fwd = cam.ahead + cam.height / (st + v * ct) * (ct - v * st);
            if fwd > cam.range {
                assert!(row.iter().all(|&p| p == 0.0), "row {r} is beyond the range");
                continue;
            }
            seen += 1;
            let (cl, _) = project(&cam, fwd, 0.75, 0.0);
            let (cr, _) = project(&cam, fwd, -0.75, 0.0);
            let road: Vec<usize> = (0..64).filter(|&c| row[c] > 0.0).collect();
            // Every pixel whose centre lies more than a raster cell (5 cm, under 1.2 px at the
            // nearest row) inside the edges is road, every one more than a cell outside is not.
            let px_per_m = (cr - cl) / 1.5;
            let margin = 0.05 * px_per_m + 0.5;
            for c in 0..64 {
                let x = c as f64 + 0.5;
                if x > cl + margin && x < cr - margin {
                    assert!(row[c] > 0.0, "row {r} column {c}: road expected in ({cl:.1}, {cr:.1})");
                } else if x < cl - margin || x > cr + margin {
                    assert_eq!(row[c], 0.0, "row {r} column {c}: off-road expected outside ({cl:.1}, {cr:.1})");
                }
            }
            // Where both edges are in the picture, the kerb (0.1 m inside each edge) is the
            // outermost road pixels; the centre is 1.
            if cl > 1.0 && cr < 63.0 {
                assert!(row[road[0]] == 0.5 && row[*road.last().unwrap()] == 0.5, "row {r}: {row:?}");
                kerbed += 1;
            }
            assert_eq!(row[31], 1.0, "row {r}: the centreline ahead is road");
        }
        // Rows 6–31 see the ground within 10 m (row 5 meets it 11 m ahead). The road's both
        // edges are in the picture from 1 m ahead on (about row 17 up).
        assert!(seen == 26 && kerbed >= 8, "{seen} rows see the ground within range, {kerbed} both edges");
        // 0.375 m to the left of the centreline, the road moves right in the image.
        let centre = |img: &[f32], r: usize| {
            let road: Vec<usize> = (0..64).filter(|&c| img[r * 64 + c] > 0.0).collect();
            (road[0] + road[road.len() - 1]) as f64 / 2.0
        };
        let mut left = vec![0.0f32; 64 * 32];
        camera_fwd(t.raster(), 10.0, 0.375, 0.0, &cam, &mut left);
        assert!(centre(&left, 31) > centre(&img, 31) + 3.0);
        // 160×80 (Pan et al.) and 30×32 (ALVINN) fill their buffers the same way.
        for (w, h) in [(160, 80), (30, 32)] {
            let mut big = vec![9.0f32; w * h];
            camera_fwd(t.raster(), 10.0, 0.0, 0.0, &fwd_cam(w, h), &mut big);
            assert!(big.iter().all(|&p| p == 0.0 || p == 0.5 || p == 1.0));
            assert!(big[(h - 1) * w + w / 2] == 1.0, "{w}x{h}: the road right ahead");
        }
    }

    #[test]
    fn forward_camera_draws_a_cone_over_the_road_behind_it() {
        let t = box_track();
        let cam = fwd_cam(64, 32);
        let mut road = vec![0.0f32; 64 * 32];
        camera_fwd(t.raster(), 10.0, 0.0, 0.0, &cam, &mut road);
        // A cone 2 m ahead on the centreline: its silhouette spans the columns of its ±0.1 m and
        // the rows from its top (0.3 m up) to its base, by the forward projection.
        let cone = Obstacle { x: 12.0, y: 0.0, s: 12.0, lane: 0 };
        let mut img = road.clone();
        camera_fwd_cones(&[cone], 0.1, 10.0, 0.0, 0.0, &cam, &mut img);
        let (c0, _) = project(&cam, 2.0, 0.1, 0.0);
        let (c1, r_base) = project(&cam, 2.0, -0.1, 0.0);
        let (_, r_top) = project(&cam, 2.0, 0.0, CONE_HEIGHT);
        let changed: Vec<(usize, usize)> =
            (0..64 * 32).filter(|&i| img[i] != road[i]).map(|i| (i / 64, i % 64)).collect();
        assert!(!changed.is_empty(), "the cone is seen");
        for &(r, c) in &changed {
            assert_eq!(img[r * 64 + c], 0.0);
            let (x, y) = (c as f64 + 0.5, r as f64 + 0.5);
            assert!(x > c0 - 1.0 && x < c1 + 1.0 && y > r_top - 1.0 && y < r_base + 1.0,
                "pixel ({r}, {c}) outside the cone's silhouette: columns {c0:.1}-{c1:.1}, rows {r_top:.1}-{r_base:.1}");
        }
        // The road in front of the cone (rows below its base) is untouched.
        for r in (r_base.ceil() as usize + 1)..32 {
            assert_eq!(&img[r * 64..(r + 1) * 64], &road[r * 64..(r + 1) * 64], "row {r}");
        }
        // Behind the car it is not seen.
        let mut back = road.clone();
        camera_fwd_cones(&[cone], 0.1, 14.0, 0.0, 0.0, &cam, &mut back);
        assert_eq!(back, road);
    }
}
