//! Device buffers of reals in the spec's precision, filled from and read back as f64.

use dem_codegen::Precision;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::Arg;
use crate::cl::memory::Category;
use crate::error::{DemError, Result};

/// A buffer of `[real; N]` elements (`N` = 1 for scalars, 4 for `real4`). A precision's buffer
/// holds its arithmetic's reals (f32 in mixed mode); a buffer of positions is allocated with
/// `precision.position()`.
#[derive(Debug)]
pub(crate) enum RealBuffer<const N: usize> {
    F32(DeviceBuffer<[f32; N]>),
    F64(DeviceBuffer<[f64; N]>),
}

/// A buffer of `real4`.
pub(crate) type Real4Buffer = RealBuffer<4>;

/// A buffer of packed `real3` (three reals per element, no padding lane).
pub(crate) type Real3Buffer = RealBuffer<3>;

impl<const N: usize> RealBuffer<N>
where
    [f32; N]: bytemuck::Pod,
    [f64; N]: bytemuck::Pod,
{
    /// Allocates `len` uninitialised elements.
    pub fn alloc(
        device: &Device,
        precision: Precision,
        name: &str,
        category: Category,
        len: usize,
    ) -> Result<Self> {
        Ok(match precision.real() {
            Precision::F64 => RealBuffer::F64(device.alloc(name, category, len)?),
            _ => RealBuffer::F32(device.alloc(name, category, len)?),
        })
    }

    /// Allocates and fills from f64 values (rounded to f32 where the precision is f32).
    pub fn upload(
        device: &Device,
        precision: Precision,
        name: &str,
        category: Category,
        data: &[[f64; N]],
    ) -> Result<Self> {
        let mut buffer = Self::alloc(device, precision, name, category, data.len())?;
        buffer.write(device, data)?;
        Ok(buffer)
    }

    /// Allocates `len` zeroed elements.
    pub fn zeros(
        device: &Device,
        precision: Precision,
        name: &str,
        category: Category,
        len: usize,
    ) -> Result<Self> {
        Self::upload(device, precision, name, category, &vec![[0.0; N]; len])
    }

    /// Enqueues a copy of the first `len` elements to the start of `dst` (of the same
    /// precision).
    ///
    /// # Errors
    /// Buffers of different precisions, `len` beyond either, or an enqueue failure.
    pub fn copy_to(&self, device: &Device, dst: &mut Self, len: usize) -> Result<()> {
        match (self, dst) {
            (RealBuffer::F32(a), RealBuffer::F32(b)) => device.copy(a, b, len),
            (RealBuffer::F64(a), RealBuffer::F64(b)) => device.copy(a, b, len),
            _ => Err(DemError::InvalidInput {
                field: "copy destination".into(),
                value: "another precision".into(),
                limit: "must have the source's precision".into(),
            }),
        }
    }

    /// Overwrites the start of the buffer with `data`.
    pub fn write(&mut self, device: &Device, data: &[[f64; N]]) -> Result<()> {
        match self {
            RealBuffer::F32(b) => {
                let narrow: Vec<[f32; N]> = data.iter().map(|v| v.map(|x| x as f32)).collect();
                device.write(b, &narrow)
            }
            RealBuffer::F64(b) => device.write(b, data),
        }
    }

    /// Reads the whole buffer as f64 (exact for both precisions).
    pub fn read(&self, device: &Device) -> Result<Vec<[f64; N]>> {
        Ok(match self {
            RealBuffer::F32(b) => device
                .read(b)?
                .into_iter()
                .map(|v| v.map(f64::from))
                .collect(),
            RealBuffer::F64(b) => device.read(b)?,
        })
    }

    /// The raw bytes of the buffer, in its precision.
    pub fn read_bytes(&self, device: &Device) -> Result<Vec<u8>> {
        Ok(match self {
            RealBuffer::F32(b) => bytemuck::cast_slice(&device.read(b)?).to_vec(),
            RealBuffer::F64(b) => bytemuck::cast_slice(&device.read(b)?).to_vec(),
        })
    }

    /// Overwrites the buffer with raw bytes of its precision (exactly `len` elements).
    pub fn write_bytes(&mut self, device: &Device, name: &str, bytes: &[u8]) -> Result<()> {
        let expected = self.len() * N * self.precision().bytes() as usize;
        if bytes.len() != expected {
            return Err(DemError::InvalidInput {
                field: name.to_string(),
                value: format!("{} bytes", bytes.len()),
                limit: format!("must be {expected} bytes").into(),
            });
        }
        match self {
            RealBuffer::F32(b) => {
                device.write(b, &bytemuck::pod_collect_to_vec::<u8, [f32; N]>(bytes))
            }
            RealBuffer::F64(b) => {
                device.write(b, &bytemuck::pod_collect_to_vec::<u8, [f64; N]>(bytes))
            }
        }
    }

    /// The precision of the stored values.
    pub fn precision(&self) -> Precision {
        match self {
            RealBuffer::F32(_) => Precision::F32,
            RealBuffer::F64(_) => Precision::F64,
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            RealBuffer::F32(b) => b.len(),
            RealBuffer::F64(b) => b.len(),
        }
    }

    /// The buffer as a kernel argument.
    pub fn arg(&self) -> Arg<'_> {
        match self {
            RealBuffer::F32(b) => Arg::buf(b),
            RealBuffer::F64(b) => Arg::buf(b),
        }
    }
}

/// Packed triples (three reals of `real` bytes each: springs, forces, torques) as the
/// checkpoint's `real4` elements, the fourth lane zero.
pub(crate) fn widen(packed: &[u8], real: usize) -> Vec<u8> {
    let mut out = Vec::with_capacity(packed.len() / 3 * 4);
    for triple in packed.chunks_exact(3 * real) {
        out.extend_from_slice(triple);
        out.extend(std::iter::repeat_n(0u8, real));
    }
    out
}

/// The checkpoint's `real4` elements as packed triples (the fourth lane dropped).
pub(crate) fn narrow(slots: &[u8], real: usize) -> Vec<u8> {
    slots
        .chunks_exact(4 * real)
        .flat_map(|slot| slot[..3 * real].iter().copied())
        .collect()
}

impl Real3Buffer {
    /// The raw bytes as `real4` elements, the fourth lane zero (the checkpoint format keeps
    /// forces and torques so).
    pub fn read_bytes_as_real4(&self, device: &Device) -> Result<Vec<u8>> {
        Ok(widen(
            &self.read_bytes(device)?,
            self.precision().bytes() as usize,
        ))
    }

    /// Overwrites the buffer with raw `real4` bytes of its precision (exactly `len` elements,
    /// each fourth lane dropped).
    pub fn write_bytes_from_real4(
        &mut self,
        device: &Device,
        name: &str,
        bytes: &[u8],
    ) -> Result<()> {
        let real = self.precision().bytes() as usize;
        let expected = self.len() * 4 * real;
        if bytes.len() != expected {
            return Err(DemError::InvalidInput {
                field: name.to_string(),
                value: format!("{} bytes", bytes.len()),
                limit: format!("must be {expected} bytes (four reals per particle)").into(),
            });
        }
        self.write_bytes(device, name, &narrow(bytes, real))
    }
}
