"""``ddmr-formation tune``: the tuning study on a one-point grid (the full grid takes minutes)."""

from __future__ import annotations

from pathlib import Path

from ddmr_formation_ros.jobs import tuning


def test_one_point_study_writes_the_table_and_the_figure(tmp_path: Path) -> None:
    grid = {"K": (30.0,), "kp": (2500.0,), "kd": (120.0,)}
    assert tuning.run(tmp_path, grid, show_progress=False) == 0
    (row,) = tuning.read_csv(tmp_path / "tuning.csv")
    assert (row["K"], row["kp"], row["kd"]) == (30.0, 2500.0, 120.0)
    assert row["undisturbed"] <= 4.5e-10  # the lockstep set meets the target ...
    assert row["delay_stable"] is False  # ... and has no delay margin
    # the estimator removes the shaking at equal or lower MSE
    assert row["torque_change_ekf"] < row["torque_change_raw"] / 20
    assert row["mse_ekf"] <= row["mse_raw"]
    png = (tmp_path / "tuning.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
