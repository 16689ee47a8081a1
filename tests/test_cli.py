"""The ``mrslam`` command end to end: replay, region, recordings, and every bad input.

The full Victoria Park replay runs once per session (module fixture) and its
JSON is shared by the tests that read it; the short runs use ``--steps 3``.
Commands run as ``python -m mrslam`` in a fresh process from an unrelated
folder, as a user would run them.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from mrslam.cli import SUMMARY_ROWS, build_parser, main
from mrslam.config import default_config
from mrslam.errors import MrslamError

from test_viz import free_ports, rrd_chunks, rrd_column


def default_sigint() -> None:
    """In a child about to be sent Ctrl-C: SIGINT at its default. A shell starts background
    jobs with SIGINT ignored, the children inherit that, and Python then installs no
    KeyboardInterrupt handler, so the Ctrl-C tests failed when the suite ran in the background."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)

#: Headless, whatever the machine: the default --viewer must fall back to none.
_ENV = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
_ENV["PYTHONPATH"] = str(Path(__file__).resolve().parents[1]) + os.pathsep + _ENV.get("PYTHONPATH", "")


def mrslam(*args, cwd, timeout=600) -> subprocess.CompletedProcess:
    """Run ``python -m mrslam ARGS`` in a new process, from ``cwd``."""
    return subprocess.run(
        [sys.executable, "-m", "mrslam", *map(str, args)],
        cwd=cwd, env=_ENV, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL,
    )


def _one_line_error(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


# --- bad input: exit code 2 and one line saying what and where ----------------------


@pytest.fixture()
def elsewhere(tmp_path):
    d = tmp_path / "elsewhere"
    d.mkdir()
    return d


def test_missing_config(elsewhere):
    _one_line_error(mrslam("replay", "nothere.toml", "--viewer", "none", cwd=elsewhere), "nothere.toml", "not found")


def test_config_is_a_directory(elsewhere):
    _one_line_error(mrslam("replay", str(elsewhere), "--viewer", "none", cwd=elsewhere), str(elsewhere))


def test_a_folder_named_like_a_built_in_config_does_not_hide_it(elsewhere):
    (elsewhere / "synthetic").mkdir()  # was "synthetic: cannot read configuration: Is a directory"
    proc = mrslam("replay", "synthetic", "--steps", "1", "--viewer", "none", "--quiet", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr


def test_a_file_named_like_a_built_in_config_says_it_shadows_it(elsewhere):
    # e.g. left by --json synthetic: the next `mrslam replay synthetic` read it as TOML
    (elsewhere / "synthetic").write_text('{"summary": {}}\n')
    _one_line_error(mrslam("replay", "synthetic", "--viewer", "none", cwd=elsewhere),
                    "not valid TOML", "shadows the built-in config 'synthetic'", "rename it")


def test_an_error_found_while_replaying_names_the_set_that_caused_it(elsewhere):
    # it blamed the config alone ("synthetic [local_maps] segment_length: ..."), which holds no such value
    _one_line_error(mrslam("replay", "synthetic", "--set", "local_maps.segment_length=1e9", "--viewer", "none",
                           cwd=elsewhere), "synthetic (with --set local_maps.segment_length=1000000000.0) [local_maps]")
    _one_line_error(mrslam("region", "--set", "data.path=nothere.txt", "--center", "r1:0", cwd=elsewhere),
                    "victoria_park (with --set data.path='nothere.txt') [data] path:", "nothere.txt")


def test_malformed_toml_names_the_file_and_line(elsewhere):
    bad = elsewhere / "bad.toml"
    bad.write_text('name = "x"\n[regional\nhops = 3\n')
    _one_line_error(mrslam("replay", bad, "--viewer", "none", cwd=elsewhere), "bad.toml", "TOML", "line 2")


def test_unknown_key_names_the_section_and_key(elsewhere):
    bad = elsewhere / "typo.toml"
    bad.write_text("[regional]\nhopz = 3\n")
    _one_line_error(mrslam("replay", bad, "--viewer", "none", cwd=elsewhere), "typo.toml", "[regional]", "hopz")


def test_wrong_type_names_the_key(elsewhere):
    bad = elsewhere / "type.toml"
    bad.write_text('[fusion]\nmin_paired_nodes = "two"\n')
    _one_line_error(mrslam("replay", bad, "--viewer", "none", cwd=elsewhere), "type.toml", "min_paired_nodes")


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["replay", "--bogus"], ["--bogus"]),
        (["replay", "--viewer", "window"], ["--viewer", "window"]),
        (["replay", "--steps", "0"], ["--steps", "at least 1"]),
        (["replay", "--steps", "three"], ["--steps", "three"]),
        (["region", "--center", "nowhere", "--hops", "1"], ["--center", "nowhere"]),
        (["region", "--hops", "1"], ["--center"]),
        (["region", "--center", "r1:0", "--radius", "-3"], ["--radius"]),
        (["region", "--center", "r1:0", "--radius", "inf"], ["--radius", "finite", "'inf'"]),
        (["region", "--center", "r1:0", "--radius", "1e400"], ["--radius", "finite"]),
        (["replay", "--save", ""], ["--save", "empty file name"]),
        (["replay", "--json", " "], ["--json", "empty file name"]),
        (["region", "--center", "r1:0", "--json", ""], ["--json", "empty file name"]),
        (["frobnicate"], ["frobnicate"]),
        ([], ["COMMAND"]),
    ],
)
def test_bad_options(argv, needles, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])


