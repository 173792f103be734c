//! Device choice, the command queue and tracked allocation; the device also owns the program
//! cache ([`super::programs`]).

use std::fmt;
use std::sync::{Arc, Mutex, PoisonError};

use dem_codegen::{Spec, scan_local_memory_bytes};
use opencl3::command_queue::{CL_QUEUE_PROFILING_ENABLE, CommandQueue};
use opencl3::context::Context;
use opencl3::device::{CL_DEVICE_TYPE_ALL, CL_DEVICE_TYPE_GPU};
use opencl3::platform::get_platforms;
use opencl3::program::Program;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::memory::{BufferRecord, Category, MemoryPlan, MemoryReport, MemoryTracker};
use crate::cl::programs::{ProgramCache, ProgramKey, build};
use crate::error::{ClContext, DemError, Result};

/// The environment variable that overrides device choice: `P:D` (platform and device index, as
/// listed by [`list_devices`]), or a case-insensitive substring of `platform name / device name`.
pub const DEVICE_ENV: &str = "DEM_DEVICE";

/// What the runtime knows of a device.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DeviceInfo {
    /// Index of the platform in the platform list.
    pub platform_index: usize,
    /// Index of the device within its platform.
    pub device_index: usize,
    /// Platform name, e.g. `Portable Computing Language`.
    pub platform_name: String,
    /// Device name.
    pub name: String,
    /// Driver version string.
    pub driver_version: String,
    /// Whether the device is a GPU.
    pub is_gpu: bool,
    /// `CL_DEVICE_GLOBAL_MEM_SIZE`.
    pub global_mem_bytes: u64,
    /// `CL_DEVICE_MAX_MEM_ALLOC_SIZE`.
    pub max_alloc_bytes: u64,
    /// `CL_DEVICE_LOCAL_MEM_SIZE`.
    pub local_mem_bytes: u64,
    /// `CL_DEVICE_MAX_WORK_GROUP_SIZE`.
    pub max_work_group_size: usize,
    /// `CL_DEVICE_MAX_COMPUTE_UNITS`.
    pub compute_units: u32,
    /// `cl_khr_fp64` is supported.
    pub fp64: bool,
    /// `cl_khr_int64_base_atomics` is supported.
    pub int64_atomics: bool,
}

impl fmt::Display for DeviceInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}  {} / {} ({}, {} compute units, {:.1} GiB, driver {}{})",
            self.platform_index,
            self.device_index,
            self.platform_name,
            self.name,
            if self.is_gpu { "GPU" } else { "CPU/other" },
            self.compute_units,
            self.global_mem_bytes as f64 / f64::from(1u32 << 30),
            self.driver_version,
            if self.fp64 { ", fp64" } else { "" }
        )
    }
}

/// Every OpenCL device of every platform, in platform and device order.
///
/// # Errors
/// [`DemError::NoOpenClLoader`] or [`DemError::NoPlatform`] with what to install.
pub fn list_devices() -> Result<Vec<(DeviceInfo, opencl3::device::Device)>> {
    // Serialised: PoCL 3.1 can report no devices to threads that query it concurrently while
    // it initialises.
    static DISCOVERY: Mutex<()> = Mutex::new(());
    let _guard = DISCOVERY.lock().unwrap_or_else(PoisonError::into_inner);
    let platforms = get_platforms().call("clGetPlatformIDs")?;
    if platforms.is_empty() {
        return Err(DemError::NoPlatform);
    }
    let mut out = Vec::new();
    for (pi, platform) in platforms.iter().enumerate() {
        let platform_name = platform.name().call("clGetPlatformInfo")?;
        // A platform without devices answers CL_DEVICE_NOT_FOUND: it simply has none.
        let ids = match platform.get_devices(CL_DEVICE_TYPE_ALL) {
            Ok(ids) => ids,
            Err(e) if e.0 == opencl3::error_codes::CL_DEVICE_NOT_FOUND => Vec::new(),
            Err(e) => return Err(DemError::cl("clGetDeviceIDs", e.0)),
        };
        for (di, id) in ids.into_iter().enumerate() {
            let device = opencl3::device::Device::new(id);
            let extensions = device.extensions().call("clGetDeviceInfo")?;
            let info = DeviceInfo {
                platform_index: pi,
                device_index: di,
                platform_name: platform_name.trim().to_string(),
                name: device.name().call("clGetDeviceInfo")?.trim().to_string(),
                driver_version: device.driver_version().call("clGetDeviceInfo")?,
                is_gpu: device.dev_type().call("clGetDeviceInfo")? & CL_DEVICE_TYPE_GPU != 0,
                global_mem_bytes: device.global_mem_size().call("clGetDeviceInfo")?,
                max_alloc_bytes: device.max_mem_alloc_size().call("clGetDeviceInfo")?,
                local_mem_bytes: device.local_mem_size().call("clGetDeviceInfo")?,
                compute_units: device.max_compute_units().call("clGetDeviceInfo")?,
                max_work_group_size: device.max_work_group_size().call("clGetDeviceInfo")?,
                fp64: extensions.split_whitespace().any(|e| e == "cl_khr_fp64"),
                int64_atomics: extensions
                    .split_whitespace()
                    .any(|e| e == "cl_khr_int64_base_atomics"),
            };
            out.push((info, device));
        }
    }
    Ok(out)
}

