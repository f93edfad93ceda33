"""The control-law protocol: one conformance test over every built-in law and the example plug-in,
the cascade's shared switching, the plug-in loader's errors and the example's offline flights."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from autopilot.control.cascade import CascadeController, RefPoint
from autopilot.control.gains import load_controllers
from autopilot.control.law import (BUILTIN_LAWS, CascadeLaw, ControlLaw, LinearLaw, build_law, check_law,
                                   load_law_class)
from autopilot.control.linear import LinearController
from autopilot.control.reference import from_waypoints, square_path
from dynamics.config import ParamError, params_path
from dynamics.integrate import Plant
from dynamics.state import State

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = f"{ROOT / 'examples' / 'hover_track.py'}:HoverTrack"
LAWS = BUILTIN_LAWS + (EXAMPLE,)
IDS = list(BUILTIN_LAWS) + ["example"]
DT = 0.01


def _square(hover):
    return square_path(origin=hover.q[:2], altitude=float(hover.q[2]), yaw="along_path")


def _fly(law, model, x0, traj, n, plant=None):
    """Close the loop on the plant (true = nominal model) for n periods; returns plant, last u."""
    plant = plant or Plant(model, State(x0))
    u = None
    for k in range(n):
        u = model.params.saturate(law.step(plant.state.x, traj.evaluate(k * DT), model, DT))
        plant.update(u, DT)
    return plant, u


def _inputs(hover, n, seed):
    """A reproducible sequence of perturbed estimates and references near hover."""
    rng = np.random.default_rng(seed)
    scale = np.r_[0.1, 0.1, 0.1, 0.02, 0.02, 0.1, 0.02, 0.02, 0.05, 0.05, [0.05] * 10]
    return [(hover.x + rng.normal(0, 1, 20) * scale,
             RefPoint(pos=hover.q[:3] + rng.normal(0, 0.1, 3), vel=rng.normal(0, 0.05, 3),
                      psi=float(rng.normal(0, 0.1)))) for _ in range(n)]


# ------------------------------------------------------------------ conformance, every law
@pytest.mark.parametrize("spec", LAWS, ids=IDS)
def test_law_follows_the_protocol(spec, model, hover):
    law = build_law(spec, model)
    assert isinstance(law, ControlLaw)
    check_law(law, spec)
    assert law.name == (spec if spec in BUILTIN_LAWS else "hover_track")
    law.reset(hover.x, RefPoint(pos=hover.q[:3].copy()), None)
    x, ref = _inputs(hover, 1, 3)[0]
    u = law.step(x, ref, model, DT)
    assert isinstance(u, np.ndarray) and u.shape == (4,) and np.all(np.isfinite(u))


@pytest.mark.parametrize("spec", LAWS, ids=IDS)
def test_hover_at_equilibrium_gives_the_equilibrium_input(spec, model, hover):
    """Measured: |u - u_eq| <= 9e-16 for every law (0 for the example): bound 1e-9."""
    law = build_law(spec, model)
    ref = RefPoint(pos=hover.q[:3].copy())
    law.reset(hover.x, ref, None)
    for _ in range(3):
        np.testing.assert_allclose(law.step(hover.x, ref, model, DT), hover.u, rtol=0, atol=1e-9)


@pytest.mark.parametrize("spec", LAWS, ids=IDS)
def test_reset_then_step_is_bumpless(spec, model, hover):
    """Switch in flight: NLLS flies 3 s of the square, then ``spec`` takes over from its command.

    All laws are built on one ``shared`` dict, as on a vehicle. Measured first-step jumps:
    cascade modes <= 0.0023 N and 9e-5 N m (one period's own change of NLLS is 0.0009 N),
    linear and example 0 (exact). Bounds 0.01 N, 0.001 N m. Without the transfer the jumps
    are 0.03-0.07 N (an independent cascade), 2.4 N (D-stable), 9 N (H-inf), 0.18 N (example).
    """
    shared = {}
    lead = build_law("nlls", model, shared=shared)
    law = build_law(spec, model, shared=shared)
    x0 = hover.x.copy()
    x0[8] = 0.1
    traj = _square(hover)
    lead.reset(x0, traj.evaluate(0.0), None)
    plant, u_applied = _fly(lead, model, x0, traj, 300)
    x, ref = plant.state.x, traj.evaluate(300 * DT)
    law.reset(x, ref, u_applied)
    jump = np.abs(law.step(x, ref, model, DT) - u_applied)
    assert jump[:2].max() < 0.01 and jump[2:].max() < 1e-3, jump


@pytest.mark.parametrize("spec", LAWS, ids=IDS)
def test_law_is_deterministic_and_keeps_no_state_across_instances(spec, model, hover):
    seq_a, seq_b = _inputs(hover, 40, 1), _inputs(hover, 40, 2)

    def run(law, seq):
        law.reset(seq[0][0], seq[0][1], None)
        return np.array([law.step(x, ref, model, DT) for x, ref in seq])

    first = run(build_law(spec, model), seq_b)
    polluted = build_law(spec, model)
    run(polluted, seq_a)                       # another instance flies something else first
    again = build_law(spec, model)
    assert np.array_equal(run(again, seq_b), first)
    # and the same instance, reset to a start, repeats itself
    assert np.array_equal(run(polluted, seq_b), first)


# ------------------------------------------------------------------ the cascade laws share one cascade
def test_switching_through_shared_laws_is_the_autopilots_select_law(model, hover):
    """Bit for bit what autopilot/core.py's _select_law does: cascade modes switch inside the
    cascade (bumpless_transfer), a linear law takes bumpless_from, the cascade entering from a
    linear law takes the applied thrusts."""
    gains = load_controllers().gains("default")
    schedule = ["nlls"] * 150 + ["nlpt"] * 100 + ["dstable"] * 100 + ["pendulum"] * 50 + \
               ["nlls"] * 100 + ["hinf"] * 30 + ["nlpt"] * 100
    traj = _square(hover)
    x0 = hover.x.copy()
    x0[8] = 0.1

    # the linear laws' gain files the autopilot flies (params/autopilot.yaml): the thesis-region sampled-loop
    # defaults (hundreds of N/m) switched in mid-square tumble the vehicle, which would test nothing but NaN
    flown = {"dstable": str(params_path("gains_dstable_a1p5_c40_r60_lkfui.yaml")),
             "hinf": str(params_path("gains_hinf_a1_c40_r20_lkfui.yaml"))}
    # today's core: one CascadeController, LinearControllers made on first use
    cascade = CascadeController(model, gains, "nlls")
    linear, mode, u_old = {}, "nlls", np.concatenate([cascade.state.thrust, [0.0, 0.0]])
    plant_old = Plant(model, State(x0))
    # the laws
    shared = {}
    laws = {n: build_law(n, model, gains=gains, shared=shared, gain_files=flown) for n in BUILTIN_LAWS}
    active = laws["nlls"]
    active.reset(x0, traj.evaluate(0.0), None)
    u_new = np.concatenate([laws["nlls"].controller.state.thrust, [0.0, 0.0]])
    plant_new = Plant(model, State(x0))
    assert np.array_equal(u_new, u_old)
    for k, want in enumerate(schedule):
        ref = traj.evaluate(k * DT)
        x_old, x_new = plant_old.state.x, plant_new.state.x
        if want != mode:                                     # _select_law
            if want in ("dstable", "hinf"):
                linear.setdefault(want, LinearController(model, want, flown[want])).bumpless_from(u_old, x_old, ref)
            elif mode in ("dstable", "hinf"):
                cascade.state = replace(cascade.state, thrust=np.array(u_old[:2], float))
            mode = want
            active = laws[want]
            active.reset(x_new, ref, u_new)
        ctl = cascade if mode not in linear else linear[mode]
        u_old = ctl.step(x_old, ref, DT, mode) if ctl is cascade else ctl.step(x_old, ref, DT)
        u_new = active.step(x_new, ref, model, DT)
        assert np.all(np.isfinite(u_new)) and np.array_equal(u_old, u_new), (k, mode)
        plant_old.update(u_old, DT)
        plant_new.update(u_new, DT)
    assert isinstance(laws["nlpt"], CascadeLaw) and laws["nlpt"].controller is laws["pendulum"].controller
    assert isinstance(laws["hinf"], LinearLaw)


def test_shared_cascade_refuses_a_second_gain_set(model):
    shared = {}
    build_law("nlls", model, gains="default", shared=shared)
    assert build_law("nlpt", model, shared=shared).controller is shared["cascade"]
    with pytest.raises(ParamError, match="one gain set"):
        build_law("nlpt", model, gains="thesis", shared=shared)


def test_builtin_names_are_case_insensitive(model):
    assert build_law("NLLS", model).name == "nlls"


# ------------------------------------------------------------------ the plug-in loader
GOOD = '''
import numpy as np
class Hold:
    name = "hold"
    def __init__(self, model):
        from dynamics.equilibrium import hover_equilibrium
        self.u = hover_equilibrium(model).u
    def reset(self, estimate, reference, u_applied):
        pass
    def step(self, estimate, reference, model, dt):
        return self.u.copy()
'''


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_plugin_from_a_module_and_from_a_file(tmp_path, monkeypatch, model, hover):
    _write(tmp_path, "mylaws.py", GOOD)
    monkeypatch.syspath_prepend(str(tmp_path))
    law = build_law("mylaws:Hold", model)
    assert law.name == "hold"
    np.testing.assert_array_equal(law.step(hover.x, None, model, DT), hover.u)
    path = _write(tmp_path, "other.py", GOOD)
    assert build_law(f"{path}:Hold", model).name == "hold"
    assert build_law(str(path), model).name == "hold"          # the only protocol class in the file


def test_plugin_module_in_the_current_directory(tmp_path, monkeypatch, model):
    _write(tmp_path, "cwdlaws.py", GOOD)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("sys.path", [p for p in __import__("sys").path if p not in ("", str(tmp_path))])
    assert build_law("cwdlaws:Hold", model).name == "hold"


@pytest.mark.parametrize("text,spec,message", [
    (None, "no_such_module_xyz:Law", "module 'no_such_module_xyz' not found"),
    (GOOD, "{path}:Missing", "no class 'Missing' in .* \\(laws there: Hold\\)"),
    (None, "/nonexistent/dir/law.py:Law", "file '/nonexistent/dir/law.py' not found"),
    (GOOD.replace("    def step", "    def stop"), "{path}:Hold", "no method step"),
    (GOOD.replace('name = "hold"', ""), "{path}:Hold", "non-empty str attribute 'name'"),
    (GOOD.replace('name = "hold"', 'name = "nlls"'), "{path}:Hold", "is a built-in law's"),
    (GOOD.replace("def reset(self, estimate, reference, u_applied)", "def reset(self, estimate)"),
     "{path}:Hold", "reset\\(estimate\\) does not take \\(estimate, reference, u_applied\\)"),
    (GOOD.replace("self.u = hover", "raise RuntimeError('no gains'); self.u = hover"), "{path}:Hold",
     "Hold\\(model\\) failed: RuntimeError: no gains"),
    ("import numpy as np\nraise ImportError('needs torch')\n", "{path}:Hold", "importing .* failed: ImportError"),
    ("x = 1\n", "{path}", "defines 0 classes with reset and step"),
    (None, "nlls2", "unknown law \\(built-in: nlpt, nlls, pendulum, nlsd, dstable, hinf"),
], ids=["no-module", "no-class", "no-file", "no-step", "no-name", "builtin-name", "bad-signature",
        "constructor-fails", "import-fails", "no-law-in-file", "unknown-name"])
def test_plugin_errors_are_one_line_param_errors(tmp_path, model, text, spec, message):
    path = _write(tmp_path, "law_under_test.py", text) if text is not None else None
    with pytest.raises(ParamError, match=message) as err:
        build_law(spec.format(path=path), model)
    assert str(err.value).startswith("--controller: ") and "\n" not in str(err.value)


def test_load_law_class_returns_the_class_unbuilt(tmp_path):
    path = _write(tmp_path, "lazy.py", GOOD)
    cls = load_law_class(f"{path}:Hold")
    assert cls.__name__ == "Hold" and cls.name == "hold"


# ------------------------------------------------------------------ the example flies
def test_example_holds_hover_from_an_offset(model, hover):
    """Measured from x + 0.2 m: |e| 0.013 m at 2 s, 1e-8 m at 25 s; the load back plumb to 1e-8 rad."""
    law = build_law(EXAMPLE, model)
    traj = from_waypoints([hover.q[:3]], yaw="fixed", psi0=0.0)
    x0 = hover.x.copy()
    x0[0] += 0.2
    law.reset(x0, traj.evaluate(0.0), None)
    plant, _ = _fly(law, model, x0, traj, 200)
    assert np.abs(plant.state.x[:3] - hover.q[:3]).max() < 0.03          # 0.013 measured
    plant, _ = _fly(law, model, x0, traj, 2300, plant)
    assert np.abs(plant.state.x[:3] - hover.q[:3]).max() < 1e-6
    assert np.abs(plant.state.x[8:10] - hover.q[8:10]).max() < 1e-6


def test_example_flies_the_square(model, hover):
    """The thesis square (2.5 m sides, 5 s each, yaw along the path), load released from 0.31 rad.
    Measured after 2 s: max |e| 0.146 m (x), 0.138 m (y), 0.003 m (z); at 25 s 1.5e-5 m."""
    law = build_law(EXAMPLE, model)
    traj = _square(hover)
    x0 = hover.x.copy()
    x0[8] = x0[9] = np.pi / 10
    law.reset(x0, traj.evaluate(0.0), None)
    plant = Plant(model, State(x0))
    err = []
    for k in range(2500):
        ref = traj.evaluate(k * DT)
        err.append(plant.state.x[:3] - ref.pos)
        plant.update(law.step(plant.state.x, ref, model, DT), DT)
    err = np.abs(np.array(err[200:]))
    assert err[:, :2].max() < 0.2 and err[:, 2].max() < 0.01
    assert err[-1].max() < 1e-3
