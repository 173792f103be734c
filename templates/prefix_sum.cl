// Exclusive prefix sum of a uint array in place, in three kernels: sums of blocks of SCAN_BLOCK
// entries (scan_block_sums), their scan by one work group (scan_single_group), and the scan of
// each block from its offset (scan_blocks), so that every work group of the device takes part.
// The block kernels loop over the blocks by work group (the runtime may launch fewer groups
// than blocks: they return at once between rebuilds, where every work item launched costs).
// Every sum saturates (add_sat; saturating addition of non-negative words is associative): a
// prefix past 2^32 - 1 reads 0xffffffff, so lists whose entries outgrow 32-bit indices read as
// needing more than any storage (which holds at most 2^32 - 2) instead of wrapping to a small
// total. Below that every prefix is exact.
#define SCAN_ITEMS {{ scan_items }}u
#define SCAN_BLOCK (DEM_WG * SCAN_ITEMS)
#define DEM_FOR_EACH_GROUP(block, count) \
    for (uint block = get_group_id(0); block < (count); block += get_num_groups(0))

// Sum of `own` over the work items before this one (a Hillis-Steele scan in `sums`, one entry
// per work item, saturating); every work item of the group must call it.
inline uint dem_exclusive_scan_in_group(__local uint* sums, const uint lid, const uint own) {
    sums[lid] = own;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (uint offset = 1; offset < DEM_WG; offset <<= 1) {
        const uint left = lid >= offset ? sums[lid - offset] : 0u;
        barrier(CLK_LOCAL_MEM_FENCE);
        sums[lid] = add_sat(sums[lid], left);
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    return lid > 0u ? sums[lid - 1u] : 0u;
}

// Sum of each block of SCAN_BLOCK consecutive entries of values[0 .. total).
{{ self.signature(kernels::SCAN_BLOCK_SUMS) }} {
    __local uint sums[DEM_WG];
    if (!dem_rebuilding(rebuild)) return;
    const uint lid = get_local_id(0);
    DEM_FOR_EACH_GROUP(block, (total + SCAN_BLOCK - 1u) / SCAN_BLOCK) {
        const uint base = block * SCAN_BLOCK;
        uint own = 0;
        for (uint k = 0; k < SCAN_ITEMS; ++k) {
            const uint idx = base + k * DEM_WG + lid;
            if (idx < total) own = add_sat(own, values[idx]);
        }
        sums[lid] = own;
        barrier(CLK_LOCAL_MEM_FENCE);
        for (uint width = DEM_WG / 2u; width > 0u; width >>= 1) {
            if (lid < width) sums[lid] = add_sat(sums[lid], sums[lid + width]);
            barrier(CLK_LOCAL_MEM_FENCE);
        }
        if (lid == 0u) block_sums[block] = sums[0];
        // The next block's sums overwrite these only after work item 0 has read them.
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

// Index into a block staged in local memory, padded by one word every 32, so that work items
// reading SCAN_ITEMS consecutive entries each hit distinct banks.
#define SCAN_PADDED(k) ((k) + ((k) >> 5))

// Exclusive prefix sum of each block of values[0 .. total) in place, starting from the block's
// offset (the exclusive scan of the block sums). The block passes through local memory, so that
// global memory is read and written in coalesced rows while every work item scans SCAN_ITEMS
// consecutive entries.
{{ self.signature(kernels::SCAN_BLOCKS) }} {
    __local uint tile[SCAN_PADDED(SCAN_BLOCK)];
    __local uint sums[DEM_WG];
    if (!dem_rebuilding(rebuild)) return;
    const uint lid = get_local_id(0);
    DEM_FOR_EACH_GROUP(block, (total + SCAN_BLOCK - 1u) / SCAN_BLOCK) {
        const uint base = block * SCAN_BLOCK;
        for (uint k = 0; k < SCAN_ITEMS; ++k) {
            const uint e = k * DEM_WG + lid;
            tile[SCAN_PADDED(e)] = base + e < total ? values[base + e] : 0u;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        const uint first = lid * SCAN_ITEMS;
        uint own = 0;
        for (uint k = 0; k < SCAN_ITEMS; ++k) own = add_sat(own, tile[SCAN_PADDED(first + k)]);
        uint running = add_sat(block_offsets[block], dem_exclusive_scan_in_group(sums, lid, own));
        for (uint k = 0; k < SCAN_ITEMS; ++k) {
            const uint count = tile[SCAN_PADDED(first + k)];
            tile[SCAN_PADDED(first + k)] = running;
            running = add_sat(running, count);
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        for (uint k = 0; k < SCAN_ITEMS; ++k) {
            const uint e = k * DEM_WG + lid;
            if (base + e < total) values[base + e] = tile[SCAN_PADDED(e)];
        }
        // The next block's entries overwrite the tile only after every work item has read it.
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

// Exclusive prefix sum of values[0 .. total) in place, by a single work group (here: of the
// block sums, one per SCAN_BLOCK buckets: about 18 000 for S5 of 3.7 million particles with
// work groups of 128, so about 140 entries summed in sequence per work item).
{{ self.signature(kernels::SCAN_SINGLE_GROUP) }} {
    __local uint sums[DEM_WG];
    if (!dem_rebuilding(rebuild)) return;
    const uint lid = get_local_id(0);
    const uint chunk = (total + DEM_WG - 1u) / DEM_WG;
    const uint begin = min(lid * chunk, total);
    const uint end = min(begin + chunk, total);
    uint own = 0;
    for (uint i = begin; i < end; ++i) own = add_sat(own, values[i]);
    uint running = dem_exclusive_scan_in_group(sums, lid, own);
    for (uint i = begin; i < end; ++i) {
        const uint count = values[i];
        values[i] = running;
        running = add_sat(running, count);
    }
}
