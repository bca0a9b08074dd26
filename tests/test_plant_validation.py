"""Plant files are validated before any C is emitted; every error names its field."""

from __future__ import annotations

import dataclasses
import math
import textwrap

import casadi as ca
import pytest

from rkctl.codegen import generate, load_plant, shipped_plants, validate
from rkctl.plant import Parameter, Plant, PlantError, Signal
from rkctl.cli import main


def _ode(x, u, p, sm):
    return [(u.q - p.c * sm.sqrt_abs(x.h1)) / p.A, (p.c * sm.sqrt_abs(x.h1) - p.c * sm.sqrt_abs(x.h2)) / p.A]


def _out(x, u):
    return [x.h2]


def _meas(x, u):
    return [x.h1, x.h2]


_LEVEL = dict(unit="m", lo=0.0, hi=1.0)
BASE = Plant(
    name="two_tanks",
    states=[Signal("h1", **_LEVEL), Signal("h2", **_LEVEL)],
    inputs=[Signal("q", "m^3/s", 0.0, 1e-3)],
    parameters=[Parameter("A", 0.1, "m^2", 0.01, 1.0), Parameter("c", 1e-3, "m^2.5/s", 1e-5, 1e-2)],
    ode=_ode,
    outputs=[Signal("y", **_LEVEL)],
    output=_out,
    measurements=[Signal("m1", **_LEVEL), Signal("m2", **_LEVEL)],
    measure=_meas,
    theta=["c"],
    Ts=1.0,
    eps=1e-3,
    x_nominal=[0.4, 0.4],
    u_nominal=[6e-4],
    settings={"lam": [1.0], "Q": 1e-8, "R": [1e-8, 1e-8], "P0": 1e-6, "theta0": [1e-3]},
    scenarios={
        "S": {
            "steps": 100, "x0": [0.4, 0.4], "u_init": [6e-4],
            "reference": {"initial": [0.4], "changes": [[50, "y", 0.5]]},
            "cases": {"nominal": {}, "noisy": {"noise_std": {"m1": 0.01}, "settings": {"R": [1e-4, 1e-4]}}},
        }
    },
)


def plant(**changes) -> Plant:
    return dataclasses.replace(BASE, **changes)


def scenario(**changes) -> dict:
    sc = {**BASE.scenarios["S"], **changes}
    return {"S": sc}


def _raises(p: Plant, match: str, theta=None) -> None:
    with pytest.raises(PlantError, match=match):
        validate(p, theta)


def test_the_base_and_the_shipped_plants_are_valid():
    validate(BASE)
    for name in shipped_plants():
        validate(load_plant(name))


# -- 1. missing fields ---------------------------------------------------------------------------
@pytest.mark.parametrize("field", ["ode", "measure", "measurements", "x_nominal", "Ts"])
def test_missing_field_is_named(field):
    _raises(plant(**{field: None}), rf"^{field}: required field is missing")


@pytest.mark.parametrize("key", ["steps", "x0", "u_init", "reference"])
def test_missing_scenario_field_is_named(key):
    sc = dict(BASE.scenarios["S"])
    del sc[key]
    _raises(plant(scenarios={"S": sc}), rf"^scenarios\.S\.{key}: required field is missing")


def _plant_file(tmp_path, body: str, name: str = "p.py"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(
        """
        from rkctl.plant import Parameter, Plant, Signal
        S = [Signal("h", "m", 0.0, 1.0)]
        """
    ) + textwrap.dedent(body))
    return path


def test_plant_call_missing_a_field_names_it_and_the_line(tmp_path):
    path = _plant_file(tmp_path, """
        PLANT = Plant(name="x", states=S, inputs=S, parameters=[], outputs=S, output=None,
                      measurements=S, measure=None, theta=[], Ts=1.0, eps=0.0, x_nominal=[0], u_nominal=[0])
    """)
    with pytest.raises(PlantError, match=r"^plant p\.py:5: Plant\(\.\.\.\) is missing required field ode$"):
        load_plant(path)


