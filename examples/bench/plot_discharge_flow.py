#!/usr/bin/env python3
"""Mass flow rate of the hopper discharge against time since the gate opened.

Reads a discharge series (the CSV a `hopper discharge` run writes), writes discharge_flow.csv and
discharge_flow.svg into OUTDIR (the SVG by hand, no matplotlib) and prints the mean flow rate over
the steady part. Used for the paper's discharge on the H100: docs/bench/gpu-session17-paper-runs/
(to 92.4 %) and docs/bench/gpu-session20-paper-runs/ (until the hopper was empty).

Flow rate: difference of the discharged mass over consecutive 0.05 s windows of time since the
gate opened (the discharged mass linearly interpolated between the CSV rows at the window ends).
The gate opened at the discharge series' first time (the fill's end state).

Steady part: from 0.2 s after opening until 80 % of the total mass is out. The total mass is not
written to any output; it is derived from the fill log's last line, rms speed = sqrt(2 KE / M):
M = 2 * 2.8847e-2 J / (9.354e-3 m/s)^2 (the 3.72 M fill of sessions 17 and 20; TOTAL_MASS_KG
overrides it).
Usage: python3 examples/bench/plot_discharge_flow.py DISCHARGE.csv OUTDIR
"""
import csv
import os
import sys

if len(sys.argv) != 3:
    sys.exit("usage: plot_discharge_flow.py DISCHARGE.csv OUTDIR")
SRC, OUTDIR = sys.argv[1], sys.argv[2]
WINDOW = 0.05
STEADY_FROM = 0.2
TOTAL_MASS = float(os.environ.get("TOTAL_MASS_KG", 2 * 2.8847e-2 / 9.354e-3 ** 2))  # kg (see above)

rows = list(csv.DictReader(open(SRC)))
t0 = float(rows[0]["time_s"])
ts = [float(r["time_s"]) - t0 for r in rows]
ms = [float(r["discharged_mass_kg"] or 0.0) for r in rows]


def mass_at(t):
    """Discharged mass at time t since opening, linear between rows."""
    if t <= ts[0]:
        return ms[0]
    for i in range(1, len(ts)):
        if t <= ts[i]:
            a = (t - ts[i - 1]) / (ts[i] - ts[i - 1])
            return ms[i - 1] + a * (ms[i] - ms[i - 1])
    raise ValueError(t)


def time_of_mass(m):
    """First time since opening at which the discharged mass reaches m, or None."""
    for i in range(1, len(ts)):
        if ms[i] >= m:
            a = (m - ms[i - 1]) / (ms[i] - ms[i - 1])
            return ts[i - 1] + a * (ts[i] - ts[i - 1])
    return None


out = []
k = 1
while k * WINDOW <= ts[-1] + 1e-12:
    a, b = (k - 1) * WINDOW, k * WINDOW
    ma, mb = mass_at(a), mass_at(b)
    out.append((a, b, 0.5 * (a + b), mb, (mb - ma) / WINDOW))
    k += 1

with open(os.path.join(OUTDIR, "discharge_flow.csv"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["window_start_s_since_open", "window_end_s_since_open", "window_mid_s_since_open",
                "discharged_mass_kg_at_end", "flow_rate_kg_s"])
    for r in out:
        w.writerow([f"{r[0]:.2f}", f"{r[1]:.2f}", f"{r[2]:.3f}", f"{r[3]:.3f}", f"{r[4]:.2f}"])

t80 = time_of_mass(0.8 * TOTAL_MASS)
m_from = mass_at(STEADY_FROM)
print(f"gate opened at t = {t0} s; last row {ts[-1]:.4f} s after opening, "
      f"discharged {ms[-1]:.3f} kg of {TOTAL_MASS:.1f} kg ({100 * ms[-1] / TOTAL_MASS:.1f} %)")
if t80 is not None:
    mean = (0.8 * TOTAL_MASS - m_from) / (t80 - STEADY_FROM)
    print(f"80 % ({0.8 * TOTAL_MASS:.1f} kg) out {t80:.4f} s after opening; mean flow rate "
          f"{STEADY_FROM} s .. {t80:.4f} s after opening: {mean:.1f} kg/s")
else:
    mean = None
    print("80 % of the mass not reached")

# SVG by hand.
W, H, L, R, T, B = 720, 420, 70, 20, 40, 55
xmax = max(0.05, WINDOW * round(ts[-1] / WINDOW + 0.5))
ymax = 50 * int(max(r[4] for r in out) / 50 + 1)
X = lambda x: L + (W - L - R) * x / xmax
Y = lambda y: H - B - (H - T - B) * y / ymax
s = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="12">',
     f'<rect width="{W}" height="{H}" fill="white"/>']
xt = 0.0
while xt <= xmax + 1e-9:
    s.append(f'<line x1="{X(xt):.1f}" y1="{Y(0):.1f}" x2="{X(xt):.1f}" y2="{Y(ymax):.1f}" stroke="#ddd"/>')
    s.append(f'<text x="{X(xt):.1f}" y="{Y(0) + 16:.1f}" text-anchor="middle">{xt:.1f}</text>')
    xt += 0.2
for yt in range(0, ymax + 1, 50):
    s.append(f'<line x1="{X(0):.1f}" y1="{Y(yt):.1f}" x2="{X(xmax):.1f}" y2="{Y(yt):.1f}" stroke="#ddd"/>')
    s.append(f'<text x="{X(0) - 6:.1f}" y="{Y(yt) + 4:.1f}" text-anchor="end">{yt}</text>')
s.append(f'<rect x="{L}" y="{T}" width="{W - L - R}" height="{H - T - B}" fill="none" stroke="black"/>')
pts = " ".join(f"{X(r[2]):.1f},{Y(r[4]):.1f}" for r in out)
s.append(f'<polyline points="{pts}" fill="none" stroke="#1f77b4" stroke-width="2"/>')
for r in out:
    s.append(f'<circle cx="{X(r[2]):.1f}" cy="{Y(r[4]):.1f}" r="2.5" fill="#1f77b4"/>')
if mean is not None:
    s.append(f'<line x1="{X(STEADY_FROM):.1f}" y1="{Y(mean):.1f}" x2="{X(t80):.1f}" y2="{Y(mean):.1f}" '
             f'stroke="#d62728" stroke-dasharray="6,4" stroke-width="1.5"/>')
    s.append(f'<text x="{X(STEADY_FROM) + 4:.1f}" y="{Y(mean) + 16:.1f}" fill="#d62728">mean {mean:.1f} kg/s, '
             f'{STEADY_FROM} s to 80 % out ({t80:.3f} s)</text>')
s.append(f'<text x="{(L + W - R) / 2:.1f}" y="{H - 15}" text-anchor="middle">time since the gate opened (s)</text>')
s.append(f'<text x="18" y="{(T + H - B) / 2:.1f}" text-anchor="middle" '
         f'transform="rotate(-90 18 {(T + H - B) / 2:.1f})">mass flow rate (kg/s), 0.05 s windows</text>')
s.append(f'<text x="{(L + W - R) / 2:.1f}" y="24" text-anchor="middle" font-size="14">Hopper discharge, '
         f'3 723 875 particles, mixed precision, H100 (the run stopped {ts[-1]:.3f} s after opening, {100 * ms[-1] / TOTAL_MASS:.1f} % out)</text>')
s.append("</svg>")
open(os.path.join(OUTDIR, "discharge_flow.svg"), "w").write("\n".join(s) + "\n")
