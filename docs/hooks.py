"""mkdocs hooks: the pages that live outside ``docs/`` (the README as the overview, the
architecture and reliability notes, the notebooks) join the site from where they are, without
copies in the repository."""

from __future__ import annotations

from pathlib import Path

from mkdocs.plugins import event_priority
from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]
PAGES = ["README.md", "ARCHITECTURE.md", "RELIABILITY.md"] + [
    f"notebooks/{p.name}" for p in sorted((ROOT / "notebooks").glob("*.ipynb"))
]


@event_priority(100)  # before mkdocs-jupyter turns the notebooks into pages
def on_files(files, config):
    for path in PAGES:
        files.append(File(path, str(ROOT), config["site_dir"], config["use_directory_urls"]))
    return files


def on_page_markdown(markdown, page, config, files):
    # the README links into docs/ from the repository root; in the site both are at the root
    if page.file.src_uri == "README.md":
        markdown = markdown.replace("](docs/", "](")
    return markdown
