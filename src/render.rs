//! Headless rendering of particles and walls to PNG images.
//!
//! An orthographic camera ([`View`]) looks at the scene; [`render`] rasterises it in software
//! into an [`Image`], which [`Image::write_png`] writes atomically.
//!
//! What is drawn, in this order, on a white background:
//! 1. **Particles** as shaded spheres: each disc is lit by a light at the viewer (Lambert
//!    shading, darker towards the rim) and depth-tested per pixel against the sphere's front
//!    surface, so nearer particles hide farther ones whatever their order in the arrays. The
//!    colour is the particle's speed through a viridis colormap scaled to `[0, max_speed]`.
//!    A particle smaller than a pixel still covers the pixel holding its centre.
//! 2. **Wall faces** as a light translucent tint, blended only where the face is nearer than the
//!    particle already there (walls never hide particles in front of them, and they do not
//!    write depth).
//! 3. **Wall edges** as thin (one pixel) dark lines, drawn with a DDA line rasteriser and
//!    depth-tested against the particles (with a bias of one pixel's width in world units), so
//!    edges behind particles are hidden and edges in front of them are drawn.
//!
//! Polygons draw their outline, meshes every triangle's outline, planes a square of half-size
//! `plane_extent` around their point (or nothing when `plane_extent` is not positive).
//!
//! [`Image::draw_legend`] then adds the legend: the simulated time and a colour bar with the
//! quantity, its units and its scale ([`Legend::speed`] for the speed colouring, whose top is
//! [`speed_scale`]), in a built-in bitmap font (no font library).

mod colormap;
mod font;
mod legend;

use std::path::Path;

use colormap::{to_byte, viridis};
use dem_runtime::{DemError, ParticleStates, Result, Wall, WallShape};
use glam::DVec3;
pub use legend::Legend;

/// Relative margin that [`View::fit`] leaves around the box.
const FIT_MARGIN: f64 = 0.05;
/// Smallest radius, in pixels, of a drawn disc: enough to reach the centre of the pixel that
/// holds the particle's centre (half a pixel's diagonal), so tiny particles stay visible.
const MIN_REACH_PX: f64 = std::f64::consts::FRAC_1_SQRT_2;
/// Brightness of a sphere's rim relative to its centre (the ambient part of the shading).
const AMBIENT: f64 = 0.35;
/// Wall face tint and its opacity.
const WALL_FILL: [f64; 3] = [0.55, 0.62, 0.75];
const WALL_FILL_ALPHA: f64 = 0.12;
/// Wall edge colour.
const WALL_EDGE: [u8; 3] = [40, 40, 40];

/// Camera for an orthographic view.
///
/// World point `p` lands at pixel column `width_px / 2 + (p − center)·right · s` and row
/// `height_px / 2 − (p − center)·up · s` (row 0 at the top), with `s = width_px / (2 half_width)`
/// pixels per world unit; pixels are square, so the visible half-height is
/// `half_width · height_px / width_px`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Direction from the scene towards the viewer (normalised on use; zero or non-finite means
    /// `+z`).
    pub eye_direction: [f64; 3],
    /// Up direction of the picture; only its part perpendicular to `eye_direction` counts (when
    /// that is zero, any direction perpendicular to `eye_direction` is used).
    pub up: [f64; 3],
    /// World point at the centre of the picture.
    pub center: [f64; 3],
    /// World distance visible from the centre to the left or right edge (must be positive and
    /// finite, or nothing but the background is drawn).
    pub half_width: f64,
    /// Image width in pixels.
    pub width_px: u32,
    /// Image height in pixels.
    pub height_px: u32,
}

impl View {
    /// A view along `eye_direction` (from the scene towards the viewer) with `up` upwards that
    /// frames the axis-aligned box `[min, max]` whole, with a margin of 5 % of its projected
    /// size on the tighter side.
    ///
    /// A box that projects to a point (e.g. `min == max`) gets `half_width = 1`; a non-finite
    /// box centre is replaced by the origin.
    pub fn fit(
        min: [f64; 3],
        max: [f64; 3],
        eye_direction: [f64; 3],
        up: [f64; 3],
        width_px: u32,
        height_px: u32,
    ) -> View {
        let (right, up_axis, _) = basis(eye_direction, up);
        let lo = DVec3::from_array(min);
        let hi = DVec3::from_array(max);
        let mut center = (lo + hi) * 0.5;
        if !center.is_finite() {
            center = DVec3::ZERO;
        }
        let half = (hi - lo).abs() * 0.5;
        // Projected half-extents of the box: the largest |(corner − centre)·axis| over corners.
        let extent_x = half.dot(right.abs());
        let extent_y = half.dot(up_axis.abs());
        let aspect = f64::from(width_px.max(1)) / f64::from(height_px.max(1));
        let mut half_width = extent_x.max(extent_y * aspect) * (1.0 + FIT_MARGIN);
        if !(half_width.is_finite() && half_width > 0.0) {
            half_width = 1.0;
        }
        View {
            eye_direction,
            up,
            center: center.to_array(),
            half_width,
            width_px,
            height_px,
        }
    }

