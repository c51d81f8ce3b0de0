"""A whole study in a dozen lines: the model hoverfly through the pipeline
with the quasi-steady model (seconds), its linear analysis beside the
published derivatives', and a figure.  Run from the repository root:

    .venv/bin/python examples/quasi_steady_study.py [OUTPUT_FOLDER]
"""

import sys
from pathlib import Path

from derivs import analyze, load_derivative_set, run_study, write_figures

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/example")
study = run_study("cases/hoverfly.toml", aero="quasi-steady", out=out / "hoverfly-qs.h5")
published = analyze(load_derivative_set("cases/hoverfly-published-derivatives.toml"))
print("equilibrium:", study.equilibrium.point.describe())
print("Mu+ =", round(study.derivatives.stability["Mu"], 3), "(published 2.32)")
for ours, theirs in zip(study.analysis.modes, published.modes):
    print(f"mode {ours.index}: {ours.eigenvalue:.4f} (published {theirs.eigenvalue:.4f})")
figures = write_figures(study.analysis, out / "figures")
print("figures:", ", ".join(str(f) for f in figures))
