//! The contact-search pipeline on the device: IGM (paper Section 3, kernels 1–4, [`igm`]) or the
//! UGM baseline ([`ugm`]), producing the compact lists `CONTACT_START` and `CONTACT_IDS`
//! ([`lists`]); both use the prefix sum ([`scan`]).
//!
//! [`ContactSearch::run`] only enqueues kernels: nothing is read back until the caller asks for
//! diagnostics ([`ContactSearch::check`], [`ContactSearch::contacts`], [`ContactSearch::stats`]).
//! [`plan`] computes the spec and the buffers of a search without a device; [`guards`] decodes
//! the guard words into typed errors.

pub(crate) mod guards;
pub(crate) mod igm;
pub(crate) mod lists;
pub(crate) mod options;
pub(crate) mod outputs;
pub(crate) mod plan;
pub(crate) mod positions;
pub(crate) mod scan;
pub(crate) mod ugm;

use std::cell::Cell;

use dem_codegen::kernels::DEM_RESET_GUARDS;
use dem_codegen::{
    Features, GUARD_WORDS, Guard, SearchMethod, Spec, cleared_guards, render_contact_search,
};

use crate::cl::buffer::DeviceBuffer;
use crate::cl::device::Device;
use crate::cl::launch::{Arg, DeclaredKernel, KernelTimes, Launcher};
use crate::cl::memory::MemoryReport;
use crate::cl::programs::ProgramKey;
use crate::error::{DemError, Result};
use guards::{GuardContext, GuardWords};
use igm::{Igm, IgmTables};
use lists::{ContactListBuffers, ContactLists, SearchStats};
use options::SearchOptions;
use outputs::{Outputs, SearchInputs};
use plan::SearchPlan;
use positions::Positions;
use ugm::Ugm;

enum Method {
    Igm(Box<Igm>),
    Ugm(Box<Ugm>),
}

/// A built contact search for a fixed number of particles.
pub struct ContactSearch {
    plan: SearchPlan,
    n: u32,
    method: Method,
    reset_guards: DeclaredKernel,
    out: Outputs,
    /// The rebuild word of a search run on its own (1: [`ContactSearch::run`] always searches).
    always: DeviceBuffer<u32>,
    /// The guards were read by `check`: the next run resets them first.
    reset_pending: Cell<bool>,
    /// The most partners one particle listed at the rebuilds since [`ContactSearch::take_most_listed`],
    /// as far as guard reads have seen them (the device's word is reset after each read).
    most_listed: Cell<u32>,
    /// The solver's speed bound, for the message of a raised speed guard.
    speed_bound: f64,
    /// The skin the kernels list pairs within: the plan's, or less (an adaptive skin's current
    /// one; the plan's cells fit its own).
    skin: f64,
    launcher: Launcher,
    times: KernelTimes,
}

impl std::fmt::Debug for ContactSearch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ContactSearch")
            .field("device", &self.launcher.device().info().name)
            .field("spec", &self.plan.spec)
            .field("particles", &self.n)
            .field("cell_size", &self.plan.cell_size)
            .finish()
    }
}

impl ContactSearch {
    /// Builds the search for the particles in `positions`: renders and builds (or takes from the
    /// cache) the program of the spec, checks the plan against the device, then allocates.
    ///
    /// # Errors
    /// Invalid options, f64 on a device without fp64, a build failure, a plan that does not fit
    /// the device (with the bytes needed), or an allocation failure.
    pub fn new(device: &Device, options: &SearchOptions, positions: &Positions) -> Result<Self> {
        if positions.precision() != options.precision {
            return Err(DemError::InvalidInput {
                field: "positions precision".into(),
                value: positions.precision().name().into(),
                limit: format!("must equal the search's {}", options.precision.name()).into(),
            });
        }
        let plan = SearchPlan::new(options, positions.len(), positions.max_radius())?;
        device.check_spec(&plan.spec)?;
        // The positions are already allocated; check the rest of the plan.
        let mut rest = plan.memory.clone();
        rest.buffers
            .retain(|b| b.name != positions::POSITIONS_BUFFER);
        device.check_plan(&rest, "contact search")?;
        ContactSearch::from_plan(device, plan, positions)
    }