    /// Where world point `p` lands: `[column, row, depth]`, with the column and row in pixels
    /// (continuous; pixel `(i, j)` spans `[i, i + 1) × [j, j + 1)`, row 0 at the top) and the
    /// depth in world units along the eye direction from `center` (larger is nearer the
    /// viewer). `None` when the view is unusable (see [`View::half_width`]).
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 3]> {
        Camera::new(self).map(|c| c.project(DVec3::from_array(p)).to_array())
    }
}

/// The camera frame of a [`View`], ready to project.
struct Camera {
    right: DVec3,
    up: DVec3,
    toward: DVec3,
    center: DVec3,
    /// Pixels per world unit.
    scale: f64,
    /// Image centre in pixels.
    mid: [f64; 2],
}

impl Camera {
    fn new(view: &View) -> Option<Camera> {
        let center = DVec3::from_array(view.center);
        let scale = f64::from(view.width_px) / (2.0 * view.half_width);
        if !(center.is_finite() && scale.is_finite() && scale > 0.0) || view.height_px == 0 {
            return None;
        }
        let (right, up, toward) = basis(view.eye_direction, view.up);
        Some(Camera {
            right,
            up,
            toward,
            center,
            scale,
            mid: [
                f64::from(view.width_px) * 0.5,
                f64::from(view.height_px) * 0.5,
            ],
        })
    }

    /// Column, row (pixels) and depth (world units, larger is nearer) of `p`.
    fn project(&self, p: DVec3) -> DVec3 {
        let d = p - self.center;
        DVec3::new(
            self.mid[0] + d.dot(self.right) * self.scale,
            self.mid[1] - d.dot(self.up) * self.scale,
            d.dot(self.toward),
        )
    }
}

/// Orthonormal right-handed camera axes `(right, up, toward the viewer)`.
fn basis(eye_direction: [f64; 3], up: [f64; 3]) -> (DVec3, DVec3, DVec3) {
    let toward = DVec3::from_array(eye_direction)
        .try_normalize()
        .unwrap_or(DVec3::Z);
    let up_in = DVec3::from_array(up);
    let perpendicular = up_in - toward * up_in.dot(toward);
    let up_axis = if up_in.is_finite() && perpendicular.length() > 1e-9 * up_in.length() {
        perpendicular.try_normalize()
    } else {
        None
    }
    .unwrap_or_else(|| toward.any_orthonormal_vector());
    (up_axis.cross(toward), up_axis, toward)
}

/// An 8-bit RGB raster.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Pixels row by row from the top, left to right, three bytes (red, green, blue) each:
    /// `width · height · 3` bytes.
    pub rgb: Vec<u8>,
}

impl Image {
    /// A white image.
    pub fn blank(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            rgb: vec![255; width as usize * height as usize * 3],
        }
    }

    /// The colour of pixel `(x, y)` (column, row from the top), `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = (y as usize * self.width as usize + x as usize) * 3;
        self.rgb.get(i..i + 3).map(|p| [p[0], p[1], p[2]])
    }

    /// The image encoded as PNG (8-bit RGB).
    fn encode_png(&self) -> std::result::Result<Vec<u8>, String> {
        let expected = self.width as usize * self.height as usize * 3;
        if self.rgb.len() != expected {
            return Err(format!(
                "image of {}×{} pixels has {} bytes of RGB, expected {expected}",
                self.width,
                self.height,
                self.rgb.len()
            ));
        }
        let mut bytes = Vec::new();
        let mut encoder = png::Encoder::new(&mut bytes, self.width, self.height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        encoder.set_compression(png::Compression::Fast);
        let mut writer = encoder.write_header().map_err(|e| e.to_string())?;
        writer
            .write_image_data(&self.rgb)
            .map_err(|e| e.to_string())?;
        writer.finish().map_err(|e| e.to_string())?;
        Ok(bytes)
    }

    /// Writes the image as a PNG file (8-bit RGB), atomically: readers see the old file or the
    /// whole new one.
    ///
    /// # Errors
    /// [`DemError::Io`] naming `path` when the image cannot be encoded (an empty image, or `rgb`
    /// of the wrong length) or the file cannot be written.
    pub fn write_png(&self, path: &Path) -> Result<()> {
        let bytes = self.encode_png().map_err(|message| DemError::Io {
            path: path.display().to_string(),
            source: std::io::Error::other(format!("PNG encoding: {message}")),
        })?;
        dem_runtime::write_atomically(path, &bytes)
    }
}

