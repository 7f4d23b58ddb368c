"""Tab. I and Tab. VII cost formulas against the paper's printed rows."""

import math

import pytest

from r900ssl.collect.cost import (
    CostRates,
    collection_cost,
    cost_table_markdown,
    gpu_cost,
    hours_per_successes,
)
from r900ssl.errors import ConfigError

RATES = CostRates()


def cents(x):
    """Round half up at the cent, as printed tables do (0.1 h * $0.06 must not become 0.005999...)."""
    return round(x + 1e-9, 2)


@pytest.mark.parametrize(
    "method, hours, policy, human, paper",
    [
        ("pi_4", 101.8, True, False, (6.11, 4.07, 0.0, 10.18)),
        ("pi_6", 5.3, True, False, (0.32, 0.21, 0.0, 0.53)),
        ("human", 3.8, False, True, (0.23, 0.0, 95.0, 95.23)),
    ],
)
def test_table_i_rows_reproduce_to_the_cent(method, hours, policy, human, paper):
    row = collection_cost(method, hours, RATES, policy_inference=policy, human_labour=human)
    assert (cents(row.hardware), cents(row.inference), cents(row.labour), cents(row.total)) == paper


def test_pi5_row_is_a_rounding_slip_in_the_paper():
    row = collection_cost("pi_5", 10.7, RATES, policy_inference=True)
    assert (cents(row.hardware), cents(row.inference), cents(row.total)) == (0.64, 0.43, 1.07)
    # The paper prints 0.64 / 0.42 / 1.08. Search every time that rounds to 10.7 h: none gives all
    # three (0.42 needs t < 10.625 h, 1.08 needs t >= 10.75 h), so the row is inconsistent in itself.
    paper = (0.64, 0.42, 1.08)
    consistent = []
    for i in range(1000):
        t = 10.65 + i * 1e-4
        r = collection_cost("pi_5", t, RATES, policy_inference=True)
        if (cents(r.hardware), cents(r.inference), cents(r.total)) == paper:
            consistent.append(t)
    assert consistent == []
    # Every printed value is within one cent of the formula.
    assert max(abs(a - b) for a, b in zip((0.64, 0.43, 1.07), paper)) <= 0.0100001


def test_random_actions_pay_hardware_only_and_rates_are_configurable():
    row = collection_cost("pi_1", 10.0, CostRates(hardware_usd_per_h=0.1), policy_inference=False)
    assert (row.hardware, row.inference, row.labour, row.total) == pytest.approx((1.0, 0.0, 0.0, 1.0))
    rates = CostRates.from_config({"labour_usd_per_h": 40})
    assert collection_cost("human", 2.0, rates, human_labour=True).labour == 80.0
    with pytest.raises(ConfigError, match="unknown cost rate 'labor_usd_per_h'; choices: .*labour_usd_per_h"):
        CostRates.from_config({"labor_usd_per_h": 40})
    with pytest.raises(ConfigError, match="cost.hardware_usd_per_h must be a non-negative number; found -1"):
        CostRates.from_config({"hardware_usd_per_h": -1})


def test_hours_per_100_successes_from_robot_seconds():
    # S4 of Tab. II: 100 successes in 6663 episodes; at 55 s an episode that is 101.8 h.
    assert hours_per_successes(6663 * 55.0, 100) == pytest.approx(101.79, abs=0.01)
    assert hours_per_successes(3600.0, 50) == pytest.approx(2.0)
    assert math.isinf(hours_per_successes(100.0, 0))


def test_table_vii_gpu_cost():
    assert gpu_cost(750) == 2250.0
    assert gpu_cost(750, RATES.gpu_usd_per_h) == 2250.0
    assert gpu_cost(0.2, 3.0) == pytest.approx(0.6)


def test_markdown_table_prints_rounded_rows():
    md = cost_table_markdown([collection_cost("pi_6", 5.3, RATES, policy_inference=True)])
    assert "| pi_6 | 5.3 | 0.32 | 0.21 | 0.00 | 0.53 |" in md
