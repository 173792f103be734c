//! ParaView output: particles and walls as VTK XML PolyData (`.vtp`, binary appended data) and a
//! `.pvd` collection indexing the time series. Every file is written atomically.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::Result;
use crate::io::atomic::write_atomically;
use crate::model::particles::ParticleStates;
use crate::model::walls::{Wall, WallShape};

/// One array of a `.vtp` file.
enum Array<'a> {
    F32 {
        name: &'a str,
        components: usize,
        data: Vec<f32>,
    },
    F64 {
        name: &'a str,
        components: usize,
        data: Vec<f64>,
    },
    U32 {
        name: &'a str,
        data: Vec<u32>,
    },
    I64 {
        name: &'a str,
        data: Vec<i64>,
    },
}

impl Array<'_> {
    fn header(&self, offset: usize) -> String {
        let (ty, name, components) = match self {
            Array::F32 {
                name, components, ..
            } => ("Float32", *name, *components),
            Array::F64 {
                name, components, ..
            } => ("Float64", *name, *components),
            Array::U32 { name, .. } => ("UInt32", *name, 1),
            Array::I64 { name, .. } => ("Int64", *name, 1),
        };
        format!(
            "<DataArray type=\"{ty}\" Name=\"{name}\" NumberOfComponents=\"{components}\" format=\"appended\" offset=\"{offset}\"/>"
        )
    }

    fn bytes(&self) -> Vec<u8> {
        let raw: Vec<u8> = match self {
            Array::F32 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            Array::F64 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            Array::U32 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
            Array::I64 { data, .. } => data.iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        let mut out = (raw.len() as u64).to_le_bytes().to_vec();
        out.extend(raw);
        out
    }
}

/// A PolyData file: points with point data, and vertex or polygon cells.
struct PolyData<'a> {
    /// xyz of each point, written as Float64 where `wide_points`, else as Float32.
    points: Vec<f64>,
    wide_points: bool,
    point_data: Vec<Array<'a>>,
    /// (connectivity, offsets) of the cells; `polygons` says whether they are polygons or vertices.
    cells: (Vec<i64>, Vec<i64>),
    polygons: bool,
}

impl PolyData<'_> {
    fn encode(self) -> Vec<u8> {
        let n_points = self.points.len() / 3;
        let n_cells = self.cells.1.len();
        let mut arrays = self.point_data;
        let first_cell_array = arrays.len() + 1;
        arrays.push(if self.wide_points {
            Array::F64 {
                name: "Points",
                components: 3,
                data: self.points,
            }
        } else {
            Array::F32 {
                name: "Points",
                components: 3,
                data: self.points.iter().map(|&v| v as f32).collect(),
            }
        });
        arrays.push(Array::I64 {
            name: "connectivity",
            data: self.cells.0,
        });
        arrays.push(Array::I64 {
            name: "offsets",
            data: self.cells.1,
        });
        let blobs: Vec<Vec<u8>> = arrays.iter().map(Array::bytes).collect();
        let mut offsets = Vec::with_capacity(blobs.len());
        let mut at = 0;
        for b in &blobs {
            offsets.push(at);
            at += b.len();
        }
        let (verts, polys) = if self.polygons {
            (0, n_cells)
        } else {
            (n_cells, 0)
        };
        let mut xml = String::new();
        let _ = write!(
            xml,
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<PolyData>\n<Piece NumberOfPoints=\"{n_points}\" NumberOfVerts=\"{verts}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"{polys}\">\n<PointData>\n"
        );
        for (a, off) in arrays.iter().zip(&offsets).take(first_cell_array - 1) {
            let _ = writeln!(xml, "{}", a.header(*off));
        }
        let _ = write!(
            xml,
            "</PointData>\n<Points>\n{}\n</Points>\n<{cells}>\n{}\n{}\n</{cells}>\n</Piece>\n</PolyData>\n<AppendedData encoding=\"raw\">\n_",
            arrays[first_cell_array - 1].header(offsets[first_cell_array - 1]),
            arrays[first_cell_array].header(offsets[first_cell_array]),
            arrays[first_cell_array + 1].header(offsets[first_cell_array + 1]),
            cells = if self.polygons { "Polys" } else { "Verts" },
        );
        let mut bytes = xml.into_bytes();
        for b in blobs {
            bytes.extend(b);
        }
        bytes.extend_from_slice(b"\n</AppendedData>\n</VTKFile>\n");
        bytes
    }
}

