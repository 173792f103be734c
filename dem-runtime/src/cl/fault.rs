//! Fault injection for tests (cargo feature `fault-injection`, off by default; the facade's tests
//! enable it through its dev-dependency): the launch layer fails the n-th buffer allocation or
//! kernel launch on demand, as a driver would, and can fill every fresh buffer with a byte
//! pattern, so that a test sees what reads memory nobody wrote.
//!
//! Every setting belongs to the thread that made it (the allocations and launches of a simulation
//! run on the thread that calls it), so tests running in parallel threads do not disturb each
//! other. Counting starts when a fault is armed: `fail_allocation(1)` fails the next allocation.

use std::cell::Cell;

/// `CL_MEM_OBJECT_ALLOCATION_FAILURE`, the status a driver returns when it cannot allocate a
/// buffer.
pub const CL_MEM_OBJECT_ALLOCATION_FAILURE: i32 = -4;
/// `CL_OUT_OF_RESOURCES`.
pub const CL_OUT_OF_RESOURCES: i32 = -5;

#[derive(Clone, Copy, Default)]
struct Faults {
    /// Allocations before the one that fails (`None`: none fails).
    allocation: Option<u64>,
    /// Launches before the one that fails, and the status it fails with.
    launch: Option<(u64, i32)>,
    /// The byte every fresh buffer is filled with.
    poison: Option<u8>,
    /// Allocations and launches attempted on this thread.
    allocations: u64,
    launches: u64,
}

thread_local! {
    static FAULTS: Cell<Faults> = Cell::new(Faults::default());
}

fn update<T>(f: impl FnOnce(&mut Faults) -> T) -> T {
    FAULTS.with(|cell| {
        let mut faults = cell.get();
        let out = f(&mut faults);
        cell.set(faults);
        out
    })
}

/// The `n`-th buffer allocation from now on this thread (`n ≥ 1`) fails with
/// `CL_MEM_OBJECT_ALLOCATION_FAILURE` (once); `Device::alloc` turns it into
/// [`DemError::OutOfDeviceMemory`](crate::DemError::OutOfDeviceMemory). `n = 0` disarms it.
pub fn fail_allocation(n: u64) {
    update(|f| f.allocation = n.checked_sub(1));
}

/// The `n`-th kernel launch from now on this thread (`n ≥ 1`) fails with the OpenCL status
/// `code` (once), as `clEnqueueNDRangeKernel` would, e.g. with
/// `CL_MEM_OBJECT_ALLOCATION_FAILURE` from a driver that allocates buffers at their first use.
/// `n = 0` disarms it.
pub fn fail_launch(n: u64, code: i32) {
    update(|f| f.launch = n.checked_sub(1).map(|k| (k, code)));
}

/// Fills every buffer allocated from now on this thread with `byte` (`None`: leaves fresh
/// buffers as the driver gives them, uninitialised).
pub fn poison_fresh_buffers(byte: Option<u8>) {
    update(|f| f.poison = byte);
}

/// Disarms every fault and stops poisoning (the counts go on).
pub fn clear() {
    update(|f| {
        f.allocation = None;
        f.launch = None;
        f.poison = None;
    });
}

/// Buffer allocations attempted on this thread so far.
pub fn allocations() -> u64 {
    update(|f| f.allocations)
}

/// Kernel launches attempted on this thread so far.
pub fn launches() -> u64 {
    update(|f| f.launches)
}

/// Counts an allocation: `Err(status)` when it is the one to fail, else the poison byte.
pub(crate) fn on_allocation() -> Result<Option<u8>, i32> {
    update(|f| {
        f.allocations += 1;
        match f.allocation {
            Some(0) => {
                f.allocation = None;
                Err(CL_MEM_OBJECT_ALLOCATION_FAILURE)
            }
            Some(k) => {
                f.allocation = Some(k - 1);
                Ok(f.poison)
            }
            None => Ok(f.poison),
        }
    })
}

/// Counts a launch: `Err(status)` when it is the one to fail.
pub(crate) fn on_launch() -> Result<(), i32> {
    update(|f| {
        f.launches += 1;
        match f.launch {
            Some((0, code)) => {
                f.launch = None;
                Err(code)
            }
            Some((k, code)) => {
                f.launch = Some((k - 1, code));
                Ok(())
            }
            None => Ok(()),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_nth_allocation_and_launch_fail_once() {
        clear();
        fail_allocation(3);
        assert_eq!(on_allocation(), Ok(None));
        assert_eq!(on_allocation(), Ok(None));
        assert_eq!(on_allocation(), Err(CL_MEM_OBJECT_ALLOCATION_FAILURE));
        assert_eq!(on_allocation(), Ok(None));
        fail_launch(1, CL_OUT_OF_RESOURCES);
        assert_eq!(on_launch(), Err(CL_OUT_OF_RESOURCES));
        assert_eq!(on_launch(), Ok(()));
        poison_fresh_buffers(Some(0xA5));
        assert_eq!(on_allocation(), Ok(Some(0xA5)));
        fail_allocation(0);
        fail_launch(0, 0);
        clear();
        assert_eq!(on_allocation(), Ok(None));
        assert!(allocations() >= 6 && launches() >= 2);
    }
}
