//! Walls: infinite planes (half-spaces) and bounded convex polygons (triangles, quads), each a
//! rigid body with a prescribed translation velocity.

use glam::DVec3;

use crate::error::{DemError, Result};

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

    /// The same wall moving at `velocity`.
    pub fn moving(mut self, velocity: [f64; 3]) -> Wall {
        self.velocity = velocity;
        self
    }
}

/// Element kinds as the device reads them.
const KIND_PLANE: u32 = 0;
const KIND_POLYGON: u32 = 1;

/// Reals per element (6 × 4) and the element's info word.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct WallElements {
    pub geometry: Vec<[f64; 4]>,
    pub info: Vec<[u32; 4]>,
    pub velocities: Vec<[f64; 4]>,
}

impl WallElements {
    pub fn len(&self) -> usize {
        self.info.len()
    }
}

fn invalid(field: String, value: String, limit: &str) -> DemError {
    DemError::InvalidInput {
        field,
        value,
        limit: limit.into(),
    }
}

/// Validates walls and lays them out for the device, one body per wall.
pub(crate) fn wall_elements(walls: &[Wall], wall_materials: usize) -> Result<WallElements> {
    let mut out = WallElements {
        geometry: Vec::new(),
        info: Vec::new(),
        velocities: Vec::new(),
    };
    for (w, wall) in walls.iter().enumerate() {
        if wall.material >= wall_materials {
            return Err(invalid(
                format!("walls[{w}].material"),
                wall.material.to_string(),
                &format!("must index the {wall_materials} wall materials"),
            ));
        }
        if wall.velocity.iter().any(|v| !v.is_finite()) {
            return Err(invalid(
                format!("walls[{w}].velocity"),
                format!("{:?}", wall.velocity),
                "must be finite",
            ));
        }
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
                let normal = polygon_normal(vertices).map_err(|limit| {
                    invalid(
                        format!("walls[{w}].vertices"),
                        format!("{vertices:?}"),
                        limit,
                    )
                })?;
                let v0 = DVec3::from_array(vertices[0]);
                geom[0] = [normal.x, normal.y, normal.z, normal.dot(v0)];
                for (k, v) in vertices.iter().enumerate() {
                    geom[1 + k] = [v[0], v[1], v[2], 0.0];
                }
                (KIND_POLYGON, vertices.len() as u32)
            }
        };
        out.geometry.extend_from_slice(&geom);
        out.info.push([kind, count, w as u32, wall.material as u32]);
        let [vx, vy, vz] = wall.velocity;
        out.velocities.push([vx, vy, vz, 0.0]);
    }
    Ok(out)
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
        let e = wall_elements(&walls, 2).unwrap();
        assert_eq!(e.len(), 2);
        assert_eq!(e.geometry[0], [0.0, 0.0, 1.0, 2.0]);
        assert_eq!(e.geometry[6], [0.0, 0.0, 1.0, 1.0]);
        assert_eq!(e.info[1], [KIND_POLYGON, 3, 1, 1]);
        assert_eq!(e.velocities[1], [0.0, 0.5, 0.0, 0.0]);
        let err = wall_elements(&walls, 1).unwrap_err().to_string();
        assert!(err.contains("walls[1].material"), "{err}");
    }
}