    /// Builds the search of `plan` (checked against the device by the caller) for the
    /// particles in `positions`.
    pub(crate) fn from_plan(
        device: &Device,
        plan: SearchPlan,
        positions: &Positions,
    ) -> Result<Self> {
        let spec = plan.program_spec();
        let program = device.program(ProgramKey::ContactSearch(spec), &spec, || {
            Ok(render_contact_search(&spec)?)
        })?;
        let n = positions.len() as u32;
        let precision = spec.precision;
        let method = match spec.method {
            SearchMethod::Igm { table_size, .. } => Method::Igm(Box::new(Igm::new(
                device,
                &program,
                &plan.memory,
                precision,
                table_size,
                spec.work_group_size,
            )?)),
            SearchMethod::Ugm {
                bucket_capacity, ..
            } => {
                let grid = plan.ugm.ok_or(DemError::InvalidInput {
                    field: "method".into(),
                    value: "ugm".into(),
                    limit: "a UGM plan carries its grid".into(),
                })?;
                Method::Ugm(Box::new(Ugm::new(
                    device,
                    &program,
                    &plan.memory,
                    precision,
                    grid,
                    bucket_capacity,
                    spec.work_group_size,
                )?))
            }
        };
        let memory = &plan.memory;
        let mut guards = device.alloc_planned(memory, "guards")?;
        device.write(&mut guards, &cleared_guards())?;
        let mut always = device.alloc_planned(memory, plan::SEARCH_REBUILD_BUFFER)?;
        device.write(&mut always, &plan::REBUILD_START)?;
        let out = Outputs {
            lists: ContactListBuffers::planned(device, memory, "contact")?,
            potential_n: device.alloc_planned(memory, "potential_n")?,
            guards,
        };
        Ok(ContactSearch {
            reset_guards: DeclaredKernel::new(
                &program,
                &DEM_RESET_GUARDS,
                Features::default(),
                precision,
            )?,
            launcher: Launcher::new(device, spec.work_group_size),
            skin: plan.skin,
            plan,
            n,
            method,
            out,
            always,
            reset_pending: Cell::new(true),
            most_listed: Cell::new(0),
            speed_bound: f64::INFINITY,
            times: KernelTimes::new(),
        })
    }

    /// The program's spec.
    pub fn spec(&self) -> &Spec {
        &self.plan.spec
    }

    /// Cell edge in use: the plan's, or, with the IGM and the default edge, the one for a
    /// narrower skin set by an adaptive skin.
    pub fn cell_size(&self) -> f64 {
        self.plan.cell_size_for(self.skin)
    }

    /// The buffers of this search (the positions included), as a report.
    pub fn memory_report(&self) -> MemoryReport {
        self.plan.memory.report()
    }

    /// Records device time per kernel from now on (see [`ContactSearch::kernel_times`]).
    pub fn set_profiling(&mut self, on: bool) {
        self.launcher.set_profiling(on);
    }

    /// Enqueues one complete contact search over `positions` (kernels only, no host transfer).
    ///
    /// # Errors
    /// Positions of another count or precision, radii grown past the cell size, or an enqueue
    /// failure. Overflows are found later by [`ContactSearch::check`].
    pub fn run(&mut self, positions: &Positions) -> Result<()> {
        self.run_gated(positions, None)
    }

    /// Enqueues the prefix sum of `values[0 .. total)` with this search's kernels (for the
    /// solver's compact wall lists), gated by `rebuild` as the search is.
    pub(crate) fn scan_gated(
        &self,
        values: &DeviceBuffer<u32>,
        total: u64,
        rebuild: &DeviceBuffer<u32>,
    ) -> Result<()> {
        let scan = match &self.method {
            Method::Igm(igm) => igm.scan(),
            Method::Ugm(ugm) => ugm.scan(),
        };
        scan.run(&self.launcher, values, total, Arg::buf(rebuild))
    }

