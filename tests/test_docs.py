"""The documentation's relative links point at files that are in the repository.

Campaign evidence folders keep only some of the figures a campaign writes, so their summary.md
must link only those (docs/evidence/campaigns/*/summary.md)."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _markdown_files() -> list[Path]:
    skip = {"build", "dist", "fmus", "results", "reproduction", "campaigns_out"}
    out = []
    for p in ROOT.rglob("*.md"):
        parts = p.relative_to(ROOT).parts
        if any(s.startswith(".") or s in skip or "venv" in s or s.endswith(".egg-info") for s in parts[:-1]):
            continue
        out.append(p)
    return sorted(out)


def broken_links(path: Path) -> list[str]:
    """Relative link targets in one markdown file that do not exist (URLs and #anchors aside)."""
    bad = []
    for target in LINK.findall(path.read_text(encoding="utf-8")):
        if re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#"):
            continue
        if not (path.parent / target.split("#")[0]).exists():
            bad.append(target)
    return bad


def test_the_link_check_finds_a_missing_file(tmp_path):
    doc = tmp_path / "a.md"
    (tmp_path / "there.png").write_bytes(b"")
    doc.write_text("[x](there.png) [y](missing.png) [z](https://example.org/x.png) [w](#part)\n")
    assert broken_links(doc) == ["missing.png"]


def test_every_relative_link_in_the_docs_resolves():
    files = _markdown_files()
    assert ROOT / "README.md" in files and any("evidence" in str(p) for p in files)
    bad = {str(p.relative_to(ROOT)): b for p in files if (b := broken_links(p))}
    assert not bad, f"links to files that are not in the repository: {bad}"
