"""Uncertainty specs and seeded Latin-hypercube samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexsim.model.params import ParameterError, RobotParams
from flexsim.model.sampling import Perturbation, apply_sample, latin_hypercube, load_spec


def test_default_spec_lists_the_seven_parameters_and_their_ranges() -> None:
    spec = {p.name: p for p in load_spec()}
    assert set(spec) == {
        "payload",
        "gear_stiffness",
        "wall_thickness",
        "beam_damping",
        "gear_damping",
        "rotor_inertia",
        "sensor_delay",
    }
    assert (spec["payload"].low, spec["payload"].high) == (0.0, 5.0)
    assert (spec["gear_stiffness"].low, spec["gear_stiffness"].high) == (0.8, 1.2)
    assert spec["beam_damping"].distribution == "loguniform"
    assert (spec["sensor_delay"].low, spec["sensor_delay"].high) == (0.4e-3, 2.0e-3)


def test_latin_hypercube_is_seeded_stratified_and_in_range() -> None:
    spec = load_spec()
    a, b = latin_hypercube(spec, 16, seed=7), latin_hypercube(spec, 16, seed=7)
    assert a == b  # bit-identical
    assert a != latin_hypercube(spec, 16, seed=8)
    for p in spec:
        v = np.array([s[p.name] for s in a])
        assert np.all((v >= p.low) & (v <= p.high))
        # one sample per 1/16 stratum of the distribution's quantile
        u = (
            np.log(v / p.low) / np.log(p.high / p.low)
            if p.distribution == "loguniform"
            else (v - p.low) / (p.high - p.low)
        )
        assert sorted(np.floor(u * 16).astype(int).tolist()) == list(range(16)), p.name


def test_apply_sample_scales_and_replaces(params: RobotParams) -> None:
    spec = load_spec()
    sample = {p.name: p.high for p in spec}
    perturbed, sim = apply_sample(params, spec, sample)
    np.testing.assert_allclose(perturbed.drives.gear_stiffness, 1.2 * params.drives.gear_stiffness)
    assert perturbed.payload_mass == 5.0
    assert perturbed.tube.wall_thickness == pytest.approx(1.1 * params.tube.wall_thickness)
    assert sim == {"sim.sensor_delay": 2.0e-3}
    assert params.payload_mass == 0.0  # the nominal is untouched


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (
            '[parameters.x]\nkey = "tube.colour"\nmode = "scale"\ndistribution = "uniform"\n'
            "low = 1\nhigh = 2\n",
            "unknown key 'tube.colour'",
        ),
        (
            '[parameters.x]\nkey = "payload.mass"\nmode = "scale"\ndistribution = "normal"\n'
            "low = 1\nhigh = 2\n",
            "distribution 'normal' must be one of",
        ),
        (
            '[parameters.x]\nkey = "payload.mass"\nmode = "value"\ndistribution = "uniform"\n'
            "low = 3\nhigh = 2\n",
            "low <= high, got low = 3.0, high = 2.0",
        ),
        ('[parameters.x]\nkey = "payload.mass"\nmode = "value"\n', "lacks \\['distribution'"),
        ("[parameters\n", "not valid TOML"),
        ("title = 'no parameters'\n", r"needs a \[parameters.<name>\] table"),
    ],
)
def test_bad_specs_name_the_problem(tmp_path: Path, body: str, match: str) -> None:
    f = tmp_path / "spec.toml"
    f.write_text(body)
    with pytest.raises(ParameterError, match=match):
        load_spec(f)


def test_perturbed_value_out_of_range_is_a_parameter_error(params: RobotParams) -> None:
    spec = (Perturbation("payload", "payload.mass", "value", "uniform", 0.0, 9.0),)
    with pytest.raises(ParameterError, match=r"payload\.mass"):
        apply_sample(params, spec, {"payload": 9.0})
