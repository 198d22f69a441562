"""One page per object (``docs/objects/<name>.md``, generated and git-ignored): still, rollout, facts, scores.

The scores are the object's rows of every committed leaderboard entry (``leaderboard/entries/*.json``), so a
new entry (a trained policy's, the Lite track's) shows up on the pages of the objects it covers.
"""

from __future__ import annotations

from typing import Any

from docgen_common import DOCS, REPO, _table, _write

from dexbench.tasks import TASKS

PAGES = DOCS / "objects"


def gen_object_pages(facts: dict[str, dict[str, Any]], settings: Any) -> None:
    """Write one page per object and remove pages of objects no longer shown."""
    scores = _scores_by_object()
    PAGES.mkdir(exist_ok=True)
    for name, fact in facts.items():
        _write(PAGES / f"{name}.md", _page(fact, scores.get(name, []), settings))
    for old in PAGES.glob("*.md"):
        if old.stem not in facts:
            old.unlink()


def _scores_by_object() -> dict[str, list[list[str]]]:
    """Per object, one row per leaderboard entry that evaluated it."""
    from dexbench.eval.leaderboard import superseded
    from dexbench.eval.validation import load_result

    rows: dict[str, list[list[str]]] = {}
    for path in sorted((REPO / "leaderboard" / "entries").glob("*.json")):
        entry = load_result(path)  # older schema versions read as the current one
        method = entry["method"]["name"]
        track = entry.get("track", "full") + (" (superseded)" if superseded(entry) else "")
        for result in entry.get("results", []):
            s = result["summary"]
            runs = result.get("runs", [])
            episodes = sum(r.get("episodes", 0) for r in runs)
            rows.setdefault(result["object"], []).append(
                [
                    f"`{method}`",
                    f"{entry['task'].get('family', 'rotate')}, {track}",
                    f"{len(runs)} x {episodes // max(1, len(runs))}",
                    f"{s['final_success']:.2f}",
                    f"{s['any_step_success']:.2f}",
                    f"{s['drop_rate']:.2f}",
                    f"`{path.name}`",
                ]
            )
    return rows


def _leap(fact: dict[str, Any], settings: Any) -> str:
    """The object on the LEAP hand (a still after ``reset(seed=0)``), when this build rendered one."""
    if not fact.get("leap_still"):
        return ""
    return (
        f":::{{figure}} /_generated/gallery/{settings.mode}/{fact['name']}-leap.png\n:alt: {fact['name']} on the "
        f'LEAP hand\n:width: {settings.size}px\n\nThe same object on the LEAP hand (`hand="leap"`, shown by its '
        "collision geometry) after `env.reset(seed=0)`.\n:::\n\n"
    )


def _trained(fact: dict[str, Any], settings: Any) -> str:
    """The trained policy's rollout (a Lite v1 reference, on its settings), or a line saying there is none."""
    roll = fact.get("trained_rollout")
    if not roll:
        return "This build rendered no trained policy's rollout of this object.\n\n"
    return (
        f":::{{figure}} /_generated/rollouts/{fact['name']}-lite.webp\n:alt: {fact['name']}, trained policy\n"
        f":width: {settings.rollout_size}px\n\nThe Lite track's (version 1) vanilla multi-task reference "
        f"(`{roll['policy']}`, seed {roll['seed']}) on its settings, a 0.3-0.5 rad turn: final rotation error "
        f"{roll['final_rotation_error']:.2f} rad ({'success' if roll['success'] else 'no success'}).\n:::\n\n"
    )


def _page(fact: dict[str, Any], scores: list[list[str]], settings: Any) -> str:
    """The Markdown page of one object."""
    name = fact["name"]
    split = {"train": "training", "test": "held-out (test)"}[fact["split"]]
    ext = " x ".join(f"{e:.0f}" for e in fact["extents_mm"])
    pieces = str(fact["pieces"]) if fact["pieces"] is not None else "not prepared on the machine that built these docs"
    verified = {True: "yes", False: "**no** (an allowed stand-in file)", None: "n/a"}[fact["verified"]]
    rows = [
        ["split", f"{split} ({{doc}}`gallery </gallery/index>`)"],
        ["dataset", fact["dataset"]],
        ["ids", ", ".join(f"`{task.env_id(name)}`" for task in TASKS.values())],
        ["mass", f"{1000 * fact['mass']:.1f} g"],
        ["extents (mesh frame)", f"{ext} mm"],
        ["collision pieces", f"1 convex hull (`convex_hull`); {pieces} (`coacd`)"],
        ["visual mesh", f"{fact['visual_vertices']} vertices, {fact['visual_faces']} faces"],
        ["mesh scale", " x ".join(f"{s:g}" for s in fact["mesh_scale"])],
        ["source file", f"`{fact['source']}`"],
        ["source verified", verified],
    ]
    still = f"/_generated/gallery/{settings.mode}/{name}.png"
    roll = fact.get("rollout")
    if roll:
        media = f"/_generated/rollouts/{name}-random.webp"
        caption = (
            f"A random policy, one episode ({roll['frames']} frames, seed {roll['seed']}, "
            f'`collision="{fact["collision"]}"`): final rotation error {roll["final_rotation_error"]:.2f} rad '
            f"({'success' if roll['success'] else 'no success'})."
        )
    else:
        media = still
        caption = (
            f'After `env.reset(seed=0)` (`collision="{fact["collision"]}"`); this build rendered no rollout '
            "of this object (`DEXBENCH_DOCS_GALLERY=full` renders every object's)."
        )
    header = [
        "method",
        "task, track",
        "runs x episodes",
        "final success",
        "any-step success",
        "drops",
        "entry (`leaderboard/entries/`)",
    ]
    score_text = _table(header, scores) if scores else "No leaderboard entry covers this object yet.\n"
    return (
        f"# {name}\n\n"
        f"::::{{container}} object-page\n:::{{figure}} {media}\n:alt: {name} on the hand\n:width: "
        f"{settings.rollout_size}px\n\n{caption}\n:::\n\n"
        + _table(["", ""], rows)
        + "::::\n\n"
        + _trained(fact, settings)
        + _leap(fact, settings)
        + f"## Scores on `{name}`\n\nEach committed leaderboard entry's summary on this object (final success: "
        "within 0.1 rad at the last step; see {doc}`/evaluation`).\n\n" + score_text
    )
