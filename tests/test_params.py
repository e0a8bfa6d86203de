"""Parameter file: loading, derived values, and the errors for bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from flexsim.model.params import (
    DEFAULT_PARAMS_PATH,
    SCHEMA,
    ParameterError,
    RobotParams,
    load_params,
    parameter_table,
    with_overrides,
)


def test_default_file_values(params: RobotParams) -> None:
    assert params.link_lengths.tolist() == [1.0, 1.0]
    assert params.drives.gear_ratio.tolist() == [100.0, 100.0, 160.0]
    assert params.limits.Q_A.tolist() == [185.0] * 3
    assert params.limits.dq_M.tolist() == [8.9, 8.9, 5.56]
    assert params.limits.d3q_A.tolist() == [300.0, 360.0, 780.0]
    assert params.sensors.control_cycle == pytest.approx(400e-6)
    assert params.path.length == pytest.approx(np.sqrt(1.5**2 + 1.5**2))


def test_derived_section_values(params: RobotParams) -> None:
    t = params.tube
    b, bi = 0.030, 0.027
    assert t.area == pytest.approx(b**2 - bi**2)
    assert t.second_moment == pytest.approx((b**4 - bi**4) / 12)
    # W = 1.55 cm^3, and 185 Nm / W is almost exactly sigma_max
    assert t.section_modulus * 1e6 == pytest.approx(1.55, abs=0.005)
    assert t.sigma_max == pytest.approx(270e6 / 2.2)
    assert 185.0 / t.section_modulus == pytest.approx(t.sigma_max, rel=0.03)
    assert t.mass_per_length == pytest.approx(7850 * (b**2 - bi**2))
    # Bredt: J = 4 A_m^2 t / s for the mid-line square of width b - t
    bm = b - 0.0015
    assert t.torsion_constant == pytest.approx(4 * bm**4 * 0.0015 / (4 * bm))
    assert params.drives.rotor_inertia.tolist() == pytest.approx([1.5, 1.5, 3.84])
    assert params.limits.Q_M.tolist() == pytest.approx([280.0, 280.0, 448.0])


def test_every_value_has_unit_and_source() -> None:
    text = DEFAULT_PARAMS_PATH.read_text()
    for key in SCHEMA:
        leaf = key.split(".")[-1]
        assert f"{leaf} = {{ value" in text, key
    assert text.count("source =") >= len(SCHEMA)


def test_table_lists_every_key(params: RobotParams) -> None:
    names = [r[0] for r in parameter_table(params)]
    assert set(SCHEMA) <= set(names)
    assert "derived.tube.section_modulus" in names


def test_digest_changes_with_values(params: RobotParams) -> None:
    other = with_overrides(params, {"payload.mass": 1.0})
    assert other.digest() != params.digest()
    assert with_overrides(params, {}).digest() == params.digest()
    assert other.payload_mass == 1.0


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


def _default_text() -> str:
    return DEFAULT_PARAMS_PATH.read_text()


def test_malformed_toml(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="not valid TOML"):
        load_params(_write(tmp_path, "[geometry\nx = 1"))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="does not exist"):
        load_params(tmp_path / "nope.toml")


def test_missing_key(tmp_path: Path) -> None:
    text = "\n".join(
        line for line in _default_text().splitlines() if not line.startswith("density =")
    )
    with pytest.raises(ParameterError, match=r"missing key 'tube\.density'"):
        load_params(_write(tmp_path, text))


def test_negative_mass(tmp_path: Path) -> None:
    text = _default_text().replace(
        'mass = { value = 4.0, unit = "kg"', 'mass = { value = -4.0, unit = "kg"'
    )
    with pytest.raises(ParameterError, match=r"bodies\.elbow_housing\.mass' = -4\.0 must be >= 0"):
        load_params(_write(tmp_path, text))


def test_wrong_unit(tmp_path: Path) -> None:
    text = _default_text().replace(
        'outer_width = { value = 0.030, unit = "m"', 'outer_width = { value = 30, unit = "mm"'
    )
    with pytest.raises(ParameterError, match=r"tube\.outer_width' has unit 'mm', expected 'm'"):
        load_params(_write(tmp_path, text))


def test_wrong_shape(tmp_path: Path) -> None:
    text = _default_text().replace("[100.0, 100.0, 160.0]", "[100.0, 160.0]")
    with pytest.raises(ParameterError, match=r"drives\.gear_ratio.*list of 3 numbers"):
        load_params(_write(tmp_path, text))


def test_value_not_a_table(tmp_path: Path) -> None:
    text = _default_text().replace(
        'gravity = { value = 9.81, unit = "m/s^2", source = "catalogue: standard gravity, '
        'acting along -z" }',
        "gravity = 9.81",
    )
    with pytest.raises(ParameterError, match=r"environment\.gravity' = 9\.81 must be a table"):
        load_params(_write(tmp_path, text))


def test_wall_thicker_than_tube(params: RobotParams) -> None:
    with pytest.raises(ParameterError, match="wall_thickness"):
        with_overrides(params, {"tube.wall_thickness": 0.02})


def test_unknown_override_key(params: RobotParams) -> None:
    with pytest.raises(ParameterError, match=r"unknown parameter override 'drives\.gear_stifness'"):
        with_overrides(params, {"drives.gear_stifness": [1.0, 1.0, 1.0]})


def test_override_validated(params: RobotParams) -> None:
    with pytest.raises(ParameterError, match=r"drives\.gear_stiffness.*must be > 0"):
        with_overrides(params, {"drives.gear_stiffness": [1.0, -1.0, 1.0]})


def test_payload_above_maximum(params: RobotParams) -> None:
    with pytest.raises(ParameterError, match=r"exceeds 'payload\.max_mass'"):
        with_overrides(params, {"payload.mass": 6.0})


def test_reduced_file_overrides_stiffness(tmp_path: Path) -> None:
    red = tmp_path / "reduced.toml"
    red.write_text(
        '[reduced]\nstiffness = { value = [1.0e4, 2.0e4, 3.0e4], unit = "N*m/rad", '
        'source = "test" }\nstiffness_coupling = { value = [0.0, 0.0, -5.0e3], '
        'unit = "N*m/rad", source = "test" }\n'
    )
    p = load_params(DEFAULT_PARAMS_PATH, reduced_path=red)
    np.testing.assert_array_equal(
        p.stiffness, [[1.0e4, 0.0, 0.0], [0.0, 2.0e4, -5.0e3], [0.0, -5.0e3, 3.0e4]]
    )
    assert "identified" in p.stiffness_source
    assert load_params(DEFAULT_PARAMS_PATH, reduced_path=None).stiffness[1, 2] == 0.0


def test_reduced_file_missing_key(tmp_path: Path) -> None:
    red = tmp_path / "reduced.toml"
    red.write_text(
        '[reduced]\nstiffness = { value = [1.0, 2.0, 3.0], unit = "N*m/rad", source = "test" }\n'
    )
    with pytest.raises(ParameterError, match=r"missing key 'reduced\.stiffness_coupling'"):
        load_params(DEFAULT_PARAMS_PATH, reduced_path=red)


def test_stiffness_matrix_must_be_positive_definite(params: RobotParams) -> None:
    with pytest.raises(ParameterError, match="not positive definite"):
        with_overrides(params, {"reduced.stiffness_coupling": [0.0, 0.0, 2.0e4]})
