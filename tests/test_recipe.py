"""One recipe resolver: budgets x variants x deviations resolve to one config, env and encoder; bad ones refused."""

import itertools

import pytest

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from baselines.configs import BUDGETS, VARIANTS  # noqa: E402
from baselines.recipe import Recipe  # noqa: E402
from dexbench.cli import build_parser  # noqa: E402
from dexbench.env_settings import EnvSettings  # noqa: E402
from dexbench.objects import objects_of  # noqa: E402


def _cli(budget: str, variant: str, clean: bool) -> Recipe:
    from baselines.cli import _objects, _recipe

    argv = ["train", variant, "--budget", budget, *(["--object", "cube"] if variant == "oracle" else [])]
    argv += ["--clean"] if clean else []
    args = build_parser().parse_args(argv)
    return _recipe(args, len(_objects(args)))


@pytest.mark.parametrize("budget", list(BUDGETS))
def test_a_track_budget_trains_on_its_tracks_settings(budget):
    """The env settings a budget trains on are referenced from its track (or the task's defaults), on the
    config's collision; the encoder matches the run's clouds and points (tests/test_sweep.py: CLI == sweep)."""
    for variant, clean in itertools.product(VARIANTS, (False, True)):
        recipe = _cli(budget, variant, clean)
        env, config = recipe.env(), recipe.config()
        assert env.collision == config.collision
        expected = BUDGETS[budget].env or EnvSettings()
        assert env == expected.replace(collision=config.collision)
        if variant == "geometry":
            assert (recipe.encoder().num_points, recipe.encoder().clouds) == (config.num_points, config.clouds)


def test_paper_clean_trains_on_coacd():
    """``--budget paper --clean`` and a sweep's ``clean = true`` agree: dexbench's own geometry (CoACD)."""
    assert _cli("paper", "multitask", True).env().collision == "coacd"
    assert Recipe("paper", "multitask", clean=True, overrides={"collision": "convex_hull"}).env().collision == (
        "convex_hull"
    )  # a flag beats --clean


@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"budget": "nope", "variant": "oracle"}, "budget must be one of"),
        ({"budget": "smoke", "variant": "ppo"}, "variant must be one of"),
        ({"budget": "smoke", "variant": "oracle", "overrides": {"warp": 1}}, "unknown TrainConfig field"),
        ({"budget": "lite2", "variant": "oracle", "easy": True}, "has its own env settings"),
        ({"budget": "lite2", "variant": "oracle", "task": "reorient"}, "drop --task reorient"),
        ({"budget": "smoke", "variant": "oracle", "overrides": {"num_envs": 0}}, "num_envs"),
    ],
)
def test_invalid_recipes_are_refused_in_one_place(kwargs, words):
    with pytest.raises(ValueError, match=words):
        Recipe(**kwargs)


def test_multitask_configs_are_sized_to_their_objects():
    budget = BUDGETS["short"]
    base = len(objects_of(budget.multitask_objects))
    config = Recipe("short", "multitask", n_objects=2 * base).config()
    assert config.num_envs == 2 * budget.configs["multitask"].num_envs
