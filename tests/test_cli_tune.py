"""``forcetune tune`` on the command line: files, JSON contract, refusals and bad input."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
import subprocess

import designs
import linear_rig as lr
import numpy as np
import pytest
from scipy import signal

from forcetune.cli import main
from forcetune.compensator import load_coefficients
from forcetune.compensator.coefficients import FORMAT as COEFF_FORMAT
from forcetune.compensator.coefficients import FORMAT_FORCE_FEEDBACK, LAW_FORCE_FEEDBACK
from forcetune.compensator.export import c_header
from forcetune.compensator.matlab import mat_bytes
from forcetune.excitation import design_multisine, write_excitation
from forcetune.sysid import delay_names as dn

CONTRACT_KEYS = {"format", "sample_rate_hz", "law", "G_r", "G_y", "model", "delay"}
#: Today's predictive form alone: the file and command-line tests need some design, not
#: the robust synthesis (6-40 s a design; its own tests are test_robust_design.py).
PREDICTIVE = ("--form", "predictive")


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    d = tmp_path_factory.mktemp("models")
    paths = {}
    for case in (1, 2):
        paths[case] = lr.identified_model(case).save(d / f"case{case}.json")
    return paths


@pytest.fixture(scope="module")
def case1_run(models, tmp_path_factory):
    """One run of today's predictive form on case 1 without the equaliser (the physics.md
    anchors of the internal-delay search), shared by the tests that only read its outputs;
    forced: a classic design on case 1 misses the robust spec on the drifted rigs."""
    out = tmp_path_factory.mktemp("run") / "coeffs.json"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        try:
            main(["tune", str(models[1]), "--out", str(out), *PREDICTIVE, "--equalise", "off",
                  "--mc", "20", "--force", "--json"])  # fmt: skip
        except SystemExit as exc:
            assert exc.code in (0, None)
    return out, json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def force_feedback_files(tmp_path_factory):
    """The robust force-feedback design of paper-case1 (``tests/designs.py``) written by
    the writers tune uses: the coefficient file (version 2), its C header and .mat file."""
    c = designs.robust(1).coefficients
    out = tmp_path_factory.mktemp("v2") / "coeffs.json"
    out.write_text(c.to_json())
    out.with_suffix(".h").write_text(c_header(c, prefix="forcetune_coeffs", source=out.name))
    out.with_suffix(".mat").write_bytes(mat_bytes(c, source=out.name))
    return out


@pytest.fixture(params=["G_r, G_y", "G_r, G_y, G_f"])
def written(request, case1_run, force_feedback_files):
    """A coefficient file with its header and .mat: tune's (version 1) and the robust
    force-feedback design's (version 2)."""
    return case1_run[0] if request.param == "G_r, G_y" else force_feedback_files


def test_default_run_writes_four_files_and_the_json_contract(case1_run):
    out, s = case1_run
    assert s["files"] == [
        str(out),
        str(out.with_name("coeffs-c2one.json")),
        str(out.with_suffix(".h")),
        str(out.with_suffix(".mat")),
    ]
    for key in (
        "format",
        "form",
        "force_feedback",
        "designed_delay_s",
        "magnitude_min",
        "magnitude_max",
        "phase_error_max_deg",
        "spec_met",
        "robust_fraction",
        "attainability",
        "levers",
        "robustness",
        "choice",
        "stability",
        "predicted",
        "monte_carlo",
        "stroke",
        "design",
        "costs",
        "files",
    ):
        assert key in s
    assert s["format"] == COEFF_FORMAT and s["form"] == "predictive" and not s["force_feedback"]
    for key in ("gain_margin", "phase_margin_deg", "stability_margin", "stable"):
        assert key in s["stability"]
    for name in ("chosen", "predictive", "c2_one"):
        for key in ("magnitude_min", "magnitude_max", "phase_error_max_deg", "error_max"):
            assert key in s["predicted"][name]
    # The internal delay the search found (physics.md: 5.66 ms, not the 5.84 ms LS fit),
    # as the coefficient file records it.
    record = json.loads(out.read_text())["model"]["design"]
    assert record["form"] == "predictive" and record["equaliser"] is None
    assert record["internal_delay_s"] == pytest.approx(5.66e-3, abs=0.02e-3)
    assert s["predicted"]["c2_one"]["magnitude_min"] == pytest.approx(0.21, abs=0.005)
    assert s["monte_carlo"]["draws"] == 20
    assert s["stroke"] is None
    assert s["lines"] == 157 and len(s["response"]["f_hz"]) == s["points"] > 157
    # Forced: what would have been refused is said (the robust spec on the drifted rigs).
    assert not s["spec_met"] and s["robust_fraction"] > 1
    assert any(w.startswith("written despite: ") for w in s["warnings"])


