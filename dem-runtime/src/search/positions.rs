//! Particle positions and radii on the device, as one 4-wide vector per particle
//! (`xyz` = centre, `w` = radius) in the precision of the spec's positions (f64 in mixed mode).

use dem_codegen::Precision;

use crate::cl::device::Device;
use crate::cl::launch::Arg;
use crate::cl::memory::{Category, MemoryPlan};
use crate::cl::real::Real4Buffer;
use crate::error::{DemError, Result};
use crate::model::particles::validate_particles;

/// Positions and radii of all particles, on the device.
#[derive(Debug)]
pub struct Positions {
    buffer: Real4Buffer,
    max_radius: f64,
    /// The run's precision (the buffer holds `precision.position()`).
    precision: Precision,
}

/// Largest |coordinate| as a multiple of the cell edge: cell indices are 64-bit on the device.
const MAX_CELL_INDEX: f64 = (1u64 << 61) as f64;

/// Checks that the values survive conversion to `precision` (finite, radii positive) and that
/// every cell index fits the device's 64-bit cell coordinates.
fn check_representable(
    centres: &[[f64; 3]],
    radii: &[f64],
    precision: Precision,
    max_radius: f64,
) -> Result<()> {
    let limit = MAX_CELL_INDEX * 2.0 * max_radius;
    for (i, (c, &r)) in centres.iter().zip(radii).enumerate() {
        for (axis, &x) in c.iter().enumerate() {
            let stored = if precision.position() == Precision::F32 {
                f64::from(x as f32)
            } else {
                x
            };
            if !stored.is_finite() || stored.abs() >= limit {
                return Err(DemError::InvalidInput {
                    field: format!("positions[{i}][{axis}]"),
                    value: x.to_string(),
                    limit: format!(
                        "must be finite in {} and below {limit:e} in magnitude (2^61 cell edges)",
                        precision.name()
                    )
                    .into(),
                });
            }
        }
        // The contact law computes with the radius in the arithmetic's precision.
        if precision.real() == Precision::F32 && !((r as f32) > 0.0 && (r as f32).is_finite()) {
            return Err(DemError::InvalidInput {
                field: format!("radii[{i}]"),
                value: r.to_string(),
                limit: "must be a positive finite f32".into(),
            });
        }
    }
    Ok(())
}

fn packed(centres: &[[f64; 3]], radii: &[f64]) -> Vec<[f64; 4]> {
    centres
        .iter()
        .zip(radii)
        .map(|(c, &r)| [c[0], c[1], c[2], r])
        .collect()
}

/// The name of the positions' buffer in memory plans and reports.
pub(crate) const POSITIONS_BUFFER: &str = "pos_radius";

impl Positions {
    /// Uploads the centres and radii of particles the caller has validated
    /// ([`validate_particles`], whose largest radius is `max_radius`) into the planned buffer
    /// [`POSITIONS_BUFFER`] of `plan`, converted to `precision`.
    ///
    /// # Errors
    /// Values `precision` cannot hold, a buffer the plan does not list, or a device failure.
    pub(crate) fn upload_planned(
        device: &Device,
        plan: &MemoryPlan,
        precision: Precision,
        centres: &[[f64; 3]],
        radii: &[f64],
        max_radius: f64,
    ) -> Result<Positions> {
        check_representable(centres, radii, precision, max_radius)?;
        let (_, category) = plan.planned(POSITIONS_BUFFER, 4 * precision.position().bytes())?;
        let buffer = Real4Buffer::upload(
            device,
            precision.position(),
            POSITIONS_BUFFER,
            category,
            &packed(centres, radii),
        )?;
        Ok(Positions {
            buffer,
            max_radius,
            precision,
        })
    }

    /// Uploads centres and radii, converted to `precision` (its positions' precision:
    /// f64 in mixed mode).
    ///
    /// # Errors
    /// Invalid input ([`validate_particles`]) or a device failure.
    pub fn upload(
        device: &Device,
        precision: Precision,
        centres: &[[f64; 3]],
        radii: &[f64],
    ) -> Result<Positions> {
        let max_radius = validate_particles(centres, radii)?;
        check_representable(centres, radii, precision, max_radius)?;
        let buffer = Real4Buffer::upload(
            device,
            precision.position(),
            POSITIONS_BUFFER,
            Category::ParticleState,
            &packed(centres, radii),
        )?;
        Ok(Positions {
            buffer,
            max_radius,
            precision,
        })
    }

    /// Replaces all centres and radii (same particle count).
    ///
    /// # Errors
    /// Invalid input, a different particle count, or a device failure.
    pub fn update(&mut self, device: &Device, centres: &[[f64; 3]], radii: &[f64]) -> Result<()> {
        let max_radius = validate_particles(centres, radii)?;
        if centres.len() != self.len() {
            return Err(DemError::InvalidInput {
                field: "positions.len()".into(),
                value: centres.len().to_string(),
                limit: format!(
                    "must stay {} (the count the buffers were made for)",
                    self.len()
                )
                .into(),
            });
        }
        check_representable(centres, radii, self.precision(), max_radius)?;
        self.buffer.write(device, &packed(centres, radii))?;
        self.max_radius = max_radius;
        Ok(())
    }

    /// Reads centres and radii back as `[x, y, z, r]` in f64 (exact in every precision).
    ///
    /// # Errors
    /// A device failure.
    pub fn read(&self, device: &Device) -> Result<Vec<[f64; 4]>> {
        self.buffer.read(device)
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.buffer.len()
    }

    /// Whether there are no particles (never true: at least one is required).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Largest radius of the last upload.
    pub fn max_radius(&self) -> f64 {
        self.max_radius
    }

    /// The precision the values are stored for (the buffer holds its positions' precision).
    pub fn precision(&self) -> Precision {
        self.precision
    }

    pub(crate) fn read_bytes(&self, device: &Device) -> Result<Vec<u8>> {
        self.buffer.read_bytes(device)
    }

    /// Overwrites positions and radii with raw bytes of the precision (radii must not grow).
    pub(crate) fn write_bytes(&mut self, device: &Device, bytes: &[u8]) -> Result<()> {
        self.buffer
            .write_bytes(device, "checkpoint positions", bytes)
    }

    pub(crate) fn arg(&self) -> Arg<'_> {
        self.buffer.arg()
    }
}
