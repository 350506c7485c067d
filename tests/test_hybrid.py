"""Real-time hybrid simulation (issue 21): the numerical substructure, its integrator, the
delay compensation, the coupled loop's stability, the run on the simulator and its score.

Cheap on purpose: the model is the one identified from the session's small run
(``conftest.small_run``: a 4 s multisine on paper-case1), the compensator today's predictive
design on it without Monte Carlo (a second), the record's first seconds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import subprocess

import numpy as np
import pytest

from forcetune.compensator import c2_one
from forcetune.compensator.design import design
from forcetune.compensator.options import TuneOptions
from forcetune.errors import InputError, Refused
from forcetune.hybrid.controller import Compensation, hybrid_step
from forcetune.hybrid.file import load_substructure, parse_substructure, shear_frame
from forcetune.hybrid.integrator import period_elongation, spectral_radius
from forcetune.hybrid.plan import HybridOptions, plan_hybrid
from forcetune.hybrid.record import ground_acceleration
from forcetune.hybrid.reference import reference_response
from forcetune.logs import read_log
from forcetune.pipeline.hybrid import hybrid, output_paths, score_log
from forcetune.rig import load_rig
from forcetune.simulator import simulate
from forcetune.simulator.plant import exact_discretisation
from forcetune.sysid.model import load_model

FS = 1024.0
RIG = "paper-case1"
SHORT = dict(limit_use=0.5, duration_s=6.0, tail_s=1.0)


@pytest.fixture(scope="module")
def frame():
    return load_substructure("three-storey-frame")


@pytest.fixture(scope="module")
def tuned(small_run):
    """The identified model and a predictive design on it (about a second)."""
    model = load_model(small_run / "model.json")
    opts = TuneOptions(form="predictive", mc_draws=0)
    return model, design(model, opts, rig=load_rig(RIG), force=True).coefficients


@pytest.fixture(scope="module")
def run(tmp_path_factory, frame, tuned):
    """One short hybrid test on the simulator, its files."""
    model, coeffs = tuned
    d = tmp_path_factory.mktemp("hybrid")
    model.save(d / "model.json")
    coeffs.save(d / "coeffs.json")
    result = hybrid(frame, model=d / "model.json", coefficients=d / "coeffs.json", rig=RIG,
                    out_dir=d / "out", options=HybridOptions(**SHORT), seed=3)  # fmt: skip
    return d, result


# -- the substructure file ---------------------------------------------------------------


def test_the_bundled_frame_has_its_first_two_modes_in_the_force_band(frame):
    rig = load_rig(RIG)
    st = rig.structure
    f, _ = frame.whole(st.m_st, st.c_st, st.k_st).modes()
    assert frame.n == 2 and frame.storeys and frame.interface == 0
    assert 0.5 < f[0] < f[1] < 20.0
    assert frame.labels == ("storey 2", "storey 3")
    # Rayleigh: C = a M + b K with the interface held, and the coupling dashpot b k_c.
    _c_free, k_free = frame.free_matrices()
    np.testing.assert_allclose(k_free, shear_frame([0.0, 16000.0]))
    assert frame.coupling_damping == pytest.approx(9.4e-4 * 24000.0)


MATRICES = """
format = "forcetune.substructure/1"
[matrices]
mass_kg = [[60.0, 0.0], [0.0, 45.0]]
stiffness_n_per_m = [[16000.0, -16000.0], [-16000.0, 16000.0]]
labels = ["storey 2", "storey 3"]
[interface]
dof = 1
stiffness_n_per_m = 24000.0
[damping]
kind = "rayleigh"
mass_coefficient_per_s = 0.296
stiffness_coefficient_s = 9.4e-4
"""


def test_matrices_and_storeys_describe_the_same_frame(frame):
    m = parse_substructure(MATRICES, "m.toml")
    a, b = m.whole(77.1, 29.0, 27320.0), frame.whole(77.1, 29.0, 27320.0)
    for x, y in ((a.mass, b.mass), (a.damping, b.damping), (a.stiffness, b.stiffness)):
        np.testing.assert_allclose(x, y, rtol=1e-15, atol=1e-12)


def test_modal_damping_gives_the_ratios_asked():
    text = MATRICES.split("[damping]")[0] + '[damping]\nkind = "modal"\nratios = [0.02, 0.05]\n'
    sub = parse_substructure(text, "m.toml")
    f, phi = sub.held_modes()
    c = phi.T @ sub.damping @ phi
    np.testing.assert_allclose(np.diag(c) / (2 * 2 * math.pi * f), [0.02, 0.05], rtol=1e-9)
    assert abs(c[0, 1]) < 1e-9 * c[0, 0]


MODAL = MATRICES.split("[damping]")[0] + '[damping]\nkind = "modal"\nratios = 0.02\n'

BAD = {
    "singular mass": (MATRICES.replace("[0.0, 45.0]]", "[0.0, 0.0]]"), "mass matrix is singular"),
    "negative mass": (MATRICES.replace("[0.0, 45.0]]", "[0.0, -45.0]]"), "mass matrix is singular or not positive definite"),
    "singular mass, modal damping": (MODAL.replace("[0.0, 45.0]]", "[0.0, 0.0]]"), "mass matrix is singular"),
    "negative mass, modal damping": (MODAL.replace("[0.0, 45.0]]", "[0.0, -45.0]]"), "mass matrix is singular or not positive definite"),
    "mechanism, modal damping": (MODAL.replace("[[16000.0, -16000.0], [-16000.0, 16000.0]]", "[[0.0, 0.0], [0.0, 0.0]]"), "a mechanism"),
    "interface dof": (MATRICES.replace("dof = 1", "dof = 3"), "interface.dof = 3: the substructure has DOFs 1 to 2"),
    "mechanism": (MATRICES.replace("dof = 1\n", "dof = 1\n").replace("[[16000.0, -16000.0], [-16000.0, 16000.0]]", "[[0.0, 0.0], [0.0, 0.0]]"), "a mechanism"),
    "unknown key": (MATRICES.replace("labels =", "lables ="), "unknown key 'lables'"),
    "damping twice": (MATRICES.replace("labels", "damping_n_s_per_m = [[1.0, 0.0], [0.0, 1.0]]\nlabels"), "damping given twice"),
    "no damping": (MATRICES.split("[damping]")[0], "no damping"),
    "asymmetric": (MATRICES.replace("[-16000.0, 16000.0]]", "[-15000.0, 16000.0]]"), "not symmetric"),
    "format": (MATRICES.replace("substructure/1", "substructure/9"), "format = 'forcetune.substructure/9'"),
    "both forms": (MATRICES + "[storeys]\nmasses_kg = [1.0]\nstiffnesses_n_per_m = [1.0]\n", "as [storeys] or as [matrices]"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(BAD))
def test_bad_substructures_are_refused_in_one_line(case):
    text, words = BAD[case]
    with pytest.raises(InputError) as exc:
        parse_substructure(text, "m.toml")
    msg = str(exc.value)
    assert words in msg and "\n" not in msg and msg.startswith("m.toml")


# -- the integrator and the delay compensation -------------------------------------------


def test_the_cr_algorithm_is_unconditionally_stable_and_second_order():
    for wdt in (1e-2, 0.1, 1.0, 10.0, 1e3):
        assert spectral_radius(wdt) == pytest.approx(1.0, abs=1e-12)
        assert spectral_radius(wdt, 0.05) <= 1.0
    assert period_elongation(0.0368) == pytest.approx(0.0368**2 / 12, rel=1e-3)


def test_the_step_tracks_the_exact_substructure_driven_by_a_prescribed_x_st(frame):
    """The numerical substructure stepped by CR from the reference's own x_st follows the
    whole structure's exact solution to 1e-4."""
    phys = (77.1, 29.03, 27320.0)
    g = ground_acceleration(frame.ground_motion, FS, scale=0.3, duration_s=8.0)
    ref = reference_response(frame.whole(*phys), g.a_g, FS, physical=phys, label="t")
    step = hybrid_step(frame, phys, phys[0], 1 / FS)
    s, a = step.new_state(), [*g.a_g, 0.0]
    x = []
    for k in range(g.n):
        x.append(s[: frame.n])
        step.step(s, float(ref.displacement[k, 0]), a[k : k + 1])
    x = np.array(x)
    for j in range(frame.n):
        e = np.std(x[:, j] - ref.displacement[:, 1 + j]) / np.std(ref.displacement[:, 1 + j])
        assert e < 2e-4