def test_json_design_is_the_files_design_record(case1_run):
    out, s = case1_run
    assert s["design"] == json.loads(out.read_text())["model"]["design"]


def test_coefficient_file_is_exactly_the_contract(case1_run, models):
    out, s = case1_run
    d = json.loads(out.read_text())
    assert set(d) == CONTRACT_KEYS
    assert d["format"] == COEFF_FORMAT and d["sample_rate_hz"] == 1024.0
    assert d["law"] == "x_cmd[k] = G_r(z) f_des[k] + G_y(z) x_st[k]"
    assert d["G_r"]["unit"] == "m/N" and d["G_y"]["unit"] == "m/m"
    assert d["G_r"]["den"][0] == 1.0 and d["G_y"]["den"][0] == 1.0
    assert d["delay"]["method"] == "thiran" and d["delay"]["order"] == 3
    assert d["delay"]["designed_delay_s"] == pytest.approx(s["designed_delay_s"])
    assert d["model"]["format"] == "forcetune.model/1" and "frf" not in d["model"]
    assert len(d["model"]["source"]["sha256"]) == 64
    c = load_coefficients(out)
    assert c.g_r.is_stable() and c.g_y.is_stable()


def test_force_feedback_file_is_the_version_2_contract(force_feedback_files):
    d = json.loads(force_feedback_files.read_text())
    assert set(d) == CONTRACT_KEYS | {"G_f"}
    assert d["format"] == FORMAT_FORCE_FEEDBACK and d["law"] == LAW_FORCE_FEEDBACK
    assert d["G_f"]["unit"] == "m/N" and d["G_f"]["den"][0] == 1.0
    c = load_coefficients(force_feedback_files)
    ref = designs.robust(1).coefficients
    f = np.array([0.5, 3.0, 10.0, 20.0, 100.0])
    for got, want in zip(c.response(f), ref.response(f), strict=True):
        assert np.array_equal(got, want)
    assert c.is_stable()


def test_lfilter_on_the_file_reproduces_the_designed_response(case1_run):
    out, _ = case1_run
    c = load_coefficients(out)
    # G_y's poles are the predictor's (|z| = 0.78) and the delay element's: steady state in a
    # few dozen samples.  A 2 Hz cosine over 4 s; compare the last second with the response.
    fs, f0 = c.sample_rate_hz, 2.0
    t = np.arange(int(4 * fs)) / fs
    y = signal.lfilter(c.g_y.num, c.g_y.den, np.cos(2 * np.pi * f0 * t))
    h = c.g_y.frequency_response(np.array([f0]), fs)[0]
    ref = np.abs(h) * np.cos(2 * np.pi * f0 * t + np.angle(h))
    assert np.max(np.abs(y[-1024:] - ref[-1024:])) < 1e-9 * np.abs(h)


