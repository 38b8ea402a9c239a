"""Every mistake on the command line is one line, with exit code 2 (argparse) or 1, never a traceback.

Each is answered before torch is imported (about 4 s), except a method's name, which needs the registry.
"""
import subprocess
import sys

import pytest

from tests.conftest import CLI_TELLING_TORCH, ROOT

BAD = [
    (["twin", "--experiments", "1", "--out", "{tmp}/t"], 2, "argument --experiments: expected an integer >= 2"),
    (["twin", "--experiments", "two", "--out", "{tmp}/t"], 2, "argument --experiments: expected an integer >= 2"),
    (["twin", "--seed", "-3", "--out", "{tmp}/t"], 2, "argument --seed"),
    (["twin", "--out", "{file}"], 1, "is a file"),
    (["record", "--emulate", "--rate-hz", "0", "--seconds", "1", "--out", "{tmp}/r.txt"], 2, "argument --rate-hz"),
    (["record", "--emulate", "--rate-hz", "5000", "--seconds", "1", "--out", "{tmp}/r.txt"], 2, "1 .. 2000 Hz"),
    (["record", "--emulate", "--seconds", "nan", "--out", "{tmp}/r.txt"], 2, "argument --seconds"),
    (["record", "--emulate", "--seconds", "-1", "--out", "{tmp}/r.txt"], 2, "argument --seconds"),
    (["record", "--emulate", "--seconds", "1", "--speed", "0", "--out", "{tmp}/r.txt"], 2, "argument --speed"),
    (["record", "--emulate", "--seconds", "1", "--baud", "x", "--out", "{tmp}/r.txt"], 2, "argument --baud"),
    (["record", "--emulate", "--seconds", "1", "--out", "{tmp}"], 1, "is a folder"),
    (["record", "--seconds", "1", "--out", "{tmp}/r.txt"], 2, "--port and --camera are required"),
    (["record", "--port", "socket://127.0.0.1:9", "--camera", "{video}", "--seconds", "1", "--out", "{tmp}/r.txt"],
     1, "socket://127.0.0.1:9"),
    (["record", "--port", "/dev/no_such_port", "--camera", "{video}", "--seconds", "1", "--out", "{tmp}/r.txt"],
     1, "/dev/no_such_port"),
    (["record", "--port", "loop://", "--camera", "7", "--seconds", "1", "--out", "{tmp}/r.txt"], 1, "camera 7"),
    (["record", "--port", "loop://", "--camera", "{tmp}/none.avi", "--seconds", "1", "--out", "{tmp}/r.txt"],
     1, "does not exist"),
    (["reproduce", "--only", "99"], 2, "no notebook matches"),
    (["reproduce", "--data", "/nonexistent", "--only", "99"], 2, "not a folder"),
    (["reproduce", "--trials", "0"], 2, "argument --trials"),
    (["bench", "--workers", "0"], 2, "argument --workers: expected an integer > 0, got '0'"),
    (["reproduce", "--workers", "2.5"], 2, "argument --workers: expected an integer > 0, got '2.5'"),
    (["sweep", "--data", "{tmp}", "--workers", "-1", "--out", "{tmp}/s.csv"], 2, "expected an integer > 0, got '-1'"),
    (["bench", "--data", "/nonexistent"], 2, "not a folder"),
    (["import", "berkeley", "{tmp}/none.csv", "{tmp}/none2.csv", "--out", "{tmp}/s"], 1, "none.csv"),
    (["import", "berkeley", "{file}", "--out", "{tmp}/s", "--sample-rate-hz", "-5"], 2, "argument --sample-rate-hz"),
    (["fit", "--data", "/nonexistent", "--method", "cl", "--out", "{tmp}/m"], 2, "not a folder"),
    (["fit", "--data", "{tmp}", "--method", "cl", "--out", "{tmp}/m"], 1, "expected a train/ folder"),
    (["fit", "--data", "{study}", "--method", "cl", "--out", "{tmp}"], 1, "already exists; pass --overwrite"),
    (["live", "--model", "{tmp}", "--emulate"], 1, "no model.json"),
    (["live", "--model", "{tmp}", "--emulate", "--out", "{file}"], 1, "already exists; pass --overwrite"),
    (["live", "--model", "{tmp}"], 2, "give --port URL or --emulate"),
    (["live", "--model", "{tmp}", "--port", "loop://", "--camera", "emulated"], 2, "--camera emulated needs --emulate"),
    (["live", "--model", "{tmp}", "--seconds", "inf", "--emulate"], 2, "argument --seconds"),
    (["live", "--model", "{tmp}", "--emulate", "--drift-gate", "adwin"], 2, "argument --drift-gate: invalid choice"),
    (["frobnicate"], 2, "invalid choice"),
]
#: The mistakes only the method registry (which imports torch) can tell.
NEED_REGISTRY = [
    (["fit", "--data", "{study}", "--method", "magic", "--out", "{tmp}/m"], 2,
     "argument --method: unknown method 'magic'"),
    (["bench", "--methods", "cl,magic"], 2, "argument --methods: unknown method 'magic'"),
]


@pytest.mark.parametrize("args, code, words", BAD + NEED_REGISTRY,
                         ids=[" ".join(a[:3]) for a, _, _ in BAD + NEED_REGISTRY])
def test_bad_arguments_are_one_line(tmp_path, small_study, args, code, words):
    video = tmp_path / "v.avi"
    from driftlib.emulator import render_video
    import numpy as np

    render_video(np.zeros(5), video)
    a_file = tmp_path / "a_file.txt"
    a_file.write_text("x\n")
    argv = [a.format(tmp=tmp_path, file=a_file, video=video, study=small_study) for a in args]
    result = subprocess.run([sys.executable, "-c", CLI_TELLING_TORCH, *argv], cwd=ROOT, capture_output=True,
                            text=True, timeout=60)
    assert "Traceback" not in result.stderr
    assert result.returncode == code, result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("emulated board")]
    assert len(lines) == 1 and words in lines[0], result.stderr
    assert result.stdout.strip() == ("torch imported" if (args, code, words) in NEED_REGISTRY else "no torch")