/// Picks a device: the `selector` if given, else the first GPU, else the first device.
fn select(
    devices: Vec<(DeviceInfo, opencl3::device::Device)>,
    selector: Option<&str>,
) -> Result<(DeviceInfo, opencl3::device::Device)> {
    let available = || {
        devices
            .iter()
            .map(|(info, _)| format!("  {info}"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    let chosen = match selector.map(str::trim).filter(|s| !s.is_empty()) {
        None => devices
            .iter()
            .position(|(info, _)| info.is_gpu)
            .or(if devices.is_empty() { None } else { Some(0) }),
        Some(sel) => {
            let by_index = sel.split_once(':').and_then(|(p, d)| {
                let (p, d) = (
                    p.trim().parse::<usize>().ok()?,
                    d.trim().parse::<usize>().ok()?,
                );
                devices
                    .iter()
                    .position(|(i, _)| i.platform_index == p && i.device_index == d)
            });
            let needle = sel.to_lowercase();
            by_index.or_else(|| {
                devices.iter().position(|(i, _)| {
                    format!("{} / {}", i.platform_name, i.name)
                        .to_lowercase()
                        .contains(&needle)
                })
            })
        }
    };
    match chosen {
        Some(index) => {
            let mut devices = devices;
            Ok(devices.swap_remove(index))
        }
        None => Err(DemError::NoDevice {
            selector: selector
                .unwrap_or("<default: first GPU, else first device>")
                .to_string(),
            available: available(),
        }),
    }
}

/// Refuses specs a device cannot run: f64 without `cl_khr_fp64`.
fn check_spec_for(info: &DeviceInfo, spec: &Spec) -> Result<()> {
    spec.validate()?;
    if spec.needs_fp64() && !info.fp64 {
        return Err(DemError::Fp64Unsupported {
            device: info.name.clone(),
        });
    }
    let wg = spec.work_group_size as usize;
    let local = scan_local_memory_bytes(spec.work_group_size);
    if wg > info.max_work_group_size || local > info.local_mem_bytes {
        return Err(DemError::InvalidInput {
            field: "work_group_size".into(),
            value: wg.to_string(),
            limit: format!(
                "device {:?} allows at most {} work items and {} bytes of local memory (the prefix sum needs {local})",
                info.name, info.max_work_group_size, info.local_mem_bytes
            ).into(),
        });
    }
    Ok(())
}

struct Inner {
    info: DeviceInfo,
    context: Context,
    queue: CommandQueue,
    programs: ProgramCache,
    tracker: MemoryTracker,
}

/// An OpenCL device with its context, an in-order profiling queue, a program cache and the
/// memory tracker. Cloning shares all of it.
#[derive(Clone)]
pub struct Device {
    inner: Arc<Inner>,
}

impl fmt::Debug for Device {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Device")
            .field("info", &self.inner.info)
            .finish()
    }
}

impl Device {
    /// The device named by `DEM_DEVICE`, else the first GPU, else the first device (PoCL's CPU).
    ///
    /// # Errors
    /// No loader, no platform, or no device matching `DEM_DEVICE`.
    pub fn from_env() -> Result<Device> {
        let selector = std::env::var(DEVICE_ENV).ok();
        Device::select(selector.as_deref())
    }

    /// The device matching `selector` (`P:D` or a name substring), or the default when `None`.
    ///
    /// # Errors
    /// No loader, no platform, or no device matching `selector` (the error lists the devices).
    pub fn select(selector: Option<&str>) -> Result<Device> {
        let (info, device) = select(list_devices()?, selector)?;
        let context = Context::from_device(&device).call("clCreateContext")?;
        #[allow(deprecated)]
        // clCreateCommandQueue: the OpenCL 1.2 entry point, present everywhere.
        let queue = CommandQueue::create_default(&context, CL_QUEUE_PROFILING_ENABLE)
            .call("clCreateCommandQueue")?;
        Ok(Device {
            inner: Arc::new(Inner {
                info,
                context,
                queue,
                programs: ProgramCache::default(),
                tracker: MemoryTracker::default(),
            }),
        })
    }

    /// What is known of the device.
    pub fn info(&self) -> &DeviceInfo {
        &self.inner.info
    }

    /// The device's memory tracker.
    pub fn memory(&self) -> &MemoryTracker {
        &self.inner.tracker
    }

    /// Report of every buffer alive on this device now.
    pub fn memory_report(&self) -> MemoryReport {
        self.inner.tracker.report()
    }

    /// Waits for every queued command.
    ///
    /// # Errors
    /// An OpenCL failure of a queued command.
    pub fn finish(&self) -> Result<()> {
        self.inner.queue.finish().call("clFinish")
    }

    /// Submits the commands enqueued so far to the device without waiting for them.
    ///
    /// # Errors
    /// A queue failure.
    pub fn flush(&self) -> Result<()> {
        self.inner.queue.flush().call("clFlush")
    }

    pub(crate) fn queue(&self) -> &CommandQueue {
        &self.inner.queue
    }

    /// The built program of `key`, from the cache or rendered by `render` and built now.
    /// `spec` is the spec the program belongs to, checked against the device first
    /// ([`Device::check_spec`]).
    ///
    /// # Errors
    /// The spec refused by the device, a render failure, or [`DemError::Build`] with the
    /// driver's log (a failed build is not cached).
    pub(crate) fn program(
        &self,
        key: ProgramKey,
        spec: &Spec,
        render: impl FnOnce() -> Result<String>,
    ) -> Result<Arc<Program>> {
        self.check_spec(spec)?;
        self.inner
            .programs
            .get_or_build(&self.inner.context, key, spec, render)
    }

    /// Builds `source` outside the cache (test programs keyed by more than a spec), refusing
    /// f64 sources on a device without `cl_khr_fp64` as [`Device::check_spec`] does.
    pub(crate) fn build_uncached(&self, spec: &Spec, source: &str) -> Result<Program> {
        self.check_spec(spec)?;
        build(&self.inner.context, spec, source)
    }

    /// Number of programs built so far (each once per what it reads of its spec).
    pub fn cached_programs(&self) -> usize {
        self.inner.programs.len()
    }

    /// Refuses specs the device cannot run (f64 without `cl_khr_fp64`).
    ///
    /// # Errors
    /// [`DemError::Fp64Unsupported`].
    pub fn check_spec(&self, spec: &Spec) -> Result<()> {
        check_spec_for(&self.inner.info, spec)
    }

    /// Checks a plan against the device: every buffer within `CL_DEVICE_MAX_MEM_ALLOC_SIZE` and
    /// the plan plus what is alive now within `CL_DEVICE_GLOBAL_MEM_SIZE`.
    ///
    /// # Errors
    /// [`DemError::DeviceMemory`] naming the first buffer that does not fit and the bytes needed.
    pub fn check_plan(&self, plan: &MemoryPlan, what: &'static str) -> Result<()> {
        let info = &self.inner.info;
        let total = plan.total_bytes();
        if let Some(b) = plan.buffers.iter().find(|b| b.bytes > info.max_alloc_bytes) {
            return Err(DemError::DeviceMemory {
                name: b.name.clone(),
                bytes: b.bytes,
                total_bytes: total,
                what,
                limit: info.max_alloc_bytes,
                limit_kind: "CL_DEVICE_MAX_MEM_ALLOC_SIZE",
            });
        }
        let live = self.inner.tracker.live_bytes();
        if live.saturating_add(total) > info.global_mem_bytes {
            return Err(DemError::DeviceMemoryTotal {
                total_bytes: total,
                what,
                available: info.global_mem_bytes.saturating_sub(live),
                global_mem_bytes: info.global_mem_bytes,
            });
        }
        Ok(())
    }

    /// Allocates a tracked buffer of `len` elements. The size is checked first against
    /// `CL_DEVICE_MAX_MEM_ALLOC_SIZE` and, with the buffers alive, `CL_DEVICE_GLOBAL_MEM_SIZE`
    /// (drivers that overcommit, like PoCL, would otherwise fail later or not at all).
    ///
    /// # Errors
    /// [`DemError::DeviceMemory`] or [`DemError::DeviceMemoryTotal`] before allocating;
    /// [`DemError::OutOfDeviceMemory`] with the bytes requested when the driver fails
    /// (`CL_MEM_OBJECT_ALLOCATION_FAILURE`, `CL_OUT_OF_RESOURCES`, `CL_INVALID_BUFFER_SIZE`).
    pub fn alloc<T: bytemuck::Pod>(
        &self,
        name: &str,
        category: Category,
        len: usize,
    ) -> Result<DeviceBuffer<T>> {
        let bytes = len
            .max(1)
            .checked_mul(std::mem::size_of::<T>())
            .ok_or_else(|| DemError::InvalidInput {
                field: format!("buffer {name:?} length"),
                value: len.to_string(),
                limit: "its size in bytes must fit the address space".into(),
            })?;
        let mut plan = MemoryPlan::default();
        plan.add(name, category, bytes as u64, 1);
        self.check_plan(&plan, "buffer")?;
        let live_bytes = self.inner.tracker.live_bytes();
        let registration = self.inner.tracker.register(BufferRecord {
            name: name.to_string(),
            bytes: bytes as u64,
            category,
        });
        DeviceBuffer::allocate(&self.inner.context, len, registration).map_err(|e| match e {
            DemError::OpenCl {
                code: -4 | -5 | -6 | -61,
                name: code_name,
                ..
            } => DemError::OutOfDeviceMemory {
                name: name.to_string(),
                bytes: bytes as u64,
                live_bytes,
                global_mem_bytes: self.inner.info.global_mem_bytes,
                max_alloc_bytes: self.inner.info.max_alloc_bytes,
                code_name,
            },
            other => other,
        })
    }

    /// Allocates the buffer `name` of `plan`, with the plan's size and category.
    ///
    /// # Errors
    /// A buffer the plan does not list (or not in elements of `T`), or as [`Device::alloc`].
    pub fn alloc_planned<T: bytemuck::Pod>(
        &self,
        plan: &MemoryPlan,
        name: &str,
    ) -> Result<DeviceBuffer<T>> {
        let (len, category) = plan.planned(name, std::mem::size_of::<T>() as u64)?;
        self.alloc(name, category, len)
    }

    /// Allocates a tracked buffer and fills it with `data`.
    ///
    /// # Errors
    /// Allocation or transfer failure.
    pub fn upload<T: bytemuck::Pod>(
        &self,
        name: &str,
        category: Category,
        data: &[T],
    ) -> Result<DeviceBuffer<T>> {
        let mut buffer = self.alloc(name, category, data.len())?;
        buffer.write(&self.inner.queue, data)?;
        Ok(buffer)
    }

    /// Copies `data` into the start of `buffer`, blocking.
    ///
    /// # Errors
    /// Transfer failure.
    pub fn write<T: bytemuck::Pod>(&self, buffer: &mut DeviceBuffer<T>, data: &[T]) -> Result<()> {
        buffer.write(&self.inner.queue, data)
    }

    /// Enqueues a copy of the first `len` elements of `src` to the start of `dst`.
    ///
    /// # Errors
    /// `len` beyond either buffer, or an enqueue failure.
    pub(crate) fn copy<T: bytemuck::Pod>(
        &self,
        src: &DeviceBuffer<T>,
        dst: &mut DeviceBuffer<T>,
        len: usize,
    ) -> Result<()> {
        src.copy_to(self.queue(), dst, len)
    }

    /// Reads a whole buffer back, after every queued command.
    ///
    /// # Errors
    /// Transfer failure.
    pub fn read<T: bytemuck::Pod>(&self, buffer: &DeviceBuffer<T>) -> Result<Vec<T>> {
        buffer.read(&self.inner.queue)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dem_codegen::{Features, HashFunction, Precision, SearchMethod};

    fn spec(precision: Precision) -> Spec {
        Spec {
            method: SearchMethod::Igm {
                hash: HashFunction::Morton,
                table_size: 100,
            },
            precision,
            features: Features::default(),
            work_group_size: 64,
            contact_capacity: 8,
            wall_contact_capacity: 8,
        }
    }

    #[test]
    fn f64_needs_fp64() {
        let info = DeviceInfo {
            platform_index: 0,
            device_index: 0,
            platform_name: "test".into(),
            name: "no-fp64 device".into(),
            driver_version: "0".into(),
            is_gpu: true,
            global_mem_bytes: 1 << 30,
            max_alloc_bytes: 1 << 28,
            local_mem_bytes: 1 << 15,
            compute_units: 1,
            max_work_group_size: 256,
            fp64: false,
            int64_atomics: false,
        };
        let mut wide = spec(Precision::F32);
        wide.work_group_size = 512;
        let err = check_spec_for(&info, &wide).unwrap_err().to_string();
        assert!(
            err.contains("work_group_size") && err.contains("at most 256"),
            "{err}"
        );
        let err = check_spec_for(&info, &spec(Precision::F64)).unwrap_err();
        assert!(
            matches!(err, DemError::Fp64Unsupported { ref device } if device == "no-fp64 device")
        );
        assert!(err.to_string().contains("cl_khr_fp64"));
        assert!(check_spec_for(&info, &spec(Precision::F32)).is_ok());
        // The prefix sum stages 8 counters per work item (padded) and one partial sum in local
        // memory: 9472 bytes for work groups of 256, over a device with 8 KiB.
        assert_eq!(scan_local_memory_bytes(256), 9472);
        let small_local = DeviceInfo {
            local_mem_bytes: 8192,
            ..info
        };
        let mut wg256 = spec(Precision::F32);
        wg256.work_group_size = 256;
        let err = check_spec_for(&small_local, &wg256)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("work_group_size") && err.contains("needs 9472"),
            "{err}"
        );
        wg256.work_group_size = 128;
        assert!(check_spec_for(&small_local, &wg256).is_ok());
    }

    #[test]
    fn opencl_codes_map_to_install_hints() {
        assert!(matches!(DemError::cl("x", -1001), DemError::NoPlatform));
        assert!(matches!(DemError::cl("x", -2000), DemError::NoOpenClLoader));
        assert!(
            DemError::cl("x", -2000)
                .to_string()
                .contains("ocl-icd-libopencl1")
        );
        let other = DemError::cl("clFinish", -5).to_string();
        assert!(
            other.contains("clFinish") && other.contains("CL_OUT_OF_RESOURCES"),
            "{other}"
        );
    }

    /// Set in the child process that runs the failing build of
    /// [`a_build_failure_carries_the_log_and_the_spec_and_is_not_cached`].
    const BUILD_FAILURE_CHILD: &str = "DEM_TEST_BUILD_FAILURE_CHILD";

    /// The failing build itself: the error carries the driver's log and the spec, and nothing
    /// is cached.
    fn build_failure_case() {
        let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
        let s = spec(Precision::F32);
        let err = device
            .program(ProgramKey::ContactSearch(s), &s, || {
                Ok("__kernel void broken(__global int* x) { x[0] = undeclared_name; }".into())
            })
            .unwrap_err();
        let DemError::Build { spec, log } = &err else {
            panic!("{err:?}");
        };
        assert!(spec.contains("Morton"), "{spec}");
        assert!(log.contains("undeclared_name"), "{log}");
        assert_eq!(device.cached_programs(), 0);
    }

    /// The build fails on purpose, and the driver's compiler (PoCL's clang) prints its
    /// diagnostics (`1 error generated.`) straight to the process's standard error, past the
    /// test harness's capture. So the case runs in a child process (this test binary, running
    /// only this test) whose output is captured here: the expected driver output stays out of
    /// the test log, and is shown only when the case fails.
    #[test]
    fn a_build_failure_carries_the_log_and_the_spec_and_is_not_cached() {
        if std::env::var_os(BUILD_FAILURE_CHILD).is_some() {
            build_failure_case();
            return;
        }
        let module = module_path!();
        // The harness names tests by their path without the crate's name.
        let module = module.split_once("::").map_or(module, |(_, rest)| rest);
        let name =
            format!("{module}::a_build_failure_carries_the_log_and_the_spec_and_is_not_cached");
        let exe = std::env::current_exe().expect("the test binary's path");
        let output = std::process::Command::new(exe)
            .args([name.as_str(), "--exact", "--test-threads=1", "--nocapture"])
            .env(BUILD_FAILURE_CHILD, "1")
            .output()
            .expect("the test binary runs again");
        let stdout = String::from_utf8_lossy(&output.stdout);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            output.status.success(),
            "the build-failure case failed in its child process\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
        );
        // It ran (a filter matching nothing also succeeds).
        assert!(
            stdout.contains("1 passed"),
            "the child ran no test\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
        );
    }
}
