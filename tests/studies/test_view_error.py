"""jaxlm.studies.view_error: the per-pixel difference measures, by hand."""

from __future__ import annotations

import numpy as np

from jaxlm.studies import view_error as VE


def test_error_measures():
    a = np.array([[1.0, 1.0, 1.0], [0.0, 0.0, 0.0], [0.011, 0.01, 0.01]])
    b = np.array([[1.0, 1.0, 1.02], [0.0, 0.0, 0.0], [0.01, 0.01, 0.01]])
    np.testing.assert_allclose(VE.relative_difference(a, b), [0.02 / 1.02, 0.0, 0.1])
    np.testing.assert_allclose(VE.log_difference(a, b), [np.log2(2.02) - 1, 0.0, np.log2(1.011 / 1.01)])
    # By hand: Reinhard + sRGB put 1.0 and 1.02 both at level 188, 0.011 and 0.01 at 27 and 25.
    assert VE.level_difference(a, b, 1.0).tolist() == [0, 0, 2]