/// Renders particles as shaded spheres coloured by speed, and walls as a translucent tint with
/// thin dark edges, on a white background (see the [module docs](self) for the details).
///
/// * `state`: particles; those with a non-finite position, or a radius that is not positive and
///   finite, are skipped; a missing velocity counts as zero.
/// * `walls`, `wall_offsets`: wall `w` is drawn shifted by `wall_offsets[w]` (its displacement
///   since time 0, e.g. from `Simulation::wall_offsets`; missing offsets count as zero).
/// * `max_speed`: the speed drawn with the colormap's top colour (yellow); slower particles
///   run down to dark purple at rest and faster ones are clamped. `None`, or a value that is
///   not positive and finite, uses the largest speed in `state` (or 1 when all are at rest):
///   [`speed_scale`] says which, for the legend ([`Image::draw_legend`] with [`Legend::speed`]).
/// * `plane_extent`: half-size of the square drawn for each plane wall, around its point;
///   planes are skipped when it is not positive and finite.
///
/// Runs on one thread in time about linear in the number of particles plus the pixels they
/// cover; particles are sorted nearest first when their discs are large, so hidden pixels cost
/// little (in a release build, 100 000 particles at 1200 × 900 take about 60 ms, 4 million
/// about 0.7 s). A view that is unusable (zero size, non-positive `half_width`) gives a blank
/// image of its size.
pub fn render(
    state: &ParticleStates,
    walls: &[Wall],
    wall_offsets: &[[f64; 3]],
    view: &View,
    max_speed: Option<f64>,
    plane_extent: f64,
) -> Image {
    let mut target = Target {
        image: Image::blank(view.width_px, view.height_px),
        depth: vec![f32::NEG_INFINITY; view.width_px as usize * view.height_px as usize],
        width: view.width_px as usize,
        height: view.height_px as usize,
    };
    let Some(camera) = Camera::new(view) else {
        return target.image;
    };
    draw_particles(&mut target, &camera, state, max_speed);
    let polygons = wall_polygons(walls, wall_offsets, plane_extent, &camera);
    for polygon in &polygons {
        for k in 1..polygon.len().saturating_sub(1) {
            target.fill_triangle([polygon[0], polygon[k], polygon[k + 1]]);
        }
    }
    let bias = 1.0 / camera.scale;
    for polygon in &polygons {
        match polygon.len() {
            0 | 1 => {}
            2 => target.line(polygon[0], polygon[1], bias),
            n => {
                for k in 0..n {
                    target.line(polygon[k], polygon[(k + 1) % n], bias);
                }
            }
        }
    }
    target.image
}

/// The image being drawn and its depth buffer (larger is nearer; `-∞` where empty).
struct Target {
    image: Image,
    depth: Vec<f32>,
    width: usize,
    height: usize,
}

impl Target {
    /// The range of pixel indices along an axis of `size` pixels whose centres lie in
    /// `[lo, hi]`, or `None` when empty.
    fn span(lo: f64, hi: f64, size: usize) -> Option<(usize, usize)> {
        let first = (lo - 0.5).ceil().max(0.0);
        let last = (hi - 0.5).floor().min(size as f64 - 1.0);
        // Also false for NaN bounds.
        (first <= last).then_some((first as usize, last as usize))
    }

