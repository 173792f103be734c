//! The launch layer: the only place with `unsafe` OpenCL calls (buffer creation and transfer,
//! kernel arguments, enqueues). Everything above it is safe.

use std::ffi::c_void;
use std::ptr;

use opencl3::command_queue::CommandQueue;
use opencl3::context::Context;
use opencl3::event::Event;
use opencl3::kernel::{ExecuteKernel, Kernel};
use opencl3::memory::{Buffer, CL_MEM_READ_WRITE, ClMem};
use opencl3::types::{CL_BLOCKING, cl_mem};

use std::cell::{Cell, RefCell};

use crate::contact_search::{KernelTime, KernelTimes};
use crate::device::Device;
use crate::error::{ClContext, DemError, Result};
use crate::memory::Registration;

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
    pub(crate) fn allocate(
        context: &Context,
        len: usize,
        registration: Registration,
    ) -> Result<Self> {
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
            return Err(crate::error::DemError::InvalidInput {
                field: "data.len()".into(),
                value: data.len().to_string(),
                limit: format!("must not exceed the buffer's {} elements", self.len),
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

    fn raw(&self) -> cl_mem {
        self.buffer.get()
    }
}

/// One kernel argument.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Arg {
    /// A buffer, by its OpenCL handle.
    Mem(cl_mem),
    /// `uint`.
    U32(u32),
    /// `long`.
    I64(i64),
    /// `float`.
    F32(f32),
    /// `double`.
    F64(f64),
}

impl Arg {
    /// A buffer argument.
    pub(crate) fn buf<T: bytemuck::Pod>(buffer: &DeviceBuffer<T>) -> Arg {
        Arg::Mem(buffer.raw())
    }
}

/// Enqueues `kernel` over `global` work items (rounded up to whole work groups of `local`).
/// Kernels guard `if (gid >= n) return;`, so the padding items do nothing.
pub(crate) fn enqueue(
    queue: &CommandQueue,
    kernel: &Kernel,
    args: &[Arg],
    global: usize,
    local: usize,
) -> Result<Event> {
    let mut exec = ExecuteKernel::new(kernel);
    for arg in args {
        // SAFETY: the callers (contact search, solver, hash probe) pass, for each kernel, the
        // arguments of its rendered signature in order and with its types, and buffers at least
        // as long as the kernel indexes for the particle count, table size and capacities it is
        // given (the same numbers the buffers were allocated from);
        // a buffer released while a command still uses it stays alive until the command ends
        // (OpenCL retains memory objects of enqueued commands).
        unsafe {
            match arg {
                Arg::Mem(m) => exec.set_arg(m),
                Arg::U32(v) => exec.set_arg(v),
                Arg::I64(v) => exec.set_arg(v),
                Arg::F32(v) => exec.set_arg(v),
                Arg::F64(v) => exec.set_arg(v),
            };
        }
    }
    let padded = global.max(1).div_ceil(local) * local;
    exec.set_global_work_size(padded).set_local_work_size(local);
    // SAFETY: all arguments are set above; sizes are positive and a multiple of `local`, which
    // equals the kernels' `reqd_work_group_size`.
    unsafe { exec.enqueue_nd_range(queue) }.call("clEnqueueNDRangeKernel")
}

/// Set this environment variable to wait after every kernel launch, so that a failing kernel is
/// named in the error (slow; for debugging).
pub const SYNC_LAUNCH_ENV: &str = "DEM_SYNC_LAUNCH";

/// Enqueues the kernels of one pipeline on the device's queue, and keeps their profiling events
/// while profiling is on.
pub(crate) struct Launcher {
    device: Device,
    local: usize,
    profiling: Cell<bool>,
    /// `DEM_SYNC_LAUNCH` set: wait after every kernel, so a failure names its kernel.
    synchronous: bool,
    events: RefCell<Vec<(&'static str, Event)>>,
}

impl Launcher {
    /// A launcher of work groups of `work_group_size` items.
    pub(crate) fn new(device: &Device, work_group_size: u32) -> Launcher {
        Launcher {
            device: device.clone(),
            local: work_group_size as usize,
            profiling: Cell::new(false),
            synchronous: std::env::var_os(SYNC_LAUNCH_ENV).is_some(),
            events: RefCell::new(Vec::new()),
        }
    }

    /// The device the kernels run on.
    pub(crate) fn device(&self) -> &Device {
        &self.device
    }

    /// Keeps (or stops keeping) the profiling event of every launch.
    pub(crate) fn set_profiling(&self, on: bool) {
        self.profiling.set(on);
    }

    /// Enqueues `kernel`, named `name` in profiles and errors, over `global` items.
    pub(crate) fn launch(
        &self,
        name: &'static str,
        kernel: &Kernel,
        args: &[Arg],
        global: u64,
    ) -> Result<()> {
        let event = enqueue(
            self.device.queue(),
            kernel,
            args,
            global as usize,
            self.local,
        )?;
        if self.synchronous {
            self.device.finish().map_err(|e| {
                let code = match e {
                    DemError::OpenCl { code, .. } => code,
                    _ => 0,
                };
                DemError::cl(name, code)
            })?;
        }
        if self.profiling.get() {
            self.events.borrow_mut().push((name, event));
        }
        Ok(())
    }

    /// Waits for the queue and adds the device time of every kept event to `times`.
    pub(crate) fn collect(&self, times: &mut KernelTimes) -> Result<()> {
        self.device.finish()?;
        for (name, event) in self.events.borrow_mut().drain(..) {
            let start = event
                .profiling_command_start()
                .call("clGetEventProfilingInfo")?;
            let end = event
                .profiling_command_end()
                .call("clGetEventProfilingInfo")?;
            let t: &mut KernelTime = times.entry(name).or_default();
            t.launches += 1;
            t.nanoseconds += end.saturating_sub(start);
        }
        Ok(())
    }
}
