"""The plant's acceptance cases (analytic solutions, conservation laws), as `vfc sim-check` runs them."""

import pytest

from sim.check import CASES


@pytest.mark.parametrize("case", list(CASES))
def test_validation_case_meets_its_limits(case):
    verdicts = CASES[case]()
    assert verdicts
    failed = [f"{v.name}: {v.value:.3e} > {v.limit} {v.detail}" for v in verdicts if not v.passed]
    assert not failed, "; ".join(failed)