    /// Blends the wall tint over the pixels of a triangle (pixel coordinates and depth) where
    /// the triangle is nearer than what is there; the depth buffer is not written.
    fn fill_triangle(&mut self, [a, b, c]: [DVec3; 3]) {
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        // Skips triangles seen edge-on (their edges are still drawn) and NaN.
        if area.is_nan() || area.abs() <= 1e-9 {
            return;
        }
        let Some((x0, x1)) = Self::span(a.x.min(b.x).min(c.x), a.x.max(b.x).max(c.x), self.width)
        else {
            return;
        };
        let Some((y0, y1)) = Self::span(a.y.min(b.y).min(c.y), a.y.max(b.y).max(c.y), self.height)
        else {
            return;
        };
        let inverse = 1.0 / area;
        let edge =
            |p: DVec3, q: DVec3, x: f64, y: f64| (q.x - p.x) * (y - p.y) - (q.y - p.y) * (x - p.x);
        for j in y0..=y1 {
            let y = j as f64 + 0.5;
            for i in x0..=x1 {
                let x = i as f64 + 0.5;
                let wa = edge(b, c, x, y) * inverse;
                let wb = edge(c, a, x, y) * inverse;
                let wc = edge(a, b, x, y) * inverse;
                if wa < 0.0 || wb < 0.0 || wc < 0.0 {
                    continue;
                }
                let z = (wa * a.z + wb * b.z + wc * c.z) as f32;
                let index = j * self.width + i;
                if z >= self.depth[index] {
                    let pixel = &mut self.image.rgb[index * 3..index * 3 + 3];
                    for (channel, tint) in pixel.iter_mut().zip(WALL_FILL) {
                        let old = f64::from(*channel) / 255.0;
                        *channel = to_byte(old + (tint - old) * WALL_FILL_ALPHA);
                    }
                }
            }
        }
    }

    /// Draws the segment `a`–`b` (pixel coordinates and depth) in the edge colour where it is
    /// no more than `bias` behind the particles; the depth buffer is not written.
    fn line(&mut self, a: DVec3, b: DVec3, bias: f64) {
        let Some((a, b)) = clip(a, b, self.width as f64, self.height as f64) else {
            return;
        };
        let d = b - a;
        // One sample per pixel step along the major axis (the segment is clipped, so at most
        // about width + height samples).
        let steps = d.x.abs().max(d.y.abs()).ceil().max(1.0) as usize;
        let last_x = self.width - 1;
        let last_y = self.height - 1;
        for s in 0..=steps {
            let p = a + d * (s as f64 / steps as f64);
            let i = (p.x.floor().max(0.0) as usize).min(last_x);
            let j = (p.y.floor().max(0.0) as usize).min(last_y);
            let index = j * self.width + i;
            if p.z + bias >= f64::from(self.depth[index]) {
                self.image.rgb[index * 3..index * 3 + 3].copy_from_slice(&WALL_EDGE);
            }
        }
    }
}

/// The part of segment `a`–`b` inside `[0, width] × [0, height]` (Liang–Barsky), depth
/// interpolated; `None` when it misses the rectangle or is not finite.
fn clip(a: DVec3, b: DVec3, width: f64, height: f64) -> Option<(DVec3, DVec3)> {
    if !(a.is_finite() && b.is_finite()) {
        return None;
    }
    let d = b - a;
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for (p, q) in [
        (-d.x, a.x),
        (d.x, width - a.x),
        (-d.y, a.y),
        (d.y, height - a.y),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
        }
    }
    (t0 <= t1).then(|| (a + d * t0, a + d * t1))
}

/// The speed of particle `i` (zero when its velocity is missing).
fn particle_speed(state: &ParticleStates, i: usize) -> f64 {
    state
        .velocities
        .get(i)
        .map_or(0.0, |v| DVec3::from_array(*v).length())
}

/// The speed [`render`] draws with the colour map's top colour, for its `max_speed` argument:
/// `max_speed` when it is positive and finite, else the largest finite speed of the particles
/// in `state` (those with a position and a radius), or 1 when all are at rest. The colour bar of
/// [`Legend::speed`] runs from 0 to it.
pub fn speed_scale(state: &ParticleStates, max_speed: Option<f64>) -> f64 {
    let count = state.positions.len().min(state.radii.len());
    let top = match max_speed {
        Some(s) if s.is_finite() && s > 0.0 => s,
        _ => (0..count)
            .map(|i| particle_speed(state, i))
            .filter(|s| s.is_finite())
            .fold(0.0, f64::max),
    };
    if top > 0.0 { top } else { 1.0 }
}

/// Mean disc area, in pixels, above which [`draw_particles`] sorts the particles nearest first:
/// then most pixels of farther particles fail the cheap depth test, which pays for the sort.
const SORT_ABOVE_PX2: f64 = 16.0;

