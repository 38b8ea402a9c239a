"""bench --json: every method's adaptive-task seconds beside the plain loop's, memory, live rate."""
import json
import subprocess
import sys

from tests.conftest import ROOT


def test_bench_json_times_each_method_against_the_plain_loop(small_study):
    result = subprocess.run([sys.executable, "-m", "driftlib", "bench", "--json", "--smoke", "--compare-plain",
                             "--data", str(small_study), "--methods", "tl,rezero,baseline,driftlib", "--trials", "2"],
                            cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    out = json.loads(result.stdout)
    assert set(out["methods"]) == {"tl", "rezero", "baseline", "driftlib"}
    tl = out["methods"]["tl"]
    assert tl["adaptive_tasks"] == 2 and tl["adaptive_task_max_s"] >= tl["adaptive_task_mean_s"] > 0
    for trained in (tl, out["methods"]["driftlib"]):  # the routed experts are timed against the plain loop too
        assert trained["plain_adaptive_task_s"] > 0 and trained["plain_over_fast"] > 0
    assert out["methods"]["baseline"]["adaptive_tasks"] == 0  # never trained again after the base
    assert "plain_adaptive_task_s" not in out["methods"]["rezero"]  # an input correction trains nothing
    assert out["full_grid_s"] > 0 and 50 < out["peak_rss_mb"] < 4096 and out["live_inference_khz"] > 1
    assert out["blas_kernels"] and out["cpu"]
    assert set(out["whole_network_step_ms"]) == {"lstm_forward_backward", "mlp_forward_backward", "adam_step",
                                                 "step", "step_with_replay", "compiled_step",
                                                 "compiled_step_with_replay", "compiled_step_untied",
                                                 "compiled_step_untied_with_replay"}
    assert out["kernel_load_s"] > 0
    assert "grid 8/8 runs" in result.stderr
