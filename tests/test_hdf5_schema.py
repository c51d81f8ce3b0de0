"""docs/hdf5-schema.md, section "Derivs results files", against the files
the writers write: every group, dataset and attribute of a pipeline's
results file (the analytic stand-in) and of a ``derivs analyze --out`` file
is documented, and every item the section's tables list is in one of them.

The check reads the section's structure: one subsection per group (a
heading naming the group's path, ``<...>`` standing for any name), its
backticked names (datasets, attributes, relative paths such as
``history/key``) and the section's conventions (``units``, ``rows``,
``columns``, ``doc`` on any dataset).  What ``runs/<name>/meta/`` holds is
the model's own (``RunResult.meta``) and is not checked below the group.
"""

import re

import h5py
import pytest

from derivs.aero import AnalyticAero
from derivs.case import derivs_case
from derivs.cli import main
from derivs.pipeline import run_pipeline

#: Groups whose members are named by the data (heading placeholders).
_PLACEHOLDERS = (
    (("runs",), "<name>"),
    (("series",), "<variable>"),
    (("fits",), "<derivative>"),
    (("linear", "designs"), "<name>"),
    (("linear", "responses"), "<name>"),
)


def _normal(name: str) -> str | None:
    """A file path with data-given names replaced by the schema's
    placeholders; ``None`` below ``runs/<name>/meta/``."""
    parts = name.split("/")
    for prefix, placeholder in _PLACEHOLDERS:
        n = len(prefix)
        if tuple(parts[:n]) == prefix and len(parts) > n:
            parts[n] = placeholder
    if parts[:3] == ["runs", "<name>", "meta"] and len(parts) > 3:
        return None
    return "/".join(parts)


def _contents(path) -> tuple[set[str], set[str], set[tuple[str, str]]]:
    """Normalised groups, datasets and (path, attribute) pairs of a file
    (the root is ``""``)."""
    groups, datasets, attrs = {""}, set(), set()
    with h5py.File(path, "r") as f:
        attrs.update(("", a) for a in f.attrs)

        def visit(name, obj):
            norm = _normal(name)
            if norm is None:
                return
            (groups if isinstance(obj, h5py.Group) else datasets).add(norm)
            if norm != "runs/<name>/meta":  # the model's own attributes
                attrs.update((norm, a) for a in obj.attrs)

        f.visititems(visit)
    return groups, datasets, attrs


def _tokens(text: str) -> set[str]:
    return {t.strip().lstrip("/") for t in re.findall(r"`([^`\n]+)`", text)}


def _schema(text: str) -> tuple[dict[str, str], set[str]]:
    """The derivs-results section by group path (``""``: the file's root,
    with the provenance paragraph at the top of the document) and the names
    the conventions allow on any dataset."""
    top = text[: text.index("\n## ")]
    start = text.index("## Derivs results files")
    end = text.find("\n## ", start + 3)
    body = text[start: end if end > 0 else len(text)]
    sections = {"": top}
    key = ""
    for line in body.splitlines(keepends=True):
        m = re.match(r"#{3,4} (.*)", line)
        if m:
            paths = re.findall(r"`([^`]+/)`", m.group(1))
            key = paths[0] if len(paths) == 1 else ""
        sections[key] = sections.get(key, "") + line
    conv = body[body.index("Conventions in these groups"):]
    conventions = _tokens(conv[: conv.index("\n\n")])
    return sections, conventions


def _section_of(sections: dict[str, str], path: str) -> str:
    """The longest documented group path that ``path`` lies in."""
    return max((k for k in sections if path.startswith(k)), key=len)


@pytest.fixture(scope="module")
def written(hoverfly_case, repo_root, tmp_path_factory):
    """A pipeline's results file and a ``derivs analyze --out`` file."""
    folder = tmp_path_factory.mktemp("schema")
    dcase = derivs_case(hoverfly_case)
    run_pipeline(dcase, AnalyticAero(dcase.case), folder / "pipeline.h5", log=lambda _: None)
    published = repo_root / "cases" / "hoverfly-published-derivatives.toml"
    assert main(["analyze", str(published), "--out", str(folder / "analyze.h5")]) == 0
    return [folder / "pipeline.h5", folder / "analyze.h5"]


@pytest.fixture(scope="module")
def schema(repo_root):
    return _schema((repo_root / "docs" / "hdf5-schema.md").read_text())


def test_every_written_item_is_documented(written, schema):
    sections, conventions = schema
    tokens = {k: _tokens(v) for k, v in sections.items()}
    missing = []
    for path in written:
        groups, datasets, attrs = _contents(path)
        for node in sorted(groups | datasets):
            if node == "":
                continue
            is_group = node in groups
            full = node + "/" if is_group else node
            if is_group and (full in sections or any(k.startswith(full) for k in sections)):
                continue  # a group with its own subsection (or one of its members')
            sec = _section_of(sections, full)
            rel = full[len(sec):]
            if rel in tokens[sec] or rel.rstrip("/") in tokens[sec]:
                continue
            if is_group and any(t.startswith(rel) for t in tokens[sec]):
                continue  # e.g. history/ through history/key
            missing.append(f"{path.name}: {'group' if is_group else 'dataset'} {node}")
        for node, attr in sorted(attrs):
            full = node + "/" if node in groups and node else node
            secs = {_section_of(sections, full)} | {
                k for k in sections if full and k.startswith(full + "<")}
            if any(attr in tokens[s] for s in secs):
                continue
            if node in datasets and attr in conventions:
                continue
            missing.append(f"{path.name}: attribute {attr!r} of /{node}")
    assert not missing, "not in docs/hdf5-schema.md:\n" + "\n".join(missing)


