"""The ``bob`` command: outputs, one-line errors and exit codes."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def bob(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "bob_opt.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd or ROOT, timeout=300)


def test_run_square_plan_only_writes_the_report_and_plots_only_when_asked(tmp_path):
    res = bob("run", ROOT / "tasks" / "square.toml", "--plan-only", "--out", tmp_path / "a")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [
        "events.jsonl", "executed.csv", "report.json", "trajectory.csv"]
    report = json.loads((tmp_path / "a" / "report.json").read_text())
    assert report["status"] == "planned" and report["executed"] is False
    res = bob("run", ROOT / "tasks" / "square.toml", "--plan-only", "--plots", "--out",
              tmp_path / "b")
    assert res.returncode == 0, res.stderr
    for name in ("squares.png", "joints.png", "scene.png", "report.json", "trajectory.csv"):
        assert (tmp_path / "b" / name).stat().st_size > 0
    assert not (tmp_path / "b" / "replay.html").exists()
    assert "plotting joints" in res.stderr


def test_plot_arm(tmp_path):
    out = tmp_path / "a.png"
    res = bob("plot", "arm", "--q", 0, 0.3, -0.2, 0.4, "--out", out)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, code, text", [
    (("plot", "arm", "--tool", "laser"), 2, "known tools"),
    (("run", "missing.toml"), 2, "not found"),
    (("run", "tasks/square.toml", "--plant", "-1"), 2, "--plant"),
    (("run", "tasks/square.toml", "--plant", "4", "--port", "/dev/null"), 2, "emulated arm's"),
    (("run", "tasks/square.toml", "--backlash", "0.3"), 2, "--plant SEED"),
    (("run", "tasks/square.toml", "--plant", "4", "--backlash", "-1"), 2, "--backlash"),
    (("bench", "robustness", "--plants", "1", "--backlash", "9"), 2, "--backlash"),
])
def test_errors_are_one_line(args, code, text):
    res = bob(*args)
    assert res.returncode == code
    assert text in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert "Traceback" not in res.stderr


def test_bad_timing_option(tmp_path):
    res = bob("run", ROOT / "tasks" / "square.toml", "--timing", "fast", "--plan-only", "--out", tmp_path)
    assert res.returncode == 2 and "--timing" in res.stderr and "Traceback" not in res.stderr


def test_unreachable_exit_code(tmp_path):
    bad = tmp_path / "far.toml"
    bad.write_text('kind = "square"\n[[squares]]\nplane = "xz"\ncentre = [0.7, 0, 0.2]\nside = 0.05\n')
    res = bob("run", bad, "--plan-only", "--out", tmp_path)
    assert res.returncode == 3
    errors = [line for line in res.stderr.splitlines() if line.startswith("bob: error")]
    assert len(errors) == 1 and "out of reach" in errors[0] and str(bad) in errors[0]
    assert "Traceback" not in res.stderr


def test_every_argument_of_every_command_has_help():
    import argparse

    from bob_opt import cli

    def missing(parser, path):
        out = []
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    out += missing(sub, f"{path} {name}")
            elif not isinstance(action, argparse._HelpAction) and not action.help:
                out.append(f"{path} {'/'.join(action.option_strings) or action.dest}")
        return out

    assert missing(cli.parser(), "bob") == []
