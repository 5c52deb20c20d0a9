#!/usr/bin/env python3
"""Zero-energy (hourglass) modes of the implicit tangent against particle density.

The multigrid hierarchy exports its fine matrix A = M / (beta dt^2) + K (MueLu's
"export data"; node blocks, SPD-projected K) for the same body at rest under gravity
at two steps dt1, dt2, so that F = I and K is the same in both. Then
    M = (A1 - A2) / (s1 - s2),  K = A1 - s1 M,  s = 1 / (beta dt^2),
and the generalised eigenvalues K v = omega^2 M v count the modes that only the mass
term holds: a free body has 6 (rigid motion); the rest are modes the particles'
quadrature does not see. Usage: zero_energy_modes.py OUT_DIR PPC... (reads
OUT_DIR/ppc_<p>/dt_<dt>/A_0.m, writes OUT_DIR/modes.csv). Needs numpy (Debian
python3-numpy, installed by scripts/setup_deps.sh).
"""
import csv
import sys

import numpy as np

BETA = 0.25
DTS = (1e-3, 2e-3)
THRESHOLDS = (1e2, 1e4, 1e5, 1e6)  # omega^2 [1/s^2]; the body's lowest elastic mode is ~1e6


def read_matrix_market(path):
    with open(path) as f:
        lines = [line for line in f if not line.startswith("%")]
    rows, cols, _ = map(int, lines[0].split()[:3])
    a = np.zeros((rows, cols))
    for line in lines[1:]:
        i, j, v = line.split()
        a[int(i) - 1, int(j) - 1] += float(v)
    return a


def main():
    out, densities = sys.argv[1], sys.argv[2:]
    table = []
    for ppc in densities:
        a1, a2 = (read_matrix_market(f"{out}/ppc_{ppc}/dt_{dt:g}/A_0.m") for dt in DTS)
        if a1.shape != a2.shape:
            raise SystemExit(f"ppc {ppc}: the two steps have different free nodes ({a1.shape}, {a2.shape})")
        s1, s2 = (1.0 / (BETA * dt * dt) for dt in DTS)
        mass = (a1 - a2) / (s1 - s2)
        stiffness = a1 - s1 * mass
        m = np.diag(mass).copy()
        if np.abs(mass - np.diag(m)).max() > 1e-12 * m.max():
            raise SystemExit(f"ppc {ppc}: the mass term is not diagonal")
        keep = m > 0
        scale = 1.0 / np.sqrt(m[keep])
        s = scale[:, None] * stiffness[np.ix_(keep, keep)] * scale[None, :]
        omega2 = np.linalg.eigvalsh(0.5 * (s + s.T))
        row = {"ppc": ppc, "unknowns": len(omega2), "min_mass_ratio": f"{m[keep].min() / m[keep].max():.2e}",
               "max_omega2": f"{omega2.max():.3e}"}
        for t in THRESHOLDS:
            row[f"below_{t:g}"] = int(np.sum(omega2 < t))
        table.append(row)
        print(row)
    with open(f"{out}/modes.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)


if __name__ == "__main__":
    main()
