// Cell hash: {{ hash.name }}, table of {{ table_size }} buckets.
#define DEM_TABLE_SIZE {{ table_size }}u
{% if hash.name == "uniform" %}
// Uniform: linear index of the cell wrapped into a {{ hash.wrap[0] }} x {{ hash.wrap[1] }} x {{ hash.wrap[2] }} grid.
inline ulong dem_hash_code(const long x, const long y, const long z) {
    long wx = x % {{ hash.wrap[0] }}L;
    long wy = y % {{ hash.wrap[1] }}L;
    long wz = z % {{ hash.wrap[2] }}L;
    if (wx < 0) wx += {{ hash.wrap[0] }}L;
    if (wy < 0) wy += {{ hash.wrap[1] }}L;
    if (wz < 0) wz += {{ hash.wrap[2] }}L;
    return ((ulong)wz * {{ hash.wrap[1] }}UL + (ulong)wy) * {{ hash.wrap[0] }}UL + (ulong)wx;
}
{% else if hash.name == "morton" %}
// Morton (Z-order): bit k of the low 21 bits of each axis goes to bit 3k (+1 for y, +2 for z).
inline ulong dem_morton_spread(ulong v) {
    v &= 0x1FFFFFUL;
    v = (v | (v << 32)) & 0x001F00000000FFFFUL;
    v = (v | (v << 16)) & 0x001F0000FF0000FFUL;
    v = (v | (v << 8)) & 0x100F00F00F00F00FUL;
    v = (v | (v << 4)) & 0x10C30C30C30C30C3UL;
    v = (v | (v << 2)) & 0x1249249249249249UL;
    return v;
}

inline ulong dem_hash_code(const long x, const long y, const long z) {
    return dem_morton_spread((ulong)x) | (dem_morton_spread((ulong)y) << 1)
        | (dem_morton_spread((ulong)z) << 2);
}
{% else if hash.name == "universal_cw" %}
// Carter-Wegman universal hash of the packed 63-bit cell key, modulo the prime 2^61 - 1.
#define DEM_CW_P 0x1FFFFFFFFFFFFFFFUL

// (hi * 2^64 + lo) mod (2^61 - 1), for hi < 2^59.
inline ulong dem_mod_mersenne61(const ulong hi, const ulong lo) {
    ulong s = (lo & DEM_CW_P) + ((lo >> 61) | (hi << 3));
    s = (s & DEM_CW_P) + (s >> 61);
    return s >= DEM_CW_P ? s - DEM_CW_P : s;
}

inline ulong dem_hash_code(const long x, const long y, const long z) {
    const ulong key = ((ulong)x & 0x1FFFFFUL) | (((ulong)y & 0x1FFFFFUL) << 21)
        | (((ulong)z & 0x1FFFFFUL) << 42);
    const ulong a = {{ hash.cw_a }}UL;
    ulong r = dem_mod_mersenne61(mul_hi(a, key), a * key) + {{ hash.cw_b }}UL;
    return r >= DEM_CW_P ? r - DEM_CW_P : r;
}
{% else if hash.name == "universal_teschner" %}
// Teschner et al. (2003): XOR of the coordinates times three primes, wrapping 64-bit arithmetic.
inline ulong dem_hash_code(const long x, const long y, const long z) {
    return ((ulong)x * 73856093UL) ^ ((ulong)y * 19349663UL) ^ ((ulong)z * 83492791UL);
}
{% endif %}
inline uint dem_bucket(const long x, const long y, const long z) {
{% if table_size_is_power_of_two %}    return (uint)(dem_hash_code(x, y, z) & {{ table_size_minus_one }}UL);
{% else %}    return (uint)(dem_hash_code(x, y, z) % {{ table_size }}UL);
{% endif %}}
