"""Property-based fuzzing of scenes and command lines (Hypothesis), drawn from the scene schema: every
case either runs (exit 0, or 3 for a run stopped by a health check) or is refused with exit 2 and a
message that names what was wrong; never a traceback; a refusal writes nothing. Bounded for the
default suite; `-m slow` runs many more examples."""

import contextlib
import io
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from warpcapsule import cli
from warpcapsule import scene as sc

FAST = settings(max_examples=250, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
RUNS = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
SLOW = settings(max_examples=3000, deadline=None, suppress_health_check=list(HealthCheck))

junk = st.one_of(st.text(max_size=12), st.booleans(), st.integers(-10**12, 10**12),
                 st.floats(allow_nan=True, allow_infinity=True), st.lists(st.integers(-3, 3), max_size=4),
                 st.dictionaries(st.text(max_size=3), st.integers(), max_size=2))
numbers = st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, -1.0, 1e-12, 1e300, -1e300, math.nan, math.inf]),
                    st.integers(-5, 5))


def value(section: str, key: str, spec):
    """Values for one key: its default, plausible values, and junk."""
    d = spec.default
    opts = [st.just(d), st.just(d), junk]  # mostly plausible, some junk
    if spec.choices:
        opts += [st.sampled_from(spec.choices)] * 2
    if key == "grid":
        opts += [st.tuples(st.integers(2, 20), st.integers(1, 10)).map(list),
                 st.sampled_from([[8, 4], [12, 6], [16, 8], [4097, 8], [16, 2049]])]
    elif key == "center":
        opts.append(st.lists(numbers, min_size=2, max_size=4))
    elif key == "schedule":
        opts.append(st.lists(st.lists(numbers, min_size=1, max_size=3), min_size=0, max_size=3))
    elif key == "profile":
        opts.append(st.sampled_from(["evans-fung", "nowhere.csv", "/etc/passwd", "/", ""]))
        opts.append(st.fixed_dictionaries({"r": st.lists(numbers, max_size=7), "z": st.lists(numbers, max_size=7)}))
    elif key == "dt":
        opts.append(st.sampled_from(["auto", 0.01, 1e-320, -0.01, 5.0]))
    elif isinstance(d, bool):
        opts.append(st.booleans())
    elif isinstance(d, int):
        opts.append(st.integers(-3, 300))
    elif isinstance(d, float):
        opts.append(numbers)
    return st.one_of(*opts)


@st.composite
def scene_dicts(draw):
    d = {}
    for section, keys in sc.SCHEMA.items():
        if draw(st.booleans()):
            chosen = draw(st.lists(st.sampled_from(sorted(keys)), max_size=3, unique=True))
            d[section] = {k: draw(value(section, k, keys[k])) for k in chosen}
    if draw(st.integers(1, 20)) == 13:
        d[draw(st.text(min_size=1, max_size=6))] = {"x": 1}  # an unknown section
    if draw(st.integers(1, 10)) == 7 and "capsule" in d:
        d["capsule"] = [d["capsule"], dict(d["capsule"], center=[0.0, draw(st.floats(-4, 4)), 0.0])]
    return d


def toml(d) -> str:
    try:
        return sc.dumps(d)
    except TypeError:  # a value TOML cannot hold: write something broken instead
        return "[membrane\nG = "


class Accepted(BaseException):
    """Raised by the stubs standing in for the work a valid command line would start."""


def call(args):
    """cli.main with its output captured; any exception is a failure of the property."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = cli.main(args)
        except SystemExit as e:  # argparse's own refusals exit 2 with a usage line
            rc = e.code
        except Accepted:
            rc = 0
    return rc, out.getvalue(), err.getvalue()


def assert_refusal_names_the_field(err: str, d: dict):
    assert "Traceback" not in err, err
    assert err.startswith("error: ") or "usage:" in err, err
    names = {f"{s}." for s in sc.SCHEMA} | {"--", "scene", "capsule", "-o"} | {str(k) for k in d}
    assert any(n in err for n in names), err


def check_scene(tmp: Path, d: dict):
    f = tmp / "scene.toml"
    f.write_text(toml(d))
    rc, out, err = call(["check", str(f)])
    event(f"check: exit {rc}")
    assert rc in (0, 2), (rc, out, err)
    if rc == 2:
        assert_refusal_names_the_field(err, d)
    else:
        assert "valid" in out
    return rc


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


@FAST
@given(d=scene_dicts())
def test_check_runs_or_refuses_every_scene(tmp, d):
    check_scene(tmp, d)


@RUNS
@given(d=scene_dicts())
def test_run_runs_or_refuses_and_a_refusal_writes_nothing(tmp, d):
    """What check accepts, run runs (short: kt 0.02 on the scene's grid if it is small); what it
    refuses, run refuses the same way, writing no file."""
    d.setdefault("time", {})
    if isinstance(d.get("capsule"), dict):
        g = d["capsule"].get("grid")
        if isinstance(g, list) and len(g) == 2 and all(isinstance(v, int) for v in g) and g[0] * g[1] > 400:
            d["capsule"]["grid"] = [12, 6]
    d["time"]["t_end"] = 0.02
    rc_check = check_scene(tmp, d)
    out = tmp / "o.h5"
    if out.exists():
        out.unlink()
    rc, _, err = call(["run", str(tmp / "scene.toml"), "-q", "-o", str(out)])
    event(f"run: exit {rc}")
    if rc_check == 2:
        assert rc == 2 and not out.exists(), err
        assert_refusal_names_the_field(err, d)
    else:
        assert rc in (0, 3), (rc, err)
        assert out.exists()


options = st.one_of(st.sampled_from(["0.1", "-1", "abc", "nan", "inf", "1e300", "", "16x8", "8x4,12x6,16x8", "rk2",
                                     "fp16", "D_xy@1", "D_inf", "0.01,0.005"]), st.text(max_size=8))


@FAST
@given(cmd=st.sampled_from(["critical-G", "convergence", "resume", "report", "run"]),
       opts=st.lists(st.tuples(st.sampled_from(["--low", "--high", "--iterations", "--t-max", "--grids", "--dts",
                                                  "--tols", "--integrators", "--precisions", "--outputs", "--t-end",
                                                  "--precision", "--device", "--set", "--out"]), options), max_size=3))
def test_command_lines_are_refused_by_name_or_accepted(tmp, monkeypatch, cmd, opts):
    """Random options: a bad one is refused naming it; a good command line is accepted (the study or
    bisection itself is replaced by a stub here, so only the validation runs)."""
    from warpcapsule import convergence, critical, simulation

    def accepted(*a, **k):
        raise Accepted()

    monkeypatch.setattr(convergence, "study", accepted)
    monkeypatch.setattr(critical, "bracket", accepted)
    monkeypatch.setattr(simulation.Simulation, "run", accepted)
    args = [cmd] + ([str(tmp / "none.h5")] if cmd in ("resume", "report") else [])
    for k, v in opts:
        args += [k, v]
    rc, out, err = call(args)
    event(f"{cmd}: exit {rc}")
    assert rc in (0, 2), (args, rc, out, err)
    assert "Traceback" not in err
    if rc == 0:
        return
    assert any(s in err for s in ("--", "usage:", "none.h5", "capsule", "membrane", "time.", "flow.", "scene",
                                  "numerics", "output", "checks")), (args, err)


@pytest.mark.slow
@SLOW
@given(d=scene_dicts())
def test_check_many_more_scenes(tmp, d):
    check_scene(tmp, d)
