"""Decision D74: the six-task targets follow from its rule, checked against an independent
transcription of the rule (plain trigonometry, not the module's functions)."""

import math

import pytest

from terl import make_config
from terl.analysis.transfer_geometry import (
    check_six_targets,
    derive_six_targets,
    geometry_rows,
    hand,
    posture,
)
from terl.config import FOUR_TARGETS, SIX_TARGETS_SPEC, SIX_TARGETS_TRANSFER, ConfigError

L_S, L_E = 0.25, 0.35
SHOULDER, ELBOW = (math.radians(-100), math.radians(30)), (0.0, math.radians(160))


def reference_posture(x, y):
    """Positive-elbow inverse kinematics, in [0, 1] action units (docs/spec.md §1)."""
    e = math.acos((x * x + y * y - L_S**2 - L_E**2) / (2 * L_S * L_E))
    s = math.atan2(y, x) - math.atan2(L_E * math.sin(e), L_S + L_E * math.cos(e))
    return ((s - SHOULDER[0]) / (SHOULDER[1] - SHOULDER[0]), e / ELBOW[1])


def reference_hand(a):
    s = SHOULDER[0] + a[0] * (SHOULDER[1] - SHOULDER[0])
    e = a[1] * ELBOW[1]
    return (L_S * math.cos(s) + L_E * math.cos(s + e), L_S * math.sin(s) + L_E * math.sin(s + e))


def reference_targets():
    delta = math.dist(reference_posture(*FOUR_TARGETS["C"]), reference_posture(*FOUR_TARGETS["D"]))
    out = {}
    for source, xy, (plus, minus) in (
        ("A", FOUR_TARGETS["A"], "CE"),
        ("B", FOUR_TARGETS["D"], "DF"),
    ):
        p = reference_posture(*xy)
        out[source] = xy
        outward = math.atan2(p[1] - 0.5, p[0] - 0.5)
        for name, angle in ((plus, outward + math.pi / 3), (minus, outward - math.pi / 3)):
            q = (p[0] + delta * math.cos(angle), p[1] + delta * math.sin(angle))
            out[name] = tuple(round(v, 3) for v in reference_hand(q))
    return out


def test_the_committed_targets_are_the_rules_output():
    reference = reference_targets()
    assert derive_six_targets() == SIX_TARGETS_TRANSFER
    for name, xy in SIX_TARGETS_TRANSFER.items():
        assert xy == pytest.approx(reference[name], abs=1e-12), name


def test_posture_and_hand_are_inverse():
    for xy in SIX_TARGETS_TRANSFER.values():
        assert hand(posture(xy)) == pytest.approx(xy, abs=1e-12)
        assert posture(xy) == pytest.approx(reference_posture(*xy), abs=1e-12)


def test_the_derived_set_passes_and_the_text_set_fails_the_checks():
    assert check_six_targets(SIX_TARGETS_TRANSFER) == []
    failures = check_six_targets(SIX_TARGETS_SPEC)
    assert any(f.startswith("C is 0.157 from u0") for f in failures)
    assert any("F's nearest earlier posture is D" in f for f in failures)


def test_each_later_task_relates_to_its_source_as_the_similar_test():
    delta = math.dist(reference_posture(*FOUR_TARGETS["C"]), reference_posture(*FOUR_TARGETS["D"]))
    for row in geometry_rows(SIX_TARGETS_TRANSFER, tuple("ABCDEF")):
        assert row["to_source"] == pytest.approx(delta, abs=2e-3)  # targets rounded to 1 mm
        assert row["nearest_earlier"] == row["source"]
        assert row["to_untrained"] > 3.5 * row["to_source"]


def test_the_six_task_protocols_use_the_derived_set_and_the_text_set_by_name():
    for experiment in ("six-tasks", "interleaved"):
        assert make_config(experiment).targets == SIX_TARGETS_TRANSFER
        assert make_config(experiment, targets="six-spec").targets == SIX_TARGETS_SPEC
    with pytest.raises(ConfigError, match="--targets 'bogus' is not allowed: choose one of four"):
        make_config("six-tasks", targets="bogus")
