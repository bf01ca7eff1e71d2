"""One call for the whole study: compute what is missing, compare with an experiment, write the report.

:func:`montecarlo` is what ``hoexp montecarlo`` runs. The report folder holds

=====================  ==========================================================================
``study.json``         what the results depend on (plan fingerprint, Kc, ARX grid, averaged
                       runs) and the simulated pilot's parameters per condition
``results/``           one JSON per realization (the study's state; resumption skips them)
``fig9.csv``           condition, f_n, c, output_response_fraction, mean_vaf
``realizations.csv``   one row per realization (seed, K_n, measured F_n, critical c, orders)
``recommended_c.json`` per F_n the recommended interval of c, its confidence ranges, the c to use
``fig9.png``           one panel per condition, one curve per F_n with its 95 % band, the
                       recommended intervals above the curves, experiment in thick gray
``experiment.csv``     the experiment curves (with ``--experiment``)
``r2.csv``             r^2 per condition and F_n, best F_n marked (with ``--experiment``)
=====================  ==========================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from hoexp.montecarlo.compare import (
    compare_with_experiment,
    experiment_curves,
    format_r2_table,
    write_experiment,
    write_r2,
)
from hoexp.montecarlo.figures import fig9
from hoexp.montecarlo.recommend import condition_roles, format_recommended, recommended_c, write_recommended_c
from hoexp.montecarlo.runner import StudyRun, load_results, run_study
from hoexp.montecarlo.study import StudySpec, plan_fingerprint
from hoexp.montecarlo.summary import (
    critical_c_quartiles,
    curves,
    format_summary,
    mean_f_avg,
    write_fig9,
    write_realizations,
)
from hoexp.sim.closed_loop import averaged_f_n

__all__ = ["Report", "montecarlo", "write_report"]


@dataclass
class Report:
    """What :func:`montecarlo` produced."""

    out: Path
    run: StudyRun | None
    results: list
    curves: dict
    experiment: dict | None = None
    r2: list = field(default_factory=list)
    files: dict = field(default_factory=dict)
    recommended: dict | None = None
    f_avg: dict | None = None

    def text(self) -> str:
        """The printed summary (selection table, the r^2 table with an experiment, the recommended c)."""
        parts = [format_summary(self.curves, critical_c_quartiles(self.results), self.f_avg)]
        if self.r2:
            parts.append(format_r2_table(self.r2))
        if self.recommended:
            parts.append(format_recommended(self.recommended))
        return "\n\n".join(parts)


def write_report(
    spec: StudySpec, out, *, experiment: dict | None = None, run: StudyRun | None = None, positive=None
) -> Report:
    """Rebuild the tables and the figure of `out` from its stored results.

    Parameters
    ----------
    spec : StudySpec
    out : path
    experiment : dict, optional
        Experiment curves (:func:`hoexp.montecarlo.compare.experiment_curves`).
    run : StudyRun, optional
        Kept in the returned report.
    positive : sequence of str, optional
        Conditions that bound the recommended c from above (default: motion and k_px > 0;
        :func:`hoexp.montecarlo.recommend.condition_roles`).
    """
    out = Path(out)
    results = load_results(spec, out)
    cmap = curves(results)
    rep = Report(out, run, results, cmap, experiment)
    if spec.average_runs > 1:
        measured = mean_f_avg(results)
        rep.f_avg = {
            key: (value, averaged_f_n(spec.plan, key[0], key[1], spec.average_runs)) for key, value in measured.items()
        }
    rep.files["fig9.csv"] = write_fig9(out / "fig9.csv", cmap)
    rep.files["realizations.csv"] = write_realizations(out / "realizations.csv", results)
    if cmap:
        rep.recommended = recommended_c(
            cmap,
            spec.plan,
            conditions=spec.conditions,
            positive=positive,
            average_runs=spec.average_runs,
            fingerprint=plan_fingerprint(spec.plan),
        )
        rep.files["recommended_c.json"] = write_recommended_c(out / "recommended_c.json", rep.recommended)
    else:
        (out / "recommended_c.json").unlink(missing_ok=True)
    if experiment:
        rep.r2 = compare_with_experiment(cmap, experiment)
        rep.files["experiment.csv"] = write_experiment(out / "experiment.csv", experiment)
        rep.files["r2.csv"] = write_r2(out / "r2.csv", rep.r2)
    else:  # the folder describes the last call: no comparison left from an earlier one
        for name in ("experiment.csv", "r2.csv"):
            (out / name).unlink(missing_ok=True)
    if cmap:
        desc = {c: spec.plan.conditions[c].description for c in spec.conditions}
        rep.files["fig9.png"] = fig9(
            cmap,
            out / "fig9.png",
            experiment=experiment,
            kc=spec.kc,
            descriptions=desc,
            recommended=rep.recommended,
            average_runs=spec.average_runs,
        )
    return rep


def montecarlo(
    spec: StudySpec,
    out,
    *,
    experiment_paths=None,
    client=None,
    scheduler: str | None = None,
    n_workers: int | None = None,
    progress: bool = True,
    on_result=None,
    positive=None,
) -> Report:
    """Run (or resume) the study, identify the experiment's subject averages, write the report.

    Parameters
    ----------
    spec : StudySpec
    out : path
    experiment_paths : sequence of path, optional
        Recorded sessions to compare with (``--experiment``).
    client, scheduler, n_workers, progress, on_result
        As for :func:`hoexp.montecarlo.runner.run_study`; one client serves the study and the
        experiment. ``n_workers=0`` runs everything in this process.
    positive : sequence of str, optional
        As for :func:`write_report`.

    Returns
    -------
    Report
    """
    condition_roles(spec.plan, spec.conditions, positive)  # a bad --hpx-conditions fails before the study
    own = client is None and not (n_workers == 0 and scheduler is None)
    if own:
        from hoexp.parallel import open_client

        client = open_client(scheduler, n_workers)
    try:
        run = run_study(spec, out, client=client, n_workers=n_workers, progress=progress, on_result=on_result)
        experiment = None
        if experiment_paths:
            experiment = experiment_curves(experiment_paths, spec.grid, client=client)
    finally:
        if own:
            from hoexp.parallel import close_client

            close_client(client)
    return write_report(spec, out, experiment=experiment, run=run, positive=positive)
