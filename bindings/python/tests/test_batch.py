"""lgekf.track_files: batch tracking through the `lgekf` command line on the CMU C3D trials.

CMU data: data obtained from mocap.cs.cmu.edu, created with funding from NSF EIA-0196217.
"""

from pathlib import Path

import pytest

import lgekf

DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data"


def test_track_files_over_a_folder(tmp_path):
    rows = lgekf.track_files([DATA / "cmu_c3d"], model="builtin", out=tmp_path, jobs=2,
                             options=["--max-frames", "150"])
    assert [r["trial"] for r in rows] == ["01_01", "85_02"]
    for r in rows:
        assert r["status"] == "ok" and r["error"] is None
        assert r["tracked"] == 150 and r["markers_found"] == 41
        assert isinstance(r["residual_mean_mm"], float) and 1.0 < r["residual_mean_mm"] < 80.0
        assert isinstance(r["gate_rejected_samples"], int)
        assert isinstance(r["reinit_after_filter_error"], int)
        assert isinstance(r["reinit_auto"], int)
        assert (tmp_path / r["trial"] / "joint_angles.csv").is_file()
    assert rows[0]["frames"] == 2751 and rows[1]["frames"] == 810


def test_one_file_per_task_as_dask_would(tmp_path):
    one = lgekf.track_files(DATA / "cmu_c3d" / "85_02.c3d", out=tmp_path / "a", jobs=1,
                            options=["--max-frames", "60"])
    assert len(one) == 1 and one[0]["trial"] == "85_02" and one[0]["tracked"] == 60


def test_failed_trials_are_named(tmp_path):
    files = [DATA / "cmu_c3d" / "85_02.c3d", DATA / "c3d_samples_btk" / "others" / "Empty.c3d"]
    with pytest.raises(lgekf.TrialsFailed) as e:
        lgekf.track_files(files, out=tmp_path, options=["--max-frames", "30"])
    assert "1 of 2 trials failed" in str(e.value) and "Empty.c3d" in str(e.value)
    assert [r["status"] for r in e.value.rows] == ["ok", "failed"]
    # check=False returns the table instead.
    rows = lgekf.track_files(files, out=tmp_path, options=["--max-frames", "30"], check=False)
    assert rows[1]["error"].endswith("empty input: not a C3D file")


def test_command_errors_raise(tmp_path):
    with pytest.raises(RuntimeError, match="unknown built-in model"):
        lgekf.track_files(DATA / "cmu_c3d", model="builtin:nope", out=tmp_path)
    with pytest.raises(ValueError):
        lgekf.track_files([], out=tmp_path)
    with pytest.raises(ValueError, match="jobs"):
        lgekf.track_files(DATA / "cmu_c3d", out=tmp_path, jobs=0)


def test_binary_search_order(tmp_path, monkeypatch):
    fake = tmp_path / "lgekf"
    fake.write_text("#!/bin/sh\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("LGEKF_BIN", str(fake))
    assert lgekf.batch.find_binary() == str(fake)
    assert lgekf.batch.find_binary(lgekf.batch.__file__) != lgekf.batch.__file__  # not executable
    # A binary that fails before writing a table: RuntimeError with its exit status.
    with pytest.raises(RuntimeError, match="exit 3"):
        lgekf.track_files(DATA / "cmu_c3d", out=tmp_path / "o")