def test_misspelt_field_is_named(tmp_path):
    path = _plant_file(tmp_path, "PLANT = Plant(name='x', sates=S)\n")
    with pytest.raises(PlantError, match=r"Plant\(\.\.\.\) has no field 'sates' \(fields: name, states,"):
        load_plant(path)


def test_file_without_plant_and_file_with_an_error(tmp_path):
    with pytest.raises(PlantError, match=r"^PLANT: p\.py must define PLANT = rkctl\.plant\.Plant\(\.\.\.\) \(found nothing\)"):
        load_plant(_plant_file(tmp_path, "X = 1\n"))
    with pytest.raises(PlantError, match=r"^plant q\.py:4: NameError: name 'undefined_thing' is not defined"):
        load_plant(_plant_file(tmp_path, "y = undefined_thing\n", "q.py"))
    with pytest.raises(PlantError, match=r"^plant: file .*nope\.py' does not exist"):
        load_plant(tmp_path / "nope.py")


# -- 2. wrong dimensions -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(ode=lambda x, u, p, sm: [x.h1]), r"^ode: returns 1 derivatives, plant has 2 states"),
        (dict(ode=lambda x, u, p, sm: [ca.vertcat(x.h1, x.h2), x.h2]), r"^ode: must return 2 scalar expressions"),
        (dict(output=lambda x, u: [x.h1, x.h2]), r"^output: returns 2 values, plant declares 1"),
        (dict(measure=lambda x, u: [x.h1]), r"^measure: returns 1 values, plant declares 2"),
        (dict(x_nominal=[0.4]), r"^x_nominal: has 1 entries, expected 2 \(h1, h2\)"),
        (dict(u_nominal=[1e-4, 1e-4]), r"^u_nominal: has 2 entries, expected 1 \(q\)"),
        (dict(states=Signal("h1", "m")), r"^states: expected a list of rkctl\.plant\.Signal, got Signal"),
        (dict(inputs=[]), r"^inputs: at least 1 entry required"),
        (dict(settings={**BASE.settings, "lam": [1.0, 2.0]}), r"^settings: lam: expected a scalar or 1 move penalties, one per input \[\(output unit/m\^3/s\)\^2\]"),
        (dict(settings={**BASE.settings, "R": [1e-8] * 3}), r"^settings: R: expected a scalar, \(2,\) variances or a diagonal \(2, 2\) matrix \[m\^2\]"),
        (dict(settings={**BASE.settings, "Q": [[1e-8, 0, 0]] * 3}), r"^settings: Q: expected a scalar, \(2,\) variances or an \(2, 2\) matrix \[m\^2\]"),
        (dict(settings={**BASE.settings, "theta0": [1e-3, 1e-3]}), r"^settings: theta0: expected shape \(1,\) \(c \[m\^2\.5/s\]\)"),
        (dict(scenarios=scenario(x0=[0.4, 0.4, 0.1])), r"^scenarios\.S\.x0: has 3 entries, expected 2"),
        (dict(scenarios=scenario(u_init=[])), r"^scenarios\.S\.u_init: has 0 entries, expected 1"),
        (dict(scenarios=scenario(reference={"initial": [0.4, 0.3]})), r"^scenarios\.S\.reference\.initial: expected 1 values \(y\)"),
        (dict(scenarios=scenario(reference={"initial": [0.4], "changes": [[50, "y2", 0.5]]})),
         r"^scenarios\.S\.reference\.changes\[0\]: unknown output 'y2' \(outputs: y\)"),
        (dict(scenarios=scenario(reference={"initial": [0.4], "changes": [[500, "y", 0.5]]})),
         r"^scenarios\.S\.reference\.changes\[0\]: time 500 must be in \[0, 100\) s"),
        (dict(scenarios=scenario(cases={"n": {"noise_std": {"m3": 0.1}}})),
         r"^scenarios\.S\.cases\.n\.noise_std: unknown measurement channel 'm3' \(channels: m1, m2\)"),
        (dict(scenarios=scenario(cases={"n": {"settings": {"R": [1e-4]}}})), r"^scenarios\.S\.cases\.n\.settings: R: expected a scalar, \(2,\) variances"),
        (dict(scenarios=scenario(cases={"n": {"true_params": {"cc": 1.0}}})),
         r"^scenarios\.S\.cases\.n\.true_params: 'cc' is not a declared parameter"),
        (dict(scenarios=scenario(cases={"n": {"true_params": {"c": {"sine": {"offset": 1}}}}})),
         r"^scenarios\.S\.cases\.n\.true_params\.c: malformed 'sine' specification"),
        (dict(scenarios=scenario(steps=2)), r"^scenarios\.S\.steps: number of samples must be an integer >= 3"),
    ],
)
def test_wrong_dimensions_are_named(changes, match):
    _raises(plant(**changes), match)