def test_baseline_file_is_c2_one(case1_run):
    out, _ = case1_run
    b = load_coefficients(out.with_name("coeffs-c2one.json"))
    assert b.g_r.num.tolist() == pytest.approx([1 / lr.K_LC])
    assert b.g_y.num.tolist() == [1.0] and b.g_r.den.tolist() == [1.0]
    assert set(json.loads(out.with_name("coeffs-c2one.json").read_text())) == CONTRACT_KEYS


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_c_header_compiles_and_runs_the_same_filters(written, tmp_path):
    out = written
    c = load_coefficients(out)
    names = list(c.filters())
    hdr = out.with_suffix(".h")
    prog = tmp_path / "run.c"
    calls = ",\n".join(
        f"run(forcetune_coeffs_{n}_num, FORCETUNE_COEFFS_{n.upper()}_NUM_LEN,"
        f" forcetune_coeffs_{n}_den, FORCETUNE_COEFFS_{n.upper()}_DEN_LEN, k)"
        for n in names
    )
    prog.write_text(
        f'#include <stdio.h>\n#include "{hdr}"\n'
        """
static double run(const double *b, int nb, const double *a, int na, int k) {
    /* impulse response sample k by the difference equation */
    static double u[64], y[64];
    for (int n = 0; n <= k; n++) {
        u[n] = (n == 0);
        double acc = 0;
        for (int i = 0; i < nb; i++) if (n - i >= 0) acc += b[i] * u[n - i];
        for (int i = 1; i < na; i++) if (n - i >= 0) acc -= a[i] * y[n - i];
        y[n] = acc;
    }
    return y[k];
}
int main(void) {
    printf("%.17g\\n", FORCETUNE_COEFFS_SAMPLE_RATE_HZ);
    for (int k = 0; k < 40; k++)
        printf(\""""
        + " ".join(["%.17g"] * len(names))
        + """\\n", """
        + calls
        + """);
    return 0;
}
"""
    )
    exe = tmp_path / "run"
    subprocess.run(["cc", "-std=c99", "-Wall", "-Werror", "-o", str(exe), str(prog)], check=True)
    lines = subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.split(
        "\n"
    )
    assert float(lines[0]) == 1024.0
    got = np.array([[float(v) for v in ln.split()] for ln in lines[1:41]])
    imp = np.zeros(40)
    imp[0] = 1.0
    # Same coefficients in double; the C loop (direct form I) and lfilter (transposed form)
    # round differently, and G_r's recursion amplifies rounding (poles near z = 1): compare
    # against the size of the response, not sample by sample.
    for i, tf in enumerate(c.filters().values()):
        ref = signal.lfilter(tf.num, tf.den, imp)
        assert np.max(np.abs(got[:, i] - ref)) < 1e-11 * np.max(np.abs(ref)), names[i]


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_c_step_function_is_forcetunes_filter_bit_for_bit(written, tmp_path):
    """The header's step function on 30 000 samples of a force run (the simulator's own
    log: f_des and the measured x_st (and f, with force feedback) in, the x_cmd its
    compensator sent), compiled with the system compiler: the same doubles, bit for bit."""
    from forcetune.excitation import design_multisine
    from forcetune.simulator import simulate

    c = load_coefficients(written)
    feedback = c.g_f is not None
    ms = design_multisine(
        kind="force", peak=100.0, period_s=8.0, periods=3, transient_periods=1, starts=2, seed=3
    )
    log = simulate(lr.rig(1), ms, mode="force", coefficients=c, seed=5).log
    n = 30_000
    inputs = ("f_des", "x_st", "f") if feedback else ("f_des", "x_st")
    u = [log.signal(k).values[:n] for k in inputs]
    x_cmd = log.signal("x_cmd").values[:n]
    assert u[0].size == n
    np.stack(u, axis=1).astype("<f8").tofile(tmp_path / "in.bin")
    k = len(inputs)
    args = ", ".join(f"u[{i}]" for i in range(k))
    prog = tmp_path / "step.c"
    prog.write_text(
        f'#include <stdio.h>\n#include "{written.with_suffix(".h")}"\n'
        """
int main(void) {
    FILE *in = fopen("in.bin", "rb"), *out = fopen("out.bin", "wb");
    forcetune_coeffs_state s;
    forcetune_coeffs_reset(&s);
    double u[3];
    while (fread(u, sizeof(double), """
        + str(k)
        + """, in) == """
        + str(k)
        + """) {
        double y = forcetune_coeffs_step(&s, """
        + args
        + """);
        fwrite(&y, sizeof(double), 1, out);
    }
    fclose(in);
    fclose(out);
    return 0;
}
"""
    )
    exe = tmp_path / "step"
    flags = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Werror"]
    subprocess.run(["cc", *flags, "-o", str(exe), str(prog)], check=True)
    subprocess.run([str(exe)], check=True, cwd=tmp_path)
    got = np.fromfile(tmp_path / "out.bin", dtype="<f8")
    assert got.size == n
    assert np.array_equal(got.view(np.uint64), x_cmd.view(np.uint64))  # bit for bit
    filt = c.filter()
    ref = np.array([filt.step(*row) for row in zip(*(v[:2000] for v in u), strict=True)])
    assert np.array_equal(ref.view(np.uint64), got[:2000].view(np.uint64))


