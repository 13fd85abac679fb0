//! Tracks: a closed centreline polyline with left and right widths, its arc length, a fast
//! projection of a position onto it, and a distance raster for the sensors.
//!
//! A [`Track`] holds points `p_0 … p_{n−1}` (m) joined into a closed loop (segment `i` runs from
//! `p_i` to `p_{i+1 mod n}`), and at each point the widths to the right and left boundary (m),
//! interpolated linearly along each segment: the racetrack-database format of TUMFTM
//! (`# x_m,y_m,w_tr_right_m,w_tr_left_m`), which [`Track::from_csv`] reads. The direction of
//! travel is the order of the points.
//!
//! [`Track::project`] maps `(x, y)` to the arc length `s` of the nearest centreline point, the
//! signed lateral offset (m, positive to the left of the direction of travel), the track's heading
//! there, and whether the point is on the track. Given the previous segment index as a hint it
//! walks from there to the nearest segment, O(1) amortised for a car that moves less than a
//! segment or so per call (planners call it every control step).
//!
//! Built in, at f1tenth's 1:10 scale (see [`super::vehicle`]): [`Track::oval`], AutoRally's
//! elliptical dirt track (about 3 m wide, about 30 m long at 1:5, Pan et al. 2018) halved: a
//! stadium of two 8 m straights and two 3.5 m-radius turns, 1.5 m wide, smoothed by a closed
//! Catmull–Rom spline through points every metre (38 m a lap); [`Track::circuit`], a twisty
//! 100 m circuit of 27 control points (the table [`CIRCUIT_POINTS`]) joined by a closed
//! Catmull–Rom spline, 1.5 m wide, with turns down to about 1.4 m radius (corner speed
//! `√(μ g R)` ≈ 3.8 m/s) and at least 3.2 m between non-neighbouring parts of the centreline.
//!
//! The raster: a grid of 5 cm cells over the track's bounding box holding, for cells near the
//! track, the distance from the cell centre to the nearer boundary along the normal of the nearest
//! centreline segment (positive on the track, negative off it), and −1 elsewhere. Lidar beams
//! sphere-trace it and the camera samples its sign ([`super::sensors`]).

use std::fmt;
use std::path::Path;

/// Spacing of the points sampled from the built-in tracks' splines (m).
pub const SAMPLE_SPACING: f64 = 0.1;
/// Raster cell size (m).
pub const CELL: f64 = 0.05;
/// Half the width of the built-in tracks (m).
pub const BUILTIN_HALF_WIDTH: f64 = 0.75;

/// The control points of [`Track::circuit`] (m), counter-clockwise from the start line at the
/// origin (heading +x).
pub const CIRCUIT_POINTS: [[f64; 2]; 27] = [
    [0.0, 0.0],
    [5.0, 0.0],
    [10.0, 0.0],
    [13.5, 0.8],
    [15.0, 3.5],
    [14.2, 6.5],
    [11.5, 7.8],
    [8.5, 7.2],
    [6.2, 8.0],
    [5.2, 10.5],
    [7.0, 13.0],
    [11.0, 13.5],
    [15.0, 13.0],
    [18.8, 13.6],
    [21.8, 15.0],
    [24.4, 14.2],
    [25.5, 10.0],
    [24.5, 5.5],
    [23.5, 1.0],
    [21.5, -2.5],
    [17.5, -4.5],
    [12.0, -5.0],
    [6.0, -5.0],
    [0.5, -5.0],
    [-1.8, -4.3],
    [-2.5, -2.5],
    [-1.8, -0.7],
];

/// Why a track could not be built or read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// A problem at a line of a CSV file.
    #[error("{file}:{line}: {what}")]
    Line {
        /// the file
        file: String,
        /// 1-based line number
        line: usize,
        /// what is wrong
        what: String,
    },
    /// A problem with the track as a whole.
    #[error("{source_name}: {what}")]
    Invalid {
        /// the file or the built-in's name
        source_name: String,
        /// what is wrong
        what: String,
    },
}

