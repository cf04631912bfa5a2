"""The report pages in a real browser: headless chromium loads each page of a small case's
runs (reference and LAMMPS), a comparison and a study, and every picture on it decodes."""
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from deto_engines.apps.cli import main

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = shutil.which("chromium")
# written into the page once it has loaded: each picture's alt text and whether it decoded
PROBE = ('<script>window.addEventListener("load",function(){var r=[];'
         'for(var i=0;i<document.images.length;i++){var m=document.images[i];'
         'r.push(m.alt+"="+(m.complete&&m.naturalWidth>0?"ok":"broken"))}'
         'var p=document.createElement("pre");p.id="probe";p.textContent=r.join("|");'
         'document.body.appendChild(p)});</script>')

pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="chromium is not installed: apt-get install -y chromium (the "
    "README's test command installs it)")


def small_beam(tmp_path):
    """cases/simply_supported_beam.yaml at 30 x 10 particles, dumped every iteration."""
    data = yaml.safe_load((ROOT / "cases/simply_supported_beam.yaml").read_text())
    data["geometry"].update(nelx=30, nely=10)
    data["supports"][1]["select"]["nearest"] = [0.030, 0.0]
    data["simulations"][0]["loads"][0]["select"]["nearest"] = [0.015, 0.0078]
    data["output"] = {"dump_every": 1}
    path = tmp_path / "beam.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def browse(page, tmp_path):
    """(DOM text, {alt: ok|broken}) of `page` after chromium loaded it (the probe beside it,
    so that relative links resolve as in the page)."""
    probe = page.with_name(f"probe-{page.name}")
    probe.write_text(page.read_text().replace("</body>", PROBE + "</body>"))
    proc = subprocess.run([CHROMIUM, "--headless", "--disable-gpu", "--no-sandbox",
                           f"--user-data-dir={tmp_path / 'chromium'}",
                           "--virtual-time-budget=10000", "--dump-dom", probe.as_uri()],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "HOME": str(tmp_path)})
    probe.unlink()
    found = re.search(r'<pre id="probe">([^<]*)</pre>', proc.stdout)
    assert found, f"{page}: the page did not load: {proc.stderr[-2000:]}"
    images = dict(item.rsplit("=", 1) for item in found.group(1).split("|") if item)
    return proc.stdout, images


def links(page):
    """The page's relative links."""
    return [h for h in re.findall(r'href="([^"]+)"', page.read_text())
            if not h.startswith(("http", "data:", "#"))]


ENGINES = ("reference", "lammps", "yade", "liggghts")


@pytest.mark.slow
@pytest.mark.engine(*ENGINES)
def test_report_pages_load_in_a_browser_with_their_pictures(tmp_path):
    case = small_beam(tmp_path)
    for engine in ENGINES:
        assert main(["run", str(case), "--engine", engine, "--out", str(tmp_path / engine),
                     "--max-iter", "3", "--quiet"]) == 0
    assert main(["compare", str(case), "--engines", "reference,lammps", "--evaluate-only",
                 "--out", str(tmp_path / "compare")]) == 0
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"name": "fraction", "case": "beam.yaml",
                                     "engine": "reference", "parameter":
                                     "design.volume_fraction", "values": [0.5, 0.6]}))
    assert main(["study", str(study), "--out", str(tmp_path / "study"), "--max-iter", "2",
                 "--quiet"]) == 0
    for engine in ENGINES:
        dom, images = browse(tmp_path / engine / "report.html", tmp_path)
        assert f"simply-supported-beam on {engine}" in dom
        assert set(images) >= {"design", "0-1 design", "hydrostatic stress",
                               "evolution of the design", "convergence"}, images
        assert set(images.values()) == {"ok"}, images
    dom, images = browse(tmp_path / "compare" / "compare.html", tmp_path)
    assert "Cross-engine comparison: simply-supported-beam" in dom and "all engines agree" in dom
    assert set(images.values()) <= {"ok"}
    summary = tmp_path / "study" / "summary.html"
    dom, images = browse(summary, tmp_path)
    assert "Study fraction" in dom and images == {"designs": "ok", "convergence": "ok"}
    pages = links(summary)
    assert len(pages) == 2 and all((summary.parent / p).is_file() for p in pages)
    for p in pages:
        _, images = browse(summary.parent / p, tmp_path)
        assert images and set(images.values()) == {"ok"}, images