def test_mat_file_gives_matlab_tf_objects_as_they_are(written):
    """MATLAB's tf(num, den, Ts, 'Variable', 'z^-1') -- and the plain tf(num, den, Ts) too,
    the rows being of one length -- reproduce the designed filters (the same rule evaluated
    here); the model and the designed delay come along."""
    from scipy.io import loadmat

    from forcetune.compensator.matlab import tf_response

    c = load_coefficients(written)
    m = loadmat(written.with_suffix(".mat"), squeeze_me=False)
    f = np.array([0.5, 3.0, 10.0, 20.0, 100.0])
    assert float(m["Ts"][0, 0]) == 1 / 1024.0
    assert set(c.filters()) == {k[: -len("_num")] for k in m if k.endswith("_num")}
    for name, tf in c.filters().items():
        num, den = m[f"{name}_num"], m[f"{name}_den"]
        assert num.shape == den.shape and num.shape[0] == 1  # rows of one length
        ref = tf.frequency_response(f, 1024.0)
        for variable in ("z^-1", "z"):
            h = tf_response(num[0], den[0], f, float(m["Ts"][0, 0]), variable)
            # (rounding of either evaluation near the structure resonance: 1e-8)
            assert np.max(np.abs(h / ref - 1)) < 1e-6, (name, variable)
    # Unpadded rows read as powers of z would be another filter (the 18 %).
    wrong = tf_response(c.g_r.num, c.g_r.den, f, 1 / 1024.0, "z")
    assert np.max(np.abs(wrong / c.g_r.frequency_response(f, 1024.0) - 1)) > 0.05
    model = m["model"][0, 0]
    assert float(model["k_lc"][0, 0]) == pytest.approx(lr.K_LC)
    assert float(m["designed_delay_s"][0, 0]) == pytest.approx(c.delay["designed_delay_s"])


def test_existing_files_are_not_replaced_without_force(cli, models, tmp_path):
    out = tmp_path / "c.json"
    out.write_text("precious")
    r = cli("tune", models[2], "--out", out, *PREDICTIVE, "--mc", "0")
    assert r.code == 2 and "already exists" in r.err and "--force" in r.err
    assert out.read_text() == "precious"
    assert not (tmp_path / "c-c2one.json").exists() and not (tmp_path / "c.h").exists()
    r = cli("tune", models[2], "--out", out, *PREDICTIVE, "--mc", "0", "--force", "--json")
    assert r.code == 0
    assert load_coefficients(out).sample_rate_hz == 1024.0


@pytest.mark.parametrize(
    "outputs",
    [
        ("--out", "c.h"),  # the header's default name is the --out file itself
        ("--out", "c.json", "--baseline-out", "c.json"),
        ("--out", "c.json", "--header", "c.json"),
        ("--out", "model.json", "--force"),  # the model being read
    ],
)
def test_outputs_that_name_one_file_twice_are_refused(cli, models, tmp_path, outputs):
    model = tmp_path / "model.json"
    shutil.copy(models[2], model)
    before = model.read_bytes()
    args = [tmp_path / a if a.endswith((".h", ".json")) else a for a in outputs]
    r = cli("tune", model, *args, "--mc", "0")
    assert r.code == 2 and r.err.count("\n") == 1, r.err
    assert "two outputs" in r.err or "is an input" in r.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.json"]
    assert model.read_bytes() == before


