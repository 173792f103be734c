//! The UGM baseline on the device: a dense grid over the domain with fixed-capacity buckets.

use dem_codegen::kernels::{UGM_CLEAR_CELLS, UGM_INSERT, UGM_NARROW_COUNT, UGM_NARROW_FILL};
use dem_codegen::{Features, Precision};
use opencl3::program::Program;

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::{Arg, DeclaredKernel, Launcher};
use crate::cl::memory::MemoryPlan;
use crate::error::Result;
use crate::search::outputs::{Outputs, SearchInputs};
use crate::search::plan::UgmGrid;
use crate::search::scan::Scan;

/// The kernels and the grid of a UGM search.
pub(crate) struct Ugm {
    pub(crate) grid: UgmGrid,
    pub(crate) bucket_capacity: u32,
    cells: u64,
    clear: DeclaredKernel,
    insert: DeclaredKernel,
    narrow_count: DeclaredKernel,
    narrow_fill: DeclaredKernel,
    scan: Scan,
    cell_count: DeviceBuffer<u32>,
    cell_particles: DeviceBuffer<u32>,
}

impl Ugm {
    /// The prefix sum's kernels and block sums.
    pub(crate) fn scan(&self) -> &Scan {
        &self.scan
    }

    /// Creates the kernels of `program` and allocates the grid.
    pub(crate) fn new(
        device: &Device,
        program: &Program,
        plan: &MemoryPlan,
        precision: Precision,
        grid: UgmGrid,
        bucket_capacity: u32,
        work_group_size: u32,
    ) -> Result<Ugm> {
        let cells: u64 = grid.dims.iter().map(|&d| u64::from(d)).product();
        let kernel = |decl| DeclaredKernel::new(program, decl, Features::default(), precision);
        Ok(Ugm {
            grid,
            bucket_capacity,
            cells,
            clear: kernel(&UGM_CLEAR_CELLS)?,
            insert: kernel(&UGM_INSERT)?,
            narrow_count: kernel(&UGM_NARROW_COUNT)?,
            narrow_fill: kernel(&UGM_NARROW_FILL)?,
            scan: Scan::new(device, program, plan, precision, work_group_size)?,
            cell_count: device.alloc_planned(plan, "ugm_cell_count")?,
            cell_particles: device.alloc_planned(plan, "ugm_cell_particles")?,
        })
    }

    /// Enqueues one search: clear the cells, insert every particle, narrow phase (count, prefix
    /// sum, fill).
    pub(crate) fn run(&self, l: &Launcher, input: &SearchInputs<'_>, out: &Outputs) -> Result<()> {
        let [ox, oy, oz] = self.grid.origin;
        let args = |name: &str| -> Option<Arg<'_>> {
            Some(match name {
                "pos_radius" => input.positions,
                "n" => Arg::U32(input.n),
                "cell_size" => input.cell_size,
                "skin" => input.skin,
                "rebuild" => input.rebuild,
                "storage" => Arg::U32(out.lists.storage() as u32),
                "origin_x" => Arg::I64(ox),
                "origin_y" => Arg::I64(oy),
                "origin_z" => Arg::I64(oz),
                "cell_count" => Arg::buf(&self.cell_count),
                "cell_particles" => Arg::buf(&self.cell_particles),
                "contact_start" => Arg::buf(&out.lists.starts),
                "contact_ids" => Arg::buf(&out.lists.ids),
                "potential_n" => Arg::buf(&out.potential_n),
                "guards" => Arg::buf(&out.guards),
                _ => return None,
            })
        };
        l.launch(&self.clear, &self.clear.args(args)?, self.cells)?;
        l.launch(&self.insert, &self.insert.args(args)?, input.n.into())?;
        l.launch(
            &self.narrow_count,
            &self.narrow_count.args(args)?,
            input.n.into(),
        )?;
        self.scan
            .run(l, &out.lists.starts, u64::from(input.n) + 1, input.rebuild)?;
        l.launch(
            &self.narrow_fill,
            &self.narrow_fill.args(args)?,
            input.n.into(),
        )
    }
}
