"""Issue 15's targets for the method, judged on every seed of a study's trainings, not on their mean.

The predictor study judges them per training-set size against the pipeline's physics model, the physics
study per linear model against that model; both under the stage's metric names.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from statistics import fmean as mean

HEADLINE = "test/rmse_true_norm"
HEALTHY, FAULTS = f"{HEADLINE}_healthy", f"{HEADLINE}_during_faults"
MONO_CHECK = "test/mono_violation_pct_check"  # on the probe the training never used
METHOD = "pgnn_lstm"
PAPER = "5300"  # the paper's training set (its healthy samples); the size issue 15's paper targets are set at
HEALTHY_BOUND = {PAPER: 0.7, "full": 0.5}  # healthy error as a share of the physics model's
DATA_BOUND = 0.6  # healthy error as a share of lstm_data's, at the paper's size


def target_table(runs: Sequence[Mapping], reference: Mapping[str, float]) -> str:
    """Issue 15's targets for `pgnn_lstm`, per size, from every seed's figures (not their means).

    "Beyond the seed spread" is read strictly: every seed of the method below every seed of the baseline.
    """
    by = {(r["size"], r["variant"]): [] for r in runs}
    for r in runs:
        by[(r["size"], r["variant"])].append(r["metrics"])

    def seeds(size: str, variant: str, key: str) -> list[float]:
        return [m[key] for m in by.get((size, variant), []) if m.get(key) == m.get(key)]

    def passed(ok: bool) -> str:
        return "met" if ok else "**not met**"

    rows = ["| size | target | measured | |", "|---|---|---|---|"]
    for size in dict.fromkeys(r["size"] for r in runs):
        method = {k: seeds(size, METHOD, k) for k in (HEADLINE, HEALTHY, FAULTS, MONO_CHECK)}
        if not method[HEADLINE]:
            continue
        n = len(method[HEADLINE])
        worst = max(method[HEADLINE])
        rows.append(
            f"| {size} | not worse than physics over all test samples, every seed "
            f"| worst of {n} seeds {worst:.4f} against {reference[HEADLINE]:.4f} "
            f"| {passed(worst <= reference[HEADLINE])} |"
        )
        worst = max(method[FAULTS])
        rows.append(
            f"| {size} | during faults ≤ 1.1 × physics, every seed | worst {worst / reference[FAULTS]:.2f} × "
            f"physics ({worst:.4f} against {reference[FAULTS]:.4f}) | {passed(worst <= 1.1 * reference[FAULTS])} |"
        )
        bound = HEALTHY_BOUND.get(size)
        if bound is not None:
            worst = max(method[HEALTHY]) / reference[HEALTHY]
            rows.append(
                f"| {size} | healthy ≤ {bound} × physics | mean {mean(method[HEALTHY]) / reference[HEALTHY]:.2f}, "
                f"worst seed {worst:.2f} × physics | {passed(worst <= bound)} |"
            )
        data = seeds(size, "lstm_data", HEALTHY)
        if size == PAPER and data:
            ratio = mean(method[HEALTHY]) / mean(data)
            rows.append(
                f"| {size} | healthy ≤ {DATA_BOUND} × lstm_data (the paper: 0.59) | {ratio:.2f} (means over "
                f"{len(method[HEALTHY])} and {len(data)} seeds) | {passed(ratio <= DATA_BOUND)} |"
            )
        for baseline in ("lstm_hybrid", "lstm_data"):
            other = seeds(size, baseline, HEADLINE)
            if other:
                rows.append(
                    f"| {size} | below {baseline}, beyond the seed spread | worst seed {max(method[HEADLINE]):.4f}, "
                    f"{baseline}'s best {min(other):.4f} | {passed(max(method[HEADLINE]) < min(other))} |"
                )
        if method[MONO_CHECK]:
            worst = max(method[MONO_CHECK])
            rows.append(
                f"| {size} | monotonicity violations < 0.1 % on the independent probe | worst seed {worst:.3f} % "
                f"| {passed(worst < 0.1)} |"
            )
    return "\n".join(rows)
