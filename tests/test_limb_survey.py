"""benchmarks/limb_survey.py reads where a rig's limbs leave its trunk."""

from __future__ import annotations

from pathlib import Path

import pytest

from conftest import load_benchmark
from usdrig.demo import write_demo_inputs


def test_the_demo_robot_has_two_legs_and_two_arms_on_either_side(tmp_path: Path) -> None:
    robot, _walk = write_demo_inputs(tmp_path)
    rows = load_benchmark("limb_survey").limb_rows(robot)
    legs = [r for r in rows if r["grounded"]]
    arms = [r for r in rows if not r["grounded"]]
    # one limb of each pair on each side of the mirror plane (SIDE_A 2, SIDE_B 4)
    assert sorted(r["side"] for r in legs) == [2, 4]
    assert sorted(r["side"] for r in arms) == [2, 4]
    assert all(r["model"] == robot.name for r in rows)
    # mirror twins measure alike (the demo robot is modelled symmetric)
    for pair in (legs, arms):
        a, b = pair
        for key in ("elongation", "length_pct", "facing_cos", "up_cos"):
            assert a[key] == pytest.approx(b[key], abs=0.011), (key, a, b)
        assert 0.0 < a["length_pct"] < 50.0
    # the thighs hang down from the hips; the shoulders are blocks across the
    # body's side, neither up nor forward
    assert all(r["up_cos"] > 0.9 and r["elongation"] > 2.0 for r in legs)
    assert all(r["up_cos"] < 0.5 and r["facing_cos"] < 0.5 for r in arms)
    assert [r["joints_below"] for r in rows] == [1, 1, 1, 1]