def test_usage_errors_are_one_line_exit_2(cli, models, tmp_path):
    for args in (
        ("tune",),
        ("tune", models[2], "--predictor-order", "100"),
        ("tune", models[2], "--seed", "-1"),
        ("tune", models[2], "--bogus"),
        ("tune", models[2], "--stability-factor", "9"),
        ("excite", "--band", "a", "b", "--json"),
    ):
        r = cli(*args)
        assert r.code == 2 and r.err.count("\n") == 1, (args, r.err)
        # with --json the error is a JSON object on stdout too (issue 15); otherwise nothing
        want = {"error": r.err.strip(), "exit_status": 2} if "--json" in args else None
        assert (json.loads(r.out) if r.out else None) == want, (args, r.out)
        assert r.err.startswith(f"forcetune {args[0]}: ")
    r = cli("tune", models[2], "--out", tmp_path / "c.json", "--internal-delay", "100")
    assert r.code == 2 and "'--internal-delay': 100.0: must be a delay from 0 to 1 s" in r.err
    r = cli("tune", models[2], "--out", tmp_path / "c.json", "--internal-delay", "0.5")
    assert r.code == 2 and "internal delay (s) must be a finite number between 0 and 0.25" in r.err
    # The options of the robust design, each named (TuneOptions and its parts check them).
    for args, named in (
        (("--form", "optimal"), "unknown form 'optimal'"),
        (("--force-feedback", "maybe"), "unknown force-feedback option 'maybe'"),
        (("--stiffness-range", "0.6"), "drift range k_st = 0.6 times the stability factor 2"),
        (("--margins", "0.3", "0.25", "nan"), "--margins"),
        (("--robust-spec", "0.01", "5"), "robust spec (drifted rigs) must be at least as wide"),
    ):
        r = cli("tune", models[2], "--out", tmp_path / "c.json", *args, "--json")
        assert r.code == 2 and r.err.count("\n") == 1 and named in r.err, (args, r.err)
        assert r.json()["exit_status"] == 2
    assert list(tmp_path.iterdir()) == []


def test_unstable_design_exits_1_and_writes_nothing(cli, models, tmp_path):
    out = tmp_path / "s.json"
    r = cli("tune", models[1], "--out", out, "--form", "smith", "--mc", "0")
    assert r.code == 1
    assert r.err.count("\n") == 1 and "unstable design" in r.err
    assert "outside the unit circle" in r.err
    assert list(tmp_path.iterdir()) == []
    r = cli("tune", models[1], "--out", out, "--form", "smith", "--mc", "0", "--force")
    assert r.code == 0 and "written despite: unstable" in r.out
    assert out.exists()


def test_unstable_smith_form_names_its_remedy(cli, models, tmp_path):
    r = cli("tune", models[1], "--out", tmp_path / "s.json", "--form", "smith", "--mc", "0")
    assert r.code == 1 and "--form predictive" in r.err


def test_over_stroke_exits_1(cli, models, tmp_path):
    r = cli(
        "tune",
        models[1],
        "--out",
        tmp_path / "c.json",
        "--peak-force",
        "200",
        "--stroke",
        "0.05",
        *PREDICTIVE,
        "--mc",
        "0",
    )
    assert r.code == 1 and "over-stroke" in r.err and "mm of stroke" in r.err
    assert list(tmp_path.iterdir()) == []


def test_force_excitation_stroke_check(cli, models, tmp_path):
    ms = design_multisine(kind="force", peak=100.0, starts=2, seed=2)
    write_excitation(ms, tmp_path / "force", formats=())
    r = cli(
        "tune",
        models[2],
        "--out",
        tmp_path / "c.json",
        "--excitation",
        tmp_path / "force.json",
        "--stroke",
        "0.05",
        *PREDICTIVE,
        "--mc",
        "0",
        "--force",  # today's form on case 2 is worse than C2 = 1 near 10 Hz: not the point
        "--json",
    )
    assert r.code == 0, r.err
    st = r.json()["stroke"]
    assert st["ok"] is True and 0 < st["required_m"] < 0.05 and ms.id in st["source"]
    pos = design_multisine(kind="position", starts=2)
    write_excitation(pos, tmp_path / "pos", formats=())
    r = cli("tune", models[2], "--out", tmp_path / "d.json", "--excitation", tmp_path / "pos.json",
            *PREDICTIVE)  # fmt: skip
    assert r.code == 2 and "force excitation" in r.err


def _dynamic(d, **change):
    """Give the model a delay-rational inner loop, with ``change`` applied."""
    il = {k: v for k, v in d["inner_loop"].items() if k != "dynamic"}
    d["inner_loop"]["dynamic"] = {**il, "kind": "delay-rational", "num": [1.0], **change}


