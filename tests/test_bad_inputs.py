"""The last bad inputs of issue 15 (a black-box pass: tracebacks, hangs, accepted inputs):
each is answered with one line and exit status 2 (or a stated refusal), and with
``--json`` the error is also a JSON object on stdout.

Small inputs only: a 1 s multisine of 2 periods (a 4 s log) on paper-case1.
"""

from __future__ import annotations

import errno
import json
import os
import types

import numpy as np
import pytest
from conftest import SHORT_EXCITATION

from forcetune.compensator import load_coefficients
from forcetune.compensator.stability import instability
from forcetune.errors import InputError
from forcetune.excitation import design_multisine, load_excitation
from forcetune.logs import read_log
from forcetune.sysid.model import load_model

SHORT = SHORT_EXCITATION


@pytest.fixture(scope="module")
def files(small_run):
    """A small excitation, its simulated log, C2 = 1 coefficients and the model identified
    from the log (shared with the other tests: :func:`conftest.small_run`)."""
    return small_run


def one_line(r, code: int = 2) -> str:
    """The error of a run: its exit status, one line on stderr and no traceback."""
    assert r.code == code, (r.code, r.out, r.err)
    lines = r.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.err, r.err
    return lines[0]


def listing(d) -> list[str]:
    return sorted(os.listdir(d))


# -- item 4: --json errors ---------------------------------------------------------------


@pytest.mark.parametrize(
    "args",
    [
        ("simulate", "--excitation", "{d}/missing.json", "--out", "{t}/r.mcap", "--json"),
        ("tune", "{d}/missing.json", "--out", "{t}/c.json", "--json"),
    ],
    ids=["simulate", "tune"],
)
def test_json_input_error_is_a_json_object_on_stdout(cli, files, tmp_path, args):
    r = cli(*(a.format(d=files, t=tmp_path) for a in args))
    line = one_line(r)
    assert json.loads(r.out) == {"error": line, "exit_status": 2}
    assert "missing.json does not exist" in line


@pytest.mark.parametrize(
    "args, what",
    [
        (("excite", "--json", "--periods", "many"), "Invalid value for '--periods'"),
        (("verify", "{d}/c2.json", "--no-such-option", "--json"), "No such option"),
        (("identify", "--json"), "Missing argument"),
    ],
    ids=["excite-bad-value", "verify-unknown-option", "identify-missing-argument"],
)
def test_json_usage_error_is_a_json_object_on_stdout(cli, files, args, what):
    r = cli(*(a.format(d=files) for a in args))
    line = one_line(r)
    assert json.loads(r.out) == {"error": line, "exit_status": 2} and what in line


def test_usage_error_without_json_prints_nothing_on_stdout(cli):
    r = cli("excite", "--periods", "many")
    one_line(r)
    assert r.out == ""


# -- item 5: inconsistencies ---------------------------------------------------------------


def test_simulate_json_seed_is_an_integer(cli, files, tmp_path):
    r = cli("simulate", "-e", files / "exc.json", "--seed", "3", "--out", tmp_path / "r.mcap",
            "--json")  # fmt: skip
    assert r.code == 0, r.err
    assert r.json()["seed"] == 3 and isinstance(r.json()["seed"], int)


@pytest.mark.parametrize("ns, text", [(-400_000, "t=0.000 s"), (-600_000, "t=-0.001 s"), (0, "t=0.000 s")])
def test_message_times_never_read_minus_zero(ns, text):
    from forcetune.logs.mcap.container import Container

    assert Container.t(types.SimpleNamespace(origin_ns=0), ns) == text


# -- item 5: files that are not files --------------------------------------------------------


@pytest.mark.parametrize(
    "option, device",
    [("--rig", "/dev/urandom"), ("--excitation", "/dev/zero")],
)
def test_a_device_as_input_is_refused_up_front(cli, files, tmp_path, option, device):
    args = {"--rig": "paper-case1", "--excitation": str(files / "exc.json")}
    args[option] = device
    r = cli("simulate", *[x for kv in args.items() for x in kv], "--out", tmp_path / "r.mcap")
    assert f"{device} is a character device, not a regular file" in one_line(r)