    /// [`ContactSearch::run`] whose kernels return at once while word 0 of `rebuild` is 0 (a
    /// simulation's skin lists between rebuilds); `None`: always.
    pub(crate) fn run_gated(
        &mut self,
        positions: &Positions,
        rebuild: Option<&DeviceBuffer<u32>>,
    ) -> Result<()> {
        let spec = self.plan.spec;
        if positions.len() != self.n as usize || positions.precision() != spec.precision {
            return Err(DemError::InvalidInput {
                field: "positions".into(),
                value: format!(
                    "{} particles, {}",
                    positions.len(),
                    positions.precision().name()
                ),
                limit: format!(
                    "must be the {} particles in {} the search was built for",
                    self.n,
                    spec.precision.name()
                )
                .into(),
            });
        }
        let (skin, cell_size) = (self.skin, self.cell_size());
        if 2.0 * positions.max_radius() + skin > cell_size {
            return Err(DemError::InvalidInput {
                field: "largest particle diameter plus the skin".into(),
                value: (2.0 * positions.max_radius() + skin).to_string(),
                limit: format!("must not exceed the cell size {cell_size}").into(),
            });
        }
        let l = &self.launcher;
        // Guards are sticky: they collect every run until `check` has read them.
        if self.reset_pending.replace(false) {
            let args = self.reset_guards.args(|name| match name {
                "guards" => Some(Arg::buf(&self.out.guards)),
                _ => None,
            })?;
            l.launch(&self.reset_guards, &args, GUARD_WORDS as u64)?;
        }
        let input = SearchInputs {
            positions: positions.arg(),
            n: self.n,
            cell_size: Arg::real(spec.precision.position(), cell_size),
            skin: Arg::real(spec.precision.position(), skin),
            rebuild: Arg::buf(rebuild.unwrap_or(&self.always)),
        };
        match &self.method {
            Method::Igm(igm) => igm.run(l, &input, &self.out),
            Method::Ugm(ugm) => ugm.run(l, &input, &self.out),
        }
    }

    /// Reads the guard words (waiting for the queued searches) and turns a raised guard into its
    /// typed error. Guards collect every search since the last check, so an overflow in any of
    /// them is reported; the next search starts with cleared guards: a particle outside the UGM
    /// grid, a full UGM cell, or a contact-list overflow. The device state is untouched, so
    /// nothing computed is lost.
    ///
    /// # Errors
    /// [`DemError::OutsideGrid`], [`DemError::BucketOverflow`], [`DemError::ContactOverflow`].
    pub fn check(&self) -> Result<()> {
        self.raise(&self.guard_words()?)
    }

    /// The typed error of the first raised guard in `g`, if any.
    pub(crate) fn raise(&self, g: &GuardWords) -> Result<()> {
        let (domain, bucket_capacity) = match &self.method {
            Method::Ugm(u) => ((u.grid.domain_min, u.grid.domain_max), u.bucket_capacity),
            Method::Igm(_) => (([f64::NEG_INFINITY; 3], [f64::INFINITY; 3]), 0),
        };
        g.raise(&GuardContext {
            domain,
            bucket_capacity,
            contact_capacity: self.plan.spec.contact_capacity,
            wall_contact_capacity: self.plan.spec.wall_contact_capacity,
            speed_bound: self.speed_bound,
        })
    }

    /// Reads the guard words (waiting for the queued work); the next run clears them.
    pub(crate) fn guard_words(&self) -> Result<GuardWords> {
        let g = self.launcher.device().read(&self.out.guards)?;
        self.reset_pending.set(true);
        let words = GuardWords::from_slice(&g);
        let listed = u32::try_from(words.get(Guard::ContactMostListed)).unwrap_or(0);
        self.most_listed.set(self.most_listed.get().max(listed));
        Ok(words)
    }

