"""Times NVIDIA Warp's HashGrid on the particle sets `bench peer --points DIR` wrote, with the
peer script's own kernel and timing (`../shared/peers/warp_contact_search.py`, imported
unchanged), and compares with our times from `peer_ours.csv`.

    python3 warp_peer.py PEER_SCRIPT_DIR POINTS_DIR OURS_CSV OUT_DIR

Writes OUT_DIR/peer_warp.csv and OUT_DIR/peer.md (our f32 search against Warp's, same sets)."""
import csv, os, sys

sys.path.insert(0, sys.argv[1])
import numpy as np  # noqa: E402
import warp as wp  # noqa: E402
import warp_contact_search as peer  # noqa: E402

points_dir, ours_csv, out_dir = sys.argv[2], sys.argv[3], sys.argv[4]
rows = []
for case in csv.DictReader(open(os.path.join(points_dir, "cases.csv"), encoding="utf-8")):
    pts = np.load(os.path.join(points_dir, case["file"])).astype(np.float32)
    r = float(case["radius"])
    n = len(pts)
    for f in map(int, case["factors"].split()):
        d = max(1, round((f * n) ** (1 / 3)))
        b, q, c, ca, m = peer.bench(pts, r, (d, d, d), 10)
        rows.append(dict(case=case["case"], particles=n, table=f"S{f}", build_ms=b, query_ms=q,
                         total_ms=b + q, contacts=c))
        print(f"{case['case']:<24} S{f} warp build {b:.3f} + query {q:.3f} = {b + q:.3f} ms, {c} contacts",
              flush=True)
with open(os.path.join(out_dir, "peer_warp.csv"), "w", encoding="utf-8") as fh:
    w = csv.DictWriter(fh, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)

ours = list(csv.DictReader(open(ours_csv, encoding="utf-8")))
md = [f"Warp {wp.config.version} on {wp.get_device().name}; the same particle sets (f32). Times are "
      "wall clock per search (Warp: build + query, each synchronised; ours: `search.run` then "
      "`finish`, averaged over 10), contacts are pairs.\n",
      "| case | N | table | Warp ms | ours uniform ms | ours morton ms | Warp ÷ best ours | contacts Warp | contacts ours |",
      "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
for row in rows:
    mine = {o["method"].split()[1]: o for o in ours
            if o["case"] == row["case"] and o["method"].endswith(" " + row["table"])}
    uni, mor = mine.get("uniform"), mine.get("morton")
    best = min(float(x["search_ms_wall"]) for x in mine.values())
    md.append(f"| {row['case']} | {row['particles']} | {row['table']} | {row['total_ms']:.3f} | "
              f"{float(uni['search_ms_wall']):.3f} | {float(mor['search_ms_wall']):.3f} | "
              f"{row['total_ms'] / best:.2f} | {row['contacts']} | {uni['contacts']} |")
open(os.path.join(out_dir, "peer.md"), "w", encoding="utf-8").write("\n".join(md) + "\n")
print("\n".join(md))
