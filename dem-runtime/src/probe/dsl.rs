//! Runs a kernel-DSL function on the device over given inputs, to compare with its host twin.

use dem_codegen::dsl::{DeviceFunction, DslType};
use dem_codegen::{Features, HashFunction, Precision, SearchMethod, Spec, render_dsl_probe};
use opencl3::kernel::Kernel;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::{Arg, enqueue};
use crate::cl::memory::Category;
use crate::cl::real::{Real4Buffer, RealBuffer};
use crate::error::{ClContext, DemError, Result};

/// One argument (or the result) of a DSL function for every element: the values of a `Real`
/// parameter, of a `Real3`, ...
#[derive(Debug, Clone, PartialEq)]
pub enum DslColumn {
    /// `Real` values (rounded to the precision on the device).
    Real(Vec<f64>),
    /// `Real3` values.
    Real3(Vec<[f64; 3]>),
    /// `u32` values.
    U32(Vec<u32>),
    /// `i64` values.
    I64(Vec<i64>),
    /// `u64` values.
    U64(Vec<u64>),
}

impl DslColumn {
    /// Number of elements.
    pub fn len(&self) -> usize {
        match self {
            DslColumn::Real(v) => v.len(),
            DslColumn::Real3(v) => v.len(),
            DslColumn::U32(v) => v.len(),
            DslColumn::I64(v) => v.len(),
            DslColumn::U64(v) => v.len(),
        }
    }

    /// Whether there are no elements.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn ty(&self) -> DslType {
        match self {
            DslColumn::Real(_) => DslType::Real,
            DslColumn::Real3(_) => DslType::Real3,
            DslColumn::U32(_) => DslType::U32,
            DslColumn::I64(_) => DslType::I64,
            DslColumn::U64(_) => DslType::U64,
        }
    }
}

enum Buffer {
    Real(RealBuffer<1>),
    Real3(Real4Buffer),
    U32(DeviceBuffer<u32>),
    I64(DeviceBuffer<i64>),
    U64(DeviceBuffer<u64>),
}

impl Buffer {
    fn arg(&self) -> Arg<'_> {
        match self {
            Buffer::Real(b) => b.arg(),
            Buffer::Real3(b) => b.arg(),
            Buffer::U32(b) => Arg::buf(b),
            Buffer::I64(b) => Arg::buf(b),
            Buffer::U64(b) => Arg::buf(b),
        }
    }
}

/// Evaluates DSL function `f` (with `spec_values` for its spec parameters) on the device in
/// `precision`, element by element over `args` (one column per parameter, all of one length),
/// with the device code the pipeline splices in. Each call builds its program afresh.
///
/// # Errors
/// [`DemError::InvalidInput`] when the columns do not match the parameters (types `Real`,
/// `Real3`, `u32`, `i64`, `u64` are supported) or differ in length; render, build and device
/// failures.
pub fn evaluate_dsl(
    device: &Device,
    precision: Precision,
    f: &'static DeviceFunction,
    spec_values: &[i128],
    args: &[DslColumn],
) -> Result<DslColumn> {
    let bad = |limit: String| DemError::InvalidInput {
        field: format!("arguments of {}", f.rust_name),
        value: format!("{:?}", args.iter().map(DslColumn::ty).collect::<Vec<_>>()),
        limit: limit.into(),
    };
    let n = args.first().map_or(0, DslColumn::len);
    let wanted: Vec<DslType> = f.params.iter().map(|p| p.ty).collect();
    if args.iter().map(DslColumn::ty).collect::<Vec<_>>() != wanted {
        return Err(bad(format!("one column per parameter: {wanted:?}")));
    }
    if args.iter().any(|a| a.len() != n) {
        return Err(bad("all columns of one length".into()));
    }
    let n32 = u32::try_from(n).map_err(|_| bad(format!("at most {} elements", u32::MAX)))?;
    let spec = Spec {
        method: SearchMethod::Igm {
            hash: HashFunction::Morton,
            table_size: 1,
        },
        precision,
        features: Features::default(),
        work_group_size: 64,
        contact_capacity: 1,
        wall_contact_capacity: 1,
    };
    if (precision.uses_double() || f.uses_double()) && !device.info().fp64 {
        return Err(DemError::Fp64Unsupported {
            device: device.info().name.clone(),
        });
    }
    let source = render_dsl_probe(precision, f, spec_values)?;
    let program = device.build_uncached(&spec, &source)?;
    let kernel =
        Kernel::create(&program, dem_codegen::kernels::DSL_PROBE_KERNEL).call("clCreateKernel")?;
    let c = Category::Other;
    let mut buffers = Vec::new();
    for a in args {
        buffers.push(match a {
            DslColumn::Real(v) => Buffer::Real(RealBuffer::upload(
                device,
                precision,
                "dsl_probe_in",
                c,
                &v.iter().map(|&x| [x]).collect::<Vec<_>>(),
            )?),
            DslColumn::Real3(v) => Buffer::Real3(Real4Buffer::upload(
                device,
                precision,
                "dsl_probe_in",
                c,
                &v.iter()
                    .map(|x| [x[0], x[1], x[2], 0.0])
                    .collect::<Vec<_>>(),
            )?),
            DslColumn::U32(v) => Buffer::U32(device.upload("dsl_probe_in", c, v)?),
            DslColumn::I64(v) => Buffer::I64(device.upload("dsl_probe_in", c, v)?),
            DslColumn::U64(v) => Buffer::U64(device.upload("dsl_probe_in", c, v)?),
        });
    }
    let out = match f.ret {
        DslType::Real => Buffer::Real(RealBuffer::zeros(device, precision, "dsl_probe_out", c, n)?),
        DslType::Real3 => Buffer::Real3(Real4Buffer::zeros(
            device,
            precision,
            "dsl_probe_out",
            c,
            n,
        )?),
        DslType::U32 => Buffer::U32(device.alloc("dsl_probe_out", c, n)?),
        DslType::I64 => Buffer::I64(device.alloc("dsl_probe_out", c, n)?),
        DslType::U64 => Buffer::U64(device.alloc("dsl_probe_out", c, n)?),
        other => return Err(bad(format!("results of type {other:?} are not supported"))),
    };
    let mut kernel_args = vec![Arg::U32(n32)];
    kernel_args.extend(buffers.iter().map(Buffer::arg));
    kernel_args.push(out.arg());
    // The probe's parameters follow the function (no fixed declaration): its argument count is
    // checked against the built kernel here, as `DeclaredKernel` does for the pipeline's.
    let num_args = kernel.num_args().call("clGetKernelInfo")? as usize;
    if num_args != kernel_args.len() {
        return Err(DemError::KernelContract {
            kernel: dem_codegen::kernels::DSL_PROBE_KERNEL,
            problem: format!(
                "the built kernel takes {num_args} arguments (CL_KERNEL_NUM_ARGS), {} given",
                kernel_args.len()
            ),
        });
    }
    enqueue(device.queue(), &kernel, &kernel_args, n, 64)?;
    Ok(match out {
        Buffer::Real(b) => DslColumn::Real(b.read(device)?.into_iter().map(|[x]| x).collect()),
        Buffer::Real3(b) => DslColumn::Real3(
            b.read(device)?
                .into_iter()
                .map(|[x, y, z, _]| [x, y, z])
                .collect(),
        ),
        Buffer::U32(b) => DslColumn::U32(device.read(&b)?),
        Buffer::I64(b) => DslColumn::I64(device.read(&b)?),
        Buffer::U64(b) => DslColumn::U64(device.read(&b)?),
    })
}