def ideal_hybrid(frame, compensation, delay_samples, seconds=8.0):
    """A hybrid test whose force path is exactly a delay of whole samples: the physical
    DOF (the rig's true structure) solved exactly, driven by f_des delayed, linear between
    samples.  Returns the J4-style errors of every storey against the reference."""
    rig = load_rig(RIG)
    st = rig.structure
    phys = (st.m_st, st.c_st, st.k_st)
    dt = 1 / FS
    g = ground_acceleration(frame.ground_motion, FS, scale=0.3, duration_s=seconds)
    ref = reference_response(frame.whole(*phys), g.a_g, FS, physical=phys, label="t")
    step = hybrid_step(frame, phys, phys[0], dt, compensation)
    a = np.array([[0.0, 1.0], [-phys[2] / phys[0], -phys[1] / phys[0]]])
    phi, g0, g1 = exact_discretisation(a, np.array([[0.0], [1.0 / phys[0]]]), dt)
    s, p = step.new_state(), np.zeros(2)
    ag = [*g.a_g, *[0.0] * (step.lookahead + 2)]
    past = [0.0] * (delay_samples + 1)
    x = []
    for k in range(g.n):
        x.append([p[0], *s[: frame.n]])
        f, _ = step.step(s, float(p[0]), ag[k : k + step.lookahead + 1])
        past = [f, *past[:-1]]
        u0, u1 = past[delay_samples], past[delay_samples - 1]
        p = phi @ p + g0[:, 0] * u0 + g1[:, 0] * (u1 - u0)
    x = np.array(x)
    d = ref.displacement
    return [float(np.std(x[:, j] - d[:, j]) / np.std(d[:, j])) for j in range(frame.n + 1)]


