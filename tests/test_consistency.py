"""The four agent scripts repeat their shared core on purpose (CleanRL style): it must stay the same words."""

import ast

import pytest

from conftest import REPO

SCRIPTS = ("ppo.py", "ppo_rnd.py", "ppo_gasil.py", "ee_ppo.py")


def top_level_definitions(script: str) -> dict[str, str]:
    source = (REPO / script).read_text()
    return {node.name: ast.get_source_segment(source, node) for node in ast.parse(source).body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))}


DEFINITIONS = {script: top_level_definitions(script) for script in SCRIPTS}
SHARED = sorted({name for defs in DEFINITIONS.values() for name in defs} - {"Args", "check_args", "main"})


@pytest.mark.parametrize("name", SHARED)
def test_a_definition_in_several_scripts_is_the_same_in_each(name):
    copies = {script: defs[name] for script, defs in DEFINITIONS.items() if name in defs}
    reference = next(iter(copies.values()))
    assert all(copy == reference for copy in copies.values()), f"{name} differs between {sorted(copies)}"


def test_every_script_has_the_ppo_core():
    for name in ("RunningMeanStd", "ReturnScaler", "Agent", "flatten_parameters", "sample_action",
                 "compute_advantages", "truncation_bootstraps", "save_checkpoints", "load_checkpoints"):
        assert all(name in defs for defs in DEFINITIONS.values()), name