    /// The most partners one particle listed at the rebuilds since the last call (reads the
    /// guard words), and a new count from here.
    pub(crate) fn take_most_listed(&self) -> Result<u32> {
        self.guard_words()?;
        Ok(self.most_listed.replace(0))
    }

    /// Clears the guard words on the device (after measurements that raised them on purpose).
    pub(crate) fn clear_guards(&mut self) -> Result<()> {
        let device = self.launcher.device().clone();
        device.write(&mut self.out.guards, &cleared_guards())?;
        self.reset_pending.set(false);
        Ok(())
    }

    /// Sets the speed bound the solver's guard uses, for its error message.
    pub(crate) fn set_speed_bound(&mut self, bound: f64) {
        self.speed_bound = bound;
    }

    /// Lists the pairs within `skin` from the next search on: at most the plan's skin, which
    /// the cells fit (an adaptive skin's current one), in cells of the edge for it where they
    /// may follow it (IGM with the default edge).
    pub(crate) fn set_skin(&mut self, skin: f64) {
        self.skin = skin.min(self.plan.skin);
    }

    /// The skin the kernels list pairs within ([`ContactSearch::set_skin`]).
    pub(crate) fn skin(&self) -> f64 {
        self.skin
    }

    /// The contact lists the last search wrote.
    pub(crate) fn lists(&self) -> &ContactListBuffers {
        &self.out.lists
    }

    /// The contact lists, for restoring them from a checkpoint.
    pub(crate) fn lists_mut(&mut self) -> &mut ContactListBuffers {
        &mut self.out.lists
    }

    /// The guard words (see [`dem_codegen::Guard`]), reset by every search.
    pub(crate) fn guards(&self) -> &DeviceBuffer<i32> {
        &self.out.guards
    }

    /// IGM only: the buckets, the sorted ids and the bucket starts of the last search.
    ///
    /// # Errors
    /// A transfer failure.
    pub fn igm_tables(&self) -> Result<Option<IgmTables>> {
        match &self.method {
            Method::Igm(igm) => Ok(Some(igm.tables(self.launcher.device())?)),
            Method::Ugm(_) => Ok(None),
        }
    }

    /// Checks the guards, then reads `CONTACT_START` and `CONTACT_IDS` back.
    ///
    /// # Errors
    /// A raised guard ([`ContactSearch::check`]) or a transfer failure.
    pub fn contacts(&self) -> Result<ContactLists> {
        self.check()?;
        let device = &self.launcher.device();
        Ok(ContactLists {
            starts: device.read(&self.out.lists.starts)?,
            ids: device.read(&self.out.lists.ids)?,
        })
    }

