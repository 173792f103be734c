//! The launch layer: the only place with `unsafe` OpenCL calls (here: kernel arguments and
//! enqueues; in [`super::buffer`]: buffer creation and transfers). Everything above it is safe.
//!
//! Every kernel is created from its declaration in dem-codegen ([`KernelDecl`]), the same table
//! its OpenCL signature is rendered from, and every argument list is assembled from that table
//! ([`DeclaredKernel::args`]): by parameter name, in the declared order, each value checked
//! against the declared kind (scalar type, or buffer element size).

use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::marker::PhantomData;

use dem_codegen::kernels::{CType, KernelDecl, ParamKind};
use dem_codegen::{Features, Precision};
use opencl3::command_queue::CommandQueue;
use opencl3::event::Event;
use opencl3::kernel::{ExecuteKernel, Kernel};
use opencl3::program::Program;
use opencl3::types::cl_mem;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::error::{ClContext, DemError, Result};

/// Device time per kernel name, in nanoseconds, from OpenCL profiling events.
pub type KernelTimes = BTreeMap<&'static str, KernelTime>;

/// Accumulated device time of one kernel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct KernelTime {
    /// Launches.
    pub launches: u64,
    /// Sum of `END − START` in nanoseconds.
    pub nanoseconds: u64,
}

/// One kernel argument. A buffer argument borrows its buffer, so a buffer cannot be freed while
/// an argument list that names it exists.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Arg<'buf> {
    /// A buffer, by its OpenCL handle, with the size of its elements.
    Mem {
        /// The handle.
        mem: cl_mem,
        /// Bytes per element.
        element_bytes: usize,
        /// The borrow of the buffer.
        buffer: PhantomData<&'buf ()>,
    },
    /// `uint`.
    U32(u32),
    /// `long`.
    I64(i64),
    /// `float`.
    F32(f32),
    /// `double`.
    F64(f64),
}

impl<'buf> Arg<'buf> {
    /// A buffer argument.
    pub(crate) fn buf<T: bytemuck::Pod>(buffer: &'buf DeviceBuffer<T>) -> Arg<'buf> {
        Arg::Mem {
            mem: buffer.raw(),
            element_bytes: std::mem::size_of::<T>(),
            buffer: PhantomData,
        }
    }

    /// A real-valued argument in `precision`'s arithmetic (`real`; for a `pos` parameter pass
    /// `precision.position()`).
    pub(crate) fn real(precision: Precision, value: f64) -> Arg<'static> {
        match precision.real() {
            Precision::F64 => Arg::F64(value),
            _ => Arg::F32(value as f32),
        }
    }

    /// Bytes of a scalar argument (0 for a buffer).
    fn scalar_bytes(&self) -> usize {
        match self {
            Arg::F32(_) | Arg::U32(_) => 4,
            Arg::F64(_) | Arg::I64(_) => 8,
            Arg::Mem { .. } => 0,
        }
    }

    /// Whether the argument fits a parameter of `kind` in `precision`.
    fn fits(&self, kind: ParamKind, precision: Precision) -> bool {
        let bytes = kind.c_type().bytes(precision) as usize;
        match (self, kind) {
            (Arg::Mem { element_bytes, .. }, ParamKind::Reads(_) | ParamKind::Writes(_)) => {
                *element_bytes == bytes
            }
            (Arg::U32(_), ParamKind::Scalar(CType::Uint)) => true,
            (Arg::I64(_), ParamKind::Scalar(CType::Long)) => true,
            (Arg::F32(_) | Arg::F64(_), ParamKind::Scalar(CType::Real | CType::Pos)) => {
                self.scalar_bytes() == bytes
            }
            _ => false,
        }
    }
}

/// A kernel created from its declaration, for one feature set and precision.
pub(crate) struct DeclaredKernel {
    kernel: Kernel,
    decl: &'static KernelDecl,
    features: Features,
    precision: Precision,
    /// `CL_KERNEL_NUM_ARGS` of the built kernel.
    num_args: usize,
}

impl std::fmt::Debug for DeclaredKernel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DeclaredKernel")
            .field("name", &self.decl.name)
            .finish()
    }
}

impl DeclaredKernel {
    /// Creates kernel `decl` of `program`, which was rendered with `features` in `precision`,
    /// and checks that the built kernel takes as many arguments as the declaration lists.
    ///
    /// # Errors
    /// `clCreateKernel` failing (the kernel is not in the program), or
    /// [`DemError::KernelContract`] when the counts differ.
    pub(crate) fn new(
        program: &Program,
        decl: &'static KernelDecl,
        features: Features,
        precision: Precision,
    ) -> Result<DeclaredKernel> {
        let kernel = Kernel::create(program, decl.name).call("clCreateKernel")?;
        let num_args = kernel.num_args().call("clGetKernelInfo")? as usize;
        let declared = decl.params_for(&features).count();
        if num_args != declared {
            return Err(DemError::KernelContract {
                kernel: decl.name,
                problem: format!(
                    "the built kernel takes {num_args} arguments (CL_KERNEL_NUM_ARGS), its \
                     declaration lists {declared}"
                ),
            });
        }
        Ok(DeclaredKernel {
            kernel,
            decl,
            features,
            precision,
            num_args,
        })
    }