/// Where a point lies relative to the track (see [`Track::project`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Projection {
    /// Arc length of the nearest centreline point (m), in `[0, length)`.
    pub s: f64,
    /// Signed lateral offset (m), positive to the left of the direction of travel.
    pub offset: f64,
    /// The centreline's heading there (rad, in `(−π, π]`).
    pub heading: f64,
    /// Index of the nearest segment (the hint for the next call).
    pub segment: usize,
    /// Width to the left boundary there (m).
    pub w_left: f64,
    /// Width to the right boundary there (m).
    pub w_right: f64,
}

impl Projection {
    /// `−w_right ≤ offset ≤ w_left`.
    pub fn on_track(&self) -> bool {
        self.offset <= self.w_left && self.offset >= -self.w_right
    }
    /// Distance to the nearer boundary (m; negative off the track).
    pub fn margin(&self) -> f64 {
        (self.w_left - self.offset).min(self.w_right + self.offset)
    }
    /// `|offset|` as a fraction of the half-width on its side (0 on the centreline, 1 at the edge).
    pub fn normalised_offset(&self) -> f64 {
        if self.offset >= 0.0 {
            self.offset / self.w_left
        } else {
            -self.offset / self.w_right
        }
    }
}

/// The distance raster (see the module docs).
#[derive(Clone, Debug)]
pub struct Raster {
    x0: f64,
    y0: f64,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    sdf: Vec<f32>,
    /// 1 where `sdf > 0` (on the track), else 0: the camera's lookup, 4× denser in cache.
    mask: Vec<u8>,
}

impl Raster {
    /// Whether the cell holding `(x, y)` is on the track, for points already in grid units
    /// (`gx = (x − x0) / cell`; see [`Raster::to_grid`]).
    #[inline]
    pub fn on_track_grid(&self, gx: f64, gy: f64) -> bool {
        // Casting a negative float to i64 and then to u64 wraps it far out of range, so one
        // unsigned comparison per axis rejects both sides.
        let (i, j) = (gx as i64 as u64, gy as i64 as u64);
        if gx < 0.0 || gy < 0.0 || i >= self.nx as u64 || j >= self.ny as u64 {
            return false;
        }
        self.mask[j as usize * self.nx + i as usize] != 0
    }
    /// The raster value (distance to the nearer boundary, m; negative off the track) of the cell
    /// holding a point already in grid units; −1 outside the grid.
    #[inline]
    pub fn value_grid(&self, gx: f64, gy: f64) -> f32 {
        let (i, j) = (gx as i64 as u64, gy as i64 as u64);
        if gx < 0.0 || gy < 0.0 || i >= self.nx as u64 || j >= self.ny as u64 {
            return -1.0;
        }
        self.sdf[j as usize * self.nx + i as usize]
    }
    /// `(x, y)` in grid units.
    #[inline]
    pub fn to_grid(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.x0) * self.inv_cell, (y - self.y0) * self.inv_cell)
    }
    /// Grid units per metre.
    pub fn inv_cell(&self) -> f64 {
        self.inv_cell
    }
    /// The raster value at `(x, y)` (nearest cell; −1 outside the grid).
    #[inline]
    pub fn at(&self, x: f64, y: f64) -> f32 {
        // The cell is ⌊g⌋ per axis; for g in [0, n) truncation is the floor, and g < 0 (or NaN)
        // is outside, so no `floor` call (a libm call on the baseline x86-64 target: 15% of a
        // lidar step).
        let gi = (x - self.x0) * self.inv_cell;
        let gj = (y - self.y0) * self.inv_cell;
        if !(gi >= 0.0 && gj >= 0.0 && gi < self.nx as f64 && gj < self.ny as f64) {
            return -1.0;
        }
        self.sdf[gj as usize * self.nx + gi as usize]
    }
}

/// A closed track (see the module docs).
#[derive(Clone, Debug)]
pub struct Track {
    name: String,
    pts: Vec<[f64; 2]>,
    w_right: Vec<f64>,
    w_left: Vec<f64>,
    /// `cum[i]`: arc length at point i; `cum[n]` = length.
    cum: Vec<f64>,
    /// Unit direction and length of each segment.
    dir: Vec<[f64; 2]>,
    len: Vec<f64>,
    heading: Vec<f64>,
    bbox: [f64; 4],
    raster: Raster,
}

