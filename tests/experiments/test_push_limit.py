"""The push-limit study (hinfwalk.experiments.push_limit): its search, its result object, its errors."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hinfwalk.experiments.push_limit import (
    PositionSignature,
    PushLimitResult,
    PushLimitRow,
    _largest,
    _sample_after,
    push_limit,
)


@settings(max_examples=60, deadline=None)
@given(st.floats(10.0, 40.0), st.sampled_from([0.25, 0.5, 1.0]))
def test_bisection_brackets_the_threshold(threshold, res):
    calls = []

    def survives(p):
        calls.append(p)
        return (p <= threshold), (None if p <= threshold else "fell")

    value, s_lo, capped, fall = _largest(survives, 10.0, 40.0, res)
    assert s_lo
    if threshold >= 40.0:
        assert capped and value == 40.0
    else:
        assert not capped and value <= threshold < value + res + 1e-12
        assert fall == "fell"
    assert len(calls) <= 2 + math.ceil(math.log2(30.0 / res)) + 1


def test_bisection_ends():
    assert _largest(lambda p: (False, "x"), 10.0, 40.0, 0.5) == (10.0, False, False, None)
    assert _largest(lambda p: (True, None), 10.0, 40.0, 0.5) == (40.0, True, True, None)


def test_samples_after_the_onset():
    # RABBIT's push starts 0.25 ms before a 1 ms sample
    assert _sample_after(0.84375, 1e-3, 1) == pytest.approx(0.844)
    assert _sample_after(0.84375, 1e-3, 3) == pytest.approx(0.846)
    assert _sample_after(0.844, 1e-3, 1) == pytest.approx(0.844)  # a sample at the onset is the first


def _result():
    rows = (
        PushLimitRow("HZD", "hzd", None, None, 31.25, True, False, "stance foot slipped"),
        PushLimitRow("SF", "hinf_state_feedback", None, None, 27.5, True, False, "stance foot slipped"),
        PushLimitRow("OF", "hinf_output_feedback", None, None, 23.0, True, False, "stance foot slipped"),
        PushLimitRow("OF told", "hinf_output_feedback", 1, 0.00025, 31.0, True, False, None),
        PushLimitRow("OF told", "hinf_output_feedback", 3, 0.00225, 28.5, True, False, "stance foot slipped"),
    )
    sig = (PositionSignature(1, 0.00025, 4.7e-6, 1e-3), PositionSignature(3, 0.00225, 3.8e-4, 1e-3))
    return PushLimitResult(rows, sig, 31.25, 0.84375, 0.01, 1e-3, 10, 0.25, {"gait": "rabbit"})


def test_result_round_trip_table_and_figure(tmp_path):
    res = _result()
    assert res.best_velocity_feedback() == 31.25  # the output feedback's own row is not a velocity feedback
    files = res.write(tmp_path)
    assert PushLimitResult.load(files["json"]) == res
    md = files["markdown"].read_text()
    assert "| HZD | - | 31.25 | 100% |" in md
    assert "sample 3 (2.25 ms after the onset) | 28.50 | 91% |" in md
    assert "| 1 | 0.25 | 4.70e-06 | 0.005 |" in md
    assert files["figure"].stat().st_size > 1000
    assert not list(tmp_path.glob(".*tmp"))


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"samples": (0,)}, "samples must be integers >= 1"),
        ({"bracket": (20.0, 10.0)}, "bracket must be"),
        ({"resolution": 0.0}, "resolution must be > 0"),
        ({"duration": 0.0}, "need duration > 0"),
        ({"steps": 0}, "steps must be an integer >= 1"),
        ({"longer": (0.005,)}, "longer push lengths must be in"),
    ],
)
def test_bad_input_names_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        push_limit(**kw)


@pytest.mark.slow
def test_a_coarse_study_orders_the_designs(tmp_path):
    """End to end at a coarse resolution: told the push at the first sample, the position-only design does at
    least as well as HZD; told it later, no better; the positions have hardly moved at the first sample."""
    res = push_limit(samples=(1, 5), longer=(0.1,), resolution=1.0, steps=4)
    by = {(r.controller, r.knows_from_sample): r.max_push for r in res.rows if r.duration is None}
    assert by[("hinf_output_feedback", 1)] >= by[("hzd", None)] - 1.0
    assert by[("hinf_output_feedback", 5)] <= by[("hinf_output_feedback", 1)]
    assert by[("hinf_output_feedback", None)] <= by[("hinf_output_feedback", 5)] + 1.0
    assert res.signature[0].max_position_change < 0.01 * res.signature[0].sigma_y
    assert res.signature[1].max_position_change > 10 * res.signature[0].max_position_change
    assert len([r for r in res.rows if r.duration == 0.1]) == 3


def test_rows_are_kept_and_a_rerun_resumes(tmp_path, monkeypatch):
    """Each finished row is written to the cache; a rerun reads it back instead of computing it."""
    import hinfwalk.experiments.push_limit as pl

    calls = []

    def fake_row(gait, ct, label, k, onset, duration, h, steps, lo, hi, res, longer=None):
        calls.append((ct, k, longer))
        value = {"hzd": 31.0, "hinf_state_feedback": 27.5, "hinf_output_feedback": 23.0}[ct] if k is None else 32 - k
        knows = None if k is None else k * h
        return PushLimitRow(label, ct, k, knows, value + 100 * duration, True, False, "slipped", longer)

    monkeypatch.setattr(pl, "_row_task", fake_row)
    monkeypatch.setattr(pl, "_signature", lambda *a: [PositionSignature(1, 2.5e-4, 5e-6, 1e-3)])
    first = push_limit(samples=(1, 3), longer=(0.1,), cache=pl.result_cache(tmp_path))
    assert len(calls) == 8 and len(list((tmp_path / "rows").rglob("*.json"))) == 8
    # the longer push is centred on the same instant as the study's
    assert sorted(c[2] for c in calls if c[2]) == [0.1, 0.1, 0.1]
    assert [r.duration for r in first.rows].count(0.1) == 3
    assert first.best_velocity_feedback() == pytest.approx(31.0 + 1.0)  # the 10 ms rows only
    lines = []
    again = push_limit(samples=(1, 3), longer=(0.1,), cache=pl.result_cache(tmp_path), progress=lines.append)
    assert len(calls) == 8 and again == first and all(line.endswith("reused") for line in lines)
    push_limit(samples=(1, 3), longer=(), resolution=0.5, cache=pl.result_cache(tmp_path))  # other arguments
    assert len(calls) == 13
    push_limit(samples=(1, 3), longer=(), cache=pl.result_cache(tmp_path, force=True))  # force: computed again
    assert len(calls) == 18
    assert "Longer pushes" in first.to_markdown() and "| 100 | 41.00 | slipped |" in first.to_markdown()
