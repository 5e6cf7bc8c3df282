"""The study page of a system for a documentation site: ``ndclf study CONFIG --docs DIR``.

:func:`write_docs_page` writes ``DIR/<system>/study.md`` (the study's table and comparisons, as
``table.md`` holds them, and every plot of the results folder, each with the command that
regenerates it) and copies the results folder's PNGs beside it, so that the page stands alone in
any Markdown site. The page is written whole, atomically (:mod:`ndclf.files`); a hand-written
page of the same system (``DIR/<system>/index.md`` on this project's site) links to it and is
never touched. Nothing in the page depends on the time or the machine: the same records give the
same page.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from ndclf.files import atomic_write, atomic_write_text

#: the plots the study itself writes (``ndclf.study.plots``), in page order, with what each shows
STUDY_PLOTS = {
    "curves_frames.png": "evaluation curves of every variant against env steps (IQM over seeds, "
                         "bootstrap 95% band)",
    "curves_episodes.png": "the same curves against training episodes",
    "curves_sim_seconds.png": "the same curves against seconds of simulated data",
    "comparisons_frames.png": "one panel per comparison (each shaped variant against its "
                              "baseline, and the declared pairs), against env steps",
    "comparisons_episodes.png": "the comparisons against training episodes",
    "comparisons_sim_seconds.png": "the comparisons against seconds of simulated data",
    "profile.png": "performance profiles of the final criterion metric (fraction of runs above "
                   "each level)",
}


def page_path(docs_dir, system: str) -> Path:
    """Where :func:`write_docs_page` writes the page of ``system``: ``<docs_dir>/<system>/study.md``."""
    return Path(docs_dir) / system / "study.md"


def docs_page(system: str, table: str, results_dir, command: str, criterion: str,
              shown_dir=None) -> str:
    """The Markdown of the page: title, the regenerating command, the table (``table``: the
    text of ``table.md``) and one section per PNG in ``results_dir`` (study plots first, in
    :data:`STUDY_PLOTS` order, then any other PNG there, by name). ``shown_dir``: how the page
    names the results folder (default ``results_dir`` as given)."""
    pngs = sorted(p.name for p in Path(results_dir).glob("*.png"))
    results_dir = Path(shown_dir if shown_dir is not None else results_dir)
    study = [n for n in STUDY_PLOTS if n in pngs]
    other = [n for n in pngs if n not in STUDY_PLOTS]
    lines = [f"<!-- written by `{command}`: regenerate it, do not edit -->", "",
             f"# {system}: study table and plots", "",
             "Regenerated from the records in "
             f"`{results_dir.as_posix()}/runs/`, without training, by", "",
             "```bash", command, "```", "",
             f"Criterion: {criterion}. The last column of each row is the command that runs "
             "(or continues) that row's seeds. The same table is "
             f"`{results_dir.as_posix()}/table.md`; the rows with every statistic are "
             f"`{results_dir.as_posix()}/summary.json`.", "",
             "## Table", "", table.rstrip(), ""]
    if study:
        lines += ["## Plots", "", f"Each written by the command above "
                  f"(`{results_dir.as_posix()}/<name>.png`).", ""]
        for name in study:
            lines += [f"### {name}", "", f"{STUDY_PLOTS[name][0].upper()}{STUDY_PLOTS[name][1:]}.",
                      "", f"![{system}: {STUDY_PLOTS[name]}]({name})", ""]
    if other:
        lines += ["## Other figures of the results folder", "",
                  "Written by other commands (the system's results page names each one's "
                  "command); copied here as they are.", ""]
        for name in other:
            lines += [f"### {name}", "", f"![{system}: {name}]({name})", ""]
    return "\n".join(lines).rstrip() + "\n"


def write_docs_page(docs_dir, system: str, table: str, results_dir, command: str,
                    criterion: str) -> Path:
    """Write ``<docs_dir>/<system>/study.md`` (:func:`docs_page`; ``command``: the command line
    that rewrites it, shown on the page) and copy every PNG of ``results_dir`` beside it (each
    atomically); returns the page's path."""
    page = page_path(docs_dir, system)
    page.parent.mkdir(parents=True, exist_ok=True)
    for png in sorted(Path(results_dir).glob("*.png")):
        target = page.parent / png.name
        if target.resolve() != png.resolve():
            atomic_write(target, lambda tmp, src=png: shutil.copyfile(src, tmp))
    text = docs_page(system, table, results_dir, command, criterion)
    atomic_write_text(page, text)
    return page
