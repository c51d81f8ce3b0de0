"""docs/case-files.md is generated from the schemas and cannot drift from
them; every table and key of every schema has a doc string."""

import re
import subprocess
import sys

import pytest

from derivs import derivset
from derivs.case import DERIVS_SCHEMA, DOC_COMMAND, case_files_doc
from flapcfd.case import CASE_SCHEMA
from flapcfd.config import Field, Table, schema_doc
from flapcfd.mesh.grid import LEVEL_TABLE

SCHEMAS = {
    "flapcfd.case.CASE_SCHEMA": CASE_SCHEMA,
    "derivs.case.DERIVS_SCHEMA": DERIVS_SCHEMA,
    "derivs.derivset.SCHEMA": derivset.SCHEMA,
    "derivs.derivset.CONTROL_SCHEMA": derivset.CONTROL_SCHEMA,
    "flapcfd.mesh.grid.LEVEL_TABLE": {"level": LEVEL_TABLE},
}


def test_committed_reference_is_the_generated_one(repo_root):
    committed = (repo_root / "docs" / "case-files.md").read_text()
    assert committed == case_files_doc(), f"docs/case-files.md is stale: run {DOC_COMMAND}"
    assert DOC_COMMAND in committed.split("\n\n")[1]  # the command at the top


def test_generating_command(repo_root):
    proc = subprocess.run([sys.executable, "-m", "derivs.case", "--doc"], capture_output=True,
                          text=True, cwd=repo_root, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == case_files_doc()


def test_every_table_and_key_is_in_the_reference():
    text = case_files_doc()
    for schema in (CASE_SCHEMA, DERIVS_SCHEMA, derivset.SCHEMA, derivset.CONTROL_SCHEMA):
        for tname, table in schema.items():
            assert f"### `[{tname}]`" in text, tname
            for key in table.fields:
                assert f"\n| `{key}` |" in text, f"{tname}.{key}"


@pytest.mark.parametrize("name", SCHEMAS)
def test_every_table_and_field_has_a_doc_string(name):
    for tname, table in SCHEMAS[name].items():
        assert isinstance(table, Table) and table.doc.strip(), f"{name}: [{tname}]"
        for key, f in table.fields.items():
            assert isinstance(f, Field) and f.doc.strip(), f"{name}: {tname}.{key}"


def test_rows_keep_their_columns_and_units_show():
    """A '|' in a doc string is escaped, so no table row gains a column."""
    schema = {"t": Table("T.", {
        "x_deg": Field("float", "largest |X+| at equilibrium", default=1.0, lo=0, lo_open=True,
                       unit="deg"),
        "n": Field("str", "absent unless given", default=None),
        "k": Field("str", "one of two", default="a", choices=("a", "b")),
    })}
    rows = [line for line in schema_doc(schema).splitlines() if line.startswith("| `")]
    assert rows == [
        r"| `x_deg` | float | `1.0` | deg | (0, inf) | largest \|X+\| at equilibrium |",
        "| `n` | str | — |  |  | absent unless given |",
        "| `k` | str | `\"a\"` |  | `a` / `b` | one of two |",
    ]
    for line in case_files_doc().splitlines():
        if line.startswith("|"):
            assert len(re.findall(r"(?<!\\)\|", line)) == 7, line
