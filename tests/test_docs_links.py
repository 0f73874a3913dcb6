"""Every relative link and image of README.md and docs/*.md points at a file that exists and, for a
markdown target with ``#anchor``, at a heading it has (GitHub's rule: lower case, punctuation
dropped, spaces to hyphens, ``-1``, ``-2``... for repeated headings)."""
from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def anchors(path: Path) -> set[str]:
    """The anchors GitHub gives the headings of ``path`` (headings inside code blocks excluded)."""
    found, seen, in_code = set(), {}, False
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            in_code = not in_code
        match = None if in_code else re.match(r"^#{1,6} (.*)", line)
        if match:
            slug = re.sub(r"[^\w\- ]", "", match.group(1).strip().lower()).replace(" ", "-")
            n = seen.get(slug, 0)
            seen[slug] = n + 1
            found.add(slug if n == 0 else f"{slug}-{n}")
    return found


def broken_links(files: list[Path]) -> list[str]:
    bad = []
    for source in files:
        text = re.sub(r"```.*?```", "", source.read_text(), flags=re.S)
        for url in LINK.findall(text):
            if re.match(r"https?:|mailto:", url):
                continue
            path, _, anchor = url.partition("#")
            target = (source.parent / path).resolve() if path else source
            if not target.exists():
                bad.append(f"{source.relative_to(REPO)}: no file {url}")
            elif anchor and target.suffix == ".md" and anchor not in anchors(target):
                bad.append(f"{source.relative_to(REPO)}: no heading for {url}")
    return bad


def test_readme_and_docs_links_resolve():
    bad = broken_links([REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))])
    assert not bad, "\n".join(bad)


def test_a_missing_file_and_a_missing_heading_are_found(tmp_path, monkeypatch):
    monkeypatch.setattr(f"{__name__}.REPO", tmp_path)
    (tmp_path / "a.md").write_text("# Top heading\n\n[ok](#top-heading) [gone](b.md) [no](#nowhere)\n")
    assert broken_links([tmp_path / "a.md"]) == ["a.md: no file b.md", "a.md: no heading for #nowhere"]
