"""``auv-mujoco report`` and ``check --report``: one self-contained HTML page, checked against the files it reads.

The page is parsed with the standard library's ``html.parser`` and compared with what the test reads itself:
metrics.json (``json``), the ``[checks]`` bounds of scenario.toml (``tomllib``) with the pass rule of
docs/run-directory.md (each bound is an upper limit on its metric, a run not ok or an undefined metric fails),
comparison.json, results.csv (``csv``), and the embedded PNG files (decoded with Pillow). Nothing expected here
is produced by the report's code. The runs are short (2 s of the paper scenario, 1 s per law of a comparison)
and drawn without figures in the default suite; the figures, ``check --report`` with them, and the page in
headless Chromium with the network off are the ``slow`` tests.
"""

from __future__ import annotations

import base64
import csv
import io
import json
import shutil
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import pytest

from auv_mujoco.apps import cli

CHECK_METRIC = {  # docs/run-directory.md "Metrics": the metric each [checks] bound limits
    "settle_time_s": "settle_time_s",
    "max_hull_distance_m": "max_hull_distance_m",
    "max_hull_distance_after_transient_m": "max_hull_distance_after_transient_m",
    "max_target_error_m": "max_target_error_m",
    "max_z1_norm": "max_z1_norm",
    "max_tau_norm_N": "tau_peak_N",
    "max_w_hat_dot_l2": "w_hat_dot_l2",
    "max_saturation_fraction": "thrust_saturation_fraction",
    "max_thrust_energy_J": "thrust_energy_J",
    "min_clearance_m": "min_clearance_m",
}
LOWER = {"min_clearance_m"}  # docs/run-directory.md "Checks": the one bound that is a lower limit (measured >= bound)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_FIGURE_PX = 600
"""A paper figure is FIGSIZE * DPI pixels: at least 6.5 in * 150 = 975 on each side; 600 leaves room and still
refuses a thumbnail or an empty placeholder."""
MIN_FIGURE_BYTES = 20_000
"""An empty 1200 x 1200 white PNG compresses to about 4 kB; a drawn figure measured 80-330 kB."""


class Page(HTMLParser):
    """Every element's tag and attributes, the rows of each table (cells with their attributes and text), the
    text of <title> and <style>, and the page's whole text."""

    def __init__(self, text: str) -> None:
        super().__init__(convert_charrefs=True)
        self.elements: list[tuple[str, dict[str, str | None]]] = []
        self.tables: list[tuple[dict, list[tuple[dict, list[tuple[dict, str]]]]]] = []
        self.title = self.style = ""
        self.text: list[str] = []
        self._in: list[str] = []
        self._cell: list[str] | None = None
        self.feed(text)
        self.close()

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.elements.append((tag, a))
        if tag not in ("img", "meta", "br"):
            self._in.append(tag)
        if tag == "table":
            self.tables.append((a, []))
        elif tag == "tr" and self.tables:
            self.tables[-1][1].append((a, []))
        elif tag in ("td", "th") and self.tables and self.tables[-1][1]:
            self._cell = []
            self.tables[-1][1][-1][1].append((a, ""))

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self.tables[-1][1]:
            row = self.tables[-1][1][-1][1]
            row[-1] = (row[-1][0], "".join(self._cell))
            self._cell = None
        if self._in and self._in[-1] == tag:
            self._in.pop()

    def handle_data(self, data):
        top = self._in[-1] if self._in else ""
        if top == "title":
            self.title += data
        elif top == "style":
            self.style += data
        else:
            self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)

    def table(self, kind: str) -> list[tuple[dict, list[tuple[dict, str]]]]:
        found = [rows for a, rows in self.tables if a.get("data-table") == kind]
        assert found, f"no table of kind {kind!r}"
        return [r for t in found for r in t]

    def cells(self, key: str) -> list[tuple[dict, str]]:
        """Every <td data-key=key>."""
        return [(a, t) for _, rows in self.tables for _, row in rows for a, t in row if a.get("data-key") == key]


