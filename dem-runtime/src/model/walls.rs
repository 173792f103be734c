//! Walls: infinite planes (half-spaces), bounded convex polygons (triangles, quads) and triangle
//! meshes (e.g. read from STL), each a rigid body with a prescribed translation velocity.
//!
//! Mesh triangles go through a spatial search: each mesh has a uniform grid in its own frame in
//! which every triangle is registered in the cells its bounding box, widened by the largest
//! particle radius, overlaps; a particle tests only the triangles of its own cell.

use glam::DVec3;

use crate::error::{DemError, Limit, Result};

/// Most vertices of one polygon element (the device stores four).
pub const MAX_POLYGON_VERTICES: usize = 4;

/// Geometry of a wall.
#[derive(Debug, Clone, PartialEq)]
pub enum WallShape {
    /// The half-space `normal · (x − point) ≥ 0` is free; particles are pushed back into it.
    Plane {
        /// A point on the plane.
        point: [f64; 3],
        /// Normal pointing into the free side (normalised on use).
        normal: [f64; 3],
    },
    /// A planar convex polygon of 3 or 4 vertices, touched from either side on its face, its
    /// edges and its vertices.
    Polygon {
        /// Vertices in order around the polygon.
        vertices: Vec<[f64; 3]>,
    },
    /// Triangles touched from either side; where triangles meet, a sphere gets one contact per
    /// edge or vertex point and none from edges next to a face it touches.
    Mesh {
        /// The triangles' vertices.
        triangles: Vec<[[f64; 3]; 3]>,
    },
}

/// A wall: a shape, a wall material and a prescribed translation velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct Wall {
    /// Geometry at time 0.
    pub shape: WallShape,
    /// Index into the scene's wall materials.
    pub material: usize,
    /// Translation velocity in m/s (changeable during a run).
    pub velocity: [f64; 3],
}

impl Wall {
    /// A fixed half-space wall.
    pub fn plane(point: [f64; 3], normal: [f64; 3], material: usize) -> Wall {
        Wall {
            shape: WallShape::Plane { point, normal },
            material,
            velocity: [0.0; 3],
        }
    }

    /// A fixed convex polygon wall.
    pub fn polygon(vertices: Vec<[f64; 3]>, material: usize) -> Wall {
        Wall {
            shape: WallShape::Polygon { vertices },
            material,
            velocity: [0.0; 3],
        }
    }

    /// A fixed triangle-mesh wall.
    pub fn mesh(triangles: Vec<[[f64; 3]; 3]>, material: usize) -> Wall {
        Wall {
            shape: WallShape::Mesh { triangles },
            material,
            velocity: [0.0; 3],
        }
    }

    /// A fixed mesh wall read from an STL file (ASCII or binary), each vertex scaled by `scale`
    /// and then shifted by `offset` (e.g. `scale = 1e-3` for a file in millimetres).
    ///
    /// # Errors
    /// [`DemError::Io`] when the file cannot be read, [`DemError::Stl`] when it is malformed.
    pub fn from_stl(
        path: &std::path::Path,
        scale: f64,
        offset: [f64; 3],
        material: usize,
    ) -> Result<Wall> {
        let bytes = std::fs::read(path).map_err(|e| DemError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        let triangles = read_stl(&bytes, &path.display().to_string())?
            .into_iter()
            .map(|t| t.map(|v| std::array::from_fn(|a| v[a] * scale + offset[a])))
            .collect();
        Ok(Wall::mesh(triangles, material))
    }

    /// The same wall moving at `velocity`.
    pub fn moving(mut self, velocity: [f64; 3]) -> Wall {
        self.velocity = velocity;
        self
    }
}

/// Triangles of an STL file (ASCII or binary) as f64 vertices.
///
/// # Errors
/// [`DemError::Stl`] naming the source and what is wrong (truncation, bad syntax, non-finite or
/// degenerate triangles, an empty file).
pub fn read_stl(bytes: &[u8], source: &str) -> Result<Vec<[[f64; 3]; 3]>> {
    let stl = |problem: String| DemError::Stl {
        file: source.to_string(),
        problem,
        source: None,
    };
    let reader_error = |problem: String, e: std::io::Error| DemError::Stl {
        file: source.to_string(),
        problem,
        source: Some(e),
    };
    let mut cursor = std::io::Cursor::new(bytes);
    let reader = stl_io::create_stl_reader(&mut cursor)
        .map_err(|e| reader_error("not a readable STL file".into(), e))?;
    let mut triangles = Vec::new();
    for (k, t) in reader.enumerate() {
        let t = t.map_err(|e| reader_error(format!("triangle {k}"), e))?;
        let v = t.vertices.map(|p| p.0.map(f64::from));
        if v.iter().flatten().any(|x| !x.is_finite()) {
            return Err(stl(format!("triangle {k} has a non-finite vertex: {v:?}")));
        }
        triangles.push(v);
    }
    if triangles.is_empty() {
        return Err(stl("no triangles".into()));
    }
    Ok(triangles)
}

/// Element kinds as the device reads them.
const KIND_PLANE: u32 = 0;
const KIND_POLYGON: u32 = 1;
const KIND_MESH: u32 = 2;

/// The spatial grid of one mesh, in the mesh's own frame.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct MeshGrid {
    pub origin: [f64; 3],
    pub cell: f64,
    pub dims: [u32; 3],
    /// Index of this grid's first entry in the shared `cell_start`.
    pub cell_offset: u32,
    pub body: u32,
}

