{% include "prelude.cl" %}

{% if let Some(hash) = igm_hash %}{% include "hash.cl" %}

{% include "radix_sort.cl" %}

{% include "igm.cl" %}
{% else %}{% include "ugm.cl" %}
{% endif %}
