"""Regenerates ``docs/results.md`` and ``docs/figures/``: compare, ablate and robustness on the
desk, and a plain account of where the simulation agrees with the paper.

    python -m results_generator            # or: make results
    python -m results_generator --quick    # a small run to try the generator (not for docs)
    python -m results_generator --render-only   # rewrite the text from docs/results.json

Uses ``docs/gains/<controller>.toml`` when present (as written by ``spherepilot-sim tune``).
Default size: compare 3 experiments x 4 controllers, 17 ablation variants x 3 experiments,
robustness 10 samples (plant family), 4 (noise family) and 6 (combined: both at once) x 4
controllers x 6 speeds.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

SPEEDS_M_S = (3.0, 3.5, 4.0, 5.0, 6.0, 8.0)


@dataclass(frozen=True, slots=True)
class Size:
    """How much the generator runs (0 samples: skip that robustness family)."""

    plant_seeds: int = 10
    noise_seeds: int = 4
    combined_seeds: int = 6
    speeds_m_s: tuple[float, ...] = SPEEDS_M_S
    experiments: tuple[int, ...] = (1, 2, 3)
    variants: tuple[str, ...] | None = None  # None: all
    fractional_operators: tuple[str, ...] | None = None
    """Operators of section 5's closed-loop check (None: all of the fractional study's)."""

    def family_seeds(self) -> tuple[tuple[str, int], ...]:
        """(family, samples) of the robustness families that run."""
        return tuple((f, n) for f, n in (("plant", self.plant_seeds), ("noise", self.noise_seeds),
                                        ("combined", self.combined_seeds)) if n > 0)


QUICK = Size(plant_seeds=2, noise_seeds=1, combined_seeds=1, speeds_m_s=(3.0, 5.0),
             experiments=(1,), variants=("cfe-0.65", "adapt-off"),
             fractional_operators=("cfe-3",))


@dataclass(frozen=True, slots=True)
class Outputs:
    """Where the generator writes."""

    markdown: Path
    figures: Path
    gains_dir: Path


def _stage(name: str, started: float) -> None:
    print(f"results: {name} done at {time.perf_counter() - started:.0f} s", file=sys.stderr,
          flush=True)


def run_all(size: Size, out: Outputs, workers: int | None) -> dict[str, Any]:
    """Run the three studies, write the figures; the documents and timings."""
    from results_generator.tuning import FRACTIONAL_FILE, tuning_document
    from sim_bridge.desk.grid import gains_file
    from sim_bridge.studies import ablate, compare
    from sim_bridge.studies.common import controller_gains
    from sim_bridge.studies.plots_sweep import plot_speed_sweep
    from sim_bridge.studies.robustness import run_robustness

    started = time.perf_counter()
    gains_dir = str(out.gains_dir) if out.gains_dir.is_dir() else None
    controllers = ("fai-hsmc", "ahsmc", "hsmc", "pid")
    gains = controller_gains(controllers, gains_dir)  # read once: the same for every study
    fractional = out.gains_dir / FRACTIONAL_FILE
    tuning = tuning_document(gains, workers or 1, gains_file(str(fractional), "fai-hsmc")
                             if fractional.is_file() else None)
    _stage("tuning costs", started)
    cmp_run = compare.run_compare(size.experiments, controllers, gains=gains,
                                  workers=workers, keep_traces=True, quiet=False)
    cmp_doc = compare.compare_document(cmp_run)
    figures = compare.write_compare_figures(cmp_run, out.figures)
    cmp_text = compare.compare_text(cmp_run, cmp_doc)
    _stage("compare", started)
    from results_generator.band import band_document
    from results_generator.fractional import fractional_document

    fractional_doc = fractional_document(cmp_run.results, size.experiments, out.figures,
                                         workers or 1, size.fractional_operators,
                                         size.plant_seeds, size.speeds_m_s)
    fractional_doc["band"] = band_document(cmp_run.results)
    figures.append(Path(fractional_doc["figure"]))
    _stage("fractional", started)
    variants = ablate.select_variants(size.variants)
    abl = ablate.run_ablation(size.experiments, variants, workers=workers, keep_traces=True,
                              quiet=False)
    abl_doc = ablate.ablation_document(abl, variants)
    figures += ablate.write_ablation_figures(abl, out.figures)
    _stage("ablate", started)
    rob = {family: run_robustness(controllers, size.speeds_m_s, seeds, families=(family,),
                                  gains=gains, workers=workers, quiet=False)
           for family, seeds in size.family_seeds()}
    cells = [c for doc in rob.values() for c in doc["cells"]]
    figures.append(plot_speed_sweep(cells, out.figures / "robustness-speed.png"))
    _stage("robustness", started)
    return {"compare": cmp_doc, "compare_text": cmp_text, "gains": dict(
                (n, g.source) for n, g in cmp_run.gains.items()),
            "ablate": abl_doc, "robustness": rob, "tuning": tuning, "figures": figures,
            "fractional": fractional_doc,
            "wall_s": time.perf_counter() - started, "size": size}


def save_data(data: Mapping[str, Any], path: Path) -> None:
    """The run's documents as JSON beside the markdown (``--render-only`` rewrites the text
    from it without running anything)."""
    from sim_bridge.studies.common import dump_json

    plain = {**data, "size": asdict(data["size"]),
             "figures": [str(f) for f in data["figures"]]}
    path.write_text(dump_json(plain) + "\n", encoding="utf-8")


def load_data(path: Path) -> dict[str, Any]:
    """What :func:`save_data` wrote, with ``size`` and ``figures`` as objects again."""
    data = json.loads(path.read_text(encoding="utf-8"))
    size = data["size"]
    data["size"] = Size(size["plant_seeds"], size["noise_seeds"], size.get("combined_seeds", 0),
                        tuple(size["speeds_m_s"]), tuple(size["experiments"]),
                        None if size["variants"] is None else tuple(size["variants"]),
                        None if size.get("fractional_operators") is None
                        else tuple(size["fractional_operators"]))
    data["figures"] = [Path(f) for f in data["figures"]]
    return data


def main(argv: Sequence[str] | None = None) -> int:
    from results_generator.text import results_markdown
    from sim_bridge.desk.grid import default_workers

    parser = argparse.ArgumentParser(prog="python -m results_generator",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/results.md", help="markdown file to write")
    parser.add_argument("--figures", default="docs/figures", help="directory for the PNGs")
    parser.add_argument("--gains-dir", default="docs/gains",
                        help="gains files DIR/<controller>.toml, used when present")
    parser.add_argument("--workers", type=int, help="worker processes (default: one per core)")
    parser.add_argument("--quick", action="store_true", help="a small run (not for docs)")
    parser.add_argument("--render-only", action="store_true",
                        help="rewrite the markdown from the JSON beside it, running nothing")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error("--workers must be at least 1")
    out = Outputs(Path(args.out), Path(args.figures), Path(args.gains_dir))
    sidecar = out.markdown.with_suffix(".json")
    if args.render_only:
        if not sidecar.is_file():
            parser.error(f"--render-only needs {sidecar} (written by a full run)")
        data = load_data(sidecar)
    else:
        workers = args.workers or default_workers()
        data = run_all(QUICK if args.quick else Size(), out, workers)
        data["workers"] = workers
        out.markdown.parent.mkdir(parents=True, exist_ok=True)
        save_data(data, sidecar)
    out.markdown.write_text(results_markdown(data, out.markdown.parent), encoding="utf-8")
    print(f"wrote {out.markdown} ({sidecar.name} beside it) and {len(data['figures'])} figures "
          f"in {out.figures} ({data['wall_s'] / 60.0:.1f} min on {data['workers']} workers)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
