// Stable LSD radix sort of (key, value) pairs, 4 bits per pass; the host runs {{ radix_passes }} passes,
// which cover every bit of a key below the table size. Each work group owns a block of
// RADIX_BLOCK consecutive elements; each work item owns RADIX_ITEMS consecutive elements of it.
#define RADIX 16u
#define RADIX_ITEMS {{ radix_items }}u
#define RADIX_BLOCK (DEM_WG * RADIX_ITEMS)
// The exclusive scan of the histogram runs in three kernels: sums of blocks of RADIX_SCAN_BLOCK
// entries (radix_block_sums), their scan by one work group (radix_scan), and the scan of each
// block from its offset (radix_scan_blocks), so that every work group of the device takes part.
#define RADIX_SCAN_ITEMS {{ radix_scan_items }}u
#define RADIX_SCAN_BLOCK (DEM_WG * RADIX_SCAN_ITEMS)

// Per-block digit counts, digit-major: hist[digit * num_groups + group].
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void radix_histogram(__global const uint* keys, const uint n, const uint shift,
                     const uint num_groups, __global uint* hist) {
    __local uint counts[RADIX];
    const uint lid = get_local_id(0);
    const uint group = get_group_id(0);
    if (lid < RADIX) counts[lid] = 0;
    barrier(CLK_LOCAL_MEM_FENCE);
    const uint base = group * RADIX_BLOCK;
    for (uint k = 0; k < RADIX_ITEMS; ++k) {
        const uint idx = base + k * DEM_WG + lid;
        if (idx < n) atomic_inc(&counts[(keys[idx] >> shift) & (RADIX - 1u)]);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid < RADIX) hist[lid * num_groups + group] = counts[lid];
}

// Sum of each block of RADIX_SCAN_BLOCK consecutive entries of hist[0 .. total).
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void radix_block_sums(__global const uint* hist, const uint total, __global uint* block_sums) {
    __local uint sums[DEM_WG];
    const uint lid = get_local_id(0);
    const uint base = get_group_id(0) * RADIX_SCAN_BLOCK;
    uint own = 0;
    for (uint k = 0; k < RADIX_SCAN_ITEMS; ++k) {
        const uint idx = base + k * DEM_WG + lid;
        if (idx < total) own += hist[idx];
    }
    sums[lid] = own;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint width = DEM_WG / 2u; width > 0u; width >>= 1) {
        if (lid < width) sums[lid] += sums[lid + width];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lid == 0u) block_sums[get_group_id(0)] = sums[0];
}

// Exclusive prefix sum of each block of hist[0 .. total) in place, starting from the block's
// offset (the exclusive scan of the block sums).
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void radix_scan_blocks(__global uint* hist, const uint total, __global const uint* block_offsets) {
    __local uint sums[DEM_WG];
    const uint lid = get_local_id(0);
    const uint group = get_group_id(0);
    const uint first = group * RADIX_SCAN_BLOCK + lid * RADIX_SCAN_ITEMS;
    uint own = 0;
    for (uint k = 0; k < RADIX_SCAN_ITEMS; ++k) {
        if (first + k < total) own += hist[first + k];
    }
    sums[lid] = own;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint offset = 1; offset < DEM_WG; offset <<= 1) {
        const uint left = lid >= offset ? sums[lid - offset] : 0u;
        barrier(CLK_LOCAL_MEM_FENCE);
        sums[lid] += left;
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    uint running = block_offsets[group] + sums[lid] - own;
    for (uint k = 0; k < RADIX_SCAN_ITEMS; ++k) {
        if (first + k < total) {
            const uint count = hist[first + k];
            hist[first + k] = running;
            running += count;
        }
    }
}

// Exclusive prefix sum of hist[0 .. total) in place, by a single work group (here: of the
// block sums, a few hundred entries at most for millions of particles).
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void radix_scan(__global uint* hist, const uint total) {
    __local uint sums[DEM_WG];
    const uint lid = get_local_id(0);
    const uint chunk = (total + DEM_WG - 1u) / DEM_WG;
    const uint begin = min(lid * chunk, total);
    const uint end = min(begin + chunk, total);
    uint own = 0;
    for (uint i = begin; i < end; ++i) own += hist[i];
    sums[lid] = own;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint offset = 1; offset < DEM_WG; offset <<= 1) {
        const uint left = lid >= offset ? sums[lid - offset] : 0u;
        barrier(CLK_LOCAL_MEM_FENCE);
        sums[lid] += left;
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    uint running = sums[lid] - own;
    for (uint i = begin; i < end; ++i) {
        const uint count = hist[i];
        hist[i] = running;
        running += count;
    }
}

// Moves each pair to its place: block offset of its digit + earlier items of the same digit in
// the block. Items keep their order within a digit, so the sort is stable.
__kernel __attribute__((reqd_work_group_size(DEM_WG, 1, 1)))
void radix_scatter(__global const uint* keys_in, __global const uint* values_in,
                   __global uint* keys_out, __global uint* values_out, const uint n,
                   const uint shift, const uint num_groups, __global const uint* hist) {
    __local uint offsets[RADIX * DEM_WG];
    const uint lid = get_local_id(0);
    const uint group = get_group_id(0);
    const uint first = group * RADIX_BLOCK + lid * RADIX_ITEMS;
    uint counts[RADIX];
    for (uint d = 0; d < RADIX; ++d) counts[d] = 0;
    for (uint k = 0; k < RADIX_ITEMS; ++k) {
        const uint idx = first + k;
        if (idx < n) counts[(keys_in[idx] >> shift) & (RADIX - 1u)] += 1u;
    }
    for (uint d = 0; d < RADIX; ++d) offsets[d * DEM_WG + lid] = counts[d];
    barrier(CLK_LOCAL_MEM_FENCE);
    if (lid < RADIX) {
        uint running = hist[lid * num_groups + group];
        for (uint t = 0; t < DEM_WG; ++t) {
            const uint count = offsets[lid * DEM_WG + t];
            offsets[lid * DEM_WG + t] = running;
            running += count;
        }
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint d = 0; d < RADIX; ++d) counts[d] = offsets[d * DEM_WG + lid];
    for (uint k = 0; k < RADIX_ITEMS; ++k) {
        const uint idx = first + k;
        if (idx < n) {
            const uint key = keys_in[idx];
            const uint pos = counts[(key >> shift) & (RADIX - 1u)]++;
            keys_out[pos] = key;
            values_out[pos] = values_in[idx];
        }
    }
}