# -- 3. duplicate names --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(states=[Signal("h1", "m"), Signal("h1", "m")]), r"^states: duplicate name 'h1'"),
        (dict(measurements=[Signal("m1", "m"), Signal("m1", "m")]), r"^measurements: duplicate name 'm1'"),
        (dict(parameters=[*BASE.parameters, Parameter("A", 1.0, "m^2")]), r"^parameters: duplicate name 'A'"),
    ],
)
def test_duplicate_names_are_named(changes, match):
    _raises(plant(**changes), match)


def test_duplicate_theta_names():
    _raises(BASE, r"^theta: duplicate names in \['c', 'c'\]", theta=["c", "c"])


# -- 4. used but not declared --------------------------------------------------------------------
@pytest.mark.parametrize(
    "ode,match",
    [
        (lambda x, u, p, sm: [u.q / p.area, x.h1], r"^ode: parameter 'area' is used but not declared \(declared: A, c\)"),
        (lambda x, u, p, sm: [u.q, x.h3], r"^ode: state 'h3' is used but not declared \(declared: h1, h2\)"),
        (lambda x, u, p, sm: [u.q2, x.h1], r"^ode: input 'q2' is used but not declared \(declared: q\)"),
        (lambda x, u, p, sm: [math.sqrt(x.h1), x.h2], r"^ode: .* \(dh1/dt\); it holds a NaN constant: math\.\* .* use casadi functions"),
    ],
)
def test_undeclared_names_in_the_ode_are_named(ode, match):
    _raises(plant(ode=ode), match)


def test_undeclared_theta_and_theta_not_in_the_ode():
    _raises(BASE, r"^theta: 'k' is not a declared parameter of plant 'two_tanks'", theta=["k"])
    _raises(plant(theta="c"), r"^theta: expected a list of parameter names, e\.g\. \['c'\]")
    _raises(plant(parameters=[*BASE.parameters, Parameter("k", 1.0, "-")]), r"^theta: 'k' does not appear in the ODE", theta=["k"])


# -- 5. non-finite at the nominal point ----------------------------------------------------------
@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(ode=lambda x, u, p, sm: [u.q / (x.h1 - 0.4), x.h2]), r"^ode: the smoothed model is not finite at the nominal point \(dh1/dt\)"),
        (dict(ode=lambda x, u, p, sm: [u.q, ca.log(x.h2 - 0.5)]), r"^ode: the smoothed model is not finite at the nominal point \(dh2/dt\)"),
        (dict(ode=lambda x, u, p, sm: [u.q - p.c * sm.sqrt_abs(x.h1 - 0.4), x.h2], eps=1e-3), None),
        (dict(ode=lambda x, u, p, sm: [u.q - p.c * sm.sqrt_abs(x.h1 - 0.4), x.h2], eps=0.0),
         r"^ode: the Jacobian of the smoothed model is not finite at the nominal point \(rows dh1/dt\)"),
        (dict(ode=lambda x, u, p, sm: [u.q - p.c * ca.sqrt(x.h1 - 0.4), x.h2]),
         r"^ode: the Jacobian of the smoothed model is not finite .*use sm\.ssqrt/sm\.sqrt_abs"),
        (dict(output=lambda x, u: [1 / (x.h2 - 0.4)]), r"^output: not finite at the nominal point \(y\)"),
    ],
)
def test_non_finite_nominal_point_is_named(changes, match):
    if match is None:
        validate(plant(**changes))  # the smoothed root keeps the Jacobian finite at its kink
    else:
        _raises(plant(**changes), match)


