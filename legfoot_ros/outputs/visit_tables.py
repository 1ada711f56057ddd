"""A visit's spatiotemporal table and its subjects (``legfoot process`` of several trials).

The table pools the strides and steps of every processed trial per foot and summarises them by
the rule of a trial's own table (``core.spatiotemporal.SideParameters.stats``: mean and sample
SD over the strides that give a value, step length and width over the steps), so one trial's
visit table is that trial's table. Each trial contributes its spatiotemporal table of both feet
(per foot, the one of that foot's leg's run, else of the leg processed). Subjects are told apart
by body mass and height: the footnotes of a visit's report state each subject's own mass (and the
trials it holds) instead of one mass for all.
"""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from typing import Mapping, Sequence

from legfoot_ros.core.spatiotemporal import PARAMETERS, SIDES, SideParameters
from legfoot_ros.outputs.report_figure import TableView

G = 9.81
"""Gravity for body weight, m/s² (as the report's)."""


@dataclass(frozen=True)
class VisitSubject:
    """One subject of a visit: body mass (kg), height (m) and the names of its trials."""

    mass_kg: float
    height_m: float
    trials: tuple[str, ...]

    def to_dict(self) -> dict:
        return {"mass_kg": self.mass_kg, "height_m": self.height_m, "trials": list(self.trials)}


def trial_sides(results: Mapping[str, object]) -> dict[str, SideParameters]:
    """Both feet's spatiotemporal parameters of one trial from its processed legs ``results``
    (side -> ``ProcessResult``): per foot, the table of that foot's leg's run, else the first leg's."""
    from legfoot_ros.outputs.process_spatiotemporal import spatiotemporal_of

    first = next(iter(results.values()))
    return {side: spatiotemporal_of(results.get(side, first)).sides[side] for side in SIDES}  # type: ignore[arg-type]


def visit_spatiotemporal(trials: Sequence[Mapping[str, SideParameters]]) -> dict:
    """summary.json ``spatiotemporal`` of a visit: per foot ``n_trials`` (with strides of that foot),
    ``n_strides``, ``n_steps`` and each of ``PARAMETERS`` as {mean, sd, n[, reason]} over the pooled
    strides (steps) of ``trials``."""
    out: dict = {}
    for side in SIDES:
        parts = [t[side] for t in trials if side in t]
        pooled = SideParameters(side, [s for p in parts for s in p.strides], [s for p in parts for s in p.steps],
                                None if any(p.strides for p in parts) else f"no {side} strides in the visit's trials")
        doc: dict = {"n_trials": sum(1 for p in parts if p.strides), "n_strides": len(pooled.strides),
                     "n_steps": len(pooled.steps)}
        for name, stat in pooled.stats().items():
            d = stat.to_dict()
            d.pop("excluded", None)  # stride times alone do not say which trial; n says how many counted
            doc[name] = d
        out[side] = doc
    return out


def visit_subjects(trials: Sequence[tuple[str, float, float]]) -> list[VisitSubject]:
    """The subjects of (trial name, mass kg, height m) rows, in order of first appearance: trials
    of one mass and height (to 1 g, 1 mm) are one subject."""
    groups: dict[tuple[float, float], list[str]] = {}
    first: dict[tuple[float, float], tuple[float, float]] = {}
    for name, mass, height in trials:
        key = (round(float(mass), 3), round(float(height), 3))
        groups.setdefault(key, []).append(name)
        first.setdefault(key, (float(mass), float(height)))
    return [VisitSubject(first[k][0], first[k][1], tuple(v)) for k, v in groups.items()]


def mass_note(subjects: Sequence[VisitSubject]) -> str:
    """The body-mass line of a visit's figures: one subject's mass and body weight, or every
    subject's own mass (with its trial count) when the visit pools several."""
    if len(subjects) == 1:
        m = subjects[0].mass_kg
        return f"body mass {m:g} kg; 1 BW = m·9.81 = {m * G:.0f} N"
    nb = "\u00a0"  # a wrapped footnote keeps a number with its unit
    if len(subjects) > MAX_SUBJECTS_NAMED:
        masses = [s.mass_kg for s in subjects]
        return (f"{len(subjects)} subjects, body mass {min(masses):g}–{max(masses):g}{nb}kg (each one's on the "
                f"spatiotemporal page); each trial's kinetics per its own body mass (N·m/kg, W/kg; BW = its m·9.81)")
    each = "; ".join(f"{s.mass_kg:g}{nb}kg, {s.height_m:g}{nb}m ({len(s.trials)}{nb}trial"
                     f"{'s' if len(s.trials) != 1 else ''})" for s in subjects)
    return (f"{len(subjects)} subjects: {each}; each trial's kinetics per its own body mass "
            f"(N·m/kg, W/kg; BW = its m·9.81)")


MAX_SUBJECTS_NAMED = 4
"""Subjects whose masses a figure's footnote names; past that, the range (the table page names each)."""
MAX_TRIALS_NAMED = 6
"""A subject's trials named on the table page; past that, the count and the first and last
(summary.json ``subjects`` lists them all)."""


def _trial_list(trials: Sequence[str]) -> str:
    if len(trials) <= MAX_TRIALS_NAMED:
        return f"trials: {', '.join(trials)}"
    return f"{len(trials)} trials: {trials[0]} ... {trials[-1]} (all in summary.json)"


def _cell(stat: dict, decimals: int) -> str:
    if stat["mean"] is None:
        return "—"
    sd = "" if stat["sd"] is None else f" ± {stat['sd']:.{decimals}f}"
    return f"{stat['mean']:.{decimals}f}{sd}  (n={stat['n']})"


def visit_table(doc: dict, subjects: Sequence[VisitSubject], n_trials: int) -> TableView:
    """The visit report's table page: ``doc`` (``visit_spatiotemporal``) per foot, mean ± SD (n),
    and in the notes every subject with its mass, height and trials."""
    from legfoot_ros.outputs.process_spatiotemporal import LABELS

    rows = []
    for name in PARAMETERS:
        label, unit, dec = LABELS[name]
        rows.append([label, unit] + [_cell(doc[s][name], dec) for s in SIDES])
    rows.append(["Strides / steps / trials", ""] + [f"{doc[s]['n_strides']} / {doc[s]['n_steps']} / "
                                                    f"{doc[s]['n_trials']}" for s in SIDES])
    notes = ["mean ± SD over the included strides of every trial (step length and width over the steps), each "
             "parameter as in a trial's own table (docs/spatiotemporal.md)"]
    for k, s in enumerate(subjects, start=1):
        who = f"subject {k}: " if len(subjects) > 1 else "subject: "
        notes.append(f"{who}body mass {s.mass_kg:g} kg, height {s.height_m:g} m; {_trial_list(s.trials)}")
    for s in SIDES:
        reasons = {doc[s][n]["reason"] for n in PARAMETERS if doc[s][n].get("reason")}
        notes += [f"{s}: {r}" for r in sorted(reasons)]
    return TableView(f"Spatiotemporal parameters — visit: {n_trials} trial{'s' if n_trials != 1 else ''}",
                     ["parameter", "unit", "right", "left"], rows, [0.24, 0.12, 0.3, 0.3],
                     "\n".join("\n".join(textwrap.wrap(n, 150)) for n in notes[:14]))


__all__ = ["VisitSubject", "mass_note", "trial_sides", "visit_spatiotemporal", "visit_subjects", "visit_table"]
