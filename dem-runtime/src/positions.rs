//! Particle positions and radii on the device, as one 4-wide vector per particle
//! (`xyz` = centre, `w` = radius) in the spec's precision.

use dem_codegen::Precision;

use crate::device::Device;
use crate::error::{DemError, Result};
use crate::launch::{Arg, DeviceBuffer};
use crate::memory::Category;

/// Largest particle count: particle ids are non-negative `int`s in the device's guard words.
pub const MAX_PARTICLES: usize = i32::MAX as usize;

/// Positions and radii of all particles, on the device.
#[derive(Debug)]
pub struct Positions {
    buffer: PositionBuffer,
    len: usize,
    max_radius: f64,
}

#[derive(Debug)]
enum PositionBuffer {
    F32(DeviceBuffer<[f32; 4]>),
    F64(DeviceBuffer<[f64; 4]>),
}

/// Checks positions and radii: equal lengths, 1 ..= [`MAX_PARTICLES`] particles, finite
/// coordinates, finite positive radii. Returns the largest radius.
///
/// # Errors
/// [`DemError::InvalidInput`] naming the field, the particle and the limit.
pub fn validate_particles(centres: &[[f64; 3]], radii: &[f64]) -> Result<f64> {
    if centres.len() != radii.len() {
        return Err(DemError::InvalidInput {
            field: "radii.len()".into(),
            value: radii.len().to_string(),
            limit: format!("must equal positions.len() = {}", centres.len()),
        });
    }
    if centres.is_empty() || centres.len() > MAX_PARTICLES {
        return Err(DemError::InvalidInput {
            field: "positions.len()".into(),
            value: centres.len().to_string(),
            limit: format!("must be between 1 and {MAX_PARTICLES}"),
        });
    }
    let mut max_radius: f64 = 0.0;
    for (i, (c, &r)) in centres.iter().zip(radii).enumerate() {
        if let Some(axis) = c.iter().position(|v| !v.is_finite()) {
            return Err(DemError::InvalidInput {
                field: format!("positions[{i}][{axis}]"),
                value: c[axis].to_string(),
                limit: "must be finite".into(),
            });
        }
        if !(r.is_finite() && r > 0.0) {
            return Err(DemError::InvalidInput {
                field: format!("radii[{i}]"),
                value: r.to_string(),
                limit: "must be finite and > 0".into(),
            });
        }
        max_radius = max_radius.max(r);
    }
    Ok(max_radius)
}

impl Positions {
    /// Uploads centres and radii, converted to `precision`.
    ///
    /// # Errors
    /// Invalid input ([`validate_particles`]) or a device failure.
    pub fn upload(
        device: &Device,
        precision: Precision,
        centres: &[[f64; 3]],
        radii: &[f64],
    ) -> Result<Positions> {
        validate_particles(centres, radii)?;
        let buffer = match precision {
            Precision::F32 => PositionBuffer::F32(device.alloc(
                "pos_radius",
                Category::ParticleState,
                centres.len(),
            )?),
            Precision::F64 => PositionBuffer::F64(device.alloc(
                "pos_radius",
                Category::ParticleState,
                centres.len(),
            )?),
        };
        let mut positions = Positions {
            buffer,
            len: centres.len(),
            max_radius: 0.0,
        };
        positions.update(device, centres, radii)?;
        Ok(positions)
    }

    /// Replaces all centres and radii (same particle count).
    ///
    /// # Errors
    /// Invalid input, a different particle count, or a device failure.
    pub fn update(&mut self, device: &Device, centres: &[[f64; 3]], radii: &[f64]) -> Result<()> {
        let max_radius = validate_particles(centres, radii)?;
        if centres.len() != self.len {
            return Err(DemError::InvalidInput {
                field: "positions.len()".into(),
                value: centres.len().to_string(),
                limit: format!(
                    "must stay {} (the count the buffers were made for)",
                    self.len
                ),
            });
        }
        let packed = centres
            .iter()
            .zip(radii)
            .map(|(c, &r)| [c[0], c[1], c[2], r]);
        match &mut self.buffer {
            PositionBuffer::F32(b) => {
                let data: Vec<[f32; 4]> = packed.map(|v| v.map(|x| x as f32)).collect();
                device.write(b, &data)?;
            }
            PositionBuffer::F64(b) => device.write(b, &packed.collect::<Vec<_>>())?,
        }
        self.max_radius = max_radius;
        Ok(())
    }

    /// Reads centres and radii back as `[x, y, z, r]` in f64 (exact for both precisions).
    ///
    /// # Errors
    /// A device failure.
    pub fn read(&self, device: &Device) -> Result<Vec<[f64; 4]>> {
        Ok(match &self.buffer {
            PositionBuffer::F32(b) => device
                .read(b)?
                .into_iter()
                .map(|v| v.map(f64::from))
                .collect(),
            PositionBuffer::F64(b) => device.read(b)?,
        })
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are no particles (never true: at least one is required).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Largest radius of the last upload.
    pub fn max_radius(&self) -> f64 {
        self.max_radius
    }

    /// Precision of the stored values.
    pub fn precision(&self) -> Precision {
        match self.buffer {
            PositionBuffer::F32(_) => Precision::F32,
            PositionBuffer::F64(_) => Precision::F64,
        }
    }

    pub(crate) fn arg(&self) -> Arg {
        match &self.buffer {
            PositionBuffer::F32(b) => Arg::buf(b),
            PositionBuffer::F64(b) => Arg::buf(b),
        }
    }
}

/// A real-valued kernel argument in the given precision.
pub(crate) fn real_arg(precision: Precision, value: f64) -> Arg {
    match precision {
        Precision::F32 => Arg::F32(value as f32),
        Precision::F64 => Arg::F64(value),
    }
}