def test_exact_model_non_finite_is_reported_separately():
    # finite in the smoothed controller model, NaN (0/0) in the exact model the simulator integrates
    ode = lambda x, u, p, sm: [u.q * sm.eps / sm.eps - p.c * x.h1, x.h2]  # noqa: E731
    _raises(plant(ode=ode), r"^ode: the exact model is not finite at the nominal point \(dh1/dt\)")


# -- 6. bounds lo > hi (and values outside them) -------------------------------------------------
@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(states=[Signal("h1", "m", 1.0, 0.0), BASE.states[1]]), r"^states\.h1: bounds lo=1\.0 > hi=0\.0 \[m\]"),
        (dict(outputs=[Signal("y", "m", 2.0, 1.0)]), r"^outputs\.y: bounds lo=2\.0 > hi=1\.0 \[m\]"),
        (dict(inputs=[Signal("q", "m^3/s", 1e-3, 0.0)]), r"^inputs\.q: bounds lo=0\.001 > hi=0\.0 \[m\^3/s\]"),
        (dict(inputs=[Signal("q", "m^3/s", 0.0)]), r"^inputs\.q: actuator bounds must be finite with lo < hi"),
        (dict(parameters=[Parameter("A", 0.1, "m^2", 1.0, 0.01), BASE.parameters[1]]), r"^parameters\.A: bounds lo=1\.0 > hi=0\.01 \[m\^2\]"),
        (dict(parameters=[Parameter("A", 5.0, "m^2", 0.01, 1.0), BASE.parameters[1]]), r"^parameters\.A\.value: 5\.0 \[m\^2\] lies outside its bounds"),
        (dict(states=[Signal("h1", "m", 0.0, float("nan")), BASE.states[1]]), r"^states\.h1\.hi: must be a number \[m\], got nan"),
        (dict(x_nominal=[0.4, 1.5]), r"^x_nominal: h2 = 1\.5 \[m\] lies outside its bounds \[0\.0, 1\.0\]"),
        (dict(settings={**BASE.settings, "theta0": [1.0]}), r"^settings: theta0: c = 1\.0 \[m\^2\.5/s\] lies outside its bounds"),
        (dict(scenarios=scenario(u_init=[2e-3])), r"^scenarios\.S\.u_init: q = 0\.002 \[m\^3/s\] lies outside its bounds"),
        (dict(scenarios=scenario(reference={"initial": [0.0]}, index="eq45")), r"^scenarios\.S\.reference\.initial: y = 0\.0 \[m\] must be a finite number > 0"),
        (dict(scenarios=scenario(index="relative")), r"^scenarios\.S\.index: expected 'eq45'"),
        (dict(scenarios=scenario(bands={"y": 0.0})), r"^scenarios\.S\.bands\.y: settling band must be a finite number > 0 \[m\]"),
        (dict(scenarios=scenario(settle_s=-1)), r"^scenarios\.S\.settle_s: settling window must be a finite number > 0 \[s\]"),
        (dict(settings={**BASE.settings, "y_scale": [0.0]}), r"^settings: y_scale: scale of output y must be finite and > 0 \[m\]"),
        (dict(settings={**BASE.settings, "du_max": [-1.0]}), r"^settings: du_max: rate limit of input q must be > 0 \(inf: none\) \[m\^3/s per sample\]"),
        (dict(inputs=[Signal("q", "m^3/s", 0.0, 1e-3, display=("ml/s", 0.0))]), r"^inputs\.q\.display: expected \(unit, factor from m\^3/s\)"),
        (dict(outputs=[Signal("y", "m", 0.0, 1.0, display="mm")]), r"^outputs\.y\.display: .* got 'mm'"),
    ],
)
def test_bounds_are_checked(changes, match):
    _raises(plant(**changes), match)


