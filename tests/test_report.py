"""The report package: tables, sections, the self-contained page, the ``report`` command and
the Chromium check itself."""

from __future__ import annotations

import base64
import os
from pathlib import Path
from typing import Any

import pytest

from chronoception.cli import main
from chronoception.report import Figure, Section, render_report, write_report
from chronoception.report.browser import check_page, find_chromium
from chronoception.report.figures import png_bytes, pyplot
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


def _results() -> dict[str, Any]:
    """A small results dict with only what the toy sections below read."""
    return {"config": {"seed": 0}, "toy": {"rows": [{"x": 1.0, "y": 2.5}], "title": "a <b>"}}


def _toy_section() -> Section:
    def draw(results: dict[str, Any]) -> bytes:
        fig, ax = pyplot().subplots(figsize=(2, 2))
        ax.plot([r["x"] for r in results["toy"]["rows"]], [r["y"] for r in results["toy"]["rows"]])
        return png_bytes(fig)

    return Section(
        "Toy",
        lambda r: table_html(r["toy"]["rows"], [("x", "x"), ("y", "y")]),
        Figure("toy", "A toy figure", lambda r: r["toy"]["title"], draw),
    )


def test_a_new_section_is_one_object(tmp_path: Path) -> None:
    """A section needs nothing but its own definition: heading, body, figure."""
    written = write_report(_results(), tmp_path, [_toy_section()])
    assert [p.name for p in written] == ["toy.png", "report.html"]
    page = (tmp_path / "report.html").read_text()
    assert "<h2>Toy</h2>" in page and "<td>2.500</td>" in page
    assert "a &lt;b&gt;" in page and 'id="fig-toy"' in page
    assert (tmp_path / "toy.png").read_bytes()[:4] == b"\x89PNG"
    # the same results, the same bytes
    again = render_report(_results(), [_toy_section()])
    assert again.figures["toy"] == (tmp_path / "toy.png").read_bytes()


def test_missing_field_is_one_clear_error() -> None:
    results = _results()
    del results["toy"]["rows"]
    with pytest.raises(ValueError, match=r"no field 'rows'.*figure 'toy'"):
        render_report(results, [_toy_section()])
    with pytest.raises(ValueError, match="no field 'psychometric'"):
        render_report({"config": {}})
    twice = _toy_section()
    with pytest.raises(ValueError, match="two report figures"):
        render_report(_results(), [twice, twice])


def _cli(args: list[str]) -> int:
    try:
        main(args)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


@pytest.mark.parametrize(
    ("content", "message"),
    [("{not json", "not JSON"), ("[1, 2]", "no 'config'"), ('{"config": {}}', "no field")],
)
def test_report_command_bad_input_one_line_exit_2(
    content: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "results.json"
    path.write_text(content)
    assert _cli(["report", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not (tmp_path / "out" / "report.html").exists()


def test_report_command_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "results.json").write_text('{"config": {}}')
    target = tmp_path / "file"
    target.write_text("x")
    assert _cli(["report", str(tmp_path / "results.json"), "--out", str(target)]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert _cli(["report", str(tmp_path / "missing.json")]) == 2
    assert "does not exist" in capsys.readouterr().err  # checked at parse time
