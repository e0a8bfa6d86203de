"""Measurement: how far the lightly damped end-pose modes move over a mismatch spec's ranges.

For the paper's end pose and the end poses of the first ``--motions`` workspace motions (seed
0), :func:`flexsim.mode_aware.frequency_band` perturbs each parameter of the spec
(default ``models/mismatch_known_payload.toml``: what is uncertain when the payload is known)
to its low and high end and reads the closed-loop modes (AC, nominal controller) of the
perturbed MJCF robot. Prints JSON: per pose the modes, each parameter's largest relative shift
and their sum (the band), and the median and largest band: the default shaper band
(``flexsim.mode_aware.DEFAULT_BAND``) comes from here.
Run: ``python benchmarks/mode_band.py [--motions 6] [--spec FILE]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from flexsim.mode_aware import DEFAULT_BAND, frequency_band
from flexsim.model.params import load_params, models_dir
from flexsim.model.reduced import build_reduced_model
from flexsim.model.sampling import load_spec
from flexsim.motion.workspace import sample_motions


def main(motions: int, spec_path: Path) -> dict[str, object]:
    params = load_params()
    model = build_reduced_model(params)
    spec = load_spec(spec_path)
    ends = [("paper line", params.path.end)]
    ends += [(f"motion {m.id}", m.end) for m in sample_motions(model.kinematics, motions, 0)]
    poses = []
    for name, end in ends:
        band = frequency_band(model, spec, model.kinematics.ik(end))
        poses.append({"pose": name, "tcp": list(map(float, end)), **band})
    bands = [p["band"] for p in poses]
    return {
        "spec": str(spec_path),
        "poses": poses,
        "band_median": statistics.median(bands),
        "band_max": max(bands),
        "default_band": DEFAULT_BAND,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motions", type=int, default=6)
    ap.add_argument("--spec", type=Path, default=models_dir() / "mismatch_known_payload.toml")
    a = ap.parse_args()
    print(json.dumps(main(a.motions, a.spec), indent=1))