/// Draws every particle as a depth-tested shaded disc.
fn draw_particles(
    target: &mut Target,
    camera: &Camera,
    state: &ParticleStates,
    max_speed: Option<f64>,
) {
    let count = state.positions.len().min(state.radii.len());
    let speed = |i: usize| particle_speed(state, i);
    let top = speed_scale(state, max_speed);
    let (width, height) = (target.width, target.height);
    let mut draw = |i: usize| {
        let radius = state.radii[i];
        let centre = camera.project(DVec3::from_array(state.positions[i]));
        let reach = (radius * camera.scale).max(MIN_REACH_PX);
        if !(centre.is_finite() && radius.is_finite() && radius > 0.0 && reach.is_finite()) {
            return;
        }
        // The sphere's nearest point: where the depth buffer is at least as near, no pixel of
        // this disc can win.
        let front = (centre.z + radius) as f32;
        let t = speed(i) / top;
        let colour = viridis(if t.is_nan() { 1.0 } else { t });
        let Some((y0, y1)) = Target::span(centre.y - reach, centre.y + reach, height) else {
            return;
        };
        let reach2 = reach * reach;
        let inverse_reach2 = 1.0 / reach2;
        for j in y0..=y1 {
            let dy = j as f64 + 0.5 - centre.y;
            let rest = reach2 - dy * dy;
            if rest < 0.0 {
                continue;
            }
            let half = rest.sqrt();
            let Some((x0, x1)) = Target::span(centre.x - half, centre.x + half, width) else {
                continue;
            };
            let row = j * width;
            for k in x0..=x1 {
                let index = row + k;
                if front <= target.depth[index] {
                    continue;
                }
                let dx = k as f64 + 0.5 - centre.x;
                // The sphere's normal towards the viewer, which is also the light direction.
                let nz = (1.0 - ((dx * dx + dy * dy) * inverse_reach2).min(1.0)).sqrt();
                let z = (centre.z + radius * nz) as f32;
                if z > target.depth[index] {
                    target.depth[index] = z;
                    let shade = AMBIENT + (1.0 - AMBIENT) * nz;
                    let pixel = &mut target.image.rgb[index * 3..index * 3 + 3];
                    for (channel, c) in pixel.iter_mut().zip(colour) {
                        *channel = to_byte(c * shade);
                    }
                }
            }
        }
    };
    let mean_area = (0..count)
        .map(|i| {
            let reach = (state.radii[i] * camera.scale).max(MIN_REACH_PX);
            if reach.is_finite() {
                reach * reach
            } else {
                0.0
            }
        })
        .sum::<f64>()
        * std::f64::consts::PI
        / count.max(1) as f64;
    if mean_area > SORT_ABOVE_PX2 {
        let mut order: Vec<(f64, usize)> = (0..count)
            .map(|i| {
                let z = camera.project(DVec3::from_array(state.positions[i])).z + state.radii[i];
                (z, i)
            })
            .collect();
        // Nearest first (NaN depths go wherever; such particles are skipped).
        order.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
        order.into_iter().for_each(|(_, i)| draw(i));
    } else {
        (0..count).for_each(draw);
    }
}

/// Every wall's outline polygons (polygon, mesh triangles, plane squares), shifted by its
/// offset and projected to pixel coordinates and depth.
fn wall_polygons(
    walls: &[Wall],
    offsets: &[[f64; 3]],
    plane_extent: f64,
    camera: &Camera,
) -> Vec<Vec<DVec3>> {
    let mut polygons = Vec::new();
    for (w, wall) in walls.iter().enumerate() {
        let offset = DVec3::from_array(offsets.get(w).copied().unwrap_or([0.0; 3]));
        let mut add = |vertices: &mut dyn Iterator<Item = DVec3>| {
            polygons.push(
                vertices
                    .map(|v| camera.project(v + offset))
                    .collect::<Vec<_>>(),
            );
        };
        match &wall.shape {
            WallShape::Plane { point, normal } => {
                let Some(n) = DVec3::from_array(*normal).try_normalize() else {
                    continue;
                };
                if !(plane_extent.is_finite() && plane_extent > 0.0) {
                    continue;
                }
                let u = n.any_orthonormal_vector() * plane_extent;
                let v = n.cross(u);
                let p = DVec3::from_array(*point);
                add(&mut [p - u - v, p + u - v, p + u + v, p - u + v].into_iter());
            }
            WallShape::Polygon { vertices } => {
                add(&mut vertices.iter().map(|v| DVec3::from_array(*v)));
            }
            WallShape::Mesh { triangles } => {
                for t in triangles {
                    add(&mut t.iter().map(|v| DVec3::from_array(*v)));
                }
            }
        }
    }
    polygons
}

#[cfg(test)]
mod tests;
