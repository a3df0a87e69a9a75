"""The report package: tables, the self-contained page, and the Chromium check itself."""

from __future__ import annotations

import base64
import os
from pathlib import Path

import pytest

from chronoception.report.browser import check_page, find_chromium
from chronoception.report.html import _CHECK_SCRIPT, table_html


def _chromium() -> str:
    binary = find_chromium()
    if binary is None:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail("chromium is not installed but CI=true: .ci/run must install it")
        pytest.skip("chromium not installed (apt-get install chromium); required in CI")
    return binary


# 1 x 1 transparent PNG
_PNG = base64.b64decode(
    "iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAQAAAC1HAwCAAAAC0lEQVR42mNkYAAAAAYAAjCB0C8AAAAASUVORK5CYII="
)


def _page(body: str) -> str:
    return (
        f"<!DOCTYPE html><html><head><meta charset='utf-8'>{_CHECK_SCRIPT}</head><body>"
        f"{body}<pre id='page-check'>not run</pre></body></html>"
    ).replace("<pre id='page-check'>", '<pre id="page-check">')


def test_table_escapes_and_formats() -> None:
    out = table_html(
        [{"a": "<b>", "b": 0.12345, "c": float("nan"), "d": 3}],
        [("a", "A&"), ("b", "B"), ("c", "C"), ("d", "D")],
    )
    assert "&lt;b&gt;" in out and "A&amp;" in out
    assert "0.123" in out and "<td>-</td>" in out and "<td>3</td>" in out


def test_check_passes_on_a_good_page(tmp_path: Path) -> None:
    data = base64.b64encode(_PNG).decode()
    page = tmp_path / "good.html"
    page.write_text(_page(f"<img alt='a' src='data:image/png;base64,{data}'>"))
    check = check_page(page, _chromium())
    assert check == {"images": 1, "broken_images": [], "errors": [], "loaded": True}


def test_check_catches_broken_images_and_script_errors(tmp_path: Path) -> None:
    page = tmp_path / "bad.html"
    page.write_text(
        _page(
            "<img alt='missing' src='does-not-exist.png'>"
            "<img alt='garbage' src='data:image/png;base64,AAAA'>"
            "<script>undefinedFunction();</script>"
        )
    )
    check = check_page(page, _chromium())
    assert sorted(check["broken_images"]) == ["garbage", "missing"]
    assert len(check["errors"]) == 1 and "undefinedFunction" in check["errors"][0]