/// Beyond this many of the smallest radius from the origin particles' points are written as
/// Float64 ([`points_need_float64`]).
const FLOAT32_POINTS_OVER_RADIUS: f64 = 500.0;

/// Whether particles out to `farthest` (the largest coordinate's magnitude, m) with radii from
/// `smallest_radius` need their points in Float64: f32 no longer resolves their contacts beyond
/// 500 of the smallest radius from the origin (the f32 limit of
/// [`crate::max_coordinate_over_radius`]).
pub fn points_need_float64(farthest: f64, smallest_radius: f64) -> bool {
    farthest > FLOAT32_POINTS_OVER_RADIUS * smallest_radius
}

/// The largest coordinate's magnitude and the smallest radius of `state` (0 and infinity when
/// it is empty): what [`points_need_float64`] decides from.
pub fn farthest_and_smallest(state: &ParticleStates) -> (f64, f64) {
    let farthest = state
        .positions
        .iter()
        .flatten()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let smallest = state.radii.iter().copied().fold(f64::INFINITY, f64::min);
    (farthest, smallest)
}

/// Writes the particles as points with `velocity`, `speed`, `radius` and `id` (their index).
/// The points are Float32, or Float64 when a particle lies farther than 500 of the smallest
/// radius from the origin (a mixed or f64 run far out: [`points_need_float64`]).
///
/// # Errors
/// [`crate::DemError::Io`].
pub fn write_particles_vtp(path: &Path, state: &ParticleStates) -> Result<()> {
    let ids: Vec<u32> = (0..state.positions.len() as u32).collect();
    let (farthest, smallest) = farthest_and_smallest(state);
    write_particles_piece(path, state, &ids, points_need_float64(farthest, smallest))
}