impl MeshGrid {
    /// The cell of point `p`, if inside the grid (the device's lookup, for tests).
    #[cfg(test)]
    pub fn cell_of(&self, p: [f64; 3]) -> Option<usize> {
        let mut idx = [0usize; 3];
        for a in 0..3 {
            let c = ((p[a] - self.origin[a]) / self.cell).floor();
            if !(c >= 0.0 && c < f64::from(self.dims[a])) {
                return None;
            }
            idx[a] = c as usize;
        }
        let [nx, ny, _] = self.dims.map(|d| d as usize);
        Some(self.cell_offset as usize + (idx[2] * ny + idx[1]) * nx + idx[0])
    }
}

/// Cells a mesh grid aims for per triangle: enough that a particle's cell holds few triangles.
const CELLS_PER_TRIANGLE: f64 = 8.0;
/// Most cells of one mesh grid.
const MAX_MESH_CELLS: f64 = (1u64 << 22) as f64;

/// Reals per element (6 × 4) and the element's info word; planes and polygons first (the
/// `loose` elements every particle tests), then the triangles of every mesh with their grids.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct WallElements {
    pub geometry: Vec<[f64; 4]>,
    pub info: Vec<[u32; 4]>,
    pub velocities: Vec<[f64; 4]>,
    pub loose: usize,
    pub grids: Vec<MeshGrid>,
    /// Per grid cell (all grids, one extra entry per grid), the first index into `cell_items`.
    pub cell_start: Vec<u32>,
    /// Element ids, ascending within each cell.
    pub cell_items: Vec<u32>,
}

impl WallElements {
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.info.len()
    }
}

fn invalid(field: String, value: String, limit: impl Into<Limit>) -> DemError {
    DemError::InvalidInput {
        field,
        value,
        limit: limit.into(),
    }
}

/// Validates walls and lays them out for the device, one body per wall; `max_radius` sizes
/// the mesh grids' margins.
pub(crate) fn wall_elements(
    walls: &[Wall],
    wall_materials: usize,
    max_radius: f64,
) -> Result<WallElements> {
    let mut out = WallElements {
        geometry: Vec::new(),
        info: Vec::new(),
        velocities: Vec::new(),
        loose: 0,
        grids: Vec::new(),
        cell_start: Vec::new(),
        cell_items: Vec::new(),
    };
    for (w, wall) in walls.iter().enumerate() {
        if wall.material >= wall_materials {
            return Err(invalid(
                format!("walls[{w}].material"),
                wall.material.to_string(),
                Limit::Index {
                    count: wall_materials,
                    of: "wall materials",
                },
            ));
        }
        if wall.velocity.iter().any(|v| !v.is_finite()) {
            return Err(invalid(
                format!("walls[{w}].velocity"),
                format!("{:?}", wall.velocity),
                Limit::Finite,
            ));
        }
        let [vx, vy, vz] = wall.velocity;
        out.velocities.push([vx, vy, vz, 0.0]);
    }
    // Loose elements first, in wall order.
    for (w, wall) in walls.iter().enumerate() {
        let mut geom = [[0.0; 4]; 6];
        let (kind, count) = match &wall.shape {
            WallShape::Plane { point, normal } => {
                let n = DVec3::from_array(*normal);
                let p = DVec3::from_array(*point);
                if !(n.length() > 0.0 && n.is_finite() && p.is_finite()) {
                    return Err(invalid(
                        format!("walls[{w}].normal"),
                        format!("{normal:?} at {point:?}"),
                        "must be finite and non-zero, with a finite point",
                    ));
                }
                let n = n.normalize();
                geom[0] = [n.x, n.y, n.z, n.dot(p)];
                (KIND_PLANE, 0)
            }
            WallShape::Polygon { vertices } => {
                polygon_geometry(vertices, &mut geom).map_err(|limit| {
                    invalid(
                        format!("walls[{w}].vertices"),
                        format!("{vertices:?}"),
                        limit,
                    )
                })?;
                (KIND_POLYGON, vertices.len() as u32)
            }
            WallShape::Mesh { .. } => continue,
        };
        out.geometry.extend_from_slice(&geom);
        out.info.push([kind, count, w as u32, wall.material as u32]);
    }
    out.loose = out.info.len();
    for (w, wall) in walls.iter().enumerate() {
        let WallShape::Mesh { triangles } = &wall.shape else {
            continue;
        };
        if triangles.is_empty() {
            return Err(invalid(
                format!("walls[{w}].triangles"),
                "[]".into(),
                "a mesh needs at least one triangle",
            ));
        }
        let first = out.info.len() as u32;
        for (k, t) in triangles.iter().enumerate() {
            let mut geom = [[0.0; 4]; 6];
            polygon_geometry(t, &mut geom).map_err(|limit| {
                invalid(
                    format!("walls[{w}].triangles[{k}]"),
                    format!("{t:?}"),
                    limit,
                )
            })?;
            out.geometry.extend_from_slice(&geom);
            out.info
                .push([KIND_MESH, 3, w as u32, wall.material as u32]);
        }
        add_mesh_grid(&mut out, triangles, first, w as u32, max_radius);
    }
    Ok(out)
}