def test_unwritable_outputs_are_refused_before_the_replay(tmp_path, capsys):
    for opt in ("--json", "--save", "--g2o"):
        assert main(["replay", "--viewer", "none", opt, str(tmp_path / "no" / "such" / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and opt in err and "no such directory" in err, err


def test_config_that_is_not_utf8_is_one_line(elsewhere):
    (elsewhere / "b.toml").write_bytes(b"\xff\xfe")
    _one_line_error(mrslam("replay", "b.toml", "--viewer", "none", cwd=elsewhere), "b.toml", "UTF-8")


def test_data_file_that_is_not_utf8_is_one_line(elsewhere):
    (elsewhere / "park.bin").write_bytes(b"ODOMETRY \xff\xfe\x00\x01\n")
    (elsewhere / "d.toml").write_text('[data]\npath = "park.bin"\n')
    _one_line_error(mrslam("replay", "d.toml", "--viewer", "none", cwd=elsewhere), "park.bin", "UTF-8")


@pytest.mark.parametrize(
    "text, needles",
    [
        ("[solver]\nroot_prior_sigmas = [1e-200, 1e-200, 1e-200]\n", ["[solver]", "root_prior_sigmas"]),
        ("[local_maps]\nodometry_sigma_scale = 1e200\n", ["[local_maps]", "odometry_sigma_scale"]),
    ],
)
def test_values_that_would_break_the_solver_are_refused_up_front(elsewhere, text, needles):
    # regression: these validated, then gave a gtsam RuntimeError / an OverflowError traceback
    (elsewhere / "n.toml").write_text(text)
    _one_line_error(mrslam("replay", "n.toml", "--viewer", "none", "--steps", "1", cwd=elsewhere), "n.toml", *needles)


def test_synthetic_protocol_error_names_the_file(tmp_path, capsys):
    counts = tmp_path / "counts.toml"
    counts.write_text("[data]\nsource = 'synthetic'\n[protocol]\nmaps_per_robot = [21, 14, 13, 13, 17, 21]\n")
    assert main(["replay", str(counts), "--viewer", "none", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(counts) in err and "[protocol]" in err and "6 counts for 4" in err, err
    # found only while replaying: the file is named too
    short = tmp_path / "short.toml"
    short.write_text("[data]\nsource = 'synthetic'\n[data.synthetic]\nrobots = 2\ndistance = 130.0\n"
                     "[protocol]\nmaps_per_robot = [3, 9]\n")
    assert main(["replay", str(short), "--viewer", "none", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith(f"mrslam: error: {short} [protocol]") and "needs 9 maps" in err, err


_GTSAM_MESSAGE = (
    "\nIndeterminate linear system detected while working near variable\n1 (Symbol: 1).\n\n"
    "Thrown when a linear system is ill-posed.  The most common cause for this\nerror is ..."
)


@pytest.mark.parametrize(
    "exc, needles",
    [
        (RuntimeError(_GTSAM_MESSAGE), ["the solver failed", "Indeterminate linear system", "near variable 1"]),
        (OverflowError(34, "Numerical result out of range"), ["overflow"]),
        (UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"), ["UTF-8"]),
    ],
)
def test_input_failures_escaping_the_api_are_one_line(monkeypatch, capsys, exc, needles):
    import mrslam.cli as cli

    def fail(*args, **kwargs):
        raise exc

    monkeypatch.setattr(cli, "_run_replay", fail)
    assert main(["replay", "synthetic", "--viewer", "none", "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("mrslam: error: synthetic: ") and "--debug" in lines[0], lines[0]
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert "Thrown when" not in lines[0]  # gtsam's page of advice is left out
    assert main(["replay", "synthetic", "--viewer", "none", "--quiet", "--debug"]) == 2  # the same exit code
    err = capsys.readouterr().err
    assert err.startswith("Traceback") and f"{type(exc).__name__}: " in err, err


def test_a_submission_the_solver_refused_is_reported_as_a_solver_failure(monkeypatch, capsys):
    """An MrslamError raised from a gtsam RuntimeError reads like one: the config's
    name, 'the solver failed', the first paragraph only."""
    import mrslam.cli as cli
    from mrslam.errors import SubmitError

    def fail(*args, **kwargs):
        try:
            raise RuntimeError(_GTSAM_MESSAGE)
        except RuntimeError as e:
            raise SubmitError(f"local map r3:12 refused, the manager is unchanged: {_GTSAM_MESSAGE}") from e

    monkeypatch.setattr(cli, "_run_replay", fail)
    assert main(["replay", "synthetic", "--viewer", "none", "--quiet"]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mrslam: error: synthetic: the solver failed"), lines[0]
    assert "local map r3:12 refused" in lines[0] and "Thrown when" not in lines[0], lines[0]


@pytest.mark.parametrize("exc", [RecursionError("maximum recursion depth exceeded"), NotImplementedError("todo")])
def test_programming_errors_keep_their_traceback(monkeypatch, exc):
    import mrslam.cli as cli

    def fail(*args, **kwargs):
        raise exc

    monkeypatch.setattr(cli, "_run_replay", fail)
    with pytest.raises(type(exc)):
        main(["replay", "synthetic", "--viewer", "none", "--quiet"])


def test_interrupt_still_interrupts(monkeypatch, capsys):
    import mrslam.cli as cli

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_run_replay", interrupted)
    assert main(["replay", "synthetic", "--viewer", "none", "--quiet"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_sigterm_unwinds_like_ctrl_c_and_leaves_no_partial_file(tmp_path, monkeypatch, capsys):
    # a user's report: `timeout 5 mrslam replay ... --json out/run.json --save out/run.rrd` left
    # .mrslam-*.rrd.partial and .json.partial files in out/ (SIGTERM killed it on the spot)
    import signal

    import mrslam.cli as cli

    seen = []

    def terminated(*args, **kwargs):
        seen.extend(p.name for p in tmp_path.iterdir())  # the staged outputs exist by now
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("SIGTERM did not interrupt the replay")

    def unhandled(signum, frame):  # what the test process gets if main() does not take SIGTERM
        raise RuntimeError("main() left SIGTERM to its caller")

    before = signal.signal(signal.SIGTERM, unhandled)
    try:
        monkeypatch.setattr(cli, "_run_replay", terminated)
        argv = ["replay", "synthetic", "--viewer", "none", "-q", "--json", str(tmp_path / "run.json")]
        assert main(argv + ["--g2o", str(tmp_path / "run.g2o")]) == 143
        assert signal.getsignal(signal.SIGTERM) is unhandled  # the handler is the caller's again
    finally:
        signal.signal(signal.SIGTERM, before)
    assert capsys.readouterr().err == "mrslam: terminated (SIGTERM)\n"
    assert any(name.endswith(".json.partial") for name in seen), seen
    assert list(tmp_path.iterdir()) == []


def test_sigterm_in_a_real_run_exits_143_and_cleans_up(tmp_path):
    import signal
    import time

    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mrslam", "replay", "synthetic_large", "--viewer", "none", "-q",
         "--json", str(out / "run.json"), "--save", str(out / "run.rrd")],
        cwd=tmp_path, env=_ENV, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        deadline = time.monotonic() + 120
        while not any(p.name.endswith(".rrd.partial") for p in out.iterdir()):  # the run has started
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert err.strip().splitlines()[-1] == "mrslam: terminated (SIGTERM)"
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("opt", ["--json", "--save", "--g2o"])
def test_outputs_that_are_directories_are_refused_before_the_replay(tmp_path, monkeypatch, capsys, opt):
    import mrslam.cli as cli

    def must_not_run(*args, **kwargs):
        raise AssertionError("the replay ran")

    monkeypatch.setattr(cli, "_run_replay", must_not_run)
    assert main(["replay", "--viewer", "none", opt, str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and opt in err and "is a directory" in err, err


@pytest.mark.parametrize("cmd, opt", [(["replay"], "--json"), (["replay"], "--save"), (["replay"], "--g2o"),
                                      (["region", "--center", "r1:0"], "--json"), (["region", "--center", "r1:0"], "--save")])
def test_an_output_name_ending_with_a_slash_is_refused_and_replaces_no_file(tmp_path, monkeypatch, capsys, cmd, opt):
    """helper-74's report: resolve() drops the slash, so '--g2o keep.txt/' replaced keep.txt
    (and 'rec/' became a file), where open('keep.txt/', 'w') refuses it."""
    import mrslam.cli as cli

    def must_not_run(*args, **kwargs):
        raise AssertionError("the replay ran")

    monkeypatch.setattr(cli, "_run_replay", must_not_run)
    monkeypatch.setattr(cli, "_replay_with_progress", must_not_run, raising=False)
    keep = tmp_path / "keep.txt"
    keep.write_text("orig")
    for name in (f"{keep}/", f"{tmp_path}/new/"):
        assert main([*cmd, "--viewer", "none", opt, name] if cmd == ["replay"] else [*cmd, opt, name]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and f"cannot write {opt} {name}: a file name cannot end with /" in err, err
    assert keep.read_text() == "orig" and sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_staged_files_and_write_replacing_refuse_a_name_ending_with_a_slash(tmp_path):
    from mrslam.staging import StagedFile, write_replacing

    keep = tmp_path / "keep.txt"
    keep.write_text("orig")
    for call in (lambda: write_replacing(f"{keep}/", "new"), lambda: StagedFile(f"{tmp_path}/x/").__enter__()):
        with pytest.raises(IsADirectoryError, match="a file name cannot end with a path separator"):
            call()
    assert keep.read_text() == "orig" and sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt"]


def test_an_output_check_leaves_nothing_behind_and_nothing_changed(tmp_path, monkeypatch):
    import mrslam.cli as cli

    class Args:
        json = str(tmp_path / "new.json")
        save = str(tmp_path / "old.rrd")

    (tmp_path / "old.rrd").write_bytes(b"keep me")
    cli._check_writable(Args())
    assert not (tmp_path / "new.json").exists()
    assert (tmp_path / "old.rrd").read_bytes() == b"keep me"


@pytest.mark.parametrize("target", ["DIR", "/proc/mrslam-test.rrd"])
def test_unwritable_save_is_one_line_without_rerun_warnings(elsewhere, target):
    # regression: rerun's FileSink added "WARN re_sdk::log_sink: Dropping data in MemorySink"
    if target.startswith("/proc") and not Path("/proc/self").exists():
        pytest.skip("no /proc here")
    target = str(elsewhere) if target == "DIR" else target
    proc = mrslam("replay", "--viewer", "none", "--steps", "1", "--save", target, cwd=elsewhere)
    _one_line_error(proc, "--save", target)


def test_a_failed_replay_leaves_an_existing_recording_as_it_was(tmp_path):
    """--save is staged: the data fail to load after the viewer opened, and the
    earlier recording is untouched, with no partial file left beside it."""
    good = tmp_path / "good.rrd"
    good.write_bytes(b"an earlier recording")
    bad = tmp_path / "bad.toml"
    bad.write_text('[data]\npath = "/bin/ls"\n')
    assert main(["replay", str(bad), "--viewer", "none", "--save", str(good), "-q"]) == 2
    assert good.read_bytes() == b"an earlier recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml", "good.rrd"]
    fresh = tmp_path / "new.rrd"
    assert main(["replay", str(bad), "--viewer", "none", "--save", str(fresh), "-q"]) == 2
    assert not fresh.exists()


def _short_replay(*args):
    return main(["replay", "synthetic", "--viewer", "none", "--steps", "1", "-q", *map(str, args)])


def test_save_through_a_symlink_writes_its_target_and_keeps_the_link(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "x.rrd").write_bytes(b"old")
    link = tmp_path / "link.rrd"
    link.symlink_to(real / "x.rrd")
    assert _short_replay("--save", link) == 0
    assert link.is_symlink() and (real / "x.rrd").stat().st_size > 1000
    assert sorted(p.name for p in real.iterdir()) == ["x.rrd"]


def test_save_keeps_an_existing_recordings_mode(tmp_path):
    old = tmp_path / "priv.rrd"
    old.write_bytes(b"old")
    old.chmod(0o600)
    assert _short_replay("--save", old) == 0
    assert old.stat().st_mode & 0o777 == 0o600 and old.stat().st_size > 1000


def test_save_with_a_long_file_name(tmp_path):
    target = tmp_path / ("r" * 240 + ".rrd")
    assert _short_replay("--save", target) == 0
    assert target.stat().st_size > 1000 and [p.name for p in tmp_path.iterdir()] == [target.name]


def test_save_to_a_target_that_is_not_a_regular_file_is_not_staged(tmp_path):
    """A FIFO or a device is written directly, never replaced by a regular file."""
    from mrslam.cli import _StagedSave

    fifo = tmp_path / "pipe.rrd"
    os.mkfifo(fifo)
    with _StagedSave(str(fifo)) as staged:
        assert staged.path == str(fifo)
        staged.commit()
    assert fifo.is_fifo() and [p.name for p in tmp_path.iterdir()] == ["pipe.rrd"]


def test_connect_to_a_dead_viewer_is_one_line(elsewhere):
    url = f"rerun+http://127.0.0.1:{_free_port()}/proxy"  # nothing listens there any more
    line = _one_line_error(mrslam("replay", "--connect", url, "--steps", "1", "--quiet", cwd=elsewhere), url)
    assert "no viewer at 127.0.0.1" in line, line


@pytest.mark.parametrize("server", ["silent", "closes", "http"])
def test_connect_to_a_port_that_is_no_grpc_server_is_one_line(server, elsewhere):
    # regression: a port that accepted TCP but was no rerun viewer (a web viewer's port, another service)
    # passed the check, and the replay then hung for ever in rerun's disconnect, printing nothing
    import socket
    import threading

    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen()
    port = listener.getsockname()[1]
    held = []

    def serve():
        while True:
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            if server == "closes":
                conn.close()
            elif server == "http":
                conn.recv(100)
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n")
                held.append(conn)
            else:
                held.append(conn)  # accepts and says nothing

    threading.Thread(target=serve, daemon=True).start()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    try:
        line = _one_line_error(mrslam("replay", "--connect", url, "--steps", "1", "--quiet", cwd=elsewhere,
                                      timeout=120), url)
    finally:
        listener.close()
        for conn in held:
            conn.close()
    why = {"silent": "gives no gRPC answer within 1 s", "closes": "closed the connection without a gRPC answer",
           "http": "answered b'HTTP/1.1 ', not gRPC"}[server]
    assert line.endswith(f"127.0.0.1:{port} accepts connections but {why}: not a rerun viewer's gRPC port "
                         "(a web viewer's is not one)"), line


@pytest.mark.parametrize("url", ["not-a-url", "rerun+http://127.0.0.1:99999/proxy", "ftp://127.0.0.1:9876/x"])
def test_connect_to_a_malformed_url_is_one_line(url, monkeypatch, capsys):
    import mrslam.cli as cli

    monkeypatch.setattr(cli, "_run_replay", lambda *a, **k: pytest.fail("the replay ran"))
    assert main(["replay", "--connect", url, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and url in err and "not a viewer URL" in err, err


def test_summary_title_is_the_file_stem_without_a_name(elsewhere):
    # regression: titled "mrslam replay: victoria_park" whatever the source
    (elsewhere / "tiny_park.toml").write_text(
        "[data]\nsource = 'synthetic'\n[data.synthetic]\nrobots = 2\ndistance = 70.0\n"
        "[protocol]\nmaps_per_robot = []\n"
    )
    proc = mrslam("replay", "tiny_park.toml", "--viewer", "none", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert "mrslam replay: tiny_park" in proc.stdout and "victoria_park" not in proc.stdout, proc.stdout


def test_debug_shows_the_traceback_and_keeps_the_exit_code(tmp_path, capsys):
    # regression: under --debug the exception escaped main, so `mrslam --debug replay nope.toml` exited 1, not 2
    bad = tmp_path / "typo.toml"
    bad.write_text("[regional]\nhopz = 3\n")
    assert main(["replay", str(bad), "--viewer", "none", "--debug"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and "ConfigError: " in err and "hopz" in err, err
    proc = mrslam("--debug", "replay", str(tmp_path / "nope.toml"), cwd=tmp_path)
    assert proc.returncode == 2 and "Traceback" in proc.stderr and "not found" in proc.stderr, proc.stderr


def test_help_and_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and "mrslam" in capsys.readouterr().out
    help_text = build_parser().format_help()
    assert "replay" in help_text and "region" in help_text


# --- short runs -------------------------------------------------------------------------


def test_short_replay_without_viewer_never_imports_rerun(elsewhere):
    code = (
        "import sys; from mrslam.cli import main; rc = main(['replay', '--viewer', 'none', '--steps', '3']);"
        "assert 'rerun' not in sys.modules, 'rerun imported'; sys.exit(rc)"
    )
    proc = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=_ENV, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "fusions accepted" in proc.stdout and "basis cycles" in proc.stdout


def test_default_viewer_on_a_headless_machine_says_so_once(elsewhere):
    proc = mrslam("replay", "--steps", "3", cwd=elsewhere)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("cannot spawn") == 1, proc.stderr
    assert "maps" in proc.stdout


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("short")
    proc = mrslam("replay", "--viewer", "none", "--steps", "3", "--save", "short.rrd", "--json", "short.json",
                  "--g2o", "short.g2o", cwd=d)
    assert proc.returncode == 0, proc.stderr
    return d, proc, json.loads((d / "short.json").read_text())


def test_replay_json_records_the_config_and_the_final_map(short_run):
    # the JSON held the summary and the step reports only: not what was run, nor the map it made
    _, _, data = short_run
    assert list(data) == ["config", "summary", "steps", "map"]
    assert data["config"]["name"] == "victoria_park" and data["config"]["protocol"]["maps_per_robot"][0] == 21
    poses = data["map"]["poses"]
    assert len(poses) == 18 and all(len(p) == 3 for p in poses.values())  # x, y, theta of every map submitted
    assert set(poses) == {s["key"] for s in data["steps"]}
    assert poses["r1:0"] == pytest.approx([0.0, 0.0, 0.0], abs=1e-9)  # the root: the origin of its graph's frame
    assert set(data["map"]["graph_of"]) == set(poses) and data["map"]["landmarks"]


def test_replay_g2o_is_the_final_pose_graph(short_run):
    import gtsam

    d, _, data = short_run
    graph, values = gtsam.readG2o(str(d / "short.g2o"))
    assert values.size() == len(data["map"]["poses"]) == 18
    x, y, theta = data["map"]["poses"]["r2:1"]
    pose = values.atPose2(2_000_001)  # robot * 1,000,000 + index
    assert (pose.x(), pose.y()) == (x, y) and abs(pose.theta() - theta) < 1e-15
    assert graph.size() >= 18 - len(set(data["map"]["graph_of"].values()))  # at least a branch chain per graph
    assert not list(d.glob(".mrslam-*"))  # no staging file left


def test_two_outputs_naming_one_file_are_refused(tmp_path, capsys):
    out = str(tmp_path / "same")
    for a, b in (("--json", "--g2o"), ("--save", "--g2o"), ("--json", "--save")):
        assert main(["replay", "--viewer", "none", a, out, b, out]) == 2
        assert capsys.readouterr().err == f"mrslam: error: {a} {out} and {b} {out} are the same file; give two names\n"


def test_steps_stops_early(short_run):
    _, _, data = short_run
    assert data["summary"]["steps"] == 3
    assert len(data["steps"]) == 18  # six robots, three steps
    assert {s["step"] for s in data["steps"]} == {0, 1, 2}


def test_saved_recording_is_read_by_rerun_and_holds_the_entities(short_run):
    d, proc, data = short_run
    assert "short.rrd" in proc.stderr  # told where the recording went
    chunks = rrd_chunks(d / "short.rrd")
    entities = {c["entity"] for c in chunks}
    for word in ("cycle", "landmark", "robot", "graph", "series"):
        assert any(word in e for e in entities), (word, sorted(entities))
    for robot in range(1, 7):
        assert f"/world/robot/robot_{robot}/trajectory" in entities
    steps = {c["entity"]: c["indexes"] for c in chunks}
    assert steps["/world/landmark/trees"] == {"step", "submission"}
    verify = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(d / "short.rrd")],
                            capture_output=True, text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr


def test_summary_table_lists_every_reported_key(short_run):
    _, proc, data = short_run
    labels = dict(SUMMARY_ROWS)
    assert data["summary"]["verify_checks"] == 0  # no --verify: its rows are left out
    for key in data["summary"]:
        if key in labels:
            assert (labels[key] in proc.stdout) == ("verify" not in key), key


def test_summary_numbers_keep_their_digits_past_ten_thousand():
    # a user's report: synthetic_large's basis weight read 2.211e+04 where smaller ones read 4184.502
    from mrslam.cli import summary_table
    from rich.console import Console

    console = Console(width=120, record=True)
    console.print(summary_table({"basis_weight": 22110.53, "seconds": 0.0123, "maps": 520, "huge": 3.5e13}))
    text = console.export_text()
    assert "22110.5" in text and "0.012" in text and "520" in text and "3.5e+13" in text, text
    assert "e+04" not in text


# --- the full protocol (once per session) -------------------------------------------


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("full")
    proc = mrslam("replay", "--viewer", "none", "--verify", "--json", "full.json", cwd=d)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return proc, json.loads((d / "full.json").read_text())


@pytest.mark.slow
def test_full_protocol_table(full_run):
    proc, _ = full_run
    for label in ("maps", "graph fusions", "graphs left", "basis cycles", "verify checks", "verify mismatches",
                  "time in local mapping", "time in basis updates", "time in solves"):
        assert label in proc.stdout, label


@pytest.mark.slow
def test_full_protocol_summary(full_run):
    _, data = full_run
    s = data["summary"]
    assert (s["maps"], s["robots"], s["steps"], s["graphs"]) == (99, 6, 21, 1)
    assert s["verify_mismatches"] == 0 and s["verify_checks"] > 0
    assert len(data["steps"]) == 99
    assert [st["submission"] for st in data["steps"]] == list(range(99))


@pytest.mark.slow
def test_full_protocol_reports_are_consistent(full_run):
    _, data = full_run
    s, steps = data["summary"], data["steps"]
    assert sum(len(st["graph_fusions"]) for st in steps) == s["graph_fusions"] == 5  # six graphs into one
    assert sum(len(st["fusions"]) for st in steps) == s["fusions_accepted"]  # node fusions applied
    rejected = sum(c["decision"] == "rejected" for st in steps for c in st["candidates"])
    assert rejected == s["fusions_rejected"]
    assert steps[-1]["cycles_after"] == s["cycles"]


@pytest.mark.slow
def test_region_command(tmp_path):
    proc = mrslam("region", "--center", "r1:5", "--hops", "1", "--json", "region.json", "--save", "region.rrd",
                  cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    region = json.loads((tmp_path / "region.json").read_text())
    assert "r1:5" in region["poses"] and region["center"] in region["nodes"]  # the centre node holds r1:5
    assert (region["asked"], region["hops"], region["radius"]) == ("r1:5", 1, None)  # what was asked for
    assert region["config"]["name"] == "victoria_park"  # and what was run (the README says --json records it)
    assert "r1:5" in proc.stdout and "regional map" in proc.stdout
    entities = {c["entity"] for c in rrd_chunks(tmp_path / "region.rrd")}
    assert any("regional" in e for e in entities)


def test_region_logs_only_the_requested_region(tmp_path):
    # the viewer also solved an automatic region around the last step's fusion:
    # the recording held two centres at the last step ("centre r4:12" and "centre r2:3")
    proc = mrslam("region", "synthetic", "--center", "r2:3", "--hops", "1", "--save", "reg.rrd", "--json", "reg.json",
                  "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads((tmp_path / "reg.json").read_text())
    center = record["center"]
    assert record["steps"] is None  # the whole replay
    labels = [v for _, v in rrd_column(tmp_path / "reg.rrd", "world/regional/center", "Points2D:labels")]
    assert labels == [[f"centre {center}"]]
    # the recording is named after the command and the config (it had no name in the viewer's list)
    assert [v for _, v in rrd_column(tmp_path / "reg.rrd", "__properties", "RecordingInfo:name")] == [["mrslam region synthetic"]]


def test_a_region_record_says_how_many_protocol_steps_were_replayed(tmp_path):
    # a region of a replay cut by --steps differs from the whole replay's: the record must say so
    proc = mrslam("region", "synthetic", "--steps", "2", "--center", "r1:1", "--hops", "1", "--json", "reg.json",
                  "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads((tmp_path / "reg.json").read_text())
    assert (record["steps"], record["asked"]) == (2, "r1:1")


def test_a_replay_recording_is_named_after_the_command_and_the_config(tmp_path):
    proc = mrslam("replay", "--steps", "1", "--viewer", "none", "--save", "r.rrd", "--quiet", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert [v for _, v in rrd_column(tmp_path / "r.rrd", "__properties", "RecordingInfo:name")] == [["mrslam replay victoria_park"]]


def test_region_unknown_center_is_one_line(tmp_path):
    proc = mrslam("region", "--center", "r9:99", "--hops", "1", "--steps", "1", cwd=tmp_path)
    _one_line_error(proc, "r9:99")


# --- live sinks: rerun's server + web viewer, and a running viewer ---------------------


def _free_port() -> int:
    return free_ports(1)[0]


def test_serve_prints_the_address_and_connect_sends_to_it(tmp_path):
    import signal
    import time
    import urllib.request

    grpc, web = free_ports(2)
    server = subprocess.Popen(
        [sys.executable, "-m", "mrslam", "replay", "--serve", "--steps", "1", "--quiet",
         "--grpc-port", str(grpc), "--web-port", str(web)],
        cwd=tmp_path, env=_ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL,
        preexec_fn=default_sigint,
    )
    try:
        first = server.stderr.readline()
        assert f"http://127.0.0.1:{web}/" in first and f"rerun+http://127.0.0.1:{grpc}/proxy" in first, first
        assert "still serving" in server.stderr.readline()
        deadline = time.time() + 30
        while True:  # the web viewer answers
            try:
                assert urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=5).status == 200
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.5)
        client = mrslam("replay", "--connect", f"rerun+http://127.0.0.1:{grpc}/proxy", "--steps", "1", "--quiet",
                        cwd=tmp_path, timeout=120)
        assert client.returncode == 0, client.stderr
        assert "cannot spawn" not in client.stderr  # --connect is the viewer: no spawn attempted
    finally:
        server.send_signal(signal.SIGINT)
        try:
            assert server.wait(timeout=30) == 0
        finally:
            if server.poll() is None:
                server.kill()


def test_viewer_colours_include_the_extra_robot_of_the_remainder():
    from mrslam.cli import _config_robots
    from mrslam.config import config_from_dict

    cfg = config_from_dict({"protocol": {"remainder": "extra_robot"}})
    assert _config_robots(cfg) == list(range(1, len(cfg.protocol.maps_per_robot) + 2))
    assert _config_robots(config_from_dict({})) == list(range(1, 7))


def _never_serve(monkeypatch):
    """Without the port checks these tests would replay and then serve forever: fail instead."""
    import mrslam.cli as cli

    def refuse(*args, **kwargs):
        raise AssertionError("the replay ran and started serving")

    monkeypatch.setattr(cli, "_serve_forever", refuse)


@pytest.mark.parametrize("busy", ["--grpc-port", "--web-port"])
def test_serve_on_a_busy_port_is_one_line_before_the_replay(busy, capsys, monkeypatch):
    import socket

    _never_serve(monkeypatch)

    with socket.socket() as taken:
        taken.bind(("0.0.0.0", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        other = _free_port()
        ports = {"--grpc-port": other, "--web-port": other + 1 if other < 65535 else other - 1}
        ports[busy] = port
        argv = ["replay", "--serve", "--steps", "1", "--quiet"]
        for opt, p in ports.items():
            argv += [opt, str(p)]
        assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert f"{busy} {port}" in lines[0] and "solver" not in lines[0], lines[0]


def test_serve_with_one_port_for_both_is_refused(capsys, monkeypatch):
    _never_serve(monkeypatch)
    port = _free_port()
    assert main(["replay", "--serve", "--steps", "1", "--quiet", "--grpc-port", str(port), "--web-port", str(port)]) == 2
    assert "give two ports" in capsys.readouterr().err


@pytest.mark.parametrize("grpc, web, needle", [(9089, 9090, "which is --web-port"), (65535, 9090, "beyond 65535")])
def test_serve_and_spawn_need_a_third_port(grpc, web, needle, capsys, monkeypatch):
    _never_serve(monkeypatch)
    argv = ["replay", "--serve", "--viewer", "spawn", "--steps", "1", "--quiet", "--grpc-port", str(grpc), "--web-port", str(web)]
    if any(__import__("mrslam.viz.spawn", fromlist=["x"]).port_in_use(p) for p in (grpc, web)):
        pytest.skip("a port this test names is taken on this machine")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "--grpc-port + 1" in err and needle in err, err


def test_a_viewer_error_keeps_its_traceback_under_debug(monkeypatch, capsys):
    from mrslam import viz

    def refuse(**kwargs):
        raise RuntimeError("Failed to create server: Address already in use")

    monkeypatch.setattr(viz, "open_recording", refuse)
    assert main(["--debug", "replay", "--save", "/dev/null", "--steps", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "RuntimeError: Failed to create server: Address already in use" in err and "_ViewerError: cannot open" in err, err


def test_a_viewer_that_cannot_open_is_not_called_a_solver_failure(monkeypatch, capsys):
    from mrslam import viz

    def refuse(**kwargs):
        raise RuntimeError("Failed to create server: Address already in use")

    monkeypatch.setattr(viz, "open_recording", refuse)
    grpc, web = free_ports(2)
    assert main(["replay", "--serve", "--steps", "1", "--quiet", "--grpc-port", str(grpc), "--web-port", str(web)]) == 2
    err = capsys.readouterr().err.strip()
    assert "cannot open the viewer: Failed to create server" in err and "solver" not in err, err


def test_empty_connect_is_refused(capsys):
    assert main(["replay", "--connect", "", "--quiet"]) == 2
    assert "--connect: an empty URL" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", [["replay", "--viewer", "none"], ["region", "--center", "r1:0", "--hops", "1"]])
def test_json_and_save_on_one_file_are_refused_before_the_replay(tmp_path, cmd, capsys):
    out = tmp_path / "out"
    assert main([*cmd, "--json", str(out), "--save", str(out)]) == 2
    assert "are the same file" in capsys.readouterr().err
    assert not out.exists()


def test_an_output_that_is_the_config_file_is_refused(tmp_path, capsys):
    cfg = tmp_path / "my.toml"
    text = '[data]\nsource = "synthetic"\n[protocol]\nmaps_per_robot = []\n'
    cfg.write_text(text)
    for opt in ("--json", "--save"):
        assert main(["replay", str(cfg), "--viewer", "none", opt, str(cfg)]) == 2
        assert "is the config file" in capsys.readouterr().err
    assert cfg.read_text() == text


def test_an_output_that_is_the_data_file_is_refused(tmp_path, capsys):
    import gtsam

    data = tmp_path / "vp.txt"
    data.write_bytes(Path(gtsam.findExampleDataFile("victoria_park.txt")).read_bytes())
    (tmp_path / "vp.toml").write_text('[data]\npath = "vp.txt"\n')
    assert main(["replay", str(tmp_path / "vp.toml"), "--viewer", "none", "--steps", "1", "--json", str(data)]) == 2
    assert "is the data file" in capsys.readouterr().err
    assert data.read_bytes() == Path(gtsam.findExampleDataFile("victoria_park.txt")).read_bytes()


@pytest.mark.parametrize("config_name, opt", [(None, "json"), ("victoria_park", "g2o"), ("synthetic", "save")])
def test_an_output_that_is_a_file_read_but_not_named_is_refused(config_name, opt):
    # a user's report: --json onto gtsam's bundled victoria_park.txt, or onto a built-in config
    # file, replaced it (only files named on the command line were protected). Checked on the
    # check itself: through main() a failure would overwrite the installed files.
    import gtsam

    from mrslam import cli
    from mrslam.config import default_config_path

    config = default_config(config_name or "victoria_park")
    built_in = str(default_config_path(config_name or "victoria_park"))
    bundled = gtsam.findExampleDataFile("victoria_park.txt")
    targets = [built_in] + ([bundled] if config.data.source == "victoria_park" else [])
    for target, what in zip(targets, ("the built-in config file", "gtsam's bundled data file")):
        args = SimpleNamespace(config=config_name, **{o: target if o == opt else None for o in ("json", "save", "g2o")})
        with pytest.raises(MrslamError, match=f"--{opt} .* is {re.escape(what)} .*; it would be overwritten"):
            cli._check_writable(args, config)
    cli._check_writable(SimpleNamespace(config=config_name, json=None, save=None, g2o=None), config)


_SHORT_RUNS = [
    ["replay", "synthetic", "--steps", "2", "--viewer", "none"],
    ["replay", "synthetic", "--steps", "2", "--viewer", "none", "--json", "-", "--quiet"],
    ["region", "synthetic", "--steps", "3", "--center", "r1:0", "--hops", "1"],
]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("cmd", _SHORT_RUNS, ids=["tables", "json", "region"])
def test_a_full_standard_output_is_one_line_and_exit_2(tmp_path, cmd):
    # a user's report: "> /dev/full" gave a rich traceback (exit 1); README promises one line
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "mrslam", *cmd], cwd=tmp_path, env=_ENV, stdout=full,
                              stderr=subprocess.PIPE, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines()[-1:] == [
        "mrslam: error: cannot write to standard output: [Errno 28] No space left on device"], proc.stderr
    assert "Traceback" not in proc.stderr and "Exception ignored" not in proc.stderr


@pytest.mark.parametrize("cmd", _SHORT_RUNS, ids=["tables", "json", "region"])
def test_a_reader_that_went_away_stops_the_command_quietly(tmp_path, cmd):
    # "| head": the read end is closed before the command writes anything, so its first write fails
    proc = subprocess.Popen([sys.executable, "-m", "mrslam", *cmd], cwd=tmp_path, env=_ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=600) == 141, err
    assert "Traceback" not in err and "Exception ignored" not in err and "error" not in err, err


@pytest.mark.parametrize("cmd", [["replay", "synthetic", "--steps", "10", "--viewer", "none", "--json", "-"],
                                 ["replay", "synthetic", "--steps", "2", "--viewer", "none", "--save", "x.rrd"]],
                         ids=["progress bar", "notes"])
def test_a_reader_of_stderr_that_went_away_silences_it_and_the_run_goes_on(tmp_path, cmd):
    # review: rich's own handler pointed stdout at /dev/null and exited 1 (the --verify code)
    # when the progress bar or a note met a closed stderr: the JSON on stdout was lost
    env = {**_ENV, "FORCE_COLOR": "1"}  # a progress bar, as on a terminal
    with open(tmp_path / "out.json", "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "mrslam", *cmd], cwd=tmp_path, env=env, stdout=out,
                                stderr=subprocess.PIPE, stdin=subprocess.DEVNULL)
        assert proc.stderr is not None
        proc.stderr.close()
        assert proc.wait(timeout=600) == 0
    if "--json" in cmd:
        assert json.loads((tmp_path / "out.json").read_text())["summary"]["maps"] > 0
    else:
        assert (tmp_path / "x.rrd").stat().st_size > 0


def test_devices_are_not_the_same_file(capsys):
    assert main(["replay", "synthetic", "--steps", "1", "--quiet", "--viewer", "none",
                 "--json", "/dev/null", "--save", "/dev/null"]) == 0


def test_an_output_in_a_symlink_loop_is_one_line(tmp_path, capsys):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    assert main(["replay", "--viewer", "none", "--json", str(loop)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "cannot write --json" in err and "solver" not in err, err


def test_the_no_display_note_names_the_save_target(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    target = tmp_path / "vp.rrd"
    assert main(["replay", "synthetic", "--steps", "1", "--quiet", "--viewer", "spawn", "--save", str(target)]) == 0
    err = capsys.readouterr().err
    assert f"recording to {target} only" in err and ".partial" not in err, err
    assert target.exists()


def test_region_hops_and_radius_together_keep_the_nodes_within_both(tmp_path, capsys):
    from mrslam.config import default_config_path, load_config
    from mrslam.runner import replay

    out = tmp_path / "region.json"
    assert main(["region", "--center", "r1:0", "--hops", "1", "--radius", "40", "--steps", "4", "--json", str(out)]) == 0
    assert "within 1 hop and 40 m" in capsys.readouterr().out
    nodes = set(json.loads(out.read_text())["nodes"])
    manager = replay(load_config(default_config_path()), max_steps=4).manager
    by_hops = {str(k) for k in manager.regional_map("r1:0", hops=1, covariances=False).nodes}
    by_radius = {str(k) for k in manager.regional_map("r1:0", radius=40, covariances=False).nodes}
    assert nodes == by_hops & by_radius
    assert nodes < by_hops and nodes < by_radius  # both limits matter here


def test_region_cycle_basis_picks_the_constraints_as_the_api_does(tmp_path, capsys):
    # a user's report: the Python API's cycle_basis had no command-line option
    import numpy as np

    from mrslam.backend.solver import as_xyt
    from mrslam.manager import CYCLE_BASES
    from mrslam.runner import replay

    assert build_parser().subcommands["region"]._option_string_actions["--cycle-basis"].choices == list(CYCLE_BASES)
    manager = replay(default_config("synthetic"), max_steps=20).manager
    api = {b: manager.regional_map("r1:5", hops=2, cycle_basis=b, covariances=False) for b in CYCLE_BASES}
    for a, b in [("minimum", "fundamental"), ("minimum", "all"), ("fundamental", "all")]:  # here all three differ
        common = set(api[a].poses) & set(api[b].poses)
        assert max(np.abs(as_xyt(api[a].poses[k]) - as_xyt(api[b].poses[k])).max() for k in common) > 1e-3, (a, b)
    for basis in CYCLE_BASES:
        out = tmp_path / f"{basis}.json"
        assert main(["region", "synthetic", "--center", "r1:5", "--hops", "2", "--steps", "20",
                     "--cycle-basis", basis, "--json", str(out)]) == 0
        text = capsys.readouterr().out
        assert ("(minimum basis)" not in text) and (basis == "minimum" or f"({basis} basis)" in text), text
        data = json.loads(out.read_text())
        assert data["cycle_basis"] == basis and len(data["cycles"]) == len(api[basis].cycles), basis
        assert data["poses"].keys() == {str(k) for k in api[basis].poses}
        for k, pose in api[basis].poses.items():
            assert np.allclose(data["poses"][str(k)], as_xyt(pose), atol=1e-9), (basis, k)


def test_region_radius_zero_is_the_centres_node(capsys):
    assert main(["region", "--center", "r1:0", "--radius", "0", "--steps", "1", "--quiet"]) == 0
    assert main(["region", "--center", "r1:0", "--radius", "0", "--steps", "1"]) == 0
    # one of each, in the singular (it said "1 nodes")
    assert "1 node, 1 pose, " in capsys.readouterr().out


def test_region_center_of_a_robot_the_config_lacks_is_refused_before_the_replay(capsys, monkeypatch):
    import mrslam.cli as cli

    def no_replay(*args, **kwargs):
        raise AssertionError("replayed")

    monkeypatch.setattr(cli, "_replay_with_progress", no_replay)
    assert main(["region", "--center", "r9:1", "--quiet"]) == 2
    assert "no robot 9" in capsys.readouterr().err


@pytest.mark.parametrize(
    "center, name, digits",
    [("r1:" + "9" * 5000, "index", 5000), ("9" * 19 + ":0", "robot", 19)],
    ids=["5000-digit-index", "19-digit-robot"],
)
def test_region_center_with_a_huge_number_is_a_short_usage_error(center, name, digits, capsys, monkeypatch):
    # regression: "argument --center: Exceeds the limit (4300 digits) for integer string conversion: ...;
    # use sys.set_int_max_str_digits() to increase the limit", and 19 digits went on to the replay
    import mrslam.cli as cli

    def no_replay(*args, **kwargs):
        raise AssertionError("replayed")

    monkeypatch.setattr(cli, "_replay_with_progress", no_replay)
    assert main(["region", "--center", center, "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and len(err) < 300, err
    assert err.startswith("mrslam region: error: argument --center: not a map key: "), err
    assert f"(its {name} has {digits} digits; a robot or index number has at most 18" in err, err

def test_region_center_beyond_steps_says_so(capsys, monkeypatch):
    import mrslam.cli as cli

    monkeypatch.setattr(cli, "_replay_config", _no_replay)  # the config's counts tell: refused before replaying
    assert main(["region", "--center", "r1:5", "--steps", "2", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--center r1:5: not submitted in the first 2 protocol steps (--steps)" in err, err
    assert "robot 1 submits r1:0..r1:1 ([protocol] maps_per_robot gives it 21)" in err, err


def _no_replay(*args, **kwargs):
    raise AssertionError("replayed")


def test_region_center_the_replay_never_submitted_names_the_option(capsys, monkeypatch, tmp_path):
    import mrslam.cli as cli

    # Victoria Park's counts fix robot 1's maps: refused before the replay (it was after, 1.8 s later)
    with monkeypatch.context() as m:
        m.setattr(cli, "_replay_config", _no_replay)
        assert main(["region", "--center", "r1:500", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--center r1:500: not submitted in the replay; robot 1 submits r1:0..r1:20" in err, err
    # with the remainder dealt to the last robot, its count is known only after the replay
    last = tmp_path / "last.toml"
    last.write_text('[protocol]\nmaps_per_robot = [10, 10]\nremainder = "last_robot"\n')
    assert main(["region", str(last), "--center", "r2:12", "--steps", "13", "--quiet"]) == 0  # 10 + 89 maps
    with monkeypatch.context() as m:
        m.setattr(cli, "_replay_config", _no_replay)
        assert main(["region", str(last), "--center", "r1:10", "--quiet"]) == 2
    assert "robot 1 submits r1:0..r1:9 ([protocol] maps_per_robot gives it 10)" in capsys.readouterr().err
    # a synthetic park's counts come from its runs: known after the replay
    assert main(["region", "synthetic", "--center", "r1:500", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--center r1:500: not submitted in the replay; robot 1 submitted r1:0..r1:19" in err, err


def test_a_verify_mismatch_makes_the_exit_code_1(monkeypatch, capsys):
    # mutant (a mutation run): the exit code ignored mismatches; every test had none
    import mrslam.runner as runner

    monkeypatch.setattr(runner, "verify_basis", lambda manager, rel_tol=1e-11: (False, False))
    assert main(["replay", "synthetic", "--viewer", "none", "--verify", "--steps", "1", "--quiet"]) == 1
    assert "basis mismatches against the batch algorithm" in capsys.readouterr().err


def test_the_progress_total_counts_only_the_steps_asked_for():
    from mrslam.cli import _expected_submissions
    from mrslam.config import default_config

    assert _expected_submissions(default_config(), None) == 99
    assert _expected_submissions(default_config(), 2) == 12  # six robots, two steps (the mutant said 99)
    assert _expected_submissions(default_config("synthetic"), 2) is None  # [] counts: as many as the runs give
    assert _expected_submissions(default_config(), 2, built=99) == 12  # Victoria Park builds maps it drops
    one_robot = default_config(overrides={"protocol.maps_per_robot": []})  # every map to robot 1
    assert _expected_submissions(one_robot, None) is None and _expected_submissions(one_robot, None, built=99) == 99
    assert _expected_submissions(one_robot, 5, built=99) == 5
    from mrslam.protocol import load_stream

    stream = load_stream(one_robot, max_steps=5)
    assert len(stream.order) == 5


def test_the_submitting_bar_takes_its_total_from_the_maps_built(monkeypatch):
    # review: the test below checks the rule only; this one checks that the bar is given it
    import rich.progress

    from mrslam import cli

    totals: list = []
    update = rich.progress.Progress.update

    def spy(self, task_id, **kwargs):
        if "total" in kwargs:
            totals.append((self._tasks[task_id].description, kwargs["total"]))
        return update(self, task_id, **kwargs)

    def fake_replay(config, *, verify, max_steps, on_step, progress, on_start=None):
        progress(7, 7)  # seven local maps built
        return SimpleNamespace(steps=[])

    monkeypatch.setattr(rich.progress.Progress, "update", spy)
    monkeypatch.setattr(cli, "_run_replay", fake_replay)
    cli._replay_with_progress(cli._Out(quiet=True), default_config("synthetic"), None, steps=None, verify=False)
    assert ("submitting", 7) in totals, totals  # was None (shown as "n/?") until the end
    totals.clear()  # Victoria Park's protocol says 99 up front: the maps built (7 here) are not its total
    cli._replay_with_progress(cli._Out(quiet=True), default_config(), None, steps=None, verify=False)
    assert ("local maps", 7) in totals and ("submitting", 7) not in totals, totals


def test_the_synthetic_progress_total_is_the_maps_built():
    # a user's report: the synthetic bar read "405/?" to the end; the total is known once the
    # local maps are built, because the synthetic park builds only the maps it submits
    from mrslam.cli import _expected_submissions
    from mrslam.protocol import load_stream

    config = default_config("synthetic")
    for steps in (None, 2):
        seen: list[int] = []
        stream = load_stream(config, progress=lambda done, total: seen.append(total), max_steps=steps)
        submitted = sum(len(maps) for maps in stream.maps_by_robot.values())
        assert _expected_submissions(config, steps, built=seen[-1]) == submitted == len(stream.order)


def test_json_outputs_are_valid_json_even_with_non_finite_numbers(tmp_path):
    from mrslam.cli import _write_json

    _write_json(str(tmp_path / "x.json"), {"x": float("inf"), "y": [float("nan")]})
    assert json.loads((tmp_path / "x.json").read_text(), parse_constant=pytest.fail) == {"x": "inf", "y": ["nan"]}


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (writes fail: no space left)")
def test_a_failed_json_write_leaves_an_earlier_recording_as_it_was(tmp_path):
    # the recording was moved into place before --json was written: exit 2, earlier file gone
    keep = tmp_path / "keep.rrd"
    keep.write_text("earlier recording")
    proc = mrslam("replay", "synthetic", "--steps", "1", "--viewer", "none", "--quiet",
                  "--save", keep, "--json", "/dev/full", cwd=tmp_path)
    assert proc.returncode == 2 and "cannot write --json /dev/full" in proc.stderr, proc.stderr
    assert keep.read_text() == "earlier recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.rrd"]  # no staged file left


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (writes fail: no space left)")
def test_region_writes_no_json_when_its_recording_fails(tmp_path):
    proc = mrslam("region", "synthetic", "--steps", "2", "--center", "r1:1", "--quiet",
                  "--json", "region.json", "--save", "/dev/full", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert not (tmp_path / "region.json").exists() and not list(tmp_path.iterdir())


def test_a_json_write_that_fails_halfway_leaves_the_earlier_json(tmp_path, monkeypatch):
    # --json was written straight over the target: a failure mid-write left it truncated
    from mrslam import cli

    out = tmp_path / "out.json"
    out.write_text('{"earlier": "result"}')
    original = Path.write_text

    def half_then_fail(self, text, *args, **kwargs):
        original(self, text[: len(text) // 2], *args, **kwargs)
        raise OSError(27, "File too large")

    monkeypatch.setattr(Path, "write_text", half_then_fail)
    monkeypatch.chdir(tmp_path)
    assert cli.main(["replay", "synthetic", "--steps", "1", "--viewer", "none", "--quiet", "--json", str(out)]) == 2
    monkeypatch.undo()
    assert out.read_text() == '{"earlier": "result"}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


@pytest.mark.parametrize("argv, prog", [
    (["replay", "--bogus"], "mrslam replay"),
    (["replay", "synthetic", "extra"], "mrslam replay"),
    (["region", "--center", "r1:1", "--x"], "mrslam region"),
    (["--bogus", "replay"], "mrslam"),
])
def test_a_stray_argument_points_at_the_help_of_where_it_was_given(argv, prog, capsys):
    # regression: `mrslam replay --bogus` said "mrslam: error: ... (see 'mrslam --help')", whose help has no options
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"{prog}: error: unrecognized arguments: {argv[-1] if prog != 'mrslam' else '--bogus'} " \
                  f"(see '{prog} --help')\n", err


def test_a_missing_data_file_names_the_config_and_the_setting(tmp_path):
    # it named the resolved file alone: "proj/data/nope.txt: cannot read data file: ..."
    (tmp_path / "proj").mkdir()
    (tmp_path / "proj" / "my.toml").write_text('[data]\npath = "data/nope.txt"\n')
    line = _one_line_error(mrslam("replay", "proj/my.toml", "--viewer", "none", "-q", cwd=tmp_path))
    where = Path(os.path.realpath(tmp_path)) / "proj" / "data" / "nope.txt"  # absolute: it survives a chdir
    assert line == (f"mrslam: error: proj/my.toml [data] path: {where}: cannot read data file: "
                    "No such file or directory"), line


def test_web_port_without_serve_is_refused(capsys):
    # it was accepted and ignored: no web viewer runs without --serve
    assert main(["replay", "--web-port", "9091", "--steps", "1", "--quiet"]) == 2
    assert capsys.readouterr().err == ("mrslam: error: --web-port 9091: only --serve runs a web viewer; add --serve, "
                                       "or leave it out\n")


def test_grpc_port_where_nothing_listens_on_it_is_refused(capsys):
    # a user's report: --grpc-port was taken and ignored without --serve or a spawned viewer,
    # where --web-port was refused
    assert main(["replay", "--viewer", "none", "--grpc-port", "35253", "--steps", "1", "--quiet"]) == 2
    assert capsys.readouterr().err == ("mrslam: error: --grpc-port 35253: only --serve or a spawned viewer listens "
                                       "on it (here --viewer none); leave it out\n")
    argv = ["replay", "--connect", "rerun+http://127.0.0.1:9/proxy", "--grpc-port", "35253", "--steps", "1", "-q"]
    assert main(argv) == 2  # auto does not spawn beside --connect
    assert "(here --viewer auto with --connect); leave it out" in capsys.readouterr().err


@pytest.mark.parametrize("option", ["--g2o", "--save"])
def test_dash_is_standard_output_for_json_only(tmp_path, monkeypatch, capsys, option):
    # a user's report: --g2o - and --save - wrote a file named "-" (--json - is stdout)
    monkeypatch.chdir(tmp_path)
    assert main(["replay", "synthetic", "--steps", "1", "--viewer", "none", "-q", option, "-"]) == 2
    assert capsys.readouterr().err == (f"mrslam: error: {option} -: only --json writes to standard output; "
                                       "give a file name (./- for a file named -)\n")
    if option == "--save":
        assert main(["region", "synthetic", "--center", "r1:1", "-q", "--save", "-"]) == 2
        assert "--save -: only --json" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    assert main(["replay", "synthetic", "--steps", "1", "--viewer", "none", "-q", option, "./-"]) == 0
    assert (tmp_path / "-").stat().st_size > 0


def test_set_overrides_a_setting_for_one_run(tmp_path):
    proc = mrslam("replay", "synthetic", "--set", "data.synthetic.robots=2", "--set", "protocol.maps_per_robot=[]",
                  "--steps", "2", "--viewer", "none", "--json", "out.json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "out.json").read_text())
    assert data["summary"]["robots"] == 2 and data["config"]["data"]["synthetic"]["robots"] == 2
    line = _one_line_error(mrslam("replay", "--set", "fusion.confdence=0.9", "-q", cwd=tmp_path), "--set")
    assert "[fusion]: unknown key 'confdence'; valid keys: " in line, line
    line = _one_line_error(mrslam("replay", "--set", "fusion", "-q", cwd=tmp_path))
    assert line == ("mrslam replay: error: argument --set: expected SECTION.KEY=VALUE, e.g. fusion.confidence=0.99 "
                    "(see 'mrslam replay --help')"), line


@pytest.mark.parametrize("argv", [["replay", "synthetic", "--steps", "2", "--viewer", "none"],
                                  ["region", "synthetic", "--center", "r1:1", "--steps", "2"]])
def test_json_dash_is_stdout_and_the_tables_go_to_stderr(argv, tmp_path):
    # "--json -" wrote a file named "-": no way to pipe the JSON on
    proc = mrslam(*argv, "--json", "-", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)  # stdout is the JSON alone
    assert data["config"]["name"] == "synthetic"
    assert ("summary" in data) == (argv[0] == "replay") and ("asked" in data) == (argv[0] == "region")
    assert "┘" in proc.stderr and not (tmp_path / "-").exists()  # the table, on stderr
    failed = mrslam("replay", "synthetic", "--set", "regional.hops=-1", "--json", "-", cwd=tmp_path)
    assert failed.returncode == 2 and failed.stdout == ""  # nothing half-written on stdout


# --- from a mutation run on this session's commits: each test kills a mutant the suite let live
# kills cli.py:60 dropping the graphs_qr row: its key then printed raw ("graphs qr") among the extra keys;
# test_summary_table_lists_every_reported_key checks only the keys that have a row
def test_every_summary_key_has_a_labelled_row():
    from mrslam.cli import SUMMARY_ROWS

    from mrslam.runner import replay

    summary = replay(default_config("synthetic"), max_steps=2, verify=True).summary
    assert set(summary) - {k for k, _ in SUMMARY_ROWS} == set()


def test_the_region_table_gives_standard_deviations_along_the_maps_axes():
    # the table's x, y are the map's; its sd x, sd y were gtsam's, along each pose's heading
    import numpy as np
    from rich.console import Console

    from mrslam.cli import regional_table
    from mrslam.reports import RegionalMap

    gtsam = pytest.importorskip("gtsam")
    north = gtsam.Pose2(1.0, 2.0, np.pi / 2)  # heading +y, 10 m loose along its own x
    region = RegionalMap("a", ("a",), {"a": north}, {}, (), {"a": np.diag([100.0, 1.0, 0.01])}, 0.0)
    console = Console(width=200, record=True)
    console.print(regional_table(region))
    text = console.export_text()
    (row,) = [ln for ln in text.splitlines() if ln.strip("│ ").startswith("a ")]
    assert [c.strip() for c in row.strip("│").split("│")][-3:] == ["1.000", "10.000", "0.100"]
    # they are the regional solve's, which holds the centre at its global estimate: say so
    assert "relative to the centre" in text
    bare = RegionalMap("a", ("a",), {"a": north}, {}, (), {}, 0.0)
    assert regional_table(bare).caption is None  # no standard deviations, nothing to explain