def _bad(tmp_path, mutate):
    d = lr.identified_model(2).to_dict()
    mutate(d)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(d, default=lambda o: None))
    return p


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda d: d["structure"].pop("k_st"), "missing key 'k_st'"),
        (lambda d: d["structure"].update(m_st=-3.0), "structure.m_st"),
        (lambda d: d["compliance"].update(k_lc=0.0), "compliance.k_lc"),
        (lambda d: d.update(format="forcetune.coefficients/1"), "not a forcetune.model/1"),
        (lambda d: d["inner_loop"].update(tau_s=float("nan")), "NaN (the value of 'tau_s') at line"),
        (lambda d: d["inner_loop"].update(tau_s=2.0), "inner_loop.tau_s = 2.0: must be a delay"),
        (lambda d: d["structure"].update(m_st=1e300), "structure.m_st = 1e+300: must be a mass"),
        (lambda d: d["frf"]["inner_loop"]["re"].__setitem__(3, None), "frf.inner_loop.re[3]"),
        (lambda d: d["structure"].update(c_st=0.0), "structure.c_st = 0.0: must be positive"),
        (lambda d: _dynamic(d, den=[]), "inner_loop.dynamic.den = []"),
        (lambda d: _dynamic(d, den=[1.0, -1.0]), "right half-plane"),
        (lambda d: d["structure"].update(m_st=True), "m_st = True is not a number"),
        (lambda d: d["compliance"].update(k_lc="19440"), "k_lc = '19440' is not a number"),
        (
            lambda d: d["provenance"].update(sample_rate_hz=0),
            "sample_rate_hz = 0: must be a sample rate from 1 to 100000 Hz",
        ),
    ],
)
def test_bad_model_files_are_one_line_exit_2(cli, tmp_path, mutate, match):
    r = cli("tune", _bad(tmp_path, mutate), "--out", tmp_path / "c.json", "--mc", "0")
    assert r.code == 2
    assert r.err.count("\n") == 1 and match in r.err and "Traceback" not in r.err
    assert not (tmp_path / "c.json").exists()


def test_missing_model_and_band_outside_are_exit_2(cli, models, tmp_path):
    r = cli("tune", tmp_path / "nope.json", "--out", tmp_path / "c.json")
    assert r.code == 2 and "does not exist" in r.err
    r = cli("tune", models[2], "--out", tmp_path / "c.json", "--band", "0.1", "30")
    assert r.code == 2 and "outside the model's band 0.5-20 Hz" in r.err
    assert r.err.count("\n") == 1


def r_json_delay(r) -> float:
    """The designed delay the coefficient file written by ``r`` records, s."""
    (out,) = [ln.split("wrote ", 1)[1] for ln in r.out.splitlines() if ln.endswith(".json")
              and ln.startswith("wrote ") and "c2one" not in ln]  # fmt: skip
    return float(json.loads(open(out).read())["delay"]["designed_delay_s"])


def test_human_readable_output(cli, models, tmp_path):
    # Forced: today's form on case 2 is 0.6 % worse than C2 = 1 near 10.5 Hz (refused).
    r = cli("tune", models[2], "--out", tmp_path / "c.json", *PREDICTIVE, "--mc", "20", "--force")
    assert r.code == 0, r.err
    first = r.out.splitlines()[0]
    assert first.startswith(
        "predictive compensator (forcetune.coefficients/1) at 1024 Hz over 0.5-20 Hz (157 lines)"
    )
    # Issue 23 item 10: each delay by its one name, with what it is.
    assert f"designed delay {1e3 * r_json_delay(r):.4f} ms ({dn.DESIGNED.meaning})" in first
    assert "least-squares" not in r.out
    assert "\nC2 = 1 " in r.out and "predictive (written)" in r.out
    assert "stability (identified model): stable" in r.out and "wrote" in r.out
    assert "drift designed for: valve bandwidth +-10 %" in r.out
    assert "robustness: least distance to -1 " in r.out
    assert "drawn rigs (20, the model's covariance and the drift ranges)" in r.out
    assert "each drift alone, at either end of its range:" in r.out


def test_human_readable_output_of_a_force_feedback_design(capsys):
    """What tune prints for the robust force-feedback design of paper-case1 (the printer
    of ``forcetune tune`` on the session's design)."""
    from forcetune.cli.tune import _print

    _print(designs.robust(1))
    out = capsys.readouterr().out
    assert out.startswith(
        "robust, force feedback compensator (forcetune.coefficients/2) at 1024 Hz over 0.5-20 Hz"
    )
    assert "robust, force feedback (written)" in out and "\nrobust " in out
    assert "choice: robust, force feedback: stable, within its margins" in out
    assert "stable on 2 times these" in out and "every corner of 2x the ranges stable" in out
    assert "controller must run G_f on the load cell" in out and "lever:" not in out
    rows = [ln for ln in out.splitlines() if ln.startswith(("loop gain", "transport delay"))]
    assert len(rows) == 2