    /// The kernel's name.
    pub(crate) fn name(&self) -> &'static str {
        self.decl.name
    }

    /// The argument list of a launch, in the declared order: `supply` gives the value of each
    /// parameter present with the kernel's features, by name.
    ///
    /// # Errors
    /// [`DemError::KernelContract`] when `supply` has no value for a parameter, or a value of
    /// another kind (scalar type or buffer element size) than declared.
    pub(crate) fn args<'buf>(
        &self,
        mut supply: impl FnMut(&'static str) -> Option<Arg<'buf>>,
    ) -> Result<Vec<Arg<'buf>>> {
        self.decl
            .params_for(&self.features)
            .map(|p| {
                let arg = supply(p.name).ok_or_else(|| DemError::KernelContract {
                    kernel: self.decl.name,
                    problem: format!("no value for parameter {}", p.name),
                })?;
                if arg.fits(p.kind, self.precision) {
                    Ok(arg)
                } else {
                    Err(DemError::KernelContract {
                        kernel: self.decl.name,
                        problem: format!(
                            "parameter {} is declared {:?} ({}), given {arg:?}",
                            p.name,
                            p.kind,
                            self.precision.name()
                        ),
                    })
                }
            })
            .collect()
    }
}

/// Enqueues `kernel` over `global` work items (rounded up to whole work groups of `local`).
/// Kernels guard `if (gid >= n) return;`, so the padding items do nothing.
pub(crate) fn enqueue(
    queue: &CommandQueue,
    kernel: &Kernel,
    args: &[Arg<'_>],
    global: usize,
    local: usize,
) -> Result<Event> {
    let mut exec = ExecuteKernel::new(kernel);
    for arg in args {
        // SAFETY: the arguments are those of the kernel's signature, in order and with its types
        // (assembled and checked from its declaration by `DeclaredKernel::args`; the DSL probe
        // builds its own from the function's signature), with buffers at least as long as the
        // kernel indexes for the particle count, table size and capacities it is given (the
        // same numbers the buffers were allocated from); each buffer is borrowed by its `Arg`,
        // and one released while a command still uses it stays alive until the command ends
        // (OpenCL retains memory objects of enqueued commands).
        unsafe {
            match arg {
                Arg::Mem { mem, .. } => exec.set_arg(mem),
                Arg::U32(v) => exec.set_arg(v),
                Arg::I64(v) => exec.set_arg(v),
                Arg::F32(v) => exec.set_arg(v),
                Arg::F64(v) => exec.set_arg(v),
            };
        }
    }
    #[cfg(feature = "fault-injection")]
    crate::cl::fault::on_launch().map_err(|code| DemError::cl("clEnqueueNDRangeKernel", code))?;
    let padded = global.max(1).div_ceil(local) * local;
    exec.set_global_work_size(padded).set_local_work_size(local);
    // SAFETY: all arguments are set above; sizes are positive and a multiple of `local`, which
    // equals the kernels' `reqd_work_group_size`.
    unsafe { exec.enqueue_nd_range(queue) }.call("clEnqueueNDRangeKernel")
}

/// Set this environment variable to wait after every kernel launch, so that a failing kernel is
/// named in the error (slow; for debugging).
pub const SYNC_LAUNCH_ENV: &str = "DEM_SYNC_LAUNCH";

/// The most work items a grid-stride kernel ([`dem_codegen::KernelDecl::grid_stride`]: the
/// kernels of a rebuild, launched every step and returning at once between rebuilds) is launched
/// with, by default: 2^18, about one wave of work groups on an H100 (132 multiprocessors × 2048
/// threads), which the kernels' loops share the items among. Launching one per particle cost
/// 21 µs per kernel at 3.72 M particles even when they returned at once (docs/benchmarks.md).
pub(crate) const GATED_ITEMS: usize = 1 << 18;

/// Overrides [`GATED_ITEMS`] (a positive count; for tests of the loops and for measurements).
pub(crate) const GATED_ITEMS_ENV: &str = "DEM_GATED_ITEMS";

/// Enqueues the kernels of one pipeline on the device's queue, and keeps their profiling events
/// while profiling is on.
pub(crate) struct Launcher {
    device: Device,
    local: usize,
    profiling: Cell<bool>,
    /// `DEM_SYNC_LAUNCH` set: wait after every kernel, so a failure names its kernel.
    synchronous: bool,
    /// The most work items of a grid-stride kernel ([`GATED_ITEMS`], or `DEM_GATED_ITEMS`).
    gated_items: usize,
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
            gated_items: std::env::var(GATED_ITEMS_ENV)
                .ok()
                .and_then(|v| v.parse::<usize>().ok())
                .filter(|&v| v > 0)
                .unwrap_or(GATED_ITEMS),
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

    /// Enqueues `kernel` over `global` items with `args` (from [`DeclaredKernel::args`]).
    ///
    /// # Errors
    /// In debug builds, [`DemError::KernelContract`] when the count of `args` is not the
    /// kernel's `CL_KERNEL_NUM_ARGS`; an enqueue failure.
    pub(crate) fn launch(
        &self,
        kernel: &DeclaredKernel,
        args: &[Arg<'_>],
        global: u64,
    ) -> Result<()> {
        let name = kernel.name();
        if cfg!(debug_assertions) && args.len() != kernel.num_args {
            return Err(DemError::KernelContract {
                kernel: name,
                problem: format!(
                    "{} arguments given, CL_KERNEL_NUM_ARGS is {}",
                    args.len(),
                    kernel.num_args
                ),
            });
        }
        let global = match kernel.decl.grid_stride {
            true => (global as usize).min(self.gated_items),
            false => global as usize,
        };
        let event = enqueue(
            self.device.queue(),
            &kernel.kernel,
            args,
            global,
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

#[cfg(test)]
mod tests {
    use super::*;
    use dem_codegen::kernels::{KernelDecl, Needs, Param};
    use dem_codegen::{HashFunction, SearchMethod, Spec};

    use crate::cl::memory::Category;

    const TWO: KernelDecl = KernelDecl {
        name: "dem_contract_probe",
        fixed_work_group: false,
        grid_stride: false,
        needs: Needs::Always,
        params: &[
            Param {
                name: "values",
                kind: ParamKind::Writes(CType::Uint),
                needs: Needs::Always,
            },
            Param {
                name: "n",
                kind: ParamKind::Scalar(CType::Uint),
                needs: Needs::Always,
            },
        ],
    };
    const THREE: KernelDecl = KernelDecl {
        params: &[
            TWO.params[0],
            TWO.params[1],
            Param {
                name: "extra",
                kind: ParamKind::Scalar(CType::Real),
                needs: Needs::Always,
            },
        ],
        ..TWO
    };

    fn program(device: &Device) -> Program {
        let spec = Spec {
            method: SearchMethod::Igm {
                hash: HashFunction::Morton,
                table_size: 1,
            },
            precision: Precision::F32,
            features: Features::default(),
            work_group_size: 64,
            contact_capacity: 1,
            wall_contact_capacity: 1,
        };
        let source = format!(
            "{} {{ const uint i = get_global_id(0); if (i < n) values[i] = 7u * i; }}",
            TWO.signature(&Features::default())
        );
        device
            .build_uncached(&spec, &source)
            .expect("the probe builds")
    }

    #[test]
    fn arguments_are_checked_against_the_declaration() {
        let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
        let program = program(&device);
        let f = Features::default();
        // A declaration with more parameters than the built kernel is refused at creation.
        let err = DeclaredKernel::new(&program, &THREE, f, Precision::F32).unwrap_err();
        assert!(
            matches!(err, DemError::KernelContract { kernel: "dem_contract_probe", ref problem }
                if problem.contains("takes 2 arguments") && problem.contains("lists 3")),
            "{err}"
        );
        let kernel = DeclaredKernel::new(&program, &TWO, f, Precision::F32).unwrap();
        let mut out = device
            .alloc::<u32>("contract_out", Category::Other, 5)
            .unwrap();
        device.write(&mut out, &[0; 5]).unwrap();
        // A missing value and a value of the wrong kind are refused, naming the parameter.
        let missing = kernel
            .args(|name| (name == "values").then(|| Arg::buf(&out)))
            .unwrap_err()
            .to_string();
        assert!(missing.contains("no value for parameter n"), "{missing}");
        let wrong = kernel
            .args(|name| {
                Some(match name {
                    "values" => Arg::buf(&out),
                    _ => Arg::F32(5.0),
                })
            })
            .unwrap_err()
            .to_string();
        assert!(wrong.contains("parameter n is declared"), "{wrong}");
        let small = device
            .alloc::<u8>("contract_bytes", Category::Other, 5)
            .unwrap();
        assert!(
            kernel
                .args(|name| Some(match name {
                    "values" => Arg::buf(&small),
                    _ => Arg::U32(5),
                }))
                .is_err()
        );
        // The right arguments run it; a short list is refused in debug builds.
        let args = kernel
            .args(|name| {
                Some(match name {
                    "values" => Arg::buf(&out),
                    _ => Arg::U32(5),
                })
            })
            .unwrap();
        let launcher = Launcher::new(&device, 64);
        launcher.launch(&kernel, &args, 5).unwrap();
        assert_eq!(device.read(&out).unwrap(), [0, 7, 14, 21, 28]);
        if cfg!(debug_assertions) {
            assert!(launcher.launch(&kernel, &args[..1], 5).is_err());
        }
    }
}