impl Track {
    /// A track from centreline points and widths, validated: at least 4 points, finite
    /// coordinates, positive finite widths, no zero-length segment, and a centreline that does not
    /// cross itself. `name` names the source in errors.
    pub fn new(
        name: &str,
        pts: Vec<[f64; 2]>,
        w_right: Vec<f64>,
        w_left: Vec<f64>,
    ) -> Result<Track, TrackError> {
        let bad = |what: String| Err(TrackError::Invalid { source_name: name.to_string(), what });
        let n = pts.len();
        if n < 4 {
            return bad(format!("a track needs at least 4 centreline points, got {n}"));
        }
        if w_right.len() != n || w_left.len() != n {
            return bad("one right and one left width per point".into());
        }
        for (i, p) in pts.iter().enumerate() {
            if !p[0].is_finite() || !p[1].is_finite() {
                return bad(format!("point {i} is not finite: {p:?}"));
            }
            if !(w_right[i].is_finite() && w_right[i] > 0.0 && w_left[i].is_finite() && w_left[i] > 0.0) {
                return bad(format!(
                    "point {i}: widths must be positive, got w_tr_right_m = {}, w_tr_left_m = {}",
                    w_right[i], w_left[i]
                ));
            }
        }
        let mut cum = Vec::with_capacity(n + 1);
        let mut dir = Vec::with_capacity(n);
        let mut len = Vec::with_capacity(n);
        let mut heading = Vec::with_capacity(n);
        cum.push(0.0);
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = (dx * dx + dy * dy).sqrt();
            if l < 1e-9 {
                return bad(format!("points {i} and {} coincide: {a:?}", (i + 1) % n));
            }
            dir.push([dx / l, dy / l]);
            len.push(l);
            heading.push(dy.atan2(dx));
            cum.push(cum[i] + l);
        }
        if let Some((i, j)) = first_crossing(&pts) {
            return bad(format!("the centreline crosses itself (segments {i} and {j})"));
        }
        let wmax = w_right.iter().chain(&w_left).fold(0.0f64, |m, &w| m.max(w));
        let margin = wmax + 1.0;
        let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
        for p in &pts {
            x0 = x0.min(p[0]);
            y0 = y0.min(p[1]);
            x1 = x1.max(p[0]);
            y1 = y1.max(p[1]);
        }
        let bbox = [x0 - margin, y0 - margin, x1 + margin, y1 + margin];
        let cells = ((bbox[2] - bbox[0]) / CELL).ceil() * ((bbox[3] - bbox[1]) / CELL).ceil();
        if cells > 50e6 {
            return bad(format!(
                "the track spans {:.0} m × {:.0} m: too large for the 5 cm sensor raster (use scale=)",
                bbox[2] - bbox[0],
                bbox[3] - bbox[1]
            ));
        }
        let mut t = Track {
            name: name.to_string(),
            pts,
            w_right,
            w_left,
            cum,
            dir,
            len,
            heading,
            bbox,
            raster: Raster { x0: 0.0, y0: 0.0, inv_cell: 1.0, nx: 0, ny: 0, sdf: vec![], mask: vec![] },
        };
        t.raster = t.build_raster();
        Ok(t)
    }

    /// The built-in oval (see the module docs).
    pub fn oval() -> Track {
        let (straight, r) = (8.0, 3.5);
        let mut ctrl = Vec::new();
        // Bottom straight eastwards from (0, 0), the east turn, the top straight, the west turn.
        let half = straight / 2.0;
        for k in 0..8 {
            ctrl.push([-half + k as f64, 0.0]);
        }
        let turn = |ctrl: &mut Vec<[f64; 2]>, cx: f64, from: f64| {
            let steps = 11;
            for k in 0..steps {
                let a = from + std::f64::consts::PI * k as f64 / steps as f64;
                ctrl.push([cx + r * a.cos(), r + r * a.sin()]);
            }
        };
        turn(&mut ctrl, half, -std::f64::consts::FRAC_PI_2);
        for k in 0..8 {
            ctrl.push([half - k as f64, 2.0 * r]);
        }
        turn(&mut ctrl, -half, std::f64::consts::FRAC_PI_2);
        // Start the lap in the middle of the bottom straight.
        ctrl.rotate_left(4);
        Self::from_spline("oval", &ctrl, BUILTIN_HALF_WIDTH).expect("the built-in oval is valid")
    }

    /// The built-in twisty circuit (see the module docs and [`CIRCUIT_POINTS`]).
    pub fn circuit() -> Track {
        Self::from_spline("circuit", &CIRCUIT_POINTS, BUILTIN_HALF_WIDTH)
            .expect("the built-in circuit is valid")
    }

    /// A track of constant half-width through a closed uniform Catmull–Rom spline over `ctrl`,
    /// sampled every [`SAMPLE_SPACING`] metres or so.
    pub fn from_spline(name: &str, ctrl: &[[f64; 2]], half_width: f64) -> Result<Track, TrackError> {
        let n = ctrl.len();
        if n < 4 {
            return Err(TrackError::Invalid {
                source_name: name.into(),
                what: format!("a spline needs at least 4 control points, got {n}"),
            });
        }
        let mut pts = Vec::new();
        for i in 0..n {
            let (p0, p1, p2, p3) = (ctrl[(i + n - 1) % n], ctrl[i], ctrl[(i + 1) % n], ctrl[(i + 2) % n]);
            let chord = ((p2[0] - p1[0]).powi(2) + (p2[1] - p1[1]).powi(2)).sqrt();
            let m = ((chord / SAMPLE_SPACING).ceil() as usize).max(1);
            for k in 0..m {
                let t = k as f64 / m as f64;
                let (t2, t3) = (t * t, t * t * t);
                let c = |j: usize| {
                    0.5 * (2.0 * p1[j]
                        + (-p0[j] + p2[j]) * t
                        + (2.0 * p0[j] - 5.0 * p1[j] + 4.0 * p2[j] - p3[j]) * t2
                        + (-p0[j] + 3.0 * p1[j] - 3.0 * p2[j] + p3[j]) * t3)
                };
                pts.push([c(0), c(1)]);
            }
        }
        let w = vec![half_width; pts.len()];
        Track::new(name, pts, w.clone(), w)
    }

    /// Read a centreline CSV in TUMFTM's racetrack-database format: one point per line,
    /// `x_m, y_m, w_tr_right_m, w_tr_left_m` (m), comma-separated; lines starting with `#` and
    /// blank lines are skipped. Coordinates and widths are multiplied by `scale` (e.g. 0.1 to drive
    /// a full-size circuit at the 1:10 car's scale). Errors name the file, the line and the field.
    pub fn from_csv(path: &Path, scale: f64) -> Result<Track, TrackError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| TrackError::Invalid {
            source_name: file.clone(),
            what: format!("cannot read: {e}"),
        })?;
        Self::parse_csv(&file, &text, scale)
    }

    /// [`Track::from_csv`] on the text of a file named `file`.
    pub fn parse_csv(file: &str, text: &str, scale: f64) -> Result<Track, TrackError> {
        const FIELDS: [&str; 4] = ["x_m", "y_m", "w_tr_right_m", "w_tr_left_m"];
        if !(scale.is_finite() && scale > 0.0) {
            return Err(TrackError::Invalid {
                source_name: file.into(),
                what: format!("scale must be positive, got {scale}"),
            });
        }
        let (mut pts, mut wr, mut wl) = (Vec::new(), Vec::new(), Vec::new());
        for (k, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let err = |what: String| TrackError::Line { file: file.into(), line: k + 1, what };
            let cols: Vec<&str> = line.split(',').map(str::trim).collect();
            if cols.len() != 4 {
                return Err(err(format!(
                    "expected 4 comma-separated fields ({}), got {}",
                    FIELDS.join(", "),
                    cols.len()
                )));
            }
            let mut v = [0.0f64; 4];
            for (f, c) in cols.iter().enumerate() {
                v[f] = match c.parse::<f64>() {
                    Ok(x) if x.is_finite() => x,
                    _ => return Err(err(format!("field {} is not a finite number: {c:?}", FIELDS[f]))),
                };
            }
            for f in [2, 3] {
                if v[f] <= 0.0 {
                    return Err(err(format!("field {} must be positive, got {}", FIELDS[f], v[f])));
                }
            }
            pts.push([v[0] * scale, v[1] * scale]);
            wr.push(v[2] * scale);
            wl.push(v[3] * scale);
        }
        // Racetrack-database files may repeat the first point at the end to close the loop.
        if pts.len() > 1 && pts[0] == pts[pts.len() - 1] {
            pts.pop();
            wr.pop();
            wl.pop();
        }
        Track::new(file, pts, wr, wl)
    }

    /// The name (built-in name or file).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// Lap length (m).
    pub fn length(&self) -> f64 {
        self.cum[self.pts.len()]
    }
    /// Number of centreline points (= segments).
    pub fn len(&self) -> usize {
        self.pts.len()
    }
    /// Always false: a track has at least 4 points.
    pub fn is_empty(&self) -> bool {
        self.pts.is_empty()
    }
    /// The centreline points.
    pub fn points(&self) -> &[[f64; 2]] {
        &self.pts
    }
    /// `[x_min, y_min, x_max, y_max]` of the centreline, widened by the widest width plus 1 m.
    pub fn bbox(&self) -> [f64; 4] {
        self.bbox
    }
    /// The sensor raster.
    pub fn raster(&self) -> &Raster {
        &self.raster
    }
    /// Start pose: the first point and the first segment's heading.
    pub fn start(&self) -> ([f64; 2], f64) {
        (self.pts[0], self.heading[0])
    }
    /// The centreline point and heading at arc length `s` (wrapped into the lap).
    pub fn at(&self, s: f64) -> ([f64; 2], f64) {
        let s = s.rem_euclid(self.length());
        let i = self.cum.partition_point(|&c| c <= s).saturating_sub(1).min(self.pts.len() - 1);
        let t = s - self.cum[i];
        let (p, d) = (self.pts[i], self.dir[i]);
        ([p[0] + t * d[0], p[1] + t * d[1]], self.heading[i])
    }

    #[inline]
    fn seg_dist2(&self, i: usize, x: f64, y: f64) -> (f64, f64) {
        let (p, d) = (self.pts[i], self.dir[i]);
        let (rx, ry) = (x - p[0], y - p[1]);
        let t = (rx * d[0] + ry * d[1]).clamp(0.0, self.len[i]);
        let (ex, ey) = (rx - t * d[0], ry - t * d[1]);
        (ex * ex + ey * ey, t)
    }

    fn projection_on(&self, i: usize, x: f64, y: f64) -> Projection {
        let n = self.pts.len();
        let (p, d) = (self.pts[i], self.dir[i]);
        let (rx, ry) = (x - p[0], y - p[1]);
        let t = (rx * d[0] + ry * d[1]).clamp(0.0, self.len[i]);
        let offset = d[0] * ry - d[1] * rx;
        let f = t / self.len[i];
        let j = (i + 1) % n;
        Projection {
            s: self.cum[i] + t,
            offset,
            heading: self.heading[i],
            segment: i,
            w_left: self.w_left[i] + f * (self.w_left[j] - self.w_left[i]),
            w_right: self.w_right[i] + f * (self.w_right[j] - self.w_right[i]),
        }
    }

    /// Project `(x, y)` onto the centreline, walking from segment `hint` to the locally nearest
    /// segment (see the module docs). `hint` out of range is taken modulo the segment count.
    pub fn project(&self, x: f64, y: f64, hint: usize) -> Projection {
        let n = self.pts.len();
        let mut i = hint % n;
        let mut best = self.seg_dist2(i, x, y).0;
        // Walk forwards while it gets nearer, then backwards.
        let mut steps = 0;
        loop {
            let j = (i + 1) % n;
            let d = self.seg_dist2(j, x, y).0;
            if d < best && steps < n {
                best = d;
                i = j;
                steps += 1;
            } else {
                break;
            }
        }
        loop {
            let j = (i + n - 1) % n;
            let d = self.seg_dist2(j, x, y).0;
            if d < best && steps < n {
                best = d;
                i = j;
                steps += 1;
            } else {
                break;
            }
        }
        self.projection_on(i, x, y)
    }

    /// Project onto the globally nearest segment (O(n); for a first fix without a hint).
    pub fn project_global(&self, x: f64, y: f64) -> Projection {
        let mut best = (f64::MAX, 0);
        for i in 0..self.pts.len() {
            let d = self.seg_dist2(i, x, y).0;
            if d < best.0 {
                best = (d, i);
            }
        }
        self.projection_on(best.1, x, y)
    }

    fn build_raster(&self) -> Raster {
        let [bx0, by0, bx1, by1] = self.bbox;
        let nx = ((bx1 - bx0) / CELL).ceil() as usize;
        let ny = ((by1 - by0) / CELL).ceil() as usize;
        let mut sdf = vec![-1.0f32; nx * ny];
        let mut best = vec![f64::MAX; nx * ny];
        let n = self.pts.len();
        for i in 0..n {
            let (a, b) = (self.pts[i], self.pts[(i + 1) % n]);
            let band = self.w_left[i]
                .max(self.w_right[i])
                .max(self.w_left[(i + 1) % n])
                .max(self.w_right[(i + 1) % n])
                + 0.3;
            let cx0 = (((a[0].min(b[0]) - band - bx0) / CELL).floor().max(0.0)) as usize;
            let cx1 = (((a[0].max(b[0]) + band - bx0) / CELL).ceil() as usize).min(nx);
            let cy0 = (((a[1].min(b[1]) - band - by0) / CELL).floor().max(0.0)) as usize;
            let cy1 = (((a[1].max(b[1]) + band - by0) / CELL).ceil() as usize).min(ny);
            for cy in cy0..cy1 {
                let y = by0 + (cy as f64 + 0.5) * CELL;
                for cx in cx0..cx1 {
                    let x = bx0 + (cx as f64 + 0.5) * CELL;
                    let (d2, _) = self.seg_dist2(i, x, y);
                    let k = cy * nx + cx;
                    if d2 < best[k] && d2 <= band * band {
                        best[k] = d2;
                        sdf[k] = self.projection_on(i, x, y).margin() as f32;
                    }
                }
            }
        }
        let mask = sdf.iter().map(|&d| (d > 0.0) as u8).collect();
        Raster { x0: bx0, y0: by0, inv_cell: 1.0 / CELL, nx, ny, sdf, mask }
    }
}