def test_with_an_exact_delay_the_compensated_test_is_the_reference(frame):
    """The force arriving exactly 4 samples late: predicted from the models' state the test
    reproduces the whole structure to 0.06 %; uncompensated it is 20 % off."""
    tau = 4 / FS
    model = ideal_hybrid(frame, Compensation("model", tau), 4)
    off = ideal_hybrid(frame, Compensation("off", tau), 4)
    assert max(model) < 6e-4, model
    assert min(off) > 0.1, off


def test_the_state_space_is_the_step(frame):
    step = hybrid_step(frame, (77.1, 29.0, 27320.0), 77.1, 1 / FS, Compensation("model", 0.0044))
    a, b, c, d = step.state_space()
    rng = np.random.default_rng(1)
    x_st = rng.standard_normal(200) * 1e-3
    s, z = step.new_state(), np.zeros(step.state_size)
    zero = [0.0] * (step.lookahead + 1)
    for v in x_st:
        f, _ = step.step(s, float(v), zero)
        assert f == pytest.approx(c @ z + d * v, rel=1e-12, abs=1e-12)
        z = a @ z + b * v
    np.testing.assert_allclose(s, z, rtol=1e-10, atol=1e-15)


# -- on the simulator ----------------------------------------------------------------------


def test_a_hybrid_run_is_the_force_run_of_its_f_des(run):
    """One loop for given and online f_des: replaying the f_des the hybrid test commanded
    as a given force history gives the same run, bit for bit."""
    _d, result = run
    log = read_log(result.files["log"])
    f_des = log.signal("f_des").values
    again = simulate(RIG, f_des, mode="force", coefficients=result.plan.coefficients, seed=3).log
    for name in ("x_cmd", "x_p", "f", "x_st", "u", "f_des"):
        assert np.array_equal(again.signal(name).values, log.signal(name).values), name


def test_the_run_meets_the_targets_and_logs_every_dof(run):
    d, result = run
    s = json.loads(result.files["result"].read_text())
    assert s["format"] == "forcetune.hybrid/1" and not s["run"]["stopped"]
    for ref in ("identified", "truth"):
        j = s["scores"][ref]["J"]
        assert j["J4"] < 0.02 and j["J5"] < 0.03, j
        assert max(j["J6"], j["J7"]) < 0.02 and max(j["J8"], j["J9"]) < 0.03, j
        # J1 is the compensated loop's delay, which the prediction removes
        assert abs(j["J1"] - 1e3 * s["compensation"]["delay_s"]) < 0.3
    log = read_log(result.files["log"])
    for name in ("x_st", "f", "f_des", "x_num_1", "x_num_2", "f_int", "a_g"):
        assert log.signal(name).n == s["run"]["samples"], name
    assert log.metadata["hybrid"] == "true"
    assert "substructure.toml" in log.attachments and "integrator.json" in log.attachments
    assert s["run"]["realtime_factor"] > 10
    assert set(p.name for p in output_paths(d / "out").values()) <= {
        p.name for p in (d / "out").iterdir()
    }


def test_the_stability_analysis_is_reported(run):
    _d, result = run
    st = result.plan.stability
    assert st.stable and st.stable_within_ranges and len(st.corners) == 128
    assert 0 < st.critical_added_delay_s < 0.02
    # the delay left uncompensated has the same critical value, near the added delay's
    assert st.critical_uncompensated_s == pytest.approx(st.critical_added_delay_s, rel=0.1)


