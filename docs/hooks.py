"""mkdocs hook (mkdocs.yml `hooks:`): the results pages' figures come from results/<system>/.

`ndclf study CONFIG --docs docs/results` copies the PNGs of results/<system>/ beside the page it
writes; those copies are not committed (.gitignore), so that a figure lives in git once. On a
fresh clone this hook adds each results/<system>/*.png to the site at
results/<system>/<name>.png, where the pages link to it, unless docs/ already has that file.
"""

from __future__ import annotations

from pathlib import Path

from mkdocs.structure.files import File

ROOT = Path(__file__).resolve().parents[1]


def on_files(files, config):
    """Add the results folders' PNGs that docs/ lacks (mkdocs event)."""
    have = {f.src_uri for f in files}
    for png in sorted((ROOT / "results").glob("*/*.png")):
        uri = png.relative_to(ROOT).as_posix()
        if uri not in have:
            files.append(File(uri, src_dir=str(ROOT), dest_dir=config["site_dir"],
                              use_directory_urls=config["use_directory_urls"]))
    return files