@pytest.mark.parametrize("role", ["rig", "excitation", "log"])
def test_a_fifo_is_refused_before_it_is_opened(cli, files, tmp_path, role):
    """Opening a FIFO for reading blocks until a writer comes: it must never be opened."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    if role == "log":
        r = cli("info", fifo)
    else:
        args = {"rig": "paper-case1", "excitation": files / "exc.json", role: fifo}
        r = cli("simulate", "--rig", args["rig"], "-e", args["excitation"],
                "--out", tmp_path / "r.mcap")  # fmt: skip
    assert "is a FIFO (named pipe), not a regular file" in one_line(r)


@pytest.mark.parametrize("loader", ["load_rig", "load_excitation", "read_log", "load_model"])
def test_every_loader_refuses_a_fifo(tmp_path, loader):
    """The library's loaders check too (one shared check, forcetune.fileio.regular_file)."""
    from forcetune.rig import load_rig

    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    fn = {"load_rig": load_rig, "load_excitation": load_excitation, "read_log": read_log,
          "load_model": load_model}[loader]  # fmt: skip
    with pytest.raises(InputError, match="FIFO"):
        fn(fifo)


@pytest.mark.parametrize("link", [False, True], ids=["fifo", "link-to-fifo"])
def test_an_output_that_is_a_fifo_is_refused_even_with_force(cli, files, tmp_path, link):
    """Issue 23 item 6: ``tune --out F --force`` replaced the FIFO F with a regular file."""
    import stat

    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    out = fifo
    if link:
        out = tmp_path / "c.json"
        out.symlink_to(fifo)
    r = cli("tune", files / "model.json", "--mc", "0", "--out", out, "--force")
    assert f"{out} is a FIFO (named pipe), not a regular file" in one_line(r)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode) and os.path.islink(out) == link
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"pipe", out.name})
    with pytest.raises(InputError, match="not a regular file"):
        from forcetune.fileio import write_text

        write_text(out, "x", force=True)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


# -- item 5: sizes checked from the arguments, before allocating -----------------------------


@pytest.mark.parametrize(
    "args, figure",
    [
        (("--periods", "1000000000"), "would need 59.6 TiB per float64 channel"),
        (("--period", "1e7"), "would need 1.19 TiB and the file 381 GiB"),
    ],
)
def test_huge_excitations_are_refused_with_the_figure(cli, tmp_path, args, figure):
    r = cli("excite", *args, "--out", tmp_path / "e")
    assert figure in one_line(r)
    assert listing(tmp_path) == []