def test_objective_and_spec_options(cli, models, tmp_path):
    r = cli(
        "tune",
        models[2],
        "--out",
        tmp_path / "c.json",
        "--objective",
        "complex",
        "--spec-magnitude",
        "0.01",
        "--spec-phase",
        "2",
        *PREDICTIVE,
        "--mc",
        "0",
        "--force",  # today's form on case 2 is worse than C2 = 1 near 10.5 Hz (refused)
        "--json",
    )
    assert r.code == 0, r.err
    s = r.json()
    assert s["spec"] == {"magnitude": 0.01, "phase_deg": 2.0}
    # What the internal-model search minimised: the complex error's score.
    assert s["predicted"]["chosen"]["error_max"] <= 0.01 * 1.5
    assert s["spec_ratio"] == pytest.approx(
        max(
            (s["magnitude_max"] - 1) / 0.01,
            (1 - s["magnitude_min"]) / 0.01,
            s["phase_error_max_deg"] / 2,
        )
    )
    r = cli("tune", models[2], "--out", tmp_path / "d.json", "--spec-phase", "0")
    assert r.code == 2 and "'--spec-phase': 0.0: must be a phase above 0" in r.err


def test_rig_option(cli, models, tmp_path):
    r = cli(
        "tune",
        models[1],
        "--out",
        tmp_path / "c.json",
        "--rig",
        "paper-case1",
        "--peak-force",
        "200",
        *PREDICTIVE,
        "--mc",
        "0",
    )
    # A 200 N sine at 3 Hz needs ~0.37 m; paper-case1's interlock is at 45 mm.
    assert r.code == 1 and "against a limit of 45 mm" in r.err
    r = cli("tune", models[1], "--out", tmp_path / "c.json", "--rig", "no-such-rig")
    assert r.code == 2 and r.err.count("\n") == 1
    r = cli("tune", models[1], "--out", tmp_path / "c.json", "--rig", "paper-case1", "--fs", "2048")
    assert r.code == 2 and "outer rate 1024 Hz" in r.err
    assert list(tmp_path.iterdir()) == []


def test_a_limit_refusal_names_the_one_limit_exceeded_in_the_line_and_the_json(cli, models, tmp_path):
    """Issue 23 item 2: over the velocity limit only (the stroke within), tune's refusal
    (exit 1) names the velocity alone with value, limit and margin and the line of the band
    that needs the most of it, and the largest peak force that passes, in the line and as
    the --json document's limits_exceeded / scale_factor / largest_passing_peak."""
    from limit_refusal import only_limit_exceeded, rig_with_limits

    rig = rig_with_limits(tmp_path, velocity_m_per_s=0.05)
    out = tmp_path / "c.json"
    r = cli("tune", models[1], "--out", out, "--rig", rig, "--peak-force", "20", *PREDICTIVE,
            "--mc", "0", "--json")  # fmt: skip
    doc = only_limit_exceeded(r, "velocity", 1, "the force")
    [v] = doc["limits_exceeded"]
    assert v["limit"] == 0.05 and v["source"] == "a 20 N sine"
    assert f"at {v['frequency_hz']:.4g} Hz, the line of the band that needs the most piston velocity" in r.err
    assert "over-velocity: a 20 N sine needs" in r.err and "needing most" not in r.err
    assert doc["peak"] == 20.0 and doc["peak_unit"] == "N"
    assert not out.exists()
    # at the largest peak force named, as printed (rounded down), the stroke check passes
    passing = re.search(r"\(peak force ([0-9.e-]+) N\) to pass every limit", r.err)[1]
    assert float(passing) == doc["largest_passing_peak"]
    r = cli("tune", models[1], "--out", out, "--rig", rig, "--peak-force", passing,
            *PREDICTIVE, "--mc", "0", "--force", "--json")  # fmt: skip
    assert r.code == 0, r.err
    assert r.json()["stroke"]["ok"] is True