def test_zero_reference_is_fine_for_the_scaled_index():
    """Only eq. (45) divides by r: with the scaled index (the default for any plant but the paper's) r = 0 is valid."""
    from rkctl.codegen import validate

    validate(plant(scenarios=scenario(reference={"initial": [0.0]})), None)


# -- 7. names that are not C identifiers ---------------------------------------------------------
@pytest.mark.parametrize(
    "changes,match",
    [
        (dict(name="two tanks"), r"^name: 'two tanks' is not a valid C identifier"),
        (dict(name="2tanks"), r"^name: '2tanks' is not a valid C identifier"),
        (dict(states=[Signal("h-1", "m"), BASE.states[1]]), r"^states\[0\]\.name: 'h-1' is not a valid C identifier"),
        (dict(inputs=[Signal("double", "m^3/s", 0, 1)]), r"^inputs\[0\]\.name: 'double' is a reserved word in C or Python"),
        (dict(outputs=[Signal("lambda", "m")]), r"^outputs\[0\]\.name: 'lambda' is a reserved word in C or Python"),
        (dict(parameters=[Parameter("__A", 0.1, "m^2"), BASE.parameters[1]]), r"^parameters\[0\]\.name: '__A' starts with '__'"),
        (dict(measurements=[Signal("m 1", "m"), BASE.measurements[1]]), r"^measurements\[0\]\.name: 'm 1' is not a valid C identifier"),
    ],
)
def test_names_must_be_c_identifiers(changes, match):
    _raises(plant(**changes), match)


def test_other_scalar_fields():
    _raises(plant(Ts=0.0), r"^Ts: sample time must be a positive finite number \[s\]")
    _raises(plant(eps=-1.0), r"^eps: smoothing width must be finite and >= 0")
    _raises(plant(settings={"mu": 2.0}), r"^settings: mu: step size must be in \(0, 1\] \[-\]")
    _raises(plant(settings={"horizon": 0}), r"^settings: horizon: prediction horizon K must be an integer >= 1 \[samples\]")
    _raises(plant(scenarios=scenario(cases={"a/b": {}})), r"^scenarios\.S\.cases: case name 'a/b' must be letters")
    _raises(plant(faults={"f": {"time": float("inf")}}), r"^faults: must be JSON data")


# -- before any C is emitted ---------------------------------------------------------------------
def test_nothing_is_written_for_an_invalid_plant(tmp_path):
    with pytest.raises(PlantError, match=r"^x_nominal"):
        generate(plant(x_nominal=[0.4]), tmp_path / "gen")
    assert not (tmp_path / "gen").exists()


def test_cli_reports_the_field_in_one_line(tmp_path, capsys):
    path = _plant_file(tmp_path, """
        def ode(x, u, p, sm):
            return [u.q * p.gain]
        PLANT = Plant(name="x", states=S, inputs=[Signal("q", "-", 0.0, 1.0)], parameters=[], ode=ode, outputs=S,
                      output=lambda x, u: [x.h], measurements=S, measure=lambda x, u: [x.h], theta=["gain"],
                      Ts=1.0, eps=0.0, x_nominal=[0.5], u_nominal=[0.5])
    """)
    assert main(["codegen", str(path), "--out", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"rkctl: error: theta: 'gain' is not a declared parameter of plant 'x'" and "\n" not in err
    assert not (tmp_path / "gen").exists()
