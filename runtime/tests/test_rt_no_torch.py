"""The runtime must work where torch and scikit-learn are absent: it never imports them."""
from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import sys
import gcf_rt, gcf_rt.cli, gcf_rt.online, gcf_rt.output, gcf_rt.plot
from gcf_rt import OnlinePredictor, Predictor, read_tracks_csv
predictor = Predictor(sys.argv[1])
result = predictor.predict_tracks(read_tracks_csv(sys.argv[2]))
assert len(result.prediction) > 0
online = OnlinePredictor(predictor)
online.update(0.0, ["a"], [[0.0, 0.0]])
heavy = sorted({"torch", "sklearn"} & set(sys.modules))
assert not heavy, f"gcf_rt imported {heavy}"
print("ok")
"""


def test_runtime_never_imports_torch_or_sklearn(model_path, sample_window_csv):
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(model_path), str(sample_window_csv)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"