    /// Checks the guards, then sums the per-particle counters of the last search.
    ///
    /// # Errors
    /// A raised guard or a transfer failure.
    pub fn stats(&self) -> Result<SearchStats> {
        self.check()?;
        let device = &self.launcher.device();
        let starts = device.read(&self.out.lists.starts)?;
        let potential = device.read(&self.out.potential_n)?;
        Ok(SearchStats {
            contact_entries: starts.last().map_or(0, |&t| u64::from(t)),
            potential_contacts: potential.iter().map(|&c| u64::from(c)).sum(),
            max_contacts_per_particle: starts.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0),
        })
    }

    /// Device time per kernel of every launch since profiling was switched on (waits for the
    /// queue). Accumulates across calls.
    ///
    /// # Errors
    /// A queue or profiling-query failure.
    pub fn kernel_times(&mut self) -> Result<&KernelTimes> {
        self.launcher.collect(&mut self.times)?;
        Ok(&self.times)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cl::memory::Category;
    use crate::search::plan::REBUILD_START;
    use crate::search::scan::SINGLE_LAUNCH_BLOCKS;
    use dem_codegen::{HashFunction, Precision, TableSize};

    /// An IGM S5 search of 20 000 particles (its block sums hold 100 001 buckets' scan) and a
    /// rebuild word that runs the scan.
    fn scan_fixture() -> (Device, ContactSearch, DeviceBuffer<u32>, u64) {
        let device = Device::from_env().expect("an OpenCL device (PoCL in CI)");
        let n = 20_000;
        let centres: Vec<[f64; 3]> = (0..n).map(|i| [i as f64 * 0.1, 0.0, 0.0]).collect();
        let positions =
            Positions::upload(&device, Precision::F64, &centres, &vec![0.01; n]).unwrap();
        let options = SearchOptions::igm(HashFunction::Morton, TableSize::S5);
        let search = ContactSearch::new(&device, &options, &positions).unwrap();
        let mut rebuild = device
            .alloc::<u32>("rebuild", Category::Other, REBUILD_START.len())
            .unwrap();
        device.write(&mut rebuild, &REBUILD_START).unwrap();
        let block = u64::from(options.work_group_size * dem_codegen::SCAN_ITEMS);
        (device, search, rebuild, block)
    }

    /// `counts` scanned on the device, and the saturating exclusive prefix sum on the host.
    fn scanned(
        device: &Device,
        search: &ContactSearch,
        rebuild: &DeviceBuffer<u32>,
        counts: &[u32],
    ) -> (Vec<u32>, Vec<u32>) {
        let values = device.upload("values", Category::Other, counts).unwrap();
        search
            .scan_gated(&values, counts.len() as u64, rebuild)
            .unwrap();
        let mut running = 0u32;
        let expected = counts
            .iter()
            .map(|&c| {
                let start = running;
                running = running.saturating_add(c);
                start
            })
            .collect();
        (device.read(&values).unwrap(), expected)
    }

    /// The prefix sum is exact on both paths: one launch for few blocks, three for more.
    #[test]
    fn both_paths_of_the_prefix_sum_are_exact() {
        let (device, search, rebuild, block) = scan_fixture();
        let mut seed = 0x5CA9_u64;
        for total in [
            1,
            777,
            SINGLE_LAUNCH_BLOCKS * block,
            SINGLE_LAUNCH_BLOCKS * block + 1,
            100_001,
        ] {
            let counts: Vec<u32> = (0..total)
                .map(|_| {
                    seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                    (seed >> 59) as u32
                })
                .collect();
            let (got, expected) = scanned(&device, &search, &rebuild, &counts);
            assert!(expected.last() < Some(&u32::MAX));
            assert_eq!(got, expected, "{total} values");
        }
    }

    /// Past 2³² − 1 every prefix reads 0xffffffff (lists that outgrow 32-bit indices read as
    /// needing more than any storage, instead of wrapping to a small total), on both paths,
    /// where the crossing falls inside a work item's run, a work group's scan or the block
    /// sums' scan; the prefixes before it stay exact.
    #[test]
    fn the_prefix_sum_saturates_past_32_bits() {
        let (device, search, rebuild, block) = scan_fixture();
        let mut seed = 0x5A7_u64;
        let mut random = |total: u64, mean: u64| -> Vec<u32> {
            (0..total)
                .map(|_| {
                    seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                    (mean / 2 + (seed >> 33) % mean) as u32
                })
                .collect()
        };
        for counts in [
            vec![3_000_000_000, 2_000_000_000, 7],
            random(777, 8_000_000),
            random(SINGLE_LAUNCH_BLOCKS * block + 1, 300_000),
            random(100_001, 60_000),
        ] {
            let total = counts.len();
            let (got, expected) = scanned(&device, &search, &rebuild, &counts);
            let saturated = expected.iter().filter(|&&s| s == u32::MAX).count();
            assert!(
                saturated > 0 && saturated < counts.len() - 1,
                "{total} values: {saturated} saturated"
            );
            assert_eq!(got, expected, "{total} values");
        }
    }
}