/// Fills an element's geometry from a convex polygon's vertices.
fn polygon_geometry(
    vertices: &[[f64; 3]],
    geom: &mut [[f64; 4]; 6],
) -> std::result::Result<(), &'static str> {
    let normal = polygon_normal(vertices)?;
    let v0 = DVec3::from_array(vertices[0]);
    geom[0] = [normal.x, normal.y, normal.z, normal.dot(v0)];
    for (k, v) in vertices.iter().enumerate() {
        geom[1 + k] = [v[0], v[1], v[2], 0.0];
    }
    Ok(())
}

/// Builds the grid of one mesh whose triangles are elements `first ..`, and registers them.
fn add_mesh_grid(
    out: &mut WallElements,
    triangles: &[[[f64; 3]; 3]],
    first: u32,
    body: u32,
    max_radius: f64,
) {
    let margin = max_radius * (1.0 + 1e-6) + 1e-12;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for v in triangles.iter().flatten() {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a] - margin);
            hi[a] = hi[a].max(v[a] + margin);
        }
    }
    let extent: [f64; 3] = std::array::from_fn(|a| hi[a] - lo[a]);
    let volume: f64 = extent.iter().product();
    let target = (CELLS_PER_TRIANGLE * triangles.len() as f64).clamp(64.0, MAX_MESH_CELLS);
    let mut cell = (volume / target).cbrt().max(2.0 * max_radius).max(1e-9);
    // Thin meshes (flat floors): never more cells than the cap.
    while extent
        .iter()
        .map(|e| (e / cell).ceil().max(1.0))
        .product::<f64>()
        > MAX_MESH_CELLS
    {
        cell *= 1.25;
    }
    let dims: [u32; 3] = extent.map(|e| (e / cell).ceil().max(1.0) as u32);
    let grid = MeshGrid {
        origin: lo,
        cell,
        dims,
        cell_offset: out.cell_start.len() as u32,
        body,
    };
    let cells = dims.iter().map(|&d| d as usize).product::<usize>();
    let mut lists: Vec<Vec<u32>> = vec![Vec::new(); cells];
    let half_diagonal = 0.5 * cell * 3f64.sqrt();
    for (k, t) in triangles.iter().enumerate() {
        let v = t.map(DVec3::from_array);
        let n = (v[1] - v[0]).cross(v[2] - v[0]).normalize();
        let range: [(usize, usize); 3] = std::array::from_fn(|a| {
            let tmin = t.iter().map(|p| p[a]).fold(f64::INFINITY, f64::min) - margin;
            let tmax = t.iter().map(|p| p[a]).fold(f64::NEG_INFINITY, f64::max) + margin;
            let c0 = ((tmin - lo[a]) / cell).floor().max(0.0) as usize;
            let c1 = (((tmax - lo[a]) / cell).floor() as usize).min(dims[a] as usize - 1);
            (c0, c1)
        });
        for z in range[2].0..=range[2].1 {
            for y in range[1].0..=range[1].1 {
                for x in range[0].0..=range[0].1 {
                    // Skip cells that cannot reach the triangle's plane.
                    let centre = DVec3::new(
                        lo[0] + (x as f64 + 0.5) * cell,
                        lo[1] + (y as f64 + 0.5) * cell,
                        lo[2] + (z as f64 + 0.5) * cell,
                    );
                    if (centre - v[0]).dot(n).abs() > half_diagonal + margin {
                        continue;
                    }
                    lists[(z * dims[1] as usize + y) * dims[0] as usize + x].push(first + k as u32);
                }
            }
        }
    }
    for list in &lists {
        out.cell_start.push(out.cell_items.len() as u32);
        out.cell_items.extend_from_slice(list);
    }
    out.cell_start.push(out.cell_items.len() as u32);
    out.grids.push(grid);
}