#: Reads x_st and a_g, runs the header's step, prints f_des exactly (C99 hex floats).
MAIN_C = r"""#include <stdio.h>
#include <stdlib.h>
#include "integrator.h"
int main(void) {
    int n = N_SAMPLES;
    double *x = malloc(n * sizeof(double)), *a = calloc(n + PAD, sizeof(double));
    FILE *fi = fopen("in.txt", "r");
    for (int k = 0; k < n; k++) if (fscanf(fi, "%lf %lf", &x[k], &a[k]) != 2) return 2;
    forcetune_hybrid_state s;
    forcetune_hybrid_reset(&s);
    for (int k = 0; k < n; k++) printf("%a\n", forcetune_hybrid_step(&s, x[k], &a[k]));
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_the_c_header_gives_the_simulator_run_bit_for_bit(run, tmp_path):
    _d, result = run
    log = read_log(result.files["log"])
    x_st, a_g, f_des = (log.signal(n).values for n in ("x_st", "a_g", "f_des"))
    lookahead = result.plan.step.lookahead
    np.savetxt(tmp_path / "in.txt", np.column_stack([x_st, a_g]), fmt="%.17g")
    shutil.copy(result.files["c_header"], tmp_path / "integrator.h")
    prog = tmp_path / "main.c"
    prog.write_text(
        MAIN_C.replace("N_SAMPLES", str(x_st.size)).replace("PAD", str(lookahead + 1))
    )
    exe = tmp_path / "step"
    subprocess.run(["cc", "-O2", "-Wall", "-Werror", "-o", str(exe), str(prog)], check=True)
    out = subprocess.run([str(exe)], cwd=tmp_path, check=True, capture_output=True, text=True)
    c = np.array([float.fromhex(v) for v in out.stdout.split()])
    assert np.array_equal(c, f_des)


def test_a_logged_test_is_scored_through_a_channel_map_with_its_dofs_replayed(run, tmp_path):
    """A controller's CSV export without the numerical DOFs: replayed through the exported
    integrator, the logged f_des comes back bit for bit, and so do the scores."""
    d, result = run
    log = read_log(result.files["log"])
    n = log.signal("x_st").n
    cols = {"t_s": np.arange(n) / FS, "disp_mm": 1e3 * log.signal("x_st").values,
            "load_N": log.signal("f").values, "cmd_N": log.signal("f_des").values}  # fmt: skip
    csv = tmp_path / "rig.csv"
    with csv.open("w") as fh:
        fh.write(",".join(cols) + "\n")
        for row in zip(*cols.values(), strict=True):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")
    cmap = tmp_path / "map.toml"
    cmap.write_text(
        'format = "forcetune.channel_map/1"\n[time]\nsource = "t_s"\n'
        '[signals.x_st]\ncolumn = "disp_mm"\nscale = 0.001\n'
        '[signals.f]\ncolumn = "load_N"\n[signals.f_des]\ncolumn = "cmd_N"\n'
    )
    sub_file = tmp_path / "frame.toml"
    sub_file.write_text(result.plan.substructure.text)
    scored = score_log(csv, sub_file, model=d / "model.json", channel_map=cmap,
                       integrator=result.files["integrator"], scale=result.plan.record.scale,
                       duration_s=SHORT["duration_s"], out=tmp_path / "scored.json")  # fmt: skip
    assert scored.replayed
    own = result.evaluation.scores["identified"].indices()
    got = scored.evaluation.scores["identified"].indices()
    # the CSV carries x_st in mm: a few ULPs, within the ADC's grid
    assert scored.replay_mismatch < 1e-6, scored.replay_mismatch
    for k in ("J4", "J5", "J6", "J7", "J8", "J9"):
        assert got[k] == pytest.approx(own[k], rel=1e-3, abs=1e-6), k
    assert json.loads((tmp_path / "scored.json").read_text())["kind"] == "logged"


def test_a_test_predicted_unstable_is_refused_and_a_forced_one_stops_at_the_interlock(
    frame, tuned, tmp_path
):
    model, coeffs = tuned
    # the uncompensated loop with 3 ms more delay than the compensator's own: unstable
    opts = HybridOptions(**SHORT, compensation="off", delay_s=0.0, added_delay_s=0.003)
    with pytest.raises(Refused, match="refused: the coupled loop is unstable") as exc:
        hybrid(frame, model=model, coefficients=coeffs, rig=RIG, out_dir=tmp_path / "r",
               options=opts)  # fmt: skip
    assert exc.value.details["stability"]["stable"] is False
    assert not (tmp_path / "r").exists()
    forced = hybrid(frame, model=model, coefficients=coeffs, rig=RIG, out_dir=tmp_path / "r",
                    options=dataclasses.replace(opts, duration_s=30.0), force=True)  # fmt: skip
    assert forced.stopped and "interlock" in forced.run.result.interlock.message
    assert forced.evaluation.samples < forced.evaluation.planned


def test_a_record_over_the_limits_and_modes_far_outside_the_band_are_refused(frame, tuned):
    model, coeffs = tuned
    rig = load_rig(RIG)
    with pytest.raises(InputError, match=r"the record exceeds the rig's limits: predicted x_p"
                       r" stroke .*; scale the record by at most [0-9.]+ \(peak ground"
                       r" acceleration [0-9.]+ m/s\^2\) to pass every limit \(--scale"):  # fmt: skip
        plan_hybrid(frame, model, coeffs, rig, HybridOptions(scale=5.0, duration_s=6.0))
    stiff = parse_substructure(MATRICES.replace("16000.0", "9.0e7"), "stiff.toml")
    with pytest.raises(InputError, match=r"mode 3 of the whole structure is at .* Hz, far above"):
        plan_hybrid(stiff, model, coeffs, rig, HybridOptions(**SHORT))


def test_c2_one_runs_without_delay_compensation(frame, tuned):
    model, _ = tuned
    plan = plan_hybrid(frame, model, c2_one(model.compliance.k_lc, FS), load_rig(RIG),
                       HybridOptions(**SHORT))  # fmt: skip
    assert plan.step.compensation.method == "off"
    assert any("C2 = 1" in n for n in plan.notes)


def test_the_cli_runs_and_prints_one_json_document(cli, run, tmp_path):
    d, _ = run
    r = cli("hybrid", "three-storey-frame", "--model", d / "model.json", "--coeffs",
            d / "coeffs.json", "--rig", RIG, "--limit-use", "0.5", "--duration", "4", "--tail",
            "0.5", "--out", tmp_path / "h", "--json")  # fmt: skip
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert doc["rig_given"] and doc["scores"]["identified"]["J"]["J4"] < 0.02
    again = cli("hybrid", "three-storey-frame", "--model", d / "model.json", "--coeffs",
                d / "coeffs.json", "--rig", RIG, "--out", tmp_path / "h")  # fmt: skip
    assert again.code == 2 and "already exists" in again.err
    scored = cli("hybrid", "--log", tmp_path / "h" / "hybrid.mcap", "--model", d / "model.json")
    assert scored.code == 0, scored.err
    assert "J4 physical, RMS (%)" in scored.out


def test_corners_where_the_rig_itself_is_unstable_are_left_out(frame, tuned):
    """A transport delay drift of 8 ms makes paper-case1's own position loop unstable (no
    outer loop): those corners are reported and left out, as tune leaves them out, and the
    verdict is the other corners'."""
    from forcetune.compensator.drift import DriftRanges

    model, coeffs = tuned
    drift = DriftRanges(transport_delay_s=0.008, stability_factor=1.0)
    plan = plan_hybrid(frame, model, coeffs, load_rig(RIG), HybridOptions(**SHORT, drift=drift))
    st = plan.stability
    left = st.rig_unstable_corners
    assert left and all(c.change["transport_delay_s"] > 0 for c in left)
    assert all(c.rig_stable for c in st.corners if c.change["transport_delay_s"] < 0)
    assert not any(c.stable for c in left)  # the coupled loop too, of course
    assert st.stable_within_ranges and not st.refused
    assert any("own position loop (no outer loop) is unstable at" in w for w in plan.warnings)
    assert st.to_dict()["corners"][0]["rig_stable"] in (True, False)


def test_the_report_shows_the_hybrid_test(cli, run, tmp_path):
    """report --hybrid: the setup, the coupled loop, J1-J9 against both references, and
    the storeys and forces against them as charts."""
    _d, result = run
    out = tmp_path / "r.html"
    r = cli("report", "--hybrid", result.files["result"], "--out", out, "--json")
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert doc["hybrid"] == str(result.files["result"]) and out.stat().st_size == doc["size_bytes"]
    html = out.read_text()
    assert "coupled loop (identified models)" in html and "stable at every corner" in html
    for words in ("J4", "J9", "vs identified", "vs truth", "storey 3"):
        assert words in html, words
    assert doc["figures"] >= 2
