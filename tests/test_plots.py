"""Run-log format (save/load round trip, clear errors) and the PNG figures from a synthetic log."""

from __future__ import annotations

import numpy as np
import pytest

from mcc_drake.analysis import log_format, plots
from mcc_drake.analysis.log_format import LogFormatError, load_log, save_log, synthetic_log

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _assert_png(path) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > 5000


def test_save_load_round_trip(tmp_path):
    log = synthetic_log(limbs=("left_knee", "right_foot"), sheets={"left_knee": 36})
    path = save_log(tmp_path / "log.npz", log)
    assert not list(tmp_path.glob("*.tmp"))  # the temporary file was renamed
    back = load_log(path)
    assert log_format.limbs_of(back) == ["left_knee", "right_foot"]
    assert log_format.tactile_sheets_of(back) == ["left_knee"]
    np.testing.assert_array_equal(back["cop_left_knee"], log["cop_left_knee"])
    assert back["foot_support_W"].shape == (len(log["t"]), 2, 4, 2)
    # Readable with plain numpy, as documented.
    with np.load(path) as raw:
        assert raw["q"].shape == (len(log["t"]), 39)


def test_missing_key_is_named(tmp_path):
    log = synthetic_log()
    del log["region_planned_left_knee"]
    with pytest.raises(LogFormatError, match="region_planned_left_knee"):
        save_log(tmp_path / "log.npz", log)
    assert not list(tmp_path.iterdir())
    np.savez(tmp_path / "bad.npz", **{k: v for k, v in synthetic_log().items() if k != "com_true"})
    with pytest.raises(LogFormatError, match="com_true"):
        load_log(tmp_path / "bad.npz")


def test_wrong_shape_is_named():
    log = synthetic_log()
    log["q"] = log["q"][:, :30]
    with pytest.raises(LogFormatError, match="'q'.*39"):
        log_format.validate_log(log)


def test_every_plot_is_a_png(tmp_path):
    log = synthetic_log(limbs=("left_knee", "right_foot"))
    paths = plots.plot_all(log, tmp_path)
    assert {p.name for p in paths} == {
        "feet_zmp.png", "force_tracking.png", "base_pitch.png", "cop_left_knee.png"
    }  # fmt: skip
    for p in paths:
        _assert_png(p)


def test_push_intervals_from_log():
    log = synthetic_log(duration=2.0)
    [(t0, t1)] = plots.push_intervals(log)
    assert t0 == pytest.approx(0.8, abs=0.01) and t1 == pytest.approx(1.2, abs=0.01)


def test_plots_survive_nan_and_missing_limbs(tmp_path):
    log = synthetic_log(limbs=())
    log["feet_zmp"][:] = np.nan
    log["foot_active"][:] = False
    _assert_png(plots.plot_cop_vs_region(log, "left_knee", tmp_path / "cop.png", [(0.5, 1.0)]))
    _assert_png(plots.plot_force_tracking(log, tmp_path / "force.png"))
    _assert_png(plots.plot_feet_zmp(log, tmp_path / "zmp.png"))
    log = synthetic_log()
    log["cop_left_knee"][:] = np.nan
    log["region_left_knee"][:] = np.nan
    _assert_png(plots.plot_cop_vs_region(log, "left_knee", tmp_path / "cop_nan.png"))
    _assert_png(plots.plot_force_tracking(log, tmp_path / "force_nan.png"))
    _assert_png(plots.plot_base_pitch(log, tmp_path / "pitch.png"))


def test_plots_mark_the_motions_phases(tmp_path, monkeypatch):
    """Every time axis shades swing, lift-off, balancing and marks touch-downs by limb."""
    figures = []
    real_save = plots._save

    def keep(fig, path):
        figures.append([(ax.get_legend_handles_labels()[1], [t.get_text() for t in ax.texts])
                        for ax in fig.axes])
        return real_save(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    phases = [{"start_s": 0.0, "end_s": 0.3, "kind": "settling", "label": "settling"},
              {"start_s": 0.4, "end_s": 1.0, "kind": "swing", "label": "left_knee swing"},
              {"start_s": 1.0, "end_s": 1.0, "kind": "touch-down",
               "label": "left_knee touch-down"},
              {"start_s": 1.2, "end_s": 2.0, "kind": "balancing", "label": "final balancing"}]
    log = synthetic_log(duration=2.0, limbs=("left_knee", "right_foot"))
    plots.plot_all(log, tmp_path, phases=phases)
    assert len(figures) == 4
    for axes in figures:
        labels = set().union(*(set(lab) for lab, _ in axes))
        assert {"swing", "touch-down", "balancing", "settling"} <= labels, labels
        assert any(" left_knee" in texts for _, texts in axes)