def test_an_excitation_file_over_the_cap_is_refused_when_read(files, tmp_path):
    d = json.loads((files / "exc.json").read_text())
    d["periods"] = 10**9
    d.pop("id"), d.pop("n_samples"), d.pop("measured_samples")
    (tmp_path / "big.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match="an excitation file holds at most 16777216 samples"):
        load_excitation(tmp_path / "big.json")


def test_a_peak_that_overflows_is_refused_before_the_search(cli, tmp_path):
    r = cli("excite", "--peak", "1e300", "--out", tmp_path / "e")
    assert "'--peak': 1e+300: must be a signal level above 0 and up to 1e+09 m or N" in one_line(r)
    with pytest.raises(InputError, match="target peak 1e\\+300 m overflows float64"):
        design_multisine(**SHORT, peak=1e300)
    d = design_multisine(**SHORT).to_dict()
    d["amplitudes"] = [1e300] * len(d["amplitudes"])
    d.pop("id")
    (tmp_path / "loud.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match="a line of a position excitation must be a length"):
        load_excitation(tmp_path / "loud.json")


def test_an_excitation_whose_n_samples_disagrees_is_refused(cli, files, tmp_path):
    d = json.loads((files / "exc.json").read_text())
    d["n_samples"] += 1024
    (tmp_path / "edited.json").write_text(json.dumps(d))
    r = cli("simulate", "-e", tmp_path / "edited.json", "--out", tmp_path / "r.mcap")
    assert "n_samples = " in one_line(r) and "disagrees with its period and periods" in r.err
    assert not (tmp_path / "r.mcap").exists()


# -- item 5: writing that fails --------------------------------------------------------------


@pytest.mark.parametrize("command", ["simulate", "report"])
def test_a_full_disk_is_one_line_and_leaves_no_file(cli, files, tmp_path, monkeypatch, command):
    import forcetune.fileio

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(forcetune.fileio.os, "fsync", full)
    out = tmp_path / "out"
    out.mkdir()
    if command == "simulate":
        r = cli("simulate", "-e", files / "exc.json", "--out", out / "r.mcap")
    else:  # the page itself is another test's (the write is what fails here)
        import forcetune.pipeline.report

        page = "<html>" + "x" * 100_000 + "</html>"
        monkeypatch.setattr(forcetune.pipeline.report, "render", lambda data: (page, {}))
        r = cli("report", files / "run.mcap", "--model", files / "model.json",
                "--out", out / "r.html")  # fmt: skip
    line = one_line(r)
    assert "No space left on device" in line and "nothing was written" in line
    assert listing(out) == []  # no partial file, no temporary file


def test_a_name_longer_than_the_file_system_allows_is_refused_up_front(cli, files, tmp_path):
    name = "a" * 300 + ".mcap"
    r = cli("simulate", "-e", files / "exc.json", "--out", tmp_path / name)
    assert "the name is 305 bytes long and the file system allows 255" in one_line(r)
    assert listing(tmp_path) == []


def test_an_unwritable_directory_and_an_unreadable_input_are_one_line(
    cli, files, tmp_path, monkeypatch
):
    """As root, permissions do not apply: the refusals are simulated where the system
    call would fail (benchmarks/bad_inputs.py runs them as another user for real)."""
    import forcetune.fileio

    def denied(*args, **kwargs):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))

    with monkeypatch.context() as m:
        m.setattr(forcetune.fileio.tempfile, "mkstemp", denied)
        r = cli("simulate", "-e", files / "exc.json", "--out", tmp_path / "r.mcap", "--json")
        line = one_line(r)
        assert f"cannot write {tmp_path / 'r.mcap'}: Permission denied" in line
        assert json.loads(r.out)["exit_status"] == 2
    real_access = os.access
    m = monkeypatch
    m.setattr(forcetune.fileio.os, "access", lambda p, mode: "exc" not in str(p) and real_access(p, mode))
    r = cli("simulate", "-e", files / "exc.json", "--out", tmp_path / "r.mcap")
    line = one_line(r)  # the option's own check (click's) or forcetune.fileio.regular_file
    assert "exc.json" in line and "not readable" in line
    assert listing(tmp_path) == []


# -- item 5: values out of range ---------------------------------------------------------


def test_verify_refuses_a_coefficient_file_of_huge_order(cli, files, tmp_path):
    d = json.loads((files / "c2.json").read_text())
    d["G_y"]["den"] = [1.0] + [0.0] * 100_000
    (tmp_path / "huge.json").write_text(json.dumps(d))
    r = cli("verify", tmp_path / "huge.json", "--rig", "paper-case1", "--out", tmp_path / "v")
    line = one_line(r)
    assert "G_y.den has order 100000" in line and "at most order 320" in line


def test_verify_refuses_an_absurd_number_of_perturbed_rigs(cli, files, tmp_path):
    r = cli("verify", files / "c2.json", "--rig", "paper-case1", "--perturb", "100000000",
            "--out", tmp_path / "v")  # fmt: skip
    assert "100000000 perturbed rigs is more than 1000" in one_line(r)
    assert not (tmp_path / "v").exists()


