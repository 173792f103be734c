//! Device buffers: typed, registered in the device's memory tracker while they live. Their
//! creation and transfers are `unsafe` OpenCL calls, so they belong to the launch layer.

use std::ffi::c_void;
use std::ptr;

use opencl3::command_queue::CommandQueue;
use opencl3::context::Context;
use opencl3::memory::{Buffer, CL_MEM_READ_WRITE, ClMem};
use opencl3::types::{CL_BLOCKING, cl_mem};

use crate::cl::memory::Registration;
use crate::error::{ClContext, DemError, Result};

/// A device buffer of `len` elements of `T`, registered in the device's memory tracker for as
/// long as it lives.
#[derive(Debug)]
pub struct DeviceBuffer<T> {
    buffer: Buffer<T>,
    len: usize,
    _registration: Registration,
}

impl<T: bytemuck::Pod> DeviceBuffer<T> {
    /// Allocates an uninitialised buffer (at least one element, as OpenCL forbids empty buffers).
    ///
    /// With the `fault-injection` feature, `cl::fault` may fail it as a driver would, or
    /// fill it with its poison byte.
    pub(crate) fn allocate(
        context: &Context,
        len: usize,
        registration: Registration,
    ) -> Result<Self> {
        #[cfg(feature = "fault-injection")]
        if let Some(byte) = crate::cl::fault::on_allocation()
            .map_err(|code| crate::error::DemError::cl("clCreateBuffer", code))?
        {
            return Self::allocate_filled(context, len, byte, registration);
        }
        // SAFETY: no host pointer is passed (null, no CL_MEM_USE/COPY_HOST_PTR flags), so the
        // driver owns the allocation; `len.max(1)` elements of a Pod type are a valid size.
        let buffer = unsafe {
            Buffer::<T>::create(
                context,
                CL_MEM_READ_WRITE,
                len.max(1),
                ptr::null_mut::<c_void>(),
            )
        }
        .call("clCreateBuffer")?;
        Ok(DeviceBuffer {
            buffer,
            len,
            _registration: registration,
        })
    }

    /// Allocates a buffer whose every byte is `byte` (fault injection's poisoned buffers).
    #[cfg(feature = "fault-injection")]
    fn allocate_filled(
        context: &Context,
        len: usize,
        byte: u8,
        registration: Registration,
    ) -> Result<Self> {
        use opencl3::memory::CL_MEM_COPY_HOST_PTR;
        let mut fill = vec![byte; len.max(1) * std::mem::size_of::<T>()];
        // SAFETY: with CL_MEM_COPY_HOST_PTR the driver copies `len.max(1)` elements of `T` from
        // the host pointer during the call; `fill` holds exactly that many bytes and outlives it.
        let buffer = unsafe {
            Buffer::<T>::create(
                context,
                CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR,
                len.max(1),
                fill.as_mut_ptr().cast::<c_void>(),
            )
        }
        .call("clCreateBuffer")?;
        Ok(DeviceBuffer {
            buffer,
            len,
            _registration: registration,
        })
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the buffer holds no elements.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Copies `data` (at most `len` elements) to the start of the buffer, blocking.
    pub(crate) fn write(&mut self, queue: &CommandQueue, data: &[T]) -> Result<()> {
        if data.len() > self.len {
            return Err(DemError::InvalidInput {
                field: "data.len()".into(),
                value: data.len().to_string(),
                limit: format!("must not exceed the buffer's {} elements", self.len).into(),
            });
        }
        if data.is_empty() {
            return Ok(());
        }
        // SAFETY: blocking write of `data.len()` elements, within the buffer's `len` (checked);
        // `data` outlives the call because the write is blocking.
        unsafe { queue.enqueue_write_buffer(&mut self.buffer, CL_BLOCKING, 0, data, &[]) }
            .call("clEnqueueWriteBuffer")?;
        Ok(())
    }

    /// Reads the whole buffer back, blocking (after every command queued before it).
    pub(crate) fn read(&self, queue: &CommandQueue) -> Result<Vec<T>> {
        let mut out = vec![T::zeroed(); self.len];
        if self.len == 0 {
            return Ok(out);
        }
        // SAFETY: blocking read of exactly `len` elements into a host vector of that length.
        unsafe { queue.enqueue_read_buffer(&self.buffer, CL_BLOCKING, 0, &mut out, &[]) }
            .call("clEnqueueReadBuffer")?;
        Ok(out)
    }

    /// Enqueues a copy of this buffer's first `len` elements to the start of `dst` (ordered
    /// with the queue's other commands; no wait).
    pub(crate) fn copy_to(&self, queue: &CommandQueue, dst: &mut Self, len: usize) -> Result<()> {
        if len > self.len || len > dst.len {
            return Err(DemError::InvalidInput {
                field: "copy length".into(),
                value: len.to_string(),
                limit: format!(
                    "must not exceed the buffers' {} and {} elements",
                    self.len, dst.len
                )
                .into(),
            });
        }
        if len == 0 {
            return Ok(());
        }
        // SAFETY: both buffers are valid OpenCL buffers of at least `len` elements of `T`
        // (checked), so the copy stays within each; the queue orders it with the kernels that
        // use them, and no host memory is involved.
        unsafe {
            queue.enqueue_copy_buffer(
                &self.buffer,
                &mut dst.buffer,
                0,
                0,
                len * std::mem::size_of::<T>(),
                &[],
            )
        }
        .call("clEnqueueCopyBuffer")?;
        Ok(())
    }

    pub(crate) fn raw(&self) -> cl_mem {
        self.buffer.get()
    }
}
