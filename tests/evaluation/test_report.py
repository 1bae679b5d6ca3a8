"""The Results page generator: clear errors on run directories without results."""

from __future__ import annotations

import pytest

from vpp.evaluation.report import results_page


def test_a_directory_without_results_is_named_in_the_error(tmp_path):
    with pytest.raises(ValueError, match=r"summary\.json does not exist"):
        results_page(tmp_path, out=tmp_path / "results.md")
    (tmp_path / "summary.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"summary\.json is not valid JSON"):
        results_page(tmp_path, out=tmp_path / "results.md")