def test_identify_refuses_an_output_that_is_its_excitation(cli, files, tmp_path):
    exc = tmp_path / "exc.json"
    exc.write_bytes((files / "exc.json").read_bytes())
    before = exc.read_bytes()
    r = cli("identify", files / "run.mcap", "--excitation", exc, "--out", exc, "--force")
    assert "is an input of this command" in one_line(r)
    assert exc.read_bytes() == before


@pytest.mark.parametrize("fs", ["nan", "inf", "-1024"])
def test_tune_refuses_a_rate_that_is_not_positive_and_finite(cli, files, tmp_path, fs):
    r = cli("tune", files / "model.json", "--fs", fs, "--out", tmp_path / "c.json")
    assert "must be a sample rate from 1 to 100000 Hz" in one_line(r) or "is not a number" in one_line(r)
    assert listing(tmp_path) == []


def test_coefficient_numbers_that_are_strings_are_refused(cli, files, tmp_path):
    d = json.loads((files / "c2.json").read_text())
    d["G_r"]["num"] = [str(v) for v in d["G_r"]["num"]]
    (tmp_path / "strings.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"num: '5\.1\d*e-05' is not a number"):
        load_coefficients(tmp_path / "strings.json")
    r = cli("verify", tmp_path / "strings.json", "--rig", "paper-case1", "--out", tmp_path / "v")
    assert "is not a number" in one_line(r)


@pytest.mark.parametrize(
    "edit, named",
    [
        (lambda d: d["covariance"]["matrix"][2].__setitem__(2, None), "covariance.matrix[2][2]"),
        (lambda d: d.pop("frf"), "no measured inner_loop FRF"),
        (lambda d: d["frf"].pop("compliance"), "no measured compliance FRF"),
        (lambda d: d["structure"]["covariance"][0].__setitem__(0, None),
         "structure.covariance[0][0]"),
        (lambda d: d["structure"]["covariance"][1].__setitem__(1, -1.0),
         "structure.covariance[1][1] = -1 is a negative variance of c_st"),
        # Huge but finite (an outside pass: a traceback from an SVD, overflow warnings):
        (lambda d: d["covariance"]["matrix"][1].__setitem__(1, 1e300), "covariance.matrix[1][1]"),
        (lambda d: d["structure"]["covariance"][0].__setitem__(0, 1e300),
         "structure.covariance[0][0] = 1e+300 is the variance of a standard deviation"),
        (lambda d: d["frf"]["inner_loop"]["re"].__setitem__(3, 1e300),
         "frf.inner_loop.re[3] = 1e+300 is"),
        (lambda d: d["frf"]["structure"]["std"].__setitem__(2, 1e300), "frf.structure.std[2]"),
        (lambda d: d["inner_loop"].__setitem__("tau_std_s", 1e300), "inner_loop.tau_std_s"),
        (lambda d: d["compliance"].__setitem__("k_lc_std", 1e300), "compliance.k_lc_std"),
        (lambda d: d["frf"]["inner_loop"]["re"].__setitem__(3, None),
         "frf.inner_loop.re[3] = null: must be finite"),
    ],
    ids=["nan-covariance", "no-frf", "no-compliance-frf", "null-structure-covariance",
         "negative-structure-variance", "huge-variance", "huge-structure-variance",
         "huge-frf-value", "huge-frf-std", "huge-delay-std", "huge-k-lc-std", "null-frf-value"],
)
def test_tune_refuses_a_model_without_covariance_or_frf(cli, files, tmp_path, edit, named):
    d = json.loads((files / "model.json").read_text())
    edit(d)
    (tmp_path / "m.json").write_text(json.dumps(d))
    r = cli("tune", tmp_path / "m.json", "--out", tmp_path / "c.json")
    assert named in one_line(r) and "m.json" in r.err
    assert listing(tmp_path) == ["m.json"]


def test_unstable_coefficients_are_named_with_and_without_a_model(files):
    """A G_y four times too strong (a loop gain of 4 through the structure's compliance
    path) is stable alone but not in the loop with the model; a G_r pole at z = 1.01 is
    unstable alone."""
    from forcetune.compensator.coefficients import DiscreteTF

    model = load_model(files / "model.json")
    c = load_coefficients(files / "c2.json")
    assert instability(c, model) == []
    loud = c.__class__(c.sample_rate_hz, c.g_r, DiscreteTF([4.0], [1.0], "m/m"), c.model, c.delay)
    (msg,) = instability(loud, model)
    assert "closed loop with the model is unstable" in msg
    drift = c.__class__(
        c.sample_rate_hz, DiscreteTF(c.g_r.num, [1.0, -1.01], "m/N"), c.g_y, c.model, c.delay
    )
    assert instability(drift) == ["G_r is unstable: a pole at |z| = 1.01 (on or outside the unit circle)"]


def test_report_warns_of_unstable_coefficients_on_stderr(cli, files, tmp_path):
    d = json.loads((files / "c2.json").read_text())
    d["G_y"]["num"] = [4.0]
    (tmp_path / "loud.json").write_text(json.dumps(d))
    r = cli("report", files / "run.mcap", "--model", files / "model.json", "--coeffs",
            tmp_path / "loud.json", "--out", tmp_path / "r.html", "--json")  # fmt: skip
    assert r.code == 0, r.err
    (w,) = [w for w in r.json()["warnings"] if w.startswith("coefficients:")]
    assert "closed loop with the model is unstable" in w
    assert f"forcetune: warning: {w}" in r.err.splitlines()
    assert "closed loop with the model is unstable" in (tmp_path / "r.html").read_text()


# -- item 5: a silent change ---------------------------------------------------------------


def test_a_flipped_byte_in_the_integrator_metadata_is_reported(files, tmp_path):
    data = (files / "run.mcap").read_bytes()
    value = read_log(files / "run.mcap").metadata["integrator"].encode()
    at = data.index(value)
    assert data.count(value) == 1  # the Metadata record, not an attachment
    bad = bytearray(data)
    bad[at + 3] ^= 0x01
    (tmp_path / "flip.mcap").write_bytes(bytes(bad))
    log = read_log(tmp_path / "flip.mcap")
    (w,) = [w for w in log.warnings if "data-section CRC" in w]
    assert "metadata" in w and log.metadata.get("integrator") != value.decode()
    assert np.array_equal(log.signal("x_p").values, read_log(files / "run.mcap").signal("x_p").values)


# -- issue 23 items 4-5: numbers in files are finite and physical, checked where read -----


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(sample_rate_hz=1e9), "sample_rate_hz = 1000000000.0: must be a sample rate"),
        (lambda d: d["amplitudes"].__setitem__(0, 50.0), "a line of a position excitation must be a length"),
        (lambda d: d.update(band_hz=[20.0, 1.0]), "band_hz = [20.0, 1.0]: must be two increasing"),
    ],
    ids=["rate", "amplitude", "band"],
)
def test_an_excitation_file_out_of_range_is_refused_when_read(files, tmp_path, edit, message):
    d = json.loads((files / "exc.json").read_text())
    edit(d)
    d.pop("id")
    (tmp_path / "e.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_excitation(tmp_path / "e.json")


def test_nan_in_a_json_file_is_refused_with_where(files, tmp_path):
    text = (files / "exc.json").read_text()
    (tmp_path / "e.json").write_text(text.replace('"seed": 0', '"seed": NaN', 1))
    assert "NaN" in (tmp_path / "e.json").read_text()
    with pytest.raises(InputError, match=r"NaN \(the value of 'seed'\) at line \d+ column \d+ is not a JSON number"):
        load_excitation(tmp_path / "e.json")
