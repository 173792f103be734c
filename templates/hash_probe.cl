{% include "prelude.cl" %}

{% if let Some(hash) = igm_hash %}{% include "hash.cl" %}{% endif %}

// Test kernel: the bucket of each given cell, to compare with the host twin.
__kernel void dem_hash_probe(__global const long* cells, const uint n, __global uint* buckets) {
    const uint i = get_global_id(0);
    if (i >= n) return;
    const ulong c = 3 * (ulong)i;
    buckets[i] = dem_bucket(cells[c], cells[c + 1], cells[c + 2]);
}