def shown(v) -> str:
    """How the report is documented to show a value (docs/cli.md): 6 significant digits, null as n/a."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def passes(metrics: dict, name: str, bound: float) -> bool:
    value = metrics.get(CHECK_METRIC[name])
    if metrics["status"] != "ok" or value is None:
        return False
    return value >= bound if name in LOWER else value <= bound


def report(args: list[str], capsys) -> tuple[int, str, str]:
    code = cli.main(["report", *args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """2 s of the paper scenario (no recording)."""
    out = tmp_path_factory.mktemp("report") / "paper"
    assert cli.main(["run", "paper", "--duration", "2", "--no-rrd", "--quiet", "--out", str(out)]) == 0
    return out


@pytest.fixture
def edited(run_dir, tmp_path) -> Path:
    """A copy of the run directory (to edit)."""
    dest = tmp_path / "run"
    shutil.copytree(run_dir, dest)
    return dest


def _page(path: Path) -> Page:
    return Page(path.read_text(encoding="utf-8"))


def _add_checks(folder: Path, bounds: dict[str, float]) -> None:
    toml = folder / "scenario.toml"
    text = toml.read_text()
    assert "\n[checks]\n" in text
    extra = "".join(f"{k} = {v!r}\n" for k, v in bounds.items())
    toml.write_text(text.replace("\n[checks]\n", "\n[checks]\n" + extra))


# ---------------------------------------------------------------------------------------------- a run
def test_metrics_are_those_of_metrics_json(run_dir, tmp_path, capsys):
    out = tmp_path / "r.html"
    code, said, err = report([str(run_dir), "--out", str(out), "--no-figures"], capsys)
    assert code == 0, err
    assert str(out) in said
    page = _page(out)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    scalars = {k: v for k, v in metrics.items() if not isinstance(v, (dict, list))}
    assert len(scalars) > 30  # the paper run's summary (a smaller one would mean keys were dropped)
    for key, value in scalars.items():
        cells = [(a, t) for a, t in page.cells(key) if "data-value" in a]
        assert cells, f"metrics.json {key} is not in the report"
        for a, text in cells:
            assert json.loads(a["data-value"]) == value, key  # exactly the file's value
            assert text == shown(value), (key, text)
    for package, version in metrics["versions"].items():  # the versions table: package and version side by side
        assert any([c[1] for c in row] == [package, version] for _, row in page.table("versions"))
    # units: every metric row names its unit (documented in docs/run-directory.md)
    units = {row[1][1]: row[3][1] for _, row in page.table("metrics") if len(row) == 4}
    assert units["settle_time_s"] == "s" and units["max_hull_distance_m"] == "m"
    assert units["tau_peak_N"].startswith("N") and units["steps"] == "count"


def test_every_check_row_is_the_bound_against_the_metric(edited, tmp_path, capsys):
    metrics = json.loads((edited / "metrics.json").read_text())
    # bounds at the measured value (passes: <=) and just below it (fails), besides the paper's own four; the
    # lower limit just above the measured clearance (fails)
    _add_checks(edited, {"max_tau_norm_N": metrics["tau_peak_N"] * (1 - 1e-12),
                         "max_w_hat_dot_l2": metrics["w_hat_dot_l2"],
                         "min_clearance_m": metrics["min_clearance_m"] + 1e-9,
                         "max_thrust_energy_J": 1e9})  # no thrusters: undefined, so it fails
    out = tmp_path / "r.html"
    assert report([str(edited), "--out", str(out), "--no-figures"], capsys)[0] == 0
    bounds = tomllib.loads((edited / "scenario.toml").read_text())["checks"]
    assert len(bounds) == 8
    rows = {a["data-key"]: (a.get("class"), row) for a, row in _page(out).table("checks") if "data-key" in a}
    assert set(rows) == set(bounds)
    expected = {name: passes(metrics, name, b) for name, b in bounds.items()}
    assert expected["max_w_hat_dot_l2"] and not expected["max_tau_norm_N"]  # both sides of the boundary
    assert not expected["min_clearance_m"]
    assert not expected["max_z1_norm"]  # 2 s end before the 10-s transient: undefined
    for name, (cls, row) in rows.items():
        mark = "PASS" if expected[name] else "FAIL"
        assert cls == mark.lower(), name
        assert [t for _, t in row if t in ("PASS", "FAIL")] == [mark], name
        measured = [a for a, _ in row if a.get("data-key") == CHECK_METRIC[name]]
        assert measured and json.loads(measured[0]["data-value"]) == metrics.get(CHECK_METRIC[name])
    n_fail = sum(not p for p in expected.values())
    page = _page(out)
    assert f"{len(bounds) - n_fail} passed, {n_fail} failed" in "".join(page.text)
    assert page.title.endswith("FAIL")


def test_the_page_needs_no_network_and_escapes_the_files_text(edited, tmp_path, capsys):
    evil = '<script>alert("x")</script><img src="http://example.com/a.png"> & @import url(https://x)'
    toml = edited / "scenario.toml"
    text = toml.read_text()
    assert text.count("\ndescription = ") == 1
    start = text.index("\ndescription = ") + 1
    end = text.index("\n", start)
    toml.write_text(text[:start] + f"description = {json.dumps(evil)}" + text[end:])
    out = tmp_path / "r.html"
    assert report([str(edited), "--out", str(out), "--no-figures"], capsys)[0] == 0
    html = out.read_text()
    assert evil not in html and "<script" not in html.lower()
    assert "&lt;script&gt;" in html
    page = _page(out)
    assert evil in "".join(page.text)  # shown as text, whole
    _assert_self_contained(page)


def _assert_self_contained(page: Page) -> None:
    banned = {"script", "link", "iframe", "object", "embed", "base", "frame", "audio", "video", "source"}
    for tag, attrs in page.elements:
        assert tag not in banned, tag
        for name, value in attrs.items():
            if name in ("src", "href", "srcset", "action", "poster", "data", "background", "formaction"):
                v = (value or "").strip().lower()
                assert v.startswith(("data:image/png;base64,", "#")), (tag, name, v[:60])
            assert not (name == "style" and "url(" in (value or "")), tag
    assert "@import" not in page.style and "url(" not in page.style


def test_a_run_that_did_not_end_ok_says_so(edited, tmp_path, capsys):
    metrics = json.loads((edited / "metrics.json").read_text())
    metrics.update(status="interrupted", error="interrupted by SIGTERM at t = 1.234 s", simulated_s=1.234)
    (edited / "metrics.json").write_text(json.dumps(metrics))
    (edited / "INCOMPLETE").write_text("written by pid 4242 on host x; the writer was killed")
    out = tmp_path / "r.html"
    assert report([str(edited), "--out", str(out), "--no-figures"], capsys)[0] == 0
    page = _page(out)
    notes = [a for tag, a in page.elements if tag == "p" and a.get("class") == "note"]
    text = "".join(page.text)
    assert len(notes) >= 2
    assert "'interrupted', not ok: interrupted by SIGTERM at t = 1.234 s" in text
    assert "marked INCOMPLETE: written by pid 4242" in text
    rows = [a for a, _ in page.table("checks") if "data-key" in a]
    assert len(rows) == 4 and all(a.get("class") == "fail" for a in rows)  # a run not ok fails every bound


def test_a_staging_folder_says_so_and_its_writer_is_respected(run_dir, tmp_path, capsys):
    from auv_mujoco.sinks.run_dir import try_lock

    staged = tmp_path / "paper.incomplete-4242"  # what a writer that died leaves (docs/run-directory.md)
    shutil.copytree(run_dir, staged)
    out = tmp_path / "r.html"
    held = try_lock(tmp_path / ".paper.lock")  # a writer still at work holds the final folder's lock
    try:
        code, _, err = report([str(staged), "--out", str(out), "--no-figures"], capsys)
    finally:
        held.close()
    assert code == 2
    _one_line(err, str(staged), "another run is writing")
    assert report([str(staged), "--out", str(out), "--no-figures"], capsys)[0] == 0  # once it has gone
    assert "a staging folder that was never swapped into place" in "".join(_page(out).text)


def test_the_default_path_is_report_html_in_the_folder(edited, capsys):
    code, said, _ = report([str(edited), "--no-figures"], capsys)
    assert code == 0
    assert (edited / "report.html").is_file() and "report.html" in said
    assert not any(p.name.startswith(".report.html") for p in edited.iterdir())  # the temporary file is gone
    assert code == cli.main(["report", str(edited), "--no-figures", "--quiet"])  # an earlier report is replaced


def test_a_figure_that_cannot_be_drawn_is_a_note(edited, tmp_path, capsys, monkeypatch):
    from auv_mujoco.sinks import figures

    tiny = _png(40, 30)

    def fake(*args, **kw):  # a figure without matplotlib's cost: the file it was asked to write
        path = next(a for a in args if isinstance(a, (str, Path)))
        Path(path).write_bytes(tiny)
        return Path(path)

    def boom(*args, **kw):
        raise RuntimeError("no such luck")

    for name in ("figure_formation", "figure_learning", "figure_tau"):
        monkeypatch.setattr(figures, name, fake)
    monkeypatch.setattr(figures, "figure_z1", boom)
    out = tmp_path / "r.html"
    code, _, err = report([str(edited), "--out", str(out)], capsys)
    assert code == 0, err
    page = _page(out)
    assert _figures(page) == [tiny] * 3  # Figs. 3, 6 and 7
    assert "could not be drawn: RuntimeError: no such luck" in "".join(page.text)


def test_check_keeps_its_verdict_when_the_report_breaks(tmp_path, capsys, monkeypatch):
    from auv_mujoco.sinks import report_data

    def broken(*args, **kw):
        raise RuntimeError("a bug")

    monkeypatch.setattr(report_data, "gather", broken)
    out, page = tmp_path / "run", tmp_path / "page.html"
    code = cli.main(["check", "paper", "--duration", "0.2", "--no-rrd", "--quiet", "--out", str(out),
                     "--report", str(page)])
    captured = capsys.readouterr()
    metrics = json.loads((out / "metrics.json").read_text())
    bounds = tomllib.loads((out / "scenario.toml").read_text())["checks"]
    assert not all(passes(metrics, n, b) for n, b in bounds.items())  # 0.2 s: never settled
    assert code == 1  # the failed check's code, not the report's
    assert "FAIL" in captured.out
    _one_line(captured.err.replace("auv-mujoco: internal error", "auv-mujoco: error: internal error"),
              "--report", "RuntimeError: a bug")
    assert not page.exists()


# ---------------------------------------------------------------------------------------------- errors
def _one_line(err: str, *needles: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("auv-mujoco: error: ") and "Traceback" not in err
    for n in needles:
        assert n in lines[0], (n, lines[0])


def test_not_a_folder_of_a_run(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _, err = report([str(empty)], capsys)
    assert code == 2
    _one_line(err, str(empty), "not a run directory")
    code, _, err = report([str(tmp_path / "absent")], capsys)
    assert code == 2
    _one_line(err, str(tmp_path / "absent"), "no such folder")
    (tmp_path / "file.txt").write_text("x")
    code, _, err = report([str(tmp_path / "file.txt")], capsys)
    assert code == 2
    _one_line(err, "file.txt", "is a file")
    assert not list(empty.iterdir())


@pytest.mark.parametrize("damage", ["missing", "invalid", "folder", "binary", "bad-toml", "bad-npz", "not-a-number"])
def test_a_damaged_run_directory_is_one_line(edited, tmp_path, capsys, damage):
    target = {"missing": "metrics.json", "invalid": "metrics.json", "folder": "metrics.json",
              "binary": "metrics.json", "bad-toml": "scenario.toml", "bad-npz": "trajectory.npz",
              "not-a-number": "metrics.json"}[damage]
    p = edited / target
    metrics = json.loads((edited / "metrics.json").read_text())
    p.unlink()
    if damage == "invalid":
        p.write_text('{"status": "ok",')
    elif damage == "folder":
        p.mkdir()
    elif damage == "binary":
        p.write_bytes(b"\xff\xfe\x00garbage")
    elif damage == "bad-toml":
        p.write_text("name = [unclosed\n")
    elif damage == "bad-npz":
        p.write_bytes(b"PK\x03\x04 not really a zip")
    elif damage == "not-a-number":  # a checked metric that is text
        p.write_text(json.dumps({**metrics, "settle_time_s": "fast"}))
    out = tmp_path / "r.html"
    code, _, err = report([str(edited), "--out", str(out)], capsys)
    assert code == 2
    _one_line(err, str(p))
    assert not out.exists()


def test_an_unreadable_file_is_one_line(edited, tmp_path, capsys, monkeypatch):
    # a permission error as reading the file raises it (chmod 0 would not stop root, who runs CI's containers)
    real = Path.read_bytes

    def read_bytes(self):
        if self.name == "metrics.json":
            raise PermissionError(13, "Permission denied", str(self))
        return real(self)

    monkeypatch.setattr(Path, "read_bytes", read_bytes)
    code, _, err = report([str(edited), "--out", str(tmp_path / "r.html")], capsys)
    assert code == 2
    _one_line(err, str(edited / "metrics.json"), "cannot read: Permission denied")


def test_an_output_that_cannot_be_written(run_dir, tmp_path, capsys):
    folder = tmp_path / "a-folder"
    folder.mkdir()
    code, _, err = report([str(run_dir), "--out", str(folder), "--no-figures"], capsys)
    assert code == 2
    _one_line(err, str(folder), "is a folder")
    (tmp_path / "plain").write_text("x")
    under = tmp_path / "plain" / "r.html"
    code, _, err = report([str(run_dir), "--out", str(under), "--no-figures"], capsys)
    assert code == 2
    _one_line(err, "plain", "is a file, not a folder")
    own = run_dir / "metrics.json"
    before = own.read_bytes()
    code, _, err = report([str(run_dir), "--out", str(own), "--no-figures"], capsys)
    assert code == 2
    _one_line(err, str(own), "choose another file")
    assert own.read_bytes() == before
    code, _, err = report([str(run_dir), "--out", "", "--no-figures"], capsys)
    assert code == 2
    _one_line(err, "--out", "empty")


def test_a_folder_another_run_is_writing_is_refused(edited, capsys):
    from auv_mujoco.sinks.run_dir import try_lock

    held = try_lock(edited.parent / f".{edited.name}.lock")  # what a run writing this folder holds
    try:
        code, _, err = report([str(edited), "--no-figures"], capsys)
    finally:
        held.close()
    assert code == 2
    _one_line(err, str(edited), "another run is writing")
    assert not (edited / "report.html").exists()


def test_check_report_path_is_checked_before_the_run(tmp_path, capsys):
    folder = tmp_path / "a-folder"
    folder.mkdir()
    out = tmp_path / "run"
    code = cli.main(["check", "paper", "--duration", "0.1", "--no-rrd", "--quiet", "--out", str(out),
                     "--report", str(folder)])
    err = capsys.readouterr().err
    assert code == 2
    _one_line(err, "--report", str(folder), "is a folder")
    assert not out.exists()  # nothing simulated


def test_help_says_what_it_writes(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["report", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for words in ("DIR/report.html", "compare", "sweep", "PASS/FAIL", "without a network", "--out"):
        assert words in out, words


# ---------------------------------------------------------------------------------------------- compare, sweep
def test_a_compare_folder_has_every_laws_row(tmp_path, capsys):
    out = tmp_path / "cmp"
    laws = ["ndsc", "pndsc", "dsc-model"]
    assert cli.main(["compare", "paper", "--controllers", *laws, "--duration", "1", "--no-rrd", "--no-figures",
                     "--quiet", "--out", str(out)]) == 0
    capsys.readouterr()
    code, _, err = report([str(out), "--no-figures"], capsys)
    assert code == 0, err
    page = _page(out / "report.html")
    doc = json.loads((out / "comparison.json").read_text())
    rows = {a["data-key"]: row for a, row in page.table("laws") if "data-key" in a}
    assert list(rows) == laws  # every law, in the order run
    for law in laws:
        summary = doc["summaries"][law]
        values = {a["data-key"]: json.loads(a["data-value"]) for a, _ in rows[law] if "data-value" in a}
        for key in ("settle_time_s", "tau_peak_N", "max_target_error_m", "wall_time_s"):
            assert values[key] == summary[key], (law, key)
    ratios = {a["data-key"]: row for a, row in page.table("ratios") if "data-key" in a}
    assert set(ratios) == {"pndsc", "dsc-model"}  # every law but the reference (the first, ndsc)
    for law, row in ratios.items():
        values = {a["data-key"]: json.loads(a["data-value"]) for a, _ in row if "data-value" in a}
        assert values == {k: doc["ratios"][law][k] for k in doc["ratio_metrics"]}
    for law in laws:  # and each law's own run, with its metrics
        assert any(tag == "section" and a.get("id") == f"law-{law}" for tag, a in page.elements)
    _assert_self_contained(page)
    assert "every law ended ok" in "".join(page.text)
    # a comparison stopped before its last law ran (what Ctrl-C leaves): that law's row says so, and the page
    doc["laws"][2]["status"] = "not run"
    del doc["summaries"]["dsc-model"]
    (out / "comparison.json").write_text(json.dumps(doc))
    shutil.rmtree(out / "dsc-model")
    assert report([str(out), "--no-figures"], capsys)[0] == 0
    page = _page(out / "report.html")
    rows = {a["data-key"]: [t for _, t in row] for a, row in page.table("laws") if "data-key" in a}
    assert list(rows) == laws and rows["dsc-model"][:3] == ["dsc-model", "dsc-model", "not run"]
    text = "".join(page.text)
    assert "the comparison stopped before dsc-model ran" in text and "not every law ended ok" in text


def _png(width: int, height: int) -> bytes:
    import numpy as np
    from PIL import Image

    rng = np.random.default_rng(0)
    buf = io.BytesIO()
    Image.fromarray(rng.integers(0, 255, (height, width, 3), dtype=np.uint8)).save(buf, "PNG")
    return buf.getvalue()


def test_a_sweep_folder_has_its_table_text_and_figures(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "sweep.toml").write_text('[sweep]\nscenario = "paper"\n# <b>not bold</b>\n')
    rows = [["run_id", "seed", "status", "error", "settle_time_s"],
            *[[f"r{i:03d}", str(i), "ok" if i % 3 else "diverged", "" if i % 3 else "x < y", repr(i / 7)]
              for i in range(12)]]
    with (sweep / "results.csv").open("w", newline="") as f:
        csv.writer(f).writerows(rows)
    (sweep / "rows.jsonl").write_text("".join(json.dumps({"run_id": r[0]}) + "\n" for r in rows[1:]))
    (sweep / "summary.txt").write_text("settle_time_s by seed: <median> 1.2\n")
    png = _png(320, 200)
    (sweep / "summary.png").write_bytes(png)
    code, _, err = report([str(sweep)], capsys)
    assert code == 0, err
    page = _page(sweep / "report.html")
    table = {a["data-key"]: (a.get("class"), row) for a, row in page.table("results") if "data-key" in a}
    assert list(table) == [r[0] for r in rows[1:]]
    for r in rows[1:]:
        cls, cells = table[r[0]]
        assert cls == ("pass" if r[2] == "ok" else "fail")
        assert len(cells) == len(r)
        for (a, text), value in zip(cells, r, strict=True):
            if "." in value:  # a real number: 6 significant digits shown, the file's text kept
                assert a["data-value"] == value and text == f"{float(value):.6g}"
            else:
                assert text == value and "data-value" not in a
    counts = {a["data-key"]: [t for _, t in row] for a, row in page.table("status") if "data-key" in a}
    assert counts == {"diverged": ["diverged", "4"], "ok": ["ok", "8"]}
    imgs = [a["src"] for tag, a in page.elements if tag == "img"]
    assert [base64.b64decode(s.split(",", 1)[1]) for s in imgs] == [png]  # the sweep's figure, byte for byte
    text = "".join(page.text)
    assert "settle_time_s by seed: <median> 1.2" in text and "<b>not bold</b>" in text
    _assert_self_contained(page)


def test_an_unfinished_sweep_says_so(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    (sweep / "rows.jsonl").write_text('{"run_id": "a"}\n{"run_id": "b"}\n{"run_id": "c", "sta')
    code, _, err = report([str(sweep)], capsys)
    assert code == 0, err
    text = "".join(_page(sweep / "report.html").text)
    assert "no results.csv: the sweep has not finished (2 runs in rows.jsonl)" in text


# ---------------------------------------------------------------------------------------------- slow: figures
@pytest.fixture(scope="module")
def checked(tmp_path_factory) -> tuple[Path, Path, int]:
    """check paper (2 s) --report: (the run directory, the report, the exit code)."""
    base = tmp_path_factory.mktemp("checked")
    out, page = base / "run", base / "artifacts" / "paper.html"
    code = cli.main(["check", "paper", "--duration", "2", "--no-rrd", "--quiet", "--out", str(out),
                     "--report", str(page)])
    return out, page, code


def _figures(page: Page) -> list[bytes]:
    return [base64.b64decode(a["src"].split(",", 1)[1], validate=True) for tag, a in page.elements if tag == "img"]


@pytest.mark.slow
def test_check_report_keeps_the_verdict_and_draws_the_figures(checked):
    from PIL import Image

    out, path, code = checked
    metrics = json.loads((out / "metrics.json").read_text())
    bounds = tomllib.loads((out / "scenario.toml").read_text())["checks"]
    failed = [n for n, b in bounds.items() if not passes(metrics, n, b)]
    assert failed == ["max_z1_norm"]  # 2 s end before the 10-s transient
    assert code == 1  # a failed check, as without --report
    page = _page(path)
    figs = _figures(page)
    assert len(figs) == 4  # Figs. 3, 4, 6 (PNDSC's learning) and 7 of the paper, for the one law
    for data in figs:
        assert data.startswith(PNG_MAGIC) and len(data) > MIN_FIGURE_BYTES
        img = Image.open(io.BytesIO(data))
        img.verify()  # the whole stream decodes (CRCs included)
        assert min(img.size) >= MIN_FIGURE_PX, img.size
    for tag, a in page.elements:
        if tag == "img":
            w, h = Image.open(io.BytesIO(base64.b64decode(a["src"].split(",", 1)[1]))).size
            assert (a["width"], a["height"]) == (str(w), str(h))
    _assert_self_contained(page)


@pytest.mark.slow
def test_the_page_opens_offline_in_chromium(checked):
    from auv_mujoco.apps.screenshots import chromium_path, launch_browser

    if chromium_path() is None:
        pytest.fail("no Chromium on PATH: the report's browser test needs it (apt-get install chromium)")
    pytest.importorskip("playwright.sync_api", reason="playwright (the test extra) is not installed")
    _, path, _ = checked
    metrics = json.loads((path.parent.parent / "run" / "metrics.json").read_text())
    attempted: list[str] = []

    def route(r):
        url = r.request.url
        if url.startswith("file:"):
            r.continue_()
        else:  # the page must ask for nothing else: recorded and refused
            attempted.append(url)
            r.abort()

    with launch_browser() as browser:
        context = browser.new_context(offline=True, viewport={"width": 1300, "height": 900})
        try:
            context.route("**/*", route)
            page = context.new_page()
            failed: list[str] = []
            page.on("requestfailed", lambda req: failed.append(req.url))
            page.goto(path.as_uri(), wait_until="load")
            title = page.title()
            widths = page.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth])")
            checks = page.evaluate("Array.from(document.querySelectorAll('table[data-table=checks] tr[data-key]'))"
                                   ".map(r => [r.dataset.key, r.className, r.innerText])")
            settle = page.evaluate("document.querySelector('td[data-key=settle_time_s][data-value]').innerText")
            own, own_failed = list(attempted), list(failed)
            probe = "http://127.0.0.1:9/probe.png"  # the net is live: a request the page made would be seen
            page.evaluate(f"fetch({probe!r}).catch(() => 0)")
            page.wait_for_timeout(200)
        finally:
            context.close()
    assert own == [] and own_failed == []  # the page asked for nothing outside the file
    assert attempted == [probe]
    assert title == "auv-mujoco report: paper (pndsc): FAIL"
    assert len(widths) == 4 and all(done and w > 0 for done, w in widths), widths
    assert [k for k, _, _ in checks] == list(tomllib.loads((path.parent.parent / "run" / "scenario.toml")
                                                           .read_text())["checks"])
    for key, cls, text in checks:
        assert ("PASS" in text) == (cls == "pass")
    assert settle == shown(metrics["settle_time_s"])