/// Unit normal of a planar convex polygon whose vertices wind counter-clockwise around it.
fn polygon_normal(vertices: &[[f64; 3]]) -> std::result::Result<DVec3, &'static str> {
    if !(3..=MAX_POLYGON_VERTICES).contains(&vertices.len()) {
        return Err("a polygon needs 3 or 4 vertices");
    }
    let v: Vec<DVec3> = vertices.iter().map(|p| DVec3::from_array(*p)).collect();
    if v.iter().any(|p| !p.is_finite()) {
        return Err("vertices must be finite");
    }
    // Newell's normal: robust for any planar polygon.
    let mut n = DVec3::ZERO;
    for k in 0..v.len() {
        let (a, b) = (v[k], v[(k + 1) % v.len()]);
        n += DVec3::new(
            (a.y - b.y) * (a.z + b.z),
            (a.z - b.z) * (a.x + b.x),
            (a.x - b.x) * (a.y + b.y),
        );
    }
    let size = v.iter().map(|p| (*p - v[0]).length()).fold(0.0, f64::max);
    if n.length().is_nan() || n.length() <= 1e-12 * size * size {
        return Err("vertices are collinear or repeated: the polygon has no area");
    }
    let n = n.normalize();
    for p in &v {
        if (*p - v[0]).dot(n).abs() > 1e-9 * size {
            return Err("vertices must lie in one plane");
        }
    }
    for k in 0..v.len() {
        let (a, b, c) = (v[k], v[(k + 1) % v.len()], v[(k + 2) % v.len()]);
        if (b - a).cross(c - b).dot(n) <= 0.0 {
            return Err("the polygon must be strictly convex (no repeated or reflex vertices)");
        }
    }
    Ok(n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygons_are_validated() {
        let quad = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        assert_eq!(polygon_normal(&quad), Ok(DVec3::Z));
        let mut reversed = quad.clone();
        reversed.reverse();
        assert_eq!(polygon_normal(&reversed), Ok(-DVec3::Z));
        let bowtie = vec![
            [0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        assert!(polygon_normal(&bowtie).is_err());
        let bent = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.5],
            [0.0, 1.0, 0.0],
        ];
        assert!(polygon_normal(&bent).is_err());
        let line = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]];
        assert!(polygon_normal(&line).is_err());
        assert!(polygon_normal(&quad[..2]).is_err());
    }

    #[test]
    fn walls_lay_out_with_their_plane() {
        let walls = [
            Wall::plane([0.0, 0.0, 2.0], [0.0, 0.0, 3.0], 0),
            Wall::polygon(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [0.0, 1.0, 1.0]], 1)
                .moving([0.0, 0.5, 0.0]),
        ];
        let e = wall_elements(&walls, 2, 0.01).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e.geometry[0], [0.0, 0.0, 1.0, 2.0]);
        assert_eq!(e.geometry[6], [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(e.info[1], [KIND_POLYGON, 3, 1, 1]);
        assert_eq!(e.velocities[1], [0.0, 0.5, 0.0, 0.0]);
        let err = wall_elements(&walls, 1, 0.01).unwrap_err().to_string();
        assert!(err.contains("walls[1].material"), "{err}");
    }

    /// A flat square of `n × n` cells, two triangles each, at height `z`.
    fn flat_mesh(n: usize, side: f64, z: f64) -> Vec<[[f64; 3]; 3]> {
        let h = side / n as f64;
        let mut t = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let p =
                    |a: usize, b: usize| [a as f64 * h - side / 2.0, b as f64 * h - side / 2.0, z];
                t.push([p(i, j), p(i + 1, j), p(i + 1, j + 1)]);
                t.push([p(i, j), p(i + 1, j + 1), p(i, j + 1)]);
            }
        }
        t
    }

    fn distance_to_triangle(p: DVec3, t: &[[f64; 3]; 3]) -> f64 {
        // Dense sampling of the triangle is enough to check registrations with a margin.
        let v = t.map(DVec3::from_array);
        let mut best = f64::INFINITY;
        for a in 0..=40 {
            for b in 0..=(40 - a) {
                let q =
                    v[0] + (v[1] - v[0]) * (a as f64 / 40.0) + (v[2] - v[0]) * (b as f64 / 40.0);
                best = best.min((q - p).length());
            }
        }
        best
    }

    #[test]
    fn mesh_grid_cells_hold_every_nearby_triangle_and_few_others() {
        let r = 0.01;
        let mut tilted = flat_mesh(40, 1.0, 0.0);
        // Tilt it: z = 0.3 x, so that cells are crossed obliquely.
        for t in &mut tilted {
            for v in t.iter_mut() {
                v[2] = 0.3 * v[0];
            }
        }
        let walls = [
            Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0),
            Wall::mesh(tilted.clone(), 0),
        ];
        let e = wall_elements(&walls, 1, r).unwrap();
        assert_eq!(e.loose, 1);
        assert_eq!(e.len(), 1 + tilted.len());
        let grid = &e.grids[0];
        let mut state = 7u64;
        let mut unit = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut largest = 0;
        for _ in 0..300 {
            let x = unit() - 0.5;
            let y = unit() - 0.5;
            let p = DVec3::new(x, y, 0.3 * x + (unit() - 0.5) * 2.5 * r);
            let cell = grid.cell_of(p.to_array()).expect("inside the grid");
            let items = &e.cell_items[e.cell_start[cell] as usize..e.cell_start[cell + 1] as usize];
            largest = largest.max(items.len());
            for (k, t) in tilted.iter().enumerate() {
                if distance_to_triangle(p, t) < r * 0.999 {
                    assert!(
                        items.contains(&(1 + k as u32)),
                        "triangle {k} missing near {p}"
                    );
                }
            }
        }
        assert!(
            largest * 50 < tilted.len(),
            "a cell holds {largest} of {} triangles",
            tilted.len()
        );
    }

    #[test]
    fn stl_files_are_read_and_bad_ones_are_typed_errors() {
        let ascii = b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n";
        let t = read_stl(ascii, "ascii.stl").unwrap();
        assert_eq!(t, vec![[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]);
        let mut binary = Vec::new();
        let triangle = stl_io::Triangle {
            normal: stl_io::Normal::new([0.0, 0.0, 1.0]),
            vertices: [
                stl_io::Vertex::new([0.0, 0.0, 2.0]),
                stl_io::Vertex::new([1.0, 0.0, 2.0]),
                stl_io::Vertex::new([0.0, 1.0, 2.0]),
            ],
        };
        stl_io::write_stl(&mut binary, [triangle, triangle].iter()).unwrap();
        assert_eq!(read_stl(&binary, "binary.stl").unwrap().len(), 2);
        for cut in [10, 84, 84 + 25, binary.len() - 1] {
            let err = read_stl(&binary[..cut], "cut.stl").unwrap_err();
            assert!(matches!(err, DemError::Stl { .. }), "{cut}: {err}");
        }
        let garbage = b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n";
        let err = read_stl(garbage, "g.stl").unwrap_err();
        assert!(matches!(err, DemError::Stl { .. }), "{err}");
        // The reader's error is kept as the source, and said in the message.
        let source = std::error::Error::source(&err).map(ToString::to_string);
        let source = source.expect("the STL reader's error as the source");
        assert!(err.to_string().ends_with(&source), "{err}");
        let err = read_stl(b"", "empty.stl").unwrap_err().to_string();
        assert!(err.contains("empty.stl"), "{err}");
        let degenerate = vec![[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]];
        let err = wall_elements(&[Wall::mesh(degenerate, 0)], 1, 0.01)
            .unwrap_err()
            .to_string();
        assert!(err.contains("walls[0].triangles[0]"), "{err}");
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_never_panic_the_stl_reader(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..600)) {
            let _ = read_stl(&bytes, "fuzz.stl");
        }

        #[test]
        fn binary_stl_with_arbitrary_body_never_panics(count in 0u32..20, body in proptest::collection::vec(proptest::num::u8::ANY, 0..1000)) {
            let mut bytes = vec![0u8; 80];
            bytes.extend_from_slice(&count.to_le_bytes());
            bytes.extend_from_slice(&body);
            let _ = read_stl(&bytes, "fuzz.stl");
        }
    }
}