def _documented(sections: dict[str, str]):
    """(kind, path, name) of the items the section's tables list, kind
    ``"node"`` (name ``None``) or ``"attr"``; optional rows are left out."""
    for key, text in sections.items():
        if key == "":
            continue
        header = None
        for line in text.splitlines():
            if not line.startswith("|"):
                header = None
                continue
            cells = [c.strip() for c in line.strip("|").split("|")]
            if header is None:
                header = cells[0]
                continue
            if set(cells[0]) <= set("-: "):
                continue
            if "optional" in line or "absent when" in line:
                continue
            names = re.findall(r"`([^`]+)`", cells[0])
            if header == "attribute" or cells[0].startswith("attr"):
                for n in names:
                    yield "attr", key.rstrip("/"), n
            else:
                for n in names:
                    yield "node", (key + n).rstrip("/"), None


def test_every_documented_item_is_written(written, schema):
    sections, _ = schema
    groups, datasets, attrs = set(), set(), set()
    for path in written:
        g, d, a = _contents(path)
        groups |= g
        datasets |= d
        attrs |= a
    items = list(_documented(sections))
    assert len(items) > 100  # the tables were read
    absent = [f"{kind} {path}" + (f" {name!r}" if name else "")
              for kind, path, name in items
              if not (path in groups | datasets if kind == "node" else (path, name) in attrs)]
    assert not absent, "documented in docs/hdf5-schema.md but not written:\n" + "\n".join(absent)


def test_run_files_hold_only_what_the_schema_documents(hoverfly_case, tmp_path, repo_root):
    """Section "Run files": every group, dataset and attribute a run file
    holds is named there (the solver's own state below /checkpoint/solver/
    is the solver's business)."""
    from fakes import fake_factory

    from flapcfd.solver.run import run_case

    case = hoverfly_case.with_values(cfd={"steps_per_cycle": 8, "level": "smoke"})
    out = tmp_path / "run.h5"
    run_case(case, cycles=2, out=out, progress=None, setup_factory=fake_factory())
    text = (repo_root / "docs" / "hdf5-schema.md").read_text()
    top = text[: text.index("\n## ")]
    start = text.index("## Run files")
    section = top + text[start: text.index("\n## ", start + 3)]
    names = _tokens(section)
    words = {w.strip("` ,") for line in section.splitlines() for w in line.split("`")[1::2]}
    missing = []
    with h5py.File(out, "r") as f:
        missing += [f"/ attr {a}" for a in f.attrs if a not in names]

        def visit(name, obj):
            if name.startswith("checkpoint/solver"):
                return
            leaf = name.rpartition("/")[2]
            prefix = any(n.startswith(name + "/") for n in names)  # a group named by its paths
            if name not in names and leaf not in words and not prefix:
                missing.append(name)
            for a in obj.attrs:
                if a not in names and a not in ("doc", "units", "CLASS", "NAME", "REFERENCE_LIST",
                                                "DIMENSION_LIST", "_Netcdf4Dimid"):
                    missing.append(f"{name} attr {a}")

        f.visititems(visit)
    assert not missing, "not in docs/hdf5-schema.md (Run files): " + ", ".join(missing)


def test_every_dataset_has_its_units(hoverfly_case, tmp_path):
    """One attribute name, `units`, on every dataset of a pipeline's results
    file, an analysis file and a run file; time in wing beats."""
    from fakes import fake_factory

    from flapcfd.solver.run import run_case

    dcase = derivs_case(hoverfly_case)
    run_pipeline(dcase, AnalyticAero(dcase.case), tmp_path / "r.h5", log=lambda line: None)
    assert main(["analyze", str(tmp_path / "r.h5"), "--out", str(tmp_path / "a.h5")]) == 0
    case = hoverfly_case.with_values(cfd={"steps_per_cycle": 8, "level": "smoke"})
    run_case(case, cycles=2, out=tmp_path / "run.h5", progress=None,
             setup_factory=fake_factory())
    for name in ("r.h5", "a.h5", "run.h5"):
        bare, spellings = [], set()
        with h5py.File(tmp_path / name, "r") as f:
            def visit(path, obj):
                if not isinstance(obj, h5py.Dataset) or "/meta/" in path \
                        or path.startswith("checkpoint/"):
                    return  # a model's own meta, the solver's own state
                if "unit" in obj.attrs:
                    bare.append(f"{path}: 'unit'")
                if "units" not in obj.attrs:
                    bare.append(path)
                elif path.endswith("/t") or path == "t":
                    spellings.add(str(obj.attrs["units"]))

            f.visititems(visit)
        assert not bare, f"{name}: datasets without units: {bare}"
        assert spellings <= {"wing beats"}, (name, spellings)
