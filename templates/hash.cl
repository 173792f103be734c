// Cell hash: {{ hash.name }}, table of {{ table_size }} buckets. The hash code is the kernel-DSL
// function {{ hash.function }} (dem-codegen/src/hash.rs or the scenario), with its callees.
#define DEM_TABLE_SIZE {{ table_size }}u

{{ hash.source }}
inline ulong dem_hash_code(const long x, const long y, const long z) {
    return {{ hash.function }}(x, y, z);
}

inline uint dem_bucket(const long x, const long y, const long z) {
{% if table_size_is_power_of_two %}    return (uint)(dem_hash_code(x, y, z) & {{ table_size_minus_one }}UL);
{% else %}    return (uint)(dem_hash_code(x, y, z) % {{ table_size }}UL);
{% endif %}}
