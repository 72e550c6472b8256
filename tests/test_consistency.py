"""The four agent scripts repeat their shared code on purpose (CleanRL style): it must stay the same words.

Two kinds of sharing are checked: top-level definitions (each name in the scripts it belongs to, and the
same text in each), and the marked regions of main(), `# --- name ---` ... `# ---`, where the loop
itself is shared (the advantage computation and the PPO update).
"""

import ast
import re
import textwrap

import pytest

from conftest import REPO

SCRIPTS = ("ppo.py", "ppo_rnd.py", "ppo_gasil.py", "ee_ppo.py")
RND, GASIL = ("ppo_rnd.py", "ee_ppo.py"), ("ppo_gasil.py", "ee_ppo.py")
OWN = {"Args", "check_args", "main"}  # each script's own
# Where each definition that is not in every script belongs; any other definition must be in all four.
BELONGS = {
    **dict.fromkeys(("rnd_network", "rnd_input", "rnd_bonus", "exploration_bonus", "train_predictor", "rnd_state",
                     "restore_rnd", "log_rnd"), RND),
    **dict.fromkeys(("TopKBuffer", "finished_episodes", "fill_buffers", "Discriminator", "imitation_bonus",
                     "train_discriminator", "imitation_bonuses", "scale_imitation", "gasil_state", "restore_gasil",
                     "log_gasil"), GASIL),
    **dict.fromkeys(("NuSchedule", "stage_message", "interpolated_reward", "direct_reward", "log_nu", "announce_stage",
                     "announce_switches", "announce_buffers", "nu_state", "restore_nu"), ("ee_ppo.py",)),
}
SHARED_REGIONS = {"values and advantages": SCRIPTS, "ppo update": SCRIPTS}
REGION = re.compile(r"^[ ]*# --- (?P<name>[^\n]+) ---\n(?P<body>.*?)^[ ]*# ---\n", re.M | re.S)


def parse(script: str) -> tuple[str, ast.Module]:
    source = (REPO / script).read_text()
    return source, ast.parse(source)


def top_level_definitions(script: str) -> dict[str, str]:
    source, tree = parse(script)
    return {node.name: ast.get_source_segment(source, node) for node in tree.body
            if isinstance(node, (ast.FunctionDef, ast.ClassDef))}


def main_regions(script: str) -> dict[str, str]:
    source, tree = parse(script)
    (main,) = [node for node in tree.body if isinstance(node, ast.FunctionDef) and node.name == "main"]
    regions = {}
    for match in REGION.finditer(ast.get_source_segment(source, main)):
        assert match["name"] not in regions, f"{script}: two regions named {match['name']!r}"
        regions[match["name"]] = textwrap.dedent(match["body"])
    return regions


DEFINITIONS = {script: top_level_definitions(script) for script in SCRIPTS}
REGIONS = {script: main_regions(script) for script in SCRIPTS}
NAMES = sorted({name for defs in DEFINITIONS.values() for name in defs} - OWN)


@pytest.mark.parametrize("name", NAMES)
def test_a_definition_is_in_the_scripts_it_belongs_to_and_the_same_in_each(name):
    holders = tuple(script for script in SCRIPTS if name in DEFINITIONS[script])
    assert holders == BELONGS.get(name, SCRIPTS), f"{name} is in {holders}, expected in {BELONGS.get(name, SCRIPTS)}"
    copies = {DEFINITIONS[script][name] for script in holders}
    assert len(copies) == 1, f"{name} differs between {holders}"


@pytest.mark.parametrize("name", sorted(SHARED_REGIONS))
def test_a_shared_region_of_main_is_the_same_words_in_every_script(name):
    holders = tuple(script for script in SCRIPTS if name in REGIONS[script])
    assert holders == SHARED_REGIONS[name], f"region {name!r} is in {holders}"
    copies = {REGIONS[script][name] for script in holders}
    assert len(copies) == 1, f"region {name!r} differs between {holders}"
    assert len(next(iter(copies)).splitlines()) > 10  # a real stretch of the loop, not an empty marker


def test_every_marked_region_is_a_shared_one():
    for script, regions in REGIONS.items():
        assert set(regions) <= set(SHARED_REGIONS), f"{script}: unknown regions {set(regions) - set(SHARED_REGIONS)}"


def test_the_checker_sees_a_difference():
    # The checks above would pass trivially if the extraction found nothing; a changed copy must differ.
    region = REGIONS["ppo.py"]["ppo update"]
    assert region.replace("clip_coef", "clip_coeff") != REGIONS["ee_ppo.py"]["ppo update"]
    assert "step_seeds(optimizer" in region and "compute_advantages(" in REGIONS["ppo.py"]["values and advantages"]


# The tasks every script runs: the paper's six MuJoCo tasks and the sparse ones (docs/usage.md#tasks).
TASKS = ("Hopper-v5", "Walker2d-v5", "HalfCheetah-v5", "Swimmer-v5", "Ant-v5", "Humanoid-v5",
         "dm_control/cartpole-swingup_sparse-v0", "dm_control/pendulum-swingup-v0", "ee-rl/SparseHalfCheetah-v5")
ENV_CHECK = re.compile(r"^    if missing := missing_extra\(args\.env\):.*?unknown --env[^\n]*\n", re.M | re.S)


def test_every_script_checks_the_env_in_the_same_words_and_names_the_same_tasks():
    # check_args and Args are each script's own, but their --env parts are shared: the same check, the same help.
    checks = {ENV_CHECK.search(parse(script)[0])[0] for script in SCRIPTS}
    assert len(checks) == 1 and "gym.registry" in next(iter(checks))
    helps = {re.search(r'    env: str = "Hopper-v5"\n    """.*?"""', parse(script)[0], re.S)[0] for script in SCRIPTS}
    assert len(helps) == 1
    assert all(task.split("-v")[0].split("/")[-1] in next(iter(helps)) for task in TASKS)


@pytest.mark.parametrize("task", TASKS)
@pytest.mark.parametrize("script", [script[:-3] for script in SCRIPTS])
def test_every_script_accepts_every_task(script, task):
    module = __import__(script)
    module.check_args(module.Args(env=task))  # returns (a refusal exits)
