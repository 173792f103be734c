//! Runs a hash function on the device over given cells, to compare with its host twin.

use dem_codegen::kernels::DEM_HASH_PROBE;
use dem_codegen::{Features, HashFunction, Precision, SearchMethod, Spec, render_hash_probe};

use crate::cl::device::Device;
use crate::cl::launch::{Arg, DeclaredKernel, Launcher};
use crate::cl::memory::Category;
use crate::cl::programs::ProgramKey;
use crate::error::{DemError, Limit, Result};

/// The bucket of each cell under `hash` in a table of `table_size` buckets, computed by the
/// device code the contact search uses.
///
/// # Errors
/// An invalid hash or table size, a build failure or a device failure.
pub fn device_buckets(
    device: &Device,
    hash: HashFunction,
    table_size: u32,
    cells: &[[i64; 3]],
) -> Result<Vec<u32>> {
    let spec = Spec {
        method: SearchMethod::Igm { hash, table_size },
        precision: Precision::F32,
        features: Features::default(),
        work_group_size: 64,
        contact_capacity: 1,
        wall_contact_capacity: 1,
    };
    let program = device.program(ProgramKey::HashProbe(spec), &spec, || {
        Ok(render_hash_probe(&spec)?)
    })?;
    let kernel = DeclaredKernel::new(&program, &DEM_HASH_PROBE, spec.features, spec.precision)?;
    let flat: Vec<i64> = cells.iter().flatten().copied().collect();
    let cells_buf = device.upload("hash_probe_cells", Category::Other, &flat)?;
    let out = device.alloc::<u32>("hash_probe_buckets", Category::Other, cells.len())?;
    let n = u32::try_from(cells.len()).map_err(|_| DemError::InvalidInput {
        field: "cells.len()".into(),
        value: cells.len().to_string(),
        limit: Limit::AtMost(f64::from(u32::MAX)),
    })?;
    let args = kernel.args(|name| {
        Some(match name {
            "cells" => Arg::buf(&cells_buf),
            "n" => Arg::U32(n),
            "buckets" => Arg::buf(&out),
            _ => return None,
        })
    })?;
    Launcher::new(device, spec.work_group_size).launch(&kernel, &args, cells.len() as u64)?;
    device.read(&out)
}