/// Writes particles as [`write_particles_vtp`] does, with the `id`s given (a rank's piece of a
/// parallel frame: the particles' global ids) and the points in Float64 where `float64_points`
/// (every piece of a frame must agree: [`VtkSeries::write_pieces_frame`]).
///
/// # Errors
/// [`crate::DemError::InvalidInput`] when `ids` and the particles differ in number;
/// [`crate::DemError::Io`].
pub fn write_particles_piece(
    path: &Path,
    state: &ParticleStates,
    ids: &[u32],
    float64_points: bool,
) -> Result<()> {
    let n = state.positions.len();
    if ids.len() != n {
        return Err(crate::DemError::InvalidInput {
            field: "ids".into(),
            value: ids.len().to_string(),
            limit: format!("one per particle ({n})").into(),
        });
    }
    let f = |v: f64| v as f32;
    let data = PolyData {
        points: state.positions.iter().flatten().copied().collect(),
        wide_points: float64_points,
        point_data: vec![
            Array::F32 {
                name: "velocity",
                components: 3,
                data: state.velocities.iter().flatten().map(|&v| f(v)).collect(),
            },
            Array::F32 {
                name: "speed",
                components: 1,
                data: state
                    .velocities
                    .iter()
                    .map(|v| f((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()))
                    .collect(),
            },
            Array::F32 {
                name: "radius",
                components: 1,
                data: state.radii.iter().map(|&r| f(r)).collect(),
            },
            Array::U32 {
                name: "id",
                data: ids.to_vec(),
            },
        ],
        cells: ((0..n as i64).collect(), (1..=n as i64).collect()),
        polygons: false,
    };
    write_atomically(path, &data.encode())
}

/// The `.pvtp` file of a parallel frame: the arrays of [`write_particles_piece`] and its
/// `pieces` as sources.
fn parallel_particles(pieces: &[String], float64_points: bool) -> String {
    let points = if float64_points { "Float64" } else { "Float32" };
    let mut xml = format!(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PPolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<PPolyData GhostLevel=\"0\">\n<PPointData>\n<PDataArray type=\"Float32\" Name=\"velocity\" NumberOfComponents=\"3\"/>\n<PDataArray type=\"Float32\" Name=\"speed\" NumberOfComponents=\"1\"/>\n<PDataArray type=\"Float32\" Name=\"radius\" NumberOfComponents=\"1\"/>\n<PDataArray type=\"UInt32\" Name=\"id\" NumberOfComponents=\"1\"/>\n</PPointData>\n<PPoints>\n<PDataArray type=\"{points}\" Name=\"Points\" NumberOfComponents=\"3\"/>\n</PPoints>\n"
    );
    for piece in pieces {
        let _ = writeln!(xml, "<Piece Source=\"{piece}\"/>");
    }
    xml.push_str("</PPolyData>\n</VTKFile>\n");
    xml
}

/// Writes the walls as polygons, each displaced by its offset; planes are drawn as squares of
/// half-size `plane_extent` around their point. The points are Float64 (wall files are small).
///
/// # Errors
/// [`crate::DemError::Io`].
pub fn write_walls_vtp(
    path: &Path,
    walls: &[Wall],
    offsets: &[[f64; 3]],
    plane_extent: f64,
) -> Result<()> {
    let mut points: Vec<[f64; 3]> = Vec::new();
    let mut connectivity = Vec::new();
    let mut cell_offsets = Vec::new();
    let mut wall_id = Vec::new();
    let mut polygon = |vertices: &[[f64; 3]], offset: [f64; 3], id: u32| {
        for v in vertices {
            connectivity.push(points.len() as i64);
            points.push(std::array::from_fn(|a| v[a] + offset[a]));
        }
        cell_offsets.push(connectivity.len() as i64);
        wall_id.push(id);
    };
    for (w, wall) in walls.iter().enumerate() {
        let offset = offsets.get(w).copied().unwrap_or([0.0; 3]);
        match &wall.shape {
            WallShape::Plane { point, normal } => {
                let n = glam::DVec3::from_array(*normal).normalize_or_zero();
                let u = n.any_orthonormal_vector() * plane_extent;
                let v = n.cross(u);
                let p = glam::DVec3::from_array(*point);
                let corners = [p - u - v, p + u - v, p + u + v, p - u + v].map(|c| c.to_array());
                polygon(&corners, offset, w as u32);
            }
            WallShape::Polygon { vertices } => polygon(vertices, offset, w as u32),
            WallShape::Mesh { triangles } => {
                for t in triangles {
                    polygon(t, offset, w as u32);
                }
            }
        }
    }
    let n_points = points.len();
    let data = PolyData {
        points: points.iter().flatten().copied().collect(),
        wide_points: true,
        point_data: vec![Array::U32 {
            name: "wall",
            data: {
                // Per point: the wall of the polygon it belongs to.
                let mut per_point = vec![0u32; n_points];
                let mut start = 0usize;
                for (cell, &end) in cell_offsets.iter().enumerate() {
                    for p in &connectivity[start..end as usize] {
                        per_point[*p as usize] = wall_id[cell];
                    }
                    start = end as usize;
                }
                per_point
            },
        }],
        cells: (connectivity, cell_offsets),
        polygons: true,
    };
    write_atomically(path, &data.encode())
}

/// A ParaView time series: `.vtp` files of particles and walls in a folder and the `.pvd` index,
/// rewritten (atomically) after every frame so it is valid at all times.
#[derive(Debug, Clone)]
pub struct VtkSeries {
    folder: PathBuf,
    name: String,
    entries: Vec<(f64, String, String)>,
}

impl VtkSeries {
    /// A series named `name` (files `name_particles_000001.vtp`, …, and `name.pvd`) in `folder`,
    /// which is created.
    ///
    /// # Errors
    /// [`crate::DemError::Io`] when the folder cannot be created.
    pub fn new(folder: &Path, name: &str) -> Result<VtkSeries> {
        std::fs::create_dir_all(folder).map_err(|e| crate::DemError::Io {
            path: folder.display().to_string(),
            source: e,
        })?;
        Ok(VtkSeries {
            folder: folder.to_path_buf(),
            name: name.to_string(),
            entries: Vec::new(),
        })
    }

    /// Continues the series `name` in `folder`: keeps the frames of its `.pvd` index before time
    /// `before` (the files of later frames are overwritten as the run writes them again) and
    /// appends after them. Without an index, a new series.
    ///
    /// # Errors
    /// [`crate::DemError::Io`] when the folder cannot be created.
    pub fn resume(folder: &Path, name: &str, before: f64) -> Result<VtkSeries> {
        let mut series = VtkSeries::new(folder, name)?;
        let Ok(index) = std::fs::read_to_string(series.index_path()) else {
            return Ok(series);
        };
        let attribute = |line: &str, key: &str| -> Option<String> {
            let start = line.find(&format!("{key}=\""))? + key.len() + 2;
            let len = line[start..].find('"')?;
            Some(line[start..start + len].to_string())
        };
        let mut pending: Option<(f64, String)> = None;
        for line in index.lines().filter(|l| l.contains("<DataSet")) {
            let (Some(t), Some(part), Some(file)) = (
                attribute(line, "timestep").and_then(|t| t.parse::<f64>().ok()),
                attribute(line, "part"),
                attribute(line, "file"),
            ) else {
                continue;
            };
            match (part.as_str(), pending.take()) {
                ("0", _) => pending = Some((t, file)),
                ("1", Some((tp, particles))) if tp == t && t < before => {
                    series.entries.push((t, particles, file));
                }
                _ => {}
            }
        }
        series.write_index()?;
        Ok(series)
    }

    /// Writes one frame at time `time` and updates the index.
    ///
    /// # Errors
    /// [`crate::DemError::Io`].
    pub fn write_frame(
        &mut self,
        time: f64,
        state: &ParticleStates,
        walls: &[Wall],
        wall_offsets: &[[f64; 3]],
        plane_extent: f64,
    ) -> Result<()> {
        let particles = format!("{}_particles_{:06}.vtp", self.name, self.next_frame());
        write_particles_vtp(&self.folder.join(&particles), state)?;
        self.end_frame(time, particles, walls, wall_offsets, plane_extent)
    }

    /// Ends frame [`VtkSeries::next_frame`], whose particles are in the series' file
    /// `particles`: writes its walls and the index with it.
    fn end_frame(
        &mut self,
        time: f64,
        particles: String,
        walls: &[Wall],
        wall_offsets: &[[f64; 3]],
        plane_extent: f64,
    ) -> Result<()> {
        let wall_file = format!("{}_walls_{:06}.vtp", self.name, self.next_frame());
        write_walls_vtp(
            &self.folder.join(&wall_file),
            walls,
            wall_offsets,
            plane_extent,
        )?;
        self.entries.push((time, particles, wall_file));
        self.write_index()
    }

    /// The file name of rank `rank`'s piece of frame `frame` ([`VtkSeries::piece_path`]).
    fn piece_name(&self, frame: usize, rank: usize) -> String {
        format!("{}_particles_{frame:06}_{rank:04}.vtp", self.name)
    }

    /// The number the next frame gets (frames count from 1).
    pub fn next_frame(&self) -> usize {
        self.entries.len() + 1
    }

    /// The file of rank `rank`'s piece of frame `frame` of a parallel run, in the series'
    /// folder: `<name>_particles_<frame, 6 digits>_<rank, 4 digits>.vtp`
    /// ([`write_particles_piece`]).
    pub fn piece_path(&self, frame: usize, rank: usize) -> PathBuf {
        self.folder.join(self.piece_name(frame, rank))
    }

    /// Writes frame [`VtkSeries::next_frame`] of a run over `ranks` ranks at time `time`, once
    /// every rank has written its piece ([`VtkSeries::piece_path`]): the `.pvtp` file that
    /// names the pieces (`<name>_particles_<frame>.pvtp`, points in Float64 where
    /// `float64_points`, as the pieces have them), the walls, and the index, which ParaView
    /// opens as one series.
    ///
    /// # Errors
    /// [`crate::DemError::Io`].
    pub fn write_pieces_frame(
        &mut self,
        time: f64,
        ranks: usize,
        float64_points: bool,
        walls: &[Wall],
        wall_offsets: &[[f64; 3]],
        plane_extent: f64,
    ) -> Result<()> {
        let k = self.next_frame();
        let pieces: Vec<String> = (0..ranks).map(|rank| self.piece_name(k, rank)).collect();
        let particles = format!("{}_particles_{k:06}.pvtp", self.name);
        write_atomically(
            &self.folder.join(&particles),
            parallel_particles(&pieces, float64_points).as_bytes(),
        )?;
        self.end_frame(time, particles, walls, wall_offsets, plane_extent)
    }

    /// The index file.
    pub fn index_path(&self) -> PathBuf {
        self.folder.join(format!("{}.pvd", self.name))
    }

    /// Frames written.
    pub fn frames(&self) -> usize {
        self.entries.len()
    }

    fn write_index(&self) -> Result<()> {
        let mut xml = String::from(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n<Collection>\n",
        );
        for (t, p, w) in &self.entries {
            let _ = writeln!(
                xml,
                "<DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{p}\"/>"
            );
            let _ = writeln!(
                xml,
                "<DataSet timestep=\"{t}\" group=\"\" part=\"1\" file=\"{w}\"/>"
            );
        }
        xml.push_str("</Collection>\n</VTKFile>\n");
        write_atomically(&self.index_path(), xml.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vtp_files_are_well_formed() {
        let state = ParticleStates {
            positions: vec![[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]],
            radii: vec![0.5, 0.25],
            velocities: vec![[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]],
            angular_velocities: vec![[0.0; 3]; 2],
        };
        let dir = std::env::temp_dir().join(format!("dem-vtk-{}", std::process::id()));
        let mut series = VtkSeries::new(&dir, "t").unwrap();
        let walls = [
            Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0),
            Wall::mesh(vec![[[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]], 0),
        ];
        series
            .write_frame(0.5, &state, &walls, &[[0.0; 3], [0.0, 0.0, 1.0]], 2.0)
            .unwrap();
        let bytes = std::fs::read(dir.join("t_particles_000001.vtp")).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("NumberOfPoints=\"2\"") && text.contains("Name=\"speed\""));
        // The appended data: speed of particle 0 is 5.
        let marker = b"<AppendedData encoding=\"raw\">\n_";
        let start = bytes
            .windows(marker.len())
            .position(|w| w == marker)
            .unwrap()
            + marker.len();
        let data = &bytes[start..];
        let velocity_len = u64::from_le_bytes(data[..8].try_into().unwrap()) as usize;
        assert_eq!(velocity_len, 2 * 3 * 4);
        let speed_at = 8 + velocity_len + 8;
        assert_eq!(
            f32::from_le_bytes(data[speed_at..speed_at + 4].try_into().unwrap()),
            5.0
        );
        let pvd = std::fs::read_to_string(series.index_path()).unwrap();
        assert!(pvd.contains("timestep=\"0.5\"") && pvd.contains("t_walls_000001.vtp"));
        let walls_text =
            String::from_utf8_lossy(&std::fs::read(dir.join("t_walls_000001.vtp")).unwrap())
                .to_string();
        assert!(
            walls_text.contains("NumberOfPolys=\"2\"")
                && walls_text.contains("NumberOfPoints=\"7\"")
        );
        assert!(walls_text.contains("type=\"Float64\" Name=\"Points\""));
        assert!(text.contains("type=\"Float32\" Name=\"Points\""));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// Particles beyond 500 radii from the origin get Float64 points, which keep them apart.
    #[test]
    fn far_particles_are_written_in_float64() {
        let far = 1e4;
        let state = ParticleStates {
            positions: vec![[far, far, far], [far + 0.02, far, far]],
            radii: vec![0.01; 2],
            velocities: vec![[0.0; 3]; 2],
            angular_velocities: vec![[0.0; 3]; 2],
        };
        let path = std::env::temp_dir().join(format!("dem-vtk-far-{}.vtp", std::process::id()));
        write_particles_vtp(&path, &state).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        let text = String::from_utf8_lossy(&bytes);
        assert!(text.contains("type=\"Float64\" Name=\"Points\""), "{text}");
        // The points' bytes are the positions exactly.
        let wanted: Vec<u8> = state
            .positions
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        assert!(bytes.windows(wanted.len()).any(|w| w == wanted));
    }
}
