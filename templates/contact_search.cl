{% include "prelude.cl" %}

{% include "prefix_sum.cl" %}

{% if let Some(hash) = igm_hash %}{% include "hash.cl" %}

{% include "igm.cl" %}
{% else %}{% include "ugm.cl" %}
{% endif %}
