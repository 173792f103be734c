//! The host's memory available to new allocations, read from the operating system, and the check
//! made before every large host allocation (a failed allocation would abort the process).

use crate::error::{DemError, Result};

/// Where the available memory is read on Linux.
pub const MEMINFO_PATH: &str = "/proc/meminfo";

/// How much memory the host can give a new allocation, and where that number comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HostMemory {
    /// Bytes available without swapping, when known.
    pub available: Option<u64>,
    /// Where `available` was read, or why it is unknown.
    pub source: &'static str,
}

impl HostMemory {
    /// The memory available now: `MemAvailable` of `/proc/meminfo`; on kernels without it
    /// (before 3.14) `MemFree + Buffers + Cached`; where the file cannot be read (not Linux, a
    /// sandbox), unknown. With the amount unknown, [`HostMemory::check`] still refuses what the
    /// address space cannot hold and [`HostMemory::vec_with_capacity`] allocates fallibly, so an
    /// allocation that fails is still a typed error, not an abort.
    pub fn detect() -> HostMemory {
        match std::fs::read_to_string(MEMINFO_PATH) {
            Ok(text) => HostMemory::from_meminfo(&text),
            Err(_) => HostMemory::unknown("/proc/meminfo could not be read"),
        }
    }

    /// The available memory given by the text of a `/proc/meminfo` (see [`HostMemory::detect`]).
    pub fn from_meminfo(text: &str) -> HostMemory {
        let field = |key: &str| {
            text.lines().find_map(|line| {
                let value = line.strip_prefix(key)?.strip_prefix(':')?.trim();
                let kib: u64 = value.strip_suffix("kB")?.trim().parse().ok()?;
                kib.checked_mul(1024)
            })
        };
        if let Some(bytes) = field("MemAvailable") {
            return HostMemory::known(bytes, "MemAvailable in /proc/meminfo");
        }
        match field("MemFree") {
            Some(free) => HostMemory::known(
                free.saturating_add(field("Buffers").unwrap_or(0))
                    .saturating_add(field("Cached").unwrap_or(0)),
                "MemFree + Buffers + Cached in /proc/meminfo, which has no MemAvailable",
            ),
            None => HostMemory::unknown("/proc/meminfo has neither MemAvailable nor MemFree"),
        }
    }

    /// `bytes` available, read from `source`.
    pub fn known(bytes: u64, source: &'static str) -> HostMemory {
        HostMemory {
            available: Some(bytes),
            source,
        }
    }

    /// The available memory is unknown, for the reason `source`.
    pub fn unknown(source: &'static str) -> HostMemory {
        HostMemory {
            available: None,
            source,
        }
    }

    /// Refuses `bytes` when they are more than is available (or, with the amount unknown, more
    /// than the address space allows: `isize::MAX`). `what` names what needs them, with the
    /// option or field that sized it.
    ///
    /// # Errors
    /// [`DemError::HostMemory`] with the bytes needed and available.
    pub fn check(&self, bytes: u64, what: impl FnOnce() -> String) -> Result<()> {
        let limit = self.available.unwrap_or(isize::MAX as u64);
        if bytes <= limit {
            return Ok(());
        }
        Err(DemError::HostMemory {
            what: what(),
            bytes,
            available: self.available,
            available_from: self.source,
        })
    }

    /// An empty vector with room for `len` elements: checked ([`HostMemory::check`]), then
    /// reserved with `try_reserve_exact`, so that even an allocation the check let through cannot
    /// abort the process.
    ///
    /// # Errors
    /// [`DemError::HostMemory`] when the check or the allocation fails.
    pub fn vec_with_capacity<T>(&self, len: usize, what: impl Fn() -> String) -> Result<Vec<T>> {
        let bytes = (len as u64).saturating_mul(std::mem::size_of::<T>() as u64);
        self.check(bytes, &what)?;
        let mut v = Vec::new();
        v.try_reserve_exact(len).map_err(|_| DemError::HostMemory {
            what: what(),
            bytes,
            available: None,
            available_from: "the allocator refused it",
        })?;
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn meminfo_is_read_with_a_fallback() {
        let modern = "MemTotal: 24683588 kB\nMemFree: 1000 kB\nMemAvailable: 23937036 kB\n";
        assert_eq!(
            HostMemory::from_meminfo(modern).available,
            Some(23_937_036 * 1024)
        );
        let old = "MemTotal: 4000 kB\nMemFree: 1000 kB\nBuffers: 10 kB\nCached: 100 kB\n";
        let m = HostMemory::from_meminfo(old);
        assert_eq!(m.available, Some(1110 * 1024));
        assert!(m.source.contains("no MemAvailable"), "{}", m.source);
        let m = HostMemory::from_meminfo("garbage\n");
        assert_eq!(m.available, None);
        // Unknown: the address space is the limit.
        assert!(m.check(1 << 40, String::new).is_ok());
        assert!(m.check(u64::MAX, || "x".into()).is_err());
        assert!(
            HostMemory::detect().available.is_some(),
            "Linux has /proc/meminfo"
        );
    }

    #[test]
    fn a_check_names_what_and_the_bytes() {
        let m = HostMemory::known(1000, "test");
        assert!(m.check(1000, String::new).is_ok());
        let e = m.check(1001, || "--count 7".into()).unwrap_err();
        let text = e.to_string();
        assert!(
            text.contains("--count 7")
                && text.contains("1001 bytes")
                && text.contains("1000 bytes"),
            "{text}"
        );
        let v: Vec<u64> = m.vec_with_capacity(100, String::new).unwrap();
        assert!(v.capacity() >= 100);
        assert!(matches!(
            m.vec_with_capacity::<u64>(126, || "scene".into()),
            Err(DemError::HostMemory { bytes: 1008, .. })
        ));
        // Beyond the address space, with the amount unknown: refused, not an abort.
        let unknown = HostMemory::unknown("test");
        assert!(
            unknown
                .vec_with_capacity::<[u8; 64]>(usize::MAX / 2, String::new)
                .is_err()
        );
    }
}
