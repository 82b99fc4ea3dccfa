"""The paper's statistics over a campaign's runs (``docs/PROTOCOL.md``, scoring).

For each scenario and each of the paper's three scores (x_ZMP, y_ZMP and torso pitch rate
peak-to-peak, :func:`sim.metrics.paper_scores`): the mean ± SD over the wearers per
controller; a one-way repeated-measures ANOVA with the wearers as subjects and the
controller as the within factor (:class:`statsmodels.stats.anova.AnovaRM`, alpha 0.05);
and the pairwise paired t-tests between controllers (:func:`scipy.stats.ttest_rel`),
Bonferroni-corrected over the pairs (:func:`statsmodels.stats.multitest.multipletests`;
with three controllers, a raw p below 0.05/3). A lower score is a more robust walk. A
controller is *the most robust* on a score when the ANOVA is significant and it is
significantly lower than every other controller in the corrected pairwise tests.

Runs with several seeds are averaged per wearer and controller first. A wearer missing a
controller's score (no run, or a run that fell before the scoring window) is left out of
that score's tests, and the analysis says so. Runs that fell are scored up to their fall
and counted in the verdict.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import ttest_rel
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.multitest import multipletests

__all__ = ["SCORES", "Pairwise", "ScenarioAnalysis", "ScoreAnalysis", "analyse", "frame"]

SCORES = {
    "zmp_x_p2p": ("x_ZMP p2p", "m"),
    "zmp_y_p2p": ("y_ZMP p2p", "m"),
    "pitch_rate_p2p": ("pitch rate p2p", "rad/s"),
}


@dataclass(frozen=True)
class Pairwise:
    """One paired t-test between two controllers over the wearers.

    Attributes:
        a, b: the controllers; ``mean_difference``: mean of ``a - b`` over the wearers.
        t: the t statistic; p: its two-sided p-value; p_corrected: Bonferroni-corrected.
        significant: ``p_corrected < alpha``.
    """

    a: str
    b: str
    mean_difference: float
    t: float
    p: float
    p_corrected: float
    significant: bool


@dataclass(frozen=True)
class ScoreAnalysis:
    """One score of one scenario.

    Attributes:
        score: the metrics key (:data:`SCORES`).
        summary: controller -> (mean, SD, n wearers), in the score's unit.
        wearers: the wearers in the tests (those with every controller's score).
        F, df_num, df_den, p: the repeated-measures ANOVA (NaN with fewer than two
            wearers or two controllers).
        significant: ``p < alpha``.
        pairs: the pairwise tests.
        most_robust: the controller significantly lowest against all others, or None.
    """

    score: str
    summary: dict[str, tuple[float, float, int]]
    wearers: list
    F: float
    df_num: float
    df_den: float
    p: float
    significant: bool
    pairs: list[Pairwise]
    most_robust: str | None


@dataclass(frozen=True)
class ScenarioAnalysis:
    """The paper's analysis of one scenario.

    Attributes:
        scenario: its name, with the swept values if any; group: the labels the runs
            share (``scenario`` and the swept keys); controllers: in campaign order;
            alpha: the ANOVA's level.
        runs: number of runs; falls: (controller, wearer, fall time s or None for a
            controller error) of the runs that did not walk to the end.
        scores: one :class:`ScoreAnalysis` per score of :data:`SCORES`.
    """

    scenario: str
    group: dict
    controllers: list[str]
    alpha: float
    runs: int
    falls: list[tuple[str, object, float | None]]
    scores: list[ScoreAnalysis]

    @property
    def all_walk(self) -> bool:
        return not self.falls

    def verdict(self) -> str:
        """The paper's claim checked (all walk, and ZIF is significantly the most robust):
        do all walk, which controller is the most robust on which score, and whether ZIF
        is."""
        walk = (
            f"all {self.runs} runs walk to the end"
            if self.all_walk
            else f"{len(self.falls)} of {self.runs} runs fall"
        )
        parts = []
        for s in self.scores:
            name = SCORES[s.score][0]
            if s.most_robust:
                parts.append(f"{s.most_robust.upper()} is significantly the most robust on {name}")
            elif s.significant:
                lowest = min(s.summary, key=lambda c: s.summary[c][0])
                parts.append(
                    f"the controllers differ on {name} (ANOVA), but none is significantly "
                    f"below both others ({lowest.upper()} lowest on average)"
                )
            else:
                parts.append(f"no significant difference on {name}")
        zif = [SCORES[s.score][0] for s in self.scores if s.most_robust == "zif"]
        claim = (
            f"the paper's claim that ZIF is the most robust holds on {', '.join(zif)}"
            if zif
            else "the paper's claim that ZIF is the most robust is not reproduced on any score"
        )
        return f"{walk}; " + "; ".join(parts) + f". {claim[0].upper()}{claim[1:]}."


def frame(rows: list[dict]) -> pd.DataFrame:
    """One row per run: its labels (``scenario``, ``wearer``, ``controller``, ``seed`` and
    any swept key; a list value as its text), ``fell``, ``t_fall``, ``error``, the three
    scores and the run's cache ``key``."""
    records = []
    for m in rows:
        outcome = m["outcome"]
        labels = {k: str(v) if isinstance(v, list) else v for k, v in m["task"].items()}
        records.append(
            labels
            | {
                "fell": bool(outcome["fell"] or outcome["error"]),
                "t_fall": outcome["t_fall"],
                "error": outcome["error"],
            }
            | {k: m["scores"][k] for k in SCORES}
            | {"key": m.get("key")}
        )
    df = pd.DataFrame.from_records(records)
    for key in SCORES:
        df[key] = pd.to_numeric(df[key], errors="coerce")  # null (NaN) scores
    return df


def _score(df: pd.DataFrame, key: str, controllers: list[str], alpha: float) -> ScoreAnalysis:
    means = df.groupby(["wearer", "controller"], as_index=False)[key].mean()
    summary = {}
    for c in controllers:
        x = means.loc[means.controller == c, key].dropna().to_numpy()
        sd = float(np.std(x, ddof=1)) if len(x) > 1 else math.nan
        summary[c] = (float(np.mean(x)) if len(x) else math.nan, sd, len(x))
    wide = means.pivot(index="wearer", columns="controller", values=key)
    wide = wide.reindex(columns=controllers).dropna()
    wearers = list(wide.index)
    nan = math.nan
    F = df_num = df_den = p = nan
    if len(wearers) >= 2 and len(controllers) >= 2:
        long = wide.reset_index().melt(id_vars="wearer", var_name="controller", value_name=key)
        table = AnovaRM(long, key, "wearer", within=["controller"]).fit().anova_table
        row = table.loc["controller"]
        F, df_num, df_den, p = (float(row[c]) for c in ("F Value", "Num DF", "Den DF", "Pr > F"))
    pairs = []
    combos = list(itertools.combinations(controllers, 2))
    if len(wearers) >= 2 and combos:
        raw = []
        for a, b in combos:
            d = wide[a].to_numpy() - wide[b].to_numpy()
            t, pv = ttest_rel(wide[a], wide[b]) if np.any(d != 0) else (0.0, 1.0)
            raw.append((a, b, float(np.mean(d)), float(t), float(pv)))
        ps = np.array([r[4] for r in raw])
        reject, corrected, _, _ = multipletests(ps, alpha=alpha, method="bonferroni")
        pairs = [
            Pairwise(a, b, md, t, pv, float(pc), bool(rj))
            for (a, b, md, t, pv), pc, rj in zip(raw, corrected, reject, strict=True)
        ]
    significant = bool(p < alpha)
    most = None
    if significant:
        for c in controllers:
            beats = [
                pr.significant and (pr.mean_difference < 0 if pr.a == c else pr.mean_difference > 0)
                for pr in pairs
                if c in (pr.a, pr.b)
            ]
            if beats and all(beats):
                most = c
    return ScoreAnalysis(key, summary, wearers, F, df_num, df_den, p, significant, pairs, most)


def analyse(
    rows: list[dict], controllers: list[str], alpha: float = 0.05
) -> list[ScenarioAnalysis]:
    """The analysis of each scenario in ``rows`` (metrics dicts with their ``"task"``
    labels, as from :func:`sim.campaign.load_results`), controllers in the given order.
    With sweeps, each combination of scenario and swept values is analysed on its own
    (its name lists the values)."""
    df = frame(rows)
    labels = list(rows[0]["task"]) if rows else []
    groups = [c for c in labels if c not in ("wearer", "controller", "seed")]
    out = []
    for values, group in df.groupby(groups, sort=False):
        shared = dict(zip(groups, values, strict=True))
        name = ", ".join(str(v) if k == "scenario" else f"{k} = {v}" for k, v in shared.items())
        present = [c for c in controllers if c in set(group.controller)]
        falls = [
            (r.controller, r.wearer, None if r.error else r.t_fall)
            for r in group.itertuples()
            if r.fell
        ]
        scores = [_score(group, key, present, alpha) for key in SCORES]
        out.append(ScenarioAnalysis(name, shared, present, alpha, len(group), falls, scores))
    return out
