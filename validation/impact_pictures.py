"""Pictures for the impact study (thesis Figs. 5.6-5.8): each design with the bonds the impact
broke, and the fracture energy over time of every design under the same impact.

    python validation/impact_pictures.py [runs/studies/impact-fracture] [docs/img/validation]
"""
import copy
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from deto_engines.case import _Loader, parse_case  # noqa: E402
from deto_engines.errors import DetoError  # noqa: E402
from deto_engines.model import Model  # noqa: E402
from deto_engines.output import draw_design  # noqa: E402
from deto_engines.registry import create_engine  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("compliance-only", "combined", "fracture-only")


def main(folder="runs/studies/impact-fracture", out="docs/img/validation"):
    folder, out = Path(folder), Path(out)
    base = yaml.load((ROOT / "cases/impact_fracture.yaml").read_text(), Loader=_Loader)
    model = Model.from_case(parse_case(copy.deepcopy(base), ROOT / "cases/impact_fracture.yaml"))
    runs = {v: np.load(folder / v / "chi.npy") for v in VARIANTS if (folder / v / "chi.npy").is_file()}
    fig, axes = plt.subplots(len(runs), 1, figsize=(6, 1.8 * len(runs)), squeeze=False)
    fig2, ax2 = plt.subplots(figsize=(6, 3.5))
    with create_engine("lammps", {"break_every": 1}) as eng:
        eng.setup(model)
        for ax, (label, chi) in zip(axes[:, 0], runs.items()):
            res = eng.evaluate(chi, ["impact"]).results["impact"]
            draw_design(fig, ax, model, chi)
            x = model.positions
            for b in res.info["broken_bonds"]:
                i, j = model.bonds[b]
                ax.plot(*x[[i, j]].T, color="red", lw=1.5)
            s = res.series
            ax.set_title(f"{label}: U_frac = {s['fracture'][-1]:.3g} J, "
                         f"{s['broken'][-1]} broken bonds", fontsize=9)
            ax2.plot(s["time"] * 1e3, s["fracture"], label=label)
            try:
                static = eng.evaluate(chi, ["static"]).results["static"]
                compliance = f"{static.external_work - static.strain_energy:.4g} J"
            except DetoError as e:          # a disconnected design carries no static load
                compliance = f"no equilibrium ({str(e).splitlines()[0][:80]}...)"
            print(f"{label}: U_frac {s['fracture'][-1]:.4g} J, broken {s['broken'][-1]}, "
                  f"U* {compliance}")
    ax2.set_xlabel("time (ms)")
    ax2.set_ylabel("fracture energy (J)")
    ax2.legend()
    fig.tight_layout()
    fig2.tight_layout()
    fig.savefig(out / "impact_designs.png", dpi=120)
    fig2.savefig(out / "impact_fracture_energy.png", dpi=120)


if __name__ == "__main__":
    main(*sys.argv[1:])