impl fmt::Display for Track {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({} points, {:.1} m)", self.name, self.pts.len(), self.length())
    }
}

/// The first pair of non-adjacent segments of the closed polyline that cross, if any
/// (O(n²) with a bounding-box reject; fine for a few thousand points).
fn first_crossing(pts: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = pts.len();
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue;
            }
            let (c, d) = (pts[j], pts[(j + 1) % n]);
            if a[0].max(b[0]) < c[0].min(d[0])
                || c[0].max(d[0]) < a[0].min(b[0])
                || a[1].max(b[1]) < c[1].min(d[1])
                || c[1].max(d[1]) < a[1].min(b[1])
            {
                continue;
            }
            let (d1, d2) = (cross(a, b, c), cross(a, b, d));
            let (d3, d4) = (cross(c, d, a), cross(c, d, b));
            if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
                return Some((i, j));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(w: f64) -> Track {
        let pts = vec![[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        Track::new("square", pts, vec![w; 4], vec![w; 4]).unwrap()
    }

    #[test]
    fn projection_known_answers_on_a_square() {
        let t = square(1.0);
        assert_eq!(t.length(), 40.0);
        let p = t.project(3.0, 0.5, 0);
        assert_eq!((p.s, p.offset, p.segment), (3.0, 0.5, 0));
        assert!(p.on_track() && (p.margin() - 0.5).abs() < 1e-12);
        // Right of the direction of travel is negative; 1.5 m out is off the track.
        let p = t.project(3.0, -1.5, 0);
        assert_eq!(p.offset, -1.5);
        assert!(!p.on_track());
        // Second side, heading north.
        let p = t.project(10.2, 4.0, 0);
        assert_eq!(p.segment, 1);
        assert!((p.s - 14.0).abs() < 1e-12 && (p.offset + 0.2).abs() < 1e-12);
        assert!((p.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // The hinted walk agrees with the global search everywhere along a lap.
        let mut hint = 0;
        for k in 0..400 {
            let s = k as f64 * 0.1;
            if !(0.5..9.5).contains(&(s % 10.0)) {
                continue; // at a corner the nearest side is ambiguous
            }
            let (c, h) = t.at(s);
            let (x, y) = (c[0] - 0.3 * h.sin(), c[1] + 0.3 * h.cos());
            let p = t.project(x, y, hint);
            let g = t.project_global(x, y);
            assert_eq!(p.segment, g.segment, "s = {s}");
            assert!((p.offset - 0.3).abs() < 1e-9, "{s}: {p:?}");
            hint = p.segment;
        }
    }

    #[test]
    fn builtin_tracks_have_the_documented_size() {
        let o = Track::oval();
        assert!((o.length() - (16.0 + 7.0 * std::f64::consts::PI)).abs() < 1.0, "{}", o.length());
        let c = Track::circuit();
        assert!((c.length() - 100.0).abs() < 2.0, "{}", c.length());
        for t in [&o, &c] {
            let (p0, h0) = t.start();
            let p = t.project(p0[0], p0[1], 0);
            assert!(p.s.abs() < 1e-9 && p.offset.abs() < 1e-9 && p.on_track());
            assert!(h0.abs() < 0.15, "both start heading about east: {h0}");
            // The raster agrees with the projection on and off the track.
            let mut hint = 0;
            for k in 0..(t.length() / 0.5) as usize {
                let (c, h) = t.at(k as f64 * 0.5);
                for (off, on) in [(0.0, true), (0.6, true), (-0.6, true), (0.9, false), (-0.9, false)] {
                    let (x, y) = (c[0] - off * h.sin(), c[1] + off * h.cos());
                    let r = t.raster().at(x, y);
                    let p = t.project(x, y, hint);
                    assert_eq!(p.on_track(), on, "{} s = {}: {p:?}", t.name(), k as f64 * 0.5);
                    assert_eq!(r > 0.0, on, "{} s = {} off = {off}: raster {r}", t.name(), k as f64 * 0.5);
                    assert!((r as f64 - p.margin()).abs() < 0.06, "{r} vs {}", p.margin());
                }
                hint = t.project(c[0], c[1], hint).segment;
            }
        }
    }

    #[test]
    fn csv_reads_the_racetrack_database_format_and_rejects_bad_files() {
        let good = "# x_m,y_m,w_tr_right_m,w_tr_left_m\n0,0,1,1\n10,0,1,1.5\n10,10,1,1\n0,10,1,1\n0,0,1,1\n";
        let t = Track::parse_csv("good.csv", good, 1.0).unwrap();
        assert_eq!(t.len(), 4, "the closing duplicate point is dropped");
        assert_eq!(t.length(), 40.0);
        let t = Track::parse_csv("good.csv", good, 0.1).unwrap();
        assert!((t.length() - 4.0).abs() < 1e-12);
        let cases = [
            ("0,0,1\n", "good.csv:1: expected 4 comma-separated fields"),
            ("0,0,1,1\n1,x,1,1\n", "bad.csv:2: field y_m is not a finite number: \"x\""),
            ("0,0,1,1\n1,0,1,0\n", "bad.csv:2: field w_tr_left_m must be positive, got 0"),
            ("0,0,1,1\n1,0,1,1\n", "bad.csv: a track needs at least 4 centreline points, got 2"),
            ("0,0,1,1\n10,10,1,1\n10,0,1,1\n0,10,1,1\n", "bad.csv: the centreline crosses itself"),
            ("0,0,1,1\n0,0,1,1\n1,1,1,1\n1,0,1,1\n", "bad.csv: points 0 and 1 coincide"),
        ];
        for (text, want) in cases {
            let want = want.replace("good.csv", "bad.csv");
            let e = Track::parse_csv("bad.csv", text, 1.0).unwrap_err().to_string();
            assert!(e.starts_with(&want), "{e:?} should start with {want:?}");
        }
        let e = Track::from_csv(Path::new("/nonexistent/track.csv"), 1.0).unwrap_err().to_string();
        assert!(e.starts_with("/nonexistent/track.csv: cannot read"), "{e}");
    }
}
