{% include "prelude.cl" %}

{% if let Some(hash) = igm_hash %}{% include "hash.cl" %}{% endif %}

// Test kernel: the bucket of each given cell, to compare with the host twin.
{{ self.signature(kernels::DEM_HASH_PROBE) }} {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const ulong c = 3 * (ulong)i;
    buckets[i] = dem_bucket(cells[c], cells[c + 1], cells[c + 2]);
}
